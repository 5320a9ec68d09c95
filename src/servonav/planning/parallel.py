"""Independent evaluations (edges of a proposed path, domain directions) on all usable cores.

Worker processes are forked, so they inherit the plug-ins (scene, sensor, checker) without pickling:
the contexts are registered in a module table before the workers start, and each call names one.
With one worker everything runs in this process (no pool).

Fork safety and lifetime (a pool must never hang, fork-bomb or outlive its parent):

* **Bounded size**: at most :func:`usable_cpus` workers (``len(os.sched_getaffinity(0))``); a larger
  request is capped with a :class:`WorkersCapped` warning (one line on the command line).
* **Forked once, single-threaded**: every worker is forked when the pool starts (first ``map``),
  before the pool's own threads exist, with OpenCV's thread pool switched off in the parent for the
  duration of the forks (no OpenCV lock can be held by a parent thread at fork time). Workers run
  OpenCV (``cv2.setNumThreads(0)``) and BLAS/OpenMP (threadpoolctl) single-threaded: the parallelism
  is the processes. One planner uses one pool for every stage (domain and edges).
* **Deadline**: when no result arrives for ``deadline_s`` seconds the workers are killed and
  :class:`WorkerError` says so (a worker stuck or a task far slower than the deadline); a worker that
  dies (killed, out of memory) is reported the same way instead of leaving the caller waiting.
* **Die with the parent**: workers ignore SIGINT (the parent handles it and stops them), take SIGTERM
  by default, ask Linux to SIGKILL them when the parent dies (``prctl(PR_SET_PDEATHSIG)``) and,
  elsewhere or as a second line of defence, watch their parent id and exit when it changes. A pool
  left by an exception (Ctrl-C, SIGTERM, a deadline) kills its workers rather than waiting for them.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import signal
import sys
import threading
import time
import warnings
from collections.abc import Callable, Iterable
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from itertools import count
from typing import Any

from ..errors import MissionWarning
from ..plan_params import DEADLINE_S

_CONTEXTS: dict[int, Any] = {}
_IDS = count()
_PR_SET_PDEATHSIG = 1


class WorkerError(RuntimeError):
    """The worker processes failed to deliver (stuck past the deadline, or one died)."""


class WorkersCapped(MissionWarning):
    """More workers were asked for than there are usable CPUs; the pool was capped."""


def usable_cpus() -> int:
    """CPUs this process may run on (its affinity mask where the OS has one, else ``os.cpu_count()``)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def worker_count(n: int) -> int:
    """The pool size for a requested ``n`` (0 = every usable CPU; more than that is capped, with a
    :class:`WorkersCapped` warning)."""
    if n < 0:
        raise ValueError(f"workers must be >= 0, got {n}")
    cpus = usable_cpus()
    if n > cpus:
        warnings.warn(f"planning.workers = {n} capped to the {cpus} usable CPUs", WorkersCapped,
                      stacklevel=3)
    return min(n, cpus) if n else cpus


def _single_threaded() -> None:
    """OpenCV and BLAS/OpenMP on one thread in this process (a worker: parallelism = processes)."""
    import cv2

    cv2.setNumThreads(0)
    try:
        from threadpoolctl import threadpool_limits

        _single_threaded.limits = threadpool_limits(1)  # kept alive with the function
    except Exception:  # noqa: BLE001 - no BLAS info on this platform: nothing to limit
        pass


def _die_with_parent(parent: int) -> None:
    """Exit when process ``parent`` dies: Linux parent-death signal plus a parent-id watch thread."""
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
        except (OSError, AttributeError):
            pass
    if os.getppid() != parent:  # the parent died before the signal was armed
        os._exit(1)

    def watch() -> None:
        while True:
            time.sleep(0.5)
            if os.getppid() != parent:
                os._exit(1)

    threading.Thread(target=watch, name="servonav-parent-watch", daemon=True).start()


def _worker_init(parent: int) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    _die_with_parent(parent)
    _single_threaded()


def _call(key: int, fn: Callable[[Any, Any], Any], item: Any) -> Any:
    return fn(_CONTEXTS[key], item)


class _NoOpenCVThreads:
    """Context: OpenCV's thread pool stopped in this process (restored on exit), around forks."""

    def __enter__(self) -> None:
        try:
            import cv2
        except ImportError:
            self.cv2 = None
            return
        self.cv2, self.n = cv2, cv2.getNumThreads()
        cv2.setNumThreads(0)

    def __exit__(self, *exc) -> None:
        if self.cv2 is not None:
            self.cv2.setNumThreads(self.n)


