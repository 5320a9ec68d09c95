"""Convergence-domain evaluation (fig. 4.2, planning initialization; thesis Table 6.1).

Around the centre pose ξ_C of a goal pair, for each of the 3^m − 1 lattice directions j, positioning
tasks start at δ, 2δ, 3δ, … from ξ_C towards the measurement of ξ_C, until one fails (or the cap
``max_steps``); the extent d_j is the last successful distance and d_min = min_j d_j.

Directions (unit vectors in the world frame, the orientation of ξ_C kept):

* m = 2: the 8 directions of the horizontal plane, j = 0 along +X (east), then counter-clockwise
  every 45° (thesis fig. 6.4, Table 6.1; domain.json's extents_m). The lattice itself is aligned with the
  start -> goal segment; d_min bounds its spacing in every direction, so the two frames need not
  coincide (for a mission along +X they do).
* m = 3: the same ring (z = 0) first, then +Z followed by the ring of the upper layer
  ((ring_j + Z) normalized), then −Z and the lower layer: the 26 offsets of {−1, 0, 1}³ \\ 0.
* m = 1: along the start -> goal segment (j = 0) and against it (j = 1).

Distances are Euclidean along each direction (diagonals too). In the virtual configuration the robot
renders the model; in the hybrid one it is a robot in the world (see :mod:`.navigability`).
"""

from __future__ import annotations

import time
import weakref
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ..geometry import matrix_to_pose
from .interfaces import NavigabilityChecker
from .parallel import Workers
from .virtual_memory import pose_key

RING = ((1, 0), (1, 1), (0, 1), (-1, 1), (-1, 0), (-1, -1), (0, -1), (1, -1))


def lattice_directions(m: int, segment: np.ndarray | None = None) -> np.ndarray:
    """The 3^m − 1 unit direction vectors ``(3^m − 1, 3)`` in the world frame (module doc order)."""
    if m == 1:
        if segment is None or np.linalg.norm(segment) == 0:
            d = np.array([1.0, 0.0, 0.0])
        else:
            d = np.asarray(segment, float) / np.linalg.norm(segment)
        return np.stack([d, -d])
    ring = [(a, b, 0) for a, b in RING]
    if m == 2:
        offs = ring
    elif m == 3:
        offs = ring + [(0, 0, 1)] + [(a, b, 1) for a, b in RING] + [(0, 0, -1)] + \
            [(a, b, -1) for a, b in RING]
    else:
        raise ValueError(f"graph dimension m must be 1, 2 or 3, got {m}")
    v = np.array(offs, dtype=float)
    return v / np.linalg.norm(v, axis=1, keepdims=True)


@dataclass
class DomainResult:
    """Extents d_j (metres) per direction, d_min = min_j d_j, and how they were obtained."""

    extents: list[float]
    d_min: float
    seconds: float
    directions: np.ndarray
    center_wMc: np.ndarray
    delta: float
    config: str = "virtual"
    dof: tuple[int, ...] = ()
    tasks: int = 0
    iterations: int = 0
    capped: list[bool] = field(default_factory=list)
    reasons: list[str] = field(default_factory=list)  # why the first failing task failed
    false_convergence: bool | None = None  # the false-convergence rule was on (None: not known)
    note: str = ""  # how the centre was chosen, when not the midpoint of the goals
    others: list[dict] = field(default_factory=list)  # other centres evaluated (d_min = minimum)
    estimate: dict | None = None  # domain = "estimated": r and the domains it came from (Eq. 7.1)
    lower_bound: bool = False  # domain_min: extents of directions still converging are lower bounds

    def to_json(self) -> dict:
        return {
            "extents_m": [float(e) for e in self.extents],
            "d_min_m": float(self.d_min),
            "seconds": self.seconds,
            "config": self.config,
            "dof": list(self.dof),
            "directions": np.asarray(self.directions).tolist(),
            "center_pose": matrix_to_pose(self.center_wMc).tolist(),
            "delta_m": self.delta,
            "tasks": self.tasks,
            "iterations": self.iterations,
            "capped": self.capped,
            "failure_reasons": self.reasons,
            "criteria": ("evaluation (eps_d, eps_o, eps_t)" if self.false_convergence is False else
                         "evaluation (eps_d, eps_o, eps_t) + false convergence"
                         if self.false_convergence else "evaluation"),
            "false_convergence": self.false_convergence,
            "center_note": self.note,
            "other_centers": self.others,
            "estimate": self.estimate,
            "extents_lower_bound": self.lower_bound,
        }

    @classmethod
    def from_json(cls, d: dict) -> DomainResult:
        """The inverse of :meth:`to_json` (a domain read back from an edge store)."""
        from ..geometry import pose_to_matrix

        return cls(list(d["extents_m"]), float(d["d_min_m"]), float(d["seconds"]),
                   np.asarray(d["directions"], float), pose_to_matrix(np.asarray(d["center_pose"], float)),
                   float(d["delta_m"]), d["config"], tuple(d["dof"]), int(d["tasks"]), int(d["iterations"]),
                   list(d["capped"]), list(d["failure_reasons"]),
                   false_convergence=d.get("false_convergence"), note=d.get("center_note", ""),
                   others=list(d.get("other_centers") or []), estimate=d.get("estimate"),
                   lower_bound=bool(d.get("extents_lower_bound", False)))


