"""Georeferenced rasters and the mission's working frame (rasterio + pyproj).

One reader for every raster file (:func:`read_raster`): a TIFF/GeoTIFF through rasterio (CRS, affine
transform, no-data mask), a PNG/JPEG through OpenCV (no georeference). The mission works in a *local
metric frame* on the map (:class:`Frame`): X east, Y north, Z up, in metres of a projected CRS, its
origin ``(E0, N0)`` at the centre of the scene (model) raster, so that a georeferenced scene is
centred on the origin exactly as a plain picture is. A raster in geographic coordinates, or whose
transform is rotated, is reprojected once to a north-up raster in a metric CRS (the UTM zone of its
centre); a world raster in another CRS than the scene's is reprojected once into the scene's CRS.
Where the world raster lies relative to the model follows from both georeferences (different extents
and pixel sizes are fine).

Goals (``[[goals]]`` / ``[start]``) may be given as ``easting``/``northing`` in the frame's CRS or
``lat``/``lon`` in WGS84, with ``altitude_m`` above the plane and ``yaw_deg`` (0 = camera x axis east,
counter-clockwise about the up axis, grid east of the frame's CRS): :func:`goal_pose`.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

TIFF_SUFFIXES = (".tif", ".tiff")


class RasterError(ValueError):
    """A raster file that cannot be read or placed (missing, unreadable, unknown CRS)."""


@dataclass(frozen=True)
class Raster:
    """Pixels of an image file and, where it has one, its georeference.

    ``data`` is ``(rows, cols)`` or ``(rows, cols, bands)`` in the file's dtype; ``valid`` the
    ``(rows, cols)`` boolean mask (False = no-data in any band). ``transform`` maps pixel corner
    ``(col, row)`` to map ``(x, y)`` as the 6 GDAL/affine coefficients ``(a, b, c, d, e, f)``:
    ``x = a col + b row + c``, ``y = d col + e row + f`` (None: no georeference). ``crs`` is the
    CRS as WKT/authority text (None: unknown)."""

    data: np.ndarray
    valid: np.ndarray
    transform: tuple[float, float, float, float, float, float] | None = None
    crs: str | None = None

    @property
    def shape(self) -> tuple[int, int]:
        return self.data.shape[:2]  # type: ignore[return-value]

    @property
    def north_up(self) -> bool:
        """Transform without rotation, columns east and rows south."""
        t = self.transform
        return t is not None and t[1] == 0.0 and t[3] == 0.0 and t[0] > 0 and t[4] < 0

    @property
    def pixel_size(self) -> tuple[float, float] | None:
        """Metres (CRS units) per pixel along columns and rows, or None without a transform."""
        t = self.transform
        if t is None:
            return None
        return float(math.hypot(t[0], t[3])), float(math.hypot(t[1], t[4]))

    @property
    def centre(self) -> tuple[float, float] | None:
        """Map coordinates of the raster's centre (CRS units), or None without a transform."""
        t = self.transform
        if t is None:
            return None
        rows, cols = self.shape
        return (t[0] * cols / 2 + t[1] * rows / 2 + t[2], t[3] * cols / 2 + t[4] * rows / 2 + t[5])


def read_raster(path: str | Path) -> Raster:
    """Read an image file: TIFF/GeoTIFF with rasterio (bands last, CRS, transform, no-data), any other
    format with OpenCV (RGB order, no georeference). Raises :class:`RasterError` with the reason."""
    path = Path(path)
    if not path.is_file():
        raise RasterError(f"{path}: texture file not found")
    if path.suffix.lower() not in TIFF_SUFFIXES:
        data = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        if data is None:
            raise RasterError(f"{path}: not a readable image (PNG/JPEG/TIFF expected)")
        if data.ndim == 3:
            data = cv2.cvtColor(data, cv2.COLOR_BGRA2RGBA if data.shape[2] == 4 else cv2.COLOR_BGR2RGB)
        return Raster(data, np.ones(data.shape[:2], bool))
    import rasterio
    from rasterio.errors import NotGeoreferencedWarning

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", NotGeoreferencedWarning)
            with rasterio.open(path) as ds:
                data = ds.read()
                valid = _valid(ds, data)
                t = ds.transform
                georef = not t.is_identity
                transform = (t.a, t.b, t.c, t.d, t.e, t.f) if georef else None
                crs = ds.crs.to_wkt() if (ds.crs is not None and georef) else None
    except rasterio.errors.RasterioError as exc:
        raise RasterError(f"{path}: cannot read TIFF ({exc})") from None
    data = data[0] if data.shape[0] == 1 else np.moveaxis(data, 0, -1)
    if np.issubdtype(data.dtype, np.floating):
        valid = valid & np.all(np.isfinite(data.reshape(*data.shape[:2], -1)), axis=-1)
    return Raster(data, valid, transform, crs)


