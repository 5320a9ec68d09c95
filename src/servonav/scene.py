"""Planar textured scene: an orthophoto draped on the plane Z = 0 of the world frame.

The texture is centred on the world origin (a georeferenced world raster: on its place in the
mission's frame, :mod:`servonav.geo`); texture columns run along +X (east) and texture rows along
-Y (image top = north). Texels are squares of the ground sampling distance (GSD) when the metric size
keeps the aspect ratio; they may be rectangles otherwise.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

Rect = tuple[float, float, float, float]


class SceneError(ValueError):
    """A texture that cannot be used as a scene (missing, unreadable, wrong shape)."""


def to_grey(image: np.ndarray) -> np.ndarray:
    """Grey levels in [0, 255] as float32 from a grey, RGB, RGBA or multi-band image (8/16 bit/float).

    Multi-band images keep their first three bands as RGB (e.g. NAIP R, G, B, NIR).
    """
    img = np.asarray(image)
    if img.ndim == 3:
        if img.shape[2] == 1:
            img = img[:, :, 0]
        elif img.shape[2] >= 3:
            img = img[:, :, :3]
        else:
            raise SceneError(f"unsupported number of bands: {img.shape[2]}")
    if img.dtype == np.uint8:
        scale = 1.0
    elif img.dtype == np.uint16:
        scale = 255.0 / 65535.0
    elif np.issubdtype(img.dtype, np.floating):
        finite = img[np.isfinite(img)]
        hi = float(finite.max()) if finite.size else 1.0
        scale = 255.0 if hi <= 1.0 else 1.0
    else:
        scale = 255.0 / float(np.iinfo(img.dtype).max)
    img = img.astype(np.float32) * np.float32(scale)
    if img.ndim == 3:  # ITU-R BT.601 luma, as OpenCV's RGB->grey
        img = img @ np.array([0.299, 0.587, 0.114], dtype=np.float32)
    return np.ascontiguousarray(img, dtype=np.float32)


def read_texture(path: str | Path) -> tuple[np.ndarray, float | None]:
    """Read an image file as grey float32 (no-data as NaN) and, for a GeoTIFF, its ground sampling
    distance (m/px, geometric mean of the two pixel sides) — through :func:`servonav.geo.read_raster`.

    Returns ``(grey, gsd)`` where ``gsd`` is ``None`` when the file carries no georeferencing.
    """
    raster = _read(path)
    px = raster.pixel_size
    return raster_grey(raster, path), (None if px is None else float(np.sqrt(px[0] * px[1])))


def _read(path: str | Path):
    from .geo import RasterError, read_raster

    try:
        return read_raster(path)
    except RasterError as exc:
        raise SceneError(str(exc)) from None


def raster_grey(raster, path: str | Path = "texture") -> np.ndarray:
    """Grey float32 texture of a :class:`~servonav.geo.Raster`, NaN on its no-data pixels."""
    data = raster.data
    if data.ndim not in (2, 3) or min(data.shape[:2]) < 2:
        raise SceneError(f"{path}: image of shape {data.shape} is not a 2-D texture")
    grey = to_grey(data)
    if not raster.valid.all():
        if not raster.valid.any():
            raise SceneError(f"{path}: every pixel is no-data")
        grey[~raster.valid] = np.nan
    return grey


@dataclass
class PlanarScene:
    """A textured plane Z = 0 of metric size ``size_m = (width, height)`` centred on ``center_m``
    (the origin, except for a world raster placed by its georeference, see :mod:`servonav.geo`).

    ``texture`` is grey float32, rows x cols. ``textureless`` rectangles ``(x0, y0, x1, y1)`` in metres
    are painted with a uniform grey (the mean of the texture, or ``fill``).
    """

    texture: np.ndarray
    size_m: tuple[float, float]
    textureless: list[Rect] = field(default_factory=list)
    fill: float | None = None
    name: str = "scene"
    center_m: tuple[float, float] = (0.0, 0.0)  # where the texture's centre lies in the frame (m)

    def __post_init__(self) -> None:
        tex = np.asarray(self.texture, dtype=np.float32)
        if tex.ndim != 2:
            tex = to_grey(tex)
        w, h = (float(v) for v in self.size_m)
        if not (np.isfinite(w) and np.isfinite(h) and w > 0 and h > 0):
            raise SceneError(f"scene size must be positive and finite, got {self.size_m}")
        self.size_m = (w, h)
        self.center_m = (float(self.center_m[0]), float(self.center_m[1]))
        tex = np.ascontiguousarray(tex.copy())
        if self.textureless:
            value = float(np.nanmean(tex)) if self.fill is None else float(self.fill)
            for rect in self.textureless:
                r0, r1, c0, c1 = self.rect_to_texels(rect)
                tex[r0:r1, c0:c1] = value
        self.texture = tex
        self._pyramid: list[np.ndarray] = [tex]

    # -- construction -------------------------------------------------------------------------------
    @classmethod
    def from_file(
        cls,
        path: str | Path,
        size_m: tuple[float, float] | None = None,
        gsd_m: float | None = None,
        textureless: list[Rect] | None = None,
    ) -> PlanarScene:
        """Load a texture; the metric size comes from ``size_m``, ``gsd_m`` or the GeoTIFF tags."""
        grey, file_gsd = read_texture(path)
        rows, cols = grey.shape
        if size_m is None:
            gsd = gsd_m if gsd_m is not None else file_gsd
            if gsd is None:
                raise SceneError(f"{path}: no metric size: give size_m or gsd_m (not a GeoTIFF)")
            size_m = (cols * gsd, rows * gsd)
        return cls(grey, tuple(size_m), list(textureless or []), name=Path(path).stem)

    @classmethod
    def from_raster(
        cls,
        raster,
        textureless: list[Rect] | None = None,
        center_m: tuple[float, float] = (0.0, 0.0),
        name: str = "scene",
    ) -> PlanarScene:
        """A scene from a north-up :class:`~servonav.geo.Raster`: its pixel size gives the metric size
        (rectangular texels allowed), ``center_m`` where its centre lies in the frame."""
        px = raster.pixel_size
        if px is None:
            raise SceneError(f"{name}: no georeference: give size_m or gsd_m")
        rows, cols = raster.shape
        return cls(raster_grey(raster, name), (cols * px[0], rows * px[1]), list(textureless or []),
                   name=name, center_m=center_m)

    # -- coordinates --------------------------------------------------------------------------------
    @property
    def shape(self) -> tuple[int, int]:
        """Texture shape ``(rows, cols)`` [texels]: rows along −Y, columns along +X."""
        return self.texture.shape  # type: ignore[return-value]

    @property
    def gsd(self) -> tuple[float, float]:
        """Ground size of one texel ``(along X, along Y)`` [m]."""
        rows, cols = self.shape
        return self.size_m[0] / cols, self.size_m[1] / rows

    @property
    def world_to_texel(self) -> np.ndarray:
        """3x3 affine map from world ``(X, Y, 1)`` on the plane to texel ``(col, row, 1)``.

        Texel centres are at integer coordinates (OpenCV's convention).
        """
        rows, cols = self.shape
        sx, sy = cols / self.size_m[0], rows / self.size_m[1]
        x0, y0 = self.center_m
        return np.array([[sx, 0.0, cols / 2.0 - 0.5 - sx * x0], [0.0, -sy, rows / 2.0 - 0.5 + sy * y0],
                         [0.0, 0.0, 1.0]])

    def rect_to_texels(self, rect: Rect) -> tuple[int, int, int, int]:
        """Texel slice bounds ``(r0, r1, c0, c1)`` (clipped to the texture) covering the world rectangle
        ``(x0, y0, x1, y1)`` [m] on the plane."""
        x0, x1 = (v - self.center_m[0] for v in sorted(rect[0::2]))
        y0, y1 = (v - self.center_m[1] for v in sorted(rect[1::2]))
        (w, h), (rows, cols) = self.size_m, self.shape
        c0 = int(np.clip(np.floor((x0 + w / 2) / w * cols), 0, cols))
        c1 = int(np.clip(np.ceil((x1 + w / 2) / w * cols), 0, cols))
        r0 = int(np.clip(np.floor((h / 2 - y1) / h * rows), 0, rows))
        r1 = int(np.clip(np.ceil((h / 2 - y0) / h * rows), 0, rows))
        return r0, r1, c0, c1

    def contains(self, x: float, y: float, margin: float = 0.0) -> bool:
        """Whether the world point ``(x, y)`` lies on the texture, ``margin`` metres inside its edge."""
        w, h = self.size_m
        return abs(x - self.center_m[0]) <= w / 2 - margin and abs(y - self.center_m[1]) <= h / 2 - margin

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """``(x0, y0, x1, y1)`` metres: the texture's rectangle in the frame."""
        (w, h), (cx, cy) = self.size_m, self.center_m
        return cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2

    def level(self, k: int) -> np.ndarray:
        """Texture pyramid level ``k`` (0 = full resolution, each level half the texels per side; grey
        levels float32), built on first use."""
        while len(self._pyramid) <= k:
            prev = self._pyramid[-1]
            if min(prev.shape) < 4:
                break
            self._pyramid.append(cv2.pyrDown(prev))
        return self._pyramid[min(k, len(self._pyramid) - 1)]

    def with_texture(self, texture: np.ndarray) -> PlanarScene:
        """A scene of the same size and textureless zones with another texture."""
        return PlanarScene(texture, self.size_m, list(self.textureless), self.fill, self.name, self.center_m)
