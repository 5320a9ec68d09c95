"""The attitude and altitude holds: where gravity is (an IMU, or odometry from a known start) and how a
6-DoF task that converged tilted from its target's attitude is levelled; an altimeter's height and how
a task that converged off its target's height is brought to it."""

import warnings

import numpy as np
import pytest

from servonav.errors import MissionWarning
from servonav.features import FeatureSpec
from servonav.geometry import matrix_to_pose, nadir, pose_to_matrix
from servonav.memory import SensoryMemory
from servonav.navigation import hybrid_servo_navigation
from servonav.render import render
from servonav.robots import Odometry, altitude, gravity_direction
from servonav.servo import LEVEL_PX, ServoSettings, make_target, positioning_task
from servonav.worlds.kinematic import KinematicRobot


def _tilt_deg(wMc: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip(-wMc[2, 2], -1.0, 1.0))))


def test_gravity_from_an_imu_and_from_odometry():
    """A nadir camera sees gravity along its optical axis; the IMU's reading is off by its seeded
    noise, the same for the same seed; odometry carries a known start's gravity along its commands;
    a robot without either has none."""
    M = nadir(0.0, 0.0, 0.25)
    exact = KinematicRobot(lambda M: None, M, imu=0.0)
    assert np.allclose(exact.gravity_direction(), [0.0, 0.0, 1.0])
    noisy = [KinematicRobot(lambda M: None, M, imu=np.deg2rad(0.2), imu_seed=5) for _ in range(2)]
    a, b = (r.gravity_direction() for r in noisy)
    assert np.allclose(a, b) and 0.01 < np.degrees(np.arccos(a[2])) < 1.0
    assert gravity_direction(KinematicRobot(lambda M: None, M)) is None
    odo = Odometry(KinematicRobot(lambda M: None, M), gravity=[0.0, 0.0, 1.0])
    odo.command(np.array([0, 0, 0, np.deg2rad(2.0), 0, 0]), 1.0)  # rolls 2° about the camera's x
    assert abs(np.degrees(np.arccos(odo.gravity_direction()[2])) - 2.0) < 1e-6
    imu = Odometry(KinematicRobot(lambda M: None, M, imu=0.0), gravity=[1.0, 0.0, 0.0])
    assert np.allclose(imu.gravity_direction(), [0.0, 0.0, 1.0])  # the IMU's reading wins


def _tilted_target(scene, camera):
    """A target image seen 3° tilted though its pose says nadir, and a start 5 mm from it, pitched 1°."""
    goal = nadir(-0.1, 0.0, 0.25)
    seen = goal @ pose_to_matrix([0, 0, 0, np.deg2rad(3.0), 0, 0])
    st = ServoSettings.make(dof=6, feature=FeatureSpec("zn"), eps_v=1e-5, eps_t=400)
    target = make_target(st, camera, *render(scene, camera, seen), goal)
    return target, st, nadir(-0.095, 0.0, 0.25) @ pose_to_matrix([0, 0, 0, 0, np.deg2rad(1.0), 0])


def test_a_lone_6dof_task_with_an_imu_is_levelled(scene, camera):
    """The task matches the tilted image, tilted; with an IMU and the hold the camera is levelled
    and the task runs again without roll and pitch (logged); without the hold, or without an IMU,
    it ends tilted."""
    target, st, start = _tilted_target(scene, camera)
    out = {}
    for name, imu, level in (("hold", 0.0, LEVEL_PX), ("no hold", 0.0, None), ("no imu", None, LEVEL_PX)):
        robot = KinematicRobot(lambda M: render(scene, camera, M), start, imu=imu)
        out[name] = positioning_task(robot, target, st, "navigability", log=False, level_px=level)
        out[name].final_wMc = robot.true_pose()
    assert all(r.converged for r in out.values()), {k: r.reason for k, r in out.items()}
    assert _tilt_deg(out["hold"].final_wMc) < 0.2 and out["hold"].levelled.endswith(
        "levelled, the task again without roll and pitch")
    assert out["hold"].to_json()["levelled"] == out["hold"].levelled and out["hold"].dof == (0, 1, 2, 5)
    for name in ("no hold", "no imu"):
        assert _tilt_deg(out[name].final_wMc) > 2.5 and out[name].levelled is None, name


