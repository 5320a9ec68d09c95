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
from .errors import SUBKEY, InputError, MissionError, MissionWarning, validation_error
from .features import FeatureSpec, finest_level
from .geo import Frame, RasterError, goal_pose, place_in_frame, read_raster, scene_frame
from .geometry import inverse, matrix_to_pose, pose_to_matrix
from .plan_params import PlanParams
from .profiles import (
    DEFAULT,
    EXTENT_VIEW,
    FIELD_METHOD,
    FIELD_RATE,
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
    texture: str = Field(
        description="image file of the model the plan renders, relative to the mission file: PNG, JPEG or "
        "TIFF with size_m or gsd_m (the picture centred on the origin), or a GeoTIFF without them (its CRS, "
        "transform and no-data are read; the local frame's origin is the raster's centre, X east, Y north)")
    size_m: tuple[Positive, Positive] | None = Field(
        None, description="the texture's extent on the ground, width × height (or gsd_m)",
        json_schema_extra={"unit": "m"})
    gsd_m: Positive | None = Field(
        None, description="ground sampling distance: the ground size of one texture pixel (or size_m)",
        json_schema_extra={"unit": "m"})
    textureless: list[Rect] = Field(
        [], description="rectangles [x0, y0, x1, y1] of the local frame made uniform: no texture there",
        json_schema_extra={"unit": "m"})
    window_cache_mb: Annotated[float, Field(gt=0, allow_inf_nan=False), NotBool] = Field(
        256.0, description="the bound of the cache of decoded raster windows: a georeferenced texture "
        "(scene and world) is read only over the route's corridor, and a window read once is kept for "
        "the next reader (the world, another mission in the process) while the cache holds at most this "
        "much", json_schema_extra={"unit": "MB"})

    _rects = field_validator("textureless")(_check_rects)

    @model_validator(mode="after")
    def _one_size(self):
        if self.size_m is not None and self.gsd_m is not None:
            raise ValueError("give size_m or gsd_m, not both")
        return self


class OccluderTable(_Strict):
    """A moving uniform patch (a 'pedestrian') crossing the view, in world metres."""

    size_m: tuple[Positive, Positive] = Field(
        (0.5, 0.5), description="the patch's size on the ground, width × height",
        json_schema_extra={"unit": "m"})
    start: tuple[Finite, Finite] = Field(
        (0.0, 0.0), description="the patch's centre [x, y] when the run starts",
        json_schema_extra={"unit": "m"})
    velocity: tuple[Finite, Finite] = Field(
        (0.0, 0.0), description="its velocity on the ground", json_schema_extra={"unit": "m/s"})
    value: Annotated[float, Field(ge=0, le=255), NotBool] = Field(
        0.0, description="its uniform grey level", json_schema_extra={"unit": "grey levels"})


Intensity = Annotated[float, Field(ge=0, le=2, allow_inf_nan=False), NotBool]


class LightingTable(_Strict):
    """``[world] lighting`` of the MuJoCo worlds (meanings in
    :class:`servonav.worlds.mujoco_common.Lighting`; intensities are fractions of full white)."""

    ambient: Intensity = Field(0.3, description="ambient light, a fraction of full white")
    diffuse: Intensity = Field(0.7, description="diffuse light: a pixel's grey level is texture × (ambient "
                               "+ diffuse × max(0, n·l)) + the specular term, clipped")
    specular: Intensity = Field(0.0, description="specular light")
    direction: tuple[Finite, Finite, Finite] = Field(
        (0.0, 0.0, -1.0), description="the light's direction [x, y, z] in the world frame, towards the "
        "ground (z < 0); normalised")
    headlight: Intensity = Field(0.0, description="MuJoCo's camera-attached light")
    shadows: bool = Field(False, description="the light casts shadows")

    @field_validator("direction")
    @classmethod
    def _down(cls, d):
        if not d[2] < 0:
            raise ValueError(f"expected [x, y, z] with z < 0 (light towards the ground), got {list(d)}")
        return d


ROBOTS = ("kinematic", "quadrotor", "mujoco-arm", "mujoco-drone")


class WorldTable(_Strict):
    texture: str | None = Field(
        None, description="the world's image, relative to the mission file: another date or sensor of the "
        "place (absent: the scene's texture, with the changes below); a GeoTIFF is placed by its own "
        "georeference (another extent, pixel size or CRS)")
    size_m: tuple[Positive, Positive] | None = Field(
        None, description="the world texture's extent, width × height (absent: the scene's for a plain "
        "picture), centred on the scene", json_schema_extra={"unit": "m"})
    gsd_m: Positive | None = Field(
        None, description="the world texture's ground sampling distance (or size_m)",
        json_schema_extra={"unit": "m"})
    gain: Positive = Field(1.0, description="photometric change: I' = 255 ((gain I + offset) / 255)^gamma, "
                           "clipped to [0, 255]")
    offset: Finite = Field(0.0, description="the offset of that change",
                           json_schema_extra={"unit": "grey levels"})
    gamma: Positive = Field(1.0, description="the gamma of that change")
    noise_std: NonNegative = Field(0.0, description="σ of the additive Gaussian sensor noise",
                                   json_schema_extra={"unit": "grey levels"})
    blur_sigma: NonNegative = Field(0.0, description="σ of the optical (Gaussian) blur",
                                    json_schema_extra={"unit": "px"})
    textureless: list[Rect] = Field(
        [], description="rectangles [x0, y0, x1, y1] of the local frame made uniform in the world",
        json_schema_extra={"unit": "m"})
    robot: str = Field(
        "kinematic", description='the robot that carries the camera: "kinematic" (executes each command '
        'exactly), "quadrotor" (the thesis\' Bebop 2 model: 4 DoF, attitude-driven, late images, drift), '
        '"mujoco-arm" or "mujoco-drone" (MuJoCo, pip install servonav[mujoco])',
        json_schema_extra={"enum": list(ROBOTS)})
    seed: Annotated[int, Field(strict=True, ge=0, le=SEED_MAX)] = Field(
        0, description="seed of the world's noise, dropped frames, latency, drift and gusts")
    drop_rate: Annotated[float, Field(ge=0, lt=1), NotBool] = Field(
        0.0, description="probability that a frame is dropped")
    occluders: list[OccluderTable] = Field([], description="moving uniform patches crossing the view")
    reach_m: Positive | None = Field(None, description="kinematic arm workspace: radius around base",
                                     json_schema_extra={"unit": "m"})
    base: tuple[Finite, Finite, Finite] | None = Field(
        None, description="the arm's base [x, y, z] in the world frame (mujoco-arm, absent: placed to reach "
        "every goal)", json_schema_extra={"unit": "m"})
    tilt_limit_rad: Positive | None = Field(
        None, description="kinematic arm wrist range: max optical-axis tilt from nadir",
        json_schema_extra={"unit": "rad"})
    imu_std_deg: NonNegative | None = Field(
        None, description="the robot has an IMU reading gravity to this σ per axis: the attitude hold then "
        "levels by it rather than by the navigation's odometry from the start; with an altimeter too, each "
        "6-DoF task starts levelled and at its target's height and servoes x, y and yaw only",
        json_schema_extra={"unit": "deg"})
    altimeter_std_m: NonNegative | None = Field(
        None, description="the robot has an altimeter reading the camera's height over the model's datum to "
        "this σ: the altitude hold then brings each task to its target's height and servoes it without vz "
        "(in navigate, fly and a lone servonav servo task: servo.json levelled, held_height, dof)",
        json_schema_extra={"unit": "m"})
    latency_s: NonNegative | None = Field(
        None, description="image latency: each frame shows the pose of this long before (absent: none; the "
        "quadrotor: the thesis' 183.9 ms)", json_schema_extra={"unit": "s"})
    latency_std_s: NonNegative | None = Field(
        None, description="σ of the latency (absent: 0; the quadrotor with its default latency: the "
        "thesis' 11.3 ms)", json_schema_extra={"unit": "s"})
    wind_std: NonNegative | None = Field(
        None, description="σ of the gusts (a fast Ornstein-Uhlenbeck velocity, 1 s correlation; the hover "
        "drift is a tenth of it)", json_schema_extra={"unit": "m/s"})
    lighting: LightingTable = Field(LightingTable(), description="the MuJoCo worlds' light")
    joint_limits: dict[str, tuple[Finite, Finite]] = Field(
        {}, description="tightened joint ranges: joint name = [lower, upper]",
        json_schema_extra={"unit": "rad"})
    gimbal: bool = Field(True, description="the camera is on a roll/pitch-stabilized gimbal (false: fixed to "
                         "the body)")
    derotate: bool = Field(False, description="with gimbal = false: warp each frame to the level attitude "
                           "(by the IMU)")

    _rects = field_validator("textureless")(_check_rects)

    @field_validator("robot")
    @classmethod
    def _robot(cls, v: str) -> str:
        if v not in ROBOTS:
            raise ValueError(f"unknown robot {v!r}; expected one of {', '.join(ROBOTS)}")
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
    width: Annotated[int, Field(strict=True, gt=0, le=8192)] = Field(
        description="image width", json_schema_extra={"unit": "px"})
    height: Annotated[int, Field(strict=True, gt=0, le=8192)] = Field(
        description="image height", json_schema_extra={"unit": "px"})
    fx: Positive | None = Field(None, description="horizontal focal length (or focal_mm and pixel_um)",
                                json_schema_extra={"unit": "px"})
    fy: Positive | None = Field(None, description="vertical focal length (absent: fx)",
                                json_schema_extra={"unit": "px"})
    cx: Finite | None = Field(None, description="principal point's column (absent: the image centre, "
                              "(width - 1) / 2)", json_schema_extra={"unit": "px"})
    cy: Finite | None = Field(None, description="principal point's row (absent: (height - 1) / 2)",
                              json_schema_extra={"unit": "px"})
    focal_mm: Positive | None = Field(None, description="lens focal length, instead of fx and fy: fx = fy = "
                                      "focal_mm / pixel_um", json_schema_extra={"unit": "mm"})
    pixel_um: Positive | None = Field(None, description="pixel pitch (square pixels), with focal_mm",
                                      json_schema_extra={"unit": "µm"})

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
    (units and meanings there; its defaults are these). A threshold (``eps_d``, ``eps_o``, ``eps_v``,
    ``goal_tolerance``) is a number in the SI unit or a string with a unit ("0.2 px", "5 cm"); None: the
    profile's (:mod:`servonav.profiles`: the thesis' constant, or derived from the view)."""

    feature: Literal["luminance", "zn", "gzn", "mind", "cfog"] = Field(
        _SERVO.feature.kind, description='the photometric feature: "luminance" (grey levels), "zn" '
        '(zero-mean, unit-std luminance: the thesis), "gzn" (ZN of a Gaussian-smoothed image: PT&R), '
        '"mind" (modality independent neighbourhood descriptor: 8 channels per pixel, the shape of the '
        'local structure, invariant to local contrast changes and inversions; for a model from another '
        'date or sensor), "cfog" (channel features of orientated gradients: 9 channels, where the edges '
        'run; a narrower basin than MIND\'s, the final registration\'s descriptor)')
    sigma: Annotated[float, Field(gt=0, le=8192, allow_inf_nan=False), NotBool] = Field(
        _SERVO.feature.sigma, description="the feature's Gaussian σ: GZN smoothing, MIND patch, CFOG "
        "smoothing (luminance and ZN do not read it); at most the image's larger side",
        json_schema_extra={"unit": "px"})
    law: Literal["gauss-newton", "levenberg-marquardt", "gradient"] = Field(
        _SERVO.law, description='the control law: "gauss-newton" (u = -λ L⁺ e), "levenberg-marquardt" '
        '(damped by mu), "gradient"')
    gain: Positive = Field(_SERVO.gain, description="λ of the control law", json_schema_extra={"unit": "1/s"})
    mu: NonNegative = Field(_SERVO.mu, description="Levenberg–Marquardt damping, relative to diag(LᵀL)")
    mu_switch: Count | None = Field(
        _SERVO.mu_switch, description="Levenberg–Marquardt: mu_final after this many iterations (ViSP's "
        "schedule; absent: mu throughout)", json_schema_extra={"unit": "iterations"})
    mu_final: NonNegative = Field(_SERVO.mu_final, description="the damping after mu_switch iterations")
    dof: Int | list[str] = Field(
        len(_SERVO.dof), description="the controlled DoF of the camera-frame twist: a count (1 = vx, 2 = "
        "vx vy, 3 = vx vy vz, 4 = vx vy vz wz, 6 = all) or a list of names among vx, vy, vz, wx, wy, wz")
    eps_d: Length | None = Field(
        None, description="evaluation criterion ε_d: the final position error (Euclidean, world frame) "
        "under which a task converged", json_schema_extra={"unit": "m"})
    eps_o: Angle | None = Field(
        None, description="evaluation criterion ε_o: each final rotation error |θu_i| under which a task "
        "converged", json_schema_extra={"unit": "rad"})
    eps_t: Annotated[int, Field(strict=True, gt=0)] = Field(
        _SERVO.eps_t, description="ε_t: the iteration bound of one positioning task",
        json_schema_extra={"unit": "iterations"})
    eps_v: Speed | None = Field(
        None, description="navigability criterion ε_v (Eq. 4.5) on ‖u‖, the unweighted norm of the twist "
        "(v [m/s], ω [rad/s]): a task stops below it, and a navigation switches to the next memory image "
        '(switching = "velocity")', json_schema_extra={"unit": "m/s"})
    goal_tolerance: Length | None = Field(
        None, description="a navigation reached its goal when it completed the memory and its final true "
        "position is within this distance of the last goal", json_schema_extra={"unit": "m"})
    dt: Positive = Field(_SERVO.dt, description="the time the robot integrates each command for: seconds "
                         "per servo iteration", json_schema_extra={"unit": "s"})
    depth: Literal["plane", "constant"] = Field(
        _SERVO.depth, description='the interaction matrix\'s depth: "plane" (the exact per-pixel depth of '
        'the plane at the desired pose) or "constant" (constant_z)')
    constant_z: Positive | None = Field(
        _SERVO.constant_z, description='depth = "constant": that depth (absent: the camera\'s height at the '
        'desired pose, or 1 m)', json_schema_extra={"unit": "m"})
    switching: Literal["velocity", "error", "cost", "blend"] = Field(
        "velocity", description='memory access in navigation: "velocity" (the thesis: ‖u‖ < ε_v), "error" '
        '(PT&R: cost < ptr.eps_e), "cost" or "blend" (a look-ahead switch, without stopping); the command '
        "line's --switching overrides it")
    robust: Literal["none", "huber", "tukey"] = Field(
        _SERVO.robust, description='M-estimator on the photometric error in the control law: "none", '
        '"huber" or "tukey" (IRLS, one reweighting per iteration)')
    robust_c: Positive | None = Field(
        _SERVO.robust_c, description="the M-estimator's tuning constant (absent: 1.345 Huber, 4.685 Tukey)",
        json_schema_extra={"unit": "MAD units"})
    levels: Annotated[int, Field(strict=True, ge=1, le=8)] = Field(
        _SERVO.levels, description="coarse to fine: Gaussian-pyramid levels of the feature in the one servo "
        "loop (1 = the plain feature); a level hands over to the finer one when its command fell to a "
        "tenth of its largest, its cost stopped falling for 3 images or it ran ε_t / levels iterations; "
        "the coarse levels servo the task's DoF less roll and pitch, the finest level every DoF")
    max_width: Annotated[int, Field(strict=True, ge=16)] | None = Field(
        _SERVO.max_width, description="beyond the thesis: the servo's finest level; an image wider than "
        "this is servoed on the first Gaussian-pyramid level at most this wide (its final registration "
        "too, its bootstrap at most 160 px wide), the frame rate a companion computer keeps at any "
        "camera size (absent: the image itself)", json_schema_extra={"unit": "px"})
    bootstrap: bool = Field(
        _SERVO.bootstrap, description="one gated global registration when a task starts (the shift that "
        "maximises the correlation of the servo's own feature; with vz and wz also yaw and scale), applied "
        "as one twist only if its peak-to-sidelobe ratio reaches bootstrap_psr, the displacement is within "
        "the memory spacing and the registered images match better; in navigation it also gives a lost "
        "alarm one recovery per element")
    bootstrap_psr: Positive = Field(
        _SERVO.bootstrap_psr, description="the bootstrap's least peak-to-sidelobe ratio (4: the 95th "
        "percentile of the ratio between unrelated views)")
    final_registration: Literal["none", "zn", "gzn", "mind", "cfog"] = Field(
        _SERVO.final_registration, description='beyond the thesis: when a task ends on ‖u‖ < ε_v, one '
        'registration of the last image against the desired one by this feature ("none": off), applied as '
        "one translation when its shift is at most final_registration_px (servonav servo judges its task "
        "on the true pose, so it does nothing there)")
    final_registration_px: Positive = Field(
        _SERVO.final_registration_px, description="the final registration's largest shift applied",
        json_schema_extra={"unit": "px"})
    final_registration_restart: bool = Field(
        _SERVO.final_registration_restart, description="beyond the thesis: a final registration beyond "
        "final_registration_px but within the bootstrap's bound moves the robot by it and the task servoes "
        "again, once (on trial; logged in restarts)")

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

    graph_dim: Annotated[int, Field(strict=True, ge=1, le=3)] = Field(
        _PLAN.graph_dim, description="the lattice's dimension: 1 (the segment), 2 (the kinggraph in the "
        "plane), 3 (and altitude); the convergence domain has 3^graph_dim - 1 directions")
    domain: Literal["virtual", "hybrid", "estimated"] | Positive = Field(
        _PLAN.domain, description='how d_min is found: the "virtual" or "hybrid" convergence domain, '
        '"estimated" (Eq. 6.2 / 7.1: r × the virtual d_min of the mission\'s DoF, r = hybrid / virtual d_min '
        "at 2 DoF; needs a [world]), or d_min itself as a number", json_schema_extra={"unit": "m"})
    domain_ratio: Annotated[float, Field(gt=0, le=1, allow_inf_nan=False), NotBool] = Field(
        _PLAN.domain_ratio, description="beyond the thesis: d_min = domain_ratio × the evaluated d_min "
        "(virtual, hybrid or estimated): Eq. 6.2's r given instead of measured, for a world that will "
        "differ from the model more than the evaluation sees (a model from another date planned ex situ)")
    delta: Length | None = Field(None, description="δ: the step of the convergence-domain probes",
                                 json_schema_extra={"unit": "m"})
    margin: Annotated[float, Field(ge=0, le=10, allow_inf_nan=False), NotBool] = Field(
        _PLAN.margin, description="the lattice's half-width across the start→goal segment, as a fraction of "
        "its length")
    workers: Count = Field(_PLAN.workers, description="processes that judge edges and domains in parallel: "
                           "0 = all usable CPUs; more than those are capped, with a warning")
    max_reinit: Count = Field(_PLAN.max_reinit, description="re-initializations (one more node per side) "
                              "before planning gives up")
    max_extent_steps: Annotated[int, Field(strict=True, gt=0)] | None = Field(
        None, description="the bound on one domain probe", json_schema_extra={"unit": "steps of δ"})
    task_timeout_s: Positive = Field(
        _PLAN.task_timeout_s, description="the longest wait for a worker's next result: past it the workers "
        "are killed and the command says so (exit code 1) instead of hanging",
        json_schema_extra={"unit": "s"})
    max_nodes: Annotated[int, Field(strict=True, gt=0)] = Field(
        _PLAN.max_nodes, description="the largest lattice of one goal pair, checked before any work",
        json_schema_extra={"unit": "nodes"})
    max_tasks: Annotated[int, Field(strict=True, gt=0)] = Field(
        _PLAN.max_tasks, description="the worst-case positioning tasks of the convergence domains (goal-pair "
        "centres × directions × max_extent_steps; teaching: candidate images), checked before any work",
        json_schema_extra={"unit": "tasks"})
    cost: Literal["distance", "memory", "energy"] = Field(
        _PLAN.cost, description='the path cost: "distance" (Eq. 4.4), "memory" (fewest images), "energy" '
        "(climbing costs more than level flight)")
    false_convergence: bool = Field(
        _PLAN.false_convergence, description="beyond the thesis: a planning task also fails where "
        "‖u‖ < 3 ε_v far from its goal; false = the thesis' evaluation criteria (ε_d, ε_o, ε_t) alone")
    refine: Literal["local", "reinit"] = Field(
        _PLAN.refine, description='the graph update: "local" splits a rejected edge at its midpoint (at '
        'most refine_depth times) before the thesis\' re-initialization; "reinit": the thesis alone')
    refine_depth: Annotated[int, Field(ge=0, le=12)] = Field(
        _PLAN.refine_depth, description="splits of one lattice edge at most (down to 1/2^refine_depth of it)")
    edge_cache: bool = Field(
        _PLAN.edge_cache, description="servonav plan keeps judged edges and domains in OUT/edge_cache/: a "
        "killed, extended or repeated plan re-judges nothing")
    engine: Literal["local", "ray"] = Field(
        _PLAN.engine, description='where edge judgements and route plans run: "local" (a process pool) or '
        '"ray" (Ray tasks, pip install servonav[ray]); the memories are the same bytes either way')
    ray_address: str | None = Field(
        _PLAN.ray_address, description='engine = "ray": the cluster to join (absent: a local Ray)')
    early_exit: bool = Field(
        _PLAN.early_exit, description="beyond the thesis: a planning task (edge or domain probe) fails as "
        "soon as its position error exceeds 1.25 times its starting error, or (a pyramid: servo.levels > 1) "
        "once its finest level's best cost fell less than 1 % in 30 images or (with the bootstrap) its true "
        "position error did not fall 1 % below its least in 8; false = the thesis' criteria")
    domain_reuse_m: NonNegative = Field(
        _PLAN.domain_reuse_m, description="beyond the thesis: a goal pair whose centre lies within this "
        "distance of a domain already evaluated re-uses its d_min (route networks); 0 = one domain per pair",
        json_schema_extra={"unit": "m"})
    domain_search: Literal["sweep", "bisect"] = Field(
        _PLAN.domain_search, description='the planner\'s d_min search: "bisect" (all directions in '
        "lock-step, steps 1, 2, 4, … δ until one fails, then bisection) or \"sweep\" (δ, 2δ, 3δ, …: the "
        "thesis); servonav domain always sweeps every direction")

    def to_params(self) -> PlanParams:
        """The planner's parameters of this table."""
        return PlanParams(**{k: v for k, v in self.model_dump().items() if v is not None})


