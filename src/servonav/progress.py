"""Progress on long work: a rich progress bar on a terminal; elsewhere (a log, CI, a pipe) one plain line
on stderr at most every :data:`LINE_S` seconds, none for work shorter than that.

The bar has no refresh thread (``auto_refresh=False``; it is redrawn on updates, at most every
:data:`REFRESH_S`): worker pools are forked while a bar is shown, and a thread holding a lock at fork
time could deadlock a worker (planning/parallel.py).
"""

from __future__ import annotations

import sys
import time
from contextlib import contextmanager

REFRESH_S = 0.1
LINE_S = 15.0  # a plain progress line at most this often where stderr is not a terminal [s]


def interactive() -> bool:
    return sys.stderr.isatty()


@contextmanager
def progress(description: str, total: float | None = None, enabled: bool | None = None):
    """Yield ``update(advance=1, description=None, **fields)``; a no-op when not on a terminal."""
    if enabled is None:
        enabled = interactive()
    if not enabled:
        yield _lines(description, total)
        return
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    with Progress(
        TextColumn("[bold]{task.description}"), BarColumn(), TextColumn("{task.completed:.0f}"),
        TextColumn("{task.fields[info]}"), TimeElapsedColumn(), transient=False,
        console=None, redirect_stdout=False, auto_refresh=False,
    ) as bar:
        task = bar.add_task(description, total=total, info="")
        last = [0.0]

        def update(advance: float = 1, description: str | None = None, info: str | None = None,
                   total: float | None = None):
            kw = {}
            if description is not None:
                kw["description"] = description
            if info is not None:
                kw["info"] = info
            if total is not None:
                kw["total"] = total
            bar.update(task, advance=advance, **kw)
            now = time.monotonic()
            if now - last[0] >= REFRESH_S:
                last[0] = now
                bar.refresh()

        yield update


def _lines(description: str, total: float | None):
    """``update`` printing ``description: done/total info (elapsed)`` at most every :data:`LINE_S`."""
    state = {"t0": time.monotonic(), "last": time.monotonic(), "done": 0.0, "info": "", "what": description,
             "total": total}

    def update(advance: float = 1, description: str | None = None, info: str | None = None,
               total: float | None = None):
        state["done"] += advance
        for k, v in (("what", description), ("info", info), ("total", total)):
            if v is not None:
                state[k] = v
        now = time.monotonic()
        if now - state["last"] >= LINE_S:
            state["last"] = now
            of = f"/{state['total']:.0f}" if state["total"] else ""
            info = f" {state['info']}" if state["info"] else ""
            print(f"{state['what']}: {state['done']:.0f}{of}{info} ({now - state['t0']:.0f} s)",
                  file=sys.stderr, flush=True)

    return update
