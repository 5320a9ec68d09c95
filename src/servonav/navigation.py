"""SNA navigation stage (thesis ch. 4.4.2): sensory-memory access + hybrid servo navigation.

The robot servos to memory element ``l`` with the one positioning-task loop of :mod:`servonav.servo`
(hybrid configuration, Eq. 4.1 / 5.4: current image from the robot's camera, desired feature from the
memory, rendered from the model) and *memory access* decides when to move on to ``l + 1``:

* ``"velocity"`` — the thesis' criterion (Eq. 4.5): switch when ``‖u‖ < ε_v``; the mission is complete
  when the last element satisfies it. The robot stops at every element (an open problem, ch. 8).
* ``"error"`` — PT&R's update criterion (ch. 3): switch when the per-pixel feature cost falls below
  ``eps_e`` (the last element still ends on ``‖u‖ < ε_v`` or on ``eps_e``).
* ``"cost"`` — beyond the thesis, a look-ahead switch that keeps the robot moving: on every image the
  cost to the *next* element is also computed, and the task switches as soon as
  ``cost(current) < ρ · cost(next)`` (ρ = :data:`COST_RATIO`), i.e. when the robot is well inside the
  current element's basin but still moving; the command of that iteration is executed.
* ``"blend"`` — the same look-ahead with a continuous command: ``u = (1 − α) u_l + α u_{l+1}`` with α
  rising from 0 at ``cost(current) = ρ_hi · cost(next)`` to 1 at ``ρ_lo · cost(next)`` where the switch
  happens, so the velocity has no jump at the switch.

Only the memory, the sensor model and the robot's measurements drive the robot: the true pose is read
only through ``truth`` for the log (trajectory, distance travelled, final error). The stage serves every
SNA sensor through :class:`NavigationSensor` (the camera of PNS and PT&R, the range-beam array): the
sensor makes each element's target (:class:`~servonav.servo.ServoTarget`: its error and interaction
matrix from a measurement) and says whether it has a calibrated lost check.
"""

from __future__ import annotations

import dataclasses
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import ClassVar, Protocol

import numpy as np

from .camera import Camera
from .control import LawWrapper, SingularTask, VelocityLaw
from .errors import MissionWarning, Terminated
from .experiences import choose
from .features import pixel_cost
from .geometry import matrix_to_pose, pose_error, pose_to_matrix
from .lost import (
    LOST_CONTRAST,
    LOST_RATIO,
    PLACE_APART_PX,
    arrival,
    found_here,
    lost_verdict,
    neighbour_costs,
    refused,
)
from .memory import SensoryMemory
from .outcome import Outcome, element_text
from .registration import SCALE_HYPOTHESES, bootstrap_gate
from .robots import FrameTap, Odometry, altitude, gravity_direction
from .servo import (
    GRAVITY,
    LEVEL_PX,
    Robot,
    ServoResult,
    ServoSettings,
    ServoTarget,
    Target,
    attitude_retry,
    bootstrap_twist,
    hop_settings,
    positioning_task,
    prepare_registrations,
    sensor_holds,
    without_tilt,
)

SWITCHING = ("velocity", "error", "cost", "blend")
COST_RATIO = 0.1  # "cost": switch when cost(current) < COST_RATIO * cost(next) [dimensionless]
BLEND_RATIOS = (0.15, 0.05)  # "blend": α = 0 at ρ_hi, 1 at ρ_lo (switch); ρ: cost ratio [dimensionless]
# The altitude check: an element's task may change the depth by the plan's change plus this fraction
# of the element's depth, the scale range the bootstrap considers (registration.SCALE_HYPOTHESES).
ALTITUDE_TOLERANCE = max(SCALE_HYPOTHESES) - 1.0


