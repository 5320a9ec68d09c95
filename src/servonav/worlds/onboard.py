"""A simulated robot's own sensors besides its camera: an IMU's direction of gravity and an altimeter's
height, read from the robot's true pose with seeded noise.

Every simulated robot that has them answers ``gravity_direction()`` and ``altitude()`` (the
:class:`servonav.servo.Robot` protocol) through one :class:`Onboard`, so the navigation's holds read
the same model on the kinematic robot, the quadrotor and the MuJoCo drone.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..geometry import GRAVITY, rotation_from_thetau


class Onboard:
    """An IMU and an altimeter on a robot (either may be absent).

    ``imu``: the direction of gravity in the camera frame is off by a seeded Gaussian tilt of ``imu``
    radians (σ, per axis); None: no IMU. ``altimeter``: the camera's height over the model's datum
    (z = 0) is off by seeded Gaussian noise of ``altimeter`` metres (σ); None: no altimeter. Noise is
    drawn once per instant of the robot's clock (read again before the robot moved on, the same: the
    noise sequence does not depend on how often the code asks), from generators seeded by ``seed``.
    """

    def __init__(self, imu: float | None = None, altimeter: float | None = None, seed: int = 0) -> None:
        self.imu, self.altimeter = imu, altimeter
        self._imu_rng = np.random.default_rng(seed)
        self._altimeter_rng = np.random.default_rng((seed, 1))
        self._samples: dict[str, tuple[float, object]] = {}

    def gravity_direction(self, wMc: np.ndarray, time: float) -> np.ndarray | None:
        """The IMU's direction of gravity in the frame of the camera at ``wMc`` (None without one)."""
        if self.imu is None:
            return None
        g = wMc[:3, :3].T @ GRAVITY
        if self.imu > 0:
            tilt = self._sample("imu", time, lambda: self._imu_rng.normal(0.0, self.imu, 2))
            g = rotation_from_thetau(np.append(tilt, 0.0)) @ g
        return g

    def altitude(self, wMc: np.ndarray, time: float) -> float | None:
        """The altimeter's height of the camera at ``wMc`` over the datum (m; None without one)."""
        if self.altimeter is None:
            return None
        noise = self._sample("altimeter", time, lambda: self._altimeter_rng.normal(0.0, self.altimeter)
                             if self.altimeter > 0 else 0.0)
        return float(wMc[2, 3] + noise)

    def _sample(self, sensor: str, time: float, draw: Callable[[], object]):
        last = self._samples.get(sensor)
        if last is None or last[0] != time:
            last = self._samples[sensor] = (time, draw())
        return last[1]


class OnboardSensors:
    """A robot's ``gravity_direction()`` and ``altitude()`` (the :class:`servonav.servo.Robot`
    protocol): its :class:`Onboard` read at its ``true_pose()`` and clock ``time``."""

    onboard: Onboard

    def gravity_direction(self) -> np.ndarray | None:
        """The IMU's direction of gravity in the camera frame (None without one)."""
        return self.onboard.gravity_direction(self.true_pose(), self.time)

    def altitude(self) -> float | None:
        """The altimeter's height of the camera over the model's datum (m; None without one)."""
        return self.onboard.altitude(self.true_pose(), self.time)