def informative(checker: NavigabilityChecker, wMc: np.ndarray) -> bool:
    """Whether the measurement at ``wMc`` can be servoed to at all (a textureless view cannot): the
    checker's own ``informative`` when it has one (no robot built: a simulator's renderer may not be
    created before the workers fork), else a task started *at* ``wMc``. Either reads the target at
    ``wMc`` a domain search there servoes to (:func:`centre_target`: made once)."""
    probe = getattr(checker, "informative", None)
    if probe is not None:
        return bool(probe(wMc, centre_target(checker, wMc)))
    v = checker.judge(np.asarray(wMc, float), centre_target(checker, wMc), np.asarray(wMc, float))
    return not v.target_unusable


def segment_candidates(wMa: np.ndarray, wMb: np.ndarray, samples: int = 16) -> list[list[tuple]]:
    """Poses along the segment a -> b (4x4), from its midpoint outwards, every 1 / (2 ``samples``) of
    its length, goals included: two lists (towards a, towards b) of ``(t, wMc)``, t = 0 at a."""
    from ..geometry import interpolate_poses, pose_to_matrix

    pa, pb = matrix_to_pose(wMa), matrix_to_pose(wMb)
    return [[(t, pose_to_matrix(interpolate_poses(pa, pb, t)))
             for t in (0.5 + side * k / (2 * samples) for k in range(1, samples + 1))]
            for side in (-1, 1)]


def _sweep(checker: NavigabilityChecker, item) -> tuple[float, int, int, bool, str]:
    """One direction: tasks at δ, 2δ, … until the first failure. Returns
    ``(extent, tasks, iterations, capped, reason)``."""
    center, direction, delta, max_steps = item
    target = checker.target(center)
    extent, tasks, iters = 0.0, 0, 0
    for k in range(1, max_steps + 1):
        start = center.copy()
        start[:3, 3] += k * delta * direction
        v = checker.judge(start, target, center)
        tasks += 1
        iters += v.iterations
        if not v.navigable:
            return extent, tasks, iters, False, v.reason
        extent = k * delta
    return extent, tasks, iters, True, "cap (max_extent_steps)"


