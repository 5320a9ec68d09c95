"""The kinematic robot: a free-flying camera that executes twists exactly (SE(3) exponential map)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..geometry import integrate
from .onboard import Onboard, OnboardSensors
from .world import PoseHistory

View = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]
Sense = Callable[[np.ndarray, float], "tuple[np.ndarray, np.ndarray] | None"]


def nadir_tilt(wMc: np.ndarray) -> float:
    """Angle (rad) between the optical axis and the downward vertical."""
    return float(np.arccos(np.clip(-wMc[2, 2], -1.0, 1.0)))


class KinematicRobot(OnboardSensors):
    """A camera at ``wMc`` whose images come from ``view(wMc)``.

    With ``view`` rendering the model this is the virtual configuration; rendering a world, the
    hybrid one. ``sense(wMc, t)`` (e.g. :meth:`World.frame`), when given, replaces ``view`` and may
    return ``None`` (dropped frame); ``latency`` delivers the view of the pose the robot had ``L``
    seconds earlier (late frames).

    Workspace of an arm (the thesis' robot reached 67 cm and its 6-DoF mission ended on a joint
    limit): ``reach`` (metres from ``base``), ``z_range`` and ``tilt_limit`` (rad, the wrist's range
    as the largest angle of the optical axis from the nadir). A command that would leave the workspace
    is not executed and sets ``fault`` (the positioning task then ends with that reason).

    ``imu`` (σ, rad) and ``altimeter`` (σ, m), seeded by ``imu_seed``: the robot's IMU and altimeter
    (:class:`~servonav.worlds.onboard.Onboard`; None: none), read by :meth:`gravity_direction` and
    :meth:`altitude`.
    """

    def __init__(
        self,
        view: View,
        wMc: np.ndarray,
        reach: float | None = None,
        base: np.ndarray | None = None,
        z_range: tuple[float, float] | None = None,
        *,
        sense: Sense | None = None,
        latency: PoseHistory | None = None,
        tilt_limit: float | None = None,
        imu: float | None = None,
        imu_seed: int = 0,
        altimeter: float | None = None,
    ) -> None:
        self.view, self.sense, self.latency = view, sense, latency
        self.wMc = np.array(wMc, dtype=float)
        self.reach = reach
        self.base = np.zeros(3) if base is None else np.asarray(base, dtype=float)
        self.z_range = z_range
        self.tilt_limit = tilt_limit
        self.fault: str | None = None
        self.time = 0.0
        self.onboard = Onboard(imu, altimeter, imu_seed)
        if latency is not None:
            latency.record(0.0, self.wMc)

    def image(self) -> tuple[np.ndarray, np.ndarray] | None:
        seen = self.wMc if self.latency is None else self.latency.seen(self.time)[0]
        if self.sense is not None:
            return self.sense(seen, self.time)
        return self.view(seen)

    def command(self, twist: np.ndarray, dt: float) -> None:
        new = integrate(self.wMc, twist, dt)
        p = new[:3, 3]
        if self.reach is not None and np.linalg.norm(p - self.base) > self.reach:
            self.fault = f"reach limit ({self.reach:.3f} m from the base)"
            return
        if self.z_range is not None and not (self.z_range[0] <= p[2] <= self.z_range[1]):
            self.fault = f"workspace limit (z = {p[2]:.3f} m outside {self.z_range})"
            return
        if self.tilt_limit is not None and nadir_tilt(new) > self.tilt_limit:
            self.fault = (f"joint limit (wrist: camera tilt {np.degrees(nadir_tilt(new)):.1f} deg > "
                          f"{np.degrees(self.tilt_limit):.1f} deg)")
            return
        self.wMc = new
        self.time += dt
        if self.latency is not None:
            self.latency.record(self.time, self.wMc)

    def true_pose(self) -> np.ndarray:
        """Ground truth, for the experiment logger and the evaluation criteria only."""
        return self.wMc
