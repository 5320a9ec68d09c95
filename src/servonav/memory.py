"""The sensory (visual) memory on disk: versioned, checksummed, written atomically.

Layout of a memory folder::

    memory/
      manifest.json      format, version, mission digest, sensor, feature, poses, per-file SHA-256
      000000.npy ...     one float32 array per element (an image: NaN = no data; or any measurement)
      000000.x00.npy ... an element's experiences (version 4): views a navigation saw there

The folder is written into a temporary sibling and renamed into place only when complete, so a killed
planner leaves either the old memory or none. Loading verifies the format version, the checksums, the
shapes and, when asked, the mission digest, sensor and feature, and refuses anything else with a
:class:`~servonav.mission.MissionError` naming the file, the key and the reason.
"""

from __future__ import annotations

import dataclasses
import errno
import hashlib
import io
import json
import math
import os
import stat
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from .errors import SUBKEY, MissionError, validation_error
from .io import atomic_directory, write_bytes_atomic
from .resources import available_bytes, human_bytes

FORMAT = "servonav-sensory-memory"
VERSION = 3  # 2: lost_calibration (per-element neighbour costs), 3: lost_floors; 1 and 2 still load
VERSION_EXPERIENCES = 4  # 4: experiences (written only by a memory that has some; 1 to 3 still load)
READABLE = (1, 2, 3, 4)
MAX_ELEMENTS = 100_000  # elements in one memory
MAX_ELEMENT_VALUES = 8192 * 8192  # values in one element (the largest camera image)
MAX_MANIFEST_BYTES = 256 << 20
PLAIN_NAME = r"^[A-Za-z0-9_][A-Za-z0-9_.-]{0,127}$"  # a file inside the folder: no separator, not hidden
NPY_DTYPE = np.dtype("<f4")


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _npy_bytes(a: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.save(buf, np.ascontiguousarray(a, dtype=np.float32), allow_pickle=False)
    return buf.getvalue()


StrictCount = Annotated[int, Field(strict=True, ge=1, le=MAX_ELEMENT_VALUES)]
FinitePose = tuple[Annotated[float, Field(allow_inf_nan=False)], ...]


class _Element(BaseModel):
    model_config = ConfigDict(extra="allow", strict=True)
    file: Annotated[str, Field(pattern=PLAIN_NAME)]
    sha256: Annotated[str, Field(pattern=r"^[0-9a-f]{64}$")]
    shape: Annotated[list[StrictCount], Field(min_length=1, max_length=3)]

    @model_validator(mode="after")
    def _not_too_large(self):
        if math.prod(self.shape) > MAX_ELEMENT_VALUES:
            raise ValueError(f"{SUBKEY}shape{SUBKEY} {self.shape} is {math.prod(self.shape):.3g} values, "
                             f"more than the {MAX_ELEMENT_VALUES} of the largest camera image")
        return self


class _Experience(_Element):
    run: str = ""
    date: str = ""
    world: str = ""


class _Manifest(BaseModel):
    """The manifest's schema (strict types: a version ``true`` or ``1.0`` is not ``1``)."""

    model_config = ConfigDict(extra="allow", strict=True)
    format: str
    version: int
    mission_digest: str = ""
    mission_keys: dict[str, str] = {}
    sensor: dict[str, Any]
    feature: dict[str, Any]
    goal_indices: list[Annotated[int, Field(ge=0)]] = []
    poses: Annotated[list[Annotated[list[Annotated[float, Field(allow_inf_nan=False)]],
                                    Field(min_length=6, max_length=6)]],
                     Field(min_length=1, max_length=MAX_ELEMENTS)]
    elements: Annotated[list[_Element], Field(min_length=1, max_length=MAX_ELEMENTS)]
    info: dict[str, Any] = {}
    lost_calibration: list[Annotated[float, Field(ge=0, allow_inf_nan=False)] | None] | None = None
    lost_floors: list[Annotated[float, Field(ge=-1, le=1, allow_inf_nan=False)] | None] | None = None
    experiences: list[Annotated[list[_Experience], Field(max_length=64)]] | None = None


def _read_confined(folder: Path, name: str, key: str, limit: int) -> bytes:
    """Bytes of the regular file ``folder/name`` (``name`` already checked plain): no symbolic link,
    no FIFO or device, at most ``limit`` bytes; refused with the file, key and reason otherwise."""
    f = folder / name
    flags = os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_NONBLOCK", 0)
    try:
        fd = os.open(f, flags)
    except FileNotFoundError:
        raise MissionError(f, key, "file missing") from None
    except OSError as exc:
        why = "a symbolic link (refused)" if exc.errno == errno.ELOOP else (exc.strerror or str(exc))
        raise MissionError(f, key, why) from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise MissionError(f, key, "not a regular file")
        if st.st_size > limit:
            raise MissionError(f, key, f"{human_bytes(st.st_size)}, more than the "
                               f"{human_bytes(limit)} an element can take")
        with os.fdopen(fd, "rb", closefd=False) as fh:
            return fh.read(limit + 1)
    finally:
        os.close(fd)


def parse_npy(data: bytes, shape: list[int], where: Path, key: str) -> np.ndarray:
    """A float32 C-order array of ``shape`` from ``.npy`` bytes, checking the header before reading the
    data: magic, version, dtype, order, shape and size; no pickles (an ``.npz`` or other file renamed
    ``.npy`` is refused). Infinite values are refused (NaN is the format's "no data")."""
    bio = io.BytesIO(data)
    try:
        version = np.lib.format.read_magic(bio)
        if version == (1, 0):
            hshape, fortran, dtype = np.lib.format.read_array_header_1_0(bio, max_header_size=10000)
        elif version in ((2, 0), (3, 0)):
            hshape, fortran, dtype = np.lib.format.read_array_header_2_0(bio, max_header_size=10000)
        else:
            raise ValueError(f"unknown .npy version {version}")
    except (ValueError, OSError, SyntaxError, TypeError) as exc:
        raise MissionError(where, key, f"not an .npy array ({exc})") from None
    if dtype != NPY_DTYPE:
        raise MissionError(where, key, f"dtype {dtype} (a memory element is little-endian float32)")
    if fortran:
        raise MissionError(where, key, "Fortran-ordered array (expected C order)")
    if list(hshape) != list(shape):
        raise MissionError(where, f"{key}.shape", f"array header declares {tuple(hshape)}, manifest "
                           f"says {tuple(shape)}")
    n = math.prod(shape)
    if len(data) - bio.tell() != n * NPY_DTYPE.itemsize:
        raise MissionError(where, key, f"{len(data) - bio.tell()} data bytes for an array of "
                           f"{n * NPY_DTYPE.itemsize} bytes (truncated or padded)")
    arr = np.frombuffer(data, dtype=NPY_DTYPE, count=n, offset=bio.tell()).reshape(shape).copy()
    if np.isinf(arr).any():
        raise MissionError(where, key, "infinite values")
    return arr


def _differing(stored: dict[str, str], wanted: dict[str, str]) -> list[str]:
    return sorted(k for k in set(stored) | set(wanted) if stored.get(k) != wanted.get(k))


@dataclass(frozen=True)
class Experience:
    """A view a navigation saw at an element where its task was accepted (a memory that learns):
    the image (NaN = no data) and its provenance: the ``run`` that saw it, its ``date`` (given, or
    the time of the run) and the ``world`` it flew in."""

    image: np.ndarray
    run: str = ""
    date: str = ""
    world: str = ""

    def provenance(self) -> dict[str, str]:
        return {"run": self.run, "date": self.date, "world": self.world}


@dataclass
class SensoryMemory:
    """An ordered list of measurements (images) with the poses they were rendered from.

    ``sensor`` describes the sensor model (for a camera: its intrinsics); ``feature`` the feature
    settings; ``goal_indices`` the element index of every mission goal; ``info`` free metadata;
    ``mission_keys`` a digest per mission key that shapes the memory (``Mission.digest_parts``), so a
    refused memory can name the key that differs.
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
    mission_keys: dict[str, str] = field(default_factory=dict)
    # The place test's floors (navigation.place_floors): per element, the highest correlation it has
    # with unrelated places of the model; None where not computed.
    lost_floors: list[float | None] | None = None
    # Per element, the views navigations saw there (oldest first); None: a memory that never learned.
    experiences: list[list[Experience]] | None = None

    def __post_init__(self) -> None:
        if len(self.poses) != len(self.measurements):
            raise ValueError(f"{len(self.poses)} poses for {len(self.measurements)} measurements")
        if self.experiences is not None and len(self.experiences) != len(self.poses):
            raise ValueError(f"{len(self.experiences)} experience lists for {len(self.poses)} elements")

    def __len__(self) -> int:
        return len(self.poses)

    def save(self, path: str | Path) -> Path:
        """Write the memory folder atomically; returns its path."""
        path = Path(path)
        with atomic_directory(path) as tmp:
            files = [_write_array(tmp, f"{i:06d}.npy", m) for i, m in enumerate(self.measurements)]
            manifest = {
                "format": FORMAT,
                "version": VERSION if self.experiences is None else VERSION_EXPERIENCES,
                "mission_digest": self.mission_digest,
                "mission_keys": dict(self.mission_keys),
                "sensor": self.sensor,
                "feature": self.feature,
                "goal_indices": [int(i) for i in self.goal_indices],
                "poses": [np.asarray(p, dtype=float).tolist() for p in self.poses],
                "elements": files,
                "info": self.info,
                "lost_calibration": self.lost_calibration,
                "lost_floors": self.lost_floors,
            }
            if self.experiences is not None:
                manifest["experiences"] = [
                    [_write_array(tmp, f"{i:06d}.x{j:02d}.npy", x.image) | x.provenance()
                     for j, x in enumerate(xs)] for i, xs in enumerate(self.experiences)]
            write_bytes_atomic(tmp / "manifest.json", json.dumps(manifest, indent=1).encode())
        return path

    @classmethod
    def load(
        cls,
        path: str | Path,
        mission_digest: str | None = None,
        sensor: dict[str, Any] | None = None,
        feature: dict[str, Any] | None = None,
        mission_keys: dict[str, str] | None = None,
    ) -> SensoryMemory:
        """Read and verify a memory folder. Given ``mission_digest``/``sensor``/``feature``, refuse a
        memory made for something else (``mission_keys``: name the keys that differ).

        Element files must be plain names inside the folder (refused before the path is touched),
        regular files, ``.npy`` float32 arrays of the manifest's shape and checksum; the memory must
        fit in the memory available."""
        path = Path(path)
        man = _read_manifest(path)
        mpath = path / "manifest.json"
        _check_lengths(mpath, man)
        _check_made_for(mpath, man, mission_digest, sensor, feature, mission_keys)
        _check_fits(mpath, man)
        measurements = [_read_element(path, i, el) for i, el in enumerate(man.elements)]
        poses = [np.asarray(p, dtype=float) for p in man.poses]
        return cls(poses, measurements, man.sensor, man.feature, man.mission_digest,
                   list(man.goal_indices), man.info, _floats(man.lost_calibration),
                   dict(man.mission_keys), _floats(man.lost_floors), _read_experiences(path, man))

    def experiences_of(self, k: int) -> list[Experience]:
        """Element ``k``'s experiences, oldest first (none for a memory that never learned)."""
        return [] if self.experiences is None else self.experiences[k]

    def images(self, k: int) -> list[np.ndarray]:
        """Element ``k``'s model image, then its experiences' (oldest first)."""
        return [self.measurements[k]] + [x.image for x in self.experiences_of(k)]

    def with_experiences(self, views: dict[int, Experience], limit: int) -> SensoryMemory:
        """A new memory: this one plus ``views`` (element -> experience), at most ``limit`` experiences
        per element, the oldest dropped. This memory is not changed."""
        if limit < 1:
            raise ValueError(f"limit must be at least 1, got {limit}")
        old = self.experiences or [[] for _ in range(len(self))]
        new = [(xs + [views[k]] if k in views else list(xs))[-limit:] for k, xs in enumerate(old)]
        return dataclasses.replace(self, experiences=new, info=dict(self.info))


def _read_manifest(path: Path) -> _Manifest:
    """The manifest of the memory folder ``path``: present, JSON, of this format, of a version this
    servonav reads and of the manifest's schema."""
    mpath = path / "manifest.json"
    if not path.is_dir():
        raise MissionError(path, "", "memory folder not found")
    if not mpath.exists():
        raise MissionError(mpath, "", "not a sensory memory (manifest.json missing)")
    text = _read_confined(path, "manifest.json", "", MAX_MANIFEST_BYTES)
    try:
        raw = json.loads(text)
    except (json.JSONDecodeError, UnicodeDecodeError, RecursionError) as exc:
        raise MissionError(mpath, "", f"corrupt manifest ({exc})") from None
    if not isinstance(raw, dict) or raw.get("format") != FORMAT:
        raise MissionError(mpath, "format", f"not a servonav memory (expected {FORMAT!r})")
    v = raw.get("version")
    if type(v) is not int or v not in READABLE:
        raise MissionError(mpath, "version", f"unsupported version {json.dumps(v)} "
                           f"(this servonav reads versions {', '.join(map(str, READABLE))})")
    try:
        return _Manifest.model_validate(raw)
    except ValidationError as exc:
        raise validation_error(exc).in_file(mpath) from None


def _write_array(folder: Path, name: str, a: np.ndarray) -> dict[str, Any]:
    """Write ``a`` as ``folder/name`` (.npy float32); its manifest entry."""
    data = _npy_bytes(a)
    (folder / name).write_bytes(data)
    return {"file": name, "sha256": _sha256(data), "shape": list(np.shape(a))}


def _read_experiences(path: Path, man: _Manifest) -> list[list[Experience]] | None:
    """The experiences of a version-4 manifest, each file checked as an element's is (None: none)."""
    if man.experiences is None:
        return None
    return [[Experience(_read_element(path, i, x, f"experiences[{i}][{j}]"), x.run, x.date, x.world)
             for j, x in enumerate(xs)] for i, xs in enumerate(man.experiences)]


def _check_lengths(mpath: Path, man: _Manifest) -> None:
    """One pose, and one calibration and floor where stored, per element; goals among the elements."""
    n = len(man.elements)
    if len(man.poses) != n:
        raise MissionError(mpath, "elements", f"{n} elements for {len(man.poses)} poses")
    if any(g >= n for g in man.goal_indices):
        raise MissionError(mpath, "goal_indices", f"an index beyond the {n} elements")
    if man.lost_calibration is not None and len(man.lost_calibration) != n:
        raise MissionError(mpath, "lost_calibration", "must be one cost >= 0 (or null) per element")
    if man.lost_floors is not None and len(man.lost_floors) != n:
        raise MissionError(mpath, "lost_floors",
                           "must be one correlation in [-1, 1] (or null) per element")
    if man.experiences is not None and (len(man.experiences) != n or man.version < VERSION_EXPERIENCES):
        raise MissionError(mpath, "experiences", f"must be one list per element, in a version "
                           f"{VERSION_EXPERIENCES} memory")
    for i, xs in enumerate(man.experiences or []):
        if any(x.shape != man.elements[i].shape for x in xs):
            raise MissionError(mpath, f"experiences[{i}]", "an experience of another shape than its element")


def _check_made_for(mpath: Path, man: _Manifest, mission_digest: str | None,
                    sensor: dict[str, Any] | None, feature: dict[str, Any] | None,
                    mission_keys: dict[str, str] | None) -> None:
    """Refuse a memory planned for another mission (naming the ``mission_keys`` that differ), sensor
    or feature than those given (None: not checked)."""
    if mission_digest is not None and man.mission_digest != mission_digest:
        keys = _differing(man.mission_keys, mission_keys or {}) if man.mission_keys and mission_keys \
            else []
        which = f"with a different {', '.join(keys)}" if keys else "for another mission or scene"
        raise MissionError(mpath, "mission_digest", f"memory was planned {which} (digest "
                           "mismatch); plan again")
    for name, want in (("sensor", sensor), ("feature", feature)):
        if want is not None and getattr(man, name) != want:
            raise MissionError(mpath, name, f"memory has {getattr(man, name)}, mission expects {want}")


def _check_fits(mpath: Path, man: _Manifest) -> None:
    """Refuse a memory that would not fit twice in the memory available (it is read, then parsed)."""
    shapes = [el.shape for el in man.elements] + [x.shape for xs in man.experiences or [] for x in xs]
    need = sum(math.prod(shape) for shape in shapes) * NPY_DTYPE.itemsize
    have = available_bytes()
    if have is not None and 2 * need > have:
        raise MissionError(mpath, "elements", f"the memory needs {human_bytes(need)} (twice that "
                           f"while loading); {human_bytes(have)} available")


def _read_element(path: Path, i: int, el: _Element, key: str | None = None) -> np.ndarray:
    """Element ``i`` of the memory folder ``path`` (``key``: the manifest's, default
    ``elements[i]``): its file confined to the folder, of its checksum, an array of its shape with at
    least one value."""
    key = key or f"elements[{i}]"
    limit = math.prod(el.shape) * NPY_DTYPE.itemsize + 4096
    data = _read_confined(path, el.file, key, limit)
    f = path / el.file
    if _sha256(data) != el.sha256:
        raise MissionError(f, f"{key}.sha256", "checksum mismatch (corrupt file)")
    arr = parse_npy(data, el.shape, f, key)
    if np.isnan(arr).all():
        raise MissionError(f, key, "no valid value (every value NaN = no data)")
    return arr


def _floats(values: list[float | None] | None) -> list[float | None] | None:
    """``values`` as floats, None kept (a missing list too)."""
    return None if values is None else [None if c is None else float(c) for c in values]


def camera_sensor(camera) -> dict[str, Any]:
    """Sensor description of a perspective camera, as stored in a memory manifest
    (:meth:`servonav.camera.Camera.description`)."""
    return camera.description()


def feature_info(spec) -> dict[str, Any]:
    """Feature description stored in a memory manifest
    (:meth:`servonav.features.FeatureSpec.description`)."""
    return spec.description()
