"""Navigation stage: memory access + hybrid servo navigation on straight-line memories."""

from __future__ import annotations

import numpy as np
import pytest

from servonav.camera import Camera
from servonav.features import FeatureSpec
from servonav.geometry import matrix_to_pose, nadir, pose_to_matrix
from servonav.memory import SensoryMemory, camera_sensor, feature_info
from servonav.navigation import hybrid_servo_navigation
from servonav.outcome import Outcome
from servonav.render import render
from servonav.scene import PlanarScene
from servonav.servo import ServoSettings
from servonav.synth import aerial_texture
from servonav.worlds.kinematic import KinematicRobot
from servonav.worlds.quadrotor import QuadrotorRobot
from servonav.worlds.world import Occluder, World


def line_memory(scene, camera, spec, n=11, step=0.01, z=0.25, x0=-0.05):
    """Images rendered from the model every ``step`` m along +X (below the convergence domain)."""
    poses = [nadir(x0 + step * i, 0.0, z) for i in range(n)]
    imgs = [render(scene, camera, p)[0] for p in poses]
    mem = SensoryMemory([matrix_to_pose(p) for p in poses], imgs, camera_sensor(camera), feature_info(spec))
    return mem, poses


def navigate(world, mem, poses, camera, settings, start=None, switching="velocity", **kw):
    robot = KinematicRobot(world.view, poses[0] if start is None else start, sense=world.frame,
                           **kw)
    res = hybrid_servo_navigation(robot, mem, camera, settings, switching=switching,
                                  truth=robot.true_pose, goal_wMc=poses[-1], max_iterations=4000)
    return res


@pytest.mark.parametrize("dof", [2, 4, 6])
def test_world_equal_model_reaches_goal_within_eps_d(scene, camera, dof):
    spec = FeatureSpec("zn")
    mem, poses = line_memory(scene, camera, spec)
    st = ServoSettings.make(dof=dof, feature=spec, eps_o=1e-3)
    start = poses[0] @ pose_to_matrix([0.003, -0.002, 0.0, 0, 0, 0])
    res = navigate(World(scene, camera), mem, poses, camera, st, start=start)
    assert res.completed and res.outcome is Outcome.COMPLETED, res.reason
    assert res.memory_updates == len(mem) - 1
    assert res.final_position_error < st.eps_d
    assert len(res.costs) == len(res.velocity_norms) == len(res.memory_index) == res.iterations
    assert res.memory_index[-1] == len(mem) - 1 and sorted(res.memory_index) == res.memory_index
    assert res.distance_travelled >= 0.1 - 1e-3  # at least the straight line
    d = res.to_json()
    for key in ("reached_goal", "final_pose", "final_position_error_m", "memory_updates", "iterations",
                "trajectory", "seconds", "reason", "costs", "velocity_norms", "memory_index",
                "switch_iterations", "memory_poses", "distance_travelled_m", "switching", "outcome"):
        assert key in d


def test_navigation_needs_no_ground_truth(scene, camera):
    """A robot without true_pose: the navigation stage only reads images."""
    spec = FeatureSpec("zn")
    mem, poses = line_memory(scene, camera, spec, n=5)
    world = World(scene, camera)

    class Blind:
        def __init__(self):
            self._r = KinematicRobot(world.view, poses[0])

        def image(self):
            return self._r.image()

        def command(self, u, dt):
            self._r.command(u, dt)

    b = Blind()
    res = hybrid_servo_navigation(b, mem, camera, ServoSettings.make(dof=2, feature=spec))
    assert res.completed and res.trajectory == [] and res.final_position_error is None
    assert np.linalg.norm(b._r.wMc[:3, 3] - poses[-1][:3, 3]) < 5e-4


CHANGED = dict(gain=1.3, offset=-20.0, gamma=0.8, noise_std=3.0, blur_sigma=0.8, seed=1)


def test_changed_world_zn_gzn_reach_luminance_degrades(scene, camera):
    """Thesis ch. 3.3 measured: illumination change + noise + blur (4 DoF)."""
    errors = {}
    for kind in ("luminance", "zn", "gzn"):
        spec = FeatureSpec(kind, 1.0)
        mem, poses = line_memory(scene, camera, spec)
        st = ServoSettings.make(dof=4, feature=spec, eps_o=1e-3)
        res = navigate(World(scene, camera, **CHANGED), mem, poses, camera, st)
        errors[kind] = res.final_position_error
        if kind != "luminance":
            assert res.completed, (kind, res.reason)
            assert res.final_position_error < st.eps_d, (kind, res.final_position_error)
    assert errors["luminance"] > 5e-4  # beyond ε_d: the plain luminance is biased by the lighting
    assert errors["luminance"] > 5 * max(errors["zn"], errors["gzn"]), errors


