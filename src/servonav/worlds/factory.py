"""Build the world and the robot a mission describes (the ``[world]`` table)."""

from __future__ import annotations

import numpy as np

from .kinematic import KinematicRobot
from .world import World


def make_world(mission) -> World:
    """The simulated world of a mission: its own texture (default: the model's) and effects."""
    w = mission.world
    scene = mission.world_scene or mission.scene
    return World(scene, mission.camera, w.gain, w.offset, w.gamma, w.noise_std, w.blur_sigma, w.seed)


def make_robot(mission, world: World, wMc: np.ndarray):
    """The robot of ``[world] robot`` at ``wMc`` in ``world``."""
    w = mission.world
    if w.robot == "kinematic":
        base = None if w.base is None else np.asarray(w.base, dtype=float)
        return KinematicRobot(world.view, wMc, reach=w.reach_m, base=base)
    raise mission.error("world.robot", f"robot {w.robot!r} is not available in this build")
