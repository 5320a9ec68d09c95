"""GeoJSON of plans and flights, in the raster's CRS, for GIS tools (QGIS opens it as a vector layer).

Built from the output JSON only (``plan.json``, ``navigation.json``) and their ``frame``: map
coordinates are ``frame.origin + (x, y)``, Z is the altitude above the scene plane (metres). The CRS is
named with the ``crs`` member of the 2008 GeoJSON format (``urn:ogc:def:crs:EPSG::32614``), which QGIS
and GDAL honour; RFC 7946 allows only WGS84, so a file for a web map should be reprojected
(``ogr2ogr -t_srs EPSG:4326``). A plain-picture mission (``crs`` null) is written in its local metres
with no ``crs`` member.

Features (``properties.kind``): ``memory`` (one Point per memory element, with ``index``, ``yaw_deg``
and ``altitude_m``), ``path`` (LineString through the memory), ``lattice`` (MultiPoint of the lattice
nodes), ``rejected_edges`` (MultiLineString), ``goal`` (Points, ``index``), ``trajectory`` (LineString
of the true camera positions, with Z) and ``final`` (Point).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from .geometry import rotation_from_thetau
from .io import write_json


def _xy(frame: dict | None, pts) -> list[list[float]]:
    """Local ``(N, >=2)`` points -> ``[[E, N(, Z)], ...]`` map coordinates (Z kept when given)."""
    if len(pts) == 0:
        return []
    p = np.asarray(pts, dtype=float).reshape(len(pts), -1)
    origin = np.asarray((frame or {}).get("origin") or (0.0, 0.0), dtype=float)
    out = p[:, :3].copy() if p.shape[1] >= 3 else p[:, :2].copy()
    out[:, :2] += origin
    return out.tolist()


def _yaw_deg(pose) -> float:
    """Heading of the camera x axis, degrees counter-clockwise from east (the goals' ``yaw_deg``)."""
    R = rotation_from_thetau(np.asarray(pose, dtype=float)[3:6])
    return math.degrees(math.atan2(R[1, 0], R[0, 0]))


def _feature(geometry: dict, **props: Any) -> dict:
    return {"type": "Feature", "geometry": geometry, "properties": props}


def _poses(frame, poses, kind: str) -> list[dict]:
    return [_feature({"type": "Point", "coordinates": c}, kind=kind, index=i, altitude_m=float(p[2]),
                     yaw_deg=_yaw_deg(p))
            for i, (c, p) in enumerate(zip(_xy(frame, poses), poses, strict=True))]


def features(data: dict) -> list[dict]:
    """GeoJSON features of a ``plan.json`` or ``navigation.json`` dictionary (see the module doc)."""
    frame = data.get("frame")
    feats: list[dict] = []
    memory = data.get("path_poses") or data.get("memory_poses") or []
    if memory:
        feats += _poses(frame, memory, "memory")
        if len(memory) > 1:
            feats.append(_feature({"type": "LineString", "coordinates": _xy(frame, memory)}, kind="path"))
    if data.get("lattice_positions"):
        feats.append(_feature({"type": "MultiPoint", "coordinates": _xy(frame, data["lattice_positions"])},
                              kind="lattice"))
    if data.get("rejected_edges"):
        lines = [_xy(frame, edge) for edge in data["rejected_edges"]]
        feats.append(_feature({"type": "MultiLineString", "coordinates": lines}, kind="rejected_edges"))
    feats += _poses(frame, data.get("goal_poses") or [], "goal")
    traj = data.get("trajectory") or []
    if len(traj) > 1:
        feats.append(_feature({"type": "LineString", "coordinates": _xy(frame, traj)}, kind="trajectory",
                              reached_goal=data.get("reached_goal")))
    if data.get("final_pose") is not None:
        feats += [f | {"properties": f["properties"] | {"kind": "final"}}
                  for f in _poses(frame, [data["final_pose"]], "final")]
    return feats


def feature_collection(data: dict) -> dict:
    """A FeatureCollection of :func:`features`, naming the frame's CRS where it has one."""
    fc: dict[str, Any] = {"type": "FeatureCollection", "features": features(data)}
    crs = (data.get("frame") or {}).get("crs")
    if crs:
        name = f"urn:ogc:def:crs:EPSG::{crs.split(':', 1)[1]}" if crs.startswith("EPSG:") else crs
        fc["crs"] = {"type": "name", "properties": {"name": name}}
    return fc


def write_geojson(path: str | Path, data: dict) -> Path:
    """Atomically write :func:`feature_collection` of ``data`` to ``path``."""
    return write_json(path, feature_collection(data))