class RouteTable(_Strict):
    """One route of a route network: indices of ``[[goals]]`` (planning/routes.py)."""

    goals: Annotated[list[Annotated[int, Field(ge=0)]], Field(min_length=2)] = Field(
        description="the route's goals: indices of [[goals]] from 0, no goal twice in a row")
    name: Annotated[str, Field(pattern=r"^[A-Za-z0-9_-][A-Za-z0-9_.-]{0,63}$")] | None = Field(
        None, description='its folder under OUT/routes/: letters, digits, "_", "-" and ".", not starting '
        "with a dot, unique without regard to case (absent: route000, route001, …)")


class DepotTable(_Strict):
    """A depot: one route from ``goal`` to every other goal (and back with ``round_trip``)."""

    goal: Annotated[int, Field(ge=0)] = Field(0, description="the depot: an index of [[goals]]")
    round_trip: bool = Field(False, description="each route comes back to the depot")


class PoseTable(_Strict):
    pose: Pose = Field(description="[X, Y, Z, θux, θuy, θuz]: the camera's position and rotation vector θu "
                       "in the world frame", json_schema_extra={"unit": "m, rad"})


class GoalTable(_Strict):
    """A goal or start: ``pose`` in the local frame, or a nadir view over a point — ``x`` and ``y`` in
    the local frame (metres, the scene centred on the origin, any scene), or on a georeferenced map
    ``easting`` and ``northing`` (the frame's CRS) or ``lat`` and ``lon`` (WGS84 degrees) — with
    ``altitude_m`` above the plane and ``yaw_deg`` (0 = camera x axis along +x / east,
    counter-clockwise). Converted by :func:`servonav.geo.goal_pose`."""

    pose: Pose | None = Field(
        None, description="[X, Y, Z, θux, θuy, θuz]: the camera's position and rotation vector θu in the "
        "local frame ([x, y, z, π, 0, 0] looks straight down; [x, y, z, π, 0, 0.12] is a 4.4° tilt, not a "
        "yaw: use yaw_deg)", json_schema_extra={"unit": "m, rad"})
    x: Finite | None = Field(None, description="a nadir view over the point (x, y) of the local frame (the "
                             "scene centred on the origin; any scene)", json_schema_extra={"unit": "m"})
    y: Finite | None = Field(None, description="with x: the point's y", json_schema_extra={"unit": "m"})
    easting: Finite | None = Field(None, description="a nadir view over the point (easting, northing) in the "
                                   "scene raster's CRS (frame.crs; a georeferenced scene)",
                                   json_schema_extra={"unit": "m"})
    northing: Finite | None = Field(None, description="with easting: the point's northing",
                                    json_schema_extra={"unit": "m"})
    lat: Annotated[float, Field(ge=-90, le=90), NotBool] | None = Field(
        None, description="a nadir view over the WGS84 point (lat, lon) (a georeferenced scene)",
        json_schema_extra={"unit": "deg"})
    lon: Annotated[float, Field(ge=-180, le=180), NotBool] | None = Field(
        None, description="with lat: the point's longitude", json_schema_extra={"unit": "deg"})
    altitude_m: Positive | None = Field(
        None, description="with x/y, easting/northing or lat/lon (required there): the camera's height above "
        "the scene plane", json_schema_extra={"unit": "m"})
    yaw_deg: Finite | None = Field(
        None, description="with x/y, easting/northing or lat/lon: the heading, counter-clockwise from the "
        "camera's x axis along +x (grid east); absent: 0", json_schema_extra={"unit": "deg"})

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


