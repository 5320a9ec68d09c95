"""The PT&R composition root: a validated mission -> the typed parts of Photometric Teach & Repeat
(thesis ch. 3, :mod:`servonav.ptr`), and its two mission-level runs (:func:`teach_mission`,
:func:`repeat_mission`).

The only place, with :mod:`servonav.pns`, that reads a :class:`~servonav.mission.Mission` for PT&R:
the teach parameters and thresholds of ``[ptr]``, PT&R's GZN feature (``[servo] sigma``), the robot of
``[world]``. Errors of the parts (:class:`~servonav.errors.InputError`) become the mission file's
``FILE: KEY: REASON`` (:func:`servonav.pns.in_file`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

from .features import FeatureSpec
from .geometry import matrix_to_pose
from .memory import SensoryMemory
from .pns import in_file, mission_robot, mission_world
from .ptr import RepeatResult, TeachError, TeachResult, line_candidates, repeat, teach, teach_parameters
from .servo import ServoSettings

__all__ = ["mission_teach_parameters", "ptr_feature", "ptr_settings", "teach_candidates",
           "teach_mission", "repeat_mission"]


def mission_teach_parameters(mission) -> tuple[float, float]:
    """:func:`~servonav.ptr.teach_parameters` from the mission's ``[ptr]`` keys: Δ (m) and the
    selection threshold on dC/ds (per metre)."""
    p = mission.raw.ptr
    return teach_parameters(mission.camera, mission.goals, p.step, p.eps_slope, p.eps_slope_px)


def ptr_feature(mission) -> FeatureSpec:
    """PT&R's feature: the one ``[servo] feature`` names (with ``[servo] sigma``); else the profile's:
    the thesis' GZN (3.4.1) with ``profile = "thesis"``, the field profile's MIND otherwise (across
    seasons a GZN repeat converges in false minima: NAIP, a memory taught on 2009 repeated as round
    trips in later summers, benchmarks/bench_seasons.py, reaches both legs with MIND where GZN ends
    lost)."""
    if "servo.feature" in mission.named:
        return FeatureSpec(mission.raw.servo.feature, mission.raw.servo.sigma)
    if mission.raw.profile == "thesis":
        return FeatureSpec("gzn", mission.raw.servo.sigma)
    return mission.settings.feature


def ptr_settings(mission) -> ServoSettings:
    """The mission's servo settings with PT&R's GZN feature."""
    return dataclasses.replace(mission.settings, feature=ptr_feature(mission))


def teach_candidates(mission) -> int:
    """How many candidate images teaching renders (one every Δ along each goal-to-goal line)."""
    step = mission_teach_parameters(mission)[0]
    goals = mission.goals
    return sum(len(line_candidates(a, b, step)) for a, b in zip(goals, goals[1:], strict=False))


def teach_mission(mission, on_candidate: Callable[[int, float], None] | None = None
                  ) -> tuple[TeachResult, dict]:
    """PT&R teach of the mission's goal lines: the result (its memory carries the mission keys) and
    the ``teach.json`` dictionary. ``on_candidate(k, cost)`` after each candidate (progress)."""
    spec = ptr_feature(mission)
    step, eps_slope = mission_teach_parameters(mission)
    try:
        res = teach(mission.scene, mission.camera, mission.goals, spec, step, eps_slope, mission.digest(),
                    on_candidate=on_candidate)
    except TeachError as exc:
        raise mission.error(f"goals[{exc.index}].pose", exc.reason) from None
    res.memory.mission_keys = mission.digest_parts()
    data = res.to_json() | {"goal_poses": [matrix_to_pose(g).tolist() for g in mission.goals],
                            "mission": str(mission.path.resolve()), "frame": mission.frame.to_json(),
                            **mission.stamp(),
                            "step_m": step,
                            "eps_slope": eps_slope, "eps_d": eps_slope,  # (old name of the key)
                            "feature": {"kind": spec.kind, "sigma": spec.sigma}}
    return res, data


def repeat_mission(mission, memory: SensoryMemory, round_trip: bool = False,
                   wrap_robot: Callable | None = None,
                   on_element: Callable[[int, int], None] | None = None,
                   learn: bool = False) -> tuple[RepeatResult, dict]:
    """Experiment harness of PT&R repeat: the robot of ``[world]`` at ``mission.start`` (default: the
    first goal) repeats ``memory`` with the update criterion of ``[ptr]`` (and back with
    ``round_trip``); returns the result and its ``navigation.json`` dictionary. ``wrap_robot(robot)
    -> robot`` sees the robot through a logger; ``on_element(leg, index)`` on every iteration;
    ``learn``: the legs keep the views where the elements were accepted (``RepeatResult.views``)."""
    world = mission_world(mission)
    start = mission.start if mission.start is not None else mission.goals[0]
    robot = mission_robot(mission, world, start)
    if wrap_robot is not None:
        robot = wrap_robot(robot)
    st, p = ptr_settings(mission), mission.raw.ptr
    with in_file(mission):
        res = repeat(robot, memory, mission.camera, st, p.eps_e, round_trip=round_trip,
                     truth=robot.true_pose, settle_iterations=p.settle,
                     floor_patience=p.floor_patience or None,
                     max_iterations=st.eps_t * len(memory), on_element=on_element, learn=learn)
    data = res.to_json() | {"mission": str(mission.path.resolve()), "frame": mission.frame.to_json(),
                            **mission.stamp(),
                            "robot": mission.world.robot,
                            "memory_size": len(memory), "eps_e": p.eps_e,
                            "frames_dropped": getattr(world, "dropped", 0)}
    return res, data