def test_outdated_mesh_is_a_measured_outcome(camera):
    """Model from one survey, world from a changed one, sparse memory: it ends, with a reason."""
    old = PlanarScene(aerial_texture(640, 480, seed=3), (0.8, 0.6))
    new = PlanarScene(aerial_texture(640, 480, seed=3, newer=True), (0.8, 0.6))
    spec = FeatureSpec("zn")
    mem, poses = line_memory(old, camera, spec, n=9, step=0.03, x0=-0.12)
    st = ServoSettings.make(dof=2, feature=spec, eps_t=300)
    res = navigate(World(new, camera), mem, poses, camera, st)
    # measured: ZN completes the memory 0.109 m from the last goal (beyond 10 eps_d = 5 mm): a false
    # completion the lost check does not see; the field profile's tests cover this world
    assert res.outcome is Outcome.COMPLETED and res.memory_updates == 8, res.reason
    assert 0.09 < res.final_position_error < 0.13
    assert res.reason and res.iterations > 0
    # The robot moved along the path (+X) from the first element, at least halfway to the last one:
    start, final = np.asarray(res.trajectory[0]), np.asarray(res.trajectory[-1])
    assert np.allclose(start[:3], poses[0][:3, 3])
    assert final[0] - start[0] > 0.5 * (poses[-1][0, 3] - poses[0][0, 3])
    assert res.distance_travelled >= np.linalg.norm(final[:3] - start[:3]) - 1e-9
    assert res.memory_updates >= 4 and res.memory_index == sorted(res.memory_index)
    # ... and the reported error is the true distance of the final pose to the last goal.
    assert np.isclose(res.final_position_error, np.linalg.norm(final[:3] - poses[-1][:3, 3]))


def test_drops_and_pedestrian_still_complete(scene, camera):
    spec = FeatureSpec("zn")
    mem, poses = line_memory(scene, camera, spec)
    st = ServoSettings.make(dof=2, feature=spec)
    ped = Occluder((0.02, 0.04), (-0.08, 0.0), (0.001, 0.0), value=30.0)
    world = World(scene, camera, drop_rate=0.3, occluders=[ped], seed=4)
    res = navigate(world, mem, poses, camera, st)
    assert world.dropped > 0
    assert res.completed, res.reason
    assert res.final_position_error < 10 * st.eps_d


def test_six_dof_joint_limit_is_a_clear_outcome(scene, camera):
    """The thesis' 6-DoF mission ended on an arm joint limit: same here with a narrow wrist range."""
    spec = FeatureSpec("zn")
    mem, poses = line_memory(scene, camera, spec)
    st = ServoSettings.make(dof=6, feature=spec, eps_o=1e-3)
    start = poses[0] @ pose_to_matrix([0.003, -0.002, 0.0, 0, 0, 0])
    res = navigate(World(scene, camera), mem, poses, camera, st, start=start, tilt_limit=0.02)
    assert not res.completed and res.outcome is Outcome.FAULT
    assert "joint limit" in res.reason


@pytest.mark.parametrize("switching", ["cost", "blend"])
def test_lookahead_switching_keeps_moving_and_is_faster(scene, camera, switching):
    spec = FeatureSpec("zn")
    mem, poses = line_memory(scene, camera, spec)
    st = ServoSettings.make(dof=2, feature=spec)
    base = navigate(World(scene, camera), mem, poses, camera, st)
    res = navigate(World(scene, camera), mem, poses, camera, st, switching=switching)
    assert base.completed and res.completed, res.reason
    assert res.final_position_error < st.eps_d
    assert res.iterations < base.iterations
    # at the switches the thesis criterion has |u| < eps_v; the look-ahead never stops the robot
    at = [i - 1 for i in res.switch_iterations[1:]]  # (the first: the robot starts on element 0)
    assert min(res.velocity_norms[i] for i in at) > 5 * st.eps_v


def test_error_switching_needs_eps_e(scene, camera):
    spec = FeatureSpec("gzn")
    mem, poses = line_memory(scene, camera, spec, n=3)
    robot = KinematicRobot(World(scene, camera).view, poses[0])
    with pytest.raises(ValueError, match="eps_e"):
        hybrid_servo_navigation(robot, mem, camera, ServoSettings.make(feature=spec), switching="error")


