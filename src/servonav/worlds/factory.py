"""Build the world and the robot the ``[world]`` table describes, from typed parts.

``table`` is the validated :class:`servonav.mission.WorldTable`; the scene, camera and poses come
separately (the composition root, :mod:`servonav.pns`, takes them from the mission). A setting that
cannot be used raises :class:`~servonav.errors.InputError` naming its mission key.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from ..camera import Camera
from ..errors import InputError
from ..scene import PlanarScene
from .kinematic import KinematicRobot
from .quadrotor import LATENCY_S, LATENCY_STD_S, QuadrotorRobot
from .world import Occluder, PoseHistory, World

if TYPE_CHECKING:
    from ..mission import WorldTable


def make_world(table: WorldTable, scene: PlanarScene, camera: Camera) -> World:
    """The simulated world: ``scene`` (the world's texture, or the model's) seen by ``camera`` with the
    effects of ``table`` (light, blur, noise, drops, occluders; all seeded by ``table.seed``)."""
    w = table
    occluders = [Occluder(tuple(o.size_m), tuple(o.start), tuple(o.velocity), o.value) for o in w.occluders]
    return World(scene, camera, w.gain, w.offset, w.gamma, w.noise_std, w.blur_sigma, w.seed,
                 drop_rate=w.drop_rate, occluders=occluders)


def make_robot(table: WorldTable, world: World, wMc: np.ndarray, goals: Sequence[np.ndarray] = ()) -> Any:
    """The robot of ``table.robot`` with its camera at ``wMc`` (4x4, camera in the world) in ``world``.

    ``goals`` (4x4 each): where the mission will take it (the MuJoCo arm's default base is placed to
    reach them all). Raises :class:`~servonav.errors.InputError` (``world.robot``, ``world.texture``,
    ``world.base`` or ``start``) for a robot that cannot be built."""
    w = table
    if w.robot == "kinematic":
        base = None if w.base is None else np.asarray(w.base, dtype=float)
        latency = None
        if w.latency_s:
            latency = PoseHistory(w.latency_s, w.latency_std_s or 0.0, world.rng)
        return KinematicRobot(world.view, wMc, reach=w.reach_m, base=base, sense=world.frame,
                              latency=latency, tilt_limit=w.tilt_limit_rad, imu=_imu(w), imu_seed=w.seed,
                              altimeter=w.altimeter_std_m)
    if w.robot == "quadrotor":
        lat = LATENCY_S if w.latency_s is None else w.latency_s
        std = (LATENCY_STD_S if w.latency_s is None else 0.0) if w.latency_std_s is None else w.latency_std_s
        return QuadrotorRobot(world, wMc, latency_s=lat, latency_std_s=std, wind_std=w.wind_std or 0.0,
                              imu=_imu(w), altimeter=w.altimeter_std_m, sensor_seed=w.seed)
    if w.robot in ("mujoco-arm", "mujoco-drone"):
        return _mujoco_robot(w, world, wMc, goals)
    raise InputError("world.robot", f"robot {w.robot!r} is not available in this build")


def _imu(w: WorldTable) -> float | None:
    """``[world] imu_std_deg`` in radians (None: no IMU)."""
    return None if w.imu_std_deg is None else float(np.deg2rad(w.imu_std_deg))


def _mujoco_robot(w: WorldTable, world: World, wMc: np.ndarray, goals: Sequence[np.ndarray]) -> Any:
    """The MuJoCo arm or drone over the world's texture; its frames get the world's effects."""
    from .mujoco_common import Lighting, unavailable_reason

    reason = unavailable_reason()
    if reason:
        raise InputError("world.robot", reason)
    if world.scene.center_m != (0.0, 0.0):
        raise InputError("world.texture", "the MuJoCo worlds need the world texture centred on the "
                         "scene's: give the world's size_m or gsd_m")
    lighting = Lighting.from_table(w.lighting)
    try:
        if w.robot == "mujoco-arm":
            from .mujoco_arm import MujocoArm, base_for

            base = base_for(list(goals) or [wMc]) if w.base is None else np.asarray(w.base, dtype=float)
            return MujocoArm(world.scene, world.camera, wMc, base=base, lighting=lighting,
                             joint_limits=dict(w.joint_limits), world=world)
        from .mujoco_drone import MujocoDrone

        return MujocoDrone(world.scene, world.camera, wMc, lighting=lighting, gimbal=w.gimbal,
                           derotate=w.derotate, latency_s=w.latency_s or 0.0, world=world, imu=_imu(w),
                           altimeter=w.altimeter_std_m, sensor_seed=w.seed)
    except ValueError as exc:
        raise InputError("world.base" if w.robot == "mujoco-arm" else "start", str(exc)) from None
    except RuntimeError as exc:  # no robot model installed
        raise InputError("world.robot", str(exc)) from None
