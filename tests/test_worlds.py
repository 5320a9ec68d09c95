"""Simulated worlds and robots: occluders, drops, latency, the quadrotor model, the arm's limits."""

from __future__ import annotations

import json

import numpy as np
import pytest

from servonav.cli import main
from servonav.geometry import matrix_to_pose, nadir
from servonav.memory import SensoryMemory, camera_sensor, feature_info
from servonav.mission import load_mission
from servonav.render import render
from servonav.scene import PlanarScene
from servonav.worlds.kinematic import KinematicRobot
from servonav.worlds.quadrotor import C0, MASS, QuadrotorRobot
from servonav.worlds.world import Occluder, PoseHistory, World


def test_occluder_painted_where_it_is_and_moves(scene, camera):
    occ = Occluder((0.04, 0.04), (0.0, 0.0), (0.1, 0.0), value=255.0)
    w = World(scene, camera, occluders=[occ])
    img0, _ = w.view(nadir(0, 0, 0.25), t=0.0)
    # at 0.25 m with f = 200, 4 cm = 32 px centred on the principal point
    c = img0[60 - 12:60 + 12, 80 - 12:80 + 12]
    assert np.all(c == 255.0)
    img1, _ = w.view(nadir(0, 0, 0.25), t=0.5)  # moved 5 cm east: out of the centre
    assert not np.all(img1[60 - 12:60 + 12, 80 - 12:80 + 12] == 255.0)
    assert np.all(img1[60 - 12:60 + 12, 80 + 40 - 8:80 + 40 + 8] == 255.0)


def test_drop_rate_and_seeded_noise(scene, camera):
    w = World(scene, camera, noise_std=3.0, drop_rate=0.25, seed=7)
    frames = [w.frame(nadir(0, 0, 0.25)) for _ in range(400)]
    rate = sum(f is None for f in frames) / 400
    assert 0.18 < rate < 0.32
    a = World(scene, camera, noise_std=3.0, seed=7).view(nadir(0, 0, 0.25))[0]
    b = World(scene, camera, noise_std=3.0, seed=7).view(nadir(0, 0, 0.25))[0]
    ideal = render(scene, camera, nadir(0, 0, 0.25))[0]
    assert np.array_equal(a, b)
    assert 2.5 < np.nanstd(a - ideal) < 3.5


def test_illumination_change(scene, camera):
    w = World(scene, camera, gain=1.3, offset=-20, gamma=0.8)
    a = w.view(nadir(0, 0, 0.25))[0]
    ideal = render(scene, camera, nadir(0, 0, 0.25))[0]
    expect = 255 * (np.clip(1.3 * ideal - 20, 0, 255) / 255) ** 0.8
    assert np.allclose(a, expect, atol=1e-3)


def test_late_frames_show_the_past_pose(scene, camera):
    hist = PoseHistory(0.2, 0.0)
    robot = KinematicRobot(lambda M: render(scene, camera, M), nadir(0, 0, 0.25), latency=hist)
    for _ in range(10):
        robot.command(np.array([0.01, 0, 0, 0, 0, 0]), 0.1)  # 0.1 m/s along camera x = world x
    seen, lat = hist.seen(robot.time)
    assert lat == pytest.approx(0.2)
    assert seen[0, 3] == pytest.approx(robot.wMc[0, 3] - 0.002, abs=1e-9)


def test_quadrotor_follows_eq_3_7_and_ignores_wx_wy(scene, camera):
    q = QuadrotorRobot(World(scene, camera), nadir(0, 0, 0.25), latency_s=0.0)
    v_cmd = 0.05
    t = 0.0
    for _ in range(30):  # 1 s at 30 Hz, constant command -> constant tilt Φ = c0 v
        q.command(np.array([v_cmd, 0, 0, 0.3, -0.3, 0]), 1 / 30)
        t += 1 / 30
    phi = C0 * v_cmd
    expect = 9.8 / MASS * C0 * np.tan(phi) * (1 - np.exp(-t * C0 / MASS))  # Eq. 3.7
    assert q.v[0] == pytest.approx(expect, rel=1e-6)
    R = q.true_pose()[:3, :3]
    assert R[2, 2] == pytest.approx(-1.0)  # stabilised nadir camera: no roll/pitch from wx, wy


def test_quadrotor_yaw_and_gusts(scene, camera):
    q = QuadrotorRobot(World(scene, camera, seed=3), nadir(0, 0, 0.25), latency_s=0.0, wind_std=0.01)
    for _ in range(60):
        q.command(np.zeros(6), 1 / 30)
    assert 1e-4 < np.linalg.norm(q.pos[:2]) < 0.1  # gusts push the hovering drone
    q2 = QuadrotorRobot(World(scene, camera), nadir(0, 0, 0.25), latency_s=0.0)
    for _ in range(60):
        q2.command(np.array([0, 0, 0, 0, 0, 0.2]), 1 / 30)  # camera wz = -world wz (nadir)
    assert q2.yaw < -0.3


def test_arm_reach_and_joint_limits(scene, camera):
    view = lambda M: render(scene, camera, M)  # noqa: E731
    arm = KinematicRobot(view, nadir(0.6, 0, 0.25), reach=0.67)
    arm.command(np.array([0.1, 0, 0, 0, 0, 0]), 1.0)
    assert arm.fault and "reach" in arm.fault
    wrist = KinematicRobot(view, nadir(0, 0, 0.25), tilt_limit=0.05)
    wrist.command(np.array([0, 0, 0, 0.1, 0, 0]), 1.0)
    assert wrist.fault and "joint limit" in wrist.fault
    assert wrist.wMc[2, 2] == pytest.approx(-1.0)  # the command was not executed


