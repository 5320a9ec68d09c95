"""The planner's settings (:class:`PlanParams`): a leaf module, so that a mission file is parsed
without loading the planner (:mod:`servonav.mission` builds them from its ``[planning]`` table)."""

from __future__ import annotations

from dataclasses import dataclass

CLIMB_WEIGHT = 4.0  # "energy": cost of one metre of climb, in metres of level flight
DEADLINE_S = 600.0  # default: no result for this long -> the workers are stuck (planning.task_timeout_s)


@dataclass
class PlanParams:
    """Planning settings; the ``[planning]`` table builds them
    (:meth:`servonav.mission.PlanningTable.to_params`; these defaults are the table's too).

    Attributes (units in brackets):
        graph_dim: lattice dimension: 1 (the segment), 2 (kinggraph in the plane), 3 (and altitude).
        domain: how d_min is found: "virtual" | "hybrid" convergence domain, "estimated" (Eq. 6.2 /
            7.1: r × the virtual d_min of the mission's DoF, r = hybrid / virtual d_min at 2 DoF), or
            d_min itself [m].
        domain_ratio: the evaluated d_min ("virtual", "hybrid", "estimated") is multiplied by it
            [dimensionless, (0, 1]]: below 1 when the world will differ from the model more than the
            evaluation sees it (a model from another date or sensor planned ex situ): Eq. 6.2's r
            given instead of measured (beyond the thesis; 1 = the thesis).
        delta: δ, the step of the convergence-domain probes [m].
        margin: lattice half-width across the start→goal segment [fraction of its length].
        workers: processes that judge edges in parallel [count; 0 = all cores].
        max_reinit: re-initializations (one more node per side) before giving up [count].
        max_extent_steps: bound on one domain probe [steps of δ].
        cost: path cost: "distance" (Eq. 4.4) | "memory" (fewest images) | "energy" (kinggraph.py).
        climb_weight: "energy": level flight per climb [m per m].
        z_band: kinggraph-3 altitude band [m, m] (None: tessellate.py's default).
        false_convergence: the planner's tasks also fail on a false convergence (beyond the thesis;
            False = the thesis' evaluation criteria alone).
        refine: graph update: "local" splits a rejected edge at its midpoint (module doc), "reinit"
            the thesis' re-initialization alone; refine_depth: splits of one lattice edge [count].
        engine, ray_address: where evaluations run ("local" pool | "ray", engine.py).
        domain_reuse_m: a pair re-uses a domain evaluated within this distance [m] (0: only within δ,
            closer than the probes can tell apart).
        early_exit: planning tasks fail once their error exceeds EARLY_EXIT_RATIO × the start's, or
            (a pyramid) their finest level settled (SETTLE_IMAGES) or their true error stopped falling
            (PROGRESS_IMAGES, planning.stage).
        edge_cache: ``servonav plan`` keeps judged edges beside the memory (edges.EdgeStore).
        domain_search: the planner's d_min: "bisect" (steps 1, 2, 4, … then bisection) or "sweep"
            (δ, 2δ, … as the thesis), directions in lock-step (convergence_domain.domain_min).
        task_timeout_s: the longest wait for a worker's next result before the workers count as stuck [s].
        max_nodes: the largest lattice of one goal pair, checked before it is built [count].
        max_tasks: the worst-case positioning tasks of a mission's domains, checked at load [count].
    """

    graph_dim: int = 2
    domain: str | float = "virtual"
    domain_ratio: float = 1.0  # d_min = domain_ratio x the evaluated d_min (Eq. 6.2's r, given)
    delta: float = 0.002
    margin: float = 0.5
    workers: int = 0
    max_reinit: int = 20
    max_extent_steps: int = 200
    cost: str = "distance"  # path cost: "distance" (Eq. 4.4) | "memory" | "energy" (kinggraph.py)
    climb_weight: float = CLIMB_WEIGHT  # "energy": metres of level flight per metre of climb
    z_band: tuple[float, float] | None = None  # kinggraph-3 altitude band (default: tessellate.py)
    false_convergence: bool = True
    refine: str = "local"  # graph update: "local" (split rejected edges) | "reinit" (thesis only)
    refine_depth: int = 3  # "local": splits of one lattice edge at most (down to 1/2^depth of it)
    engine: str = "local"  # where evaluations run: "local" (process pool) | "ray" (engine.py)
    ray_address: str | None = None  # engine "ray": the cluster to join (None: start a local one)
    domain_reuse_m: float = 0.0  # > 0: a pair re-uses a domain evaluated within this distance (m)
    domain_search: str = "bisect"  # the planner's d_min search: "bisect" | "sweep" (thesis)
    early_exit: bool = True  # planning tasks fail once they moved away (servonav.pns.pns_plugins, servo.py)
    edge_cache: bool = True  # servonav plan keeps judged edges in OUT/edge_cache/ (edges.py)
    task_timeout_s: float = DEADLINE_S  # the longest wait for a worker's next result [s] (parallel.py)
    max_nodes: int = 1_000_000  # refuse a goal pair's lattice larger than this, before building it
    max_tasks: int = 100_000  # refuse a mission whose worst-case domain tasks exceed this (mission.py)