def test_an_imu_levels_a_mission_that_starts_tilted(scene, camera):
    """A robot that starts 3° tilted (a memory of nadir images, 6 DoF, the bootstrap and the lost
    check on): the odometry takes the start to be in the memory's attitude and holds the robot at
    its starting tilt; an IMU's gravity levels it."""
    first, second = nadir(-0.1, 0.0, 0.25), nadir(-0.095, 0.0, 0.25)
    mem = SensoryMemory([matrix_to_pose(first), matrix_to_pose(second)],
                        [render(scene, camera, M)[0] for M in (first, second)], {}, {})
    st = ServoSettings.make(dof=6, feature=FeatureSpec("zn"), eps_v=1e-5, eps_t=400, bootstrap=True)
    start = first @ pose_to_matrix([0, 0, 0, 0, np.deg2rad(3.0), 0])
    out = {}
    for imu in (None, 0.0):
        robot = KinematicRobot(lambda M: render(scene, camera, M), start, imu=imu)
        with pytest.warns(MissionWarning, match="without an (IMU|altimeter)"):  # it has no altimeter
            out[imu] = hybrid_servo_navigation(robot, mem, camera, st, truth=robot.true_pose, lost_ratio=0.99)
    assert out[0.0].completed and _tilt_deg(out[0.0].final_wMc) < 0.2, out[0.0].reason
    assert _tilt_deg(out[None].final_wMc) > 2.0


def test_a_6dof_navigation_across_dates_says_which_sensor_it_lacks(scene, camera):
    """With the bootstrap (the cross-date keys) a 6-DoF navigation warns of a robot without an IMU or
    an altimeter, naming the one it lacks and the keys that give it; with both, in 4 DoF, or without
    the holds it says nothing."""
    from servonav.navigation import unmeasured

    M = nadir(0.0, 0.0, 0.25)
    six, four = (0, 1, 2, 3, 4, 5), (0, 1, 2, 5)
    bare = unmeasured(KinematicRobot(lambda M: None, M), six)
    assert bare.startswith("servo.dof: ") and "an IMU" in bare and "an altimeter" in bare
    assert "fly --imu" in bare and "fly --altimeter" in bare
    imu = unmeasured(KinematicRobot(lambda M: None, M, imu=0.0), six)
    assert "an IMU" not in imu and "an altimeter" in imu and "imu_std_deg" not in imu
    assert "an altimeter" not in unmeasured(KinematicRobot(lambda M: None, M, altimeter=0.0), six)
    assert unmeasured(KinematicRobot(lambda M: None, M, imu=0.0, altimeter=0.0), six) is None
    assert unmeasured(KinematicRobot(lambda M: None, M), four) is None
    first = nadir(-0.1, 0.0, 0.25)
    mem = SensoryMemory([matrix_to_pose(first)], [render(scene, camera, first)[0]], {}, {})
    st = ServoSettings.make(dof=6, feature=FeatureSpec("zn"), eps_v=1e-5, eps_t=5, bootstrap=True)
    robot = KinematicRobot(lambda M: render(scene, camera, M), first, imu=0.0)
    with pytest.warns(MissionWarning, match="without an altimeter"):
        hybrid_servo_navigation(robot, mem, camera, st, lost_ratio=0.99)
    with warnings.catch_warnings():
        warnings.simplefilter("error", MissionWarning)
        for kw, level in (({"imu": 0.0, "altimeter": 0.0}, LEVEL_PX), ({}, None)):  # both; no holds
            robot = KinematicRobot(lambda M: render(scene, camera, M), first, **kw)
            hybrid_servo_navigation(robot, mem, camera, st, lost_ratio=0.99, level_px=level)