@dataclass
class NavigationResult:
    """Outcome of a navigation through a sensory memory. Per-iteration lists are aligned.

    ``trajectory`` holds the true camera poses (6-vectors) at the start of every iteration plus the
    final one (empty without ``truth``); ``final_position_error`` is the distance (m) of the final
    true position to ``goal_wMc`` (None without both).
    """

    reached_goal: bool
    reason: str
    iterations: int = 0
    outcome: Outcome = Outcome.NOT_STARTED  # how it ended; for a failed element, that task's outcome
    memory_updates: int = 0
    switch_iterations: list[int] = field(default_factory=list)
    costs: list[float] = field(default_factory=list)
    velocity_norms: list[float] = field(default_factory=list)
    memory_index: list[int] = field(default_factory=list)
    trajectory: list[np.ndarray] = field(default_factory=list)
    final_wMc: np.ndarray | None = None
    final_position_error: float | None = None
    final_rotation_error: float | None = None
    seconds: float = 0.0
    distance_travelled: float | None = None
    completed: bool = False  # memory access reached the end of the memory (no ground truth needed)
    switching: str = "velocity"
    time_s: float = 0.0  # robot time (iterations x dt, or the robot's own clock)
    memory_poses: list[np.ndarray] = field(default_factory=list)
    goal_poses: list[np.ndarray] = field(default_factory=list)
    neighbour_ratios: list[float | None] = field(default_factory=list)  # the lost check, per element
    place_contrasts: list[float | None] = field(default_factory=list)  # calibrated lost check, per element
    place_correlations: list[float | None] = field(default_factory=list)  # the place test: α, per element
    place_floors: list[float | None] = field(default_factory=list)  # ... and its unrelated-place floor
    arrival_gap: float | None = None  # the arrival check at the last element (None: not made)
    arrival_psr: float | None = None  # ... the significance (psr) of the goal image's registration
    recoveries: list[str] = field(default_factory=list)  # lost alarms the bootstrap recovered from
    final_registration: dict | None = None  # the last element's final registration (servo.py), if run
    lost_overrides: list[str] = field(default_factory=list)  # lost alarms the element's image overruled
    restarts: list[str] = field(default_factory=list)  # elements' final-registration restarts (servo.py)
    experience_choices: list[dict] = field(default_factory=list)  # learned memories: each element's image
    views: dict[int, np.ndarray] = field(default_factory=dict, repr=False)  # learn: where accepted

    @property
    def mean_speed(self) -> float | None:
        """Mean speed over the mission (m/s of robot time), from the logged trajectory."""
        if self.distance_travelled is None or self.time_s <= 0:
            return None
        return self.distance_travelled / self.time_s

    def to_json(self) -> dict:
        def vec(p):
            return np.asarray(p, dtype=float).tolist()

        return {
            "reached_goal": bool(self.reached_goal),
            "completed": bool(self.completed),
            "reason": self.reason,
            "outcome": self.outcome.value,
            "final_pose": None if self.final_wMc is None else vec(matrix_to_pose(self.final_wMc)),
            "final_position_error_m": self.final_position_error,
            "final_rotation_error_rad": self.final_rotation_error,
            "memory_updates": int(self.memory_updates),
            "iterations": int(self.iterations),
            "trajectory": [vec(p) for p in self.trajectory],
            "seconds": self.seconds,
            "robot_time_s": self.time_s,
            "mean_speed_m_s": self.mean_speed,
            "costs": [float(c) for c in self.costs],
            "velocity_norms": [float(v) for v in self.velocity_norms],
            "memory_index": [int(i) for i in self.memory_index],
            "switch_iterations": [int(i) for i in self.switch_iterations],
            "memory_poses": [vec(p) for p in self.memory_poses],
            "goal_poses": [vec(p) for p in self.goal_poses],
            "distance_travelled_m": self.distance_travelled,
            "switching": self.switching,
            "neighbour_ratios": [None if r is None else float(r) for r in self.neighbour_ratios],
            "place_contrasts": [None if r is None else float(r) for r in self.place_contrasts],
            "place_correlations": [None if r is None else float(r) for r in self.place_correlations],
            "place_floors": [None if r is None else float(r) for r in self.place_floors],
            "arrival_gap": self.arrival_gap,
            "arrival_psr": self.arrival_psr,
            "recoveries": list(self.recoveries),
            "final_registration": self.final_registration,
            "lost_overrides": list(self.lost_overrides),
            "restarts": list(self.restarts),
        } | ({"experience_choices": list(self.experience_choices)} if self.experience_choices else {})


class _LookAhead(LawWrapper):
    """A control law for element ``l`` that also measures the cost to element ``l + 1``.

    A :class:`~servonav.control.LawWrapper` of element ``l``'s law, so that the one positioning-task
    loop runs it; ``ratio`` = cost(current) / cost(next) of the last image (per-pixel costs,
    :func:`~servonav.features.pixel_cost`) and, with ``blend``, the command mixes both laws (see the
    module doc)."""

    def __init__(self, cur: Target, nxt: Target, settings: ServoSettings, tap: FrameTap, blend: bool):
        super().__init__(cur.law(settings))
        self.next, self.tap, self.blend = nxt, tap, blend
        try:
            self.next_law = nxt.law(settings)
        except SingularTask:
            self.next_law = None
        self.ratio = np.inf

    def velocity(self, e: np.ndarray, valid: np.ndarray | None = None) -> np.ndarray:
        u = self.base.velocity(e, valid)
        self.ratio = np.inf
        if self.next_law is None or self.tap.frame is None:
            return u
        c_cur = pixel_cost(e, int(valid.sum()) if valid is not None else self.n_support)
        e_n, common = self.next.error(*self.tap.frame)
        n_next = int(common.sum())
        if n_next < 0.5 * self.next_law.n_support:
            return u
        self.ratio = c_cur / max(pixel_cost(e_n, n_next), 1e-30)
        if not self.blend:
            return u
        hi, lo = BLEND_RATIOS
        alpha = float(np.clip((hi - self.ratio) / (hi - lo), 0.0, 1.0))
        if alpha <= 0.0:
            return u
        try:
            u_next = self.next_law.velocity(e_n, common if n_next < self.next_law.n_support else None)
        except SingularTask:
            return u
        return (1.0 - alpha) * u + alpha * u_next


Stop = Callable[[int, float, np.ndarray], "str | None"]


class MemoryAccess(Protocol):
    """Sensory-memory access (thesis 4.4.2): how the task of element ``l`` ends so that ``l + 1``
    starts. ``name`` is its ``[servo] switching`` value. ``task(cur, nxt, settings, tap)`` returns the
    control law of element ``l``'s task (None: the target's own) and ``stop(k, cost, u) -> reason |
    None``, which ends the task early as a success (None: only the task's own ‖u‖ < ε_v); ``nxt`` is
    element ``l + 1``'s target (None at the last element); ``tap`` holds the robot's last frame.
    ``lost_check``: whether the lost check applies where an element's task ends (it needs the robot
    to have settled on the element)."""

    name: str
    lost_check: bool

    def task(self, cur: ServoTarget, nxt: ServoTarget | None, settings: ServoSettings,
             tap: FrameTap) -> tuple[VelocityLaw | None, Stop | None]:
        """``(law, stop)`` of element ``l``'s task (see the class doc)."""


@dataclass(frozen=True)
class VelocitySwitch:
    """The thesis' criterion (Eq. 4.5): the task of each element runs to ‖u‖ < ε_v."""

    name: ClassVar[str] = "velocity"
    lost_check: ClassVar[bool] = True

    def task(self, cur, nxt, settings, tap):
        """The target's own law, no early stop: the task ends on ‖u‖ < ε_v [m/s, rad/s]."""
        return None, None


