"""Photometric Teach & Repeat (PT&R, thesis ch. 3): straight-line visual memory, GZN repeat.

**Teach** (3.4.2, fig. 3.4). Between consecutive goal poses ``ξ_i, ξ_{i+1}`` (same orientation) the
straight line is sampled every ``Δ`` (``step``, metres) *from the last goal backwards*. At each
candidate pose a virtual image is rendered from the model and transformed to GZN (Eq. 3.2-3.3). The
candidate is kept as a desired feature when (the **selection criteria**)

* it is a goal pose, or
* with ``Ǐ*`` the last kept feature, the numerical derivative along the line of the cost
  ``C = ‖Ǐ - Ǐ*‖`` falls below ``ε_d``: ``(C_k - C_{k-1}) / Δ < ε_d``.

Walking away from ``Ǐ*`` the cost rises steeply inside the basin of ``Ǐ*`` and flattens where the
basin ends; the candidate where it flattens still converges to ``Ǐ*`` and becomes the next reference.
We use the root-mean-square form ``C = ‖Ǐ - Ǐ*‖ / √n`` over the ``n`` pixels valid in both images (the
thesis' norm divided by a constant), so that ``ε_d`` (per metre) does not depend on the image size.
The kept images are then stored in navigation order (first goal to last goal).

**Repeat** (3.4.3): hybrid servo navigation with the GZN scheme (Eq. 3.6), switching to the next
memory element when the per-pixel GZN cost falls below ``ε_e`` (the **update criteria**); a round trip
runs the memory forward, then reversed.

**Positioning experiments** (3.6.1): the two-threshold servo/hover switch. With the per-pixel cost
``C``: ``C ≤ ε_min`` hover (null twist, the robot's own stabilisation holds it), ``ε_min < C < ε_max``
servo (Eq. 3.6), ``C ≥ ε_max`` the task has failed.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from .camera import Camera
from .control import LawWrapper
from .features import FeatureSpec, normalize, pixel_cost, preprocess
from .geometry import matrix_to_pose, pose_error, pose_to_matrix
from .memory import SensoryMemory, camera_sensor, feature_info
from .outcome import Outcome
from .render import render
from .robots import RobotWrapper
from .scene import PlanarScene
from .servo import ServoSettings, Target, positioning_task


class TeachError(ValueError):
    """The goals cannot be taught (e.g. they do not share one orientation); names the goal index."""

    def __init__(self, index: int, reason: str) -> None:
        self.index, self.reason = index, reason
        super().__init__(f"goal {index}: {reason}")


# -- teach ----------------------------------------------------------------------------------------------


def line_candidates(wMa: np.ndarray, wMb: np.ndarray, step: float) -> list[np.ndarray]:
    """Candidate poses on the segment from ``wMb`` back to ``wMa`` every ``step`` metres.

    Returns 4x4 ``wMc`` in sampling order: ``wMb`` first, then ``wMb - k Δ u`` (orientation of
    ``wMb``), and ``wMa`` exactly last (the final interval may be shorter than ``step``).
    """
    pa, pb = wMa[:3, 3], wMb[:3, 3]
    length = float(np.linalg.norm(pb - pa))
    out = [np.array(wMb, dtype=float)]
    if length < 1e-12:
        return out
    u = (pa - pb) / length
    k = 1
    while k * step < length - 1e-9 * max(length, 1.0):
        M = np.array(wMb, dtype=float)
        M[:3, 3] = pb + k * step * u
        out.append(M)
        k += 1
    M = np.array(wMb, dtype=float)
    M[:3, 3] = pa
    out.append(M)
    return out


def rms_difference(spec: FeatureSpec, pre_a, mask_a, pre_b, mask_b) -> float:
    """``‖Ǐ_a - Ǐ_b‖ / √n`` with both features normalized over the ``n`` pixels valid in both.

    ``pre_*``/``mask_*`` are preprocessed (Gaussian-filtered for gzn) images and masks, ``(H, W)``.
    Returns ``inf`` when the images share no pixel.
    """
    both = (mask_a & mask_b).reshape(-1)
    n = int(both.sum())
    if n == 0:
        return float("inf")
    a, b = pre_a.reshape(-1), pre_b.reshape(-1)
    if spec.normalized:
        a, _, _ = normalize(a, both)
        b, _, _ = normalize(b, both)
    d = (a - b)[both].astype(np.float64)
    return float(np.sqrt(np.dot(d, d) / n))


@dataclass
class TeachResult:
    """Outcome of the teaching stage.

    ``memory`` is in navigation order. The per-candidate lists are in *sampling* order (last goal
    backwards, pair by pair): ``candidates`` (6-vectors), ``costs`` (C to the last kept feature),
    ``derivatives`` (dC/ds, per metre; NaN at a kept candidate) and ``kept`` (bool).
    """

    memory: SensoryMemory
    candidates: list[np.ndarray] = field(default_factory=list)
    costs: list[float] = field(default_factory=list)
    derivatives: list[float] = field(default_factory=list)
    kept: list[bool] = field(default_factory=list)
    seconds: float = 0.0

    def to_json(self) -> dict:
        m = self.memory
        return {
            "memory_size": len(m),
            "path_poses": [np.asarray(p).tolist() for p in m.poses],
            "seconds": self.seconds,
            "goal_indices": list(m.goal_indices),
            "candidates": len(self.candidates),
            "candidate_poses": [np.asarray(p).tolist() for p in self.candidates],
            "selection_costs": self.costs,
            "selection_derivatives": self.derivatives,
            "selected": self.kept,
        }


def check_goals(goals: Sequence[np.ndarray], tol: float = 1e-6) -> None:
    """PT&R goals share one orientation (3.4.2); raise :class:`TeachError` naming the first that does
    not."""
    if len(goals) < 2:
        raise TeachError(len(goals), "teach needs at least two goals")
    for i, g in enumerate(goals[1:], start=1):
        _, drot = pose_error(g, goals[0])
        if np.any(drot > tol):
            raise TeachError(i, f"orientation differs from goal 0 by {float(np.max(drot)):.3g} rad; "
                             "PT&R teaches straight lines at one orientation")


def teach(
    scene: PlanarScene,
    camera: Camera,
    goals: Sequence[np.ndarray],
    spec: FeatureSpec,
    step: float,
    eps_d: float,
    mission_digest: str = "",
    on_candidate: Callable[[int, float], None] | None = None,
) -> TeachResult:
    """Teaching stage: visual memory of the straight lines between ``goals`` (4x4 ``wMc``).

    Images are rendered from ``scene`` (the model) with ``camera``; the memory stores the rendered
    images (float32 ``(H, W)``, NaN = no data) so that the repeat stage builds the GZN targets and
    their interaction matrices from them. ``on_candidate(k, cost)`` is called after each candidate.
    """
    if not step > 0 or not np.isfinite(step):
        raise ValueError(f"step must be positive, got {step}")
    check_goals(goals)
    t0 = time.perf_counter()
    res = TeachResult(SensoryMemory([], [], camera_sensor(camera), feature_info(spec), mission_digest))
    kept_poses: list[np.ndarray] = []
    kept_images: list[np.ndarray] = []
    goal_kept: list[int] = []  # index in kept_* (sampling order) of each goal, last goal first
    ref = None  # (pre, mask) of the last kept image
    k = 0
    for i in range(len(goals) - 1, 0, -1):
        cands = line_candidates(goals[i - 1], goals[i], step)
        if i < len(goals) - 1:
            cands = cands[1:]  # goal i was the last candidate of the previous pair
        prev_cost, prev_pos = 0.0, None
        for j, wMc in enumerate(cands):
            img, mask = render(scene, camera, wMc)
            pre, pmask = preprocess(spec, img, mask)
            is_goal = ref is None or j == len(cands) - 1
            if ref is None:
                c, d = 0.0, float("nan")
            else:
                c = rms_difference(spec, pre, pmask, *ref)
                ds = float(np.linalg.norm(wMc[:3, 3] - prev_pos)) if prev_pos is not None else step
                d = (c - prev_cost) / max(ds, 1e-12)
            keep = is_goal or d < eps_d
            res.candidates.append(matrix_to_pose(wMc))
            res.costs.append(c)
            res.derivatives.append(float("nan") if keep else d)
            res.kept.append(bool(keep))
            if keep:
                kept_poses.append(matrix_to_pose(wMc))
                kept_images.append(img.astype(np.float32))
                if is_goal:
                    goal_kept.append(len(kept_poses) - 1)
                ref, prev_cost = (pre, pmask), 0.0
            else:
                prev_cost = c
            prev_pos = wMc[:3, 3].copy()
            if on_candidate is not None:
                on_candidate(k, c)
            k += 1
    n = len(kept_poses)
    res.memory.poses = kept_poses[::-1]
    res.memory.measurements = kept_images[::-1]
    res.memory.goal_indices = sorted(n - 1 - g for g in goal_kept)
    res.memory.info = {"system": "PT&R", "step_m": step, "eps_d": eps_d}
    res.seconds = time.perf_counter() - t0
    return res


def ground_pixel(camera: Camera, goals: Sequence[np.ndarray]) -> float:
    """Ground size (m) of one image pixel at the lowest goal (nadir view): ``z / sqrt(fx fy)``."""
    z = min(float(g[2, 3]) for g in goals)
    return z / float(np.sqrt(camera.fx * camera.fy))


def teach_parameters(camera: Camera, goals: Sequence[np.ndarray], step: float | None = None,
                     eps_slope: float | None = None, eps_slope_px: float = 0.02) -> tuple[float, float]:
    """The teach step Δ (m) and selection threshold ε_d (per metre) for a view, defaults scaled to it.

    ``step`` defaults to one ground pixel at the lowest goal, ``eps_slope`` to ``eps_slope_px`` (dC/ds per
    ground pixel of displacement, dimensionless) divided by that pixel, so that the memory has as
    many images whatever the altitude and camera: the thesis' per-metre values (Δ = 1 cm, ε_d of a
    few per metre) hold only at its bench scale, a 100 m line at 60 m would keep every candidate.
    """
    px = ground_pixel(camera, goals)
    return (float(step) if step is not None else px,
            float(eps_slope) if eps_slope is not None else float(eps_slope_px) / px)


def reversed_memory(memory: SensoryMemory) -> SensoryMemory:
    """The same visual path travelled backwards (the return leg of a round trip)."""
    n = len(memory)
    return dataclasses.replace(
        memory,
        poses=list(memory.poses[::-1]),
        measurements=list(memory.measurements[::-1]),
        experiences=None if memory.experiences is None else list(memory.experiences[::-1]),
        # the place test's floors are each element's own; the calibration is to the next element,
        # which the reversed path changes: computed again where it is needed
        lost_floors=None if memory.lost_floors is None else list(memory.lost_floors[::-1]),
        lost_calibration=None,
        goal_indices=sorted(n - 1 - g for g in memory.goal_indices),
        info=dict(memory.info, reversed=not memory.info.get("reversed", False)),
    )


# -- repeat ---------------------------------------------------------------------------------------------

# Thesis defaults. 3.5: "a null control input is sent to the robot each visual memory update during 20
# iterations" (against the 184 ms image latency). 3.6.1: the servo/hover thresholds were set to
# ε_min = 1.4e5 and ε_max = 2e5 in the thesis' cost units; only their ratio carries over to our
# per-pixel cost (``hover_servo(eps_min=None)``). The ``[ptr] eps_min`` default is lower: with the ratio
# the simulated quadrotor hovers until it has drifted most of a view (benchmarks/bench_ptr.py).
SETTLE_ITERATIONS = 20
HOVER_RATIO = 1.4e5 / 2e5  # ε_min / ε_max [dimensionless]


class _Settle(RobotWrapper):
    """Robot wrapper: after each memory update, send ``n`` null twists (thesis 3.5: 20 iterations at
    30 Hz against the image latency of the quadrotor). Forwards images and faults; no ground truth."""

    def __init__(self, robot, n: int) -> None:
        super().__init__(robot)
        self.n, self.left, self.index = int(n), 0, None

    def notify(self, index: int) -> None:
        if self.index is not None and index != self.index:
            self.left = self.n
        self.index = index

    def command(self, twist: np.ndarray, dt: float) -> None:
        if self.left > 0:
            self.left -= 1
            twist = np.zeros(6)
        self.robot.command(twist, dt)


def arrival_tolerance(camera: Camera, wMc: np.ndarray, fraction: float = 0.02) -> float:
    """Distance (m) within which a leg counts as arrived: ``fraction`` of the smaller side of the
    ground footprint at the goal's altitude (2 % of the view: a few pixels' worth of image shift)."""
    return fraction * min(camera.ground_footprint(float(wMc[2, 3])))


@dataclass
class RepeatResult:
    """The legs of a repeat (one, or two for a round trip) and their goals (4x4 ``wMc``)."""

    legs: list = field(default_factory=list)  # navigation.NavigationResult
    goals: list[np.ndarray] = field(default_factory=list)
    memory_poses: list[np.ndarray] = field(default_factory=list)
    tolerance: float = 0.0

    @property
    def reached_goal(self) -> bool:
        return len(self.legs) == len(self.goals) and all(leg.reached_goal for leg in self.legs)

    @property
    def completed(self) -> bool:
        """Every leg completed its memory."""
        return len(self.legs) == len(self.goals) and all(leg.completed for leg in self.legs)

    def views(self) -> dict[int, np.ndarray]:
        """The views where the memory's elements were accepted (``learn``), by the memory's own
        index: the first leg's, then the way back's where the first leg kept none."""
        n = len(self.memory_poses)
        out = dict(self.legs[0].views) if self.legs else {}
        for i, v in (self.legs[1].views.items() if len(self.legs) > 1 else ()):
            out.setdefault(n - 1 - i, v)
        return out

    def to_json(self) -> dict:
        """navigation.json: the keys of ``navigate`` for the whole repeat, plus ``legs``."""
        legs = self.legs
        last = legs[-1]
        out = last.to_json()
        trajectory, costs, vnorms, index, switches = [], [], [], [], []
        n_iter = 0
        n = len(self.memory_poses)
        for k, leg in enumerate(legs):
            trajectory += [np.asarray(p).tolist() for p in (leg.trajectory if k == 0 else leg.trajectory[1:])]
            costs += [float(c) for c in leg.costs]
            vnorms += [float(v) for v in leg.velocity_norms]
            # memory_index in the numbering of the forward memory (the back leg runs it reversed)
            index += [int(i) if k % 2 == 0 else n - 1 - int(i) for i in leg.memory_index]
            switches += [n_iter + int(i) for i in leg.switch_iterations]
            n_iter += leg.iterations
        failed = next((leg for leg in legs if not leg.reached_goal), None)
        not_started = {"reached_goal": False, "final_position_error_m": None, "reason": "not started",
                       "outcome": Outcome.NOT_STARTED.value}
        dist = [leg.distance_travelled for leg in legs]
        out.update({
            "reached_goal": self.reached_goal,
            "reason": (failed or last).reason,
            "outcome": (failed or last).outcome.value,
            "memory_updates": int(sum(leg.memory_updates for leg in legs)),
            "iterations": int(n_iter),
            "trajectory": trajectory,
            "seconds": float(sum(leg.seconds for leg in legs)),
            "robot_time_s": float(sum(leg.time_s for leg in legs)),
            "costs": costs,
            "velocity_norms": vnorms,
            "memory_index": index,
            "switch_iterations": switches,
            "memory_poses": [np.asarray(p).tolist() for p in self.memory_poses],
            "goal_poses": [matrix_to_pose(g).tolist() for g in self.goals],
            "distance_travelled_m": None if None in dist else float(sum(dist)),
            "arrival_tolerance_m": self.tolerance,
            "legs": [
                {"reached_goal": bool(leg.reached_goal), "final_position_error_m": leg.final_position_error,
                 "reason": leg.reason, "outcome": leg.outcome.value, "iterations": int(leg.iterations),
                 "memory_updates": int(leg.memory_updates)}
                for leg in legs
            ] + [dict(not_started) for _ in range(len(self.goals) - len(legs))],
        })
        return out


def repeat(
    robot,
    memory: SensoryMemory,
    camera: Camera,
    settings: ServoSettings,
    eps_e: float,
    *,
    round_trip: bool = False,
    truth: Callable[[], np.ndarray] | None = None,
    settle_iterations: int = SETTLE_ITERATIONS,
    tolerance: float | None = None,
    max_iterations: int | None = None,
    on_element: Callable[[int, int], None] | None = None,
    floor_patience: int | None = None,
    learn: bool = False,
) -> RepeatResult:
    """Repeat stage: hybrid GZN servo navigation through ``memory`` with the update criterion: the
    robot servos to element ``l`` until its per-pixel GZN cost (``e·e / n``, GZN units²) falls below
    ``eps_e``, then to ``l + 1``;
    the leg ends when the last element meets it (``settings.eps_t`` bounds each element).

    ``round_trip`` adds the return leg through the reversed memory, from wherever the first leg ended.
    ``truth`` (ground truth, the logger only) gives each leg's final error to its goal (the memory's
    last element; the first one on the way back) and ``reached_goal`` = memory completed and final
    error below ``tolerance`` (default :func:`arrival_tolerance`). The legs run only on images.
    ``on_element(leg, index)`` is called on every iteration with the current memory element (progress).
    ``floor_patience`` (``[ptr] floor_patience``): also update once the element's cost has stopped
    falling for that many images, so that a world that is not the model (the cost never gets under
    ``eps_e``) still moves on (see :func:`~servonav.navigation.hybrid_servo_navigation`).
    ``learn``: each leg keeps the views where its elements were accepted (:meth:`RepeatResult.views`).
    """
    from .navigation import evaluate_arrival, hybrid_servo_navigation

    # The update criterion alone moves memory access on (3.4.3): no ‖u‖ < ε_v stop, which far from an
    # element (small Gauss-Newton steps on the cost plateau) would switch before the robot got there.
    settings = dataclasses.replace(settings, eps_v=0.0)
    memories = [memory, reversed_memory(memory)] if round_trip else [memory]
    goals = [pose_to_matrix(m.poses[-1]) for m in memories]
    tol = arrival_tolerance(camera, goals[0]) if tolerance is None else tolerance
    res = RepeatResult(goals=goals, memory_poses=list(memory.poses), tolerance=tol)
    for leg_index, (mem, goal) in enumerate(zip(memories, goals, strict=True)):
        bot = _Settle(robot, settle_iterations)

        def tick(k, i, c, u, bot=bot, leg_index=leg_index):
            bot.notify(i)
            if on_element is not None:
                on_element(leg_index, i)

        leg = hybrid_servo_navigation(
            bot, mem, camera, settings, switching="error", eps_e=eps_e, truth=truth, goal_wMc=goal,
            max_iterations=max_iterations, on_iteration=tick,
            # the settle null commands hold the robot still: they do not count towards the floor
            floor_patience=floor_patience and floor_patience + settle_iterations, learn=learn,
        )
        if truth is not None:
            evaluate_arrival(leg, tol)
        res.legs.append(leg)
        if not leg.completed:
            break
    return res


# -- positioning experiments (3.6.1): the two-threshold servo/hover switch -----------------------------


class HoverSwitch(LawWrapper):
    """Control-law wrapper for the servo/hover switch (a :class:`~servonav.control.LawWrapper`).

    With the per-pixel cost ``C = e·e / n`` (:func:`~servonav.features.pixel_cost`): ``C ≤ eps_min``
    → null twist (hovering mode); ``eps_min < C < eps_max`` → the GZN law (servoing mode);
    ``C ≥ eps_max`` → null twist and ``failure`` set (the task has failed). ``servo=False`` never
    servos (pure hover, the drift baseline). ``modes`` logs ``"hover"``/``"servo"``/``"failed"`` per image.
    """

    def __init__(self, law, eps_min: float, eps_max: float, servo: bool = True) -> None:
        if not 0 < eps_min < eps_max:
            raise ValueError(f"need 0 < eps_min < eps_max, got {eps_min}, {eps_max}")
        super().__init__(law)
        self.eps_min, self.eps_max, self.servo = eps_min, eps_max, servo
        self.failure: str | None = None
        self.modes: list[str] = []

    def velocity(self, e: np.ndarray, valid: np.ndarray | None = None) -> np.ndarray:
        c = pixel_cost(e, int(valid.sum()) if valid is not None else self.n_support)
        if c >= self.eps_max:
            self.modes.append("failed")
            self.failure = self.failure or f"cost {c:.3g} >= eps_max {self.eps_max:.3g}"
            return np.zeros(6)
        if c <= self.eps_min or not self.servo:
            self.modes.append("hover")
            return np.zeros(6)
        self.modes.append("servo")
        return self.base.velocity(e, valid)


class _Guarded(RobotWrapper):
    """Robot wrapper that reports the switch's failure as a fault (ends the one servo loop)."""

    def __init__(self, robot, switch: HoverSwitch) -> None:
        super().__init__(robot)
        self.switch = switch

    @property
    def fault(self) -> str | None:
        return self.switch.failure or getattr(self.robot, "fault", None)


