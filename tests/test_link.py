"""The robot link over real sockets on 127.0.0.1: MAVLink velocity setpoints (pymavlink) out, framed
images in, the simulated quadrotor at the other end at the camera rate. A short mission completes;
a dropped link ends the mission with a stated reason within the timeout."""

from __future__ import annotations

import time

import numpy as np
import pytest

from servonav.camera import Camera
from servonav.features import FeatureSpec
from servonav.geometry import nadir, pose_error
from servonav.navigation import hybrid_servo_navigation
from servonav.outcome import Outcome
from servonav.scene import PlanarScene
from servonav.servo import ServoSettings
from servonav.synth import aerial_texture
from servonav.worlds.quadrotor import QuadrotorRobot
from servonav.worlds.world import World

pytest.importorskip("pymavlink")
from test_navigation import line_memory  # noqa: E402

from servonav.link import LinkRobot, VehicleSim, body_to_camera, camera_to_body  # noqa: E402

RATE_HZ = 60.0
DT = 1.0 / 30.0  # robot seconds per camera period (a 30 Hz camera, simulated 2x faster than real time)


@pytest.fixture(scope="module")
def setup():
    scene = PlanarScene(aerial_texture(800, 600, seed=5), (4.0, 3.0))
    camera = Camera(80, 60, 100.0, 100.0)
    spec = FeatureSpec("zn")
    mem, poses = line_memory(scene, camera, spec, n=4, step=0.05, z=1.0, x0=-0.1)
    st = ServoSettings.make(dof=4, feature=spec, gain=1.0, dt=DT, eps_v=5e-3, eps_t=600)
    return scene, camera, mem, poses, st


def _fly(setup, drop_after=None, drop="close", timeout_s=5.0):
    scene, camera, mem, poses, st = setup
    start = nadir(-0.08, 0.015, 1.0)
    drone = QuadrotorRobot(World(scene, camera, seed=2), start, latency_s=0.0, latency_std_s=0.0)
    sim = VehicleSim(drone, DT, RATE_HZ, drop_after=drop_after, drop=drop).start()
    link = LinkRobot(sim.mavlink_address, sim.image_address, camera.shape, timeout_s=timeout_s)
    t0 = time.monotonic()
    try:
        res = hybrid_servo_navigation(link, mem, camera, st, switching="cost", max_iterations=2000)
    finally:
        wall = time.monotonic() - t0
        sim.stop()
        sim.join(5.0)
        link.close()
    return res, sim, link, drone, wall, poses


def test_camera_body_mapping_round_trips():
    u = np.array([0.1, -0.2, 0.3, 0.0, 0.0, 0.05])
    np.testing.assert_allclose(body_to_camera(*camera_to_body(u)), u)
    assert camera_to_body([0.0, -1.0, 0, 0, 0, 0])[:2] == (1.0, 0.0)  # image up = body forward


def test_mission_over_mavlink_and_a_tcp_image_stream(setup):
    res, sim, link, drone, wall, poses = _fly(setup)
    assert res.completed, res.reason
    dpos, _ = pose_error(drone.true_pose(), poses[-1])
    assert dpos < 0.02  # metres, at 1 m altitude over a 4 x 3 m print
    assert sim.error is None and not sim.thread.is_alive()
    assert res.iterations - 1 <= link.commands <= res.iterations  # the converged iteration sends none
    assert sim.setpoints >= 0.9 * link.commands
    rate = link.frames / wall  # printed, not asserted: wall-clock rates belong to benchmarks
    assert link.frames >= link.commands  # the vehicle streams at its camera rate, not in lock-step
    print(f"link: {res.iterations} iterations, {link.frames} frames ({link.skipped} skipped), "
          f"{sim.setpoints} setpoints, {sim.hover_periods} hover periods, {rate:.1f} frames/s, "
          f"final error {dpos * 1e3:.1f} mm, {wall:.1f} s")


@pytest.mark.parametrize("drop, words", [("close", "closed by the vehicle"),
                                         ("silent", "no image for 0.5 s")])
def test_dropped_link_ends_the_mission_with_a_reason(setup, drop, words):
    res, sim, link, drone, wall, _ = _fly(setup, drop_after=25, drop=drop, timeout_s=0.5)
    assert not res.completed and res.outcome is Outcome.FAULT
    assert "link lost" in res.reason and words in res.reason, res.reason
    assert link.frames <= 25 and wall < 10.0