@dataclass
class ErrorSwitch:
    """PT&R's update criterion: switch when the per-pixel feature cost falls below ``eps_e``
    (feature units², :func:`~servonav.features.pixel_cost`), or, with ``floor_patience``
    [images], on the element's own cost floor (see :func:`hybrid_servo_navigation`); ``floors``
    holds the floors met so far, over the elements of one navigation."""

    eps_e: float
    floor_patience: int | None = None
    floors: list[float] = field(default_factory=list)
    name: ClassVar[str] = "error"

    @property
    def lost_check(self) -> bool:
        """The lost check applies where an element ended on its cost floor (the robot settled)."""
        return bool(self.floor_patience)

    def task(self, cur, nxt, settings, tap):
        """The target's own law; stop on cost < ``eps_e`` [feature units²] or the cost floor."""
        return None, _update_criterion(self.eps_e, self.floor_patience, self.floors)


@dataclass(frozen=True)
class LookAheadSwitch:
    """Ours: switch when ``cost(current) < ρ · cost(next)`` (``"cost"``, ρ = :data:`COST_RATIO`),
    or blend the two commands on the way there (``"blend"``, :data:`BLEND_RATIOS`)."""

    blend: bool = False
    lost_check: ClassVar[bool] = False

    @property
    def name(self) -> str:
        """``"blend"`` or ``"cost"``."""
        return "blend" if self.blend else "cost"

    def task(self, cur, nxt, settings, tap):
        """The look-ahead law of ``cur`` against ``nxt``; stop on the cost ratio [dimensionless]."""
        if nxt is None:
            return None, None
        try:
            law = _LookAhead(cur, nxt, settings, tap, self.blend)
        except SingularTask:
            return None, None  # positioning_task reports the singular element
        ratio = BLEND_RATIOS[1] if self.blend else COST_RATIO

        def stop(k, c, u):
            return "look-ahead switch" if law.ratio < ratio else None

        return law, stop


def memory_access(switching: str, eps_e: float | None = None,
                  floor_patience: int | None = None) -> MemoryAccess:
    """The criterion named ``switching`` (one of :data:`SWITCHING`); ``"error"`` needs ``eps_e``
    (and takes ``floor_patience``)."""
    if switching not in SWITCHING:
        raise ValueError(f"unknown switching criterion {switching!r}; expected one of {SWITCHING}")
    if switching == "error":
        if eps_e is None:
            raise ValueError('switching="error" needs eps_e (the per-pixel feature cost threshold)')
        return ErrorSwitch(eps_e, floor_patience)
    if switching == "velocity":
        return VelocitySwitch()
    return LookAheadSwitch(blend=switching == "blend")


class NavigationSensor(Protocol):
    """What the navigation stage needs of the sensor a memory was made with (the SNA sensor models
    implement it: :class:`~servonav.sensors.plane_camera.CameraSensor`,
    :class:`~servonav.sensors.altimeter.RangeProfileSensor`).

    ``target(settings, measurement, mask, wMc)``: the :class:`~servonav.servo.ServoTarget` of a
    measurement taken at ``wMc`` (4x4, sensor in the world). ``lost_targets(memory, settings)``: the
    ``k -> target`` of the calibrated lost check (:func:`lost_targets`), or None where the sensor has
    none (then the uncalibrated neighbour-cost ratio applies)."""

    def target(self, settings: ServoSettings, measurement: np.ndarray, mask: np.ndarray,
               wMc: np.ndarray) -> ServoTarget:
        """The target of ``measurement`` (with its valid ``mask``) taken at ``wMc`` (4, 4)."""

    def lost_targets(self, memory: SensoryMemory, settings: ServoSettings
                     ) -> Callable[[int], Target] | None:
        """``k -> target`` of the calibrated lost check, or None."""


def navigation_sensor(sensor: NavigationSensor | Camera) -> NavigationSensor:
    """``sensor`` itself, or for a bare :class:`~servonav.camera.Camera` the PNS camera sensor of it
    (targets of given images; no scene needed)."""
    if isinstance(sensor, Camera):
        from .sensors.plane_camera import CameraSensor

        return CameraSensor(None, sensor)
    return sensor


def memory_targets(
    memory: SensoryMemory,
    sensor: NavigationSensor | Camera,
    settings: ServoSettings,
) -> Callable[[int], ServoTarget]:
    """Lazy, cached ``k -> target`` of memory element ``k`` (feature + interaction matrix, and the
    reference half of its final registration: :func:`~servonav.servo.prepare_registrations`), made by
    ``sensor`` from the element's measurement and pose (for a camera: the image with the plane depth
    at the memory pose, the pose it was rendered from)."""
    cache: dict[int, ServoTarget] = {}
    sensor = navigation_sensor(sensor)

    def get(k: int) -> ServoTarget:
        if k not in cache:
            meas = np.asarray(memory.measurements[k], dtype=np.float32)
            cache[k] = prepare_registrations(
                sensor.target(settings, meas, np.isfinite(meas), pose_to_matrix(memory.poses[k])), settings)
            for old in [i for i in cache if i < k - 1]:  # keep memory use bounded on long missions
                del cache[old]
        return cache[k]

    return get


