"""Georeferenced rasters and the mission's working frame (rasterio + pyproj).

One reader for every raster file (:func:`read_raster`): a PNG/JPEG through OpenCV (no georeference), any
other file through rasterio (CRS, affine transform, no-data mask): GeoTIFF (striped, tiled, with
overviews, COG), a GDAL VRT mosaic (its tiles checked: present, one CRS; pixels no tile covers are
no-data), and the other formats of the wheel's GDAL (JPEG2000, ERDAS IMG, ...). ``read_raster(path,
window)`` reads one window of the file only; decoded windows are kept in a cache bounded in bytes
(:data:`WINDOWS`), so the world reading the scene's file, or a second mission on it, decodes nothing
again. The mission works in a *local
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
import os
import warnings
import xml.etree.ElementTree as ET
from collections import OrderedDict
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

TIFF_SUFFIXES = (".tif", ".tiff")
#: Read by OpenCV (no georeference); every other suffix goes to rasterio (GDAL).
OPENCV_SUFFIXES = (".png", ".jpg", ".jpeg", ".jpe", ".bmp", ".webp", ".pgm", ".ppm", ".pnm")

Window = tuple[int, int, int, int]  # row0, col0, rows, cols: pixels of a raster file


class RasterError(ValueError):
    """A raster file that cannot be read or placed (missing, unreadable, unknown CRS)."""


class _Placed:
    """Georeference helpers of anything with a ``shape`` and a ``transform``."""

    shape: tuple[int, int]
    transform: tuple[float, float, float, float, float, float] | None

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


@dataclass(frozen=True)
class RasterInfo(_Placed):
    """What a GDAL raster file is, without its pixels: ``shape`` ``(rows, cols)``, ``transform`` and
    ``crs`` as in :class:`Raster`, and its bytes per pixel (all bands) once decoded."""

    path: Path
    shape: tuple[int, int]
    transform: tuple[float, float, float, float, float, float] | None
    crs: str | None
    pixel_bytes: int


@dataclass(frozen=True)
class Raster(_Placed):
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


class WindowCache:
    """Decoded windows of raster files, least recently used out first, at most ``max_bytes`` in all
    (a window larger than that is read, not kept). Keys name the file (path, size, modification time)
    and the window; the arrays are read-only, so every reader shares them without a copy (the
    planner's forked workers too)."""

    def __init__(self, max_bytes: int) -> None:
        self.max_bytes = int(max_bytes)
        self._items: OrderedDict[tuple, tuple[np.ndarray, np.ndarray]] = OrderedDict()
        self.hits = self.misses = 0

    @property
    def nbytes(self) -> int:
        return sum(d.nbytes + v.nbytes for d, v in self._items.values())

    def get(self, key: tuple) -> tuple[np.ndarray, np.ndarray] | None:
        hit = self._items.get(key)
        if hit is None:
            self.misses += 1
            return None
        self.hits += 1
        self._items.move_to_end(key)
        return hit

    def put(self, key: tuple, data: np.ndarray, valid: np.ndarray) -> None:
        for a in (data, valid):
            a.setflags(write=False)
        if data.nbytes + valid.nbytes > self.max_bytes:
            return
        self._items[key] = (data, valid)
        while self.nbytes > self.max_bytes:
            self._items.popitem(last=False)

    def resize(self, max_bytes: int) -> None:
        """A new bound (the mission's ``scene.window_cache_mb``); the oldest windows go past it."""
        self.max_bytes = int(max_bytes)
        while self._items and self.nbytes > self.max_bytes:
            self._items.popitem(last=False)


#: The process's cache of decoded windows (:class:`WindowCache`); a mission sets its bound.
WINDOWS = WindowCache(256 << 20)


def read_raster(path: str | Path, window: Window | None = None) -> Raster:
    """Read an image file: PNG/JPEG with OpenCV (RGB order, no georeference), any other format with
    rasterio (bands last, CRS, transform, no-data; a VRT's tiles checked). ``window`` ``(row0, col0,
    rows, cols)``: those pixels only (rasterio formats), the transform that of the window. Raises
    :class:`RasterError` with the reason."""
    path = Path(path)
    if not path.is_file():
        raise RasterError(f"{path}: texture file not found")
    if path.suffix.lower() in OPENCV_SUFFIXES:
        data = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        if data is None:
            raise RasterError(f"{path}: not a readable image (PNG/JPEG/TIFF expected)")
        if data.ndim == 3:
            data = cv2.cvtColor(data, cv2.COLOR_BGRA2RGBA if data.shape[2] == 4 else cv2.COLOR_BGR2RGB)
        return Raster(data, np.ones(data.shape[:2], bool))
    with _dataset(path) as ds:
        t = ds.transform
        georef = not t.is_identity
        if window is not None:
            t = ds.window_transform(_rio_window(window))
        transform = (t.a, t.b, t.c, t.d, t.e, t.f) if georef else None
        crs = ds.crs.to_wkt() if (ds.crs is not None and georef) else None
        data, valid = _pixels(ds, path, window)
    data = data[0] if data.shape[0] == 1 else np.moveaxis(data, 0, -1)
    return Raster(data, valid, transform, crs)


def raster_info(path: str | Path) -> RasterInfo | None:
    """What the GDAL raster ``path`` is (no pixel read), or None for a PNG/JPEG (OpenCV's)."""
    path = Path(path)
    if path.suffix.lower() in OPENCV_SUFFIXES:
        return None
    with _dataset(path) as ds:
        t = ds.transform
        georef = not t.is_identity
        crs = ds.crs.to_wkt() if (ds.crs is not None and georef) else None
        pixel = sum(np.dtype(d).itemsize for d in ds.dtypes)
        return RasterInfo(path, (ds.height, ds.width), (t.a, t.b, t.c, t.d, t.e, t.f) if georef else None,
                          crs, pixel)


@contextmanager
def _dataset(path: Path):
    """The rasterio dataset of ``path`` (a VRT's tiles checked first); every failure a RasterError."""
    import rasterio
    from rasterio.errors import NotGeoreferencedWarning

    what = "TIFF" if path.suffix.lower() in TIFF_SUFFIXES else "raster"
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", NotGeoreferencedWarning)
            with rasterio.open(path) as ds:
                if ds.driver == "VRT":
                    _mosaic(path, ds)
                yield ds
    except rasterio.errors.RasterioError as exc:
        if what == "raster" and "not recognized as" in str(exc):
            raise RasterError(f"{path}: not a readable image (PNG/JPEG/TIFF or a raster GDAL reads "
                              "expected)") from None
        raise RasterError(f"{path}: cannot read {what} ({exc})") from None


def _rio_window(window: Window):
    from rasterio.windows import Window as RioWindow

    r0, c0, rows, cols = window
    return RioWindow(c0, r0, cols, rows)


def _pixels(ds, path: Path, window: Window | None) -> tuple[np.ndarray, np.ndarray]:
    """Bands ``(bands, rows, cols)`` and valid mask of ``window`` (None: the whole raster), through
    :data:`WINDOWS`."""
    win = (0, 0, ds.height, ds.width) if window is None else tuple(int(v) for v in window)
    r0, c0, rows, cols = win
    if rows <= 0 or cols <= 0 or r0 < 0 or c0 < 0 or r0 + rows > ds.height or c0 + cols > ds.width:
        raise RasterError(f"{path}: the window rows {r0}..{r0 + rows}, columns {c0}..{c0 + cols} is not "
                          f"inside the raster's {ds.height} x {ds.width} pixels")
    st = path.stat()
    key = (str(path), st.st_size, st.st_mtime_ns, win)
    if (hit := WINDOWS.get(key)) is not None:
        return hit
    tiles = _mosaic(path, ds) if ds.driver == "VRT" else None
    covered = None if tiles is None else _coverage(tiles, win)
    if covered is not None and not covered.any():
        raise RasterError(f"{path}: the window rows {r0}..{r0 + rows}, columns {c0}..{c0 + cols} lies "
                          "outside every tile of the mosaic")
    rw = None if window is None else _rio_window(win)
    data = ds.read(window=rw)
    valid = _valid(ds, data, rw)
    if covered is not None:
        valid &= covered
    if np.issubdtype(data.dtype, np.floating):
        valid &= np.all(np.isfinite(data), axis=0)
    WINDOWS.put(key, data, valid)
    return data, valid


def _valid(ds, data: np.ndarray, window=None) -> np.ndarray:
    """Valid pixels ``(rows, cols)``: with a no-data value, those where some band differs from it (a
    black pixel in one band is not missing); else the dataset's own mask (internal mask, alpha)."""
    nd = ds.nodata
    if nd is not None:
        missing = np.isnan(data) if np.isnan(nd) else data == np.asarray(nd).astype(data.dtype)
        return ~np.all(missing, axis=0)
    return ds.dataset_mask(window=window) > 0


# -- mosaics (GDAL VRT) -----------------------------------------------------------------------------
_MOSAICS: dict[tuple, list[tuple[Path, tuple[int, int, int, int]]]] = {}
_TILE_CRS: dict[tuple, str | None] = {}


def _mosaic(path: Path, ds) -> list[tuple[int, int, int, int]]:
    """The tiles of the VRT ``path`` as pixel rectangles ``(row0, col0, rows, cols)`` of the mosaic,
    after checking that each tile is there and in the mosaic's CRS."""
    from pyproj import CRS

    crs = CRS.from_user_input(ds.crs.to_wkt()) if ds.crs is not None else None
    tiles = _vrt_sources(path, ds)
    for tile in dict.fromkeys(t for t, _ in tiles):
        tile_crs = _tile_crs(path, tile)
        if crs is not None and tile_crs is not None and not CRS.from_user_input(tile_crs).equals(crs):
            raise RasterError(f"{path}: mixed CRSs: the tile {tile.name} is in {crs_name(tile_crs)}, the "
                              f"mosaic in {crs_name(crs.to_wkt())}")
        crs = crs if crs is not None or tile_crs is None else CRS.from_user_input(tile_crs)
    return [r for _, r in tiles]


def _vrt_sources(path: Path, ds) -> list[tuple[Path, tuple[int, int, int, int]]]:
    """Each source of the VRT ``path``: its file and where it lands ``(row0, col0, rows, cols)``."""
    st = path.stat()
    key = (str(path), st.st_size, st.st_mtime_ns)
    if key in _MOSAICS:
        return _MOSAICS[key]
    try:
        root = ET.fromstring(path.read_bytes())
    except ET.ParseError as exc:
        raise RasterError(f"{path}: not a readable VRT ({exc})") from None
    out = []
    for src in root.iter():
        name = src.find("SourceFilename")
        if name is None or not name.text:
            continue
        tile = Path(name.text)
        if name.get("relativeToVRT", "0") == "1" or not tile.is_absolute():
            tile = path.parent / tile
        dst = src.find("DstRect")
        rect = (0, 0, ds.height, ds.width) if dst is None else \
            tuple(int(round(float(dst.get(k, 0)))) for k in ("yOff", "xOff", "ySize", "xSize"))
        out.append((tile, rect))
    _MOSAICS[key] = out
    return out


def _tile_crs(path: Path, tile: Path) -> str | None:
    """The CRS (WKT) of one mosaic tile; a missing or unreadable tile is a RasterError on ``path``."""
    import rasterio

    try:
        st = tile.stat()
    except OSError:
        raise RasterError(f"{path}: the mosaic's tile {tile} is missing") from None
    key = (str(tile), st.st_size, st.st_mtime_ns)
    if key not in _TILE_CRS:
        try:
            with rasterio.open(tile) as t:
                _TILE_CRS[key] = None if t.crs is None else t.crs.to_wkt()
        except rasterio.errors.RasterioError as exc:
            raise RasterError(f"{path}: the mosaic's tile {tile.name} cannot be read ({exc})") from None
    return _TILE_CRS[key]


def _coverage(rects: list[tuple[int, int, int, int]], window: Window) -> np.ndarray:
    """Pixels of ``window`` some tile covers, ``(rows, cols)`` bool."""
    r0, c0, rows, cols = window
    out = np.zeros((rows, cols), bool)
    for tr, tc, th, tw in rects:
        a, b = max(tr - r0, 0), min(tr + th - r0, rows)
        c, d = max(tc - c0, 0), min(tc + tw - c0, cols)
        if a < b and c < d:
            out[a:b, c:d] = True
    return out


def write_vrt(path: str | Path, tiles: list[str | Path]) -> Path:
    """A GDAL VRT mosaic at ``path`` of the north-up GeoTIFF ``tiles`` (one CRS, one pixel size, one
    band layout), tile paths relative to the VRT; written atomically. What ``gdalbuildvrt`` writes,
    for where the GDAL command-line tools are not installed."""
    import rasterio

    path = Path(path)
    metas = []
    for t in tiles:
        with rasterio.open(t) as ds:
            metas.append((Path(t), ds.transform, ds.width, ds.height, ds.count, ds.dtypes[0], ds.crs,
                          ds.nodata))
    a, e = metas[0][1].a, metas[0][1].e
    x0 = min(m[1].c for m in metas)
    y0 = max(m[1].f for m in metas)
    x1 = max(m[1].c + a * m[2] for m in metas)
    y1 = min(m[1].f + e * m[3] for m in metas)
    width, height = int(round((x1 - x0) / a)), int(round((y1 - y0) / e))
    types = {"uint8": "Byte", "uint16": "UInt16", "int16": "Int16", "float32": "Float32"}
    bands = []
    for b in range(1, metas[0][4] + 1):
        srcs = []
        for t, tr, w, h, *_ in metas:
            rel = os.path.relpath(t.resolve(), path.resolve().parent)
            xo, yo = int(round((tr.c - x0) / a)), int(round((tr.f - y0) / e))
            srcs.append(f'<SimpleSource><SourceFilename relativeToVRT="1">{rel}</SourceFilename>'
                        f'<SourceBand>{b}</SourceBand><SrcRect xOff="0" yOff="0" xSize="{w}" ySize="{h}"/>'
                        f'<DstRect xOff="{xo}" yOff="{yo}" xSize="{w}" ySize="{h}"/></SimpleSource>')
        nd = metas[0][7]
        nodata = "" if nd is None else f"<NoDataValue>{nd}</NoDataValue>"
        bands.append(f'<VRTRasterBand dataType="{types[metas[0][5]]}" band="{b}">{nodata}'
                     + "".join(srcs) + "</VRTRasterBand>")
    crs = metas[0][6]
    srs = "" if crs is None else f"<SRS>{crs.to_wkt()}</SRS>"
    gt = f"{x0!r}, {a!r}, 0.0, {y0!r}, 0.0, {e!r}"
    text = (f'<VRTDataset rasterXSize="{width}" rasterYSize="{height}">{srs}<GeoTransform>{gt}'
            "</GeoTransform>" + "".join(bands) + "</VRTDataset>\n")
    from .io import write_bytes_atomic

    return write_bytes_atomic(path, text.encode())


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
