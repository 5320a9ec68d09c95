"""Where independent evaluations run: ``[planning] engine = "local" | "ray"``.

* ``"local"`` (default): the process pool of :mod:`.parallel` (forked workers on this machine).
* ``"ray"`` (optional dependency, ``pip install servonav[ray]``): every evaluation is a Ray task.
  The context (the checker with its sensor and scene model) is put in the object store once per
  pool and every task names it. ``ray_address`` joins an existing cluster
  (``ray.init(address=...)``); without it a local Ray starts on the loopback interface with ``n``
  CPUs and is shut down when the process ends.

Both give the same results in the same order, whatever the number of workers: an evaluation is a
pure function of its context and item, and results are collected in the order of the items.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import Any

from ..errors import InputError
from .parallel import Workers

ENGINES = ("local", "ray")


class EngineError(InputError):
    """The engine cannot run here (Ray not installed, cluster unreachable): ``key`` names the setting."""


def _ray():
    try:
        import ray
    except ImportError:
        raise EngineError("planning.engine", 'engine = "ray" needs Ray: pip install "ray" '
                          '(or servonav[ray]); use engine = "local"') from None
    return ray


def _call(ctx: Any, fn: Callable[[Any, Any], Any], item: Any) -> Any:
    return fn(ctx, item)


_REMOTE: dict[str, Any] = {}


def ray_start(n: int = 0, address: str | None = None) -> Any:
    """Connect to Ray once per process: ``address`` joins a cluster; None starts a local one bound to
    127.0.0.1 with ``n`` CPUs (0: all). Returns the ``ray`` module."""
    ray = _ray()
    if not ray.is_initialized():
        kw: dict[str, Any] = dict(include_dashboard=False, log_to_driver=False, logging_level="ERROR",
                                  configure_logging=True)
        try:
            if address:
                ray.init(address=address, **kw)
            else:
                ray.init(num_cpus=n or None, _node_ip_address="127.0.0.1", **kw)
        except Exception as exc:  # noqa: BLE001 - Ray raises many kinds when it cannot start or join
            where = f"the cluster at {address}" if address else "a local Ray"
            raise EngineError("planning.ray_address" if address else "planning.engine",
                              f"cannot start or join {where}: {type(exc).__name__}: {exc}") from None
    if "call" not in _REMOTE:
        _REMOTE["call"] = ray.remote(num_cpus=1)(_call)
    return ray


class RayWorkers:
    """The interface of :class:`~.parallel.Workers` (``n``, ``map``, ``close``) over Ray tasks."""

    def __init__(self, context: Any, n: int = 0, address: str | None = None) -> None:
        self.ray = ray_start(n, address)
        self.n = max(1, int(self.ray.cluster_resources().get("CPU", 1)))
        self.context = context
        self._ref = self.ray.put(context)  # the scene goes to the object store once

    def map(self, fn: Callable[[Any, Any], Any], items: Iterable[Any],
            done: Callable[[int], None] | None = None, on: Any = None,
            stop: Callable[[Any], bool] | None = None) -> list[Any]:
        """Results in the order of ``items``; ``done(i)`` is called as each result is collected.
        ``on`` (the :class:`~.parallel.Workers` interface) must be None or this pool's context;
        ``stop`` as there: after the first result it holds true, the rest are cancelled and None."""
        if on is not None and on is not self.context:
            raise ValueError("a Ray pool has one context; make one pool per context")
        call = _REMOTE["call"]
        refs = [call.remote(self._ref, fn, it) for it in items]
        out: list[Any] = [None] * len(refs)
        for i, r in enumerate(refs):
            out[i] = self.ray.get(r)
            if done is not None:
                done(i)
            if stop is not None and stop(out[i]):
                for rest in refs[i + 1:]:
                    self.ray.cancel(rest)
                break
        return out

    def close(self) -> None:
        self._ref = None

    def __enter__(self) -> RayWorkers:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def make_workers(context: Any, n: int = 0, engine: str = "local", address: str | None = None):
    """A pool for ``context``: :class:`~.parallel.Workers` (local) or :class:`RayWorkers`."""
    if engine == "local":
        return Workers(context, n)
    if engine == "ray":
        return RayWorkers(context, n, address)
    raise EngineError("planning.engine", f"unknown engine {engine!r}; expected one of {', '.join(ENGINES)}")


def ray_available() -> bool:
    """Whether Ray can be imported here."""
    try:
        import ray  # noqa: F401
    except ImportError:
        return False
    return True