def test_the_imu_mission_key_gives_the_kinematic_robot_an_imu(tmp_path):
    from servonav.mission import MissionError, load_mission
    from servonav.pns import mission_robot, mission_world

    text = _demo_mission_text()
    p = tmp_path / "m.toml"
    for key, has in (("", False), ("imu_std_deg = 0.2\naltimeter_std_m = 0.1\n", True)):
        p.write_text(text.replace("[world]\n", "[world]\n" + key))
        m = load_mission(p)
        robot = mission_robot(m, mission_world(m), m.start)
        g = gravity_direction(robot)
        assert (g is not None) == has
        assert (altitude(robot) is not None) == has
        if has:
            assert np.degrees(np.arccos(np.clip(g @ (m.start[:3, :3].T @ [0, 0, -1.0]), -1, 1))) < 1.5
            assert abs(altitude(robot) - m.start[2, 3]) < 0.5
    for key in ("imu_std_deg", "altimeter_std_m"):
        p.write_text(text.replace("[world]\n", f"[world]\n{key} = -1\n"))
        with pytest.raises(MissionError, match=f"world.{key}"):
            load_mission(p)


def test_the_altimeter_reads_the_height_with_seeded_noise():
    """The altimeter's reading: the height, off by seeded noise drawn once per instant (read again
    before the robot moves on, the same: the noise does not depend on how often the code asks)."""
    M = nadir(0.0, 0.0, 0.25)
    assert KinematicRobot(lambda M: None, M, altimeter=0.0).altitude() == pytest.approx(0.25)
    a, b = (KinematicRobot(lambda M: None, M, altimeter=0.01, imu_seed=3).altitude() for _ in range(2))
    assert a == b and 0.0 < abs(a - 0.25) < 0.05
    robot = KinematicRobot(lambda M: None, M, altimeter=0.01, imu=0.01, imu_seed=3)
    first = (robot.altitude(), robot.gravity_direction())
    assert robot.altitude() == first[0] and np.array_equal(robot.gravity_direction(), first[1])  # one instant
    robot.command(np.zeros(6), 0.1)
    assert robot.altitude() != first[0] and not np.array_equal(robot.gravity_direction(), first[1])
    assert altitude(KinematicRobot(lambda M: None, M)) is None
    assert altitude(Odometry(KinematicRobot(lambda M: None, M, altimeter=0.0))) == pytest.approx(0.25)


def _high_target(scene, camera, dof):
    """A target image seen 1 cm higher (4 %) than its pose says, and a start 5 mm from it, 2 cm higher
    (in 6 DoF pitched 1°)."""
    goal = nadir(-0.1, 0.0, 0.25)
    st = ServoSettings.make(dof=dof, feature=FeatureSpec("zn"), eps_v=1e-5, eps_t=400)
    target = make_target(st, camera, *render(scene, camera, nadir(-0.1, 0.0, 0.26)), goal)
    pitch = np.deg2rad(1.0) if dof == 6 else 0.0
    return target, st, nadir(-0.095, 0.0, 0.27) @ pose_to_matrix([0, 0, 0, 0, pitch, 0])


