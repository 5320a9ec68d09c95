"""Build the world and the robot a mission describes (the ``[world]`` table)."""

from __future__ import annotations

import numpy as np

from .kinematic import KinematicRobot
from .quadrotor import LATENCY_S, LATENCY_STD_S, QuadrotorRobot
from .world import Occluder, PoseHistory, World


def make_world(mission) -> World:
    """The simulated world of a mission: its own texture (default: the model's) and effects."""
    w = mission.world
    scene = mission.world_scene or mission.scene
    occluders = [Occluder(tuple(o.size_m), tuple(o.start), tuple(o.velocity), o.value) for o in w.occluders]
    return World(scene, mission.camera, w.gain, w.offset, w.gamma, w.noise_std, w.blur_sigma, w.seed,
                 drop_rate=w.drop_rate, occluders=occluders)


def make_robot(mission, world: World, wMc: np.ndarray):
    """The robot of ``[world] robot`` at ``wMc`` in ``world``."""
    w = mission.world
    if w.robot == "kinematic":
        base = None if w.base is None else np.asarray(w.base, dtype=float)
        latency = None
        if w.latency_s:
            latency = PoseHistory(w.latency_s, w.latency_std_s or 0.0, world.rng)
        return KinematicRobot(world.view, wMc, reach=w.reach_m, base=base, sense=world.frame,
                              latency=latency, tilt_limit=w.tilt_limit_rad)
    if w.robot == "quadrotor":
        lat = LATENCY_S if w.latency_s is None else w.latency_s
        std = (LATENCY_STD_S if w.latency_s is None else 0.0) if w.latency_std_s is None else w.latency_std_s
        return QuadrotorRobot(world, wMc, latency_s=lat, latency_std_s=std, wind_std=w.wind_std or 0.0)
    if w.robot in ("mujoco-arm", "mujoco-drone"):
        return _mujoco_robot(mission, world, wMc)
    raise mission.error("world.robot", f"robot {w.robot!r} is not available in this build")


def _mujoco_robot(mission, world: World, wMc: np.ndarray):
    """The MuJoCo arm or drone over the world's texture; its frames get the world's effects."""
    from .mujoco_common import Lighting, unavailable_reason

    w = mission.world
    reason = unavailable_reason()
    if reason:
        raise mission.error("world.robot", reason)
    if world.scene.center_m != (0.0, 0.0):
        raise mission.error("world.texture", "the MuJoCo worlds need the world texture centred on the "
                            "scene's: give the world's size_m or gsd_m")
    lighting = Lighting.from_table(w.lighting)
    try:
        if w.robot == "mujoco-arm":
            from .mujoco_arm import MujocoArm, base_for

            base = base_for(mission.goals or [wMc]) if w.base is None else np.asarray(w.base, dtype=float)
            return MujocoArm(world.scene, mission.camera, wMc, base=base, lighting=lighting,
                             joint_limits=dict(w.joint_limits), world=world)
        from .mujoco_drone import MujocoDrone

        return MujocoDrone(world.scene, mission.camera, wMc, lighting=lighting, gimbal=w.gimbal,
                           derotate=w.derotate, latency_s=w.latency_s or 0.0, world=world)
    except ValueError as exc:
        raise mission.error("world.base" if w.robot == "mujoco-arm" else "start", str(exc)) from None
    except RuntimeError as exc:  # no robot model installed
        raise mission.error("world.robot", str(exc)) from None
