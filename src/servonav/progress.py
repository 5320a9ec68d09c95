"""Progress on long work: a rich progress bar on a terminal, silence otherwise.

The bar has no refresh thread (``auto_refresh=False``; it is redrawn on updates, at most every
:data:`REFRESH_S`): worker pools are forked while a bar is shown, and a thread holding a lock at fork
time could deadlock a worker (planning/parallel.py).
"""

from __future__ import annotations

import sys
import time
from contextlib import contextmanager

REFRESH_S = 0.1


def interactive() -> bool:
    return sys.stderr.isatty()


@contextmanager
def progress(description: str, total: float | None = None, enabled: bool | None = None):
    """Yield ``update(advance=1, description=None, **fields)``; a no-op when not on a terminal."""
    if enabled is None:
        enabled = interactive()
    if not enabled:
        yield lambda *a, **k: None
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