@pytest.mark.parametrize("dof,imu", [(4, None), (6, 0.0), (6, None)])
def test_a_task_with_an_altimeter_is_brought_to_its_targets_height(scene, camera, dof, imu):
    """The task matches the image seen from higher up, higher up; with an altimeter and the hold the
    camera is brought to the target's height and the task runs without vz (logged); without the hold,
    or without an altimeter, it ends high. In 6 DoF with an IMU too the task is levelled first and
    servoes x, y and yaw only; without one, the 6-DoF task that converged off its height runs again,
    held."""
    target, st, start = _high_target(scene, camera, dof)
    out = {}
    runs = (("hold", 0.0, LEVEL_PX), ("no hold", 0.0, None), ("no altimeter", None, LEVEL_PX))
    for name, alt, level in runs:
        robot = KinematicRobot(lambda M: render(scene, camera, M), start, altimeter=alt, imu=imu)
        out[name] = positioning_task(robot, target, st, "navigability", log=False, level_px=level)
        out[name].final_wMc = robot.true_pose()
    assert all(r.converged for r in out.values()), {k: r.reason for k, r in out.items()}
    held = out["hold"]
    assert abs(held.final_wMc[2, 3] - 0.25) < 1e-3
    assert (held.levelled is not None and "levelled by the IMU" in held.levelled) == (imu is not None)
    assert "above the target's height: descended" in held.held_height
    assert held.to_json()["held_height"] == held.held_height and held.dof == (0, 1, 5)
    assert np.hypot(*(held.final_wMc[:2, 3] - [-0.1, 0.0])) < 2e-3 and _tilt_deg(held.final_wMc) < 0.2
    for name in ("no hold", "no altimeter"):
        assert 0.258 < out[name].final_wMc[2, 3] < 0.262 and out[name].held_height is None, name


def test_a_mission_with_an_altimeter_ends_at_the_goals_height(scene, camera):
    """Two memory images seen from 1 cm higher than their poses say (4 DoF), a start 2 cm higher: the
    navigation's hold brings the robot to the elements' height where it has an altimeter; without one
    it ends high."""
    first, second = nadir(-0.1, 0.0, 0.25), nadir(-0.095, 0.0, 0.25)
    seen = [M.copy() for M in (first, second)]
    for M in seen:
        M[2, 3] = 0.26
    mem = SensoryMemory([matrix_to_pose(first), matrix_to_pose(second)],
                        [render(scene, camera, M)[0] for M in seen], {}, {})
    st = ServoSettings.make(dof=4, feature=FeatureSpec("zn"), eps_v=1e-5, eps_t=400)
    out = {}
    for alt in (None, 0.0):
        robot = KinematicRobot(lambda M: render(scene, camera, M), nadir(-0.1, 0.0, 0.27), altimeter=alt)
        out[alt] = hybrid_servo_navigation(robot, mem, camera, st, truth=robot.true_pose, lost_ratio=None)
    assert out[0.0].completed and abs(out[0.0].final_wMc[2, 3] - 0.25) < 1e-3, out[0.0].reason
    assert [r for r in out[0.0].recoveries if "above the target's height" in r] == [
        "element 0: 0.02 m above the target's height: descended to it by the altimeter, the task without vz"]
    assert out[None].completed and 0.258 < out[None].final_wMc[2, 3] < 0.262


def test_the_quadrotors_altimeter_brings_it_to_the_elements_height():
    """The Bebop-like quadrotor (184 ms late images, gusts) with an altimeter: three memory images seen
    from 4 cm higher than their poses say (4 DoF, 1 m altitude), a start 8 cm high. The hold brings it
    to the elements' height, which its velocity lag and drift then leave by millimetres; without the
    altimeter it ends at the images' height, 4 cm high."""
    from servonav.camera import Camera
    from servonav.scene import PlanarScene
    from servonav.synth import aerial_texture
    from servonav.worlds.quadrotor import QuadrotorRobot
    from servonav.worlds.world import World

    scene = PlanarScene(aerial_texture(1024, 768, seed=5), (4.0, 3.0))
    camera = Camera(160, 120, 200.0, 200.0)
    poses = [nadir(-0.3 + 0.03 * k, 0.0, 1.0) for k in range(3)]
    seen = [M.copy() for M in poses]
    for M in seen:
        M[2, 3] = 1.04
    mem = SensoryMemory([matrix_to_pose(M) for M in poses], [render(scene, camera, M)[0] for M in seen],
                        {}, {})
    st = ServoSettings.make(dof=4, feature=FeatureSpec("gzn", 1.0), dt=1 / 30, eps_v=2e-3, eps_t=1500)
    start = poses[0].copy()
    start[2, 3] = 1.08
    z = {}
    for alt in (None, 0.0):
        robot = QuadrotorRobot(World(scene, camera, seed=2), start, wind_std=0.005, altimeter=alt)
        res = hybrid_servo_navigation(robot, mem, camera, st, switching="cost", truth=robot.true_pose,
                                      max_iterations=3000)
        assert res.completed, res.reason
        z[alt] = robot.true_pose()[2, 3]
        assert bool(res.recoveries) == (alt is not None)
    assert abs(z[0.0] - 1.0) < 0.015 and z[None] > 1.035


