"""Mission and task files (TOML): parse, validate, explain errors, build the run-time objects.

Every problem is reported as one :class:`MissionError` line ``FILE: KEY: REASON`` before any work
starts (the command line turns it into exit code 2). The schema is the pydantic tables below; a key
the file does not name gets its profile's value (:mod:`servonav.profiles`).
"""

from __future__ import annotations

import dataclasses
import errno
import hashlib
import json
import math
import os
import stat
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
import tomllib
from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    ValidationError,
    field_validator,
    model_validator,
)

from .camera import Camera
from .control import DOF_NAMES, dof_indices
from .errors import SUBKEY, InputError, MissionError, MissionWarning
from .features import FeatureSpec
from .geo import Frame, RasterError, goal_pose, place_in_frame, read_raster, scene_frame
from .geometry import inverse, matrix_to_pose, pose_to_matrix
from .planning.stage import PlanParams
from .profiles import (
    DEFAULT,
    EXTENT_VIEW,
    FIELD_METHOD,
    FIELD_THRESHOLDS,
    PROFILES,
    RESOLVED,
    View,
    parse_quantity,
    px_text,
)
from .scene import PlanarScene, SceneError
from .servo import ServoSettings


def _no_bool(v: Any) -> Any:
    if isinstance(v, bool):
        raise ValueError(f"expected a number, got a boolean ({str(v).lower()})")
    return v


NotBool = BeforeValidator(_no_bool)
Finite = Annotated[float, Field(allow_inf_nan=False), NotBool]
Positive = Annotated[float, Field(gt=0, allow_inf_nan=False), NotBool]
NonNegative = Annotated[float, Field(ge=0, allow_inf_nan=False), NotBool]
Int = Annotated[int, Field(strict=True)]  # an integer: not a boolean, not a float
Count = Annotated[int, Field(strict=True, ge=0)]
SEED_MAX = 2**64 - 1
Rect = tuple[Finite, Finite, Finite, Finite]
Pose = tuple[Finite, Finite, Finite, Finite, Finite, Finite]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=False)


def _check_rects(rects: list[Rect]) -> list[Rect]:
    for r in rects:
        if r[0] == r[2] or r[1] == r[3]:
            raise ValueError(f"rectangle {list(r)} has zero area")
    return rects


class SceneTable(_Strict):
    texture: str
    size_m: tuple[Positive, Positive] | None = None
    gsd_m: Positive | None = None
    textureless: list[Rect] = []

    _rects = field_validator("textureless")(_check_rects)

    @model_validator(mode="after")
    def _one_size(self):
        if self.size_m is not None and self.gsd_m is not None:
            raise ValueError("give size_m or gsd_m, not both")
        return self


class OccluderTable(_Strict):
    """A moving uniform patch (a 'pedestrian') crossing the view, in world metres."""

    size_m: tuple[Positive, Positive] = (0.5, 0.5)
    start: tuple[Finite, Finite] = (0.0, 0.0)
    velocity: tuple[Finite, Finite] = (0.0, 0.0)  # m/s on the ground
    value: Annotated[float, Field(ge=0, le=255), NotBool] = 0.0


Intensity = Annotated[float, Field(ge=0, le=2, allow_inf_nan=False), NotBool]


class LightingTable(_Strict):
    """``[world] lighting`` of the MuJoCo worlds (meanings in
    :class:`servonav.worlds.mujoco_common.Lighting`; intensities are fractions of full white)."""

    ambient: Intensity = 0.3
    diffuse: Intensity = 0.7
    specular: Intensity = 0.0
    direction: tuple[Finite, Finite, Finite] = (0.0, 0.0, -1.0)  # world frame, towards the ground
    headlight: Intensity = 0.0
    shadows: bool = False

    @field_validator("direction")
    @classmethod
    def _down(cls, d):
        if not d[2] < 0:
            raise ValueError(f"expected [x, y, z] with z < 0 (light towards the ground), got {list(d)}")
        return d


class WorldTable(_Strict):
    texture: str | None = None
    size_m: tuple[Positive, Positive] | None = None
    gsd_m: Positive | None = None
    gain: Positive = 1.0
    offset: Finite = 0.0
    gamma: Positive = 1.0
    noise_std: NonNegative = 0.0
    blur_sigma: NonNegative = 0.0
    textureless: list[Rect] = []
    robot: str = "kinematic"
    seed: Annotated[int, Field(strict=True, ge=0, le=SEED_MAX)] = 0
    drop_rate: Annotated[float, Field(ge=0, lt=1), NotBool] = 0.0
    occluders: list[OccluderTable] = []
    reach_m: Positive | None = None  # kinematic arm workspace: radius around base
    base: tuple[Finite, Finite, Finite] | None = None
    tilt_limit_rad: Positive | None = None  # kinematic arm wrist range: max optical-axis tilt from nadir
    imu_std_deg: NonNegative | None = None  # an IMU reads gravity to this σ per axis (deg)
    altimeter_std_m: NonNegative | None = None  # an altimeter reads the height to this σ (m)
    latency_s: NonNegative | None = None
    latency_std_s: NonNegative | None = None
    wind_std: NonNegative | None = None
    lighting: LightingTable = LightingTable()
    joint_limits: dict[str, tuple[Finite, Finite]] = {}  # mujoco-arm: tightened joint ranges (rad)
    gimbal: bool = True  # mujoco-drone: roll/pitch-stabilized camera
    derotate: bool = False  # mujoco-drone, gimbal = false: warp frames to the level attitude (IMU)

    _rects = field_validator("textureless")(_check_rects)

    @field_validator("robot")
    @classmethod
    def _robot(cls, v: str) -> str:
        known = ("kinematic", "quadrotor", "mujoco-arm", "mujoco-drone")
        if v not in known:
            raise ValueError(f"unknown robot {v!r}; expected one of {', '.join(known)}")
        return v

    @model_validator(mode="after")
    def _robot_keys(self):
        for key, robots in ROBOT_KEYS.items():
            if key in self.model_fields_set and self.robot not in robots:
                raise ValueError(f"{SUBKEY}{key}{SUBKEY} the {self.robot} robot does not read it (only "
                                 f"{', '.join(robots)}): remove it or choose one of those robots")
        return self