class Workers:
    """``map(fn, items)`` runs ``fn(context, item)`` for every item, in order, on ``n`` processes.

    ``fn`` must be a module-level function (it is sent by name); ``context`` (and every one of
    ``others``, chosen per call with ``map(..., on=ctx)``) is inherited by fork. ``n = 0`` means every
    usable CPU; more than those is capped (module doc). ``deadline_s``: the longest wait for the next
    result before the workers are declared stuck (:class:`WorkerError`).
    """

    def __init__(self, context: Any, n: int = 0, others: Iterable[Any] = (),
                 deadline_s: float = DEADLINE_S) -> None:
        self.n = worker_count(n)
        if "fork" not in mp.get_all_start_methods():
            self.n = 1
        if not deadline_s > 0:
            raise ValueError(f"deadline_s must be positive, got {deadline_s}")
        self.deadline_s = float(deadline_s)
        self.context = context
        self._keys: dict[int, int] = {}  # id(context) -> key in _CONTEXTS
        self._pool: ProcessPoolExecutor | None = None
        for c in (context, *others):
            self._register(c)

    def _register(self, ctx: Any) -> int:
        if id(ctx) not in self._keys:
            if self._pool is not None:
                raise ValueError("a context must be registered before the workers start")
            key = next(_IDS)
            _CONTEXTS[key] = ctx
            self._keys[id(ctx)] = key
        return self._keys[id(ctx)]

    def _submit(self, key: int, fn, item) -> Future:
        if self._pool is None:
            pool = ProcessPoolExecutor(self.n, mp_context=mp.get_context("fork"),
                                       initializer=_worker_init, initargs=(os.getpid(),))
            with _NoOpenCVThreads():  # the first submit forks every worker, before any pool thread
                f = pool.submit(_call, key, fn, item)
            self._pool = pool
            return f
        return self._pool.submit(_call, key, fn, item)

    def map(self, fn: Callable[[Any, Any], Any], items: Iterable[Any],
            done: Callable[[int], None] | None = None, on: Any = None,
            stop: Callable[[Any], bool] | None = None) -> list[Any]:
        """Results in the order of ``items``; ``done(i)`` is called as each result is collected.
        ``on``: the context to call ``fn`` with (default: the pool's first context). ``stop``: the
        items after the first one (in their order) whose result it holds true are not run (or their
        results dropped), and their results are None: the same list whatever the workers' timing."""
        items = list(items)
        ctx = self.context if on is None else on
        key = self._register(ctx)
        tick = done or (lambda i: None)
        halt = stop or (lambda r: False)
        if self.n == 1 or len(items) <= 1:
            out: list[Any] = [None] * len(items)
            for i, it in enumerate(items):
                out[i] = fn(ctx, it)
                tick(i)
                if halt(out[i]):
                    break
            return out
        # with ``stop``, at most one task per worker in flight: a stop then leaves at most n - 1
        # tasks running to no use (the executor's queue would have taken a few more)
        window = self.n if stop is not None else len(items)
        results: dict[int, Any] = {}
        pending: dict[Future, int] = {}
        sent, nxt, first = 0, 0, len(items)
        try:
            while True:
                while sent < first and len(pending) < window:
                    pending[self._submit(key, fn, items[sent])] = sent
                    sent += 1
                if not pending:
                    break
                ready, _ = wait(pending, timeout=self.deadline_s, return_when=FIRST_COMPLETED)
                if not ready:
                    raise WorkerError(
                        f"no result from the {self.n} worker processes for {self.deadline_s:.0f} s "
                        f"({len(pending)} of {len(items)} tasks pending): a worker is stuck, or a task "
                        "is slower than the deadline (planning.task_timeout_s)")
                for f in ready:
                    i = pending.pop(f)
                    if i < first:
                        results[i] = f.result()
                        if halt(results[i]):
                            first = i
                for f in [f for f, i in pending.items() if i > first]:  # not needed: not run, or dropped
                    f.cancel()
                    del pending[f]
                while nxt in results and nxt <= first:
                    tick(nxt)
                    nxt += 1
        except BrokenProcessPool:
            self.close(kill=True)
            raise WorkerError(f"a worker process died (killed, or out of memory) with "
                              f"{len(pending)} of {len(items)} tasks pending") from None
        except BaseException:
            self.close(kill=True)
            raise
        return [results[i] if i <= first else None for i in range(len(items))]

    def close(self, kill: bool = False) -> None:
        """Stop the workers: let them finish (``kill=False``) or kill them at once."""
        pool, self._pool = self._pool, None
        if pool is not None:
            if kill:
                procs = list(getattr(pool, "_processes", {}).values())
                for p in procs:
                    if p.is_alive():
                        p.kill()
                pool.shutdown(wait=False, cancel_futures=True)
                for p in procs:
                    p.join(timeout=5)
            else:
                pool.shutdown(cancel_futures=True)
        for key in self._keys.values():
            _CONTEXTS.pop(key, None)
        self._keys.clear()

    def __enter__(self) -> Workers:
        return self

    def __exit__(self, exc_type, *exc) -> None:
        self.close(kill=exc_type is not None)
