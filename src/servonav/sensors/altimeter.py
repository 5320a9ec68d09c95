"""A non-camera SNA sensor: a downward range profile (an array of altimeter beams) over a height map.

The sensor is an ``ny x nx`` array of parallel beams, their origins fixed in the sensor frame at
``q = (x, y, 0)`` (a regular grid of ``spacing`` metres centred on the sensor), the beams pointing
along −Z of the world (a gimballed array). Beam ``k`` measures ``r_k = o_z − h(o_x, o_y)`` where
``o = wMc · q_k`` is its origin and ``h`` the terrain height. The servo feature is the range profile
itself, ``s = r``; its interaction matrix is exact for this model: with ``a = n^T R`` (``n = (−∂h/∂x,
−∂h/∂y, 1)`` at the footprint, ``R`` the sensor orientation), ``L_k = [a, q_k × a]`` (columns vx..wz),
since ``ṙ_k = n^T R (v + ω × q_k)``. A flat area (zero gradient) makes the task singular, exactly as
a textureless patch does for a camera.

Height maps follow the scene convention: centred on the origin, columns along +X, rows along −Y.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from ..geometry import matrix_to_pose
from ..servo import ServoSettings, ServoTarget


@dataclass
class RangeTarget(ServoTarget):
    """The servo target of a range profile: the desired ranges ``s`` (N,) [m] on the beams that
    measured (``support``), the exact interaction matrix ``L`` (N, 6) [m per m or rad of the sensor
    twist] of the module doc, and the ``pose`` (6,) they were measured from. The feature is the
    measurement itself: the error of current ranges is their difference [m]."""

    pose: np.ndarray | None = None

    def error(self, measurement: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(e, common)``: ``r - r*`` (N,) float32 [m] on the beams valid in both, 0 elsewhere."""
        r = np.asarray(measurement, dtype=np.float32).reshape(-1)
        common = self.support & np.asarray(mask, bool).reshape(-1)
        e = np.where(common, r - self.s, np.float32(0.0)).astype(np.float32, copy=False)
        return e, common


