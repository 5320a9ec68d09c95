"""The SNA path-planning stage (fig. 4.2), block after block, for every consecutive goal pair:

planning initialization (convergence domain -> d_min, tessellation, kinggraph) -> A* path search ->
virtual sensory memory along the proposed path -> navigability of its consecutive pairs (in parallel,
each edge simulated at most once) -> graph update (remove rejected edges; re-initialize with one more
node per side when start and goal disconnect) -> ... until a proposed path is navigable end to end.
The paths of all pairs are concatenated into the sensory memory.

Beyond the thesis (``[planning] refine``): with ``"local"`` (default) a rejected edge is split at its
midpoint (:meth:`KingGraph.split_edge`, at most ``refine_depth`` times) instead of only removed, so
the lattice densifies where the texture needs it rather than being re-tessellated one node more at a
time; ``"reinit"`` is the thesis' graph update alone. The convergence domain stops at the first
failing step of any direction (:func:`~.convergence_domain.domain_min`: the same d_min as the full
sweep). Targets are reused by every edge ending at the same node (:mod:`.edges`), and judged edges
may be kept on disk (``store``, :class:`~.edges.EdgeStore`) so a killed or extended plan resumes.

:class:`Planner` is sensor-agnostic; :func:`servonav.pns.plan_mission` instantiates it for PNS from a
mission file.
"""

from __future__ import annotations

import contextlib
import copy
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import InputError
from ..geometry import interpolate_poses, matrix_to_pose, pose_to_matrix
from ..plan_params import PlanParams
from ..registration import MIN_OVERLAP
from .astar import astar
from .convergence_domain import (
    DomainResult,
    convergence_domain,
    domain_min,
    informative,
    lattice_directions,
    segment_candidates,
)
from .edges import EdgeJudge, EdgeStore, judge_item
from .engine import make_workers
from .graph_update import edge_positions, reinitialize, remove_rejected
from .interfaces import NavigabilityChecker, SensorModel, Verdict
from .kinggraph import KingGraph
from .parallel import Workers, usable_cpus
from .tessellate import lattice_nodes, tessellate
from .virtual_memory import MeasurementCache, concatenate, pose_key

EARLY_EXIT_RATIO = 1.25  # [planning] early_exit: a task fails past this multiple of its starting error [m/m]
# [planning] early_exit on a pyramid: a task fails once its finest level's best cost has not fallen by
# 1 % in this many images (ten times the coarse levels' level_patience; the field servo's probes that
# converge improve it at every finest image, bench_defaults' 2-, 4- and 6-DoF missions) [images]
SETTLE_IMAGES = 30
# and, with the bootstrap, once the true position error has not fallen 1 % below its least in this many
# images, on any level (the probes that converge: at most 2 such images in a row, bench_defaults' and
# the NAIP missions, a quarter of this; the ones that do not crawl 30 to 80 images on the coarse levels
# to a false convergence; ServoNavigability) [images]
PROGRESS_IMAGES = 8
#: The early exit's rules on a pyramid (``plan_mission(rules=...)``: fewer, an ablation)
PYRAMID_RULES = ("settled", "progress")
BLOCKS = ("domain", "tessellation", "graph", "search", "memory", "navigability")


class PlanningError(InputError):
    """The stage cannot proceed: ``key`` names the setting to change (the composition root,
    :mod:`servonav.pns`, names the mission file)."""


@dataclass
class PairPlan:
    """The plan of one goal pair."""

    path: list[np.ndarray]
    d_min: float
    nodes_initial: int
    nodes_final: int
    reinitializations: int
    searches: int
    edges_evaluated: int
    edges_rejected: int
    rejected_edges: list
    lattice_positions: np.ndarray
    domain: DomainResult | None = None
    success: bool = True
    reason: str = "navigable path found"
    edges_split: int = 0
    edges_cached: int = 0  # verdicts taken from the on-disk store instead of simulated


