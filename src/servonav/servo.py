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
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from .camera import Camera
from .control import ControlLaw, SingularTask, dof_indices
from .features import (
    FeatureSpec,
    gradients,
    luminance_interaction,
    normalize,
    preprocess,
    zn_interaction,
)
from .geometry import matrix_to_pose, pose_error
from .outcome import Outcome
from .render import plane_inverse_depth


class Robot(Protocol):
    """What a positioning task drives: a camera that gives images and takes camera-frame twists."""

    def image(self) -> tuple[np.ndarray, np.ndarray] | None: ...

    def command(self, twist: np.ndarray, dt: float) -> None: ...


@dataclass(frozen=True)
class ServoSettings:
    """Parameters of a positioning task (the ``[servo]`` table of a mission file)."""

    feature: FeatureSpec = FeatureSpec("zn")
    law: str = "gauss-newton"
    gain: float = 1.0
    mu: float = 0.01
    dof: tuple[int, ...] = (0, 1)
    eps_d: float = 5e-4
    eps_o: float = 1.74e-6
    eps_t: int = 500
    eps_v: float = 1e-4
    dt: float = 1.0
    depth: str = "plane"  # "plane": exact per-pixel Z at the desired pose; "constant": constant_z
    constant_z: float | None = None
    patience: int = 100  # consecutive iterations of rising cost that count as divergence
    min_overlap: float = 0.5  # fraction of the desired support that must stay visible
    mu_switch: int | None = None  # LM: after this many iterations use mu_final (ViSP's schedule)
    mu_final: float = 1e-4
    stall: float = 0.01  # evaluation mode: ‖u dt‖ < stall * eps_d for 5 iterations = stuck
    # Evaluation mode, on for planning (planning.navigability): fail on a *false convergence*.
    # Online, the navigation stage switches on
    # ‖u‖ < ε_v (Eq. 4.5), so an edge that passes the evaluation criteria only by crawling across a
    # plateau would be left early: not navigable. Failure when ‖u‖ < margin·ε_v (headroom for the
    # world's noise and illumination) while the step is under a fifth of the distance still to go.
    false_convergence: bool = False
    false_convergence_margin: float = 3.0
    # Robust M-estimator in the control law (IRLS, control.ControlLaw): "none" | "huber" | "tukey";
    # robust_c: its tuning constant in units of the MAD scale (None: 1.345 Huber, 4.685 Tukey).
    robust: str = "none"
    robust_c: float | None = None

    @classmethod
    def make(cls, dof: int | str | Sequence[str] = 2, **kw) -> ServoSettings:
        return cls(dof=dof_indices(dof), **kw)


@dataclass
class Target:
    """A desired feature ``s*`` with its support mask and interaction matrix ``L`` (N x 6)."""

    s: np.ndarray
    support: np.ndarray
    L: np.ndarray
    spec: FeatureSpec
    image: np.ndarray | None = None
    pose: np.ndarray | None = None  # the pose the desired image was taken from, if known

    @property
    def weight(self) -> np.ndarray:
        """The support as a float32 0/1 vector (cached)."""
        w = self.__dict__.get("_weight")
        if w is None:
            w = self.__dict__["_weight"] = self.support.astype(np.float32)
        return w

    def law(self, settings: ServoSettings) -> ControlLaw:
        return ControlLaw(self.L, self.support, settings.dof, settings.law, settings.gain, settings.mu,
                          robust=settings.robust, robust_c=settings.robust_c)


def make_target(
    settings: ServoSettings,
    camera: Camera,
    image: np.ndarray,
    mask: np.ndarray | None = None,
    wMc: np.ndarray | None = None,
) -> Target:
    """Desired feature and its interaction matrix from a desired image.

    Depth: the exact plane depth at ``wMc`` when ``settings.depth == "plane"`` and ``wMc`` is known,
    else the constant ``settings.constant_z`` (or the camera height of ``wMc``, or 1 m).
    """
    spec = settings.feature
    if mask is None:
        mask = np.isfinite(image)
    pre, pmask = preprocess(spec, image, mask)
    gu, gv, gmask = gradients(pre, pmask)
    if settings.depth == "plane" and wMc is not None:
        a, h = plane_inverse_depth(camera, wMc)
        x, y = camera.normalized_grid
        inv_z = a[0] * x + a[1] * y + a[2]
    else:
        z = settings.constant_z or (float(wMc[2, 3]) if wMc is not None else 1.0)
        inv_z = 1.0 / z
    L = luminance_interaction(camera, gu, gv, inv_z)
    support = (gmask & pmask).reshape(-1)
    flat = pre.reshape(-1)
    if spec.normalized:
        s, _, std = normalize(flat, support)
        L = zn_interaction(L, s, support, std)
    else:
        s = np.where(support, flat, 0.0).astype(np.float32)
    L[~support] = 0.0
    pose = None if wMc is None else matrix_to_pose(wMc)
    return Target(s, support, L, spec, image, pose)


def current_error(target: Target, image: np.ndarray, mask: np.ndarray):
    """Error ``e = s - s*`` (N,) float32, zero off the common support, and that support (bool).

    Vectorised with weighted dot products (no fancy indexing): about 0.3 ms at 320x240.
    """
    pre, pmask = preprocess(target.spec, image, mask)
    flat = pre.reshape(-1)
    if pmask.all():
        common, w = target.support, target.weight
    else:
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

    @property
    def ms_per_iteration(self) -> float:
        return 1e3 * self.seconds / max(self.iterations, 1)

    def end(self, outcome: Outcome, reason: str) -> None:
        """Record how the task ended; ``converged`` follows the outcome."""
        self.outcome, self.reason, self.converged = outcome, reason, outcome.success

    def to_json(self) -> dict:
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
            "costs": [float(c) for c in self.costs],
            "velocities": [np.asarray(v).tolist() for v in self.velocities],
        }


