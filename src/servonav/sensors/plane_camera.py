"""PNS sensor model: a perspective camera over the planar textured scene model (renders the model).

Named for what it is beside :mod:`servonav.camera` (the pinhole model it uses): the SNA sensor plug-in
of PNS, as :mod:`.altimeter` is the range-beam one.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..camera import Camera
from ..lost import lost_targets
from ..render import render, view_outside
from ..scene import PlanarScene
from ..servo import ServoSettings, Target, make_target


class CameraSensor:
    """``measure(wMc)`` = virtual image ``(height, width)`` float32 (NaN off the texture) and mask.

    ``valid(wMc)``: the four image corners see the texture (a lattice node that does not is left out).
    ``view(wMc)``, when given, replaces the renderer (e.g. :meth:`World.view`: desired images taken in
    the world, the *real* configuration of thesis Table 6.1). ``scene`` None: a sensor that only makes
    targets of given images (navigation, :class:`~servonav.navigation.NavigationSensor`).
    """

    def __init__(self, scene: PlanarScene | None, camera: Camera, view=None) -> None:
        self.scene, self.camera, self.view = scene, camera, view

    def measure(self, wMc: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self.view is not None:
            return self.view(wMc)
        return render(self.scene, self.camera, wMc)

    def valid(self, wMc: np.ndarray) -> bool:
        """Whether the whole view from ``wMc`` (4x4) lies on the scene."""
        return not view_outside(self.scene, self.camera, wMc)[0]

    def target(self, settings: ServoSettings, measurement: np.ndarray, mask: np.ndarray,
               wMc: np.ndarray) -> Target:
        """The photometric :class:`~servonav.servo.Target` of the image ``measurement`` (H, W) taken
        at ``wMc`` (4x4): feature of ``settings.feature``, interaction matrix with the plane depth."""
        return make_target(settings, self.camera, measurement, mask, wMc)

    def lost_targets(self, memory, settings: ServoSettings):
        """The calibrated lost check's targets (:func:`servonav.lost.lost_targets`) for a
        normalised feature (ZN, GZN, MIND); None otherwise."""
        return lost_targets(memory, self.camera, settings) if settings.feature.normalized else None

    def description(self) -> dict[str, Any]:
        return self.camera.description()

    def feature_description(self, settings: ServoSettings) -> dict[str, Any]:
        return settings.feature.description()