_FEATURE2 = {"unit": "feature units²"}  # a per-pixel cost e·e / n of PT&R's feature (GZN, MIND)


class PTRTable(_Strict):
    """Photometric Teach & Repeat parameters (thesis ch. 3)."""

    step: Positive | None = Field(
        None, description="Δ: the spacing of the teaching candidates along the lines between the goals "
        "(absent: one ground pixel)", json_schema_extra={"unit": "m"})
    eps_slope: Positive | None = Field(
        None, description="selection criterion (the thesis' ε_d of 3.4.2, renamed: not the metre ε_d of "
        "[servo]; the old key eps_d still parses, deprecated): keep a candidate when dC/ds < eps_slope, C "
        "the RMS feature difference to the last kept image (absent: eps_slope_px over the ground pixel)",
        json_schema_extra={"unit": "feature units per m"})
    eps_slope_px: Positive = Field(
        0.02, description="the selection threshold per ground pixel (dimensionless), where eps_slope is "
        "absent: the same at every scale", json_schema_extra={"unit": "feature units per ground px"})
    eps_e: Positive = Field(
        0.1, description="update criterion ε_e: repeat moves to the next memory image when the per-pixel "
        "cost of PT&R's feature falls under it", json_schema_extra=_FEATURE2)
    floor_patience: Annotated[int, Field(ge=0)] = Field(
        10, description="update also once the element's cost stopped falling for this many images (a floor "
        "at most 3 × the lowest met; the lost check then applies); 0 = ε_e only, the thesis",
        json_schema_extra={"unit": "images"})
    settle: Annotated[int, Field(strict=True, ge=0)] = Field(
        20, description="null twists after each memory update (thesis 3.5: 20)",
        json_schema_extra={"unit": "iterations"})

    @model_validator(mode="before")
    @classmethod
    def _old_name(cls, data):
        """``eps_d``, the old name of ``eps_slope``, still parses (deprecated: it read as the metre
        ε_d of ``[servo]``); ``eps_min`` and ``eps_max``, which no mission path read, are refused
        with where they went."""
        gone = [k for k in ("eps_min", "eps_max") if isinstance(data, dict) and k in data]
        if gone:
            raise ValueError(f"{' and '.join(gone)}: removed, no mission read {'them' if gone[1:] else 'it'} "
                             "(repeat moves on by "
                             "eps_e and floor_patience); the servo/hover switch of the thesis' positioning "
                             "experiments (3.6.1) is an argument of servonav.ptr.hover_servo")
        if isinstance(data, dict) and "eps_d" in data:
            data = dict(data)
            if "eps_slope" in data:
                raise ValueError("give eps_slope (eps_d is its deprecated old name), not both")
            data["eps_slope"] = data.pop("eps_d")
        return data