FLYING = ("kinematic", "quadrotor", "mujoco-drone")
# [world] keys that only some robots read: given for another robot they would do nothing, so refused.
ROBOT_KEYS = {"reach_m": ("kinematic",), "tilt_limit_rad": ("kinematic",),
              "base": ("kinematic", "mujoco-arm"), "imu_std_deg": FLYING, "altimeter_std_m": FLYING,
              "latency_s": FLYING,
              "latency_std_s": ("kinematic", "quadrotor"), "wind_std": ("quadrotor",),
              "lighting": ("mujoco-arm", "mujoco-drone"), "joint_limits": ("mujoco-arm",),
              "gimbal": ("mujoco-drone",), "derotate": ("mujoco-drone",)}


class CameraTable(_Strict):
    width: Annotated[int, Field(strict=True, gt=0, le=8192)]
    height: Annotated[int, Field(strict=True, gt=0, le=8192)]
    fx: Positive | None = None
    fy: Positive | None = None
    cx: Finite | None = None
    cy: Finite | None = None
    focal_mm: Positive | None = None
    pixel_um: Positive | None = None

    @model_validator(mode="after")
    def _focal(self):
        if self.fx is None and self.focal_mm is None:
            raise ValueError("give fx (and fy) in pixels, or focal_mm and pixel_um")
        if self.focal_mm is not None and self.pixel_um is None:
            raise ValueError("focal_mm needs pixel_um")
        return self


def _quantity(kind: str):
    def check(v: Any) -> Any:
        parse_quantity(v, kind)
        return v
    return BeforeValidator(check)


Length = Annotated[float | str, _quantity("length")]
Angle = Annotated[float | str, _quantity("angle")]
Speed = Annotated[float | str, _quantity("speed")]

_SERVO = ServoSettings()  # the defaults of [servo] are the settings' own
_PLAN = PlanParams()  # and those of [planning]


class ServoTable(_Strict):
    """The ``[servo]`` table; :meth:`to_settings` builds the :class:`~servonav.servo.ServoSettings`
    (units and meanings there; its defaults are these)."""

    feature: Literal["luminance", "zn", "gzn", "mind", "cfog"] = _SERVO.feature.kind
    sigma: Annotated[float, Field(gt=0, le=8192, allow_inf_nan=False), NotBool] = \
        _SERVO.feature.sigma  # GZN Gaussian σ, MIND patch σ, CFOG smoothing σ [px]
    law: Literal["gauss-newton", "levenberg-marquardt", "gradient"] = _SERVO.law
    gain: Positive = _SERVO.gain  # λ [1/s]
    mu: NonNegative = _SERVO.mu  # LM damping [dimensionless]
    mu_switch: Count | None = _SERVO.mu_switch  # LM: iterations before mu_final
    mu_final: NonNegative = _SERVO.mu_final
    dof: Int | list[str] = len(_SERVO.dof)  # a count or DoF names
    # The thresholds: a number in the SI unit or a string with a unit ("0.2 px", "5 cm"); None: the
    # profile's (servonav.profiles: the thesis' constant, or derived from the view)
    eps_d: Length | None = None  # final position error [m]
    eps_o: Angle | None = None  # each final rotation error [rad]
    eps_t: Annotated[int, Field(strict=True, gt=0)] = _SERVO.eps_t  # iterations per task
    eps_v: Speed | None = None  # ‖u‖ threshold, Eq. 4.5: unweighted norm of (v [m/s], ω [rad/s])
    goal_tolerance: Length | None = None  # a navigation reached its goal within it [m]
    dt: Positive = _SERVO.dt  # [s] per iteration
    depth: Literal["plane", "constant"] = _SERVO.depth
    constant_z: Positive | None = _SERVO.constant_z  # [m]
    switching: Literal["velocity", "error", "cost", "blend"] = "velocity"  # memory access (navigation)
    robust: Literal["none", "huber", "tukey"] = _SERVO.robust  # M-estimator in the control law (IRLS)
    robust_c: Positive | None = _SERVO.robust_c  # its tuning constant [MAD units]
    levels: Annotated[int, Field(strict=True, ge=1, le=8)] = _SERVO.levels  # coarse to fine: pyramid levels
    bootstrap: bool = _SERVO.bootstrap  # one gated global registration when a task starts
    bootstrap_psr: Positive = _SERVO.bootstrap_psr  # its least peak-to-sidelobe ratio [dimensionless]
    # one registration when a task ends on ‖u‖ < ε_v, by this feature, and its largest shift [px]
    final_registration: Literal["none", "zn", "gzn", "mind", "cfog"] = _SERVO.final_registration
    final_registration_px: Positive = _SERVO.final_registration_px
    # a final registration beyond that, within the bootstrap's bound, restarts the task from where it
    # puts the robot (on trial: servo.py's module doc)
    final_registration_restart: bool = _SERVO.final_registration_restart

    @field_validator("dof")
    @classmethod
    def _dof(cls, v):
        try:
            dof_indices(v)
        except ValueError as exc:
            msg = str(exc)
            raise ValueError(msg if "vx" in msg else f"{msg} (names: {', '.join(DOF_NAMES)})") from None
        return v

    def to_settings(self) -> ServoSettings:
        """The servo settings of this table (``switching`` belongs to navigation, not to a task)."""
        fields = {f.name for f in dataclasses.fields(ServoSettings)}
        kw = {k: v for k, v in self.model_dump().items()
              if k in fields and k not in ("feature", "dof") and v is not None}
        return ServoSettings(feature=FeatureSpec(self.feature, self.sigma), dof=self.dof, **kw)


