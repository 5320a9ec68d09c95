"""The simulated world: a scene that is not the model, seen by a camera that is not ideal.

``World.view(wMc, t)`` renders the world's own texture (a newer or different image of the place; its
textureless zones are painted by its :class:`~servonav.scene.PlanarScene`), paints the moving
occluders present at time ``t`` (a "pedestrian" crossing the view, thesis 3.6.1), then applies the
photometric and sensor effects of the ``[world]`` table: illumination
``I' = 255 ((gain I + offset) / 255) ** gamma`` clipped to [0, 255], optical blur, additive Gaussian
noise. ``World.frame(wMc, t)`` is what an onboard camera delivers: a view, or ``None`` for a dropped
frame (probability ``drop_rate``). Late frames (image latency) are the robot's business: it asks for
the view of the pose it had ``latency`` seconds ago, see :class:`PoseHistory`.

All randomness (noise, drops, latency draws) comes from one generator seeded by ``seed``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from ..camera import Camera
from ..geometry import inverse
from ..render import render
from ..scene import PlanarScene


@dataclass(frozen=True)
class Occluder:
    """A uniform rectangle on the ground (a pedestrian, a car) moving at constant velocity.

    ``size_m`` (w, h) metres, ``start`` its centre (x, y) metres at t = 0, ``velocity`` m/s on the
    ground plane, ``value`` its grey level (0-255)."""

    size_m: tuple[float, float] = (0.5, 0.5)
    start: tuple[float, float] = (0.0, 0.0)
    velocity: tuple[float, float] = (0.0, 0.0)
    value: float = 0.0

    def corners(self, t: float) -> np.ndarray:
        """World corners (4, 3) at time ``t`` (s), on Z = 0."""
        cx = self.start[0] + self.velocity[0] * t
        cy = self.start[1] + self.velocity[1] * t
        hw, hh = self.size_m[0] / 2, self.size_m[1] / 2
        return np.array([[cx - hw, cy - hh, 0], [cx + hw, cy - hh, 0], [cx + hw, cy + hh, 0],
                         [cx - hw, cy + hh, 0]], dtype=float)


def paint_occluder(img: np.ndarray, mask: np.ndarray, camera: Camera, wMc: np.ndarray,
                   corners_w: np.ndarray, value: float) -> None:
    """Paint the ground polygon ``corners_w`` (n, 3) seen from ``wMc`` into ``img`` in place."""
    cMw = inverse(wMc)
    pc = corners_w @ cMw[:3, :3].T + cMw[:3, 3]
    if np.any(pc[:, 2] <= 1e-9):
        return  # (partly) behind the camera: only happens for extreme tilts, skip it
    uv = pc[:, :2] / pc[:, 2:3] * [camera.fx, camera.fy] + [camera.cx, camera.cy]
    poly = np.zeros(img.shape, np.uint8)
    cv2.fillConvexPoly(poly, np.round(uv * 16).astype(np.int32), 1, lineType=cv2.LINE_8, shift=4)
    sel = (poly > 0) & mask
    img[sel] = value


class World:
    """Images of the real (simulated) scene. ``frame`` is what an onboard camera returns."""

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
        drop_rate: float = 0.0,
        occluders: Sequence[Occluder] = (),
    ) -> None:
        if not 0.0 <= drop_rate < 1.0:
            raise ValueError(f"drop_rate must be in [0, 1), got {drop_rate}")
        self.scene, self.camera = scene, camera
        self.gain, self.offset, self.gamma = gain, offset, gamma
        self.noise_std, self.blur_sigma = noise_std, blur_sigma
        self.drop_rate = float(drop_rate)
        self.occluders = tuple(occluders)
        self.rng = np.random.default_rng(seed)
        self.time = 0.0
        self.frames = 0
        self.dropped = 0

    def photometric(self, img: np.ndarray) -> np.ndarray:
        """Illumination change then clipping to the sensor range."""
        if (self.gain, self.offset, self.gamma) == (1.0, 0.0, 1.0):
            return img
        out = np.clip(self.gain * img + self.offset, 0.0, 255.0)
        if self.gamma != 1.0:
            out = 255.0 * (out / 255.0) ** self.gamma
        return out.astype(np.float32)

    def view(self, wMc: np.ndarray, t: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Image (H, W) float32 (NaN = no data) and mask of the world seen from ``wMc`` (4x4, camera
        in the world) at time ``t`` (s; default: ``self.time``). Never dropped."""
        img, mask = render(self.scene, self.camera, wMc)
        img = self.occlude(img, mask, wMc, t)
        return self.sensor_effects(img, mask), mask

    def occlude(self, img: np.ndarray, mask: np.ndarray, wMc: np.ndarray,
                t: float | None = None) -> np.ndarray:
        """``img`` (H, W) seen from ``wMc`` with the occluders present at time ``t`` (s; default
        ``self.time``) painted in (a copy when there are any; pixels outside ``mask`` untouched)."""
        if not self.occluders:
            return img
        t = self.time if t is None else float(t)
        img = img.copy()
        for occ in self.occluders:
            paint_occluder(img, mask, self.camera, wMc, occ.corners(t), occ.value)
        return img

    def sensor_effects(self, img: np.ndarray, mask: np.ndarray) -> np.ndarray:
        """The light and the camera on a view of the scene (H, W): illumination change and clipping
        (:meth:`photometric`), optical blur (``blur_sigma`` px, inside ``mask``), additive Gaussian
        noise (``noise_std`` grey levels, from the world's generator). Float32; NaN outside ``mask``
        once blurred. Every image source of this world applies them (the renderer here, the
        MuJoCo robots' frames)."""
        img = self.photometric(img)
        if self.blur_sigma > 0:
            filled = np.where(mask, img, 0.0).astype(np.float32)
            img = np.where(mask, cv2.GaussianBlur(filled, (0, 0), self.blur_sigma), np.nan)
        if self.noise_std > 0:
            img = img + self.rng.normal(0.0, self.noise_std, img.shape).astype(np.float32)
        return img.astype(np.float32, copy=False)

    def frame(self, wMc: np.ndarray, t: float | None = None) -> tuple[np.ndarray, np.ndarray] | None:
        """What the camera delivers at time ``t``: :meth:`view`, or ``None`` (dropped frame)."""
        return None if self.drop() else self.view(wMc, t)

    def drop(self) -> bool:
        """Whether the next frame is lost (probability ``drop_rate``, from the world's generator);
        counts the frames asked for and the frames dropped."""
        self.frames += 1
        if self.drop_rate > 0 and self.rng.random() < self.drop_rate:
            self.dropped += 1
            return True
        return False


