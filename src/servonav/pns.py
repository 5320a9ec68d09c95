"""The PNS composition root: a validated mission -> the typed parts of Photometric Navigation by
Servoing (thesis ch. 6-7), and the mission-level runs the command line offers.

PNS is one set of plug-ins of the sensor-agnostic SNA stages: a camera over a planar textured scene
(:class:`~servonav.sensors.plane_camera.CameraSensor`), ZN/GZN luminance servoing (:mod:`servonav.servo`),
judged by :class:`~servonav.planning.navigability.ServoNavigability`; the robot and its world come
from ``[world]`` (:mod:`servonav.worlds.factory`). This module is the only place that reads a
:class:`~servonav.mission.Mission` to build them: the planner (:class:`~servonav.planning.Planner`),
the worlds and the navigation stage (:func:`~servonav.navigation.hybrid_servo_navigation`) take the
parts. What they raise for a setting that cannot be used (:class:`~servonav.errors.InputError`, and
its kinds :class:`~servonav.planning.stage.PlanningError`,
:class:`~servonav.planning.engine.EngineError`) becomes the mission file's ``FILE: KEY: REASON``
(:class:`~servonav.errors.MissionError`) here.

Runs: :func:`plan_mission`, :func:`plan_mission_routes`, :func:`mission_domain`,
:func:`navigate_mission`, :func:`replay_mission`. PT&R's root is :mod:`servonav.ptr_root`.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import hashlib
import json
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np

from .control import dof_indices
from .errors import InputError, Terminated
from .geometry import matrix_to_pose
from .lost import neighbour_costs, place_floors
from .memory import SensoryMemory, camera_sensor, feature_info
from .navigation import (
    ALTITUDE_TOLERANCE,
    LEVEL_PX,
    MemoryAccess,
    NavigationResult,
    evaluate_arrival,
    goal_tolerance,
    hybrid_servo_navigation,
    memory_access,
)
from .planning.convergence_domain import DomainResult
from .planning.edges import EdgeStore
from .planning.navigability import ServoNavigability
from .planning.routes import Route, RoutePlan, network_routes, plan_routes
from .planning.stage import (
    EARLY_EXIT_RATIO,
    PROGRESS_IMAGES,
    PYRAMID_RULES,
    SETTLE_IMAGES,
    Planner,
    PlanResult,
    pair_domain,
)
from .planning.virtual_memory import build_memory
from .sensors.plane_camera import CameraSensor
from .worlds.factory import make_robot, make_world
from .worlds.world import World

__all__ = ["in_file", "mission_world", "mission_robot", "mission_memory", "mission_access", "pns_plugins",
           "estimate_plugins", "mission_domain", "verdict_digest", "mission_routes", "plan_mission",
           "plan_mission_routes", "navigate_mission", "replay_mission"]

PLANNER = "sna-kinggraph-astar"  # the memory's "planner" entry


@contextlib.contextmanager
def in_file(mission) -> Iterator[None]:
    """Within: an :class:`~servonav.errors.InputError` of a stage, world or sensor becomes the
    :class:`~servonav.errors.MissionError` of ``mission``'s file (the command line's exit code 2)."""
    try:
        yield
    except InputError as exc:
        raise exc.in_file(mission.path) from None


# -- the parts -----------------------------------------------------------------------------------------
def mission_world(mission) -> World:
    """The simulated world of ``[world]``: its own texture (default: the model's) and effects."""
    return make_world(mission.world, mission.world_scene or mission.scene, mission.camera)


def mission_robot(mission, world: World, wMc: np.ndarray) -> Any:
    """The robot of ``[world] robot`` with its camera at ``wMc`` (4x4, camera in the world) in ``world``."""
    with in_file(mission):
        return make_robot(mission.world, world, wMc, mission.goals)


def mission_memory(mission, path, feature=None) -> SensoryMemory:
    """The memory at ``path`` for ``mission``: refused (``MissionError``, naming the keys that differ)
    unless it was made for this mission, its camera and ``feature`` (default ``[servo] feature``;
    PT&R's GZN for a taught memory)."""
    return SensoryMemory.load(path, mission_digest=mission.digest(), mission_keys=mission.digest_parts(),
                              sensor=camera_sensor(mission.camera),
                              feature=feature_info(feature or mission.settings.feature))


def mission_access(mission, switching: str | None = None) -> MemoryAccess:
    """The memory access named ``switching`` (default ``[servo] switching``); ``"error"`` takes its
    threshold from ``[ptr] eps_e`` [per-pixel feature cost]."""
    switching = switching or mission.raw.servo.switching
    return memory_access(switching, mission.raw.ptr.eps_e if switching == "error" else None)


def pns_plugins(mission, settings=None, config: str = "virtual",
                planning: bool = False, rules: tuple[str, ...] = PYRAMID_RULES
                ) -> tuple[CameraSensor, ServoNavigability]:
    """``(sensor, checker)`` of PNS for a mission: camera over the planar textured scene, ZN servo.

    ``config="hybrid"`` gives a checker whose robot is in the simulated world (``[world]``);
    ``"real"`` also takes the desired measurements in the world (thesis Eq. 6.1: the world's view at
    the pose). ``[planning] false_convergence`` sets the checker's rule; ``planning=True`` (the
    planner's checkers, not ``servonav domain``'s) also applies ``[planning] early_exit``, on a
    pyramid with the ``rules`` of :data:`~.planning.stage.PYRAMID_RULES` it names: ``"settled"``
    (:data:`~.planning.stage.SETTLE_IMAGES`) and ``"progress"`` (:data:`~.planning.stage.PROGRESS_IMAGES`);
    fewer: an ablation, bench_defaults.
    """
    settings = settings or mission.settings
    fc = mission.planning.false_convergence
    give_up = EARLY_EXIT_RATIO if planning and mission.planning.early_exit else 0.0
    early = dict(false_convergence=fc, give_up_ratio=give_up,
                 settle_images=SETTLE_IMAGES if "settled" in rules else 0,
                 progress_images=PROGRESS_IMAGES if "progress" in rules else 0)
    sensor = CameraSensor(mission.scene, mission.camera)
    if config in ("hybrid", "real"):
        world = mission_world(mission)
        desired = sensor if config == "hybrid" else CameraSensor(mission.scene, mission.camera,
                                                                 view=world.view)
        robots = functools.partial(make_robot, mission.world, world, goals=mission.goals)
        return sensor, ServoNavigability(desired, settings, robots, **early)
    return sensor, ServoNavigability(sensor, settings, **early)


def estimate_plugins(
    mission, rules: tuple[str, ...] = PYRAMID_RULES
) -> tuple[ServoNavigability, ServoNavigability]:
    """The hybrid and virtual checkers at 2 DoF (vx, vy) of ``domain = "estimated"``."""
    st2 = dataclasses.replace(mission.settings, dof=dof_indices(2))
    return (pns_plugins(mission, st2, "hybrid", planning=True, rules=rules)[1],
            pns_plugins(mission, st2, "virtual", planning=True, rules=rules)[1])


def verdict_digest(mission) -> str:
    """SHA-256 of what shapes an edge verdict or a convergence domain: the scene model (texture,
    size, textureless zones), the camera, the servo settings, the domain step and bounds, and the
    world for a hybrid domain. Goals, path cost, lattice and workers do not: a plan with other goals
    or another cost re-uses the verdicts."""
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(mission.scene.texture).tobytes())
    raw = mission.raw
    d = raw.model_dump(include={"scene", "camera", "servo"})
    d["planning"] = raw.planning.model_dump(include={"delta", "max_extent_steps", "domain", "graph_dim",
                                                     "false_convergence", "early_exit"})
    if raw.planning.domain in ("hybrid", "estimated"):
        d["world"] = None if raw.world is None else raw.world.model_dump()
    h.update(json.dumps(d, sort_keys=True, default=str).encode())
    return h.hexdigest()


