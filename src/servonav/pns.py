"""The PNS composition root: a validated mission -> the typed parts of Photometric Navigation by
Servoing (thesis ch. 6-7), and the three mission-level runs the command line offers.

PNS is one set of plug-ins of the sensor-agnostic SNA stages: a camera over a planar textured scene
(:class:`~servonav.sensors.camera.CameraSensor`), ZN/GZN luminance servoing (:mod:`servonav.servo`),
judged by :class:`~servonav.planning.navigability.ServoNavigability`; the robot and its world come
from ``[world]`` (:mod:`servonav.worlds.factory`). This module is the only place that reads a
:class:`~servonav.mission.Mission` to build them; the planner (:class:`~servonav.planning.Planner`)
and the navigation stage (:func:`~servonav.navigation.hybrid_servo_navigation`) take the parts.
Errors of the stages (:class:`~servonav.planning.stage.PlanningError`) become the mission file's
``FILE: KEY: REASON`` (:class:`~servonav.errors.MissionError`).

Planning (:func:`plan_mission`, :func:`mission_domain` and the plug-ins :func:`pns_plugins`) is
defined beside the planner in :mod:`servonav.planning.stage` and offered here; navigation
(:func:`navigate_mission`) is defined here.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from .geometry import matrix_to_pose
from .memory import SensoryMemory
from .navigation import (
    NavigationResult,
    evaluate_arrival,
    goal_tolerance,
    hybrid_servo_navigation,
    memory_access,
)
from .planning.stage import estimate_plugins, mission_domain, plan_mission, pns_plugins
from .worlds.factory import make_robot, make_world

__all__ = ["pns_plugins", "estimate_plugins", "mission_domain", "plan_mission", "navigate_mission"]


def navigate_mission(mission, memory: SensoryMemory, switching: str | None = None,
                     max_iterations: int | None = None, on_iteration=None,
                     wrap_robot: Callable | None = None) -> tuple[NavigationResult, dict]:
    """Experiment harness: the robot of ``[world]`` at ``mission.start`` (default: the first goal)
    navigates through ``memory``; returns the result and its navigation.json dictionary.

    The harness, not the navigation stage, reads the ground truth (trajectory, final error).
    ``wrap_robot(robot) -> robot`` sees the robot through a logger (e.g. the MCAP recorder).
    ``switching`` (default ``[servo] switching``) names the memory access; ``"error"`` takes its
    threshold from ``[ptr] eps_e``."""
    switching = switching or mission.raw.servo.switching
    access = memory_access(switching, mission.raw.ptr.eps_e if switching == "error" else None)
    world = make_world(mission)
    route = memory.info.get("route_goals")  # a route of a route network (planning/routes.py)
    start = mission.start if mission.start is not None and not route else mission.goals[
        route[0] if route else 0]
    robot = make_robot(mission, world, start)
    if wrap_robot is not None:
        robot = wrap_robot(robot)
    st = mission.settings
    goal = mission.goals[route[-1] if route else -1]
    budget = max_iterations or st.eps_t * len(memory)
    res = hybrid_servo_navigation(robot, memory, mission.camera, st, switching=access,
                                  truth=robot.true_pose, goal_wMc=goal, max_iterations=budget,
                                  on_iteration=on_iteration)
    tol = goal_tolerance(st)
    evaluate_arrival(res, tol)
    res.goal_poses = [matrix_to_pose(g) for g in mission.goals]
    out = res.to_json() | {
        "mission": str(mission.path.resolve()),
        "frame": mission.frame.to_json(),
        "goal_tolerance_m": tol,
        "robot": mission.world.robot,
        "memory_size": len(memory),
        "frames_dropped": getattr(world, "dropped", 0),
        "goal_distance_m": float(np.linalg.norm(goal[:3, 3] - start[:3, 3])),
    }
    return res, out
