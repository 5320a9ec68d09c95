"""Coarse-to-fine positioning task: Gaussian-pyramid levels inside the one servo loop."""

import numpy as np
import pytest

from servonav.camera import Camera
from servonav.features import FeatureSpec, PyramidLevel, pyramid_levels
from servonav.geometry import nadir, pose_to_matrix
from servonav.render import render
from servonav.servo import ServoSettings, current_error, make_target, positioning_task
from servonav.worlds.kinematic import KinematicRobot

CAM = Camera(160, 120, 150.0, 150.0)  # 0.27 x 0.2 m view at 0.25 m


def _task(scene, start, goal, dof, levels, criterion="navigability", log=False):
    st = ServoSettings.make(dof=dof, feature=FeatureSpec("zn"), eps_o=1e-3, levels=levels)
    view = lambda M: render(scene, CAM, M)  # noqa: E731
    target = make_target(st, CAM, *view(goal), goal)
    robot = KinematicRobot(view, start)
    return positioning_task(robot, target, st, criterion, goal, robot.true_pose, log=log)


def _ring(goal, r, n, extra=()):
    out = []
    for i in range(n):
        a = 2 * np.pi * i / n
        off = np.zeros(6)
        off[:2] = r * np.cos(a), r * np.sin(a)
        for j, v in extra:
            off[j] = v
        out.append(goal @ pose_to_matrix(off))
    return out


def test_pyramid_level_mapping_and_camera():
    lv = PyramidLevel(2)
    img = np.random.default_rng(0).random((120, 160)).astype(np.float32)
    mask = np.ones(img.shape, bool)
    mask[10, 10] = False
    out, m = lv.map(img, mask)
    cam = lv.camera(CAM)
    assert out.shape == m.shape == (cam.height, cam.width) == (30, 40)
    assert not m.all() and m.sum() > 0.95 * m.size  # the no-data pixel spoils only its kernel
    assert cam.fx == pytest.approx(CAM.fx / 4) and cam.cx == pytest.approx(CAM.cx / 4)
    assert [p.level for p in pyramid_levels(4, (120, 160))] == [3, 2, 1]
    assert [p.level for p in pyramid_levels(4, (120, 160), min_side=24)] == [2, 1]
    with pytest.raises(ValueError):
        PyramidLevel(0)


def test_targets_precomputed_per_level(shipped_scene):
    goal = nadir(-0.2, -0.1, 0.25)
    st = ServoSettings.make(dof=2, levels=3)
    target = make_target(st, CAM, *render(shipped_scene, CAM, goal), goal)
    assert [t.mapping.level for t in target.coarse] == [2, 1]
    assert target.levels[-1] is target and target.mapping is None
    for t in target.levels:  # each level's feature is its own mapping of the same desired image
        e, common = current_error(t, *render(shipped_scene, CAM, goal))
        assert common.sum() > 0 and float(np.abs(e).max()) < 1e-4


def test_pyramid_converges_where_plain_zn_fails(shipped_scene):
    """From 4 cm (15 % of the view), 2 DoF: plain ZN stops in a false minimum from most directions,
    the 4-level pyramid reaches the goal from most of them."""
    goal = nadir(-0.2, -0.1, 0.25)
    starts = _ring(goal, 0.04, 8)
    plain = [_task(shipped_scene, s, goal, 2, 1).position_error < 5e-4 for s in starts]
    pyr = [_task(shipped_scene, s, goal, 2, 4).position_error < 5e-4 for s in starts]
    assert sum(plain) <= 2
    assert sum(pyr) >= 6


@pytest.mark.parametrize("dof,extra", [(2, ()), (4, ((2, 0.01), (5, 0.05))),
                                       (6, ((2, 0.01), (3, 0.02), (4, -0.015), (5, 0.05)))])
def test_finest_level_accuracy_unchanged(shipped_scene, dof, extra):
    """Near the goal, the pyramid task ends (‖u‖ < ε_v, no ground truth) within ε_d of it, as the
    plain task does: the finest level is the plain feature and law."""
    goal = nadir(-0.2, -0.1, 0.25)
    start = _ring(goal, 0.01, 1, extra)[0]
    plain = _task(shipped_scene, start, goal, dof, 1)
    pyr = _task(shipped_scene, start, goal, dof, 4)
    assert plain.converged and pyr.converged
    assert pyr.level_switches, "the task started on a coarse level"
    assert pyr.position_error < 5e-4 and plain.position_error < 5e-4
    assert abs(pyr.position_error - plain.position_error) < 1e-4