def mission_routes(mission) -> list[Route]:
    """The mission's routes (``[[routes]]`` or ``[depot]``); empty for an ordinary mission."""
    return network_routes(mission.raw.routes, mission.raw.depot, len(mission.goals))


def _planner(mission, progress=None, cache_dir=None, rules: tuple[str, ...] = PYRAMID_RULES
             ) -> tuple[Planner, EdgeStore | None]:
    p = mission.planning.to_params()
    sensor, checker = pns_plugins(mission, planning=True, rules=rules)
    domain_checker = (pns_plugins(mission, config="hybrid", planning=True, rules=rules)[1]
                      if p.domain == "hybrid" else None)
    estimate = estimate_plugins(mission, rules) if p.domain == "estimated" else None
    store = None if cache_dir is None else EdgeStore(cache_dir, verdict_digest(mission))
    return Planner(sensor, checker, p, domain_checker, progress, estimate, store), store


def _distinct_legs(mission, legs: list[tuple[int, int]], where: Callable[[int, int], str]) -> None:
    """Refuse a leg ``(a, b)`` of goal indices whose goals are at the same position."""
    for a, b in legs:
        if np.linalg.norm(mission.goals[a][:3, 3] - mission.goals[b][:3, 3]) == 0:
            raise mission.error(f"goals[{b}].pose", where(a, b))