def hybrid_servo_navigation(
    robot: Robot,
    memory: SensoryMemory,
    sensor: NavigationSensor | Camera,
    settings: ServoSettings,
    *,
    switching: str | MemoryAccess = "velocity",
    eps_e: float | None = None,
    truth: Callable[[], np.ndarray] | None = None,
    goal_wMc: np.ndarray | None = None,
    max_iterations: int | None = None,
    on_iteration: Callable[[int, int, float, np.ndarray], None] | None = None,
    start_index: int = 0,
    lost_ratio: float | None = LOST_RATIO,
    lost_contrast: float = LOST_CONTRAST,
    floor_patience: int | None = None,
    altitude_tolerance: float | None = ALTITUDE_TOLERANCE,
    level_px: float | None = LEVEL_PX,
    learn: bool = False,
) -> NavigationResult:
    """Drive ``robot`` through ``memory`` (hybrid servo navigation with memory access).

    Args:
        robot: ``image() -> (img, mask) | None``, ``command(twist (6,), dt)``, optional ``fault``.
        memory: the sensory memory; element ``k`` = image rendered from the model at ``memory.poses[k]``.
        sensor: the sensor model the memory was made with (:class:`NavigationSensor`; a
            :class:`~servonav.camera.Camera` for a camera memory): it makes the elements' targets.
        settings: servo settings; ``eps_t`` bounds each element's task, ``eps_v`` is ε_v of Eq. 4.5.
        switching: memory-access criterion: a :class:`MemoryAccess`, or the name of one of
            :data:`SWITCHING` (see the module doc; :func:`memory_access`).
        eps_e: per-pixel cost threshold of the ``"error"`` criterion given by name (needed there).
        floor_patience: ``"error"`` criterion given by name, beyond the thesis: also move on once the
            element's cost has not fallen by 2 % below its best for this many images (the element's
            own floor: a world that is not the model never gets under an absolute ``eps_e``),
            provided that floor is at most ``FLOOR_RISE`` (3) times the lowest floor met so far (a
            plateau far above it is the robot stuck outside the element's basin, not at the
            element), and the lost check then applies as with the ``velocity`` switching; None: off.
        truth: ``() -> wMc`` ground truth, for the log only (trajectory, distance, final error).
        goal_wMc: the last goal, to report the final error (with ``truth``).
        max_iterations: bound on the iterations of the whole mission (default ``eps_t`` per element).
        on_iteration: ``(iteration, memory_index, cost, u)`` after every iteration.
        start_index: first memory element to servo to.
        lost_ratio: the *lost* check (beyond the thesis; None disables it): when an element's task
            converges, the cost of the last image to that element must be under ``lost_ratio`` times its
            cost to the next element (the previous one for the last element). A robot that stopped in a
            false minimum far from the path sees both as unrelated images (ratio near 1) and the mission
            ends as lost instead of reporting a false completion. Applied with the thesis' ``velocity``
            switching, when the neighbour lies at least half the median element spacing away, and only
            where the memory has no calibration (non-normalized features).
        lost_contrast: the *calibrated* lost check, used instead of ``lost_ratio`` for ZN/GZN
            camera memories: :func:`place_contrast` of the last image, on the coarse
            :func:`lost_level`, must reach ``lost_contrast``. Its calibration, the model's own cost
            between each element and its neighbour on that level, comes from the
            memory manifest (``lost_calibration``, written at planning time) or, for an older memory,
            from the memory's images (the same computation). A robot correctly at an element of a
            world that changed since the model sees the neighbour as much more different than the
            element, as the model predicts (contrast near 1) even when both costs are high; in a false
            minimum it sees both alike (contrast near 0).
            Where the memory holds the place test's floors (``lost_floors``, written at planning
            time: :func:`place_floors`), the **place test** decides instead: the last image's
            correlation ``α`` with element ``k`` on that level must exceed the highest correlation
            element ``k`` has with unrelated places of the model, and the image must be nearer
            element ``k`` than its neighbour. It needs no model of how the world
            changed: a model from another date lowers the place contrast of a robot that is where it
            should be (the change is shared by overlapping views), but leaves its correlation with
            the element well above that of an unrelated place (bench_crossdate).
            With the lost check on, the last element also gets the **arrival check** (image
            sensors): the goal image searched over every shift of the last image
            (:func:`~servonav.registration.feature_search` with the servo's feature and with
            :data:`ARRIVAL_FEATURE`, MIND; the one whose peak is the more significant; on pyramid
            levels at most :data:`ARRIVAL_WIDTH` pixels wide) must not align
            :data:`ARRIVAL_GAP` standard deviations of the correlation surface better elsewhere
            than where the robot stands. The place test compares coarse images at zero shift, so a
            robot a quarter of the view off the goal can still pass it; a robot at the goal is the
            surface's peak (gap 0). Where the last task's final registration (``final_registration``)
            found the goal image beyond ``final_registration_px`` and no restart took the robot there
            (refused), the robot is not at the goal either (NAIP cross-date, bench_crossdate's
            chains and 2-, 4- and 6-DoF missions: 1 of 95 completions, the one 16.7 m off).
            Any of these alarms is **overruled** when the element's image is registered where the
            robot stands (:func:`~servonav.lost.found_here`: the search of the arrival check, its more
            significant
            peak within :data:`HERE_PX` of zero shift at a peak-to-sidelobe ratio of at least
            :data:`HERE_PSR`; logged in ``lost_overrides``): across dates a robot at its element can
            correlate with it less than an unrelated place of the model does (NAIP, bench_crossdate
            chains: 12 -> 13 of 18 reached, false completions unchanged).
            With ``settings.bootstrap``, a lost alarm first gets one **recovery** per element: the
            bootstrap's registration of the element's image from the last image, under its gate
            but without the hop bound (the robot may have wandered off during the task), moves the
            robot and the element's task runs again; the lost check then decides again (logged in
            ``recoveries``).
        altitude_tolerance: the **altitude check** (beyond the thesis; None disables it), with the
            lost check and ``settings.bootstrap`` on (whose scale range it takes), where the task
            controls vz: the robot's own commands are integrated
            (:class:`~servonav.robots.Odometry`, never a position in the world) and an element whose
            task, from where the robot was when the element's first task started, moved the camera
            along the optical axis of the mission's start (a nadir view, as the memory's) by more
            than the plan's change in altitude to that element plus ``altitude_tolerance`` times its
            depth is called lost: it converged at another scale,
            where an image of the whole region seen from higher up can pass the place test
            (NAIP cross-date, 4 DoF: a mission completed 237 m off its goal, 146 m above it).
            Such an alarm gets the recovery too, but no override.
        level_px: the robot's **sensor holds** (beyond the thesis; None disables them;
            :func:`~servonav.servo.sensor_holds`): where the robot has an altimeter
            (``altitude()``) a task without roll and pitch starts at the element's height and
            servoes without vz; where it has an IMU (``gravity_direction()``) too, each 6-DoF
            element's task starts levelled to the element's attitude and servoes x, y and yaw only
            (moves beyond ``level_px`` pixels' worth logged in ``recoveries``). Across dates a
            6-DoF task trades tilt for translation and its height is weakly observable, which no
            image test sees. Otherwise the **attitude hold** (:func:`~servonav.servo.level_twist`)
            takes gravity from the IMU, else, with the lost check and ``settings.bootstrap`` on,
            from the altitude check's odometry, which takes the robot to start in the memory's first
            attitude (as the missions' ``[start]`` poses do): where an element's task converged with
            the camera tilted from the element's attitude by more than ``level_px`` pixels' worth
            (tilt > ``level_px`` / f), or (with an altimeter) off the element's height, the camera
            is levelled, keeping its position and yaw, and the element's task runs again on its
            finest level without roll and pitch (4 DoF, vx vy vz wz; under the altitude hold with an
            altimeter), once per element (logged in ``recoveries``).
        learn: keep in ``views`` the robot's view where each element's task was accepted, for a
            memory that learns (:func:`servonav.experiences.learned`). Where the memory has
            experiences, each element's task servoes on the image :func:`servonav.experiences.choose`
            picks (logged in ``experience_choices``), with or without ``learn``.

    Returns:
        :class:`NavigationResult`; ``completed`` says memory access reached the end of the memory,
        ``reached_goal`` is set by the caller from the true pose (see :func:`evaluate_arrival`); here
        it equals ``completed``.
    """
    access = (memory_access(switching, eps_e, floor_patience) if isinstance(switching, str)
              else switching)
    if len(memory) == 0:
        raise ValueError("empty sensory memory")
    t0 = time.perf_counter()
    sensor = navigation_sensor(sensor)
    route = Route.of(memory, sensor, settings)
    res = NavigationResult(False, "not started", switching=access.name,
                           memory_poses=[np.asarray(p, dtype=float) for p in memory.poses])
    if goal_wMc is not None:
        res.goal_poses = [matrix_to_pose(goal_wMc)]
    tap = FrameTap(robot)
    if level_px is not None and settings.bootstrap and (why := unmeasured(tap, settings.dof)):
        warnings.warn(MissionWarning(why), stacklevel=2)
    # The robot is taken to start in the memory's first attitude: the odometry carries gravity from it.
    odometry = (Odometry(tap, np.asarray(pose_to_matrix(memory.poses[0]))[:3, :3].T @ GRAVITY)
                if (altitude_tolerance is not None or level_px is not None)
                and lost_ratio is not None and settings.bootstrap and 2 in settings.dof else None)
    judge = ElementJudge.of(route, memory, sensor, settings, access, lost_ratio, lost_contrast,
                            None if odometry is None else altitude_tolerance)
    nav = _Navigation(route, settings, access, tap, odometry, judge, res, level_px, max_iterations,
                      _Logger(res, truth, on_iteration), learn)
    interrupted = None
    try:
        nav.run(start_index)
    except (KeyboardInterrupt, Terminated) as exc:  # the partial result goes with the exception
        interrupted = exc
        res.outcome = Outcome.INTERRUPTED
        res.reason = (f"interrupted ({'SIGTERM' if isinstance(exc, Terminated) else 'SIGINT'}) at "
                      f"{element_text(nav.index, route.n)}")
    _close(res, truth, goal_wMc, t0)
    if interrupted is not None:
        interrupted.result = res  # what the caller writes before it stops (navigate, fly)
        raise interrupted
    return res


