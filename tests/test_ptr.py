"""PT&R (thesis ch. 3): teach selection criterion, repeat with the update criterion, round trips,
the servo/hover switch, and the teach/repeat commands."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from servonav.cli import main
from servonav.features import FeatureSpec
from servonav.geometry import nadir
from servonav.mission import load_mission
from servonav.ptr import (
    HoverSwitch,
    TeachError,
    hover_servo,
    line_candidates,
    repeat,
    reversed_memory,
    teach,
)
from servonav.render import render
from servonav.scene import PlanarScene
from servonav.servo import ServoSettings, make_target
from servonav.worlds.kinematic import KinematicRobot
from servonav.worlds.world import World

SPEC = FeatureSpec("gzn", 2.0)
Y = -0.1  # a line of the conftest scene that the memory below navigates


def goals(y=Y):
    return [nadir(-0.15, y, 0.25), nadir(0.15, y, 0.25)]


def test_line_candidates_run_backwards_from_the_last_goal():
    a, b = nadir(0.0, 0.0, 1.0), nadir(0.1, 0.0, 1.0)
    c = line_candidates(a, b, 0.03)
    xs = [m[0, 3] for m in c]
    assert xs[0] == pytest.approx(0.1) and xs[-1] == pytest.approx(0.0)
    assert np.allclose(np.diff(xs[:-1]), -0.03)
    assert 0 < xs[-2] - xs[-1] <= 0.03 + 1e-12
    assert all(np.allclose(m[:3, :3], b[:3, :3]) for m in c)


def test_teach_keeps_goals_and_applies_the_selection_criterion(scene, camera):
    res = teach(scene, camera, goals(), SPEC, 0.005, 40.0)
    mem = res.memory
    assert mem.goal_indices == [0, len(mem) - 1]
    assert np.allclose(mem.poses[0][:3], [-0.15, Y, 0.25]) and np.allclose(mem.poses[-1][:3], [0.15, Y, 0.25])
    assert 2 < len(mem) < len(res.candidates)
    xs = [p[0] for p in mem.poses]
    assert np.all(np.diff(xs) > 0)  # navigation order
    d = np.array(res.derivatives)
    kept = np.array(res.kept)
    # a non-goal candidate is dropped only while dC/ds >= eps_d; every drop had a rising cost
    assert np.all(d[~kept] >= 40.0)
    # the sampling started at the last goal
    assert res.kept[0] and res.candidates[0][0] == pytest.approx(0.15)
    # a larger threshold keeps images closer together: a larger memory
    denser = teach(scene, camera, goals(), SPEC, 0.005, 80.0)
    sparser = teach(scene, camera, goals(), SPEC, 0.005, 10.0)
    assert len(sparser.memory) < len(mem) < len(denser.memory)
    assert mem.measurements[0].shape == (camera.height, camera.width)


def test_teach_refuses_goals_with_different_orientations(scene, camera):
    with pytest.raises(TeachError) as exc:
        teach(scene, camera, [nadir(0, 0, 0.25), nadir(0.1, 0, 0.25, yaw=0.2)], SPEC, 0.01, 10.0)
    assert exc.value.index == 1


def test_reversed_memory_runs_the_path_backwards(scene, camera):
    mem = teach(scene, camera, goals(), SPEC, 0.01, 40.0).memory
    back = reversed_memory(mem)
    assert np.allclose(back.poses[0], mem.poses[-1])
    assert np.allclose(back.measurements[-1], mem.measurements[0], equal_nan=True)
    assert back.goal_indices == [0, len(mem) - 1]
    # per-element data follows its element; the calibration (to the next element) is made again
    mem.lost_floors = [0.1 * k for k in range(len(mem))]
    mem.lost_calibration = [1.0] * len(mem)
    from servonav.memory import Experience

    learned = mem.with_experiences({0: Experience(mem.measurements[0], "r")}, 3)
    back = reversed_memory(learned)
    assert back.lost_floors == mem.lost_floors[::-1] and back.lost_calibration is None
    assert back.experiences[-1][0].run == "r" and back.experiences[0] == []


def test_round_trip_both_legs_reach_their_goals(scene, camera):
    mem = teach(scene, camera, goals(), SPEC, 0.005, 40.0).memory
    st = ServoSettings.make(2, feature=SPEC, eps_t=300)
    robot = KinematicRobot(World(scene, camera).view, goals()[0])
    res = repeat(robot, mem, camera, st, 0.01, round_trip=True, truth=robot.true_pose)
    assert len(res.legs) == 2 and res.reached_goal
    assert res.legs[0].final_position_error < 1e-3 and res.legs[1].final_position_error < 1e-3
    assert res.legs[0].memory_updates == len(mem) - 1
    data = res.to_json()
    assert len(data["legs"]) == 2 and data["reached_goal"]
    assert data["memory_index"][0] == 0 and data["memory_index"][-1] == 0  # there and back
    assert max(data["memory_index"]) == len(mem) - 1
    assert data["distance_travelled_m"] == pytest.approx(0.6, rel=0.1)


def test_repeat_fails_over_a_textureless_zone(scene, camera):
    flat = PlanarScene(scene.texture, scene.size_m, textureless=[(-0.12, Y - 0.2, 0.12, Y + 0.2)])
    mem = teach(flat, camera, goals(), SPEC, 0.005, 40.0).memory
    st = ServoSettings.make(2, feature=SPEC, eps_t=150)
    robot = KinematicRobot(World(flat, camera).view, goals()[0])
    res = repeat(robot, mem, camera, st, 0.01, round_trip=True, truth=robot.true_pose)
    assert not res.reached_goal and len(res.legs) == 1
    legs = res.to_json()["legs"]
    assert legs[1]["reason"] == "not started" and legs[1]["outcome"] == "not started"
    assert legs[0]["outcome"] == res.legs[0].outcome.value != "completed"


class _Drifting(KinematicRobot):
    """A kinematic camera pushed by a constant drift (m/s) on top of its commands."""

    def __init__(self, view, wMc, drift):
        super().__init__(view, wMc)
        self.drift = np.asarray(drift, dtype=float)

    def command(self, twist, dt):
        super().command(twist, dt)
        self.wMc[:3, 3] += self.drift * dt


def test_hover_switch_holds_the_pose_that_pure_hover_loses(scene, camera):
    g = nadir(0.0, 0.0, 0.25)
    st = ServoSettings.make(2, feature=SPEC, gain=1.0, dt=1.0)
    img, mask = render(scene, camera, g)
    target = make_target(st, camera, img, mask, g)
    view = World(scene, camera).view
    drift = [0.002, 0.001, 0.0]
    hover = _Drifting(view, g, drift)
    r0 = hover_servo(hover, target, st, 0.02, 1.5, 150, hover.true_pose, g, servo=False)
    assert r0.failed and "eps_max" in r0.reason and r0.servo_fraction == 0
    servo = _Drifting(view, g, drift)
    r1 = hover_servo(servo, target, st, 0.02, 1.5, 150, servo.true_pose, g)
    assert not r1.failed and r1.iterations == 150
    assert r1.modes[0] == "hover" and set(r1.modes) == {"hover", "servo"}  # drift wakes the servo
    assert r1.max_error < 0.01 < r0.max_error


def test_hover_switch_thresholds():
    class Law:
        n_support = 4

        def velocity(self, e, valid=None):
            return np.ones(6)

    sw = HoverSwitch(Law(), 0.1, 1.0)
    assert not sw.velocity(np.full(4, 0.1)).any()  # C = 0.01: hover
    assert sw.velocity(np.full(4, 0.5)).all()  # C = 0.25: servo
    assert not sw.velocity(np.full(4, 2.0)).any() and sw.failure  # C = 4: failed
    assert sw.modes == ["hover", "servo", "failed"]
    with pytest.raises(ValueError):
        HoverSwitch(Law(), 1.0, 0.5)


MISSION = """
[scene]
texture = "tex.png"
size_m = [0.8, 0.6]
[camera]
width = 160
height = 120
fx = 200.0
[servo]
feature = "gzn"
sigma = 2.0
eps_t = 300
[ptr]
step = 0.005
eps_slope = 40.0
eps_e = 0.01
[[goals]]
pose = [-0.15, -0.1, 0.25, 3.141592653589793, 0.0, 0.0]
[[goals]]
pose = [0.15, -0.1, 0.25, 3.141592653589793, 0.0, 0.0]
"""


@pytest.fixture
def mission(tmp_path, aerial_tex):
    cv2.imwrite(str(tmp_path / "tex.png"), aerial_tex)
    path = tmp_path / "mission.toml"
    path.write_text(MISSION)
    return path


def test_teach_and_repeat_commands(mission, tmp_path, capsys):
    assert main(["teach", str(mission), "--out", str(tmp_path / "t")]) == 0
    teach_json = json.loads((tmp_path / "t" / "teach.json").read_text())
    for key in ("memory_size", "path_poses", "seconds", "goal_poses", "mission"):
        assert key in teach_json
    assert teach_json["memory_size"] == len(teach_json["path_poses"]) > 2
    assert main(["repeat", str(mission), "--memory", str(tmp_path / "t" / "memory"),
                 "--out", str(tmp_path / "r"), "--round-trip"]) == 0
    nav = json.loads((tmp_path / "r" / "navigation.json").read_text())
    for key in ("reached_goal", "final_pose", "final_position_error_m", "memory_updates", "iterations",
                "trajectory", "seconds", "legs", "mission", "costs", "memory_index", "switch_iterations"):
        assert key in nav
    assert nav["reached_goal"] and len(nav["legs"]) == 2
    assert all(leg["reached_goal"] and leg["final_position_error_m"] < 1e-3 for leg in nav["legs"])


def test_repeat_refuses_a_memory_taught_for_another_mission(mission, tmp_path, capsys):
    assert main(["teach", str(mission), "--out", str(tmp_path / "t")]) == 0
    other = tmp_path / "other.toml"
    other.write_text(MISSION.replace("eps_slope = 40.0", "eps_slope = 30.0"))
    memory = str(tmp_path / "t" / "memory")
    rc = main(["repeat", str(other), "--memory", memory, "--out", str(tmp_path / "r")])
    assert rc == 2 and "mission_digest" in capsys.readouterr().err


def test_ptr_feature_is_the_named_one_else_the_profiles(mission):
    """A named [servo] feature wins; else the thesis profile's GZN (3.4.1), the field profile's MIND."""
    from servonav.ptr_root import ptr_feature

    text = mission.read_text()
    assert 'feature = "gzn"' in text
    assert ptr_feature(load_mission(mission)).kind == "gzn"
    unnamed = text.replace('feature = "gzn"\n', "")
    for profile, kind in (("thesis", "gzn"), ("field", "mind")):
        mission.write_text(f'profile = "{profile}"\n' + unnamed.replace('profile = "thesis"\n', ""))
        assert ptr_feature(load_mission(mission)).kind == kind, profile


def test_teach_refuses_turning_goals_with_the_key(mission, capsys):
    text = mission.read_text().replace("[0.15, -0.1, 0.25, 3.141592653589793, 0.0, 0.0]",
                                       "[0.15, -0.1, 0.25, 3.0, 0.0, 0.0]")
    mission.write_text(text)
    assert main(["teach", str(mission), "--out", str(mission.parent / "t")]) == 2
    assert "goals[1].pose" in capsys.readouterr().err