def _valid(ds, data: np.ndarray) -> np.ndarray:
    """Valid pixels ``(rows, cols)``: with a no-data value, those where some band differs from it (a
    black pixel in one band is not missing); else the dataset's own mask (internal mask, alpha)."""
    nd = ds.nodata
    if nd is not None:
        missing = np.isnan(data) if np.isnan(nd) else data == np.asarray(nd).astype(data.dtype)
        return ~np.all(missing, axis=0)
    return ds.dataset_mask() > 0


# -- CRS helpers ------------------------------------------------------------------------------------
def crs_name(crs: str | None) -> str | None:
    """``"EPSG:code"`` where the CRS has one, else its WKT (None stays None)."""
    if crs is None:
        return None
    from pyproj import CRS

    c = CRS.from_user_input(crs)
    code = c.to_epsg()
    return f"EPSG:{code}" if code is not None else c.to_wkt()


def metric_crs_for(crs: str, lon: float, lat: float) -> str:
    """``crs`` itself (unchanged) when projected in metres, else the WGS84 UTM zone containing
    ``(lon, lat)``."""
    from pyproj import CRS

    c = CRS.from_user_input(crs)
    if c.is_projected and c.axis_info and all(a.unit_name in ("metre", "meter") for a in c.axis_info[:2]):
        return crs
    zone = int((lon + 180.0) // 6.0) % 60 + 1
    return CRS.from_epsg((32600 if lat >= 0 else 32700) + zone).to_wkt()


def to_lonlat(crs: str, x: float, y: float) -> tuple[float, float]:
    """Map coordinates in ``crs`` -> WGS84 ``(lon, lat)`` degrees."""
    from pyproj import Transformer

    return Transformer.from_crs(crs, "EPSG:4326", always_xy=True).transform(x, y)


def warp_raster(r: Raster, dst_crs: str, resolution: tuple[float, float] | None = None) -> Raster:
    """``r`` reprojected once into a north-up raster in ``dst_crs`` (bilinear; no-data stays no-data).

    ``resolution`` (CRS units per pixel along x, y): default, GDAL's choice keeping the pixel count."""
    from rasterio.crs import CRS
    from rasterio.transform import Affine
    from rasterio.warp import Resampling, calculate_default_transform, reproject

    rows, cols = r.shape
    src_t = Affine(*r.transform)
    kw = {} if resolution is None else {"resolution": resolution}
    dst_t, w, h = calculate_default_transform(CRS.from_user_input(r.crs), CRS.from_user_input(dst_crs),
                                              cols, rows, *_bounds(src_t, cols, rows), **kw)
    bands = r.data.reshape(rows, cols, -1).astype(np.float32)
    out = np.full((bands.shape[2], h, w), np.nan, np.float32)
    src = np.where(r.valid[..., None], bands, np.nan).transpose(2, 0, 1)
    for b in range(bands.shape[2]):
        reproject(src[b], out[b], src_transform=src_t, src_crs=r.crs, dst_transform=dst_t,
                  dst_crs=dst_crs, src_nodata=np.nan, dst_nodata=np.nan, resampling=Resampling.bilinear)
    valid = np.all(np.isfinite(out), axis=0)
    data = out[0] if out.shape[0] == 1 else np.moveaxis(out, 0, -1)
    if np.issubdtype(r.data.dtype, np.integer):  # keep the grey-level scale of the source
        data = data / float(np.iinfo(r.data.dtype).max)
    t = dst_t
    return Raster(data, valid, (t.a, t.b, t.c, t.d, t.e, t.f), dst_crs)


def _bounds(t, cols: int, rows: int) -> tuple[float, float, float, float]:
    xs, ys = zip(*(t @ (c, r) for c in (0, cols) for r in (0, rows)), strict=True)
    return min(xs), min(ys), max(xs), max(ys)


# -- the working frame ------------------------------------------------------------------------------
@dataclass(frozen=True)
class Frame:
    """The mission's local metric frame: ``x = E - E0``, ``y = N - N0`` in ``crs`` (metres), Z up.

    ``mapped`` False: a plain picture (``crs`` None, origin ``(0, 0)``); ``mapped`` with ``crs`` None:
    a raster placed by its transform in an unknown CRS."""

    crs: str | None = None
    origin: tuple[float, float] = (0.0, 0.0)
    mapped: bool = False

    def to_json(self) -> dict:
        """The ``frame`` key of the output JSON: ``{"crs": "EPSG:…" | None, "origin": [E0, N0]}``."""
        return {"crs": crs_name(self.crs), "origin": [float(self.origin[0]), float(self.origin[1])]}

    def to_map(self, xy: np.ndarray) -> np.ndarray:
        """Local ``(..., 2)`` metres -> map coordinates ``(..., 2)`` in ``crs``."""
        return np.asarray(xy, dtype=float)[..., :2] + np.asarray(self.origin, dtype=float)

    def from_map(self, easting: float, northing: float) -> tuple[float, float]:
        return float(easting - self.origin[0]), float(northing - self.origin[1])

    def from_lonlat(self, lon: float, lat: float) -> tuple[float, float]:
        """WGS84 degrees -> local metres (needs a CRS)."""
        from pyproj import Transformer

        e, n = Transformer.from_crs("EPSG:4326", self.crs, always_xy=True).transform(lon, lat)
        return self.from_map(e, n)


def scene_frame(r: Raster, path: str | Path) -> tuple[Raster, Frame]:
    """The scene (model) raster as used by the mission (north-up, metric) and the frame centred on it.

    A raster with a transform but no CRS is placed by its transform with ``crs`` None."""
    if r.transform is None:
        return r, Frame()
    if r.crs is not None:
        lon, lat = to_lonlat(r.crs, *r.centre)
        metric = metric_crs_for(r.crs, lon, lat)
        if metric != r.crs or not r.north_up:
            r = warp_raster(r, metric)
    elif not r.north_up:
        raise RasterError(f"{path}: rotated transform without a CRS: cannot make it north-up")
    return r, Frame(r.crs, r.centre, mapped=True)


def place_in_frame(r: Raster, frame: Frame, path: str | Path) -> tuple[Raster, tuple[float, float]]:
    """A world raster north-up in ``frame.crs`` and the local ``(x, y)`` of its centre (metres)."""
    if r.crs is not None and frame.crs is not None:
        from pyproj import CRS

        if not CRS.from_user_input(r.crs).equals(CRS.from_user_input(frame.crs)) or not r.north_up:
            px = r.pixel_size
            res = None
            if not CRS.from_user_input(r.crs).is_geographic and px is not None:
                res = px
            r = warp_raster(r, frame.crs, res)
    elif (r.crs is None) != (frame.crs is None):
        which = "the world raster has no CRS" if r.crs is None else "the scene raster has no CRS"
        raise RasterError(f"{path}: cannot place it on the scene: {which}")
    elif not r.north_up:
        raise RasterError(f"{path}: rotated transform without a CRS: cannot make it north-up")
    return r, frame.from_map(*r.centre)


# -- goals ------------------------------------------------------------------------------------------
def nadir_pose(x: float, y: float, altitude: float, yaw_deg: float = 0.0) -> list[float]:
    """Pose vector of a nadir camera at local ``(x, y)``, ``altitude`` m above the plane, its x axis at
    ``yaw_deg`` counter-clockwise from east (``yaw_deg = 0`` is today's ``[x, y, z, pi, 0, 0]``)."""
    from .geometry import matrix_to_pose

    psi = math.radians(yaw_deg)
    c, s = math.cos(psi), math.sin(psi)
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ np.diag([1.0, -1.0, -1.0])
    M = np.eye(4)
    M[:3, :3], M[:3, 3] = R, (x, y, altitude)
    return matrix_to_pose(M).tolist()


def goal_pose(goal, frame: Frame) -> tuple[list[float], str]:
    """A goal table (``pose`` | ``x``/``y`` | ``easting``/``northing`` | ``lat``/``lon``) -> pose vector
    in the local frame and the key it came from (for error messages). Raises ValueError when the form
    needs a georeferenced scene that the mission does not have."""
    if goal.pose is not None:
        return list(goal.pose), "pose"
    if goal.x is not None:
        x, y = goal.x, goal.y
        key = "x"
    elif goal.easting is not None:
        if not frame.mapped:
            raise ValueError("easting/northing need a georeferenced scene texture (a GeoTIFF)")
        x, y = frame.from_map(goal.easting, goal.northing)
        key = "easting"
    else:
        if frame.crs is None:
            raise ValueError("lat/lon need a scene texture with a CRS (a GeoTIFF)")
        x, y = frame.from_lonlat(goal.lon, goal.lat)
        key = "lat"
    return nadir_pose(x, y, goal.altitude_m, goal.yaw_deg), key