@dataclass
class PlanResult:
    """What ``servonav plan`` reports (``to_json()`` = plan.json)."""

    success: bool
    reason: str
    pairs: list[PairPlan]
    path_poses: list[np.ndarray]
    goal_indices: list[int]
    goal_poses: list[np.ndarray]
    seconds: float
    time_split: dict[str, float]
    workers: int
    mission: str = ""
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def d_min(self) -> float:
        """The smallest d_min [m] over the goal pairs."""
        return min(p.d_min for p in self.pairs)

    def to_json(self, max_lattice_points: int = 4000) -> dict:
        lat = []
        per = max(1, max_lattice_points // max(len(self.pairs), 1))
        for p in self.pairs:
            pts = p.lattice_positions
            step = int(np.ceil(len(pts) / per)) if len(pts) > per else 1
            lat.extend(np.round(pts[::step], 9).tolist())
        return {
            "success": self.success,
            "reason": self.reason,
            "mission": self.mission,
            "d_min_m": self.d_min,
            "nodes_initial": sum(p.nodes_initial for p in self.pairs),
            "nodes_final": sum(p.nodes_final for p in self.pairs),
            "reinitializations": sum(p.reinitializations for p in self.pairs),
            "searches": sum(p.searches for p in self.pairs),
            "edges_evaluated": sum(p.edges_evaluated for p in self.pairs),
            "edges_rejected": sum(p.edges_rejected for p in self.pairs),
            "edges_split": sum(p.edges_split for p in self.pairs),
            "edges_cached": sum(p.edges_cached for p in self.pairs),
            "memory_size": len(self.path_poses),
            "path_poses": [matrix_to_pose(M).tolist() for M in self.path_poses],
            "goal_indices": self.goal_indices,
            "goal_poses": [matrix_to_pose(M).tolist() for M in self.goal_poses],
            "seconds": self.seconds,
            "time_split_s": dict(self.time_split),
            "workers": self.workers,
            "rejected_edges": [e for p in self.pairs for e in p.rejected_edges],
            "lattice_positions": lat,
            "pairs": [{
                "d_min_m": p.d_min, "nodes_initial": p.nodes_initial, "nodes_final": p.nodes_final,
                "reinitializations": p.reinitializations, "searches": p.searches,
                "edges_evaluated": p.edges_evaluated, "edges_rejected": p.edges_rejected,
                "edges_split": p.edges_split, "edges_cached": p.edges_cached,
                "path_length": len(p.path), "success": p.success, "reason": p.reason,
                "domain": None if p.domain is None else p.domain.to_json(),
            } for p in self.pairs],
        } | self.extra


class Planner:
    """SNA path planner over a sensor model and a navigability checker (module doc).

    ``domain_checker`` runs the convergence-domain tasks (default ``checker``: virtual; give a hybrid
    checker for the in-situ evaluation). ``domain = "estimated"`` needs ``estimate_checkers``, the
    hybrid and virtual checkers at 2 DoF (r of Eq. 7.1). ``progress(advance, info=...)`` receives
    status lines. ``store``: judged edges (and convergence domains) read from and appended to disk.
    """

    def __init__(
        self,
        sensor: SensorModel,
        checker: NavigabilityChecker,
        params: PlanParams,
        domain_checker: NavigabilityChecker | None = None,
        progress: Callable[..., Any] | None = None,
        estimate_checkers: tuple[NavigabilityChecker, NavigabilityChecker] | None = None,
        store: EdgeStore | None = None,
    ) -> None:
        if params.refine not in ("local", "reinit"):
            raise ValueError(f"unknown refine {params.refine!r}; expected local or reinit")
        self.sensor, self.checker, self.params = sensor, checker, params
        self.domain_checker = domain_checker or checker
        self.estimate_checkers = estimate_checkers  # domain = "estimated": (hybrid, virtual) at 2 DoF
        self.progress = progress or (lambda *a, **k: None)
        self.store = store
        # edge cache: (pose_key(a), pose_key(b)) -> verdict
        self.cache: dict[tuple, Verdict] = store.load() if store is not None else {}
        self.stored = set(self.cache)  # keys whose verdict came from the store
        self.unusable: set[tuple] = set()  # pose keys whose measurement cannot be servoed to
        self.measurements = MeasurementCache(sensor, max_bytes=256 * 2**20)
        self.times = dict.fromkeys(BLOCKS, 0.0)
        self._pool: Any = None  # edge evaluations (parallel.Workers or engine.RayWorkers)
        self._dpools: dict[int, Any] = {}  # domain evaluations per checker, engine "ray" (local: per domain)
        self.domains: dict[str, DomainResult] = {}  # convergence domains by goal pair and settings
        self._centres: list[tuple[np.ndarray, str, str]] = []  # evaluated: (centre, key, settings)
        self._t0 = time.perf_counter()
        self.judged = self.rejected = self.from_store = 0
        self.domains_shared = 0  # pairs that re-used a domain (domain_reuse_m, or within δ)

    # -- helpers ------------------------------------------------------------------------------------
    @property
    def pool(self) -> Workers:
        """The worker processes (or Ray tasks) of every stage, started on first use."""
        if self._pool is None and self.params.engine == "local":  # one pool for every stage, forked once
            domain = (self.domain_checker, self.checker, *(self.estimate_checkers or ()))
            self._pool = Workers(EdgeJudge(self.checker), self.params.workers, others=domain,
                                 deadline_s=self.params.task_timeout_s)
        elif self._pool is None:
            self._pool = make_workers(EdgeJudge(self.checker), self.params.workers, self.params.engine,
                                      self.params.ray_address)
        return self._pool

    def _domain_pool(self, checker: NavigabilityChecker):
        if self.params.engine == "local":
            return self.pool
        pool = self._dpools.get(id(checker))
        if pool is None:
            pool = self._dpools[id(checker)] = make_workers(checker, self.params.workers, "ray",
                                                            self.params.ray_address)
        return pool

    def close(self, kill: bool = False) -> None:
        """Stop the workers (``kill``: at once, without waiting for running tasks) and close the store."""
        for pool in (self._pool, *self._dpools.values()):
            if isinstance(pool, Workers):
                pool.close(kill)
            elif pool is not None:
                pool.close()
        self._pool, self._dpools = None, {}
        if self.store is not None:
            self.store.close()

    def _status(self, pair: int, nodes: int) -> None:
        self.progress(0, info=f"pair {pair}: {nodes} nodes, {self.judged} edges judged, "
                      f"{self.rejected} rejected, {time.perf_counter() - self._t0:.1f} s")

    def evaluate_edges(self, edges: list[tuple[np.ndarray, np.ndarray]]) -> tuple[list[Verdict], int]:
        """Verdicts of edges ``(wMa, wMb)``: from the cache, or simulated in parallel. Returns the
        verdicts and the number of tasks simulated (verdicts found in the store count in
        ``self.from_store``). With a store, verdicts are written as they arrive, in batches of twice
        the number of workers (a kill loses at most one batch)."""
        keys = [(pose_key(a), pose_key(b)) for a, b in edges]
        todo, seen = [], set()
        for k, e in zip(keys, edges, strict=False):
            if k in self.stored:
                self.stored.discard(k)
                self.from_store += 1
            if k in self.cache or k in seen:
                continue
            if k[1] in self.unusable:
                self.cache[k] = Verdict(False, "target measurement unusable (cached)", 0,
                                        target_unusable=True)
                continue
            seen.add(k)
            todo.append((k, e))
        pool = self.pool
        batch = max(1, len(todo) if self.store is None else 2 * pool.n)
        for i in range(0, len(todo), batch):
            part = todo[i:i + batch]
            verdicts = pool.map(judge_item, [e for _, e in part])
            for (k, _), v in zip(part, verdicts, strict=True):
                self.cache[k] = v
                if v.target_unusable:
                    self.unusable.add(k[1])
                if self.store is not None:
                    self.store.add(k, v)
        return [self.cache[k] for k in keys], len(todo)

    def d_min(self, wMa: np.ndarray, wMb: np.ndarray) -> tuple[float, DomainResult | None]:
        """The lattice spacing d_min [m] of the goal pair a -> b (4, 4 each, camera in the world) and
        the convergence domain it came from (None for a given d_min): ``[planning] domain``."""
        p = self.params
        if not isinstance(p.domain, str):
            return float(p.domain), None
        if p.domain != "estimated":
            prior = _first_prior(self.domain_checker, wMa, wMb)
            dom = self._pair_domain(self.domain_checker, wMa, wMb, p.domain, prior)
            return self._ratio(dom)
        if self.estimate_checkers is None:
            raise PlanningError("planning.domain", '"estimated" needs the hybrid and virtual 2-DoF '
                                "checkers (a [world] to evaluate the hybrid domain in)")
        # each domain brackets its d_min from the one before (bisect: the same d_min, fewer probes)
        hybrid2 = self._pair_domain(self.estimate_checkers[0], wMa, wMb, "hybrid",
                                    _first_prior(self.estimate_checkers[0], wMa, wMb))
        virtual2 = self._pair_domain(self.estimate_checkers[1], wMa, wMb, "virtual", hybrid2.d_min)
        dom = copy.copy(self._pair_domain(self.checker, wMa, wMb, "virtual", virtual2.d_min))
        r = hybrid2.d_min / virtual2.d_min if virtual2.d_min > 0 else 0.0
        dom.estimate = {"r": r, "hybrid_2dof_d_min_m": hybrid2.d_min,
                        "virtual_2dof_d_min_m": virtual2.d_min, "virtual_d_min_m": dom.d_min,
                        "equation": "d_min = r x virtual d_min, r = hybrid / virtual d_min at 2 DoF "
                                    "(thesis Eq. 6.2, 7.1)"}
        dom.d_min, dom.config = r * dom.d_min, "estimated"
        return self._ratio(dom)

    def _ratio(self, dom: DomainResult) -> tuple[float, DomainResult]:
        """``planning.domain_ratio`` applied to an evaluated domain (a copy when it is not 1; the
        evaluated d_min is kept in ``dom.estimate``)."""
        r = self.params.domain_ratio
        if r == 1.0:
            return dom.d_min, dom
        dom = copy.copy(dom)
        dom.estimate = (dom.estimate or {}) | {"domain_ratio": r, "evaluated_d_min_m": dom.d_min}
        dom.d_min = r * dom.d_min
        return dom.d_min, dom

    def _pair_domain(self, checker: NavigabilityChecker, wMa: np.ndarray, wMb: np.ndarray,
                     config: str, prior: float | None = None) -> DomainResult:
        """:func:`pair_domain` up to d_min (:func:`~.convergence_domain.domain_min`; ``prior``: a d_min
        expected near this one), evaluated once per pair (either way round, the same centre) and
        settings, kept in ``self.domains`` and the store."""
        p = self.params
        ka, kb = pose_key(wMa), pose_key(wMb)
        ends = (ka, kb) if p.graph_dim == 1 else tuple(sorted((ka, kb)))
        dof = checker.dof
        setting = repr((config, tuple(dof), p.delta, p.max_extent_steps, p.graph_dim, p.domain_search))
        key = repr((ends, setting))
        if key in self.domains:
            return self.domains[key]
        centre = 0.5 * (wMa[:3, 3] + wMb[:3, 3])
        if self.store is not None and (alias := self.store.get("domain-alias", key)) is not None:
            hit = self.store.get("domain", alias)
            if alias not in self.domains and hit is not None:
                self.domains[alias] = DomainResult.from_json(hit)
            if alias in self.domains:
                self.domains[key] = self.domains[alias]
                return self.domains[key]
        if self.store is not None and (hit := self.store.get("domain", key)) is not None:
            self.domains[key] = DomainResult.from_json(hit)
            self._centres.append((centre, key, setting))
            return self.domains[key]
        # the first domain evaluated within the radius, in planning order; within δ always (centres
        # closer than the probe step, goals closer than about 2δ: the probes could not tell them apart)
        for c, k, s in self._centres:
            if s == setting and np.linalg.norm(c - centre) <= max(p.domain_reuse_m, p.delta):
                self.domains_shared += 1
                self.domains[key] = self.domains[k]
                if self.store is not None:
                    self.store.put("domain-alias", key, k)
                return self.domains[k]
        pool = self._domain_pool(checker)
        def step(k: int) -> None:  # a lock-step of the d_min search: progress (minutes at altitude)
            self.progress(0, info=f"{config} convergence domain: {-k * p.delta:.4g} m probed, "
                          f"{time.perf_counter() - self._t0:.1f} s")

        dom = pair_domain(checker, wMa, wMb, p, config, done=step, pool=pool, until_min=True, prior=prior)
        self.domains[key] = dom
        self._centres.append((centre, key, setting))
        if self.store is not None:
            self.store.put("domain", key, dom.to_json())
        return dom

    # -- the stage ------------------------------------------------------------------------------------
    def plan_pair(self, i: int, wMa: np.ndarray, wMb: np.ndarray) -> PairPlan:
        """Plan goal pair ``i``, a -> b (4, 4 each, camera in the world), through the blocks of fig. 4.2
        (module doc) until a proposed path is navigable or the re-initializations run out."""
        p, T = self.params, self.times
        t = time.perf_counter()
        d_min, dom = self.d_min(wMa, wMb)
        T["domain"] += time.perf_counter() - t
        if not d_min > 0:
            first = next((r for e, r in zip(dom.extents, dom.reasons, strict=False) if not e > 0), "") \
                if dom is not None else ""
            why = f" (first task failed: {first})" if first else ""
            if dom is not None and dom.note:
                why += f"; {dom.note}"
            raise PlanningError("planning.domain", f"the convergence domain around the centre of goals "
                                f"{i} and {i + 1} is empty at δ = {p.delta} m{why}; decrease "
                                "planning.delta or give d_min")
        nodes = lattice_nodes(wMa, wMb, d_min, p.graph_dim, p.margin, z_band=p.z_band)
        if nodes > p.max_nodes:
            raise PlanningError("planning.max_nodes", f"d_min = {d_min:.4g} m gives a lattice of {nodes:.3g} "
                                f"nodes for goals {i} and {i + 1}, more than planning.max_nodes = "
                                f"{p.max_nodes}; raise planning.delta, lower planning.margin or raise "
                                "planning.max_nodes")
        t = time.perf_counter()
        lattice = tessellate(wMa, wMb, d_min, p.graph_dim, p.margin, z_band=p.z_band)
        T["tessellation"] += time.perf_counter() - t
        t = time.perf_counter()
        graph = KingGraph(lattice, self.sensor.valid, p.cost, p.climb_weight)
        T["graph"] += time.perf_counter() - t
        nodes_initial, extra, searches, evaluated, rejected = lattice.n_nodes, 0, 0, 0, []
        split, cached0 = 0, self.from_store
        depth: dict[tuple[int, int], int] = {}  # split edges -> their depth (0 = a lattice edge)
        self._status(i, lattice.n_nodes)
        while True:
            t = time.perf_counter()
            path, _, _ = astar(graph)
            T["search"] += time.perf_counter() - t
            searches += 1
            if path is None:
                if extra >= p.max_reinit:
                    return PairPlan([], d_min, nodes_initial, graph.n_total, extra, searches,
                                    evaluated, len(rejected), rejected, lattice.positions(), dom, False,
                                    f"start and goal disconnected after {extra} re-initializations "
                                    "(planning.max_reinit)", split, self.from_store - cached0)
                extra += 1
                t = time.perf_counter()
                lattice = reinitialize(lattice, d_min, p.margin, extra)
                T["tessellation"] += time.perf_counter() - t
                t = time.perf_counter()
                graph = KingGraph(lattice, self.sensor.valid, p.cost, p.climb_weight)
                depth = {}
                T["graph"] += time.perf_counter() - t
                self._status(i, lattice.n_nodes)
                continue
            poses = [graph.pose(n) for n in path]
            t = time.perf_counter()
            self.measurements.path(poses)  # the virtual sensory path of the proposal
            T["memory"] += time.perf_counter() - t
            t = time.perf_counter()
            verdicts, n_sim = self.evaluate_edges(list(zip(poses[:-1], poses[1:], strict=False)))
            T["navigability"] += time.perf_counter() - t
            evaluated += n_sim
            self.judged += n_sim
            t = time.perf_counter()
            edges = list(zip(path[:-1], path[1:], strict=False))
            if p.refine == "local":
                split += self._split(graph, edges, verdicts, depth)
            bad = remove_rejected(graph, edges, verdicts)
            rejected.extend(edge_positions(graph, bad))
            T["graph"] += time.perf_counter() - t
            self.rejected += len(bad)
            self._status(i, graph.n_total)
            if not bad:
                return PairPlan(poses, d_min, nodes_initial, graph.n_total, extra, searches,
                                evaluated, len(rejected), rejected, lattice.positions(), dom,
                                edges_split=split, edges_cached=self.from_store - cached0)

    def _split(self, graph: KingGraph, edges: list[tuple[int, int]], verdicts: list[Verdict],
               depth: dict[tuple[int, int], int]) -> int:
        """Local refinement: split every rejected edge of ``edges`` whose target is usable and that
        was split fewer than ``refine_depth`` times; returns the number split."""
        n = 0
        for (u, v), ver in zip(edges, verdicts, strict=True):
            d = depth.get((u, v), 0)
            if ver.navigable or ver.target_unusable or d >= self.params.refine_depth:
                continue
            m = graph.split_edge(u, v)
            depth[(u, m)] = depth[(m, v)] = d + 1
            n += 1
        return n

    def plan(self, goals: list[np.ndarray], close: bool = True) -> PlanResult:
        """Plan through the goal poses (4x4 each); the memory poses are ``result.path_poses``.
        ``close=False`` keeps the workers (and the store) for another plan of this planner."""
        if len(goals) < 2:
            raise ValueError("a mission needs at least two goals")
        self._t0 = time.perf_counter()
        self.times = dict.fromkeys(BLOCKS, 0.0)
        self.judged = self.rejected = 0
        pairs = []
        try:
            for i in range(len(goals) - 1):
                pair = self.plan_pair(i, goals[i], goals[i + 1])
                pairs.append(pair)
                if not pair.success:
                    break
        except BaseException:
            self.close(kill=True)  # interrupted or failed: stop the workers now
            raise
        if close:
            self.close()
        ok = all(pp.success for pp in pairs) and len(pairs) == len(goals) - 1
        poses, gidx = concatenate([pp.path for pp in pairs]) if ok else ([], [])
        reason = "navigable path found" if ok else pairs[-1].reason
        return PlanResult(ok, reason, pairs, poses, gidx, [np.asarray(g) for g in goals],
                          time.perf_counter() - self._t0, dict(self.times), self.worker_count,
                          extra={"domain_evaluations": len(self._centres),
                                 "domains_shared": self.domains_shared})

    @property
    def worker_count(self) -> int:
        """How many workers judge edges: ``[planning] workers`` capped at the usable CPUs (0: all)."""
        return min(self.params.workers, usable_cpus()) if self.params.workers else usable_cpus()


# -- the convergence domain of one goal pair ---------------------------------------------------------
def _first_prior(checker: NavigabilityChecker, wMa: np.ndarray, wMb: np.ndarray) -> float | None:
    """The prior of a pair's first domain (:func:`~.convergence_domain.convergence_domain`, metres)
    for a servo with the bootstrap, whose basin is its registration's: the ground a shift of
    ``1 − MIN_OVERLAP`` of the view's smaller side covers at the pair's height (the farthest a
    registration scores; the domain's d_min then a few steps away, bench_defaults), ``inf`` (from the
    cap down) where the sensor has no camera; None, doubling from δ, without the bootstrap."""
    if not getattr(getattr(checker, "settings", None), "bootstrap", False):
        return None
    cam = getattr(getattr(checker, "sensor", None), "camera", None)
    height = 0.5 * float(wMa[2, 3] + wMb[2, 3])  # above the scene plane Z = 0
    if cam is None or not height > 0:
        return math.inf
    return (1.0 - MIN_OVERLAP) * min(cam.width / cam.fx, cam.height / cam.fy) * height


def pair_domain(checker: NavigabilityChecker, wMa: np.ndarray, wMb: np.ndarray, p: PlanParams,
                config: str, dof: tuple[int, ...] | None = None,
                done: Callable[[int], None] | None = None, pool: Any = None,
                until_min: bool = False, prior: float | None = None) -> DomainResult:
    """Convergence domain of the goal pair a -> b (4x4) around its midpoint ξ_C (thesis fig. 4.2).

    Where the model says nothing at ξ_C (its measurement is uninformative: a singular interaction
    matrix, e.g. a textureless zone over the midpoint), the domain is evaluated instead at the nearest
    poses along the segment, on either side of ξ_C, whose domain is not empty, and d_min is the
    minimum of the two; ``note`` and ``others`` of the result say so.

    ``pool``: the workers to use (default: a local pool of ``p.workers``, closed after); ``until_min``:
    stop at d_min (:func:`~.convergence_domain.domain_min`, the planner) instead of every extent;
    ``prior``: a d_min expected near this one, which its bisection brackets first.
    """
    dof = checker.dof if dof is None else dof
    dirs = lattice_directions(p.graph_dim, wMb[:3, 3] - wMa[:3, 3])
    mid = pose_to_matrix(interpolate_poses(matrix_to_pose(wMa), matrix_to_pose(wMb), 0.5))
    own = Workers(checker, p.workers, deadline_s=p.task_timeout_s) if pool is None else None
    with contextlib.nullcontext(pool) if own is None else own as pool:
        def domain(wMc: np.ndarray) -> DomainResult:
            if until_min:
                return domain_min(checker, wMc, dirs, p.delta, p.max_extent_steps, pool, config, dof,
                                  p.domain_search, done, prior)
            return convergence_domain(checker, wMc, dirs, p.delta, p.max_extent_steps, pool, config,
                                      dof, done)

        if informative(checker, mid):
            best, found, note = domain(mid), [], ""
        else:
            found = []
            for side in segment_candidates(wMa, wMb):
                for t, wMc in side:
                    if informative(checker, wMc) and (d := domain(wMc)).d_min > 0:
                        found.append((t, d))
                        break
            where = ", ".join(f"t = {t:.3f}" for t, _ in found) or "none found"
            note = ("the measurement at the midpoint of the goals is uninformative (singular "
                    "interaction matrix); evaluated at the nearest poses along the segment with a "
                    f"non-empty domain ({where}; t = 0 at the first goal, 1 at the second); d_min = "
                    "their minimum")
            best = min((d for _, d in found), key=lambda d: d.d_min) if found else domain(mid)
    best.note = note
    best.others = [{"t": t, "center_pose": matrix_to_pose(d.center_wMc).tolist(), "d_min_m": d.d_min,
                    "extents_m": [float(e) for e in d.extents]} for t, d in found if d is not best]
    best.false_convergence = checker.false_convergence
    return best