class PoseHistory:
    """Past camera poses of a robot, to deliver *late* frames (image latency).

    ``record(t, wMc)`` after every motion; ``seen(t)`` draws a latency ``L ~ N(mean, std)`` (clipped at
    0, from the world's generator) and returns the recorded pose at ``t - L`` (linear interpolation of
    the position, the rotation of the nearest earlier record) and ``L``."""

    def __init__(self, mean_s: float, std_s: float = 0.0, rng: np.random.Generator | None = None):
        self.mean, self.std = float(mean_s), float(std_s)
        self.rng = rng or np.random.default_rng(0)
        self.times: list[float] = []
        self.poses: list[np.ndarray] = []

    def record(self, t: float, wMc: np.ndarray) -> None:
        self.times.append(float(t))
        self.poses.append(np.array(wMc, dtype=float))
        horizon = t - 5.0 * (self.mean + 5 * self.std) - 1.0  # keep a few latencies of history
        while len(self.times) > 2 and self.times[1] < horizon:
            self.times.pop(0)
            self.poses.pop(0)

    def seen(self, t: float) -> tuple[np.ndarray, float]:
        lat = max(0.0, self.mean + (self.rng.normal(0.0, self.std) if self.std > 0 else 0.0))
        tq = t - lat
        i = int(np.searchsorted(self.times, tq, side="right")) - 1
        if i < 0:
            return self.poses[0].copy(), lat
        if i >= len(self.times) - 1:
            return self.poses[-1].copy(), lat
        t0, t1 = self.times[i], self.times[i + 1]
        s = (tq - t0) / (t1 - t0) if t1 > t0 else 0.0
        M = self.poses[i].copy()
        M[:3, 3] = (1 - s) * self.poses[i][:3, 3] + s * self.poses[i + 1][:3, 3]
        return M, lat
