"""Virtual images of a planar textured scene (thesis ch. 2.1.3, the sensor function P(.) of PNS).

For a plane, the image is exactly a homography of the texture: a pixel ``p`` sees the texel
``A @ inv(K @ [r1 r2 t]) @ p`` where ``[r1 r2 t]`` are the columns of ``cMw`` acting on plane points
``(X, Y, 0, 1)`` and ``A`` maps metres to texels. OpenCV's ``warpPerspective`` samples it bilinearly.
Pixels that see no texture (outside the orthophoto, or above the horizon) are NaN and masked out.
"""

from __future__ import annotations

import cv2
import numpy as np

from .camera import Camera
from .geometry import inverse, plane_inverse_depth
from .scene import PlanarScene


def depth_map(camera: Camera, wMc: np.ndarray) -> np.ndarray:
    """Depth Z along the optical axis [m], ``(height, width)`` float64, of the plane Z = 0 at every
    pixel of ``camera`` at ``wMc`` (4, 4, camera in the world); ``inf`` where the ray misses it."""
    a, _ = plane_inverse_depth(wMc)
    x, y = camera.normalized_grid
    inv_z = a[0] * x + a[1] * y + a[2]
    with np.errstate(divide="ignore"):
        return np.where(inv_z > 0, 1.0 / np.maximum(inv_z, 1e-300), np.inf)


def sees_plane_everywhere(camera: Camera, wMc: np.ndarray) -> bool:
    """True when every pixel's ray of ``camera`` at ``wMc`` (4, 4, camera in the world) hits the plane
    Z = 0 in front of the camera (1/Z is affine in the image: the corners decide)."""
    a, h = plane_inverse_depth(wMc)
    if h <= 0:
        return False
    xs = (np.array([0, camera.width - 1]) - camera.cx) / camera.fx
    ys = (np.array([0, camera.height - 1]) - camera.cy) / camera.fy
    return bool(all(a[0] * x + a[1] * y + a[2] > 0 for x in xs for y in ys))


def image_to_texel_homography(scene: PlanarScene, camera: Camera, wMc: np.ndarray, level: int = 0):
    """Homography (3, 3) from image pixels ``(u, v, 1)`` of ``camera`` at ``wMc`` (4, 4, camera in the
    world) to texels ``(column, row, 1)`` of pyramid ``level`` of the scene texture (level 0: full
    resolution; each level halves it)."""
    cMw = inverse(wMc)
    H_img_plane = camera.K @ cMw[:3][:, [0, 1, 3]]
    A = scene.world_to_texel
    if level:
        s = 0.5**level
        A = np.diag([s, s, 1.0]) @ A
    return A @ np.linalg.inv(H_img_plane)


def choose_level(scene: PlanarScene, camera: Camera, wMc: np.ndarray) -> int:
    """Pyramid level whose texels best match the ground footprint of a pixel at the image centre.

    Prevents aliasing when the texture is much finer than the image (a high camera over a fine mesh).
    """
    a, h = plane_inverse_depth(wMc)
    inv_z = a[2]
    if h <= 0 or inv_z <= 0:
        return 0
    pixel_m = (1.0 / inv_z) / np.sqrt(camera.fx * camera.fy)
    texel_m = float(np.sqrt(scene.gsd[0] * scene.gsd[1]))
    ratio = pixel_m / texel_m
    return int(np.floor(np.log2(ratio))) if ratio >= 2.0 else 0


def render(
    scene: PlanarScene, camera: Camera, wMc: np.ndarray, antialias: bool = True
) -> tuple[np.ndarray, np.ndarray]:
    """Virtual image of ``scene`` from the camera pose ``wMc``.

    Returns ``(image, mask)``: ``image`` is ``(height, width)`` float32 grey levels with NaN where the
    pixel sees no texture, ``mask`` is the boolean validity map (True = texture seen).
    """
    level = choose_level(scene, camera, wMc) if antialias else 0
    tex = scene.level(level)
    if not sees_plane_everywhere(camera, wMc):
        return _render_partial(scene, camera, wMc, level)
    M = image_to_texel_homography(scene, camera, wMc, level)
    img = cv2.warpPerspective(
        tex, M, (camera.width, camera.height),
        flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
        borderMode=cv2.BORDER_CONSTANT, borderValue=float("nan"),
    )
    mask = np.isfinite(img)
    return img, mask


def _render_partial(scene, camera, wMc, level):
    """Slow path when part of the view is above the horizon: explicit per-pixel remap."""
    M = image_to_texel_homography(scene, camera, wMc, level)
    x, y = np.meshgrid(np.arange(camera.width, dtype=float), np.arange(camera.height, dtype=float))
    d = M[2, 0] * x + M[2, 1] * y + M[2, 2]
    a, h = plane_inverse_depth(wMc)
    xn, yn = camera.normalized_grid
    front = (a[0] * xn + a[1] * yn + a[2] > 0) & (h > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        mx = ((M[0, 0] * x + M[0, 1] * y + M[0, 2]) / d).astype(np.float32)
        my = ((M[1, 0] * x + M[1, 1] * y + M[1, 2]) / d).astype(np.float32)
    mx[~front] = -1e6
    my[~front] = -1e6
    img = cv2.remap(
        scene.level(level), mx, my, cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_CONSTANT, borderValue=float("nan"),
    )
    img[~front] = np.nan
    return img, np.isfinite(img)


def ground_point(camera: Camera, wMc: np.ndarray, u: float, v: float) -> np.ndarray | None:
    """World point ``(X, Y)`` (2,) [m] on the plane Z = 0 seen by pixel ``(u, v)`` [px] of ``camera`` at
    ``wMc`` (4, 4, camera in the world), or None above the horizon."""
    ray_c = np.array([(u - camera.cx) / camera.fx, (v - camera.cy) / camera.fy, 1.0])
    ray_w = wMc[:3, :3] @ ray_c
    if ray_w[2] >= 0 or wMc[2, 3] <= 0:
        return None
    s = -wMc[2, 3] / ray_w[2]
    return (wMc[:3, 3] + s * ray_w)[:2]

def view_outside(scene, camera: Camera, wMc: np.ndarray) -> tuple[bool, np.ndarray | None]:
    """Whether the view from ``wMc`` (4x4 pose of the camera in the world) leaves the planar scene.

    Tests the four image corners, top-left, top-right, bottom-left, bottom-right: returns ``(True,
    p)`` for the first whose ground point ``p`` (world X, Y in metres; None when the corner looks
    above the horizon) is not on ``scene`` (:meth:`~servonav.scene.PlanarScene.contains`), else
    ``(False, None)``."""
    for u, v in ((0, 0), (camera.width - 1, 0), (0, camera.height - 1),
                 (camera.width - 1, camera.height - 1)):
        p = ground_point(camera, wMc, u, v)
        if p is None or not scene.contains(float(p[0]), float(p[1])):
            return True, p
    return False, None

