"""What the SNA planner needs from a sensor and a servo task — and nothing else (OMPL-like).

The planner never sees images: it asks a :class:`SensorModel` for the measurement at a pose (the
sensor function F applied to the model M of the scene) and a :class:`NavigabilityChecker` whether a
positioning task from pose a reaches the measurement taken at pose b.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from ..outcome import Outcome


class SensorModel(Protocol):
    """A sensor over a scene model.

    ``measure(wMc)`` returns ``(measurement, mask)``: an array (for a camera an image
    ``(height, width)`` float32, NaN = no data) and its boolean validity mask. ``valid(wMc)`` says
    whether a pose sees the model at all (lattice nodes that do not are left out of the graph).
    ``target(settings, measurement, mask, wMc)`` builds the servo target (desired feature and
    interaction matrix, a :class:`servonav.servo.Target`) of a measurement taken at ``wMc``.
    """

    def measure(self, wMc: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(measurement, mask)`` of the model from ``wMc`` (4, 4, sensor in the world)."""

    def valid(self, wMc: np.ndarray) -> bool:
        """Whether the sensor at ``wMc`` (4, 4) sees the model at all."""

    def target(self, settings: Any, measurement: np.ndarray, mask: np.ndarray, wMc: np.ndarray):
        """The :class:`~servonav.servo.ServoTarget` of ``measurement`` taken at ``wMc`` (4, 4)."""

    def description(self) -> dict[str, Any]:
        """The sensor as the memory manifest records it (JSON-ready)."""

    def feature_description(self, settings: Any) -> dict[str, Any]:
        """The feature of ``settings`` as the memory manifest records it (JSON-ready)."""


@dataclass
class Verdict:
    """Outcome of one positioning task judged by the evaluation criteria (ε_d, ε_o, ε_t).

    ``target_unusable`` is True when the desired measurement itself cannot be servoed to (singular
    interaction matrix, e.g. a textureless view): then no edge into that pose can be navigable.
    """

    navigable: bool
    reason: str
    iterations: int
    position_error: float | None = None
    seconds: float = 0.0
    target_unusable: bool = False
    outcome: Outcome | None = None  # how the task ended (servonav.outcome.Outcome)


class NavigabilityChecker(Protocol):
    """Positioning-task factory: ``target(wMc_b)`` prepares the desired measurement at b,
    ``judge(wMc_a, target, wMc_b)`` runs the task from a and applies the evaluation criteria.

    ``dof``: the twist indices its tasks control (part of a convergence domain's identity; () when
    the checker has none); ``false_convergence``: whether its tasks also fail on a false convergence
    (None: not a servo checker). Both are recorded with a domain."""

    dof: tuple[int, ...]
    false_convergence: bool | None

    def target(self, wMc_b: np.ndarray) -> Any:
        """The desired measurement's target at b (4, 4, camera in the world)."""

    def judge(self, wMc_a: np.ndarray, target: Any, wMc_b: np.ndarray) -> Verdict:
        """The verdict of the positioning task from a (4, 4) to ``target`` (taken at b, 4, 4)."""