class MemoryTable(_Strict):
    """What a memory keeps when it learns (``navigate --learn``, ``repeat --learn``:
    :mod:`servonav.experiences`)."""

    experiences: Annotated[int, Field(strict=True, ge=1, le=64)] = Field(
        3, description="at most this many experiences per element (views a run saw where the element's task "
        "was accepted); the oldest is dropped first", json_schema_extra={"unit": "images"})


class MissionFile(_Strict):
    profile: Literal[PROFILES] = Field(
        DEFAULT, description='what the keys the file does not name get (servonav.profiles): "field" (the '
        'method for a real map from another date, thresholds derived from the view) or "thesis" (the '
        "thesis' law, constants and criteria exactly)")
    scene: SceneTable = Field(description="the model: the texture the plan renders")
    world: WorldTable | None = Field(
        None, description="the world the robot navigates in: another image of the place, its photometric "
        "changes, the robot and its sensors (absent: the ideal model)")
    camera: CameraTable = Field(description="the camera's image size and intrinsics")
    servo: ServoTable = Field(ServoTable(), description="the positioning tasks: feature, control law, "
                              "criteria (servonav.servo.ServoSettings)")
    planning: PlanningTable = Field(PlanningTable(), description="the SNA path-planning stage "
                                    "(servonav.planning.PlanParams)")
    ptr: PTRTable = Field(PTRTable(), description="Photometric Teach & Repeat: servonav teach and repeat "
                          "(thesis ch. 3)")
    memory: MemoryTable = Field(MemoryTable(), description="a memory that learns from every flight "
                                "(--learn)")
    goals: list[GoalTable] = Field(
        [], description="the mission's goals in order (a mission needs at least two): each one pose, x/y, "
        "easting/northing or lat/lon")
    routes: list[RouteTable] = Field(
        [], description="a route network planned as one job: OUT/routes/NAME/memory per route and the index "
        "OUT/routes.json; navigate --memory OUT/routes/NAME/memory drives that route")
    depot: DepotTable | None = Field(
        None, description="a depot: one route from the depot goal to every other goal (and back)")
    start: GoalTable | None = Field(
        None, description="where the robot starts in the world (absent: the first goal); its view may leave "
        "the scene")
    initial: PoseTable | None = Field(
        None, description="a positioning task's start (the task file of servonav servo)")
    desired: PoseTable | None = Field(
        None, description="a positioning task's desired pose: the target image is taken there")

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
    "ptr.eps_e", "ptr.settle",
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
        if finest_level(c.width, self.raw.servo.max_width) == 0:  # no cap on this camera: as before it
            del parts["servo.max_width"]
        return parts

    def digest(self) -> str:
        """SHA-256 of what shapes a memory (:meth:`digest_parts`)."""
        return hashlib.sha256(json.dumps(self.digest_parts(), sort_keys=True).encode()).hexdigest()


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


