"""MuJoCo as the world: its renderer against ours, the UR5e eye-in-hand arm, the quadrotor.

Skipped, with the reason, where MuJoCo or its offscreen (EGL) rendering is missing."""

from __future__ import annotations

import numpy as np
import pytest

from servonav.camera import Camera
from servonav.geometry import integrate, nadir, pose_error, pose_to_matrix
from servonav.navigation import hybrid_servo_navigation
from servonav.render import render
from servonav.scene import PlanarScene
from servonav.servo import ServoSettings, make_target, positioning_task
from servonav.synth import aerial_texture
from servonav.worlds.mujoco_common import unavailable_reason

REASON = unavailable_reason()
pytestmark = [pytest.mark.mujoco, pytest.mark.skipif(REASON is not None, reason=str(REASON))]

CAM = Camera(160, 120, 200.0, 200.0)


def _arm_or_skip():
    from servonav.worlds import mujoco_arm

    try:
        mujoco_arm.ur5e_xml()
    except mujoco_arm.ArmUnavailable as exc:
        pytest.skip(str(exc))
    return mujoco_arm


@pytest.fixture(scope="module")
def bench() -> PlanarScene:
    """The thesis bench: a 1 m print of an aerial image."""
    return PlanarScene(aerial_texture(1000, 1000, seed=3), (1.0, 1.0))


def _plane_world(scene, camera, lighting=None):
    from servonav.worlds import mujoco_common as mc

    mujoco = mc.import_mujoco()
    spec = mujoco.MjSpec()
    mc.add_textured_plane(mujoco, spec, scene)
    mc.add_lighting(mujoco, spec, lighting or mc.Lighting())
    mc.set_camera_intrinsics(spec.worldbody.add_camera(name="eye"), camera)
    model = spec.compile()
    data = mujoco.MjData(model)
    mc.set_clip(model, 0.01, 10.0)
    renderer = mc.PlaneRenderer(mujoco, model, camera, "eye", scene.size_m)

    def view(wMc):
        q = np.zeros(4)
        mujoco.mju_mat2Quat(q, (wMc[:3, :3] @ mc.CV_FROM_GL).reshape(-1))
        model.cam_pos[0], model.cam_quat[0] = wMc[:3, 3], q
        mujoco.mj_forward(model, data)
        return renderer.render(data), renderer.segmentation_mask(data, 0), mc.camera_pose(data, 0)

    return view


def _corr(a, b, m):
    a, b = a[m] - a[m].mean(), b[m] - b[m].mean()
    return float(a @ b / np.linalg.norm(a) / np.linalg.norm(b))


@pytest.mark.parametrize("camera", [CAM, Camera(160, 120, 180.0, 220.0, 85.0, 55.0)])
def test_mujoco_images_match_our_renderer(bench, camera):
    """Same pose, same intrinsics: MuJoCo's image is ours up to its own sampling; masks agree."""
    view = _plane_world(bench, camera)
    for wMc in (nadir(0.1, 0.2, 0.15), nadir(-0.2, 0.1, 0.15, 0.5),
                pose_to_matrix([0.1, -0.1, 0.2, 3.0, 0.2, 0.1]), nadir(0.45, 0.4, 0.2)):
        (img, mask), seg, pose = view(wMc)
        ref, ref_mask = render(bench, camera, wMc)
        assert np.allclose(pose, wMc, atol=1e-9)
        assert (mask == seg).mean() > 0.99 and (mask == ref_mask).mean() > 0.99  # edges: ±1 pixel
        both = mask & ref_mask
        assert _corr(img, ref, both) > 0.99
        assert np.abs(img[both] - ref[both]).mean() < 3.0
        assert np.all(np.isnan(img[~mask]))


def test_lighting_is_configurable(bench):
    from servonav.worlds.mujoco_common import Lighting

    wMc = nadir(0.0, 0.0, 0.2)
    (bright, m1), _, _ = _plane_world(bench, CAM)(wMc)
    (dim, m2), _, _ = _plane_world(bench, CAM, Lighting.from_table({"ambient": 0.2, "diffuse": 0.3}))(wMc)
    ratio = np.nanmean(dim) / np.nanmean(bright)
    assert 0.45 < ratio < 0.55
    assert _corr(dim, bright, m1 & m2) > 0.99
    with pytest.raises(ValueError, match="lighting.colour"):
        Lighting.from_table({"colour": 1})
    with pytest.raises(ValueError, match="lighting.direction"):
        Lighting.from_table({"direction": [0, 0, 1]})


