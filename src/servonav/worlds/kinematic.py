"""The kinematic robot: a free-flying camera that executes twists exactly (SE(3) exponential map)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..geometry import integrate

View = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]


class KinematicRobot:
    """A camera at ``wMc`` whose images come from ``view(wMc)``.

    With ``view`` rendering the model this is the virtual configuration; rendering a world, the
    hybrid one. ``reach`` (metres from ``base``) and ``z_range`` emulate an arm's workspace: a command
    that would leave it is not executed and sets ``fault`` (the task then ends with that reason).
    """

    def __init__(
        self,
        view: View,
        wMc: np.ndarray,
        reach: float | None = None,
        base: np.ndarray | None = None,
        z_range: tuple[float, float] | None = None,
    ) -> None:
        self.view = view
        self.wMc = np.array(wMc, dtype=float)
        self.reach = reach
        self.base = np.zeros(3) if base is None else np.asarray(base, dtype=float)
        self.z_range = z_range
        self.fault: str | None = None
        self.time = 0.0

    def image(self) -> tuple[np.ndarray, np.ndarray]:
        return self.view(self.wMc)

    def command(self, twist: np.ndarray, dt: float) -> None:
        new = integrate(self.wMc, twist, dt)
        p = new[:3, 3]
        if self.reach is not None and np.linalg.norm(p - self.base) > self.reach:
            self.fault = f"reach limit ({self.reach:.3f} m from the base)"
            return
        if self.z_range is not None and not (self.z_range[0] <= p[2] <= self.z_range[1]):
            self.fault = f"workspace limit (z = {p[2]:.3f} m outside {self.z_range})"
            return
        self.wMc = new
        self.time += dt

    def true_pose(self) -> np.ndarray:
        """Ground truth, for the experiment logger and the evaluation criteria only."""
        return self.wMc