def convergence_domain(
    checker: NavigabilityChecker,
    center_wMc: np.ndarray,
    directions: np.ndarray,
    delta: float,
    max_steps: int = 200,
    workers: Workers | int = 1,
    config: str = "virtual",
    dof: tuple[int, ...] = (),
    done: Callable[[int], None] | None = None,
    *,
    until_min: bool = False,
    search: str = "sweep",
    prior: float | None = None,
) -> DomainResult:
    """Evaluate the convergence domain around ``center_wMc`` (4x4, camera in the world) along
    ``directions`` (k, 3; unit vectors, world frame).

    ``delta`` is the step δ (metres), ``max_steps`` the cap of one direction (steps of δ); ``workers``
    a pool (:class:`Workers`, or the engine's, whose context must be ``checker``) or a number of
    processes; ``config`` and ``dof`` (indices) are recorded in the result. Directions run in
    parallel, steps within one in order; ``done(j)`` is called as direction ``j``'s extent is
    collected (progress); with ``until_min``, ``done(-k)`` as step ``k`` of the lock-step search is.

    ``until_min`` (the planner's :func:`domain_min`): d_min only, directions in lock-step: step k
    (the tasks from k·δ, all directions in parallel) runs only when every direction converged at
    k − 1, so the evaluation stops at the first failure of any direction. The same d_min (the smallest
    extent is the first failure, minus δ) for 3^m − 1 tasks per step up to d_min instead of every
    direction's whole extent; the extents of the directions that did not fail are lower bounds
    (``lower_bound``). There ``search = "bisect"`` (beyond the thesis, ``[planning] domain_search``):
    steps 1, 2, 4, 8, … until one direction fails, then bisection between the last step where all
    converged and that one. Where every direction converges from each step up to its extent and from
    none beyond (the assumption under which the sweep stops at the first failure), it finds the same
    d_min with about 2 log2(d_min / δ) steps instead of d_min / δ. ``prior`` (bisect only, metres): a
    d_min expected near this one (the planner's: the same pair's 2-DoF domain, thesis Eq. 7.1), from
    which the search brackets d_min (:func:`_gallop`): under the same assumption the same d_min, in a
    few steps where the two are close; at or beyond the cap (``inf``): a d_min expected near the cap,
    bracketed from the cap down (:func:`_halving`): under the assumption the same d_min, in
    log2(cap / d_min) steps up to the bisection instead of log2(d_min / δ).
    """
    if delta <= 0:
        raise ValueError(f"delta must be positive, got {delta}")
    if search not in ("sweep", "bisect"):
        raise ValueError(f"unknown domain search {search!r}; expected sweep or bisect")
    t0 = time.perf_counter()
    own = isinstance(workers, int)  # else a pool (parallel.Workers, engine.RayWorkers) of ``checker``
    pool = Workers(checker, workers) if own else workers
    center, dirs = np.asarray(center_wMc, float), np.asarray(directions, float)
    try:
        if until_min:
            top_down = prior is not None and prior / delta >= max_steps
            steps = (None if prior is None or prior <= 0 else int(max_steps) if top_down
                     else int(round(prior / delta)))
            ext, tasks, iters, capped, reasons = _lock_step(checker, pool, center, dirs, float(delta),
                                                            int(max_steps), search, done, steps,
                                                            top_down=top_down)
        else:
            items = [(center, np.asarray(d, float), float(delta), int(max_steps)) for d in directions]
            out = pool.map(_sweep, items, done, on=checker)
            ext, capped, reasons = [o[0] for o in out], [o[3] for o in out], [o[4] for o in out]
            tasks, iters = sum(o[1] for o in out), sum(o[2] for o in out)
    finally:
        if own:
            pool.close()
    return DomainResult(ext, float(min(ext)), time.perf_counter() - t0, dirs, center, float(delta),
                        config, tuple(dof), tasks, iters, capped, reasons, lower_bound=until_min)


def domain_min(checker: NavigabilityChecker, center_wMc: np.ndarray, directions: np.ndarray,
               delta: float, max_steps: int = 200, workers: Workers | int = 1, config: str = "virtual",
               dof: tuple[int, ...] = (), search: str = "sweep",
               done: Callable[[int], None] | None = None, prior: float | None = None) -> DomainResult:
    """d_min only (:func:`convergence_domain` with ``until_min``): what the planner needs."""
    return convergence_domain(checker, center_wMc, directions, delta, max_steps, workers, config, dof,
                              done, until_min=True, search=search, prior=prior)


_CENTRE_TARGETS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
_SHARED_TARGETS: OrderedDict = OrderedDict()  # checker.target_key(centre) -> target, the last few
SHARED_TARGETS = 2


def centre_target(checker: NavigabilityChecker, center: np.ndarray):
    """``checker.target(center)``, kept in this process for the checker's last centre: every task of a
    lock-step search servoes to it, and a worker process builds it (and what its tasks add to it: the
    coarse levels' laws, the registration's reference spectra) once, not once per task. A checker
    with a ``target_key(center)`` (not None) shares it with the others of that key (the planner's
    2-DoF estimates and its own checker, whose targets at one centre are one)."""
    key = pose_key(center)
    hit = _CENTRE_TARGETS.get(checker)
    if hit is None or hit[0] != key:
        shared = getattr(checker, "target_key", None)
        k = None if shared is None else shared(center)
        target = None if k is None else _SHARED_TARGETS.get(k)
        if target is None:
            target = checker.target(center)
            if k is not None:
                _SHARED_TARGETS[k] = target
                while len(_SHARED_TARGETS) > SHARED_TARGETS:
                    _SHARED_TARGETS.popitem(last=False)
        hit = _CENTRE_TARGETS[checker] = (key, target)
    return hit[1]


def _step(checker: NavigabilityChecker, item) -> tuple[bool, int, str]:
    """One task of the lock-step search: ``item = (centre, start)``."""
    center, start = item
    v = checker.judge(start, centre_target(checker, center), center)
    return v.navigable, v.iterations, v.reason


def _gallop(probe: Callable[[int], list], prior: int, max_steps: int) -> tuple[int, int | None, list | None]:
    """The bisection's bracket from a ``prior`` step: probe it, then step away from it by 1, 2, 4, …
    steps (outwards where every direction converged there, inwards where one failed) until the
    verdict changes. ``(lo, hi, fail)``: every direction converged at step ``lo`` (0: none probed),
    one failed at ``hi`` (None: none did up to ``max_steps``) with the verdicts ``fail``."""
    out = probe(prior)
    ok = all(o[0] for o in out)
    lo, hi, fail = (prior, None, None) if ok else (0, prior, out)
    k, gap = prior, 1
    while True:
        k = min(k + gap, max_steps) if ok else k - gap
        if (ok and lo >= max_steps) or (not ok and k < 1):
            return lo, hi, fail
        out = probe(k)
        if all(o[0] for o in out):
            lo = k
            if not ok:
                return lo, hi, fail
        else:
            hi, fail = k, out
            if ok:
                return lo, hi, fail
        gap *= 2