class PlanningTable(_Strict):
    """The ``[planning]`` table; :meth:`to_params` builds the :class:`~servonav.planning.PlanParams`
    (meanings there; its defaults are these)."""

    graph_dim: Annotated[int, Field(strict=True, ge=1, le=3)] = _PLAN.graph_dim
    domain: Literal["virtual", "hybrid", "estimated"] | Positive = _PLAN.domain  # or d_min [m]
    domain_ratio: Annotated[float, Field(gt=0, le=1, allow_inf_nan=False), NotBool] = \
        _PLAN.domain_ratio  # d_min = domain_ratio x the evaluated d_min
    delta: Length | None = None  # domain probe step δ [m] (None: the profile's; units as [servo] eps_d)
    # lattice half-width across the segment [fraction of its length]
    margin: Annotated[float, Field(ge=0, le=10, allow_inf_nan=False), NotBool] = _PLAN.margin
    workers: Count = _PLAN.workers  # worker processes; 0 = all usable CPUs, more are capped
    max_reinit: Count = _PLAN.max_reinit
    # bound on one domain probe [steps of δ] (None: the profile's)
    max_extent_steps: Annotated[int, Field(strict=True, gt=0)] | None = None
    task_timeout_s: Positive = _PLAN.task_timeout_s  # the longest wait for a worker's next result [s]
    max_nodes: Annotated[int, Field(strict=True, gt=0)] = _PLAN.max_nodes  # lattice nodes of one pair
    max_tasks: Annotated[int, Field(strict=True, gt=0)] = _PLAN.max_tasks  # worst-case domain tasks
    cost: Literal["distance", "memory", "energy"] = _PLAN.cost  # path cost (planning/kinggraph.py)
    false_convergence: bool = _PLAN.false_convergence  # beyond the thesis: tasks also fail on it
    refine: Literal["local", "reinit"] = _PLAN.refine  # graph update: split rejected edges, or thesis
    refine_depth: Annotated[int, Field(ge=0, le=12)] = _PLAN.refine_depth  # splits of one lattice edge
    edge_cache: bool = _PLAN.edge_cache  # keep judged edges in OUT/edge_cache/ (resume, extend)
    engine: Literal["local", "ray"] = _PLAN.engine  # where evaluations run (planning/engine.py)
    ray_address: str | None = _PLAN.ray_address  # engine "ray": cluster to join (None: a local one)
    early_exit: bool = _PLAN.early_exit  # beyond the thesis: a planning task fails once it moved away
    domain_reuse_m: NonNegative = _PLAN.domain_reuse_m  # > 0: pairs re-use a domain this close [m]
    domain_search: Literal["sweep", "bisect"] = _PLAN.domain_search  # the planner's d_min search

    def to_params(self) -> PlanParams:
        """The planner's parameters of this table."""
        return PlanParams(**{k: v for k, v in self.model_dump().items() if v is not None})


class RouteTable(_Strict):
    """One route of a route network: indices of ``[[goals]]`` (planning/routes.py)."""

    goals: Annotated[list[Annotated[int, Field(ge=0)]], Field(min_length=2)]
    # a folder name under OUT/routes/: letters, digits, "_", "-" and ".", not starting with a dot
    name: Annotated[str, Field(pattern=r"^[A-Za-z0-9_-][A-Za-z0-9_.-]{0,63}$")] | None = None


class DepotTable(_Strict):
    """A depot: one route from ``goal`` to every other goal (and back with ``round_trip``)."""

    goal: Annotated[int, Field(ge=0)] = 0
    round_trip: bool = False


class PoseTable(_Strict):
    pose: Pose


class GoalTable(_Strict):
    """A goal or start: ``pose`` in the local frame, or a nadir view over a point — ``x`` and ``y`` in
    the local frame (metres, the scene centred on the origin, any scene), or on a georeferenced map
    ``easting`` and ``northing`` (the frame's CRS) or ``lat`` and ``lon`` (WGS84 degrees) — with
    ``altitude_m`` above the plane and ``yaw_deg`` (0 = camera x axis along +x / east,
    counter-clockwise). Converted by :func:`servonav.geo.goal_pose`."""

    pose: Pose | None = None
    x: Finite | None = None
    y: Finite | None = None
    easting: Finite | None = None
    northing: Finite | None = None
    lat: Annotated[float, Field(ge=-90, le=90), NotBool] | None = None
    lon: Annotated[float, Field(ge=-180, le=180), NotBool] | None = None
    altitude_m: Positive | None = None
    yaw_deg: Finite | None = None

    @model_validator(mode="after")
    def _one_form(self):
        forms = [name for name, keys in (("pose", ("pose",)), ("x/y", ("x", "y")),
                                         ("easting/northing", ("easting", "northing")),
                                         ("lat/lon", ("lat", "lon")))
                 if any(getattr(self, k) is not None for k in keys)]
        if len(forms) != 1:
            raise ValueError("give exactly one of pose, x/y, easting/northing or lat/lon"
                             + (f" (got {' and '.join(forms)})" if forms else ""))
        if forms[0] == "pose":
            if self.altitude_m is not None or self.yaw_deg is not None:
                raise ValueError("altitude_m and yaw_deg go with x/y, easting/northing or lat/lon, not pose")
            return self
        a, b = forms[0].split("/")
        if getattr(self, a) is None or getattr(self, b) is None:
            raise ValueError(f"{forms[0]} needs both {a} and {b}")
        if self.altitude_m is None:
            raise ValueError(f"{forms[0]} needs altitude_m (metres above the scene plane)")
        if self.yaw_deg is None:
            self.yaw_deg = 0.0
        return self