# -- the runs --------------------------------------------------------------------------------------------
def mission_domain(mission, config: str = "virtual", settings=None, done=None) -> DomainResult:
    """Convergence domain around the centre of the mission's first two goals (``servonav domain``);
    ``config`` = "virtual" | "hybrid" | "real"."""
    p = mission.planning.to_params()
    settings = settings or mission.settings
    with in_file(mission):
        _, checker = pns_plugins(mission, settings, config)
        return pair_domain(checker, mission.goals[0], mission.goals[1], p, config, settings.dof, done)


def plan_mission(mission, progress=None, cache_dir=None, rules: tuple[str, ...] = PYRAMID_RULES
                 ) -> tuple[PlanResult, SensoryMemory | None]:
    """Plan a PNS mission: ``(PlanResult, SensoryMemory)`` (memory None when planning failed).

    ``cache_dir``: folder of the persistent edge cache (:class:`~.planning.edges.EdgeStore`; None:
    none); ``rules``: the early exit's rules on a pyramid (fewer: an ablation, :func:`pns_plugins`).
    Raises :class:`~servonav.mission.MissionError` when the settings make planning impossible.
    """
    _distinct_legs(mission, [(i, i + 1) for i in range(len(mission.goals) - 1)],
                   lambda a, b: "same position as the previous goal")
    with in_file(mission):
        planner, _ = _planner(mission, progress, cache_dir, rules)
        res = planner.plan(mission.goals)
    res.mission = str(mission.path.resolve())
    res.extra["false_convergence"] = planner.params.false_convergence
    if not res.success:
        return res, None
    memory = build_memory(planner.sensor, mission.settings, res.path_poses, res.goal_indices,
                          planner.measurements, mission.digest(),
                          {"planner": PLANNER, "d_min_m": res.d_min})
    lost_target = planner.sensor.lost_targets(memory, mission.settings)
    if lost_target is not None:
        memory.lost_calibration = neighbour_costs(memory, lost_target)  # the lost check's
        memory.lost_floors = place_floors(memory, lost_target, planner.sensor.measure, mission.camera)
    memory.mission_keys = mission.digest_parts()
    return res, memory