def _close(res: NavigationResult, truth, goal_wMc, t0: float) -> None:
    """The navigation's duration, and from the ground truth (the logger's) its final pose and error."""
    res.seconds = time.perf_counter() - t0
    res.reached_goal = res.completed
    if truth is None:
        return
    res.final_wMc = np.array(truth(), dtype=float)
    res.trajectory.append(matrix_to_pose(res.final_wMc))
    if goal_wMc is not None:
        dpos, drot = pose_error(res.final_wMc, goal_wMc)
        res.final_position_error = float(dpos)
        res.final_rotation_error = float(np.max(drot))
    res.distance_travelled = path_length(res.trajectory)


@dataclass
class Route:
    """What the navigation knows of its memory: ``n`` elements, their lazy targets, their positions
    [m], the median spacing between them [m] and the sensor's focal length [px] (None: not a camera)."""

    n: int
    target: Callable[[int], ServoTarget]
    positions: np.ndarray
    spacing: float
    focal: float | None
    memory: SensoryMemory
    experience: Callable[[int, int], ServoTarget]  # (k, j) -> the target of element k's experience j

    @classmethod
    def of(cls, memory: SensoryMemory, sensor: NavigationSensor, settings: ServoSettings) -> Route:
        n = len(memory)
        positions = np.asarray([p[:3] for p in memory.poses], dtype=float)
        spacing = float(np.median(np.linalg.norm(np.diff(positions, axis=0), axis=1))) if n > 1 else 0.0
        focal = getattr(getattr(sensor, "camera", None), "fx", None)  # the place test's ground pixel

        def experience(k: int, j: int) -> ServoTarget:
            img = np.asarray(memory.experiences[k][j].image, dtype=np.float32)
            return prepare_registrations(
                sensor.target(settings, img, np.isfinite(img), pose_to_matrix(memory.poses[k])), settings)

        return cls(n, memory_targets(memory, sensor, settings), positions, spacing, focal, memory,
                   experience)