class PTRTable(_Strict):
    """Photometric Teach & Repeat parameters (thesis ch. 3)."""

    step: Positive | None = None  # Δ between candidates [m] (None: one ground pixel, ptr.py)
    # selection criterion (the thesis' ε_d of 3.4.2, renamed: not the metre ε_d of [servo]): keep a
    # candidate when dC/ds < eps_slope, C = RMS GZN difference [GZN units per metre of line];
    # None: eps_slope_px [GZN units per ground pixel, dimensionless] over the ground pixel (ptr.py)
    eps_slope: Positive | None = None
    eps_slope_px: Positive = 0.02
    eps_e: Positive = 0.1  # update: per-pixel GZN cost threshold [GZN units², e·e / n]
    floor_patience: Annotated[int, Field(ge=0)] = 10  # update also on the element's cost floor [images]
    # positioning (3.6.1): hover while the per-pixel cost C <= eps_min, servo while eps_min < C < eps_max;
    # C >= eps_max: failed [per-pixel GZN cost e·e / n, GZN units²]. Not the thesis' ratio
    # (ptr.HOVER_RATIO x eps_max): with it the simulated quadrotor drifts out of the view
    # (benchmarks/bench_ptr.py shows both).
    eps_min: Positive = 0.01
    eps_max: Positive = 1.5
    settle: Annotated[int, Field(strict=True, ge=0)] = 20  # null twists after each memory update [iterations]

    @model_validator(mode="before")
    @classmethod
    def _old_name(cls, data):
        """``eps_d``, the old name of ``eps_slope``, still parses (deprecated: it read as the metre
        ε_d of ``[servo]``)."""
        if isinstance(data, dict) and "eps_d" in data:
            data = dict(data)
            if "eps_slope" in data:
                raise ValueError("give eps_slope (eps_d is its deprecated old name), not both")
            data["eps_slope"] = data.pop("eps_d")
        return data


class MissionFile(_Strict):
    profile: Literal[PROFILES] = DEFAULT  # what the keys the file does not name get (servonav.profiles)
    scene: SceneTable
    world: WorldTable | None = None
    camera: CameraTable
    servo: ServoTable = ServoTable()
    planning: PlanningTable = PlanningTable()
    ptr: PTRTable = PTRTable()
    goals: list[GoalTable] = []
    routes: list[RouteTable] = []
    depot: DepotTable | None = None
    start: GoalTable | None = None
    initial: PoseTable | None = None
    desired: PoseTable | None = None

    @field_validator("servo")
    @classmethod
    def _sigma_fits(cls, v: ServoTable, info) -> ServoTable:
        cam = info.data.get("camera")
        if cam is not None and v.sigma > max(cam.width, cam.height):
            raise ValueError(f"{SUBKEY}sigma{SUBKEY} sigma = {v.sigma:g} px is wider than the {cam.width} "
                             f"x {cam.height} image (a blur beyond the image size is meaningless)")
        return v


# Keys that never change a memory (run-time settings): left out of the mission digest.
RUN_TIME_KEYS = frozenset({
    "planning.workers", "planning.task_timeout_s", "planning.max_nodes", "planning.max_tasks",
    "servo.switching", "servo.goal_tolerance", "servo.final_registration", "servo.final_registration_px",
    "servo.final_registration_restart",
    "ptr.eps_e", "ptr.eps_min", "ptr.eps_max", "ptr.settle",
})


@dataclass
class Mission:
    """A validated mission (or single positioning task) with its run-time objects built."""

    path: Path
    raw: MissionFile
    scene: PlanarScene
    camera: Camera
    settings: Any  # servo.ServoSettings
    goals: list[np.ndarray] = field(default_factory=list)  # 4x4 wMc
    start: np.ndarray | None = None
    initial: np.ndarray | None = None
    desired: np.ndarray | None = None
    world_scene: PlanarScene | None = None
    frame: Frame = field(default_factory=Frame)  # the local metric frame on the map (servonav.geo)
    view: View | None = None  # the view the thresholds are derived from (servonav.profiles)
    effective: dict = field(default_factory=dict)  # every effective setting: value, unit, source
    named: frozenset = frozenset()  # the [servo] and [planning] keys the file names ("servo.feature")

    @property
    def profile(self) -> str:
        return self.raw.profile

    def stamp(self) -> dict:
        """What ran, for every output JSON: ``profile`` and ``settings`` (each effective threshold and
        method key with its value, unit and source: "mission", "profile" or "derived"), and the view
        the derived ones come from."""
        v = self.view
        view = None if v is None else {"depth_m": v.depth_m, "focal_px": v.focal_px,
                                       "ground_px_m": v.ground_px}
        return {"profile": self.profile, "settings": self.effective, "view": view}

    @property
    def planning(self) -> PlanningTable:
        return self.raw.planning

    @property
    def world(self) -> WorldTable:
        return self.raw.world or WorldTable()

    def error(self, key: str, reason: str) -> MissionError:
        return MissionError(self.path, key, reason)

    def digest_parts(self) -> dict[str, str]:
        """Digest (16 hex digits) of each mission key that shapes a memory: the scene texture and
        size, the camera intrinsics, every ``[servo]``, ``[planning]`` and ``[ptr]`` key except the
        run-time ones (:data:`RUN_TIME_KEYS`: workers, switching, ...), and the goals. The world,
        start and task poses are where a memory is used, not what it is."""
        def h(obj: Any) -> str:
            if isinstance(obj, np.ndarray):
                data = np.ascontiguousarray(obj).tobytes() + str(obj.shape).encode()
            else:
                data = json.dumps(obj, sort_keys=True, default=str).encode()
            return hashlib.sha256(data).hexdigest()[:16]

        c = self.camera
        parts = {"scene.texture": h(self.scene.texture), "scene.size_m": h(list(self.scene.size_m)),
                 "scene.textureless": h(self.raw.scene.textureless),
                 "camera": h([c.width, c.height, c.fx, c.fy, c.cx, c.cy]),
                 "goals": h([np.round(g, 12).tolist() for g in self.goals])}
        for table in ("servo", "planning", "ptr"):
            for k, v in getattr(self.raw, table).model_dump().items():
                if f"{table}.{k}" not in RUN_TIME_KEYS:
                    parts[f"{table}.{k}"] = h(v)
        return parts

    def digest(self) -> str:
        """SHA-256 of what shapes a memory (:meth:`digest_parts`)."""
        return hashlib.sha256(json.dumps(self.digest_parts(), sort_keys=True).encode()).hexdigest()


def _format_loc(loc: tuple) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        elif part in ("function-after", "function-before", "tagged-union") or str(part).startswith(
            ("int", "float", "str", "list", "tuple", "literal")
        ) and out:
            continue
        else:
            out += ("." if out else "") + str(part)
    return out or "(top level)"