def positioning_task(
    robot: Robot,
    target: Target,
    settings: ServoSettings,
    criterion: str = "evaluation",
    goal_wMc: np.ndarray | None = None,
    truth: Callable[[], np.ndarray] | None = None,
    log: bool = True,
    law: ControlLaw | None = None,
    on_iteration: Callable[[int, float, np.ndarray], None] | None = None,
    stop: Callable[[int, float, np.ndarray], str | None] | None = None,
) -> ServoResult:
    """Servo ``robot`` to ``target`` until ``criterion`` holds or the task fails (see module doc).

    ``criterion="evaluation"`` needs ``goal_wMc`` and ``truth``; ``"navigability"`` needs neither.
    ``stop(k, cost, u)``, called on every iteration that had an image, may end the task as a success:
    it returns the reason (a str) or None; the command ``u`` of that iteration is still executed (the
    navigation stage uses it to switch memory elements without stopping the robot); the outcome is
    then :attr:`~servonav.outcome.Outcome.SWITCHED`. ``ServoResult.outcome`` says how the task ended.
    """
    if criterion not in ("evaluation", "navigability"):
        raise ValueError(f"unknown criterion {criterion!r}")
    if criterion == "evaluation" and (goal_wMc is None or truth is None):
        raise ValueError("the evaluation criteria need the goal pose and the ground truth")
    t0 = time.perf_counter()
    res = ServoResult(False, "max iterations (eps_t)", 0)
    try:
        law = law or target.law(settings)
    except SingularTask as exc:
        res.end(Outcome.SINGULAR, f"singular interaction matrix: {exc}")
        return _finish(res, truth, goal_wMc, t0)
    best, rising, stalled, prev_cost = np.inf, 0, 0, np.inf
    u = np.zeros(6)
    need_overlap = settings.min_overlap * law.n_support
    for k in range(settings.eps_t):
        if k == settings.mu_switch and settings.law == "levenberg-marquardt":
            law.set_mu(settings.mu_final)
        fault = getattr(robot, "fault", None)
        if fault:
            res.end(Outcome.FAULT, f"robot fault: {fault}")
            break
        frame = robot.image()
        if frame is not None:  # None: dropped frame, keep the last command
            img, mask = frame
            e, common = current_error(target, img, mask)
            n_common = int(common.sum())
            if n_common < need_overlap:
                res.end(Outcome.LEFT_TEXTURE,
                        f"view left the texture ({n_common / max(law.n_support, 1):.0%} overlap)")
                break
            c = float(np.dot(e, e) / n_common)
            try:
                u = law.velocity(e, common if n_common < law.n_support else None)
            except SingularTask as exc:
                res.end(Outcome.SINGULAR, f"singular interaction matrix: {exc}")
                break
            if log:
                res.costs.append(c)
                res.velocities.append(u.copy())
            rising = rising + 1 if c > prev_cost else 0
            prev_cost, best = c, min(best, c)
            if rising >= settings.patience:
                res.end(Outcome.DIVERGED, f"diverged (cost rose {rising} iterations in a row)")
                break
        res.iterations = k + 1
        if on_iteration is not None:
            on_iteration(k, prev_cost, u)
        if criterion == "navigability" and frame is not None and np.linalg.norm(u) < settings.eps_v:
            res.end(Outcome.CONVERGED, "navigability criterion (|u| < eps_v)")
            break
        if criterion == "evaluation":
            wMc = truth()
            dpos, drot = pose_error(wMc, goal_wMc)
            if dpos < settings.eps_d and np.all(drot < settings.eps_o):
                res.end(Outcome.CONVERGED, "evaluation criteria (eps_d, eps_o)")
                break
            un = float(np.linalg.norm(u))
            if (settings.false_convergence and frame is not None
                    and un < settings.false_convergence_margin * settings.eps_v
                    and un * settings.dt < 0.2 * dpos):
                res.end(Outcome.FALSE_CONVERGENCE,
                        f"false convergence: |u| = {un:.2g} near eps_v {dpos * 1e3:.2f} mm from "
                        "the goal (the navigation stage could switch here)")
                break
            stalled = stalled + 1 if np.linalg.norm(u) * settings.dt < settings.stall * settings.eps_d else 0
            if stalled >= 5:
                res.end(Outcome.STALLED, f"stalled {dpos * 1e3:.2f} mm from the goal (local minimum)")
                break
        why = stop(k, prev_cost, u) if stop is not None and frame is not None else None
        robot.command(u, settings.dt)
        if log and truth is not None:
            res.poses.append(matrix_to_pose(truth()))
        if why:
            res.end(Outcome.SWITCHED, why)
            break
    return _finish(res, truth, goal_wMc, t0)


def _finish(res: ServoResult, truth, goal_wMc, t0: float) -> ServoResult:
    res.seconds = time.perf_counter() - t0
    if truth is not None:
        res.final_wMc = truth()
        if goal_wMc is not None:
            res.position_error, res.rotation_error = pose_error(res.final_wMc, goal_wMc)
    return res