def _route_window(raw: MissionFile, tex_path: Path, frame: Frame | None):
    """The window of a georeferenced texture the route of the validated mission ``raw`` needs
    (:mod:`servonav.corridor`): ``(raster, frame, centre)``, or None to read it whole (a PNG, no route,
    a corridor covering it)."""
    from .corridor import route_raster
    from .geo import WINDOWS, raster_info

    info = raster_info(tex_path)
    if info is None or info.transform is None:
        return None
    WINDOWS.resize(int(raw.scene.window_cache_mb * 2**20))
    return route_raster(tex_path, info, raw, frame)


def _georeferenced(path: Path, raw: MissionFile, table: str, frame: Frame | None):
    """The ``[scene]`` (``frame`` None) or ``[world]`` texture of ``raw`` placed by its georeference,
    with the mission's frame; None when the file has no georeference."""
    from .corridor import OutsideRaster

    tex, rects = getattr(raw, table).texture, getattr(raw, table).textureless
    tex_path = regular_file(path.parent / tex, f"{table}.texture", report=path)
    try:
        tex_path = tex_path.resolve()
        if (windowed := _route_window(raw, tex_path, frame)) is not None:
            raster, frame, center = windowed
            return PlanarScene.from_raster(raster, rects, center, tex_path.stem), frame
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
        why = str(exc)
        if frame is not None and isinstance(exc, OutsideRaster):  # the world, off the route
            why = f"does not overlap the scene where the route runs: {why} (another place, or another CRS?)"
        raise MissionError(path, f"{table}.texture", why) from None