def validation_error(exc: ValidationError, prefix: str = "") -> InputError:
    """The first error of a pydantic validation as an :class:`InputError` naming the dotted key
    (under ``prefix``, e.g. ``"world.lighting"``) and the reason."""
    err = exc.errors()[0]
    key = _format_loc(err["loc"])
    if prefix:
        key = prefix if key == "(top level)" else f"{prefix}.{key}"
    msg = err["msg"].removeprefix("Value error, ")
    if msg.startswith(SUBKEY):  # a table validator naming one of its keys
        sub, msg = msg[len(SUBKEY):].split(SUBKEY + " ", 1)
        return InputError(f"{key}.{sub}", msg)
    if err["type"] == "extra_forbidden":
        msg = "unknown key"
    elif err["type"] == "missing" and err["loc"] and isinstance(err["loc"][-1], int):
        key = _format_loc(err["loc"][:-1])  # a tuple with too few items
        msg = f"too few values: item {err['loc'][-1]} is missing"
    elif err["type"] == "missing":
        msg = "missing required key"
    elif "input" in err and err["type"] not in ("missing",) and not isinstance(err["input"], dict):
        msg = f"{msg} (got {err['input']!r})"
    return InputError(key, msg)


def regular_file(path: Path, key: str, what: str = "file", report: Path | None = None) -> Path:
    """``path`` if it is a regular file (symbolic links followed); otherwise a :class:`MissionError`
    (on ``report``, default ``path``) saying why: not found, a symbolic-link loop, a folder, a FIFO..."""
    report = path if report is None else report
    try:
        st = os.stat(path)
    except FileNotFoundError:
        where = f": {os.path.abspath(path)}" if key else ""
        raise MissionError(report, key, f"{what} not found{where}") from None
    except OSError as exc:
        why = "symbolic-link loop" if exc.errno == errno.ELOOP else (exc.strerror or str(exc))
        raise MissionError(report, key, f"{why}: {os.path.abspath(path)}") from None
    if not stat.S_ISREG(st.st_mode):
        kind = "a folder" if stat.S_ISDIR(st.st_mode) else "a FIFO" if stat.S_ISFIFO(st.st_mode) else \
            "a device or socket"
        raise MissionError(report, key, f"not a regular file ({kind}): {os.path.abspath(path)}")
    return path


MAX_MISSION_BYTES = 16 << 20


def read_toml(path: str | Path) -> dict:
    """A TOML file as a dict (a UTF-8 byte-order mark is accepted); every problem a MissionError."""
    path = Path(path)
    regular_file(path, "")
    try:
        with open(path, "rb") as f:
            data = f.read(MAX_MISSION_BYTES + 1)
    except OSError as exc:
        raise MissionError(path, "", exc.strerror or str(exc)) from None
    if len(data) > MAX_MISSION_BYTES:
        raise MissionError(path, "", f"larger than {MAX_MISSION_BYTES >> 20} MB; not a mission file")
    try:
        text = data.decode("utf-8").removeprefix("\ufeff")
    except UnicodeDecodeError:
        raise MissionError(path, "", "not a text (UTF-8) file") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise MissionError(path, "", f"not valid TOML ({exc})") from None
    except RecursionError:
        raise MissionError(path, "", "not valid TOML (nested too deeply)") from None


def _scene(path: Path, table: str, tex: str, size_m, gsd_m, rects) -> PlanarScene:
    tex_path = path.parent / tex
    regular_file(tex_path, f"{table}.texture", report=path)
    try:
        tex_path = tex_path.resolve()
        return PlanarScene.from_file(tex_path, size_m, gsd_m, rects)
    except SceneError as exc:
        raise MissionError(path, f"{table}.texture", str(exc)) from None
    except (OSError, RuntimeError) as exc:
        raise MissionError(path, f"{table}.texture", f"cannot read {tex_path} ({exc})") from None


def _georeferenced(path: Path, table: str, tex: str, rects, frame: Frame | None):
    """The ``[scene]`` (``frame`` None) or ``[world]`` texture placed by its georeference, with the
    mission's frame; None when the file has no georeference."""
    tex_path = regular_file(path.parent / tex, f"{table}.texture", report=path)
    try:
        tex_path = tex_path.resolve()
        raster = read_raster(tex_path)
        if raster.transform is None:
            return None
        if raster.crs is None:
            warnings.warn(MissionWarning(
                f"{path}: {table}.texture: {tex_path.name} has a geotransform but no CRS: its units are "
                "taken as metres (assign the raster its CRS if it has one, or give size_m / gsd_m)"),
                stacklevel=4)
        if frame is None:
            raster, frame = scene_frame(raster, tex_path)
            center = (0.0, 0.0)
        else:
            raster, center = place_in_frame(raster, frame, tex_path)
        return PlanarScene.from_raster(raster, rects, center, tex_path.stem), frame
    except (RasterError, SceneError) as exc:
        raise MissionError(path, f"{table}.texture", str(exc)) from None