MISSION = """
[scene]
texture = "tex.png"
size_m = [0.8, 0.6]
[world]
gain = 1.1
offset = -5.0
noise_std = 1.0
drop_rate = 0.1
[[world.occluders]]
size_m = [0.02, 0.03]
start = [-0.1, 0.05]
velocity = [0.002, 0.0]
value = 20.0
[camera]
width = 160
height = 120
fx = 200.0
[servo]
dof = 2
[[goals]]
pose = [-0.03, 0.0, 0.25, 3.141592653589793, 0.0, 0.0]
[[goals]]
pose = [0.03, 0.0, 0.25, 3.141592653589793, 0.0, 0.0]
[start]
pose = [-0.027, 0.002, 0.25, 3.141592653589793, 0.0, 0.0]
"""


def test_navigate_command(tmp_path, aerial_tex, camera):
    import cv2

    cv2.imwrite(str(tmp_path / "tex.png"), aerial_tex)
    (tmp_path / "m.toml").write_text(MISSION)
    m = load_mission(tmp_path / "m.toml")
    poses = [nadir(-0.03 + 0.01 * i, 0.0, 0.25) for i in range(7)]
    mem = SensoryMemory([matrix_to_pose(p) for p in poses], [render(m.scene, m.camera, p)[0] for p in poses],
                        camera_sensor(m.camera), feature_info(m.settings.feature), m.digest(), [0, 6])
    mem.save(tmp_path / "plan" / "memory")
    rc = main(["navigate", str(tmp_path / "m.toml"), "--memory", str(tmp_path / "plan" / "memory"),
               "--out", str(tmp_path / "nav")])
    assert rc == 0
    d = json.loads((tmp_path / "nav" / "navigation.json").read_text())
    for key in ("reached_goal", "final_pose", "final_position_error_m", "memory_updates", "iterations",
                "trajectory", "seconds", "mission", "costs", "velocity_norms", "memory_index",
                "switch_iterations", "memory_poses", "goal_poses", "distance_travelled_m", "switching"):
        assert key in d, key
    assert d["reached_goal"] is True and d["memory_updates"] == 6
    assert d["final_position_error_m"] < d["goal_tolerance_m"]
    assert len(d["trajectory"]) > 2 and len(d["goal_poses"]) == 2
    # a memory for another mission is refused (exit 2)
    other = SensoryMemory(mem.poses, mem.measurements, mem.sensor, mem.feature, "0" * 64)
    other.save(tmp_path / "other")
    rc = main(["navigate", str(tmp_path / "m.toml"), "--memory", str(tmp_path / "other"),
               "--out", str(tmp_path / "nav2")])
    assert rc == 2


def test_world_textureless_zone_is_uniform(aerial_tex, camera):
    s = PlanarScene(aerial_tex, (0.8, 0.6), textureless=[(-0.1, -0.1, 0.1, 0.1)])
    img = World(s, camera).view(nadir(0, 0, 0.25))[0]
    assert np.nanstd(img[40:80, 60:100]) < 1e-3


def test_budget_exhausted_near_the_goal_is_not_reached(tmp_path, aerial_tex):
    """One ``reached_goal``: within the goal tolerance *and* memory completed. A run whose budget ends
    within the tolerance but before the last element did not reach the goal."""
    import cv2

    from servonav.pns import navigate_mission

    cv2.imwrite(str(tmp_path / "tex.png"), aerial_tex)
    (tmp_path / "m.toml").write_text(MISSION.replace("[-0.027, 0.002,", "[0.03, 0.0,"))
    m = load_mission(tmp_path / "m.toml")
    poses = [nadir(0.028, 0.0, 0.25), nadir(0.03, 0.0, 0.25)]
    mem = SensoryMemory([matrix_to_pose(p) for p in poses], [render(m.scene, m.camera, p)[0] for p in poses],
                        camera_sensor(m.camera), feature_info(m.settings.feature), m.digest(), [0, 1])
    res, out = navigate_mission(m, mem, max_iterations=1)
    assert not res.completed and "max iterations" in res.reason
    assert out["final_position_error_m"] < out["goal_tolerance_m"]
    assert res.reached_goal is False and out["reached_goal"] is False
    res, out = navigate_mission(m, mem)
    assert res.completed and res.reached_goal and out["reached_goal"] is True


def test_factory_errors_name_the_key_and_the_root_names_the_file(tmp_path, aerial_tex, scene, camera):
    """The world factory takes typed parts and raises ``InputError(key, reason)``; the composition
    root turns it into the mission file's ``FILE: KEY: REASON``."""
    import cv2

    from servonav.errors import InputError
    from servonav.mission import MissionError, WorldTable
    from servonav.pns import mission_robot, mission_world
    from servonav.worlds.factory import make_robot

    with pytest.raises(InputError) as err:
        make_robot(WorldTable.model_construct(robot="tank"), World(scene, camera), nadir(0, 0, 0.25))
    assert err.value.key == "world.robot" and "tank" in err.value.reason
    cv2.imwrite(str(tmp_path / "tex.png"), aerial_tex)
    (tmp_path / "m.toml").write_text(MISSION)
    m = load_mission(tmp_path / "m.toml")
    m.raw.world = WorldTable.model_construct(robot="tank")
    with pytest.raises(MissionError, match=r"m\.toml: world\.robot: robot 'tank'"):
        mission_robot(m, mission_world(m), m.goals[0])