@dataclass
class HeightMap:
    """Terrain heights ``(rows, cols)`` float32 (metres) over ``size_m = (width, height)`` metres.

    NaN = no data: samples (and slopes) touching it are NaN, so the beams there measure nothing."""

    heights: np.ndarray
    size_m: tuple[float, float]

    def __post_init__(self) -> None:
        self.heights = np.ascontiguousarray(self.heights, dtype=np.float32)
        rows, cols = self.heights.shape
        w, h = self.size_m
        gr, gc = np.gradient(self.heights.astype(np.float64))
        self.dhdx = (gc * cols / w).astype(np.float32)
        self.dhdy = (-gr * rows / h).astype(np.float32)

    @classmethod
    def from_file(cls, path, size_m=None, gsd_m=None, nodata: float | None = None) -> HeightMap:
        """A DEM/DSM GeoTIFF (first band), or any single-band TIFF of heights in metres.

        Extent: ``size_m = (width, height)`` or ``gsd_m`` (metres per pixel) when given, else the
        GeoTIFF pixel size (read by :func:`servonav.geo.read_raster`). No-data: the file's no-data
        value (GDAL_NODATA), ``nodata``, and non-finite values become NaN — masked (a beam footprint
        touching one measures nothing), never used as a height. Raises ValueError when the extent is
        unknown or no height is valid.
        """
        from ..geo import read_raster

        raster = read_raster(path)  # GeoTIFF no-data (the GDAL_NODATA tag) is in raster.valid
        data = raster.data.astype(np.float32)
        if data.ndim == 3:
            data = data[..., 0]
        bad = ~raster.valid | ~np.isfinite(data)
        if nodata is not None:
            bad |= np.isclose(data, nodata, rtol=0.0, atol=1e-3 * max(1.0, abs(nodata)))
        if bad.all():
            raise ValueError(f"{path}: no valid height (every pixel is no-data)")
        data[bad] = np.nan
        rows, cols = data.shape
        if size_m is None:
            if gsd_m is not None:
                size_m = (cols * gsd_m, rows * gsd_m)
            elif raster.pixel_size is not None:
                size_m = (cols * raster.pixel_size[0], rows * raster.pixel_size[1])
            else:
                raise ValueError(f"{path}: no georeference (pixel size); give size_m or gsd_m")
        return cls(data, tuple(float(v) for v in size_m))

    @property
    def valid_fraction(self) -> float:
        """Fraction of the map with a height (not no-data)."""
        return float(np.isfinite(self.heights).mean())

    def _texel(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        rows, cols = self.heights.shape
        w, h = self.size_m
        return ((x + w / 2) / w * cols - 0.5).astype(np.float32), \
            ((h / 2 - y) / h * rows - 0.5).astype(np.float32)

    def sample(self, grid: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Bilinear samples of ``grid`` (one of heights, dhdx, dhdy) at world points; NaN outside."""
        mx, my = self._texel(np.asarray(x, float), np.asarray(y, float))
        out = cv2.remap(grid, mx.reshape(1, -1), my.reshape(1, -1), cv2.INTER_LINEAR,
                        borderMode=cv2.BORDER_CONSTANT, borderValue=float("nan"))
        return out.reshape(np.shape(x))


def synthetic_heightmap(size_m: tuple[float, float] = (800.0, 600.0), gsd: float = 2.0, seed: int = 0,
                        relief: float = 20.0, flat: list[tuple[float, float, float, float]] = ()
                        ) -> HeightMap:
    """Deterministic hilly terrain (smooth noise at 60 m and 15 m scales, ``relief`` metres std);
    ``flat`` rectangles ``(x0, y0, x1, y1)`` (metres) are levelled (a lake)."""
    rng = np.random.default_rng(seed)
    cols, rows = int(round(size_m[0] / gsd)), int(round(size_m[1] / gsd))
    h = np.zeros((rows, cols), np.float32)
    for scale, amp in ((60.0, 1.0), (15.0, 0.35)):
        g = rng.standard_normal((int(rows * gsd / scale) + 2, int(cols * gsd / scale) + 2))
        n = cv2.resize(g.astype(np.float32), (cols, rows), interpolation=cv2.INTER_CUBIC)
        h += amp * (n - n.mean()) / (n.std() + 1e-9)
    h *= relief / (h.std() + 1e-9)
    hm = HeightMap(h, size_m)
    for x0, y0, x1, y1 in flat:
        c0, r1 = hm._texel(np.array(min(x0, x1)), np.array(min(y0, y1)))
        c1, r0 = hm._texel(np.array(max(x0, x1)), np.array(max(y0, y1)))
        r0, c0 = max(int(np.floor(r0)), 0), max(int(np.floor(c0)), 0)
        h[r0:int(np.ceil(r1)) + 1, c0:int(np.ceil(c1)) + 1] = float(np.min(h))
    return HeightMap(h, size_m)


class RangeProfileSensor:
    """SNA sensor model of the beam array (module doc): ``measure(wMc)`` -> ranges ``(ny, nx)``."""

    def __init__(self, terrain: HeightMap, beams: tuple[int, int] = (16, 16), spacing: float = 4.0,
                 min_valid: float = 0.9):
        self.terrain, self.beams, self.spacing = terrain, tuple(beams), float(spacing)
        self.min_valid = float(min_valid)  # fraction of beams that must measure at a lattice node
        nx, ny = self.beams
        x = (np.arange(nx) - (nx - 1) / 2) * spacing
        y = (np.arange(ny) - (ny - 1) / 2) * spacing
        X, Y = np.meshgrid(x, y)
        self.q = np.stack([X.ravel(), Y.ravel(), np.zeros(X.size)], axis=1)  # (N, 3) sensor frame

    def _origins(self, wMc: np.ndarray) -> np.ndarray:
        return self.q @ wMc[:3, :3].T + wMc[:3, 3]

    def measure(self, wMc: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        o = self._origins(wMc)
        r = (o[:, 2] - self.terrain.sample(self.terrain.heights, o[:, 0], o[:, 1])).astype(np.float32)
        r = r.reshape(self.beams[1], self.beams[0])
        mask = np.isfinite(r)
        return r, mask

    def valid(self, wMc: np.ndarray) -> bool:
        """At least ``min_valid`` of the beams measure (over the map, not on no-data), all above it."""
        r, mask = self.measure(wMc)
        return bool(mask.mean() >= self.min_valid and np.all(r[mask] > 0))

    def target(self, settings: ServoSettings, measurement: np.ndarray, mask: np.ndarray,
               wMc: np.ndarray) -> RangeTarget:
        """The :class:`RangeTarget` of ranges ``measurement`` (ny, nx) [m] taken at ``wMc`` (4x4)."""
        o = self._origins(wMc)
        hx = self.terrain.sample(self.terrain.dhdx, o[:, 0], o[:, 1])
        hy = self.terrain.sample(self.terrain.dhdy, o[:, 0], o[:, 1])
        support = mask.reshape(-1) & np.isfinite(hx) & np.isfinite(hy)
        n = np.stack([-np.nan_to_num(hx), -np.nan_to_num(hy), np.ones_like(hx)], axis=1)
        a = n @ wMc[:3, :3]  # n^T R, row per beam
        L = np.concatenate([a, np.cross(self.q, a)], axis=1).astype(np.float32)
        L[~support] = 0.0
        s = np.where(support, measurement.reshape(-1), 0.0).astype(np.float32)
        return RangeTarget(s, support, L, matrix_to_pose(wMc))

    def lost_targets(self, memory, settings: ServoSettings) -> None:
        """No calibrated lost check for ranges (navigation uses the neighbour-cost ratio)."""
        return None

    def description(self) -> dict[str, Any]:
        return {"kind": "range-profile", "beams": list(self.beams), "spacing_m": self.spacing}

    def feature_description(self, settings: ServoSettings) -> dict[str, Any]:
        return {"kind": "range", "sigma": None}