@dataclass
class Retries:
    """The recoveries of each element, each at most once: ``levelled`` (the attitude hold's task again
    without roll and pitch), ``finest`` (the altitude check's task again on its finest level) and
    ``recovered`` (an alarm's recovery has been spent)."""

    levelled: set[int] = field(default_factory=set)
    finest: set[int] = field(default_factory=set)
    recovered: set[int] = field(default_factory=set)


def element_settings(settings: ServoSettings, route: Route, index: int, retries: Retries,
                     budget: int | None) -> ServoSettings:
    """The task settings of element ``index``: the bootstrap's gate at the hop the plan expects
    (where ``bootstrap_max`` is not set), the bootstrap and its yaw and scale search only where that
    hop needs them (:mod:`servonav.registration`; the first element's hop is unknown), the
    retries' finest level or levelled DoF, and at most ``budget`` iterations."""
    b = pose_to_matrix(route.memory.poses[index])  # the plan's hop: planning.navigability judged it alike
    a = pose_to_matrix(route.memory.poses[index - 1]) if index > 0 else None
    settings = hop_settings(settings, a, b, route.focal, float(b[2, 3]),
                            bootstrap_gate(route.positions, index, route.spacing))
    change: dict = {}
    if index in retries.finest or index in retries.levelled:
        change.update(levels=1, bootstrap=False)
    if index in retries.levelled:
        change["dof"] = without_tilt(settings.dof)
    if budget is not None:
        change["eps_t"] = min(settings.eps_t, budget)
    return dataclasses.replace(settings, **change) if change else settings


@dataclass(frozen=True)
class Verdict:
    """The judge's verdict on an element whose task converged: ``why`` the robot is lost there (None:
    it is at the element); ``scaled``: the altitude check's alarm (the task went to another scale)."""

    why: str | None = None
    scaled: bool = False


@dataclass
class ElementJudge:
    """Where an element's task converged: the altitude check, the lost check (calibrated, the place
    test or the neighbour-cost ratio) and its override, and at the last element the arrival check
    (see :func:`hybrid_servo_navigation`). The checks log their figures in the result."""

    route: Route
    lost_target: Callable[[int], Target] | None
    calibration: list[float | None] | None
    floors: list[float] | None
    lost_ratio: float | None  # None: the lost ratio does not apply (the access' switching)
    lost_contrast: float
    arrival: bool
    altitude_tolerance: float | None  # None: no altitude check

    @classmethod
    def of(cls, route: Route, memory: SensoryMemory, sensor: NavigationSensor, settings: ServoSettings,
           access: MemoryAccess, lost_ratio: float | None, lost_contrast: float,
           altitude_tolerance: float | None) -> ElementJudge:
        """The judge of a navigation through ``memory`` with ``sensor`` (see
        :func:`hybrid_servo_navigation` for the arguments)."""
        lost_target = sensor.lost_targets(memory, settings) if lost_ratio is not None else None
        calibration = memory.lost_calibration
        if lost_target is not None and (calibration is None or len(calibration) != route.n):
            calibration = neighbour_costs(memory, lost_target)
        floors = memory.lost_floors
        floors = floors if floors is not None and len(floors) == route.n and lost_target is not None else None
        return cls(route, lost_target, calibration, floors, lost_ratio if access.lost_check else None,
                   lost_contrast, access.lost_check and lost_ratio is not None, altitude_tolerance)

    def verdict(self, index: int, r: ServoResult, frame, settings: ServoSettings, odometry: Odometry | None,
                began: np.ndarray | None, res: NavigationResult) -> Verdict:
        """The verdict on element ``index`` (its task's result ``r``, the robot's last ``frame``)."""
        rt = self.route
        if self.altitude_tolerance is not None and (why := _altitude(
                odometry, began, rt.positions, index, rt.target(index), self.altitude_tolerance)):
            return Verdict(why, scaled=True)
        apart = max(0.5 * rt.spacing, PLACE_APART_PX * abs(float(rt.positions[index][2])) / rt.focal
                    if rt.focal else 0.0)
        why = lost_verdict(frame, rt.target, self.lost_target, index, res, rt.positions, apart,
                           self.calibration, self.lost_ratio, self.lost_contrast,
                           None if self.floors is None else self.floors[index])
        if why and (here := found_here(frame, rt.target(index), settings.feature)):
            res.lost_overrides.append(f"element {index}: {why}; but {here}")
            why = None
        if not why and index == rt.n - 1 and self.arrival:
            why = arrival(frame, rt.target(index), settings.feature, res) or refused(r.final_registration)
        return Verdict(why)


