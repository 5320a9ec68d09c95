"""Route networks: many routes over one scene planned as one job (one memory per route + an index).

A mission lists its routes as ``[[routes]] goals = [i, j, ...]`` (indices of ``[[goals]]``, optional
``name``), or names a ``[depot]`` (``goal = i``, ``round_trip``): one route from the depot to every
other goal (and back). The routes share one planner, so they share its convergence domains (a
pair's centre is the same both ways; with ``[planning] domain_reuse_m`` > 0 a pair whose centre
lies within that distance of a domain already evaluated re-uses it), its targets and its judged edges
(in memory and, with a store, on disk). Every domain is evaluated first, in route order.

With ``[planning] engine = "ray"`` every route is a Ray task: the planner's plug-ins and the edges
judged so far go to the object store once, each task plans its route with a one-process planner,
and the driver appends the new verdicts to the store. A route's memory does not depend on the
engine, on the number of workers or on the order the routes ran in (a verdict is a pure function
of its edge), so both engines write the same bytes.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from ..memory import SensoryMemory
from .edges import EdgeStore
from .virtual_memory import build_memory


@dataclass(frozen=True)
class Route:
    """A route: its name and the indices of its goals in the mission's ``[[goals]]``."""

    name: str
    goals: tuple[int, ...]


def network_routes(routes: Sequence[Any], depot: Any, n_goals: int) -> list[Route]:
    """The routes of a network: ``routes`` (``[[routes]]`` tables: ``goals``, optional ``name``), then,
    with a ``depot`` (``goal``, ``round_trip``), one route from it to each of the ``n_goals`` goals;
    empty for an ordinary mission."""
    out = [Route(r.name or f"route{i:03d}", tuple(r.goals)) for i, r in enumerate(routes)]
    if depot is not None:
        d = depot.goal
        for g in range(n_goals):
            if g != d:
                out.append(Route(f"depot-{g:03d}", (d, g, d) if depot.round_trip else (d, g)))
    return out


def _plan_route(ctx: tuple, goals: list[np.ndarray]) -> tuple[Any, dict, dict]:
    """Ray task: plan one route with a one-process planner seeded with the known verdicts.
    Returns ``(PlanResult, new verdicts, new domains)``."""
    from .stage import Planner

    sensor, checker, params, domain_checker, cache, domains = ctx
    pl = Planner(sensor, checker, replace(params, engine="local", workers=1), domain_checker)
    pl.cache.update(cache)
    pl.domains.update(domains)
    res = pl.plan(goals)
    new = {k: v for k, v in pl.cache.items() if k not in cache}
    return res, new, {k: v for k, v in pl.domains.items() if k not in domains}


@dataclass
class RoutePlan:
    """One planned route: its plan and memory (None when planning failed)."""

    route: Route
    result: Any  # stage.PlanResult
    memory: SensoryMemory | None


def plan_routes(planner, goals: Sequence[np.ndarray], routes: list[Route], settings: Any, digest: str,
                store: EdgeStore | None = None) -> tuple[list[RoutePlan], float]:
    """Plan every route with ``planner`` (stage.Planner) between its ``goals`` (4x4 wMc, indexed by
    the routes); the memories are built with the servo ``settings`` and carry the mission ``digest``.
    Returns the plans and the seconds."""
    t0 = time.perf_counter()
    poses = {r: [goals[i] for i in r.goals] for r in routes}
    results = {}
    for r in routes:  # every domain first, in route order: the same domains whatever the engine
        for a, b in zip(poses[r][:-1], poses[r][1:], strict=False):
            planner.d_min(a, b)
    if planner.params.engine == "ray":
        from .engine import make_workers

        ctx = (planner.sensor, planner.checker, planner.params, planner.domain_checker,
               dict(planner.cache), dict(planner.domains))
        pool = make_workers(ctx, planner.params.workers, "ray", planner.params.ray_address)
        try:
            out = pool.map(_plan_route, [poses[r] for r in routes])
        finally:
            pool.close()
        for r, (res, new, doms) in zip(routes, out, strict=True):
            results[r] = res
            for k, v in new.items():
                if k not in planner.cache:
                    planner.cache[k] = v
                    if store is not None:
                        store.add(k, v)
            for k, v in doms.items():
                if k not in planner.domains:
                    planner.domains[k] = v
                    if store is not None:
                        store.put("domain", k, v.to_json())
        if store is not None:
            store.close()
    else:
        try:
            for r in routes:
                results[r] = planner.plan(poses[r], close=False)
        finally:
            planner.close()
    plans = []
    for r in routes:
        res = results[r]
        mem = None
        if res.success:
            mem = build_memory(planner.sensor, settings, res.path_poses, res.goal_indices,
                               planner.measurements, digest,
                               {"planner": "sna-kinggraph-astar", "d_min_m": res.d_min,
                                "route": r.name, "route_goals": list(r.goals)})
        plans.append(RoutePlan(r, res, mem))
    return plans, time.perf_counter() - t0


def routes_index(plans: list[RoutePlan], seconds: float, engine: str, workers: int) -> dict:
    """``routes.json``: one entry per route (its memory folder is ``routes/NAME/memory``)."""
    return {
        "seconds": seconds, "engine": engine, "workers": workers,
        "routes_planned": sum(p.memory is not None for p in plans), "routes": len(plans),
        "edges_evaluated": sum(p.result.to_json()["edges_evaluated"] for p in plans),
        "index": [{
            "name": p.route.name, "goals": list(p.route.goals), "success": p.result.success,
            "reason": p.result.reason,
            "memory": f"routes/{p.route.name}/memory" if p.memory is not None else None,
            "memory_size": len(p.result.path_poses), "seconds": p.result.seconds,
            **{k: v for k, v in p.result.to_json().items() if k in (
                "d_min_m", "nodes_initial", "reinitializations", "edges_evaluated", "edges_rejected",
                "edges_split", "edges_cached")},
        } for p in plans],
    }
