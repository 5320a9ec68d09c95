"""Perspective camera model (thesis Eq. 2.10-2.13).

Camera frame: x right, y down, z along the optical axis. Pixel ``(u, v)`` has its origin at the
centre of the top-left pixel; normalized coordinates are ``x = (u - cx) / fx``, ``y = (v - cy) / fy``.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np


@dataclass(frozen=True)
class Camera:
    """Pinhole intrinsics and image size (pixels)."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float | None = None
    cy: float | None = None

    def __post_init__(self) -> None:
        if self.width <= 0 or self.height <= 0:
            raise ValueError(f"camera size must be positive, got {self.width}x{self.height}")
        if not (self.fx > 0 and self.fy > 0):
            raise ValueError(f"focal lengths must be positive, got fx={self.fx}, fy={self.fy}")
        if self.cx is None:
            object.__setattr__(self, "cx", (self.width - 1) / 2.0)
        if self.cy is None:
            object.__setattr__(self, "cy", (self.height - 1) / 2.0)

    @classmethod
    def from_focal_mm(
        cls, focal_mm: float, pixel_pitch_um: float, width: int, height: int
    ) -> Camera:
        """Camera from a lens focal length [mm] and a square pixel pitch [µm]: ``fx = fy = focal / pitch``
        [px]; a ``width`` x ``height`` [px] image with the principal point at its centre."""
        f = focal_mm * 1e-3 / (pixel_pitch_um * 1e-6)
        return cls(width, height, f, f)

    def description(self) -> dict:
        """The camera as a memory manifest and a plan describe it (kind and intrinsics, pixels)."""
        return {"kind": "perspective-camera", "width": self.width, "height": self.height,
                "fx": self.fx, "fy": self.fy, "cx": self.cx, "cy": self.cy}

    @property
    def K(self) -> np.ndarray:
        """Intrinsic matrix ``K`` (3, 3) [px]: normalized camera-frame coordinates to pixels."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def shape(self) -> tuple[int, int]:
        """Image shape ``(height, width)``, NumPy order."""
        return (self.height, self.width)

    @cached_property
    def normalized_grid(self) -> tuple[np.ndarray, np.ndarray]:
        """Normalized coordinates ``(x, y) = ((u - cx) / fx, (v - cy) / fy)`` of every pixel, each
        ``(height, width)`` float64: the camera-frame ray ``(x, y, 1)`` (x right, y down, z forward)."""
        u = (np.arange(self.width) - self.cx) / self.fx
        v = (np.arange(self.height) - self.cy) / self.fy
        x, y = np.meshgrid(u, v)
        return x, y

    def project(self, cP: np.ndarray) -> np.ndarray:
        """Project camera-frame points ``(N, 3)`` [m] (x right, y down, z forward; z > 0) to pixels
        ``(N, 2)`` ``(u, v)`` [px]."""
        cP = np.atleast_2d(np.asarray(cP, dtype=float))
        x = cP[:, 0] / cP[:, 2]
        y = cP[:, 1] / cP[:, 2]
        return np.stack([self.fx * x + self.cx, self.fy * y + self.cy], axis=1)

    def scaled(self, factor: float) -> Camera:
        """The same optics with the image resized by ``factor`` (focal lengths and principal point [px]
        scaled, pixel centres kept aligned): the camera of a pyramid level."""
        w, h = max(1, round(self.width * factor)), max(1, round(self.height * factor))
        return Camera(
            w, h, self.fx * factor, self.fy * factor,
            (self.cx + 0.5) * factor - 0.5, (self.cy + 0.5) * factor - 0.5,
        )

    def ground_footprint(self, altitude: float) -> tuple[float, float]:
        """Width and height [m] of the ground seen by a nadir camera at ``altitude`` [m] above a plane."""
        return self.width * altitude / self.fx, self.height * altitude / self.fy