@dataclass
class _Logger:
    """The observer: per iteration the trajectory (the only reader of the ground truth), the cost,
    ‖u‖ and element, and the caller's ``on_iteration(iteration, element, cost, u)``."""

    res: NavigationResult
    truth: Callable[[], np.ndarray] | None
    on_iteration: Callable[[int, int, float, np.ndarray], None] | None

    def element(self, index: int) -> Callable[[int, float, np.ndarray], None]:
        """The positioning task's ``on_iteration`` for element ``index``."""
        res = self.res

        def log(k, c, u):
            if self.truth is not None:
                res.trajectory.append(matrix_to_pose(self.truth()))
            res.costs.append(float(c))
            res.velocity_norms.append(float(np.linalg.norm(u)))
            res.memory_index.append(index)
            if self.on_iteration is not None:
                self.on_iteration(res.iterations + k, index, c, u)

        return log


class _Navigation:
    """The element loop of :func:`hybrid_servo_navigation`: per element its settings, the holds, the
    task, the attitude hold's retry, the judge's verdict and the recovery policy."""

    def __init__(self, route: Route, settings: ServoSettings, access: MemoryAccess, tap: FrameTap,
                 odometry: Odometry | None, judge: ElementJudge, res: NavigationResult,
                 level_px: float | None, budget: int | None, logger: _Logger, learn: bool = False) -> None:
        self.route, self.settings, self.access, self.tap = route, settings, access, tap
        self.odometry, self.judge, self.res, self.logger = odometry, judge, res, logger
        self.level_px, self.budget, self.learn = level_px, budget, learn
        self.choices: dict[int, ServoTarget] = {}  # learned memories: each element's chosen target
        self.driven = odometry or tap  # what the tasks command
        self.began: dict[int, np.ndarray] = {}  # per element, the odometry where its first task started
        self.retries = Retries()
        self.index = 0

    def run(self, start: int) -> None:
        """Servo from element ``start`` until the memory ends, the robot is lost or a task fails
        (``index``: the element it is at)."""
        res, n = self.res, self.route.n
        self.index = index = start
        while True:
            last = index == n - 1
            if self.budget is not None and self.budget <= 0:
                res.outcome = Outcome.BUDGET
                res.reason = f"mission iteration limit reached at {element_text(index, n)}"
                return
            st, r = self.servo(index, last)
            if not r.converged:
                res.outcome, res.reason = r.outcome, f"{element_text(index, n)}: {r.reason}"
                return
            if self.attitude_retry(index, st):
                continue
            verdict = self.judge.verdict(index, r, self.tap.frame, st, self.odometry,
                                         self.began.get(index), res)
            if self.recover(index, verdict, st):
                continue
            if verdict.why:
                res.outcome, res.reason = Outcome.LOST, f"{element_text(index, n)}: {verdict.why}"
                return
            if self.learn and self.tap.frame is not None:  # accepted: the view, for a memory that learns
                img, mask = self.tap.frame
                res.views[index] = np.where(mask, img, np.nan).astype(np.float32)
            if last:
                res.completed, res.outcome = True, Outcome.COMPLETED
                res.reason = f"mission complete at the last element, {index} of 0–{n - 1} ({r.reason})"
                return
            self.index = index = index + 1
            res.memory_updates += 1
            res.switch_iterations.append(res.iterations)

    def servo(self, index: int, last: bool) -> tuple[ServoSettings, ServoResult]:
        """The robot's holds, then element ``index``'s positioning task (its settings and result)."""
        res, target = self.res, self.route.target
        cur = self.element_target(index)
        st = element_settings(self.settings, self.route, index, self.retries, self.budget)
        if self.level_px is not None:  # the robot's IMU and altimeter take the DoF they measure
            held = sensor_holds(self.driven, cur, st, self.level_px,
                                gravity_direction(self.tap) is not None)
            st = held.settings
            res.iterations += held.commands
            res.recoveries += [f"element {index}: {line}" for line in
                               (held.levelled, held.height if held.moved_height else None) if line]
        law, stop = self.access.task(cur, None if last else target(index + 1), st, self.tap)
        if self.odometry is not None:
            self.began.setdefault(index, self.odometry.moved)
        r = positioning_task(self.driven, cur, st, "navigability", log=False, law=law,
                             on_iteration=self.logger.element(index), stop=stop)
        res.iterations += r.iterations
        res.time_s += r.iterations * st.dt
        if last and r.final_registration is not None:
            res.final_registration = r.final_registration
        res.restarts += [f"element {index}: {d['reason']}" for d in r.restarts]
        if self.budget is not None:
            self.budget -= r.iterations
        return st, r

    def element_target(self, index: int) -> ServoTarget:
        """Element ``index``'s target: its model image's, or where the memory has learned, the image
        :func:`~servonav.experiences.choose` picks on the robot's view (chosen once per element)."""
        if not self.route.memory.experiences_of(index):  # none there: the model's target, no frame taken
            return self.route.target(index)
        if index not in self.choices:
            choice = choose(self.route.memory, index, self.tap.frame or self.tap.image())
            if choice is not None:
                self.res.experience_choices.append(choice.to_json())
            self.choices[index] = (self.route.target(index) if choice is None or choice.index == 0
                                   else self.route.experience(index, choice.index - 1))
        return self.choices[index]

    def attitude_retry(self, index: int, st: ServoSettings) -> bool:
        """The attitude hold (:func:`~servonav.servo.attitude_retry`), once per element: levelled (or
        off its height), the element's task again without roll and pitch."""
        if self.level_px is None or index in self.retries.levelled:
            return False
        retry = attitude_retry(self.driven, self.element_target(index), st.dof, self.level_px, st.dt)
        if retry is None:
            return False
        self.retries.levelled.add(index)
        turn, line = retry
        if turn is not None:
            self.res.recoveries.append(f"element {index}: {line}, the task again without roll and pitch")
            self.driven.command(turn, st.dt)
            self.res.iterations += 1
        return True

    def recover(self, index: int, verdict: Verdict, st: ServoSettings) -> bool:
        """The recovery policy, once per element: after the altitude check's alarm, back to where the
        element's task began and the task again on its finest level; after a lost alarm (with the
        bootstrap), the bootstrap's registration without the hop bound, and the task again. False:
        no recovery (the verdict stands)."""
        done = self.retries.recovered
        if verdict.scaled and index not in done:
            done.add(index)
            self.retries.finest.add(index)
            self.res.recoveries.append(f"element {index}: {verdict.why}; back to where its task began, on "
                                       "the finest level")
            self.odometry.go_to(self.began[index], st.dt)
            return True
        frame = self.tap.frame
        if not verdict.why or not self.settings.bootstrap or index in done or frame is None:
            return False
        twist, decision = bootstrap_twist(  # lost: the hop no guide, the mission's own search
            self.element_target(index), frame, dataclasses.replace(
                st, bootstrap_max=None, bootstrap_similarity=self.settings.bootstrap_similarity))
        if twist is None:
            return False
        done.add(index)  # the recovery: register, move, run the element's task again
        self.res.recoveries.append(f"element {index}: {verdict.why}; {decision['reason']}")
        self.driven.command(twist, st.dt)
        return True


