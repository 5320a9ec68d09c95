"""Navigability evaluation (fig. 4.2): an edge a -> b is navigable when a virtual positioning task
started at pose a converges to the measurement of pose b under the virtual evaluation criteria
(position error < ε_d, each angle error < ε_o, within ε_t iterations).

One implementation for every sensor: the task is :func:`servonav.servo.positioning_task` (the one
servo loop) on a robot whose measurements come from the sensor model (virtual configuration) or
from a robot factory (hybrid configuration: a robot in the simulated world).
"""

from __future__ import annotations

import dataclasses
import hashlib
from collections.abc import Callable
from typing import Any

import numpy as np

from ..control import SingularTask
from ..outcome import Outcome
from ..registration import bootstrap_gate
from ..servo import ServoSettings, coarsest_side, hop_settings, positioning_task
from ..worlds.kinematic import KinematicRobot
from .interfaces import SensorModel, Verdict
from .virtual_memory import pose_key


class ServoNavigability:
    """:class:`~.interfaces.NavigabilityChecker` by positioning tasks.

    ``robot_factory(wMc) -> robot`` gives the robot of a hybrid task (default: a kinematic robot
    whose view is ``sensor.measure``, i.e. the virtual configuration). The robot must expose
    ``true_pose()`` (ground truth of the simulation) for the evaluation criteria.

    ``false_convergence`` (beyond the thesis, ``[planning] false_convergence``): an edge is navigable
    only if the online switch (‖u‖ < ε_v) cannot fire before it converges
    (:class:`~servonav.servo.ServoSettings`). False: the thesis' evaluation criteria alone
    (ε_d, ε_o, ε_t). ``give_up_ratio`` (``[planning] early_exit``): a task fails as soon as its
    position error exceeds that multiple of its starting error (0: off); ``settle_images`` (with it,
    a pyramid's tasks): once its finest level's best cost has not fallen by 1 % in that many images
    (0: off; :class:`~servonav.servo.Settled`); ``progress_images`` (likewise, a pyramid with the
    bootstrap): once its true position error has not fallen 1 % below its least in that many images
    (:class:`~servonav.servo.NoProgress`). A probe that converges with the bootstrap starts within a
    few pixels of its goal and nears it at almost every image; without it a pyramid's coarse levels
    may approach for longer (bench_defaults' pyramid ZN at 6 DoF: d_min 38 mm without the rule, 30 mm
    with it at 8 images), so there the rule is off.
    """

    def __init__(
        self,
        sensor: SensorModel,
        settings: ServoSettings,
        robot_factory: Callable[[np.ndarray], Any] | None = None,
        false_convergence: bool = True,
        give_up_ratio: float = 0.0,
        settle_images: int = 0,
        progress_images: int = 0,
    ) -> None:
        pyramid = give_up_ratio > 0 and settings.levels > 1
        settings = dataclasses.replace(settings, false_convergence=bool(false_convergence),
                                       give_up_ratio=float(give_up_ratio),
                                       settle_images=int(settle_images) if pyramid else 0,
                                       progress_images=(int(progress_images) if pyramid and settings.bootstrap
                                                        else 0))
        self.sensor, self.settings, self.robot_factory = sensor, settings, robot_factory

    @property
    def dof(self) -> tuple[int, ...]:
        """The twist indices its tasks control (``settings.dof``)."""
        return tuple(self.settings.dof)

    @property
    def false_convergence(self) -> bool:
        """Whether its tasks also fail on a false convergence (``[planning] false_convergence``)."""
        return bool(self.settings.false_convergence)

    def target(self, wMc_b: np.ndarray):
        """The sensor's target (:class:`~servonav.servo.ServoTarget`) of its measurement at ``wMc_b``
        (4, 4, camera in the world)."""
        meas, mask = self.sensor.measure(wMc_b)
        return self.sensor.target(self.settings, meas, mask, wMc_b)

    def target_key(self, wMc_b: np.ndarray) -> tuple | None:
        """What :meth:`target` at ``wMc_b`` is made of: the sensor's measurement there (its bytes'
        digest), the pose and the settings a target reads; checkers of one sensor model at other DoF
        share it where their pyramids are one (:func:`~servonav.servo.coarsest_side`). None where the
        sensor measures in the world (the real configuration's desired images): a noisy view is not
        the same twice, and measuring it for a key would draw from the world's generator."""
        if getattr(self.sensor, "view", None) is not None:
            return None
        meas, mask = self.sensor.measure(wMc_b)
        st = self.settings
        digest = hashlib.blake2b(np.ascontiguousarray(meas, np.float32).tobytes()
                                 + np.ascontiguousarray(mask).tobytes(), digest_size=16).digest()
        return (type(self.sensor).__name__, repr(getattr(self.sensor, "camera", None)), digest,
                pose_key(wMc_b), st.feature, st.levels, st.max_width, st.depth, st.constant_z,
                coarsest_side(st.dof))

    def informative(self, wMc: np.ndarray, target=None) -> bool:
        """Whether the measurement at ``wMc`` can be servoed to at all (its interaction matrix is not
        singular; a textureless view's is). Uses the sensor model only: no robot is built.
        ``target``: the target at ``wMc`` where the caller has made it."""
        try:
            (self.target(wMc) if target is None else target).law(self.settings)
        except SingularTask:
            return False
        return True

    def judge(self, wMc_a: np.ndarray, target, wMc_b: np.ndarray) -> Verdict:
        """One positioning task from ``wMc_a`` to ``target`` (taken at ``wMc_b``; 4, 4 each, camera in
        the world) under the evaluation criteria (ε_d [m], ε_o [rad], ε_t [iterations])."""
        if self.robot_factory is None:
            robot = KinematicRobot(self.sensor.measure, wMc_a)
        else:
            robot = self.robot_factory(wMc_a)
        # the bootstrap, its search and its gate as the navigation will run this hop
        gate = bootstrap_gate(np.stack([wMc_a[:3, 3], wMc_b[:3, 3]]), 1, 0.0)
        st = hop_settings(self.settings, wMc_a, wMc_b, getattr(getattr(target, "camera", None), "fx", None),
                          getattr(target, "depth", None), gate)
        res = positioning_task(robot, target, st, "evaluation", wMc_b, robot.true_pose, log=False)
        unusable = res.iterations == 0 and res.outcome is Outcome.SINGULAR
        return Verdict(bool(res.converged), res.reason, res.iterations, res.position_error,
                       res.seconds, unusable, res.outcome)

    def judge_edge(self, wMc_a: np.ndarray, wMc_b: np.ndarray) -> Verdict:
        """Judge a -> b from scratch (target rendered at b)."""
        return self.judge(wMc_a, self.target(wMc_b), wMc_b)