@dataclass
class HoverServoResult:
    """Outcome of a servo/hover positioning experiment; lists are per iteration."""

    failed: bool
    reason: str
    iterations: int
    costs: list[float]
    modes: list[str]
    position_errors: list[float]  # true distance (m) to the desired pose (logger)
    seconds: float
    time_s: float

    @property
    def servo_fraction(self) -> float:
        return self.modes.count("servo") / max(len(self.modes), 1)

    @property
    def max_error(self) -> float:
        return max(self.position_errors) if self.position_errors else float("nan")

    @property
    def final_error(self) -> float:
        return self.position_errors[-1] if self.position_errors else float("nan")

    def to_json(self) -> dict:
        return {"failed": self.failed, "reason": self.reason, "iterations": self.iterations,
                "costs": self.costs, "modes": self.modes, "position_errors_m": self.position_errors,
                "seconds": self.seconds, "robot_time_s": self.time_s,
                "servo_fraction": self.servo_fraction, "max_error_m": self.max_error,
                "final_error_m": self.final_error}


def hover_servo(
    robot,
    target: Target,
    settings: ServoSettings,
    eps_min: float | None,
    eps_max: float,
    iterations: int,
    truth: Callable[[], np.ndarray],
    goal_wMc: np.ndarray,
    servo: bool = True,
) -> HoverServoResult:
    """Hold ``robot`` over ``target`` for ``iterations`` images with the servo/hover switch (3.6.1).

    Runs the one positioning-task loop with the :class:`HoverSwitch` law; it ends early only when the
    cost reaches ``eps_max`` (failed) or the robot faults. ``truth`` is read by the logger only.
    ``eps_min=None`` takes the thesis' ratio, :data:`HOVER_RATIO` × ``eps_max``. Both thresholds
    are per-pixel costs ``e·e / n`` [feature units²: GZN units² for PT&R's feature]; ``iterations``
    [images].
    """
    eps_min = HOVER_RATIO * eps_max if eps_min is None else eps_min
    st = dataclasses.replace(settings, eps_t=int(iterations), eps_d=0.0, stall=0.0, patience=10**9,
                             min_overlap=0.0, levels=1)
    switch = HoverSwitch(target.law(st), eps_min, eps_max, servo)
    errors: list[float] = []

    def log(k, c, u):
        errors.append(float(pose_error(truth(), goal_wMc)[0]))

    r = positioning_task(_Guarded(robot, switch), target, st, "evaluation", goal_wMc, truth,
                         law=switch, on_iteration=log)
    failed = switch.failure is not None or r.outcome is not Outcome.BUDGET  # held all the iterations
    reason = switch.failure or ("held for the whole experiment" if not failed else r.reason)
    return HoverServoResult(failed, reason, r.iterations, [float(c) for c in r.costs], switch.modes,
                            errors, r.seconds, r.iterations * st.dt)
