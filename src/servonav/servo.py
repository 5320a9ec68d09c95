"""Positioning tasks: one servo loop for the virtual, hybrid and real configurations.

The loop (thesis Eq. 4.1, 4.2, 6.1) is given

* a :class:`Target`: the desired feature and its interaction matrix, built from an image that came
  from the model (virtual, hybrid) or from the world (real);
* a *robot*: anything with ``image() -> (image, mask) | None`` and ``command(twist, dt)``; for the
  virtual configuration it is a kinematic robot whose camera renders the model;
* optionally ``truth()`` returning the true camera pose, used only by the evaluation criteria and the
  logger (never by the control).

It iterates image -> feature -> error -> u -> robot until a success criterion holds:
``evaluation`` (position error < ε_d and each angle error < ε_o, needs ``truth``) or ``navigability``
(‖u‖ < ε_v), within ε_t iterations, or until it diverges (the reason is reported).

**Bootstrap** (``bootstrap``, beyond the thesis): on the first image, one global registration of the
current image against the desired one (:func:`servonav.registration.bootstrap`: the shift that
maximises the correlation of the task's own feature, and when vz and wz are controlled the yaw and
scale among hypotheses scored the same way) becomes one twist, applied only when its gate accepts
it (a translation on its peak's significance and the displacement the plan expects; yaw and scale
also on the servo's cost falling); the decision is logged in :attr:`ServoResult.bootstrap` either
way. An applied bootstrap has put the robot within a pixel or two of the target, so the task then
goes on on the finest level: the
coarse levels of a coarse-to-fine task could only move it away (bench_crossdate measures the single
tasks both ways: its results page). The navigation and the planner run it only where the plan's hop
needs it (:func:`~servonav.registration.hop_needs_bootstrap`: a hop beyond ``final_registration_px``
or beyond a step of the yaw and scale search; the search itself only for such a hop:
:func:`~servonav.registration.hop_needs_similarity`), by one rule that also sets its gate at the hop
(:func:`hop_settings`); a hop within that is the servo's own. With
``max_width`` set it registers on the first pyramid level at most :data:`BOOTSTRAP_WIDTH` wide.

**Final registration** (``final_registration``, beyond the thesis): when a task ends on the
navigability criterion, one registration of the last image against the desired one with a structure
descriptor (``"cfog"``: :func:`servonav.features.cfog`), the shift that maximises its correlation,
becomes one translation twist, applied only when it is at most ``final_registration_px`` pixels (the
task has converged: what is left is the servo's bias, not a distance to cover); the decision is
logged in :attr:`ServoResult.final_registration`. Across dates the servo's minimum sits a few pixels
off the place more often than a structure descriptor's correlation peak does (bench_crossdate's single
tasks with and without it). With ``max_width`` set, every shift is searched on the first pyramid level
at most :data:`BOOTSTRAP_WIDTH` wide (its psr is read there, as the bootstrap's), and the peak refined on
the servo's finest level by a local climb of the same correlation
(:func:`~servonav.registration.pyramid_search`: the full-resolution search's shift, bench_servo: 40 ms
to about 22 at 320 x 240).

**Restart** (``final_registration_restart``, beyond the thesis): where the final registration's
shift is beyond ``final_registration_px`` (the task converged in a false minimum, its target
registered further away) but within the bootstrap's bound ``bootstrap_max`` (the navigation stage
sets the hop the plan expects), the robot moves by it and the task servoes again from there, once.
The restart is on trial until the task converges again: it fails when the servo carries the robot
further than ``bootstrap_max`` from where it left, or, for a peak weaker than the bootstrap's gate
(``bootstrap_psr``), when the servo's cost does not end lower than where the task had converged; a
failed restart sends the robot back there (its own commands, integrated:
:class:`~servonav.robots.Odometry`), where the final registration then refuses the shift as
before. Each restart and its outcome is logged in :attr:`ServoResult.restarts` (bench_crossdate's
single tasks and chains with and without it).

**Finest level** (``max_width``, beyond the thesis): an image wider than ``max_width`` pixels is
servoed on the first Gaussian-pyramid level at most that wide (the target's ``mapping``), and its
final registration registers there: the cost of an iteration and of a registration stays that of a
``max_width`` image whatever the camera (the field profile: 320 px, the thesis' camera).

**Coarse to fine** (``levels`` > 1, beyond the thesis): a target holds, besides its own feature, the
same feature on coarser levels of a Gaussian pyramid of its image (each a :class:`Target` whose
``mapping`` is a :class:`~servonav.features.PyramidLevel`), precomputed when the target is made. The
loop starts on the coarsest level and moves one level finer when the **level-switch rule** holds: the
level's command fell to ``level_tol`` (a tenth) of its largest, or its best cost has not fallen for
``level_patience`` (3) consecutive images, i.e. the level has converged as far as its resolution lets
it, or its image lost too much of the desired support, or it ran ``eps_t / levels`` iterations. Every
criterion that ends a task (‖u‖ < ε_v, ``stop``, stall, false convergence, divergence) is judged on
the finest level only, which is the plain feature, target and control law: its accuracy is unchanged.
The coarse levels servo the task's DoF less roll and pitch where the translations across them are
servoed too (:func:`coarse_dof`): at a few pixels per side a tilt and that translation move the image
alike, and the finest level separates them.
With the final registration's restart on and ``bootstrap_max`` set (the navigation stage sets the
hop the plan expects), a coarse level that carries the robot further than that from where the task
started (its commands integrated, :class:`~servonav.robots.Odometry`) is converging on another
place: the robot goes back to the task's start and the task goes on on the finest level (logged in
:attr:`ServoResult.coarse_return`), where the restart can then register the target and move there.
Without the restart the coarse levels are the only way to a target beyond the finest level's basin
and run free (NAIP chains, bench_crossdate: bootstrap + pyramid MIND 11 -> 8 of 18 reached with the
bound and no restart, + final registration with its restart 13 -> 14).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import ClassVar, Protocol

import numpy as np

from .camera import Camera
from .control import ControlLaw, SingularTask, dof_indices, normal_equations
from .features import (
    FeatureSpec,
    ImageMapping,
    PyramidLevel,
    channels,
    finest_level,
    gradients,
    luminance_interaction,
    normalize,
    preprocess,
    pyramid_levels,
    zn_interaction,
)
from .geometry import (
    GRAVITY,
    homogeneous,
    matrix_to_pose,
    plane_inverse_depth,
    pose_error,
    pose_to_matrix,
    rotation_from_thetau,
)
from .outcome import Outcome
from .registration import Reference, bootstrap, displacement_twist, hop_needs_bootstrap, hop_needs_similarity
from .robots import Odometry, altitude, gravity_direction


class Robot(Protocol):
    """What a positioning task drives: a camera that gives images and takes camera-frame twists.
    Optionally ``fault`` (why it cannot go on), ``gravity_direction()`` (an IMU's: unit gravity in
    the camera frame) and ``altitude()`` (an altimeter's: the camera's height over the model's datum),
    for the holds (:func:`sensor_holds`, :func:`level_twist`)."""

    def image(self) -> tuple[np.ndarray, np.ndarray] | None:
        """The current measurement (an image (H, W) float32, NaN = no data) and its valid mask (H, W)
        bool; None for a dropped frame."""

    def command(self, twist: np.ndarray, dt: float) -> None:
        """Execute the camera-frame twist ``twist`` (6,) [m/s, rad/s] for ``dt`` seconds."""


@dataclass(frozen=True)
class ServoSettings:
    """Parameters of a positioning task; the ``[servo]`` table of a mission file builds it
    (:meth:`servonav.mission.ServoTable.to_settings`; these defaults are the table's too).

    Attributes (units in brackets):
        feature: the photometric feature (luminance, ZN, GZN and its σ in pixels).
        law: "gauss-newton" | "levenberg-marquardt" | "gradient".
        gain: λ of ``u = -λ (L⁺ e)`` [1/s].
        mu: Levenberg–Marquardt damping [dimensionless, relative to diag(LᵀL)].
        dof: controlled DoF as sorted twist indices ``0..5`` = vx vy vz wx wy wz (camera frame).
            Given as a count (2, 4, 6, ...: :func:`~servonav.control.dof_indices` presets), a list of
            names (``["vx", "wz"]``) or indices, it is stored as the index tuple.
        eps_d: evaluation criterion ε_d: final position error [m] (Euclidean, world frame).
        eps_o: evaluation criterion ε_o: each final rotation error |θu_i| [rad].
        eps_t: ε_t, iteration bound of one task [iterations].
        goal_tolerance: a navigation reached its goal within this distance [m] (None: 10 ε_d, the
            thesis profile's; :func:`servonav.navigation.goal_tolerance`).
        eps_v: navigability criterion ε_v on ‖u‖ (Eq. 4.5): the plain Euclidean norm of the
            camera-frame twist ``u = (v, ω)`` (6,), zero on the uncontrolled DoF, whose translation
            ``v`` is in [m/s] and rotation ``ω`` in [rad/s] with no weighting between them (1 rad/s
            counts as 1 m/s), so ε_v is in [m/s] for a translation-only task and mixed otherwise;
            with dt = 1 s, metres and radians per iteration.
        dt: time the robot integrates each command for [s].
        depth: "plane" (exact per-pixel Z at the desired pose) | "constant" (``constant_z``).
        constant_z: the constant depth [m] (None: the camera height of the desired pose, or 1 m).
        patience: consecutive iterations of rising cost that count as divergence [iterations].
        min_overlap: fraction of the desired support that must stay visible [0..1].
        mu_switch: LM: after this many iterations use ``mu_final`` (ViSP's schedule) [iterations].
        mu_final: the damping after ``mu_switch`` [dimensionless].
        stall: evaluation mode: ‖u‖ dt < stall · ε_d for 5 iterations counts as stuck [fraction of
            ε_d].
        false_convergence: evaluation mode, on for planning (planning.navigability): fail on a
            *false convergence*. Online the navigation stage switches on ‖u‖ < ε_v (Eq. 4.5), so an
            edge that passes the evaluation criteria only by crawling across a plateau would be left
            early: not navigable. Failure when ‖u‖ < margin · ε_v (headroom for the world's noise and
            illumination) while the step is under a fifth of the distance still to go.
        false_convergence_margin: that margin [multiple of ε_v].
        robust: M-estimator in the control law (IRLS, control.ControlLaw): "none" | "huber" | "tukey".
        robust_c: its tuning constant [MAD scale units] (None: 1.345 Huber, 4.685 Tukey).
        levels, level_tol, level_patience: coarse to fine (module doc): pyramid levels [count],
            the level-switch rule's relative cost change [fraction] and patience [iterations].
        max_width: the servo's finest level [px]: an image wider than this is servoed on the first
            pyramid level at most this wide, and its registrations too (module doc); None: the image
            itself.
        bootstrap, bootstrap_psr, bootstrap_max: the start-of-task registration (module doc), its
            least peak-to-sidelobe ratio [dimensionless] and largest displacement [m] (None: any).
        bootstrap_similarity: where the task controls wz, the bootstrap searches yaw (and, with vz,
            scale) too; False: the translation only, for a hop the plan knows to be one (the
            planner's tasks between poses of one attitude and height: planning/navigability.py).
        final_registration, final_registration_px: the end-of-task registration (module doc): the
            feature it registers with ("none": off) and its largest shift [px].
        final_registration_restart: a final registration beyond that bound restarts the task from
            where it puts the robot (module doc).
    """

    feature: FeatureSpec = FeatureSpec("zn")
    law: str = "gauss-newton"
    gain: float = 1.0
    mu: float = 0.01
    dof: tuple[int, ...] = (0, 1)
    eps_d: float = 5e-4
    eps_o: float = 1.74e-6
    eps_t: int = 500
    eps_v: float = 1e-4
    goal_tolerance: float | None = None
    dt: float = 1.0
    depth: str = "plane"
    constant_z: float | None = None
    patience: int = 100
    min_overlap: float = 0.5
    mu_switch: int | None = None
    mu_final: float = 1e-4
    stall: float = 0.01
    false_convergence: bool = False
    false_convergence_margin: float = 3.0
    robust: str = "none"
    robust_c: float | None = None
    # Coarse to fine (module doc): pyramid levels (1 = the plain feature) and the level-switch rule.
    levels: int = 1
    max_width: int | None = None  # the finest level's largest width [px] (None: the image itself)
    level_tol: float = 0.1
    level_patience: int = 3
    # Bootstrap (registration.py): one registration when the task starts, applied as one twist when
    # its peak-to-sidelobe ratio is at least bootstrap_psr, it lowers the cost and its displacement is
    # within bootstrap_max metres (None: no bound; the navigation stage sets the memory spacing).
    # 4: the 95th percentile of the ratio between unrelated views (NAIP, 155 pairs, MIND and ZN).
    bootstrap: bool = False
    bootstrap_psr: float = 4.0
    bootstrap_max: float | None = None
    bootstrap_similarity: bool = True
    # Final registration (module doc): when the task ends on ‖u‖ < ε_v, one registration by this
    # feature ("none": off), applied as one translation when it is within final_registration_px;
    # beyond it, within bootstrap_max, the restart (module doc).
    final_registration: str = "none"
    final_registration_px: float = 5.0
    final_registration_restart: bool = True
    # Evaluation mode, planning's early exit ([planning] early_exit, beyond the thesis): fail as soon
    # as the position error exceeds give_up_ratio times the starting error while the cost has not
    # fallen below its first value on the level (0: off, the thesis' ε_t). A task whose cost falls
    # is converging in the image even where its position first moves away (6 DoF: the tilts and
    # the translations trade off at the start).
    give_up_ratio: float = 0.0
    # With it, on a pyramid (levels > 1): fail once the finest level's best cost has not fallen by 1 %
    # in settle_images images (:class:`Settled`; 0: off). The field servo's finest level converges in
    # a few images or not at all (a 6-DoF probe beyond the domain wandered 350 images at a flat cost).
    settle_images: int = 0
    # With it too: fail once the true position error has not fallen 1 % below its least in
    # progress_images images in a row, on any level (:class:`NoProgress`; 0: off).
    progress_images: int = 0

    def __post_init__(self) -> None:
        object.__setattr__(self, "dof", _dof_tuple(self.dof))

    @classmethod
    def make(cls, dof: int | str | Sequence[str] | Sequence[int] = 2, **kw) -> ServoSettings:
        """The settings with ``dof`` as a count, names or indices (see the class doc)."""
        return cls(dof=dof, **kw)


def _dof_tuple(dof) -> tuple[int, ...]:
    """Sorted twist indices from a DoF count, names or indices; ValueError when none of those."""
    if isinstance(dof, (tuple, list, np.ndarray)) and len(dof) and all(
            isinstance(i, (int, np.integer)) and not isinstance(i, bool) for i in dof):
        idx = tuple(sorted(int(i) for i in dof))
        if len(set(idx)) != len(idx) or not all(0 <= i < 6 for i in idx):
            raise ValueError(f"DoF indices must be distinct, in 0..5, got {list(dof)}")
        return idx
    return dof_indices(dof)


@dataclass
class ServoTarget:
    """What the one servo loop needs of a desired measurement, whatever the sensor: a target knows
    its error and its interaction matrix from a measurement.

    ``s`` (N,) the desired feature on its ``support`` (N,) bool, ``L`` (N, 6) its interaction matrix
    (feature units per metre or radian of the camera-frame twist ``(vx, vy, vz, wx, wy, wz)``, zero
    off the support); :meth:`error` the error ``e = s - s*`` of a current measurement and the support
    common to both; :meth:`law` the control law. Sensors implement it: :class:`Target` (photometric
    features of a camera image), :class:`servonav.sensors.altimeter.RangeTarget` (range beams).
    ``image``, ``camera``, ``depth`` and ``pose`` are None where the sensor has no image (the start-of-
    task registration needs them); ``levels`` the coarse-to-fine targets, coarsest first (just this
    one where the sensor has no pyramid).
    """

    s: np.ndarray
    support: np.ndarray
    L: np.ndarray

    image = camera = depth = pose = None  # no image: no start-of-task registration

    def error(self, measurement: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(e, common)``: the error (N,) float32, zero off ``common`` (N,) bool, the support common
        to the target and the current ``measurement`` (valid where ``mask``)."""
        raise NotImplementedError

    @property
    def levels(self) -> tuple[ServoTarget, ...]:
        """Coarse-to-fine targets, coarsest first: this one alone."""
        return (self,)

    @property
    def weight(self) -> np.ndarray:
        """The support as a float32 0/1 vector (cached)."""
        w = self.__dict__.get("_weight")
        if w is None:
            w = self.__dict__["_weight"] = self.support.astype(np.float32)
        return w

    def law(self, settings: ServoSettings) -> ControlLaw:
        """The control law of this target; a stateless one (Gauss-Newton, no M-estimator) is built
        once per setting and shared by every task to this target (planning: edges, domain probes)."""
        key = (tuple(settings.dof), settings.law, settings.gain, settings.mu, settings.robust)
        shared = settings.law == "gauss-newton" and settings.robust == "none"
        laws = self.__dict__.setdefault("_laws", {})
        if shared and key in laws:
            return laws[key]
        law = self._make_law(settings)
        if shared:
            laws[key] = law
        return law

    def _make_law(self, settings: ServoSettings) -> ControlLaw:
        return ControlLaw(self.L, self.support, settings.dof, settings.law, settings.gain, settings.mu,
                          robust=settings.robust, robust_c=settings.robust_c,
                          normal=self.normal_equations(settings.dof))

    def normal_equations(self, dof: Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
        """:func:`~servonav.control.normal_equations` of this target for ``dof``, computed once per
        DoF set (the interaction matrix at the desired feature is constant, Eq. 2.19: every law and
        task to this target shares them)."""
        cache = self.__dict__.setdefault("_normal", {})
        key = tuple(int(i) for i in dof)
        if key not in cache:
            cache[key] = normal_equations(self.L, self.support, key)
        return cache[key]


@dataclass
class Target(ServoTarget):
    """The photometric target of a camera image: a desired feature ``s*`` (N,) of the ``spec`` kind,
    its support mask and interaction matrix ``L`` (N x 6), from :func:`make_target`; its error is
    :func:`current_error`.

    ``mapping`` (None: the image itself) maps a current image to the one this feature is taken on
    (a pyramid level); ``coarse`` holds the targets of the coarser levels, coarsest first (module doc).
    """

    spec: FeatureSpec
    image: np.ndarray | None = None
    pose: np.ndarray | None = None  # the pose the desired image was taken from, if known
    mapping: ImageMapping | None = None
    coarse: tuple[Target, ...] = ()
    depth: float | None = None  # depth (m) of the scene at the image centre, when known
    camera: Camera | None = None  # intrinsics of ``image`` (the bootstrap's registration needs them)

    @property
    def levels(self) -> tuple[Target, ...]:
        """Coarse-to-fine targets: the coarse levels, then this one."""
        return (*self.coarse, self)

    def error(self, measurement: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:func:`current_error` of the image ``measurement`` (H, W) with its valid ``mask``."""
        return current_error(self, measurement, mask)


def coarsest_side(dof: Sequence[int]) -> int:
    """Smallest image side (pixels) of a coarse level: 12, or 24 when the tilts wx, wy are controlled
    (their coupling with vy, vx is ill-conditioned on fewer pixels and a coarse step overshoots)."""
    return 24 if (3 in dof or 4 in dof) else 12


def make_target(
    settings: ServoSettings,
    camera: Camera,
    image: np.ndarray,
    mask: np.ndarray | None = None,
    wMc: np.ndarray | None = None,
    mapping: ImageMapping | None = None,
) -> Target:
    """Desired feature and its interaction matrix from a desired image ``(H, W)`` float32.

    Depth: the exact plane depth at ``wMc`` when ``settings.depth == "plane"`` and ``wMc`` is known,
    else the constant ``settings.constant_z`` (or the camera height of ``wMc``, or 1 m).
    ``mapping``: take the feature on ``mapping.map(image)`` seen by ``mapping.camera(camera)``; without
    it, the feature is taken on the image itself or, wider than ``settings.max_width``, on the first
    pyramid level at most that wide (:func:`~servonav.features.finest_level`), and the coarse levels
    of ``settings.levels`` below it are made too (``Target.coarse``).
    """
    if mask is None:
        mask = np.isfinite(image)
    if mapping is not None:
        return _level_target(settings, camera, image, mask, wMc, mapping)
    first = finest_level(camera.width, settings.max_width)
    fine = _level_target(settings, camera, image, mask, wMc, PyramidLevel(first) if first else None)
    fine.coarse = tuple(
        _level_target(settings, camera, image, mask, wMc, lv)
        for lv in pyramid_levels(settings.levels, mask.shape, coarsest_side(settings.dof), first))
    fine.normal_equations(settings.dof)  # made with the target, as its interaction matrix
    for level in fine.coarse:
        level.normal_equations(coarse_dof(settings.dof))
    return fine


def _level_target(settings: ServoSettings, camera: Camera, image: np.ndarray, mask: np.ndarray,
                  wMc: np.ndarray | None, mapping: ImageMapping | None) -> Target:
    """The target of one level: the feature of ``mapping`` (None: the image itself) of the desired
    image, its support and interaction matrix; ``image`` and ``camera`` kept whole (the registrations
    read them)."""
    spec = settings.feature
    full_image, full_camera = image, camera
    if mapping is not None:
        image, mask = mapping.map(image, mask)
        camera = mapping.camera(camera)
    pre, pmask = preprocess(spec, image, mask)
    if settings.depth == "plane" and wMc is not None:
        a, h = plane_inverse_depth(wMc)
        x, y = camera.normalized_grid
        inv_z = a[0] * x + a[1] * y + a[2]
        depth = 1.0 / float(a[2]) if a[2] > 0 else None
    else:
        z = settings.constant_z or (float(wMc[2, 3]) if wMc is not None else 1.0)
        inv_z, depth = 1.0 / z, z
    chans, pmask = channels(spec, pre, pmask)
    grads = [gradients(ch, pmask) for ch in chans]
    gu, gv = np.stack([g[0] for g in grads]), np.stack([g[1] for g in grads])
    LT = luminance_interaction(camera, gu, gv, inv_z)
    support = np.tile((grads[0][2] & pmask).reshape(-1), len(chans))
    flat = chans.reshape(-1)
    if spec.normalized:
        s, _, std = normalize(flat, support)
        LT = zn_interaction(LT, s, support, std)
    else:
        s = np.where(support, flat, 0.0).astype(np.float32)
        LT[:, ~support] = 0.0
    L = LT.T  # (N, 6), each column contiguous
    pose = None if wMc is None else matrix_to_pose(wMc)
    return Target(s, support, L, spec, full_image, pose, mapping, (), depth, full_camera)


def current_error(target: Target, image: np.ndarray, mask: np.ndarray):
    """Error ``e = s - s*`` (N,) float32, zero off the common support, and that support (bool).

    Vectorised with weighted dot products (no fancy indexing): about 0.3 ms at 320x240. The image is
    first mapped by ``target.mapping`` (a pyramid level) when the target has one.
    """
    if target.mapping is not None:
        image, mask = target.mapping.map(image, mask)
    pre, pmask = preprocess(target.spec, image, mask)
    chans, pmask = channels(target.spec, pre, pmask)
    flat = chans.reshape(-1)
    if pmask.all():
        common, w = target.support, target.weight
    else:
        if len(chans) > 1:
            pmask = np.tile(pmask, (len(chans), 1))
        common = target.support & pmask.reshape(-1)
        w = common.astype(np.float32)
        flat = np.where(common, flat, 0.0).astype(np.float32)
    n = max(float(np.dot(w, w)), 1.0)
    if target.spec.normalized:
        mean = float(np.dot(flat, w)) / n
        centred = flat - np.float32(mean)
        std = float(np.sqrt(max(float(np.dot(centred * centred, w)) / n, 0.0)))
        e = centred * np.float32(1.0 / std if std > 1e-9 else 0.0)
        e -= target.s
    else:
        e = flat - target.s
    e *= w
    return e, common


@dataclass
class ServoResult:
    """Outcome of a positioning task; arrays are per iteration.

    ``outcome`` says how it ended (branch on it); ``reason`` says it in words, with the figures."""

    converged: bool
    reason: str
    iterations: int
    outcome: Outcome = Outcome.BUDGET
    costs: list[float] = field(default_factory=list)
    velocities: list[np.ndarray] = field(default_factory=list)
    poses: list[np.ndarray] = field(default_factory=list)  # true poses (logger), if truth was given
    final_wMc: np.ndarray | None = None
    position_error: float | None = None
    rotation_error: np.ndarray | None = None
    seconds: float = 0.0
    level_switches: list[int] = field(default_factory=list)  # coarse to fine: iteration of each switch
    bootstrap: dict | None = None  # the bootstrap's measurement and gate decision, when it ran
    # the final registration's, when it ran; refused (``applied`` false with ``max_displacement_m``)
    # it says the target registers beyond its bound: the task still ends CONVERGED on the
    # navigability criterion, and the caller reads this (the navigation stage's arrival check does)
    final_registration: dict | None = None
    restarts: list = field(default_factory=list)  # final registrations beyond its bound that restarted
    coarse_return: dict | None = None  # where the coarse levels went beyond bootstrap_max (module doc)
    levelled: str | None = None  # the attitude hold's log line, where it levelled the camera
    held_height: str | None = None  # the altitude hold's log line, where an altimeter held the height
    dof: tuple[int, ...] = ()  # the DoF the task servoed (the robot's sensors took the others)

    @property
    def ms_per_iteration(self) -> float:
        """Wall-clock time per iteration [ms]."""
        return 1e3 * self.seconds / max(self.iterations, 1)

    def end(self, outcome: Outcome, reason: str) -> None:
        """Record how the task ended; ``converged`` follows the outcome."""
        self.outcome, self.reason, self.converged = outcome, reason, outcome.success

    def to_json(self) -> dict:
        """The ``servo.json`` dictionary: poses as 6-vectors (m, rad), errors in m and rad, per-iteration
        costs (per-pixel, feature units²) and camera-frame twists (m/s, rad/s)."""
        rot = None if self.rotation_error is None else float(np.max(self.rotation_error))
        return {
            "converged": bool(self.converged),
            "reason": self.reason,
            "outcome": self.outcome.value,
            "iterations": int(self.iterations),
            "final_pose": None if self.final_wMc is None else matrix_to_pose(self.final_wMc).tolist(),
            "position_error_m": self.position_error,
            "rotation_error_rad": rot,
            "seconds": self.seconds,
            "ms_per_iteration": self.ms_per_iteration,
            "level_switches": [int(k) for k in self.level_switches],
            "bootstrap": self.bootstrap,
            "final_registration": self.final_registration,
            "restarts": self.restarts,
            "coarse_return": self.coarse_return,
            "levelled": self.levelled,
            "held_height": self.held_height,
            "dof": list(self.dof),
            "costs": [float(c) for c in self.costs],
            "velocities": [np.asarray(v).tolist() for v in self.velocities],
        }


def positioning_task(
    robot: Robot,
    target: ServoTarget,
    settings: ServoSettings,
    criterion: str = "evaluation",
    goal_wMc: np.ndarray | None = None,
    truth: Callable[[], np.ndarray] | None = None,
    log: bool = True,
    law: ControlLaw | None = None,
    on_iteration: Callable[[int, float, np.ndarray], None] | None = None,
    stop: Callable[[int, float, np.ndarray], str | None] | None = None,
    level_px: float | None = None,
    coarse_after_bootstrap: bool = False,
) -> ServoResult:
    """Servo ``robot`` to ``target`` until ``criterion`` holds or the task fails (see module doc).

    ``criterion="evaluation"`` needs ``goal_wMc`` and ``truth``; ``"navigability"`` needs neither.
    ``stop(k, cost, u)``, called on every iteration that had an image, may end the task as a success:
    it returns the reason (a str) or None; the command ``u`` of that iteration is still executed (the
    navigation stage uses it to switch memory elements without stopping the robot); the outcome is
    then :attr:`~servonav.outcome.Outcome.SWITCHED`. ``ServoResult.outcome`` says how the task ended.
    ``level_px``: the holds (None: off; beyond the thesis). Where no ``law`` is given the robot's
    own sensors first take the DoF they measure (:func:`sensor_holds`): an IMU levels the camera to
    the target's attitude and the task runs without roll and pitch (logged in
    ``ServoResult.levelled``), an altimeter brings it to the target's height and the task runs
    without vz (:func:`altitude_hold`, logged in ``ServoResult.held_height``); ``ServoResult.dof``
    says what the task servoed. A task that converged on ‖u‖ < ε_v still tilted from the target's
    attitude where gravity is known (:func:`level_twist`; a ``law`` given), or in 6 DoF off the
    target's height as an altimeter reads it (:func:`off_height`), is levelled and runs again
    without roll and pitch on its finest level, under the altitude hold, without ``law`` and
    ``stop`` if they were given. ``coarse_after_bootstrap`` (an ablation, :class:`Bootstrap`): an
    applied bootstrap leaves the coarse-to-fine ladder where it is.
    """
    holds = level_px is not None
    res = _held_task(robot, target, settings, criterion, goal_wMc, truth, log, law, on_iteration, stop,
                     level_px if holds and law is None else None, gravity_direction(robot) is not None,
                     coarse_after_bootstrap)
    if not holds or res.outcome != Outcome.CONVERGED:
        return res
    retry = attitude_retry(robot, target, res.dof, level_px, settings.dt)
    if retry is None:
        return res
    turn, line = retry
    if turn is not None:
        robot.command(turn, settings.dt)
    again = _held_task(robot, target, levelled_settings(settings), criterion, goal_wMc, truth, log, None,
                       on_iteration, None, level_px, False, coarse_after_bootstrap)
    again.levelled = None if turn is None else f"{line}, the task again without roll and pitch"
    again.held_height = again.held_height or res.held_height
    again.iterations += res.iterations + (turn is not None)
    again.seconds += res.seconds
    again.costs, again.velocities, again.poses = (res.costs + again.costs, res.velocities + again.velocities,
                                                  res.poses + again.poses)
    again.level_switches = res.level_switches
    again.bootstrap, again.restarts = res.bootstrap, res.restarts + again.restarts
    again.coarse_return = res.coarse_return
    return again


def _held_task(robot, target, settings, criterion, goal_wMc, truth, log, law, on_iteration, stop,
               level_px: float | None, level: bool, coarse_after_bootstrap: bool = False) -> ServoResult:
    """:func:`_task` after :func:`sensor_holds` (``level_px`` None: without them)."""
    held = None if level_px is None else sensor_holds(robot, target, settings, level_px, level)
    res = _task(robot, target, settings if held is None else held.settings, criterion, goal_wMc, truth,
                log, law, on_iteration, stop, coarse_after_bootstrap)
    res.dof = tuple(settings.dof if held is None else held.settings.dof)
    if held is not None:
        res.iterations += held.commands
        res.levelled, res.held_height = held.levelled, held.height
    return res


@dataclass
class Held:
    """What :func:`sensor_holds` did: the task's ``settings``, the log lines where the camera was
    levelled and of the altitude hold, how many commands it sent and whether one changed the height."""

    settings: ServoSettings
    levelled: str | None = None
    height: str | None = None
    moved_height: bool = False  # the altitude hold moved the robot (else it holds it where it is)

    @property
    def commands(self) -> int:
        """How many commands the holds sent: the level's and the height's."""
        return (self.levelled is not None) + self.moved_height


def sensor_holds(robot, target: ServoTarget, settings: ServoSettings, level_px: float, level: bool) -> Held:
    """Before a task, the DoF the robot measures are taken from the servo (beyond the thesis): where
    it measures both its tilt (``level``: an IMU, :func:`~servonav.robots.gravity_direction`) and its
    height (an altimeter, :func:`~servonav.robots.altitude`), a task controlling roll, pitch and vz
    starts levelled to its target's attitude (:func:`level_twist`, where tilted by more than
    ``level_px`` pixels' worth) and runs without roll and pitch; then the altitude hold
    (:func:`altitude_hold`): the task servoes x, y and yaw only. Across dates a 6-DoF task's coarse
    levels trade tilt for translation and height for content and wander (NAIP, bench_crossdate: 19°
    and 48 m off on the way), which the robot's own sensors need not let them do. With an IMU alone
    the task also starts levelled but keeps roll and pitch, and is levelled again once it converged
    (:func:`level_twist`): without them it would be a 4-DoF task whose height the servo sets, weakly
    observable across dates (bench_crossdate, 6-DoF missions from a start rolled 2°: 2 of 27
    completed off, one 30 m and 27 m low, against 1 of 27, 7.8 m, levelled after the task); levelled
    before as well, the coarse levels (which leave roll and pitch to the finest, :func:`coarse_dof`)
    start from the target's attitude (the same missions: 25 -> 26 of 27 reached, completed off 2 -> 1)."""
    held = Held(settings)
    if level and {3, 4} <= set(settings.dof) and getattr(target, "pose", None) is not None:
        both = 2 in settings.dof and altitude(robot) is not None  # the altimeter takes vz below
        turn = level_twist(robot, target, settings.dof, level_px, settings.dt)
        if turn is not None:
            robot.command(turn[0], settings.dt)
            held.levelled = f"{turn[1]} by the IMU, " + ("the task without roll and pitch" if both
                                                         else "the task keeping them")
        if both:
            held.settings = dataclasses.replace(settings, dof=without_tilt(settings.dof))
    height = altitude_hold(robot, target, held.settings.dof, level_px, settings.dt)
    if height is not None:
        held.settings, held.height = height_held(held.settings), height[1]
        if height[0] is not None:
            robot.command(height[0], settings.dt)
            held.moved_height = True
    return held


def levelled_settings(settings: ServoSettings) -> ServoSettings:
    """The attitude hold's retry: the task's DoF less roll and pitch, its finest level, no bootstrap."""
    return dataclasses.replace(settings, levels=1, bootstrap=False, dof=without_tilt(settings.dof))


#: The attitude and altitude holds: act where the tilt from the target's attitude moves the view by
#: more than this many pixels (tilt > LEVEL_PX / f), or the height error scales it by as many at the
#: image's side (|Δh| / h x W / 2 > LEVEL_PX).
LEVEL_PX = 0.5


def altitude_hold(robot, target: ServoTarget, dof: Sequence[int], level_px: float, dt: float
                  ) -> tuple[np.ndarray | None, str] | None:
    """The **altitude hold** (beyond the thesis), where the task controls vz, the target's pose is
    known and the robot has an altimeter (:func:`~servonav.robots.altitude`: the camera's height over
    the model's datum, as the target's pose gives it): across dates the servo's cost along the
    optical axis is least metres off the target's height (NAIP, 250 m: 7 m low; scale is weakly
    observable between two dates), and a coarse level or a scale hypothesis can take the robot
    tens of metres off it, which no image test sees. The robot measures its height, so the task
    does not servo it: it starts at the target's height and runs without vz (:func:`height_held`;
    its bootstrap registers yaw without scale). Only for a task without roll and pitch (4 DoF, or a
    6-DoF task's levelled retry, :func:`off_height`): with a held height the images' remaining
    scale difference drives a 6-DoF task along its tilt-translation coupling (it diverges).
    Returns the twist (held ``dt``) along gravity (the optical axis where gravity is unknown) to the
    target's height where the altimeter reads it off by more than ``level_px`` pixels' worth
    (|Δh| / h x W / 2, the scale error at the image's side), else None, and the log line; None
    where the hold does not apply."""
    camera, pose = getattr(target, "camera", None), getattr(target, "pose", None)
    if camera is None or pose is None or 2 not in dof or 3 in dof or 4 in dof:
        return None
    height = altitude(robot)
    if height is None:
        return None
    off, want = float(height) - float(pose[2]), abs(float(pose[2]))
    if abs(off) / max(want, 1e-12) * camera.width / 2 <= level_px:
        return None, f"held at the target's height by the altimeter ({off:+.2g} m), the task without vz"
    g = gravity_direction(robot)
    down = np.array([0.0, 0.0, 1.0]) if g is None else np.asarray(g, dtype=float) / np.linalg.norm(g)
    move = homogeneous(np.eye(3), down * off)
    return displacement_twist(move, dt), (f"{abs(off):.2g} m {'above' if off > 0 else 'below'} the "
                                          f"target's height: {'descended' if off > 0 else 'climbed'} "
                                          "to it by the altimeter, the task without vz")


def attitude_retry(robot, target: ServoTarget, dof: Sequence[int], level_px: float, dt: float
                   ) -> tuple[np.ndarray | None, str | None] | None:
    """The **attitude hold** after a task converged (beyond the thesis; the positioning task's and
    the navigation's): where the camera is tilted from the target's attitude (:func:`level_twist`)
    or, in 6 DoF, off its height (:func:`off_height`), the task is due again levelled, without roll
    and pitch (:func:`levelled_settings`). Returns the levelling twist (held ``dt``) and its log line,
    ``(None, None)`` where only the height is off, or None: no retry."""
    turn = level_twist(robot, target, dof, level_px, dt)
    if turn is not None:
        return turn
    return (None, None) if off_height(robot, target, dof, level_px) else None


def off_height(robot, target: ServoTarget, dof: Sequence[int], level_px: float) -> bool:
    """A 6-DoF task (roll and pitch in ``dof``) whose robot's altimeter reads it off the target's
    height by more than ``level_px`` pixels' worth (:func:`altitude_hold`): its levelled retry
    corrects it."""
    if 3 not in dof or 4 not in dof:
        return False
    held = altitude_hold(robot, target, without_tilt(dof), level_px, 1.0)
    return held is not None and held[0] is not None


def without_tilt(dof: Sequence[int]) -> tuple[int, ...]:
    """``dof`` less roll and pitch."""
    return tuple(d for d in dof if d not in (3, 4))


def coarse_dof(dof: Sequence[int]) -> tuple[int, ...]:
    """The DoF a coarse pyramid level servoes (beyond the thesis): ``dof`` less roll (ωx) where vy is
    servoed too and less pitch (ωy) where vx is. A tilt and the translation across it move the image
    alike but for the perspective spread of the motion over the view, which a level with a few
    pixels per side barely resolves: there the pair is ill-conditioned and the coarse level trades
    one for the other (a 6-DoF task's coarse level tilts the camera to translate the view); the finest
    level, which servoes every DoF of the task, separates them. ViSP's 6-DoF scenario (bench_crossdate
    (f)): 3 levels 219 -> 56 iterations, 2 levels 257 -> 94, plain GN 270; the thesis bench's 6-DoF
    mission planned with 4 levels: d_min 14 -> 38 mm, plain 22."""
    dof = tuple(dof)
    return tuple(d for d in dof if not ((d == 3 and 1 in dof) or (d == 4 and 0 in dof)))


def height_held(settings: ServoSettings) -> ServoSettings:
    """The altitude hold's task: the DoF less vz."""
    return dataclasses.replace(settings, dof=tuple(d for d in settings.dof if d != 2))


def level_twist(robot, target: ServoTarget, dof: Sequence[int], level_px: float, dt: float
                ) -> tuple[np.ndarray, str] | None:
    """The **attitude hold** (beyond the thesis), where the task controls roll and pitch, the target's
    pose is known and the robot says where gravity is (:func:`~servonav.robots.gravity_direction`: an
    IMU, or the navigation's odometry from a known start): across dates the servo's minimum trades
    tilt for translation (a tilt θ moves the view by about ``Z tan θ``: 1° is 4 m at 250 m), which no
    image test sees. Where the camera is tilted from the target's attitude by more than ``level_px``
    pixels' worth (tilt > ``level_px`` / f), the twist (held ``dt``) that levels it, keeping its
    position and, as nearly as the smallest rotation does, its yaw; and the log line. Else None."""
    camera, pose = getattr(target, "camera", None), getattr(target, "pose", None)
    if camera is None or pose is None or 3 not in dof or 4 not in dof:
        return None
    g = gravity_direction(robot)
    if g is None:
        return None
    g = np.asarray(g, dtype=float) / np.linalg.norm(g)
    want = pose_to_matrix(pose)[:3, :3].T @ GRAVITY  # where gravity is in the target's camera frame
    tilt = float(np.arccos(np.clip(g @ want, -1.0, 1.0)))
    if tilt <= level_px / camera.fx:
        return None
    axis = np.cross(want, g)  # the rotation taking ``want`` to ``g``: the camera's, from here
    turn = homogeneous(rotation_from_thetau(axis / np.linalg.norm(axis) * tilt), np.zeros(3))
    return displacement_twist(turn, dt), (f"tilted {np.degrees(tilt):.2g} deg from the target's attitude "
                                          f"(over {level_px:g} px): levelled")


def _task(
    robot: Robot,
    target: ServoTarget,
    settings: ServoSettings,
    criterion: str,
    goal_wMc: np.ndarray | None,
    truth: Callable[[], np.ndarray] | None,
    log: bool,
    law: ControlLaw | None,
    on_iteration: Callable[[int, float, np.ndarray], None] | None,
    stop: Callable[[int, float, np.ndarray], str | None] | None,
    coarse_after_bootstrap: bool = False,
) -> ServoResult:
    """The one servo loop (:func:`positioning_task` without its holds): image, error and command on
    the ladder's level, then the stopping criteria (:class:`TaskParts`), then the command; the
    bootstrap at the start, the final registration at convergence and the coarse guard after each
    command are the parts' hooks."""
    _check_criterion(criterion, goal_wMc, truth)
    t0 = time.perf_counter()
    res = ServoResult(False, "max iterations (eps_t)", 0)
    try:
        law = law or target.law(settings)
    except SingularTask as exc:
        res.end(Outcome.SINGULAR, f"singular interaction matrix: {exc}")
        return _finish(res, truth, goal_wMc, t0)
    parts = TaskParts.make(target, settings, criterion, goal_wMc, truth, stop, coarse_after_bootstrap)
    s = TaskState.start(robot, CoarseToFine(target, law, settings), res, parts.restarts)
    for k in range(settings.eps_t):
        s.k = k
        if k == settings.mu_switch and settings.law == "levenberg-marquardt":
            law.set_mu(settings.mu_final)
        if fault := getattr(s.robot, "fault", None):
            res.end(Outcome.FAULT, f"robot fault: {fault}")
            break
        s.frame = s.robot.image()
        if parts.bootstrap is not None and parts.bootstrap.applied(s):
            continue
        if verdict := s.measure(settings.min_overlap, log) or parts.divergence.check(s):
            res.end(*verdict)
            break
        res.iterations = k + 1
        if on_iteration is not None:
            on_iteration(k, s.cost, s.u)
        s.observe_command()
        if verdict := first_verdict(parts.criteria, s):
            if verdict[0] is Outcome.CONVERGED and parts.final is not None and parts.final.restarted(s):
                continue
            res.end(*verdict)
            break
        switched = parts.switch.check(s) if parts.switch is not None else None
        s.robot.command(s.u, settings.dt)
        if log and truth is not None:
            res.poses.append(matrix_to_pose(truth()))
        if switched:
            res.end(*switched)
            break
        if parts.guard is not None:
            parts.guard.after_command(s)
    if res.outcome is Outcome.BUDGET:
        res.reason = budget_reason(settings, criterion, s.least_u, s.least_d)
    return _finish(res, truth, goal_wMc, t0)


def _check_criterion(criterion: str, goal_wMc, truth) -> None:
    if criterion not in ("evaluation", "navigability"):
        raise ValueError(f"unknown criterion {criterion!r}")
    if criterion == "evaluation" and (goal_wMc is None or truth is None):
        raise ValueError("the evaluation criteria need the goal pose and the ground truth")


Verdict = tuple[Outcome, str]  # how a task ends, and why in words


@dataclass
class TaskState:
    """What a positioning task carries from one iteration to the next; the loop's parts read and
    update it. ``cost`` is the last image's cost on the current level (``inf`` on a new level),
    ``cost_ref`` the level's first (the early exit's reference), ``rising`` the consecutive
    iterations it rose; ``least_u`` and ``least_d`` the least ‖u‖ on the finest level and the least
    position error (the budget's message); ``began`` where the task started and ``restart`` the
    final registration's restart on trial (both in the odometry's frame)."""

    robot: Robot
    ladder: CoarseToFine
    res: ServoResult
    began: np.ndarray | None = None
    k: int = 0
    frame: tuple[np.ndarray, np.ndarray] | None = None
    u: np.ndarray = field(default_factory=lambda: np.zeros(6))
    un: float = 0.0
    fine: bool = False
    cost: float = np.inf
    cost_ref: float | None = None
    rising: int = 0
    stalled: int = 0
    dpos: float = np.inf
    d_start: float | None = None
    restart: _Restart | None = None
    least_u: float = np.inf
    least_d: float = np.inf
    fine_best: float | None = None
    fine_since: int = 0
    near: float = np.inf  # NoProgress: the least true position error, and the images since
    near_since: int = 0

    @classmethod
    def start(cls, robot: Robot, ladder: CoarseToFine, res: ServoResult, odometry: bool) -> TaskState:
        """The state before the first image; with ``odometry`` (the restart and the coarse guard
        need it) the robot's commands are integrated (:class:`~servonav.robots.Odometry`)."""
        if odometry and not isinstance(robot, Odometry):  # (the navigation's, where it runs one)
            robot = Odometry(robot)
        return cls(robot, ladder, res, robot.moved if odometry else None)

    @property
    def finest_image(self) -> bool:
        """This iteration had an image and ``u`` is the finest level's: the criteria may judge it."""
        return self.fine and self.frame is not None

    def new_level(self) -> None:
        """The costs before here do not compare with those to come (a new level, a restart)."""
        self.rising, self.cost, self.cost_ref = 0, np.inf, None
        self.fine_best, self.fine_since = None, 0

    def measure(self, min_overlap: float, log: bool) -> Verdict | None:
        """Error, cost and command of this iteration's image on the ladder's level (a dropped frame
        keeps the last command); the level-switch rule; the failure that ends the task, if any."""
        if self.frame is None:
            self.fine = self.ladder.finest
            return None
        step = _level_step(self.ladder, self.frame, min_overlap)
        if isinstance(step[0], Outcome):
            return step
        self.u, c = step
        if log:
            self.res.costs.append(c)
            self.res.velocities.append(self.u.copy())
        self.fine = self.ladder.finest  # u and c of this image are the finest level's
        if self.ladder.observe(c, self.u):  # moved one level finer: costs of two levels do not compare
            self.res.level_switches.append(self.k + 1)
            self.new_level()
        else:
            self.cost_ref = c if self.cost_ref is None else self.cost_ref
            self.rising = self.rising + 1 if c > self.cost else 0
            self.cost = c
        return None

    def observe_command(self) -> None:
        """‖u‖ of this iteration, and the least on the finest level."""
        self.un = float(np.linalg.norm(self.u))
        if self.finest_image:
            self.least_u = min(self.least_u, self.un)


class Criterion(Protocol):
    """A stopping criterion: ``check(state)`` says how the task ends here, or None."""

    def check(self, s: TaskState) -> Verdict | None:
        """The verdict on this iteration, or None (go on)."""


def first_verdict(criteria: Sequence[Criterion], s: TaskState) -> Verdict | None:
    """The first of ``criteria`` that ends the task (in order), or None."""
    for c in criteria:
        if (verdict := c.check(s)) is not None:
            return verdict
    return None


@dataclass(frozen=True)
class Divergence:
    """The cost rose ``patience`` images in a row on one level: the task diverges."""

    patience: int

    def check(self, s: TaskState) -> Verdict | None:
        if s.frame is not None and s.rising >= self.patience:
            return Outcome.DIVERGED, f"diverged (cost rose {s.rising} iterations in a row)"
        return None


@dataclass(frozen=True)
class Navigability:
    """The navigability criterion (Eq. 4.5): ‖u‖ < ε_v [m/s, rad/s] on a finest-level image."""

    eps_v: float

    def check(self, s: TaskState) -> Verdict | None:
        if s.finest_image and s.un < self.eps_v:
            return Outcome.CONVERGED, "navigability criterion (|u| < eps_v)"
        return None


@dataclass(frozen=True)
class Evaluation:
    """The evaluation criteria: the true position within ε_d [m] of the goal and every angle within
    ε_o [rad]. It reads the truth once per iteration, for the criteria after it (``s.dpos``)."""

    goal_wMc: np.ndarray
    truth: Callable[[], np.ndarray]
    eps_d: float
    eps_o: float

    def check(self, s: TaskState) -> Verdict | None:
        dpos, drot = pose_error(self.truth(), self.goal_wMc)
        if dpos < self.eps_d and np.all(drot < self.eps_o):
            return Outcome.CONVERGED, "evaluation criteria (eps_d, eps_o)"
        s.dpos, s.least_d = dpos, min(s.least_d, dpos)
        if s.d_start is None:  # the first position the servo starts from (after a bootstrap)
            s.d_start = dpos
        return None


@dataclass(frozen=True)
class EarlyExit:
    """Planning's early exit (``[planning] early_exit``, beyond the thesis): the position error beyond
    ``ratio`` times the starting one (plus ε_d [m]) while the cost is not below the level's first."""

    ratio: float
    eps_d: float

    def check(self, s: TaskState) -> Verdict | None:
        if (s.dpos > self.ratio * s.d_start + self.eps_d and s.cost_ref is not None
                and s.cost >= s.cost_ref):
            return Outcome.DIVERGED, (f"moved away: {s.dpos / max(s.d_start, 1e-12):.1f} times the "
                                      "starting error, the cost not below its start (planning.early_exit)")
        return None


SETTLE_FRACTION = 0.01  # Settled: the least fall of the finest level's best cost that counts [fraction]


def _stalled(s: TaskState, value: float, least: str, since: str, fraction: float) -> int:
    """Images in a row in which ``value`` has not fallen ``fraction`` below its least so far (kept in
    the state's ``least`` and ``since`` fields): 0 where it just did."""
    best = getattr(s, least)
    if best is None or value < best * (1.0 - fraction):
        setattr(s, least, value)
        setattr(s, since, 0)
        return 0
    setattr(s, since, getattr(s, since) + 1)
    return getattr(s, since)


@dataclass(frozen=True)
class Settled:
    """Planning's early exit on a pyramid (``settle_images``, beyond the thesis): on the finest level
    the best cost has not fallen by ``fraction`` in ``images`` images in a row while the evaluation
    criteria are not met: the task settled, or wanders along a valley of the cost, off its goal."""

    images: int
    fraction: float = SETTLE_FRACTION

    def check(self, s: TaskState) -> Verdict | None:
        if s.finest_image and _stalled(s, s.cost, "fine_best", "fine_since", self.fraction) >= self.images:
            return Outcome.DIVERGED, (f"settled {s.dpos:.3g} m from the goal: the finest level's cost "
                                      f"fell less than {self.fraction:.0%} in {self.images} images "
                                      "(planning.early_exit)")
        return None


@dataclass(frozen=True)
class NoProgress:
    """Planning's early exit on a pyramid (``progress_images``, with :class:`Settled`, beyond the
    thesis): the true position error has not fallen ``fraction`` below its least in ``images`` images
    in a row, on whichever level: the task is not getting nearer its goal. The field servo's probes
    that converge get nearer at nearly every image (bench_defaults' missions and the NAIP ones: at
    most 2 images in a row without); the ones that do not crawl tens of images on the coarse levels
    to a false convergence."""

    images: int
    fraction: float = SETTLE_FRACTION

    def check(self, s: TaskState) -> Verdict | None:
        if _stalled(s, s.dpos, "near", "near_since", self.fraction) >= self.images:
            return Outcome.DIVERGED, (f"no progress: {s.dpos:.3g} m from the goal, the true position "
                                      f"error not {self.fraction:.0%} below its least ({s.near:.3g} m) "
                                      f"in {self.images} images (planning.early_exit)")
        return None


@dataclass(frozen=True)
class FalseConvergence:
    """A *false convergence* (planning): ‖u‖ under ``margin`` ε_v [m/s] while the step is under a
    fifth of the distance still to go (:class:`ServoSettings`, ``false_convergence``)."""

    eps_v: float
    margin: float
    dt: float

    def check(self, s: TaskState) -> Verdict | None:
        if s.finest_image and s.un < self.margin * self.eps_v and s.un * self.dt < 0.2 * s.dpos:
            return Outcome.FALSE_CONVERGENCE, (f"false convergence: |u| = {s.un:.2g} near eps_v "
                                               f"{s.dpos * 1e3:.2f} mm from the goal (the navigation "
                                               "stage could switch here)")
        return None


@dataclass(frozen=True)
class Stall:
    """Stuck: the finest level's step ‖u‖ dt under ``fraction`` ε_d [m] for 5 iterations in a row."""

    fraction: float
    eps_d: float
    dt: float
    images: ClassVar[int] = 5

    def check(self, s: TaskState) -> Verdict | None:
        s.stalled = s.stalled + 1 if s.fine and s.un * self.dt < self.fraction * self.eps_d else 0
        if s.stalled >= self.images:
            return Outcome.STALLED, f"stalled {s.dpos * 1e3:.2f} mm from the goal (local minimum)"
        return None


@dataclass(frozen=True)
class Switch:
    """The caller's ``stop(k, cost, u)`` on a finest-level image: the task ends as SWITCHED after this
    iteration's command (the navigation stage switches elements without stopping the robot)."""

    stop: Callable[[int, float, np.ndarray], str | None]

    def check(self, s: TaskState) -> Verdict | None:
        why = self.stop(s.k, s.cost, s.u) if s.finest_image else None
        return (Outcome.SWITCHED, why) if why else None


@dataclass(frozen=True)
class Bootstrap:
    """The start hook (module doc): on the first image, the bootstrap's registration; applied, the
    iteration is its command and the task goes on on the finest level (``then_finest``; False: the
    ladder where it is, an ablation)."""

    target: ServoTarget
    settings: ServoSettings
    then_finest: bool = True

    def applied(self, s: TaskState) -> bool:
        """Whether this iteration was the bootstrap's command."""
        if s.frame is None or s.res.bootstrap is not None:
            return False
        twist, s.res.bootstrap = bootstrap_twist(self.target, s.frame, self.settings)
        if twist is None:
            return False
        s.res.iterations = s.k + 1
        s.robot.command(twist, self.settings.dt)
        if self.then_finest:
            s.ladder.finest_only()
        return True


@dataclass(frozen=True)
class FinalRegistration:
    """The convergence hook (module doc): the final registration, and its restart (``restarts``)
    beyond ``final_registration_px`` on trial until the task converges again."""

    target: ServoTarget
    settings: ServoSettings
    restarts: bool

    def restarted(self, s: TaskState) -> bool:
        """Register where the task converged; True: a restart moved the robot, servo again."""
        st = self.settings
        if s.restart is not None and s.restart.open:  # a restart's trial ends here
            if s.restart.judge(s.cost, s.robot, s.res, st.dt):
                s.frame = s.robot.image() or s.frame
        again = s.restart is None and self.restarts
        twist, s.res.final_registration = final_registration_twist(self.target, s.frame, st, again)
        if twist is None:
            return False
        left = s.robot.moved if again else None
        s.robot.command(twist, st.dt)
        s.res.iterations += 1
        if s.res.final_registration.get("restart"):  # far off: servo again from there
            s.res.restarts.append(s.res.final_registration | {"kept": True})
            weak = s.res.final_registration["psr"] < st.bootstrap_psr
            s.res.final_registration = None
            s.restart = _Restart(s.cost, left, weak)
            s.new_level()
            return True
        s.robot.image()  # the image where the task leaves the robot (a tap keeps it)
        return False


@dataclass(frozen=True)
class CoarseGuard:
    """After each command, with the restart on: a coarse level that carried the robot beyond
    ``bound`` [m] from where the task started is converging on another place (back there, on the
    finest level); a restart on trial that carried it beyond ``bound`` from where it left fails."""

    bound: float
    dt: float

    def after_command(self, s: TaskState) -> None:
        if not s.ladder.finest and (away := _distance(s.robot.moved, s.began)) > self.bound:
            s.res.coarse_return = {"iteration": s.k + 1, "level": s.ladder.index, "bound_m": self.bound,
                                   "displacement_m": away}
            s.robot.go_to(s.began, self.dt)
            s.ladder.finest_only()
            s.new_level()
        elif (s.restart is not None and s.restart.open
              and (away := _distance(s.robot.moved, s.restart.left)) > self.bound):
            s.restart.back(s.robot, s.res, f"the servo took the robot {away:.3g} m from where it left, "
                           f"beyond the {self.bound:.3g} m expected", self.dt)
            s.new_level()


@dataclass(frozen=True)
class TaskParts:
    """The named parts of one positioning task: its stopping criteria (in the order they are judged),
    the divergence test of each image, the caller's switch, and the hooks (None where off)."""

    criteria: tuple[Criterion, ...]
    divergence: Divergence
    switch: Switch | None = None
    bootstrap: Bootstrap | None = None
    final: FinalRegistration | None = None
    guard: CoarseGuard | None = None
    restarts: bool = False  # the final registration's restart is on (the robot's odometry is kept)

    @classmethod
    def make(cls, target: ServoTarget, settings: ServoSettings, criterion: str, goal_wMc, truth, stop,
             coarse_after_bootstrap: bool = False) -> TaskParts:
        """The parts ``settings`` and ``criterion`` name."""
        st = settings
        restarts = st.final_registration != "none" and st.final_registration_restart
        if criterion == "navigability":
            criteria: tuple[Criterion, ...] = (Navigability(st.eps_v),)
        else:
            criteria = (Evaluation(goal_wMc, truth, st.eps_d, st.eps_o),)
            if st.give_up_ratio > 0:
                criteria += (EarlyExit(st.give_up_ratio, st.eps_d),)
            if st.settle_images > 0:
                criteria += (Settled(st.settle_images),)
            if st.progress_images > 0:
                criteria += (NoProgress(st.progress_images),)
            if st.false_convergence:
                criteria += (FalseConvergence(st.eps_v, st.false_convergence_margin, st.dt),)
            criteria += (Stall(st.stall, st.eps_d, st.dt),)
        final = (FinalRegistration(target, st, restarts)
                 if criterion == "navigability" and st.final_registration != "none" else None)
        return cls(criteria, Divergence(st.patience), None if stop is None else Switch(stop),
                   Bootstrap(target, st, not coarse_after_bootstrap) if st.bootstrap else None, final,
                   CoarseGuard(st.bootstrap_max, st.dt) if restarts and st.bootstrap_max is not None
                   else None, restarts)


def budget_reason(settings: ServoSettings, criterion: str, u_least: float, d_least: float) -> str:
    """Why a task ran out of iterations, for a user: the criterion that was never met, how near it
    came, and the key that moves it."""
    head = f"max iterations (eps_t): {settings.eps_t} iterations"
    if criterion == "navigability":
        if not np.isfinite(u_least) or settings.eps_v <= 0:
            return head + (", no image on the finest level" if not np.isfinite(u_least) else "")
        return (f"{head} without the navigability criterion: |u| came down to {u_least:.3g} at least, "
                f"{u_least / settings.eps_v:.3g} x eps_v = {settings.eps_v:.3g} (a floor of noise or of "
                "a changed world: raise servo.eps_v, or leave it to the field profile)")
    if not np.isfinite(d_least):
        return head
    return (f"{head} without the evaluation criteria: the position error came down to {d_least:.3g} m "
            f"at least, against eps_d = {settings.eps_d:.3g} m (raise servo.eps_d or servo.eps_t)")


def _distance(aMb: np.ndarray, aMc: np.ndarray) -> float:
    """Distance (m) between two camera positions given in one frame."""
    return float(np.linalg.norm(aMb[:3, 3] - aMc[:3, 3]))


@dataclass
class _Restart:
    """A task's restart (module doc), on trial until the task converges again: the cost where it had
    converged, where that was (the task's odometry), and whether its peak was weak (below
    ``bootstrap_psr``: kept only when the cost ends lower)."""

    cost: float
    left: np.ndarray
    weak: bool
    open: bool = True

    def judge(self, cost: float, robot: Odometry, res: ServoResult, dt: float) -> bool:
        """The task converged again with ``cost``: keep the restart, or go back (True)."""
        res.restarts[-1].update(cost_left=self.cost, cost_there=cost)
        self.open = False
        if self.weak and not cost < self.cost:
            self.back(robot, res, f"cost {cost:.3g} there, not below {self.cost:.3g}", dt)
            return True
        return False

    def back(self, robot: Odometry, res: ServoResult, why: str, dt: float) -> None:
        """The restart failed its trial: the robot goes back to where the task had converged."""
        robot.go_to(self.left, dt)
        res.iterations += 1
        res.restarts[-1]["kept"] = False
        res.restarts[-1]["reason"] += f"; gone back: {why}"
        self.open = False


class CoarseToFine:
    """The levels of a positioning task and the level-switch rule (module doc).

    ``target``/``law`` are those of the current level; the finest level runs ``law`` (the task's own,
    possibly a wrapper such as the navigation's look-ahead), the coarse ones a plain law of
    ``settings`` on ``target.coarse``, made when first needed; a singular coarse level is skipped.
    """

    def __init__(self, target: ServoTarget, law, settings: ServoSettings) -> None:
        self.settings = settings
        self.targets = target.levels if settings.levels > 1 else (target,)
        self.fine_law = law
        self.index = -1
        self.finer()

    @property
    def finest(self) -> bool:
        return self.index == len(self.targets) - 1

    @property
    def target(self) -> ServoTarget:
        return self.targets[self.index]

    def finer(self) -> bool:
        """Move to the next finer usable level; False when already on the finest."""
        while not self.finest:
            self.index += 1
            self.best, self.waited, self.used, self.u_max = np.inf, 0, 0, 0.0
            if self.finest:
                self.law = self.fine_law
                return True
            try:
                self.law = self.target.law(self.coarse_settings)
                return True
            except SingularTask:
                continue
        return False

    @property
    def coarse_settings(self) -> ServoSettings:
        """The coarse levels' settings: the task's, less the tilts :func:`coarse_dof` leaves out."""
        dof = coarse_dof(self.settings.dof)
        same = dof == tuple(self.settings.dof)
        return self.settings if same else dataclasses.replace(self.settings, dof=dof)

    def finest_only(self) -> None:
        """Leave the coarse levels: the task goes on on the finest one."""
        self.index = len(self.targets) - 1
        self.law = self.fine_law

    def observe(self, cost: float, u: np.ndarray) -> bool:
        """Record the cost and command of the current level's last image; move finer when the rule
        holds."""
        if self.finest:
            return False
        st = self.settings
        self.used += 1
        un = float(np.linalg.norm(u))
        self.u_max = max(self.u_max, un)
        if cost < self.best:
            self.best, self.waited = cost, 0
        else:
            self.waited += 1
        cap = max(1, st.eps_t // len(self.targets))
        if (self.waited >= st.level_patience or self.used >= cap
                or (self.used > 1 and un <= st.level_tol * self.u_max)):
            return self.finer()
        return False


def hop_settings(settings: ServoSettings, wMa: np.ndarray | None, wMb: np.ndarray, focal_px: float | None,
                 depth_m: float | None, gate: float | None) -> ServoSettings:
    """``settings`` for a task from camera pose ``wMa`` to a target taken at ``wMb`` (4 x 4 each;
    ``wMa`` None: not known, as a first element's start): where the bootstrap is on, its gate
    ``bootstrap_max`` at ``gate`` [m] unless the settings set one, and the bootstrap, and its yaw and
    scale search, only where the hop needs them (:func:`~servonav.registration.hop_needs_bootstrap`
    at the target's focal length ``focal_px`` and depth ``depth_m``,
    :func:`~servonav.registration.hop_needs_similarity`). The planner's edges and domain probes and
    the navigation's elements take their settings from it alike."""
    if not settings.bootstrap:
        return settings
    change: dict = {}
    if settings.bootstrap_max is None and gate is not None:
        change["bootstrap_max"] = gate
    if wMa is not None:
        if not hop_needs_bootstrap(wMa, wMb, focal_px, depth_m, settings.final_registration_px):
            change["bootstrap"] = False  # a hop within the servo's own reach
        elif settings.bootstrap_similarity:
            change["bootstrap_similarity"] = hop_needs_similarity(wMa, wMb)
    return dataclasses.replace(settings, **change) if change else settings


def bootstrap_twist(target: ServoTarget, frame, settings: ServoSettings) -> tuple[np.ndarray | None, dict]:
    """The bootstrap's twist from ``frame`` ``(image, mask)`` to ``target`` under the gate of
    ``settings`` (None if refused) and its decision (a dict, for the log)."""
    similarity = 5 in settings.dof and settings.bootstrap_similarity  # wz: yaw too, scale with vz
    width = None if settings.max_width is None else min(settings.max_width, BOOTSTRAP_WIDTH)
    return _registration_twist(target, frame, settings, settings.feature, similarity,
                               settings.bootstrap_psr, settings.bootstrap_max, check_cost=similarity,
                               scale=2 in settings.dof, width=width)


FINAL_REGISTRATION_SIGMA = 1.0  # the final registration's feature σ [px] (its descriptor's scale)
# With ``max_width`` set, the bootstrap registers on the first pyramid level at most this wide [px]:
# the resolution bench_crossdate measures it at (160 x 120); it puts the robot within a pixel or two
# of the target there, and the servo's finest level takes it from there.
BOOTSTRAP_WIDTH = 160


def final_registration_search(settings: ServoSettings) -> tuple[FeatureSpec, int | None, int | None]:
    """``(feature, width, search_width)`` of the final registration (:func:`_registration_twist`'s):
    CFOG of :data:`FINAL_REGISTRATION_SIGMA` on the level at most ``max_width`` wide, every shift
    searched at most :data:`BOOTSTRAP_WIDTH` wide (None, None: the images themselves); the one source
    of the task's registration and of :func:`prepare_registrations`."""
    spec = FeatureSpec(settings.final_registration, FINAL_REGISTRATION_SIGMA)
    return spec, settings.max_width, None if settings.max_width is None else BOOTSTRAP_WIDTH


def registration_reference(target: ServoTarget, level: int) -> Reference | np.ndarray:
    """The target's image on pyramid level ``level`` (0: itself): the
    :class:`~servonav.registration.Reference` :func:`prepare_registrations` made for it, else the
    image (the process cache keeps its spectra, keyed by its bytes)."""
    hit = target.__dict__.get("_references", {}).get(level)
    if hit is None:
        hit = target.image
        if level:
            hit = PyramidLevel(level).map(hit, np.isfinite(hit))[0]
    return hit


def prepare_registrations(target: ServoTarget, settings: ServoSettings) -> ServoTarget:
    """``target``, with what its final registration reads of the desired image alone made and kept
    now (:meth:`~servonav.registration.Reference.prepare`), as its interaction matrix is: the
    navigation makes each element's target before its task, which then ends without that half
    (bench_servo: the whole task with and without it). A target without an image, or settings
    without a final registration, are left as they are. A planner's targets are not prepared:
    its probes end on the evaluation criteria, which run no final registration."""
    if settings.final_registration == "none" or target.image is None or target.camera is None:
        return target
    spec, width, search_width = final_registration_search(settings)
    level = finest_level(target.camera.width, width)
    refs = target.__dict__.setdefault("_references", {})
    if level not in refs:
        refs[level] = Reference(registration_reference(target, level))
    refs[level].prepare(spec, search_width)
    return target


def final_registration_twist(target: ServoTarget, frame, settings: ServoSettings, restart: bool = False
                             ) -> tuple[np.ndarray | None, dict]:
    """The final registration's translation twist from ``frame`` to ``target`` and its decision (a
    dict). Within ``final_registration_px`` it is applied; beyond, with ``restart``, it is applied
    when it is within ``bootstrap_max`` (if set), the decision then saying ``restart`` (the task
    servoes again from there, module doc); else None (refused)."""
    spec, width, search_width = final_registration_search(settings)
    if target.camera is None or target.depth is None:
        return _registration_twist(target, frame, settings, spec, False, 0.0, None, check_cost=False)
    bound = settings.final_registration_px * target.depth / target.camera.fx
    twist, dec = _registration_twist(target, frame, settings, spec, False, 0.0,
                                     None if restart else bound, check_cost=False,
                                     width=width, search_width=search_width)
    if twist is None or dec["displacement_m"] <= bound:
        return twist, dec
    if settings.bootstrap_max is None or dec["displacement_m"] <= settings.bootstrap_max:
        dec["restart"] = True
        dec["reason"] = (f"restart: {dec['displacement_m']:.3g} m beyond the {bound:.3g} m of a final "
                         f"registration, psr {dec['psr']:.1f}")
        return twist, dec
    dec["applied"], dec["max_displacement_m"] = False, bound
    dec["reason"] = (f"refused: displacement {dec['displacement_m']:.3g} m beyond the {bound:.3g} m "
                     f"expected, and no restart (psr {dec['psr']:.1f}, bound {settings.bootstrap_max})")
    return None, dec


def _registration_twist(target: ServoTarget, frame, settings: ServoSettings, spec: FeatureSpec,
                        rotation_and_scale: bool, min_psr: float, max_displacement: float | None,
                        check_cost: bool = True, scale: bool = True, width: int | None = None,
                        search_width: int | None = None) -> tuple[np.ndarray | None, dict]:
    """:func:`~servonav.registration.bootstrap` of ``frame`` to ``target`` as a twist in the task's
    DoF (None if refused) and its decision (a dict, for the log); on the first pyramid level at most
    ``width`` pixels wide (None: the images themselves), its translation searched coarse to fine from
    one at most ``search_width`` wide (None: every shift at that level)."""
    if target.image is None or target.camera is None or target.depth is None:
        return None, {"applied": False, "reason": "refused: the target has no image, camera or depth"}
    img, mask = frame
    camera = target.camera
    level = finest_level(camera.width, width)
    desired = registration_reference(target, level)
    if level:
        lv = PyramidLevel(level)
        camera = lv.camera(camera)
        img, mask = lv.map(img, mask)
    current = np.where(mask, img, np.nan).astype(np.float32)
    twist, dec = bootstrap(desired, current, camera, target.depth,
                           rotation_and_scale=rotation_and_scale, spec=spec, min_psr=min_psr,
                           max_displacement=max_displacement, dt=settings.dt, check_cost=check_cost,
                           scale=scale, search_width=search_width)
    if twist is not None:
        twist = np.where(np.isin(np.arange(6), settings.dof), twist, 0.0)
    out = dec.to_json()
    if level:  # the shift in the camera's pixels, and the width it was registered at
        out["shift_px"] = [v * 2.0**level for v in out["shift_px"]]
        out["registered_width_px"] = camera.width
    return twist, out


def _level_step(ladder: CoarseToFine, frame, min_overlap: float
                ) -> tuple[np.ndarray, float] | tuple[Outcome, str]:
    """Error, cost and command on the ladder's current level for one frame; a coarse level that lost
    the view or is singular hands over to the next finer one. Returns ``(u, cost)``, or the outcome
    and reason of the failure."""
    img, mask = frame
    while True:
        target, law = ladder.target, ladder.law
        e, common = target.error(img, mask)
        n_common = int(common.sum())
        if n_common < min_overlap * law.n_support:
            if ladder.finer():
                continue
            return (Outcome.LEFT_TEXTURE,
                    f"view left the texture ({n_common / max(law.n_support, 1):.0%} overlap)")
        try:
            u = law.velocity(e, common if n_common < law.n_support else None)
        except SingularTask as exc:
            if ladder.finer():
                continue
            return Outcome.SINGULAR, f"singular interaction matrix: {exc}"
        return u, float(np.dot(e, e) / n_common)


def _finish(res: ServoResult, truth, goal_wMc, t0: float) -> ServoResult:
    res.seconds = time.perf_counter() - t0
    if truth is not None:
        res.final_wMc = truth()
        if goal_wMc is not None:
            res.position_error, res.rotation_error = pose_error(res.final_wMc, goal_wMc)
    return res