@pytest.mark.parametrize("robot, key, value", [
    ("kinematic", "wind_std", "0.01"), ("quadrotor", "reach_m", "0.5"),
    ("quadrotor", "tilt_limit_rad", "0.1"), ("mujoco-arm", "altimeter_std_m", "0.1"),
    ("mujoco-arm", "imu_std_deg", "0.2"),
    ("kinematic", "gimbal", "false"), ("quadrotor", "lighting", "{ambient = 0.5}")])
def test_a_world_key_the_robot_does_not_read_is_refused(tmp_path, robot, key, value):
    """A [world] key that the chosen robot would ignore is an error naming it, not silently nothing."""
    from servonav.mission import MissionError, load_mission

    p = tmp_path / "m.toml"
    p.write_text(_demo_mission_text().replace("[world]\n", f'[world]\nrobot = "{robot}"\n{key} = {value}\n'))
    with pytest.raises(MissionError, match=rf"world\.{key}.*does not read it"):
        load_mission(p)


def _demo_mission_text() -> str:
    from importlib.resources import files

    tex = files("servonav") / "data"
    return ((tex / "demo_quick.toml").read_text()
            .replace('texture = "demo.png"', f'texture = "{tex / "demo.png"}"')
            .replace('texture = "demo_newer.png"', f'texture = "{tex / "demo_newer.png"}"'))


def test_the_quadrotor_mission_keys_give_it_an_imu_and_an_altimeter(tmp_path):
    from servonav.mission import load_mission
    from servonav.pns import mission_robot, mission_world

    p = tmp_path / "m.toml"
    p.write_text(_demo_mission_text().replace(
        "[world]\n", '[world]\nrobot = "quadrotor"\nimu_std_deg = 0.0\naltimeter_std_m = 0.0\n'))
    m = load_mission(p)
    robot = mission_robot(m, mission_world(m), m.start)
    assert altitude(robot) == pytest.approx(m.start[2, 3])
    np.testing.assert_allclose(gravity_direction(robot), [0.0, 0.0, 1.0], atol=1e-9)  # stabilised nadir


def test_an_imu_alone_levels_a_6dof_task_before_it_and_keeps_its_tilts(scene, camera):
    """A nadir target, a start 5 mm off and rolled 2°, an IMU and no altimeter: the camera is levelled
    before the task (logged), which still servoes all six DoF (the height is the image's to set) and
    converges level; without the IMU the same start servoes out of its tilt, in more iterations."""
    goal = nadir(-0.1, 0.0, 0.25)
    st = ServoSettings.make(dof=6, feature=FeatureSpec("zn"), levels=3, eps_v=1e-5, eps_t=400)
    target = make_target(st, camera, *render(scene, camera, goal), goal)
    start = nadir(-0.095, 0.0, 0.25) @ pose_to_matrix([0, 0, 0, np.deg2rad(2.0), 0, 0])
    robot = KinematicRobot(lambda M: render(scene, camera, M), start, imu=0.0)
    res = positioning_task(robot, target, st, "navigability", log=True, level_px=LEVEL_PX)
    assert res.converged and res.dof == (0, 1, 2, 3, 4, 5)
    assert res.levelled and res.levelled.endswith("by the IMU, the task keeping them")
    assert _tilt_deg(robot.true_pose()) < 0.1
    plain = KinematicRobot(lambda M: render(scene, camera, M), start)
    alone = positioning_task(plain, target, st, "navigability", log=True, level_px=LEVEL_PX)
    assert alone.converged and alone.levelled is None and alone.iterations > res.iterations