def load_mission(path: str | Path, need: str = "mission") -> Mission:
    """Read and validate a mission (``need="mission"``: goals required; ``"teach"``: a mission that
    PT&R will teach, whose candidate images are estimated too) or a task (``need="task"``)."""
    path = Path(path)
    raw = _mission_file(path, read_toml(path))
    sc, w = raw.scene, raw.world
    placed = None if (sc.size_m or sc.gsd_m) else _georeferenced(path, raw, "scene", None)
    if placed is None:
        scene, frame = _scene(path, "scene", sc.texture, sc.size_m, sc.gsd_m, sc.textureless), Frame()
    else:
        scene, frame = placed
    m = Mission(path, raw, scene, _camera(raw.camera), None, frame=frame)
    if w is not None and w.texture and not (w.size_m or w.gsd_m) and frame.mapped:
        m.world_scene = _georeferenced_world(path, _georeferenced(path, raw, "world", frame))
    elif w is not None:
        m.world_scene = _world_scene(path, w, sc.texture, scene.size_m)
    _check_overlap(path, m)
    _place_poses(path, raw, m)
    _check_complete(path, raw, m, need)
    apply_profile(m)
    check_uncontrolled(m)
    check_memory(m, processes=1 if need == "task" else None)
    if need in ("mission", "teach"):
        check_work(m, teach=need == "teach")
    return m


