"""The route's corridor: the part of a map a mission can see, so that only that window is read.

A plan sees, around its goals (``[[goals]]``, ``[start]``, a task's ``[initial]`` and ``[desired]``):
the lattice, which reaches ``planning.margin`` times the longest goal-to-goal distance across the
route (planning/tessellate.py; re-initializations refine it, never widen it); the convergence-domain
probes from a goal pair's centre, at most ``max_extent_steps`` steps of ``δ`` (or half the view's
larger side, the field profile's least reach); and from every one of those poses the camera's view,
at the highest altitude the lattice reaches (kinggraph-3: its altitude band). :func:`route_box` is
the bounding box of all that, widened by one more view radius for the servo's transients, in the
mission's local frame (metres).

:func:`route_raster` reads that box of a north-up raster whose CRS is the frame's (any GDAL format;
one read through :data:`servonav.geo.WINDOWS`), its edges on a grid of :data:`BLOCK` pixels counted
from the frame's origin, so the same place gives the same window of every file that holds it (the
whole map, a crop of it, a mosaic of its tiles) and pyramid levels line up with those of the whole
raster. Where the box covers the raster, the raster is read whole, as before. The window is read at
full resolution, never from an overview or decimated: a plan on a window renders exactly what it
renders on the whole raster, and the renderer's own pyramid picks the level.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .geo import Frame, Raster, RasterError, RasterInfo, Window, goal_pose, read_raster

#: Window edges on multiples of this many pixels from the frame's origin (pyramid levels up to 8).
BLOCK = 256
#: The field profile's δ in ground pixels and its least probe reach (profiles.py), for a bound.
FIELD_DELTA_PX, EXTENT_VIEW, MAX_STEPS = 0.6, 0.5, 200


def _poses(raw, frame: Frame) -> list[np.ndarray]:
    """Every pose the mission names, 6-vectors in the local frame."""
    from .geometry import pose_to_matrix

    tables = list(raw.goals) + ([raw.start] if raw.start is not None else [])
    poses = [goal_pose(g, frame)[0] for g in tables]
    poses += [t.pose for t in (raw.initial, raw.desired) if t is not None]
    return [pose_to_matrix(np.asarray(p, float)) for p in poses]


def _corners(cam) -> tuple[np.ndarray, float]:
    """Rays ``(4, 3)`` through the image corners of a ``[camera]`` table, in the camera frame (z = 1),
    and its smaller focal length [px]."""
    if cam.fx is not None:
        fx, fy = cam.fx, cam.fy or cam.fx
    else:
        fx = fy = cam.focal_mm * 1e-3 / (cam.pixel_um * 1e-6)
    cx = (cam.width - 1) / 2 if cam.cx is None else cam.cx
    cy = (cam.height - 1) / 2 if cam.cy is None else cam.cy
    return np.array([[(u - cx) / fx, (v - cy) / fy, 1.0] for u in (0, cam.width - 1)
                     for v in (0, cam.height - 1)]), float(min(fx, fy))


def _reach_per_metre(M: np.ndarray, rays: np.ndarray) -> float | None:
    """Horizontal distance from the camera to its farthest ground corner, per metre of height; None
    when a corner looks above the horizon (the view has no bound)."""
    z = M[2, 3]
    d = rays @ M[:3, :3].T
    if z <= 0 or np.any(d[:, 2] >= -1e-9):
        return None
    return float(np.max(np.hypot(d[:, 0], d[:, 1]) / -d[:, 2]))


def route_box(raw, frame: Frame) -> tuple[float, float, float, float] | None:
    """``(x0, y0, x1, y1)`` metres of the local frame the mission can see (module doc), or None when
    it names no pose or a view reaches the horizon (then the whole map is read)."""
    try:
        Ms = _poses(raw, frame)
    except ValueError:  # a goal form the frame cannot place: load_mission says so
        return None
    if not Ms:
        return None
    rays, f = _corners(raw.camera)
    slopes = [_reach_per_metre(M, rays) for M in Ms]
    if any(s is None for s in slopes):
        return None
    xyz = np.array([M[:3, 3] for M in Ms])
    p = raw.planning
    span = max(float(np.max(np.linalg.norm(xyz[:, None] - xyz[None], axis=-1))), 0.0)
    z_hi = float(xyz[:, 2].max())
    if p.graph_dim == 3:
        z_hi = max(z_hi, 2.0 * z_hi if p.z_band is None else float(p.z_band[1]))
    g = z_hi / f  # a ground pixel at the highest altitude (a bound)
    delta = FIELD_DELTA_PX * g
    if isinstance(p.delta, (int, float)) and not isinstance(p.delta, bool):
        delta = max(delta, float(p.delta))
    steps = max(p.max_extent_steps or MAX_STEPS, MAX_STEPS)
    probes = steps * delta + EXTENT_VIEW * max(raw.camera.width, raw.camera.height) * g
    view = z_hi * max(slopes)
    pad = max(p.margin * span, probes) + 2.0 * view
    x0, y0 = xyz[:, :2].min(axis=0) - pad
    x1, y1 = xyz[:, :2].max(axis=0) + pad
    return float(x0), float(y0), float(x1), float(y1)


class OutsideRaster(RasterError):
    """The route's corridor lies outside a raster (for a world raster: it does not overlap the
    scene where the route runs)."""


def box_window(info: RasterInfo, frame: Frame, box, origin_px: tuple[float, float]) -> Window | None:
    """The pixel window ``(row0, col0, rows, cols)`` of ``info`` (north-up) covering ``box`` (local
    metres), on the :data:`BLOCK` grid from ``origin_px`` (the frame origin's ``(col, row)`` in the
    raster) and clipped to it; None when that is the whole raster. :class:`OutsideRaster` when the box
    lies outside the raster."""
    a, e = info.transform[0], -info.transform[4]
    oc, orow = origin_px
    c0 = oc + math.floor(box[0] / a / BLOCK) * BLOCK
    c1 = oc + math.ceil(box[2] / a / BLOCK) * BLOCK
    r0 = orow + math.floor(-box[3] / e / BLOCK) * BLOCK
    r1 = orow + math.ceil(-box[1] / e / BLOCK) * BLOCK
    rows, cols = info.shape
    c0, c1 = max(math.floor(c0), 0), min(math.floor(c1), cols)
    r0, r1 = max(math.floor(r0), 0), min(math.floor(r1), rows)
    if c0 >= c1 or r0 >= r1:
        raise OutsideRaster(f"{info.path}: the route's corridor (x {box[0]:.6g}..{box[2]:.6g} m, y "
                          f"{box[1]:.6g}..{box[3]:.6g} m of the frame) lies outside the raster")
    if (r0, c0, r1, c1) == (0, 0, rows, cols):
        return None
    return r0, c0, r1 - r0, c1 - c0


def _snap(v: float) -> float:
    """``v``, or the integer or half-integer within rounding error of it (a pixel corner or centre)."""
    h = round(2.0 * v) / 2.0
    return h if abs(v - h) < 1e-6 else v


def route_raster(path: Path, info: RasterInfo, raw, frame: Frame | None):
    """The window of ``info`` the mission ``raw`` needs: ``(raster, frame, centre)`` — the window as a
    :class:`~servonav.geo.Raster`, the mission's frame (``frame``, or for the scene the one centred on
    the whole raster) and the window centre's local ``(x, y)`` metres; None when the raster is to be
    read whole (not north-up in the frame's CRS, no route, or a corridor covering it)."""
    from .geo import metric_crs_for, to_lonlat

    if info.transform is None or not info.north_up:
        return None
    rows, cols = info.shape
    if frame is None:
        if info.crs is not None and metric_crs_for(info.crs, *to_lonlat(info.crs, *info.centre)) != info.crs:
            return None
        frame, origin_px = Frame(info.crs, info.centre, mapped=True), (cols / 2, rows / 2)
    else:
        from pyproj import CRS

        if (info.crs is None) != (frame.crs is None) or (
                info.crs is not None and not CRS.from_user_input(info.crs).equals(
                    CRS.from_user_input(frame.crs))):
            return None
        t = info.transform
        origin_px = tuple(_snap((o - c) / a) for o, c, a in zip(frame.origin, t[2::3], (t[0], t[4]),
                                                                strict=True))
    box = route_box(raw, frame)
    if box is None:
        return None
    window = box_window(info, frame, box, origin_px)
    if window is None:
        return None
    r0, c0, h, w = window
    t = info.transform
    centre = (t[0] * ((c0 + w / 2) - origin_px[0]), t[4] * ((r0 + h / 2) - origin_px[1]))
    raster: Raster = read_raster(path, window)
    return raster, frame, centre