def test_arm_reaches_the_start_pose_and_holds_it(bench):
    ma = _arm_or_skip()
    goals = [nadir(-0.2, 0.0, 0.15), nadir(0.2, 0.0, 0.15)]
    arm = ma.MujocoArm(bench, CAM, goals[0], base=ma.base_for(goals))
    dpos, drot = pose_error(arm.true_pose(), goals[0])
    assert dpos < 1e-8 and np.all(drot < 1e-8)
    for _ in range(3):
        arm.command(np.zeros(6), 1.0)  # gravity is compensated: the arm stays put
    dpos, _ = pose_error(arm.true_pose(), goals[0])
    assert dpos < 1e-6 and arm.fault is None
    # a camera-frame twist moves the camera along its own axes (Jacobian + DLS + dynamics)
    start = arm.true_pose()
    twist = np.array([0.004, -0.002, 0.001, 0.0, 0.0, 0.02])
    for _ in range(3):
        arm.command(twist, 1.0)
    arm.command(np.zeros(6), 1.0)
    dpos, drot = pose_error(arm.true_pose(), integrate(start, twist, 3.0))
    assert dpos < 2e-4 and np.all(drot < 2e-3)
    with pytest.raises(ValueError, match="not reachable"):
        ma.MujocoArm(bench, CAM, nadir(0.0, 0.0, 0.15), base=np.array([0.0, -2.0, 0.0]))


def test_arm_positioning_task_4dof(bench):
    ma = _arm_or_skip()
    goal = nadir(0.0, 0.0, 0.15)
    st = ServoSettings.make(dof=4, eps_o=1e-4, eps_t=150)  # μrad would test MuJoCo's texture sampling
    target = make_target(st, CAM, *render(bench, CAM, goal), goal)
    arm = ma.MujocoArm(bench, CAM, nadir(0.006, -0.004, 0.158, 0.05), base=ma.base_for([goal]))
    res = positioning_task(arm, target, st, "evaluation", goal, arm.true_pose)
    assert res.converged, res.reason
    assert res.position_error < st.eps_d and res.iterations < 150


def _planned(path):
    """Load a mission file and plan it on our renderer: ``(mission, plan.json dict, memory)``."""
    from servonav.mission import load_mission
    from servonav.pns import plan_mission

    mission = load_mission(path)
    res, memory = plan_mission(mission)
    assert res.success and memory is not None, res.reason
    return mission, res.to_json(), memory


def test_thesis_bench_2dof_planned_memory(tmp_path):
    """The bench at 15 cm over the 1 m print (a 25 cm leg here; the 40 cm one is in
    benchmarks/bench_mujoco.py): memory planned by plan_mission on our renderer (virtual domain),
    navigation with robot = "mujoco-arm" through navigate_mission: within 5 mm of the last goal."""
    _arm_or_skip()
    from servonav.pns import navigate_mission
    from servonav.worlds.mujoco_missions import bench_mission

    mission, plan, memory = _planned(bench_mission(tmp_path, dof=2, distance=0.25))
    assert 0.006 <= plan["d_min_m"] <= 0.03  # the virtual 2-DoF domain at this scale (about 8 mm)
    assert plan["memory_size"] == len(memory) >= 0.25 / plan["d_min_m"]
    assert memory.goal_indices == [0, len(memory) - 1]
    res, out = navigate_mission(mission, memory)
    assert out["robot"] == "mujoco-arm" and res.completed, res.reason
    assert out["reached_goal"] and out["final_position_error_m"] < 0.005
    assert out["memory_updates"] == len(memory) - 1
    assert res.distance_travelled > 0.245


def test_bench_4dof_planned_memory(tmp_path):
    """4 DoF (vx vy vz wz), a 10 cm leg of the bench, the start 4 mm off in altitude."""
    _arm_or_skip()
    from servonav.pns import navigate_mission
    from servonav.worlds.mujoco_missions import bench_mission

    mission, plan, memory = _planned(bench_mission(tmp_path, dof=4, distance=0.1,
                                                   start_offset=(0.003, -0.002, 0.004)))
    assert plan["d_min_m"] > 0 and len(memory) >= 2
    res, out = navigate_mission(mission, memory)
    assert res.completed, res.reason
    assert out["reached_goal"] and out["final_position_error_m"] < 0.005