def test_quadrotor_with_latency_and_gusts_completes():
    """Bebop-like drone (Eq. 3.7, 184 ms latency, gusts) over a 4 x 3 m print at 1 m altitude."""
    scene = PlanarScene(aerial_texture(1024, 768, seed=5), (4.0, 3.0))
    camera = Camera(160, 120, 200.0, 200.0)
    spec = FeatureSpec("gzn", 1.0)
    mem, poses = line_memory(scene, camera, spec, n=21, step=0.03, z=1.0, x0=-0.3)
    st = ServoSettings.make(dof=4, feature=spec, gain=1.0, dt=1 / 30, eps_v=2e-3, eps_t=1500)
    robot = QuadrotorRobot(World(scene, camera, seed=2), poses[0], wind_std=0.005)
    res = hybrid_servo_navigation(robot, mem, camera, st, switching="cost", truth=robot.true_pose,
                                  goal_wMc=poses[-1], max_iterations=6000)
    assert robot.history is not None and 0.15 < robot.last_latency < 0.22
    assert res.completed, res.reason
    assert res.final_position_error < 5e-3  # 10 ε_d


@pytest.mark.parametrize("start", [(0.2, 0.15), (-0.25, 0.15)])
def test_lost_robot_is_reported_not_a_false_completion(scene, camera, start):
    """Far from the path, ‖u‖ < ε_v fires in false minima: the thesis switching alone "completes" the
    memory 0.2-0.3 m from the goal; the lost check ends the mission as lost instead."""
    poses = [nadir(-0.05 + 0.01 * k, 0.0, 0.25) for k in range(6)]
    mem = SensoryMemory([matrix_to_pose(M) for M in poses],
                        [render(scene, camera, M)[0] for M in poses], {}, {})
    st = ServoSettings.make(dof=2, feature=FeatureSpec("zn"))
    outcome = {}
    for lost_ratio in (None, 0.8):
        robot = KinematicRobot(lambda M: render(scene, camera, M), nadir(*start, 0.25))
        outcome[lost_ratio] = hybrid_servo_navigation(robot, mem, camera, st, truth=robot.true_pose,
                                                      goal_wMc=poses[-1], lost_ratio=lost_ratio)
    assert outcome[None].completed and outcome[None].final_position_error > 0.1  # the false completion
    lost = outcome[0.8]
    assert not lost.completed and lost.outcome is Outcome.LOST and "lost" in lost.reason
    assert max(r for r in lost.neighbour_ratios if r is not None) > 0.8


def test_memory_access_is_a_plug_in(scene, camera):
    """A criterion object of one's own plugs into the navigation stage (here: switch once the cost
    falls under a quarter of its first value on the element), and the named ones are objects too."""
    from servonav.navigation import ErrorSwitch, LookAheadSwitch, VelocitySwitch, memory_access

    assert memory_access("velocity") == VelocitySwitch() and memory_access("blend").name == "blend"
    assert memory_access("error", 0.01) == ErrorSwitch(0.01) and LookAheadSwitch().name == "cost"

    class QuarterCost:
        name, lost_check = "quarter", False

        def task(self, cur, nxt, settings, tap):
            first = []

            def stop(k, c, u):
                first.append(c)
                return "quarter of the first cost" if c < 0.25 * first[0] else None

            return None, stop

    spec = FeatureSpec("zn")
    mem, poses = line_memory(scene, camera, spec, n=6)
    st = ServoSettings.make(dof=2, feature=spec)
    res = navigate(World(scene, camera), mem, poses, camera, st, switching=QuarterCost())
    base = navigate(World(scene, camera), mem, poses, camera, st)
    assert res.completed and res.switching == "quarter" and res.memory_updates == len(mem) - 1
    assert res.iterations < base.iterations
    assert res.final_position_error < 10 * st.eps_d


def test_the_cross_date_hint_names_only_the_keys_a_lost_mission_lacks():
    import dataclasses

    from servonav.apps import cross_date_hint, length_text
    from servonav.features import FeatureSpec
    from servonav.mission import PlanningTable
    from servonav.outcome import Outcome
    from servonav.servo import ServoSettings

    plain, table = ServoSettings(), PlanningTable()
    hint = cross_date_hint(Outcome.LOST, plain, table)
    assert all(k in hint for k in ("feature", "levels", "bootstrap", "final_registration", "domain_ratio"))
    assert hint.endswith("then plan again")
    assert cross_date_hint(Outcome.COMPLETED, plain, table) is None
    assert cross_date_hint(Outcome.STALLED, plain, table) is None
    mind = dataclasses.replace(plain, feature=FeatureSpec("mind", 1.0), levels=4, bootstrap=True)
    hint = cross_date_hint(Outcome.LOST, mind, table)
    assert "final_registration" in hint and "domain_ratio" in hint and "feature" not in hint
    assert "bootstrap" not in hint
    every = dataclasses.replace(mind, final_registration="cfog")
    assert cross_date_hint(Outcome.LOST, every, table.model_copy(update={"domain_ratio": 0.5})) is None
    assert length_text(0.0123) == "12.300 mm" and length_text(772.93) == "772.930 m"