def _mission_file(path: Path, data: dict) -> MissionFile:
    """The tables of the mission file ``path`` (its TOML ``data``), validated; an unknown key is
    refused with the nearest known one."""
    try:
        return MissionFile.model_validate(data)
    except ValidationError as exc:
        err = validation_error(exc)
        if err.reason == "unknown key" and (near := did_you_mean(err.key)):
            err = InputError(err.key, f"unknown key; did you mean {near}?")
        raise err.in_file(path) from None


def _camera(c: CameraTable) -> Camera:
    """The camera of ``[camera]``: by its focal in pixels, or in millimetres and its pixel pitch."""
    if c.fx is not None:
        return Camera(c.width, c.height, c.fx, c.fy or c.fx, c.cx, c.cy)
    camera = Camera.from_focal_mm(c.focal_mm, c.pixel_um, c.width, c.height)
    if c.cx is not None or c.cy is not None:
        camera = Camera(c.width, c.height, camera.fx, camera.fy, c.cx, c.cy)
    return camera


def _georeferenced_world(path: Path, placed: tuple[PlanarScene, Frame] | None) -> PlanarScene:
    """The ``[world]`` texture placed in a georeferenced scene's frame (``placed``: by
    :func:`_georeferenced`); refused when the texture has no georeference."""
    if placed is None:
        raise MissionError(path, "world.texture", "the scene is georeferenced but this texture is "
                           "not: give the world's size_m or gsd_m (it is then centred on the scene)")
    return placed[0]