def test_6dof_task_ends_on_a_joint_limit(bench):
    """The thesis' 6-DoF mission stopped on an arm joint limit: the task must end with that reason."""
    ma = _arm_or_skip()
    goal = nadir(0.0, 0.0, 0.15, 0.4)  # the goal needs a 0.4 rad turn about the optical axis
    start = nadir(0.0, 0.0, 0.15)
    probe = ma.MujocoArm(bench, CAM, start)
    q3 = probe.joints[5]
    arm = ma.MujocoArm(bench, CAM, start, joint_limits={"wrist_3_joint": (q3 - 0.1, q3 + 0.1)})
    st = ServoSettings.make(dof=6)
    target = make_target(st, CAM, *render(bench, CAM, goal), goal)
    res = positioning_task(arm, target, st, "evaluation", goal, arm.true_pose)
    assert not res.converged
    assert res.reason == "robot fault: joint limit: wrist_3_joint"
    assert abs(arm.joints[5] - q3) <= 0.1 + 1e-3  # the simulator kept the joint in its range
    with pytest.raises(ValueError, match="unknown joint"):
        ma.MujocoArm(bench, CAM, start, joint_limits={"elbow": (0.0, 1.0)})


def test_drone_at_altitude_planned_two_goal_mission(tmp_path):
    """The quadrotor at 100 m over a 500 m scene, memory planned by plan_mission: the two-goal
    mission (goals 17.9 m apart) completes, the camera pipeline latency is measured (100 ms simulated
    delay on top)."""
    from servonav.pns import mission_robot, mission_world
    from servonav.worlds.mujoco_drone import MujocoDrone
    from servonav.worlds.mujoco_missions import drone_mission

    mission, plan, memory = _planned(drone_mission(tmp_path, goals_xy=((-8.0, 0.0), (8.0, 4.0))))
    assert plan["d_min_m"] >= 2.0 and plan["memory_size"] >= 3  # metres at 100 m altitude
    drone = mission_robot(mission, mission_world(mission), mission.start)
    assert isinstance(drone, MujocoDrone) and drone.latency_s == 0.1
    res = hybrid_servo_navigation(drone, memory, mission.camera, mission.settings,
                                  truth=drone.true_pose, goal_wMc=mission.goals[-1],
                                  max_iterations=mission.settings.eps_t * len(memory))
    assert res.completed, res.reason
    assert res.final_position_error < 10 * mission.settings.eps_d  # 0.5 m at 100 m altitude
    assert res.distance_travelled > 16.0
    lat = drone.latency()
    assert lat["frames"] == res.iterations and lat["pipeline_ms_median"] > 0
    assert lat["image_age_s"] > 0.1
    with pytest.raises(ValueError, match="looks down"):
        MujocoDrone(mission.scene, CAM, pose_to_matrix([0, 0, 30, 0, 0, 0]))


