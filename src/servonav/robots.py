"""Robot wrappers: one base for the objects that stand between a positioning task and a robot.

A robot is anything with ``image() -> (image, mask) | None``, ``command(twist, dt)`` (a camera-frame
twist ``(6,)`` in m/s and rad/s held for ``dt`` seconds) and optionally ``fault`` (a str once it cannot
go on), ``gravity_direction() -> (3,) | None`` (an IMU's: the unit direction of gravity in the
camera frame) and ``altitude() -> float | None`` (an altimeter's: the camera's height over the
model's datum, metres; a barometer referenced to it, or a rangefinder over flat ground); see
:class:`servonav.servo.Robot`. A wrapper forwards them and changes one; it has no ``true_pose``, so
code that only holds a wrapper cannot read the ground truth.
"""

from __future__ import annotations

import numpy as np

from .geometry import integrate, inverse
from .registration import displacement_twist


class RobotWrapper:
    """Forwards ``image()``, ``command()`` and ``fault`` to ``robot``; subclasses override one."""

    def __init__(self, robot) -> None:
        self.robot = robot

    @property
    def fault(self) -> str | None:
        return getattr(self.robot, "fault", None)

    def image(self) -> tuple[np.ndarray, np.ndarray] | None:
        return self.robot.image()

    def command(self, twist: np.ndarray, dt: float) -> None:
        self.robot.command(twist, dt)

    def gravity_direction(self) -> np.ndarray | None:
        return gravity_direction(self.robot)

    def altitude(self) -> float | None:
        return altitude(self.robot)


def gravity_direction(robot) -> np.ndarray | None:
    """``robot.gravity_direction()`` (unit, in the camera frame: an IMU's), or None: no IMU."""
    return _read(robot, "gravity_direction")


def altitude(robot) -> float | None:
    """``robot.altitude()`` (the camera's height over the model's datum, m: an altimeter's), or None."""
    return _read(robot, "altitude")


def _read(robot, sensor: str):
    """``robot.<sensor>()``, or None where the robot has no such sensor."""
    measure = getattr(robot, sensor, None)
    return None if measure is None else measure()


class FrameTap(RobotWrapper):
    """Remembers the last frame the robot gave (``frame``: ``(image (H, W) float32, mask (H, W)
    bool)``; None before the first), so that memory access can measure it against other elements
    too; a dropped frame (None) leaves the last one."""

    def __init__(self, robot) -> None:
        super().__init__(robot)
        self.frame: tuple[np.ndarray, np.ndarray] | None = None

    def image(self) -> tuple[np.ndarray, np.ndarray] | None:
        frame = self.robot.image()
        if frame is not None:
            self.frame = frame
        return frame


class Odometry(RobotWrapper):
    """Integrates the commands it forwards: ``moved`` is the camera's displacement (4, 4) since the
    wrapper was made, as commanded (the robot's own odometry over one task or one mission, never a
    position in the world); :meth:`go_to` commands the robot back to an earlier ``moved``.

    ``gravity``: the direction of gravity (3,) in the camera frame where the wrapper was made, if
    known (e.g. the memory's first image was taken there); :meth:`gravity_direction` then carries it
    along the commands, where the robot has no IMU of its own (an IMU's is preferred)."""

    def __init__(self, robot, gravity: np.ndarray | None = None) -> None:
        super().__init__(robot)
        self.moved = np.eye(4)
        self.start_gravity = None if gravity is None else np.asarray(gravity, dtype=float)

    def gravity_direction(self) -> np.ndarray | None:
        measured = super().gravity_direction()
        if measured is not None or self.start_gravity is None:
            return measured
        return self.moved[:3, :3].T @ self.start_gravity

    def command(self, twist: np.ndarray, dt: float) -> None:
        self.robot.command(twist, dt)
        self.moved = integrate(self.moved, twist, dt)

    def go_to(self, moved: np.ndarray, dt: float) -> None:
        """One command from here to the displacement ``moved`` (since the wrapper was made)."""
        self.command(displacement_twist(inverse(self.moved) @ moved, dt), dt)