def load_mission(path: str | Path, need: str = "mission") -> Mission:
    """Read and validate a mission (``need="mission"``: goals required; ``"teach"``: a mission that
    PT&R will teach, whose candidate images are estimated too) or a task (``need="task"``)."""
    path = Path(path)
    data = read_toml(path)
    try:
        raw = MissionFile.model_validate(data)
    except ValidationError as exc:
        err = validation_error(exc)
        if err.reason == "unknown key" and (near := did_you_mean(err.key)):
            err = InputError(err.key, f"unknown key; did you mean {near}?")
        raise err.in_file(path) from None
    sc = raw.scene
    placed = None if (sc.size_m or sc.gsd_m) else _georeferenced(path, "scene", sc.texture, sc.textureless,
                                                                  None)
    if placed is None:
        scene, frame = _scene(path, "scene", sc.texture, sc.size_m, sc.gsd_m, sc.textureless), Frame()
    else:
        scene, frame = placed
    c = raw.camera
    if c.fx is not None:
        camera = Camera(c.width, c.height, c.fx, c.fy or c.fx, c.cx, c.cy)
    else:
        camera = Camera.from_focal_mm(c.focal_mm, c.pixel_um, c.width, c.height)
        if c.cx is not None or c.cy is not None:
            camera = Camera(c.width, c.height, camera.fx, camera.fy, c.cx, c.cy)
    m = Mission(path, raw, scene, camera, None, frame=frame)
    w = raw.world
    if w is not None and w.texture and not (w.size_m or w.gsd_m) and frame.mapped:
        placed = _georeferenced(path, "world", w.texture, w.textureless, frame)
        if placed is None:
            raise MissionError(path, "world.texture", "the scene is georeferenced but this texture is "
                               "not: give the world's size_m or gsd_m (it is then centred on the scene)")
        m.world_scene = placed[0]
    elif w is not None and (w.texture or w.size_m or w.gsd_m or w.textureless):
        tex = w.texture or sc.texture
        size = w.size_m if (w.size_m or w.gsd_m) else (scene.size_m if w.texture is None else None)
        gsd = w.gsd_m if w.size_m is None else None
        if w.texture is not None and size is None and gsd is None:
            size = scene.size_m  # a newer image of the same place: same extent unless told
        m.world_scene = _scene(path, "world", tex, size, gsd, w.textureless)
    _check_overlap(path, m)
    for i, g in enumerate(raw.goals):
        m.goals.append(_goal(path, f"goals[{i}]", g, m))
    if raw.start is not None:
        m.start = _goal(path, "start", raw.start, m, strict=False)
    if raw.initial is not None:
        m.initial = _pose(path, "initial.pose", raw.initial.pose, scene, camera, strict=False)
    if raw.desired is not None:
        m.desired = _pose(path, "desired.pose", raw.desired.pose, scene, camera)
    if need in ("mission", "teach") and len(m.goals) < 2:
        raise MissionError(path, "goals", f"a mission needs at least two [[goals]], got {len(m.goals)}")
    _check_routes(path, raw, len(m.goals))
    if need == "task" and (m.initial is None or m.desired is None):
        key = "initial" if m.initial is None else "desired"
        raise MissionError(path, key, "a positioning task needs [initial] and [desired] poses")
    apply_profile(m)
    check_uncontrolled(m)
    check_memory(m, processes=1 if need == "task" else None)
    if need in ("mission", "teach"):
        check_work(m, teach=need == "teach")
    return m


def _table_keys() -> list[str]:
    """Every ``table.key`` of a mission file (and the root keys)."""
    out = []
    for name, f in MissionFile.model_fields.items():
        ann = f.annotation  # a table, an optional one (X | None) or an array of tables (list[X])
        tables = [a for a in (ann, *getattr(ann, "__args__", ()))
                  if isinstance(a, type) and not hasattr(a, "__origin__") and issubclass(a, BaseModel)]
        out += [f"{name}.{k}" for k in tables[0].model_fields] if tables else [name]
    return out


def did_you_mean(key: str) -> str | None:
    """The mission key nearest to an unknown one: the same key in another table (``servo.delta`` ->
    ``planning.delta``), else a close spelling in any table; None when nothing is close."""
    import difflib

    known = _table_keys()
    leaf = key.split(".")[-1].split("[")[0]
    same = [k for k in known if k.split(".")[-1] == leaf and k != key]
    if same:
        return " or ".join(same)
    table = key.split(".")[0].split("[")[0]
    if "." not in key:  # a table or root key
        near = difflib.get_close_matches(table, list(MissionFile.model_fields), n=1, cutoff=0.75)
        return near[0] if near else None
    leaves = {k.split(".")[-1]: k for k in known if k.split(".")[0] == table}
    near = difflib.get_close_matches(leaf, list(leaves), n=1, cutoff=0.75)
    return leaves[near[0]] if near else None


def _check_overlap(path: Path, m: Mission) -> None:
    """Refuse a ``[world]`` texture that does not overlap the scene at all (placed by its georeference
    or its size): the robot would see none of the model."""
    if m.world_scene is None:
        return
    (a0, b0, a1, b1), (c0, d0, c1, d1) = m.scene.bounds, m.world_scene.bounds
    if min(a1, c1) <= max(a0, c0) or min(b1, d1) <= max(b0, d0):
        raise MissionError(path, "world.texture", f"does not overlap the scene: it covers x "
                           f"{c0:.6g}..{c1:.6g}, y {d0:.6g}..{d1:.6g} m in the mission's frame, the scene x "
                           f"{a0:.6g}..{a1:.6g}, "
                           f"y {b0:.6g}..{b1:.6g} m (another place, or another CRS than its file says?)")


def mission_view(m: Mission) -> View:
    """The view a mission's thresholds are derived from: the lowest goal's height above the scene
    plane (a task's desired pose; else the start), the camera's focal length and the servo gain."""
    poses = m.goals or [p for p in (m.desired, m.start, m.initial) if p is not None]
    depth = min(float(p[2, 3]) for p in poses) if poses else 1.0
    c = m.camera
    gain = m.raw.servo.gain
    return View(depth, 0.5 * (c.fx + c.fy), c.width, c.height, gain)


# The thesis' method keys and run-time constants reported with the thresholds: (table, key, unit)
REPORTED = (("servo", "feature", None), ("servo", "levels", None), ("servo", "bootstrap", None),
            ("servo", "final_registration", None), ("servo", "law", None), ("servo", "gain", "1/s"),
            ("servo", "eps_t", "iterations"), ("planning", "domain_ratio", None),
            ("planning", "max_extent_steps", "steps of delta"))


