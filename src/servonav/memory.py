"""The sensory (visual) memory on disk: versioned, checksummed, written atomically.

Layout of a memory folder::

    memory/
      manifest.json      format, version, mission digest, sensor, feature, poses, per-file SHA-256
      000000.npy ...     one float32 array per element (an image: NaN = no data; or any measurement)

The folder is written into a temporary sibling and renamed into place only when complete, so a killed
planner leaves either the old memory or none. Loading verifies the format version, the checksums, the
shapes and, when asked, the mission digest, sensor and feature, and refuses anything else with a
:class:`~servonav.mission.MissionError` naming the file, the key and the reason.
"""

from __future__ import annotations

import hashlib
import io
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .errors import MissionError
from .io import atomic_directory, write_bytes_atomic

FORMAT = "servonav-sensory-memory"
VERSION = 2  # 2: lost_calibration (per-element neighbour costs); version 1 memories still load
READABLE = (1, 2)


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _npy_bytes(a: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.save(buf, np.ascontiguousarray(a, dtype=np.float32), allow_pickle=False)
    return buf.getvalue()


@dataclass
class SensoryMemory:
    """An ordered list of measurements (images) with the poses they were rendered from.

    ``sensor`` describes the sensor model (for a camera: its intrinsics); ``feature`` the feature
    settings; ``goal_indices`` the element index of every mission goal; ``info`` free metadata.
    """

    poses: list[np.ndarray]
    measurements: list[np.ndarray]
    sensor: dict[str, Any]
    feature: dict[str, Any]
    mission_digest: str = ""
    goal_indices: list[int] = field(default_factory=list)
    info: dict[str, Any] = field(default_factory=dict)
    # The lost check's calibration (navigation.neighbour_costs): per element, the model's own cost
    # to the neighbouring element; None where not computed (version 1 memories, range sensors).
    lost_calibration: list[float | None] | None = None

    def __post_init__(self) -> None:
        if len(self.poses) != len(self.measurements):
            raise ValueError(f"{len(self.poses)} poses for {len(self.measurements)} measurements")

    def __len__(self) -> int:
        return len(self.poses)

    def save(self, path: str | Path) -> Path:
        """Write the memory folder atomically; returns its path."""
        path = Path(path)
        with atomic_directory(path) as tmp:
            files = []
            for i, m in enumerate(self.measurements):
                data = _npy_bytes(m)
                name = f"{i:06d}.npy"
                (tmp / name).write_bytes(data)
                files.append({"file": name, "sha256": _sha256(data), "shape": list(np.shape(m))})
            manifest = {
                "format": FORMAT,
                "version": VERSION,
                "mission_digest": self.mission_digest,
                "sensor": self.sensor,
                "feature": self.feature,
                "goal_indices": [int(i) for i in self.goal_indices],
                "poses": [np.asarray(p, dtype=float).tolist() for p in self.poses],
                "elements": files,
                "info": self.info,
                "lost_calibration": self.lost_calibration,
            }
            write_bytes_atomic(tmp / "manifest.json", json.dumps(manifest, indent=1).encode())
        return path

    @classmethod
    def load(
        cls,
        path: str | Path,
        mission_digest: str | None = None,
        sensor: dict[str, Any] | None = None,
        feature: dict[str, Any] | None = None,
    ) -> SensoryMemory:
        """Read and verify a memory folder. Given ``mission_digest``/``sensor``/``feature``, refuse a
        memory made for something else."""
        path = Path(path)
        mpath = path / "manifest.json"
        if not path.is_dir():
            raise MissionError(path, "", "memory folder not found")
        if not mpath.is_file():
            raise MissionError(mpath, "", "not a sensory memory (manifest.json missing)")
        try:
            man = json.loads(mpath.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise MissionError(mpath, "", f"corrupt manifest ({exc})") from None
        if not isinstance(man, dict) or man.get("format") != FORMAT:
            raise MissionError(mpath, "format", f"not a servonav memory (expected {FORMAT!r})")
        if man.get("version") not in READABLE:
            raise MissionError(mpath, "version", f"unsupported version {man.get('version')!r} "
                               f"(this servonav reads versions {', '.join(map(str, READABLE))})")
        for key in ("poses", "elements", "sensor", "feature"):
            if key not in man:
                raise MissionError(mpath, key, "missing")
        if len(man["poses"]) != len(man["elements"]):
            raise MissionError(mpath, "elements", f"{len(man['elements'])} elements for "
                               f"{len(man['poses'])} poses")
        if mission_digest is not None and man.get("mission_digest") != mission_digest:
            raise MissionError(mpath, "mission_digest", "memory was planned for another mission or "
                               "scene (digest mismatch); plan again")
        for name, want in (("sensor", sensor), ("feature", feature)):
            if want is not None and man[name] != want:
                raise MissionError(mpath, name, f"memory has {man[name]}, mission expects {want}")
        measurements = []
        for i, el in enumerate(man["elements"]):
            f = path / str(el.get("file", ""))
            if not f.is_file():
                raise MissionError(f, f"elements[{i}]", "file missing")
            data = f.read_bytes()
            if _sha256(data) != el.get("sha256"):
                raise MissionError(f, f"elements[{i}].sha256", "checksum mismatch (corrupt file)")
            try:
                arr = np.load(io.BytesIO(data), allow_pickle=False)
            except ValueError as exc:
                raise MissionError(f, f"elements[{i}]", f"unreadable array ({exc})") from None
            if list(arr.shape) != list(el.get("shape", [])):
                raise MissionError(f, f"elements[{i}].shape", f"shape {arr.shape} != {el.get('shape')}")
            measurements.append(arr)
        poses = [np.asarray(p, dtype=float) for p in man["poses"]]
        if any(p.shape != (6,) or not np.all(np.isfinite(p)) for p in poses):
            raise MissionError(mpath, "poses", "every pose must be 6 finite numbers")
        calib = man.get("lost_calibration")
        if calib is not None and (not isinstance(calib, list) or len(calib) != len(poses) or any(
                c is not None and not (isinstance(c, (int, float)) and np.isfinite(c) and c >= 0)
                for c in calib)):
            raise MissionError(mpath, "lost_calibration", "must be one cost >= 0 (or null) per element")
        return cls(poses, measurements, man["sensor"], man["feature"], man.get("mission_digest", ""),
                   list(man.get("goal_indices", [])), man.get("info", {}),
                   None if calib is None else [None if c is None else float(c) for c in calib])


def camera_sensor(camera) -> dict[str, Any]:
    """Sensor description of a perspective camera, as stored in a memory manifest."""
    return {"kind": "perspective-camera", "width": camera.width, "height": camera.height,
            "fx": camera.fx, "fy": camera.fy, "cx": camera.cx, "cy": camera.cy}


def feature_info(spec) -> dict[str, Any]:
    """Feature description stored in a memory manifest."""
    return {"kind": spec.kind, "sigma": spec.sigma if spec.kind == "gzn" else None}