def _free_port(kind: int) -> int:
    import socket

    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_fly_and_vehicle_commands_over_loopback(tmp_path, capsys):
    """``servonav vehicle`` (kinematic [world] robot) and ``servonav fly`` on one planned memory."""
    import json
    import socket
    import threading

    from test_geo import MISSION, MODEL_BOX, place, write_geotiff

    from servonav.cli import main

    tex = place(aerial_texture(800, 640, seed=11), MODEL_BOX, 0.25)
    write_geotiff(tmp_path / "model.tif", tex, MODEL_BOX)
    goals = ("[[goals]]\neasting = 620090.0\nnorthing = 3350080.0\naltitude_m = 50.0\n"
             "[[goals]]\neasting = 620102.0\nnorthing = 3350080.0\naltitude_m = 50.0\n"
             "[start]\neasting = 620091.0\nnorthing = 3350079.0\naltitude_m = 50.0\n")
    world = "[world]\naltimeter_std_m = 0.0\n"  # the vehicle's autopilot streams its height
    (tmp_path / "m.toml").write_text(MISSION.format(world=world, goals=goals))
    assert main(["plan", str(tmp_path / "m.toml"), "--out", str(tmp_path / "plan")]) == 0
    mav, img = _free_port(socket.SOCK_DGRAM), _free_port(socket.SOCK_STREAM)
    codes = {}
    vehicle = threading.Thread(target=lambda: codes.update(v=main([
        "vehicle", str(tmp_path / "m.toml"), "--mavlink-port", str(mav), "--image-port", str(img),
        "--rate", "100", "--wait", "10", "--seconds", "30", "--out", str(tmp_path / "veh")])))
    vehicle.start()
    time.sleep(0.3)
    codes["f"] = main(["fly", str(tmp_path / "m.toml"), "--memory", str(tmp_path / "plan" / "memory"),
                       "--mavlink", f"udpout:127.0.0.1:{mav}", "--images", f"127.0.0.1:{img}",
                       "--timeout", "5", "--altimeter", "--out", str(tmp_path / "fly")])
    vehicle.join(40)
    assert codes == {"f": 0, "v": 0}
    fly = json.loads((tmp_path / "fly" / "navigation.json").read_text())
    veh = json.loads((tmp_path / "veh" / "vehicle.json").read_text())
    assert fly["completed"], fly["reason"]
    assert fly["ground_truth"] is False and fly["link"]["fault"] is None
    assert fly["link"]["altimeter"] is True and fly["link"]["telemetry"]["GLOBAL_POSITION_INT"] > 0
    assert fly["link"]["imu"] is False and fly["link"]["telemetry"]["ATTITUDE"] == 0  # no IMU in [world]
    goal = np.array(fly["memory_poses"][-1][:3])
    assert np.linalg.norm(np.array(veh["final_pose"][:3]) - goal) < 0.5  # metres at 50 m
    assert veh["setpoints"] >= 0.9 * fly["link"]["commands"]
    assert veh["telemetry"] == ["GLOBAL_POSITION_INT"]  # the [world] robot's altimeter, no IMU
    assert main(["fly", str(tmp_path / "m.toml"), "--memory", str(tmp_path / "plan" / "memory"),
                 "--mavlink", f"udpout:127.0.0.1:{mav}", "--images", "127.0.0.1:x",
                 "--out", str(tmp_path / "f2")]) == 2
    assert "--images" in capsys.readouterr().err
    with pytest.raises(SystemExit) as refused:  # the option's type: refused while parsing, exit 2
        main(["fly", str(tmp_path / "m.toml"), "--memory", str(tmp_path / "plan" / "memory"),
              "--mavlink", f"udpout:127.0.0.1:{mav}", "--images", f"127.0.0.1:{img}",
              "--altimeter", "--home-height", "nan", "--out", str(tmp_path / "f3")])
    assert refused.value.code == 2 and "--home-height" in capsys.readouterr().err