def _halving(probe: Callable[[int], list], max_steps: int) -> tuple[int, int | None, list | None]:
    """The bisection's bracket from the cap down: probe ``max_steps``, then halve the step until every
    direction converges. ``(lo, hi, fail)`` as :func:`_gallop`'s."""
    k, hi, fail = max_steps, None, None
    while k >= 1:
        out = probe(k)
        if all(o[0] for o in out):
            return k, hi, fail
        hi, fail, k = k, out, k // 2
    return 0, hi, fail


# a direction a bisection's step did not run (another failed first there): it converged one step below
NOT_RUN = (True, 0, "not run (the step stopped at another direction's failure)")


def _lock_step(checker: NavigabilityChecker, pool, center: np.ndarray, dirs: np.ndarray, delta: float,
               max_steps: int, search: str, done: Callable[[int], None] | None = None,
               prior: int | None = None, top_down: bool = False
               ) -> tuple[list[float], int, int, list[bool], list[str]]:
    """The lock-step search of :func:`convergence_domain` (``until_min``): ``(extents, tasks,
    iterations, capped, reasons)``. ``prior`` (bisect only): a step near the expected d_min, which
    brackets it instead of the doubling from step 1 (:func:`_gallop`); ``top_down``: the prior is the
    cap, bracketed by halving (:func:`_halving`)."""
    centre_target(checker, center)  # built before the workers fork, which inherit it
    ext = [0.0] * len(dirs)
    capped, reasons = [True] * len(dirs), ["cap (max_extent_steps)"] * len(dirs)
    tasks = iters = 0
    # bisect: a step's directions run likeliest failure first (the one that failed last, then the
    # slowest to converge last time: nearest its extent), and the step stops at its first failure
    failed_last, slow = -1, [0] * len(dirs)
    stop = (lambda o: not o[0]) if search == "bisect" else None

    def probe(k: int) -> list[tuple[bool, int, str]]:
        """Every direction's verdict from step ``k``; with ``stop`` (bisect), a step stops at its
        first failure (its verdict is known), the directions after it not run (:data:`NOT_RUN`)."""
        nonlocal tasks, iters, failed_last
        order = list(range(len(dirs)))
        if stop is not None:
            order.sort(key=lambda j: (j != failed_last, -slow[j], j))
        items = []
        for j in order:
            start = center.copy()
            start[:3, 3] += k * delta * dirs[j]
            items.append((center, start))
        ran = pool.map(_step, items, on=checker, stop=stop)
        out = [NOT_RUN] * len(dirs)
        for j, o in zip(order, ran, strict=True):
            if o is not None:
                out[j] = o
                tasks += 1
                iters += o[1]
                if o[0]:
                    slow[j] = o[1]
                else:
                    failed_last = j
        if done is not None:
            done(-k)
        return out

    lo, hi, fail = 0, None, None  # all converged at lo; some direction failed at hi
    if search == "bisect" and top_down:
        lo, hi, fail = _halving(probe, max_steps)
    elif search == "bisect" and prior is not None and 1 <= prior <= max_steps:
        lo, hi, fail = _gallop(probe, prior, max_steps)
    else:
        if search == "sweep":
            steps = iter(range(1, max_steps + 1))
        else:
            doubling = [2 ** i for i in range(max_steps.bit_length()) if 2 ** i <= max_steps]
            steps = iter(doubling + ([max_steps] if doubling[-1] != max_steps else []))
        for k in steps:
            out = probe(k)
            if all(o[0] for o in out):
                lo = k
                continue
            hi, fail = k, out
            break
    while hi is not None and hi - lo > 1:  # bisect only: the sweep has hi = lo + 1
        mid = (lo + hi) // 2
        out = probe(mid)
        if all(o[0] for o in out):
            lo = mid
        else:
            hi, fail = mid, out
    for j in range(len(dirs)):
        ext[j] = lo * delta
        if fail is not None:
            capped[j] = False
            if fail[j][0] and fail[j] is not NOT_RUN:  # converged at hi too
                ext[j], reasons[j] = hi * delta, "converging (stopped at d_min)"
            else:
                reasons[j] = fail[j][2]
    return ext, tasks, iters, capped, reasons