def plan_mission_routes(mission, progress=None, cache_dir=None) -> tuple[list[RoutePlan], float]:
    """Plan a route network (``[[routes]]`` or ``[depot]``, :mod:`.planning.routes`): ``(plans, seconds)``."""
    routes = mission_routes(mission)
    for r in routes:
        _distinct_legs(mission, list(zip(r.goals[:-1], r.goals[1:], strict=False)),
                       lambda a, b, r=r: f"same position as goal {a} (route {r.name})")
    with in_file(mission):
        planner, store = _planner(mission, progress, cache_dir)
        plans, seconds = plan_routes(planner, mission.goals, routes, mission.settings, mission.digest(),
                                     store)
    for p in plans:
        p.result.mission = str(mission.path.resolve())
    return plans, seconds


def navigate_mission(mission, memory: SensoryMemory, switching: str | None = None,
                     max_iterations: int | None = None, on_iteration=None,
                     wrap_robot: Callable | None = None,
                     altitude_tolerance: float | None = ALTITUDE_TOLERANCE,
                     level_px: float | None = LEVEL_PX, learn: bool = False
                     ) -> tuple[NavigationResult, dict]:
    """Experiment harness: the robot of ``[world]`` at ``mission.start`` (default: the first goal)
    navigates through ``memory``; returns the result and its navigation.json dictionary.

    The harness, not the navigation stage, reads the ground truth (trajectory, final error).
    ``wrap_robot(robot) -> robot`` sees the robot through a logger (e.g. the MCAP recorder).
    ``switching`` (default ``[servo] switching``) names the memory access; ``"error"`` takes its
    threshold from ``[ptr] eps_e``; ``altitude_tolerance``, ``level_px``: the navigation's altitude
    check and attitude hold (None: off); ``learn``: the result keeps the views where each element was
    accepted (:func:`servonav.experiences.learned`)."""
    access = mission_access(mission, switching)
    world = mission_world(mission)
    route = memory.info.get("route_goals")  # a route of a route network (planning/routes.py)
    start = mission.start if mission.start is not None and not route else mission.goals[
        route[0] if route else 0]
    robot = mission_robot(mission, world, start)
    if wrap_robot is not None:
        robot = wrap_robot(robot)
    st = mission.settings
    goal = mission.goals[route[-1] if route else -1]
    budget = max_iterations or st.eps_t * len(memory)
    interrupted = None
    with in_file(mission):
        try:
            res = hybrid_servo_navigation(robot, memory, mission.camera, st, switching=access,
                                          truth=robot.true_pose, goal_wMc=goal, max_iterations=budget,
                                          on_iteration=on_iteration, altitude_tolerance=altitude_tolerance,
                                          level_px=level_px, learn=learn)
        except (KeyboardInterrupt, Terminated) as exc:  # stopped: its record goes with the exception
            if not hasattr(exc, "result"):
                raise
            res, interrupted = exc.result, exc
    tol = goal_tolerance(st)
    evaluate_arrival(res, tol)
    res.goal_poses = [matrix_to_pose(g) for g in mission.goals]
    out = res.to_json() | {
        "mission": str(mission.path.resolve()),
        "frame": mission.frame.to_json(),
        **mission.stamp(),
        "goal_tolerance_m": tol,
        "robot": mission.world.robot,
        "memory_size": len(memory),
        "frames_dropped": getattr(world, "dropped", 0),
        "goal_distance_m": float(np.linalg.norm(goal[:3, 3] - start[:3, 3])),
    }
    if interrupted is not None:
        interrupted.data = out  # navigation.json of what was flown (apps/navigate writes it)
        raise interrupted
    return res, out


def replay_mission(mission, memory: SensoryMemory, frames, switching: str | None = None) -> dict:
    """The navigation stage of ``mission`` through ``memory`` on recorded ``frames`` (open loop,
    :func:`servonav.replay.replay_frames`): the ``replay.json`` dictionary."""
    from .replay import replay_frames

    with in_file(mission):
        data = replay_frames(memory, frames, mission.camera, mission.settings,
                             mission_access(mission, switching))
    frames_out = data.pop("frames")
    return data | {"frame": mission.frame.to_json(), "mission": str(mission.path.resolve()),
                   **mission.stamp(), "frames": frames_out}