def apply_profile(m: Mission) -> None:
    """Fill the keys the mission does not name from its profile (:mod:`servonav.profiles`): the field
    profile's method and thresholds derived from the view, or the thesis' constants; convert the
    thresholds given with a unit; warn of a named one the camera does not resolve; build
    ``m.settings`` and ``m.effective``."""
    raw, profile = m.raw, m.raw.profile
    named = {("servo", k) for k in raw.servo.model_fields_set} | {
        ("planning", k) for k in raw.planning.model_fields_set}
    up: dict[str, dict[str, Any]] = {"servo": {}, "planning": {}}
    if profile == "field":
        for (t, k), v in FIELD_METHOD.items():
            if (t, k) not in named:
                up[t][k] = v
    view = m.view = mission_view(m)
    thesis = {"servo": _SERVO, "planning": _PLAN}  # the schema's defaults: the thesis' constants
    eff: dict[str, dict] = {}
    for (t, k), th in FIELD_THRESHOLDS.items():
        given = getattr(getattr(raw, t), k)
        if given is not None:
            value, source = view.to_si(*parse_quantity(given, th.kind), th.kind), "mission"
            floor = RESOLVED.get(k)
            if floor is not None and view.in_px(value, th.kind) < floor:
                warnings.warn(MissionWarning(
                    f"{m.path}: {t}.{k}: {value:.3g} {th.si} is {px_text(view, value, th.kind)} at "
                    f"{view.depth_m:.4g} m ({view.ground_px:.3g} m per ground pixel), below the {floor:g} "
                    f"px the camera resolves there (the field profile derives {th.field:g} px)"),
                    stacklevel=3)
        elif profile == "field":
            value, source = view.to_si(th.field, "px", th.kind), "derived"
        elif k == "goal_tolerance":
            value, source = 10.0 * up["servo"]["eps_d"], "profile"  # (eps_d comes first)
        else:
            value, source = float(getattr(thesis[t], k)), "profile"
        up[t][k] = value
        eff[f"{t}.{k}"] = {"value": value, "unit": th.si, "source": source,
                           "view_units": round(view.in_px(value, th.kind), 6), "meaning": th.meaning}
    if raw.planning.max_extent_steps is None:
        steps = thesis["planning"].max_extent_steps
        if profile == "field":  # probes reach at least EXTENT_VIEW of the view's smaller side
            steps = max(steps, math.ceil(EXTENT_VIEW * min(view.width, view.height)
                                         / view.in_px(up["planning"]["delta"], "length")))
        up["planning"]["max_extent_steps"] = steps
    servo = raw.servo.model_copy(update=up["servo"])
    planning = raw.planning.model_copy(update=up["planning"])
    m.raw = raw.model_copy(update={"servo": servo, "planning": planning})
    m.settings = servo.to_settings()
    for t, k, unit in REPORTED:
        value = getattr(getattr(m.raw, t), k)
        source = "mission" if (t, k) in named else ("derived" if k == "max_extent_steps" and
                                                    profile == "field" else "profile")
        eff[f"{t}.{k}"] = {"value": value, "unit": unit, "source": source}
    m.effective = eff
    m.named = frozenset(f"{t}.{k}" for t, k in named)


#: What a pose may differ from the robot's first one by in a DoF the servo does not control.
UNCONTROLLED_ROTATION = np.deg2rad(0.5)  # [rad]
UNCONTROLLED_TRANSLATION = 0.01  # [fraction of the camera's height]


def check_uncontrolled(m: Mission) -> None:
    """Warn (:class:`MissionWarning`) of a goal (or the desired pose) that differs from where the robot
    starts in a DoF ``servo.dof`` leaves out: no task changes it, so it stays. A tilt the servo does
    not control shifts the view by about height x tan(tilt), which the servo then "corrects" by a
    translation: a 4.4° tilt at 600 m completes the mission 46 m from the goal."""
    first = m.initial if m.initial is not None else (m.start if m.start is not None else
                                                     (m.goals[0] if m.goals else None))
    if first is None:
        return
    others = [(f"goals[{i}]", g) for i, g in enumerate(m.goals)]
    others += [("desired", m.desired)] if m.desired is not None else []
    free = [i for i in range(6) if i not in m.settings.dof]
    height = max(float(first[2, 3]), 1e-12)
    for key, goal in others:
        d = matrix_to_pose(inverse(first) @ goal)  # in the start's camera frame: (t, θu)
        off = [i for i in free if abs(d[i]) > (UNCONTROLLED_ROTATION if i >= 3 else
                                               UNCONTROLLED_TRANSLATION * height)]
        if not off:
            continue
        what = ", ".join(f"{DOF_NAMES[i]} by {np.rad2deg(d[i]):.2g}°" if i >= 3 else
                         f"{DOF_NAMES[i]} by {d[i]:.3g} m" for i in off)
        tilt = float(np.linalg.norm([d[i] for i in (3, 4) if i in off]))
        shift = (f"; the tilt alone shifts the view about {height * np.tan(tilt):.3g} m, which the servo "
                 "takes up by translating" if tilt else "")
        warnings.warn(MissionWarning(
            f"{m.path}: {key}: differs from the robot's start in {what}, which servo.dof "
            f"({', '.join(DOF_NAMES[i] for i in m.settings.dof)}) does not control: no task corrects "
            f"it{shift}"), stacklevel=3)


BYTES_PER_PIXEL = 256  # peak working set of one positioning task per image pixel (measured, any DoF)


def check_memory(m: Mission, processes: int | None = None) -> None:
    """Refuse a camera whose positioning tasks would not fit in the memory available, before any
    allocation: :data:`BYTES_PER_PIXEL` per pixel in each of ``processes`` (default: the planner and
    its workers)."""
    from .planning.parallel import usable_cpus
    from .resources import available_bytes, human_bytes

    if processes is None:
        w = m.raw.planning.workers
        processes = 1 + (min(w, usable_cpus()) if w else usable_cpus())
    c = m.camera
    per = BYTES_PER_PIXEL * c.width * c.height
    have = available_bytes()
    if have is not None and per * processes > have:
        raise MissionError(m.path, "camera", f"a {c.width} x {c.height} image needs about "
                           f"{human_bytes(per)} per process, {human_bytes(per * processes)} for "
                           f"{processes} processes; {human_bytes(have)} available (reduce camera.width "
                           "and camera.height, or planning.workers)")


