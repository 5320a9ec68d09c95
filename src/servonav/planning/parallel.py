"""Independent evaluations (edges of a proposed path, domain directions) on all cores.

Worker processes are forked, so they inherit the plug-ins (scene, sensor, checker) without pickling:
the context is registered in a module table before the first worker starts, and each call names it.
With one worker everything runs in this process (no pool).
"""

from __future__ import annotations

import multiprocessing as mp
import os
from collections.abc import Callable, Iterable
from concurrent.futures import ProcessPoolExecutor
from itertools import count
from typing import Any

_CONTEXTS: dict[int, Any] = {}
_IDS = count()


def _call(key: int, fn: Callable[[Any, Any], Any], item: Any) -> Any:
    return fn(_CONTEXTS[key], item)


class Workers:
    """``map(fn, items)`` runs ``fn(context, item)`` for every item, in order, on ``n`` processes.

    ``fn`` must be a module-level function (it is sent by name); ``context`` is inherited by fork.
    ``n = 0`` means ``os.cpu_count()``.
    """

    def __init__(self, context: Any, n: int = 0) -> None:
        self.n = max(1, n or os.cpu_count() or 1)
        if "fork" not in mp.get_all_start_methods():
            self.n = 1
        self.key = next(_IDS)
        _CONTEXTS[self.key] = context
        self.context = context
        self._pool: ProcessPoolExecutor | None = None

    def map(self, fn: Callable[[Any, Any], Any], items: Iterable[Any],
            done: Callable[[int], None] | None = None) -> list[Any]:
        """Results in the order of ``items``; ``done(i)`` is called as each result is collected."""
        items = list(items)
        tick = done or (lambda i: None)
        if self.n == 1 or len(items) <= 1:
            out = []
            for i, it in enumerate(items):
                out.append(fn(self.context, it))
                tick(i)
            return out
        if self._pool is None:
            self._pool = ProcessPoolExecutor(self.n, mp_context=mp.get_context("fork"))
        futures = [self._pool.submit(_call, self.key, fn, it) for it in items]
        out = []
        for i, f in enumerate(futures):
            out.append(f.result())
            tick(i)
        return out

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(cancel_futures=True)
            self._pool = None
        _CONTEXTS.pop(self.key, None)

    def __enter__(self) -> Workers:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