def _world_scene(path: Path, w: WorldTable, scene_texture: str,
                 scene_size_m: tuple[float, float]) -> PlanarScene | None:
    """The world's own scene, sized by ``[world]`` (a texture of its own, a size or a ground pixel,
    textureless zones): by default the scene's texture and extent; None when the table names none."""
    if not (w.texture or w.size_m or w.gsd_m or w.textureless):
        return None
    tex = w.texture or scene_texture
    size = w.size_m if (w.size_m or w.gsd_m) else (scene_size_m if w.texture is None else None)
    gsd = w.gsd_m if w.size_m is None else None
    if w.texture is not None and size is None and gsd is None:
        size = scene_size_m  # a newer image of the same place: same extent unless told
    return _scene(path, "world", tex, size, gsd, w.textureless)


def _place_poses(path: Path, raw: MissionFile, m: Mission) -> None:
    """The goals, start, initial and desired poses of ``raw`` as wMc in ``m``'s frame, each checked
    over ``m``'s scene (the start and the initial pose may see past it)."""
    for i, g in enumerate(raw.goals):
        m.goals.append(_goal(path, f"goals[{i}]", g, m))
    if raw.start is not None:
        m.start = _goal(path, "start", raw.start, m, strict=False)
    if raw.initial is not None:
        m.initial = _pose(path, "initial.pose", raw.initial.pose, m.scene, m.camera, strict=False)
    if raw.desired is not None:
        m.desired = _pose(path, "desired.pose", raw.desired.pose, m.scene, m.camera)


def _check_complete(path: Path, raw: MissionFile, m: Mission, need: str) -> None:
    """What ``need`` asks for: two goals for a mission, routes between them, an initial and a desired
    pose for a task."""
    if need in ("mission", "teach") and len(m.goals) < 2:
        raise MissionError(path, "goals", f"a mission needs at least two [[goals]], got {len(m.goals)}")
    _check_routes(path, raw, len(m.goals))
    if need == "task" and (m.initial is None or m.desired is None):
        key = "initial" if m.initial is None else "desired"
        raise MissionError(path, key, "a positioning task needs [initial] and [desired] poses")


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
REPORTED = (("servo", "feature", None), ("servo", "levels", None), ("servo", "max_width", "px"),
            ("servo", "bootstrap", None),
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
        for (t, k), v in (FIELD_METHOD | FIELD_RATE).items():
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