def test_body_fixed_drone_camera_tilts_with_the_attitude():
    """``gimbal = false``: the camera is fixed to the body, so while the vehicle accelerates its image
    is the ground seen from the tilted attitude (ours rendered there), no longer the gimballed nadir
    image; both coincide in hover. Servoing with it at altitude fails (the tilt shifts the image
    against the motion: 1 deg is 0.5 m at 30 m) and the task says so; the gimbal converges, and so
    does the fixed camera with ``derotate`` (frames warped to the level attitude)."""
    from servonav.worlds.mujoco_drone import MujocoDrone

    scene = PlanarScene(aerial_texture(1024, 1024, seed=5), (200.0, 200.0))
    start = nadir(1.0, -0.5, 30.5)
    drones = {g: MujocoDrone(scene, CAM, start, gimbal=g) for g in (True, False)}
    drones["derotated"] = MujocoDrone(scene, CAM, start, gimbal=False, derotate=True)
    hover = {g: d.image()[0] for g, d in drones.items()}
    m = np.isfinite(hover[True]) & np.isfinite(hover[False])
    assert np.abs(hover[True][m] - hover[False][m]).mean() < 1.0
    for d in drones.values():
        for _ in range(3):
            d.command(np.array([2.0, 0.0, 0.0, 0.0, 0.0, 0.0]), 0.1)  # 2 m/s east, from hover
    tilt = {g: np.degrees(np.arccos(-d.true_pose()[2, 2])) for g, d in drones.items()}
    assert tilt[True] < 1e-6 and tilt[False] > 3.0 and tilt["derotated"] == tilt[False]
    body = {g: d.data.qpos[:7].copy() for g, d in drones.items()}
    assert np.allclose(body[True], body[False], atol=1e-9)  # same flight, only the camera differs
    imgs = {g: d.image() for g, d in drones.items()}
    fixed, fixed_mask = imgs[False]
    both = fixed_mask & imgs[True][1]
    assert _corr(fixed, imgs[True][0], both) < 0.8  # the tilted view is another image
    ref, ref_mask = render(scene, CAM, drones[False].true_pose())
    assert _corr(fixed, ref, fixed_mask & ref_mask) > 0.98  # ... the one seen from the tilted pose
    level, level_mask = imgs["derotated"]
    assert 0.2 < level_mask.mean() < 0.95  # the tilted view covers part of the level one
    assert _corr(level, imgs[True][0], level_mask & imgs[True][1]) > 0.99
    goal = nadir(0.0, 0.0, 30.0)
    st = ServoSettings.make(dof=4, dt=0.2, eps_v=0.05, eps_d=0.02, eps_o=1e-3, eps_t=200)
    target = make_target(st, CAM, *render(scene, CAM, goal), goal)
    out = {}
    for g in (True, False, "derotated"):
        d = MujocoDrone(scene, CAM, start, gimbal=g is True, latency_s=0.1, derotate=g == "derotated")
        out[g] = positioning_task(d, target, st, "evaluation", goal, d.true_pose, log=False)
    assert out[True].converged and out[True].position_error < st.eps_d
    assert out["derotated"].converged and out["derotated"].position_error < st.eps_d
    assert not out[False].converged and out[False].reason.startswith("max iterations (eps_t)")
    assert out[False].iterations == st.eps_t and out[False].position_error > 10 * st.eps_d


def test_hybrid_plan_forked_after_rendering_fails_clearly(tmp_path):
    """EGL is not fork-safe: a hybrid domain whose workers are forked from a process that already
    renders (this one) must end with a clear MissionError, not hang."""
    _arm_or_skip()
    from servonav.mission import MissionError, load_mission
    from servonav.pns import plan_mission
    from servonav.worlds.mujoco_missions import bench_mission

    _plane_world(PlanarScene(aerial_texture(64, 64, seed=1), (1.0, 1.0)), CAM)  # a context here
    path = bench_mission(tmp_path, dof=2, distance=0.05, domain="hybrid", delta=0.004)
    path.write_text(path.read_text().replace("delta = 0.004", "delta = 0.004\nworkers = 2"))
    with pytest.raises(MissionError, match="world.robot: .*forked.*workers = 1"):
        plan_mission(load_mission(path))


def _servonav(*args: str):
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-m", "servonav.cli", *args], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr
    return r


@pytest.mark.parametrize("robot", ["mujoco-arm", "mujoco-drone"])
def test_plan_then_navigate_on_the_command_line(tmp_path, robot):
    """``servonav plan`` then ``servonav navigate`` on a short mission whose [world] robot is MuJoCo's."""
    import json

    from servonav.worlds.mujoco_missions import bench_mission, drone_mission

    if robot == "mujoco-arm":
        _arm_or_skip()
        mission = bench_mission(tmp_path, dof=2, distance=0.1, delta=0.004)
        tol = 0.005
    else:
        mission = drone_mission(tmp_path, goals_xy=((-4.0, 0.0), (4.0, 2.0)))
        tol = 0.5
    _servonav("plan", str(mission), "--out", str(tmp_path / "plan"))
    plan = json.loads((tmp_path / "plan" / "plan.json").read_text())
    assert plan["success"] and plan["memory_size"] >= 2
    _servonav("navigate", str(mission), "--memory", str(tmp_path / "plan" / "memory"),
              "--out", str(tmp_path / "nav"))
    nav = json.loads((tmp_path / "nav" / "navigation.json").read_text())
    assert nav["robot"] == robot and nav["memory_size"] == plan["memory_size"]
    assert nav["goal_tolerance_m"] == pytest.approx(tol)
    assert nav["reached_goal"] is True, nav["reason"]
    assert nav["final_position_error_m"] < tol
    assert len(nav["trajectory"]) == nav["iterations"] + 1


