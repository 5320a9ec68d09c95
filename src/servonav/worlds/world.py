"""The simulated world: a scene that is not the model, seen by a camera that is not ideal.

``World.view(wMc)`` renders the world's own texture (a newer or different image of the place), then
applies the photometric and sensor effects of the ``[world]`` table: illumination
``I' = 255 (gain I/255 + offset/255) ** gamma`` clipped to [0, 255], optical blur, additive Gaussian
noise, moving occluders, dropped frames. All randomness comes from one seeded generator.
"""

from __future__ import annotations

import cv2
import numpy as np

from ..camera import Camera
from ..render import render
from ..scene import PlanarScene


class World:
    """Images of the real (simulated) scene. ``view`` is what an onboard camera returns."""

    def __init__(
        self,
        scene: PlanarScene,
        camera: Camera,
        gain: float = 1.0,
        offset: float = 0.0,
        gamma: float = 1.0,
        noise_std: float = 0.0,
        blur_sigma: float = 0.0,
        seed: int = 0,
    ) -> None:
        self.scene, self.camera = scene, camera
        self.gain, self.offset, self.gamma = gain, offset, gamma
        self.noise_std, self.blur_sigma = noise_std, blur_sigma
        self.rng = np.random.default_rng(seed)
        self.time = 0.0

    @property
    def is_ideal(self) -> bool:
        return (self.gain, self.offset, self.gamma, self.noise_std, self.blur_sigma) == (1, 0, 1, 0, 0)

    def photometric(self, img: np.ndarray) -> np.ndarray:
        """Illumination change then clipping to the sensor range."""
        if (self.gain, self.offset, self.gamma) == (1.0, 0.0, 1.0):
            return img
        out = np.clip(self.gain * img + self.offset, 0.0, 255.0)
        if self.gamma != 1.0:
            out = 255.0 * (out / 255.0) ** self.gamma
        return out.astype(np.float32)

    def view(self, wMc: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        img, mask = render(self.scene, self.camera, wMc)
        img = self.photometric(img)
        if self.blur_sigma > 0:
            filled = np.where(mask, img, 0.0).astype(np.float32)
            img = np.where(mask, cv2.GaussianBlur(filled, (0, 0), self.blur_sigma), np.nan)
        if self.noise_std > 0:
            img = img + self.rng.normal(0.0, self.noise_std, img.shape).astype(np.float32)
        return img.astype(np.float32, copy=False), mask