FLOOR_RISE = 3.0  # "error" switching: a floor may be at most this many times the lowest one met [ratio]


def _update_criterion(eps_e: float, floor_patience: int | None, floors: list[float]):
    """The ``"error"`` switching's stop for one element: cost < ``eps_e``, or the element's floor
    reached (see :func:`hybrid_servo_navigation`); ``floors`` holds the floors met so far."""
    state = {"best": np.inf, "waited": 0}

    def stop(k, c, u):
        if c < eps_e:
            return "update criterion (cost < eps_e)"
        if floor_patience:
            if c < 0.98 * state["best"]:
                state["best"], state["waited"] = c, 0
            else:
                state["waited"] += 1
            best = state["best"]
            if state["waited"] >= floor_patience and (not floors or best <= FLOOR_RISE * min(floors)):
                floors.append(best)
                return f"update criterion (cost floor {best:.3g} for {floor_patience} images)"
        return None

    return stop


def unmeasured(robot, dof) -> str | None:
    """Why a 6-DoF navigation across dates (``servo.bootstrap``) on ``robot`` can complete off its
    goal for want of a sensor, or None: without an IMU its gravity is the odometry's, from a start
    taken to be in the memory's first attitude; without an altimeter its height is the images', which
    across dates place it metres off (bench_crossdate: the 6-DoF missions' completions off the goal,
    none with both sensors)."""
    if not {3, 4} <= set(dof):
        return None
    missing = [m for m, absent in (
        (("an IMU", "gravity then comes from the commands since the start, which must be in the memory's "
          "first attitude: a tilt shifts the view by height x tan(tilt), which the servo takes up by "
          "translating", "[world] imu_std_deg, servonav fly --imu"), gravity_direction(robot) is None),
        (("an altimeter", "the height then comes from the images alone, which across dates can place it "
          "metres off", "[world] altimeter_std_m, servonav fly --altimeter"),
         2 in dof and altitude(robot) is None)) if absent]
    if not missing:
        return None
    return ("servo.dof: a 6-DoF navigation across dates (servo.bootstrap) on a robot without "
            + " or ".join(f"{name} ({why})" for name, why, _ in missing) + " can complete off its goal; "
            + "; ".join(f"{name}: {keys}" for name, _, keys in missing))


def _altitude(odometry: Odometry, began: np.ndarray, positions: np.ndarray, index: int, target,
              tolerance: float) -> str | None:
    """The altitude check on element ``index`` (see :func:`hybrid_servo_navigation`): why the robot
    is lost, or None."""
    depth = getattr(target, "depth", None)
    if depth is None:
        return None
    # Along the optical axis where the odometry began (the mission's start, a view like the memory's):
    # the vertical, whatever the camera's tilt since.
    moved = abs(float(odometry.moved[2, 3] - began[2, 3]))
    planned = abs(float(positions[index, 2] - positions[index - 1, 2])) if index > 0 else 0.0
    bound = planned + tolerance * depth
    if moved <= bound:
        return None
    return (f"lost (its task moved the camera {moved:.3g} m vertically where the plan "
            f"changes the altitude by {planned:.3g} m, beyond {bound:.3g} m: converged at another scale)")


def evaluate_arrival(res: NavigationResult, tolerance: float) -> NavigationResult:
    """Experiment logger: ``reached_goal`` = memory completed **and** final true error < ``tolerance``
    (m). The one definition of every command (``navigate``, ``repeat`` legs, ``demo``): a run that
    ended near the goal without completing its memory (budget exhausted, lost) did not reach it."""
    err = res.final_position_error
    res.reached_goal = bool(res.completed and err is not None and err < tolerance)
    return res


def path_length(poses: list[np.ndarray]) -> float:
    """Length (m) of the polyline through the positions of 6-vector poses."""
    if len(poses) < 2:
        return 0.0
    p = np.asarray([q[:3] for q in poses], dtype=float)
    return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())


def goal_tolerance(settings: ServoSettings) -> float:
    """Distance (m) of the final true position to the last goal under which a mission counts as
    having reached it: ``settings.goal_tolerance`` (the field profile's: two ground pixels), else
    ``10 ε_d`` (the thesis profile's: ε_d is the planner's per-edge accuracy; the navigation's
    ``‖u‖ < ε_v`` stop, noise and latency leave a residual of a few ε_d)."""
    return settings.goal_tolerance if settings.goal_tolerance is not None else 10.0 * settings.eps_d