def test_factory_builds_mujoco_robots(tmp_path):
    import cv2

    from servonav.mission import MissionError, load_mission
    from servonav.pns import mission_robot, mission_world

    cv2.imwrite(str(tmp_path / "print.png"), aerial_texture(400, 400, seed=2))
    base = """[scene]\ntexture = "print.png"\nsize_m = [1.0, 1.0]\n[camera]\nwidth = 160\nheight = 120
fx = 200.0\nfy = 200.0\n[[goals]]\npose = [-0.1, 0.0, 0.15, 3.141592653589793, 0.0, 0.0]
[[goals]]\npose = [0.1, 0.0, 0.15, 3.141592653589793, 0.0, 0.0]\n"""
    drone = tmp_path / "drone.toml"
    drone.write_text(base + '[world]\nrobot = "mujoco-drone"\nlighting = {ambient = 0.5, diffuse = 0.5}\n')
    m = load_mission(drone)
    robot = mission_robot(m, mission_world(m), m.goals[0])
    img, mask = robot.image()
    assert img.shape == (120, 160) and mask.all()
    assert robot.gimbal and not robot.derotate
    fixed = tmp_path / "fixed.toml"
    fixed.write_text(base + '[world]\nrobot = "mujoco-drone"\ngimbal = false\nderotate = true\n'
                     'imu_std_deg = 0.0\naltimeter_std_m = 0.0\n')
    m = load_mission(fixed)
    robot = mission_robot(m, mission_world(m), m.goals[0])
    assert not robot.gimbal and robot.derotate and robot.image()[1].all()  # level in hover
    assert robot.altitude() == pytest.approx(0.15, abs=1e-3)  # its altimeter: the camera's height
    assert np.degrees(np.arccos(np.clip(robot.gravity_direction()[2], -1, 1))) < 1.0  # and IMU: hover
    bad = tmp_path / "bad.toml"
    bad.write_text(base + '[world]\nrobot = "mujoco-drone"\nlighting = {shine = 1.0}\n')
    with pytest.raises(MissionError, match="world.lighting.shine"):  # refused before any work
        load_mission(bad)
    ma = _arm_or_skip()
    arm_file = tmp_path / "arm.toml"
    arm_file.write_text(base + '[world]\nrobot = "mujoco-arm"\n')
    m = load_mission(arm_file)
    arm = mission_robot(m, mission_world(m), m.goals[0])
    assert isinstance(arm, ma.MujocoArm)
    assert pose_error(arm.true_pose(), m.goals[0])[0] < 1e-8


def test_mujoco_frames_get_every_effect_of_the_world():
    """The MuJoCo robots' frames get the world's own effects (the renderer's): an occluder painted where
    it stands on the ground, optical blur, dropped frames; none of them is left out."""
    import cv2

    from servonav.worlds.mujoco_drone import MujocoDrone
    from servonav.worlds.world import Occluder, World

    scene = PlanarScene(aerial_texture(400, 400, seed=2), (1.0, 1.0))
    wMc = nadir(0.0, 0.0, 0.25)

    def frame(world: World):
        return MujocoDrone(scene, CAM, wMc, world=world).image()

    plain, _ = frame(World(scene, CAM))
    occ = Occluder((0.04, 0.04), (0.0, 0.0), (0.0, 0.0), value=255.0)  # 32 px at the image centre
    seen, _ = frame(World(scene, CAM, occluders=[occ]))
    assert np.all(seen[60 - 12:60 + 12, 80 - 12:80 + 12] == 255.0)
    assert np.array_equal(seen[:, :40], plain[:, :40])  # elsewhere the same frame
    blurred, _ = frame(World(scene, CAM, blur_sigma=2.0))
    assert not np.array_equal(blurred, plain)
    assert np.allclose(blurred, cv2.GaussianBlur(plain, (0, 0), 2.0), atol=1e-3)  # mask: all the print
    lossy = World(scene, CAM, drop_rate=0.5, seed=1)
    robot = MujocoDrone(scene, CAM, wMc, world=lossy)
    frames = [robot.image() for _ in range(20)]
    assert lossy.dropped == sum(f is None for f in frames) and 3 <= lossy.dropped <= 17