def _domain_centres(pairs: list[tuple[np.ndarray, np.ndarray]], share_m: float) -> int:
    """Goal-pair centres at least ``share_m`` apart (closer ones share one domain evaluation)."""
    seen: list[np.ndarray] = []
    for a, b in pairs:
        c = 0.5 * (a[:3, 3] + b[:3, 3])
        if not any(np.linalg.norm(c - x) <= share_m for x in seen):
            seen.append(c)
    return len(seen)


def check_work(m: Mission, teach: bool = False) -> None:
    """Refuse, before any work, a mission whose worst case exceeds ``planning.max_tasks`` positioning
    tasks (convergence domains: centres x directions x ``max_extent_steps``; with ``teach``, PT&R's
    candidate images) or, for a given d_min, ``planning.max_nodes`` lattice nodes per goal pair."""
    from .planning.tessellate import lattice_nodes

    p, goals = m.raw.planning, m.goals
    pairs = [(a, b) for a, b in zip(goals, goals[1:], strict=False)
             if np.linalg.norm(a[:3, 3] - b[:3, 3]) > 0]
    if isinstance(p.domain, str):
        from .planning.routes import network_routes

        # a route network: every route's pairs, sharing as the planner does
        routes = network_routes(m.raw.routes, m.raw.depot, len(goals))
        legs = ([(goals[i], goals[j]) for r in routes for i, j in zip(r.goals, r.goals[1:], strict=False)]
                if routes else list(zip(goals, goals[1:], strict=False)))
        centres = _domain_centres(legs, max(p.domain_reuse_m, p.delta))
        dirs = 3 ** p.graph_dim - 1
        tasks = centres * dirs * p.max_extent_steps * (3 if p.domain == "estimated" else 1)
        if tasks > p.max_tasks:
            raise MissionError(m.path, "planning.max_extent_steps", f"the convergence domains may take "
                               f"{tasks} positioning tasks ({centres} goal-pair centres x {dirs} "
                               f"directions x {p.max_extent_steps} steps), more than planning.max_tasks = "
                               f"{p.max_tasks}; lower planning.max_extent_steps or raise planning.max_tasks")
    else:
        for i, (a, b) in enumerate(pairs):
            nodes = lattice_nodes(a, b, float(p.domain), p.graph_dim, p.margin)
            if nodes > p.max_nodes:
                raise MissionError(m.path, "planning.domain", f"d_min = {p.domain:g} m gives a lattice of "
                                   f"{nodes:.3g} nodes for goal pair {i}, more than planning.max_nodes = "
                                   f"{p.max_nodes}; raise the d_min, lower planning.margin or raise "
                                   "planning.max_nodes")
    if not teach:
        return
    from .ptr import teach_parameters

    step = teach_parameters(m.camera, m.goals, m.raw.ptr.step)[0]
    candidates = sum(float(np.linalg.norm(a[:3, 3] - b[:3, 3])) / step for a, b in pairs)
    if candidates > p.max_tasks:
        raise MissionError(m.path, "ptr.step", f"teaching would render {candidates:.3g} candidate images "
                           f"(one every {step:g} m), more than planning.max_tasks = {p.max_tasks}; "
                           "raise ptr.step or planning.max_tasks")


def _goal(path: Path, table: str, goal: GoalTable, m: Mission, strict: bool = True) -> np.ndarray:
    """A goal table of any form -> wMc in the local frame, validated as :func:`_pose`."""
    try:
        pose, key = goal_pose(goal, m.frame)
    except ValueError as exc:
        form = "x" if goal.x is not None else "easting" if goal.easting is not None else "lat"
        raise MissionError(path, f"{table}.{form}", str(exc)) from None
    return _pose(path, f"{table}.{key}", pose, m.scene, m.camera, strict, m.frame)


def _check_routes(path: Path, raw: MissionFile, n_goals: int) -> None:
    """Route indices inside ``[[goals]]``, no goal twice in a row, unique names."""
    names = set()
    for i, r in enumerate(raw.routes):
        for j, g in enumerate(r.goals):
            if g >= n_goals:
                raise MissionError(path, f"routes[{i}].goals[{j}]", f"goal {g} does not exist "
                                   f"({n_goals} [[goals]], numbered from 0)")
            if j and g == r.goals[j - 1]:
                raise MissionError(path, f"routes[{i}].goals[{j}]", "same goal twice in a row")
        name = r.name or f"route{i:03d}"
        if name.lower() in names:  # (a case-insensitive file system would merge them)
            raise MissionError(path, f"routes[{i}].name", f"route {name!r} is listed twice (names are "
                               "folders under OUT/routes/, compared without case)")
        names.add(name.lower())
    if raw.depot is not None and raw.depot.goal >= n_goals:
        raise MissionError(path, "depot.goal", f"goal {raw.depot.goal} does not exist ({n_goals} [[goals]])")


def _pose(path, key, pose, scene: PlanarScene, camera: Camera, strict: bool = True,
          frame: Frame | None = None) -> np.ndarray:
    """Pose vector -> wMc, refusing a view that falls outside the scene (``strict``)."""
    from .render import view_outside

    wMc = pose_to_matrix(np.array(pose, dtype=float))
    if wMc[2, 3] <= 0:
        raise MissionError(path, key, f"camera is not above the scene plane (Z = {pose[2]})")
    outside, p = view_outside(scene, camera, wMc) if strict else (False, None)
    if outside:
        where = "above the horizon" if p is None else f"at ({p[0]:.3g}, {p[1]:.3g}) m"
        w, h = scene.size_m
        on_map = ""
        if frame is not None and frame.mapped:
            x0, y0, x1, y1 = scene.bounds
            (e0, n0), (e1, n1) = frame.to_map(np.array([[x0, y0], [x1, y1]]))
            on_map = f"; the raster covers easting {e0:.1f}..{e1:.1f}, northing {n0:.1f}..{n1:.1f}"
        raise MissionError(
            path, key,
            f"view falls outside the scene (image corner {where}; scene is "
            f"{w:.4g} x {h:.4g} m centred on the origin{on_map})",
        )
    return wMc


def finite_or_none(v: float | None) -> float | None:
    return None if v is None or not math.isfinite(v) else float(v)