def test_attitude_to_gravity_under_the_camera_mount():
    from servonav.link import attitude_to_gravity, gravity_to_attitude

    level = attitude_to_gravity(0.0, 0.0)
    np.testing.assert_allclose(level, [0.0, 0.0, 1.0], atol=1e-12)  # level: along the optical axis
    assert attitude_to_gravity(0.0, 0.1)[1] > 0  # nose up: gravity towards the body's back, image down
    assert attitude_to_gravity(0.1, 0.0)[0] > 0  # right wing down: gravity towards the body's right
    for roll, pitch in ((0.1, -0.05), (-0.3, 0.2)):
        np.testing.assert_allclose(gravity_to_attitude(attitude_to_gravity(roll, pitch)), (roll, pitch))


def _high_memory(scene, camera):
    """Two memory images seen from 1 cm higher than their poses say (4 DoF: a height error the servo
    keeps): test_attitude_hold's mission."""
    from servonav.geometry import matrix_to_pose
    from servonav.memory import SensoryMemory
    from servonav.render import render

    poses = [nadir(-0.1, 0.0, 0.25), nadir(-0.095, 0.0, 0.25)]
    seen = [M.copy() for M in poses]
    for M in seen:
        M[2, 3] = 0.26
    return SensoryMemory([matrix_to_pose(M) for M in poses], [render(scene, camera, M)[0] for M in seen],
                         {}, {})


@pytest.mark.parametrize("sensors", ["altimeter", "imu + altimeter", "none asked", "none sent"])
def test_the_vehicles_telemetry_is_the_navigations_altimeter(scene, camera, sensors):
    """A kinematic vehicle behind the link whose autopilot streams its height (and attitude), a start
    2 cm above memory images seen from 1 cm higher than their poses: asked to, the ground reads the
    height from GLOBAL_POSITION_INT and the navigation's hold brings the vehicle to the elements'
    height; not asked to, or with a vehicle that sends no altitude, it ends high."""
    from servonav.render import render
    from servonav.worlds.kinematic import KinematicRobot

    mem = _high_memory(scene, camera)
    st = ServoSettings.make(dof=4, feature=FeatureSpec("zn"), eps_v=1e-5, eps_t=400)
    sent = sensors != "none sent"
    robot = KinematicRobot(lambda M: render(scene, camera, M), nadir(-0.1, 0.0, 0.27),
                           altimeter=0.0 if sent else None, imu=0.0 if sent else None)
    sim = VehicleSim(robot, st.dt, 400.0).start()
    asked = sensors != "none asked"
    link = LinkRobot(sim.mavlink_address, sim.image_address, camera.shape, timeout_s=5.0,
                     altimeter=asked, home_height_m=0.0, imu=sensors == "imu + altimeter")
    try:
        res = hybrid_servo_navigation(link, mem, camera, st, lost_ratio=None, max_iterations=400)
        reading, gravity = link.altitude(), link.gravity_direction()
    finally:
        sim.stop()
        sim.join(5.0)
        link.close()
    z = robot.true_pose()[2, 3]
    assert res.completed, res.reason
    assert (link.telemetry["GLOBAL_POSITION_INT"] > 0) == sent
    if asked and sent:
        assert abs(z - 0.25) < 1e-3 and reading == pytest.approx(z, abs=1e-3)
        assert any("descended to it by the altimeter" in r for r in res.recoveries), res.recoveries
    else:
        assert 0.258 < z < 0.262 and reading is None and not res.recoveries
    if sensors == "imu + altimeter":
        np.testing.assert_allclose(gravity, robot.gravity_direction(), atol=1e-6)
    else:
        assert gravity is None


def test_telemetry_older_than_the_timeout_counts_as_none(scene, camera):
    from servonav.render import render
    from servonav.worlds.kinematic import KinematicRobot

    robot = KinematicRobot(lambda M: render(scene, camera, M), nadir(0.0, 0.0, 0.25), altimeter=0.0)
    sim = VehicleSim(robot, 0.1, 100.0).start()
    link = LinkRobot(sim.mavlink_address, sim.image_address, camera.shape, timeout_s=0.3, altimeter=True)
    try:
        for _ in range(5):
            assert link.image() is not None
            link.command(np.zeros(6), 0.1)
        time.sleep(0.05)
        assert link.altitude() == pytest.approx(0.25, abs=1e-3)
        sim.stop()
        sim.join(5.0)
        # read what it sent before it stopped (a message after the last read above would otherwise be
        # stamped when first read, 0.4 s late: the navigation reads the link every frame)
        link.altitude()
        time.sleep(0.4)
        assert link.altitude() is None  # the vehicle went silent: no reading, not the last one
    finally:
        sim.stop()
        link.close()