def test_levels_mission_key(tmp_path):
    from importlib.resources import files

    from servonav.mission import MissionError, load_mission

    src = (files("servonav") / "data" / "demo_quick.toml").read_text()
    tex = files("servonav") / "data"
    text = src.replace('texture = "demo.png"', f'texture = "{tex / "demo.png"}"').replace(
        'texture = "demo_newer.png"', f'texture = "{tex / "demo_newer.png"}"')
    p = tmp_path / "m.toml"
    p.write_text(text.replace('[servo]\n', '[servo]\nlevels = 3\n'))
    assert load_mission(p).settings.levels == 3
    p.write_text(text.replace('[servo]\n', '[servo]\nlevels = 0\n'))
    with pytest.raises(MissionError, match="servo.levels"):
        load_mission(p)


def test_coarse_levels_that_carry_the_robot_beyond_bootstrap_max_hand_over_at_the_start(shipped_scene):
    """From 4 cm, the 4-level pyramid moves the robot towards the goal; with the final
    registration's restart on and bootstrap_max (the displacement the plan expects) at 1 cm, that is
    another place: the task goes back to where it started (its own commands, integrated) and goes on
    on the finest level, logged; without the bound, or without the restart, it reaches the goal."""
    goal = nadir(-0.2, -0.1, 0.25)
    start = _ring(goal, 0.04, 8)[1]
    view = lambda M: render(shipped_scene, CAM, M)  # noqa: E731
    runs = {}
    for bound, final in ((None, "cfog"), (0.01, "cfog"), (0.01, "none")):
        st = ServoSettings.make(dof=2, feature=FeatureSpec("zn"), levels=4, bootstrap_max=bound,
                                final_registration=final)
        robot = KinematicRobot(view, start)
        runs[bound, final] = positioning_task(robot, make_target(st, CAM, *view(goal), goal), st,
                                              "navigability", goal, robot.true_pose, log=True)
    for free in (runs[None, "cfog"], runs[0.01, "none"]):
        assert free.coarse_return is None and free.position_error < 5e-4
    bounded = runs[0.01, "cfog"]
    ret = bounded.coarse_return
    assert ret is not None and ret["displacement_m"] > 0.01 == ret["bound_m"] and ret["level"] < 3
    # the first pose after the return is one finest-level step from the start, not 1 cm away
    after = bounded.poses[ret["iteration"]]
    assert np.hypot(*(after[:2] - start[:2, 3])) < 0.01
    assert bounded.to_json()["coarse_return"]["iteration"] == ret["iteration"]


def test_odometry_goes_back_by_its_integrated_commands():
    from servonav.robots import Odometry

    start = nadir(0.1, -0.2, 0.3, yaw=0.4)
    robot = KinematicRobot(lambda M: None, start)
    odo = Odometry(robot)
    rng = np.random.default_rng(3)
    for _ in range(20):
        odo.command(rng.normal(0, 0.02, 6), 0.5)
    assert np.linalg.norm(robot.true_pose()[:3, 3] - start[:3, 3]) > 0.01
    odo.go_to(np.eye(4), 0.5)
    assert np.abs(robot.true_pose() - start).max() < 1e-9


def test_coarse_levels_leave_the_tilts_to_the_finest_level():
    from servonav.servo import coarse_dof

    assert coarse_dof((0, 1, 2, 3, 4, 5)) == (0, 1, 2, 5)
    assert coarse_dof((0, 1, 2, 5)) == (0, 1, 2, 5)
    assert coarse_dof((0, 3)) == (0, 3) and coarse_dof((1, 3)) == (1,)  # roll goes with vy, pitch with vx
    assert coarse_dof((3, 4)) == (3, 4)


def test_a_6_dof_pyramid_converges_from_more_tilted_starts_without_coarse_tilts(shipped_scene, monkeypatch):
    """6 DoF, 3 levels, 12 starts 2-4 cm off with 3-6° of roll and pitch and 11° of yaw: the coarse
    levels servo x, y, z and yaw (their commands carry no roll or pitch), and the task converges to
    the goal from more starts than when the coarse levels servo all six (they then tilt to translate)."""
    import servonav.servo as servo

    goal = nadir(-0.2, -0.1, 0.25)
    starts = [s for r, tilt in ((0.02, 0.05), (0.03, 0.08), (0.04, 0.1))
              for s in _ring(goal, r, 4, ((2, 0.02), (3, tilt), (4, -tilt / 2), (5, 0.2)))]
    ours = [_task(shipped_scene, s, goal, 6, 3, "evaluation", log=True) for s in starts]
    for r in ours:
        coarse = np.asarray(r.velocities[: r.level_switches[-1]])
        assert np.abs(coarse[:, 3:5]).max() == 0.0 and np.abs(coarse[:, :3]).max() > 0
    monkeypatch.setattr(servo, "coarse_dof", lambda dof: tuple(dof))
    every = [_task(shipped_scene, s, goal, 6, 3, "evaluation") for s in starts]
    ok = sum(r.converged for r in ours)
    assert ok >= 8 and ok > sum(r.converged for r in every), (ok, sum(r.converged for r in every))
