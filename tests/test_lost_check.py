"""The calibrated lost check: a robot following a chain through a changed world is not lost, a robot
in a false minimum still is; the calibration travels in the memory manifest (version 2)."""

import dataclasses
import json

import numpy as np
import pytest

from servonav.camera import Camera
from servonav.features import FeatureSpec
from servonav.geometry import matrix_to_pose, nadir
from servonav.lost import neighbour_costs, place_contrast
from servonav.memory import SensoryMemory
from servonav.mission import MissionError
from servonav.navigation import hybrid_servo_navigation, memory_targets
from servonav.render import render
from servonav.scene import PlanarScene
from servonav.servo import ServoSettings
from servonav.synth import aerial_texture
from servonav.worlds.kinematic import KinematicRobot


def _chain(scene, camera, step=0.008, n=8):
    poses = [nadir(-0.1 + step * k, 0.0, 0.25) for k in range(n)]
    return SensoryMemory([matrix_to_pose(M) for M in poses],
                         [render(scene, camera, M)[0] for M in poses], {}, {}), poses


def test_place_contrast_model():
    assert place_contrast(0.0, 0.4, 0.4) == pytest.approx(1.0)  # the world is the model
    assert place_contrast(1.0, 1.2, 0.4) == pytest.approx(1.0)  # α = 0.5: half the contrast, as predicted
    assert place_contrast(1.5, 1.5, 0.4) == pytest.approx(0.0)  # both alike: a false minimum
    assert place_contrast(2.0, 2.0, 0.4) is None  # no correlation left: the ratio test decides
    assert place_contrast(1.9, 2.5, 0.4) is None  # α = 0.05: a ratio of noises, not a contrast
    assert place_contrast(0.5, 0.9, 0.0) is None  # no model contrast to compare with


def test_correct_chain_in_a_changed_world_is_not_lost(scene, camera):
    """Model = synthetic survey; world = a heavily changed newer survey with strong noise. The
    robot follows the 8 mm chain correctly, at costs whose neighbour ratio (0.81-0.88) the fixed
    0.8 calls lost; the calibrated check sees the contrast the model predicts and lets it go on."""
    wt = aerial_texture(640, 480, seed=3, newer=True, change_amount=2.0).astype(np.float32)
    wt += np.random.default_rng(0).normal(0, 180, wt.shape).astype(np.float32)
    world = PlanarScene(wt, (0.8, 0.6))
    mem, poses = _chain(scene, camera)
    st = ServoSettings.make(dof=2, feature=FeatureSpec("zn"))
    robot = KinematicRobot(lambda M: render(world, camera, M), poses[0])
    res = hybrid_servo_navigation(robot, mem, camera, st, truth=robot.true_pose, goal_wMc=poses[-1])
    assert res.completed, res.reason
    assert res.final_position_error < 5e-3
    assert max(r for r in res.neighbour_ratios if r is not None) > 0.8  # the fixed ratio would stop
    assert min(c for c in res.place_contrasts if c is not None) > 0.8


@pytest.mark.parametrize("start", [(0.2, 0.15), (-0.25, 0.15)])
def test_false_minimum_still_lost_with_calibration(scene, camera, start):
    mem, poses = _chain(scene, camera, step=0.01, n=6)
    st = ServoSettings.make(dof=2, feature=FeatureSpec("zn"))
    mem.lost_calibration = neighbour_costs(mem, memory_targets(mem, camera, st))
    robot = KinematicRobot(lambda M: render(scene, camera, M), nadir(*start, 0.25))
    res = hybrid_servo_navigation(robot, mem, camera, st, truth=robot.true_pose, goal_wMc=poses[-1])
    assert not res.completed and "lost" in res.reason
    # the last element's check decided: a low calibrated contrast, or (where the element is not seen
    # enough for a contrast) the neighbour-cost ratio of a false minimum
    c, r = res.place_contrasts[-1], res.neighbour_ratios[-1]
    assert (c is not None and c < 0.5) or (c is None and r > 0.8), (c, r)


def test_calibration_in_the_manifest_and_old_memories_load(scene, camera, tmp_path):
    mem, _ = _chain(scene, camera, n=4)
    st = ServoSettings.make(dof=2, feature=FeatureSpec("zn"))
    mem.lost_calibration = neighbour_costs(mem, memory_targets(mem, camera, st))
    assert all(c is not None and c > 0 for c in mem.lost_calibration)
    path = mem.save(tmp_path / "memory")
    back = SensoryMemory.load(path)
    assert back.lost_calibration == pytest.approx(mem.lost_calibration)
    man = json.loads((path / "manifest.json").read_text())
    assert man["version"] == 3
    man["version"] = 1
    del man["lost_calibration"], man["lost_floors"]
    (path / "manifest.json").write_text(json.dumps(man))
    assert SensoryMemory.load(path).lost_calibration is None  # a version 1 memory still loads
    man["version"], man["lost_calibration"] = 2, [0.1, -1.0, 0.2, 0.3]
    (path / "manifest.json").write_text(json.dumps(man))
    with pytest.raises(MissionError, match="lost_calibration"):
        SensoryMemory.load(path)


@pytest.fixture(scope="module")
def wide_scene():
    """A 2.4 x 1.8 m print: room for unrelated places two views from a chain."""
    return PlanarScene(aerial_texture(960, 720, seed=5), (2.4, 1.8))


def _floored_chain(scene, camera, n=6, step=0.02):
    from servonav.lost import lost_targets, place_floors

    mem, poses = _chain(scene, camera, step=step, n=n)
    st = ServoSettings.make(dof=2, feature=FeatureSpec("zn"))
    mem.lost_floors = place_floors(mem, lost_targets(mem, camera, st), lambda M: render(scene, camera, M),
                                   camera)
    return mem, poses, st


def test_place_floors_and_the_place_test(wide_scene, camera, tmp_path):
    """Floors from model views two views away (one per element, a correlation); a robot following
    the chain in a changed world passes the place test at every element, a robot servoing from
    half a metre away (a false minimum) is lost, and the floors travel in the manifest."""
    mem, poses, st = _floored_chain(wide_scene, camera)
    assert len(mem.lost_floors) == len(mem) and all(f is not None and -1 <= f < 0.9 for f in mem.lost_floors)
    rng = np.random.default_rng(1)  # another light: a smooth gain and offset field, and noise
    tex = wide_scene.texture
    v, u = np.mgrid[0:tex.shape[0], 0:tex.shape[1]] / 240.0
    world = wide_scene.with_texture((tex * (1.0 + 0.3 * np.sin(u) * np.cos(0.7 * v)) + 40 * np.cos(v)
                                     + rng.normal(0, 25, tex.shape)).astype(np.float32))
    robot = KinematicRobot(lambda M: render(world, camera, M), poses[0])
    res = hybrid_servo_navigation(robot, mem, camera, st, truth=robot.true_pose, goal_wMc=poses[-1])
    assert res.completed, res.reason
    assert res.final_position_error < 5e-3
    checked = [(a, f) for a, f in zip(res.place_correlations, res.place_floors, strict=True) if a is not None]
    assert len(checked) >= len(mem) - 1 and all(a > f for a, f in checked)
    judged = 0
    for start in ((-0.1, 0.5), (0.3, -0.45)):  # the first converges far off, the second never does
        robot = KinematicRobot(lambda M: render(wide_scene, camera, M), nadir(*start, 0.25))
        r = hybrid_servo_navigation(robot, mem, camera, st, truth=robot.true_pose, goal_wMc=poses[-1])
        assert not r.completed and r.final_position_error > 0.3, r.reason
        if r.place_correlations:  # an element task converged: the place test judged it
            assert r.outcome.name == "LOST" and "unrelated place" in r.reason, r.reason
            judged += 1
    assert judged >= 1
    back = SensoryMemory.load(mem.save(tmp_path / "memory"))
    assert back.lost_floors == pytest.approx(mem.lost_floors)


@pytest.mark.parametrize("feature", [FeatureSpec("zn"), FeatureSpec("mind", 1.0)])
def test_arrival_check_refuses_a_completion_off_the_goal(scene, camera, feature):
    """A robot that stops a quarter of the view from the goal (a task ended at once by a huge ε_v,
    as in a false minimum) is not reported as arrived: the goal image aligns better elsewhere in its
    last image. At the goal it completes (gap 0); with the lost check off the check is off too."""
    goal = nadir(0.05, 0.02, 0.25)
    memory = SensoryMemory([matrix_to_pose(goal)], [render(scene, camera, goal)[0]], {}, {})
    st = ServoSettings.make(dof=2, feature=feature, eps_v=1e3)  # every task ends on its first image
    off = goal.copy()
    off[:2, 3] += (0.05, -0.03)  # 0.25 and 0.2 of the 0.2 x 0.15 m view

    def run(start, **kw):
        robot = KinematicRobot(lambda M: render(scene, camera, M), start)
        return hybrid_servo_navigation(robot, memory, camera, st, truth=robot.true_pose, goal_wMc=goal,
                                       **kw)

    there = run(goal)
    assert there.completed and there.arrival_gap == pytest.approx(0.0, abs=0.1)
    assert there.arrival_psr > 4.0 and there.to_json()["arrival_psr"] == there.arrival_psr
    away = run(off)
    assert not away.completed and away.outcome.value == "lost" and "goal image aligns" in away.reason
    assert away.arrival_gap > 1.0 and away.to_json()["arrival_gap"] == away.arrival_gap
    unchecked = run(off, lost_ratio=None)
    assert unchecked.completed and unchecked.arrival_gap is None and unchecked.arrival_psr is None


def test_arrival_check_reads_the_more_significant_registration(shipped_scene, changed_shipped_world,
                                                                monkeypatch):
    """A ZN servo in a world whose tiles changed contrast and half inverted converges 37 mm (a sixth
    of the view) from the goal: ZN's own correlation surface peaks there too (it would report an
    arrival), MIND's places the goal image elsewhere with the more significant peak, and its
    verdict (not here) is the one read."""
    import servonav.lost as lost

    cam = Camera(160, 120, 150.0, 150.0)
    goal = nadir(0.1, 0.05, 0.25)
    memory = SensoryMemory([matrix_to_pose(goal)], [render(shipped_scene, cam, goal)[0]], {}, {})
    st = ServoSettings.make(dof=2, feature=FeatureSpec("zn"))
    off = goal.copy()
    off[1, 3] += 0.04

    def run():
        robot = KinematicRobot(lambda M: render(changed_shipped_world, cam, M), off)
        return hybrid_servo_navigation(robot, memory, cam, st, truth=robot.true_pose, goal_wMc=goal)

    res = run()
    assert not res.completed and "goal image aligns" in res.reason and res.final_position_error > 0.02
    monkeypatch.setattr(lost, "ARRIVAL_FEATURE", FeatureSpec("zn"))  # the servo's feature alone
    alone = run()
    assert alone.completed and alone.arrival_gap < 1.0 and alone.final_position_error > 0.02


def test_an_element_found_here_overrules_the_place_test(wide_scene, camera):
    """Floors raised to 1 (the place test then calls every robot lost, as across dates where the
    world at an element correlates with it less than an unrelated place of the model does): a robot
    following the chain completes, each alarm overruled because the element's image is registered
    where the robot stands, and logged; a robot in a false minimum half a metre away is still lost."""
    mem, poses, st = _floored_chain(wide_scene, camera)
    mem.lost_floors = [1.0] * len(mem)
    robot = KinematicRobot(lambda M: render(wide_scene, camera, M), poses[0])
    res = hybrid_servo_navigation(robot, mem, camera, st, truth=robot.true_pose, goal_wMc=poses[-1])
    assert res.completed and res.final_position_error < 5e-3, res.reason
    assert len(res.lost_overrides) >= len(mem) - 1
    assert all("unrelated place" in s and "found here" in s for s in res.lost_overrides)
    assert res.to_json()["lost_overrides"] == res.lost_overrides
    robot = KinematicRobot(lambda M: render(wide_scene, camera, M), nadir(-0.1, 0.5, 0.25))
    r = hybrid_servo_navigation(robot, mem, camera, st, truth=robot.true_pose, goal_wMc=poses[-1])
    assert not r.completed and r.outcome.name == "LOST" and not r.lost_overrides, r.reason


def test_a_task_that_converges_at_another_altitude_is_lost(scene, camera):
    """4 DoF, a memory whose second image was seen from 24 % higher than its pose says (the plan
    keeps the altitude): the robot climbs there, the image matches, but its own commands say the task
    changed the altitude beyond the plan's change plus the bootstrap's scale range: lost after one
    recovery, not a completion. With the pose that says the climb, or without the check, it
    completes (and without the bootstrap, whose scale range the check takes)."""
    low, high = nadir(-0.1, 0.0, 0.25), nadir(-0.095, 0.0, 0.31)
    images = [render(scene, camera, M)[0] for M in (low, high)]
    st = ServoSettings.make(dof=4, feature=FeatureSpec("zn"), eps_v=1e-5, eps_t=400, bootstrap=True)
    out = {}
    for label, said, kw in (("mislabelled", nadir(-0.095, 0.0, 0.25), {}),
                            ("labelled", high, {}), ("unchecked", nadir(-0.095, 0.0, 0.25),
                                                     {"altitude_tolerance": None}),
                            ("plain", nadir(-0.095, 0.0, 0.25), {"bootstrap": False})):
        mem = SensoryMemory([matrix_to_pose(low), matrix_to_pose(said)], images, {}, {})
        robot = KinematicRobot(lambda M: render(scene, camera, M), low)
        s = dataclasses.replace(st, bootstrap=kw.pop("bootstrap", True))
        out[label] = hybrid_servo_navigation(robot, mem, camera, s, truth=robot.true_pose, goal_wMc=high,
                                             **kw)
    lost = out["mislabelled"]
    assert not lost.completed and "another scale" in lost.reason, lost.reason
    # one recovery first: back to where the element's task began, its finest level (the same climb)
    assert len(lost.recoveries) == 1 and "finest level" in lost.recoveries[0], lost.recoveries
    for label in ("labelled", "unchecked", "plain"):
        assert out[label].completed and out[label].final_position_error < 1e-3, (label, out[label].reason)


def test_a_6dof_task_that_converges_tilted_is_levelled(scene, camera):
    """6 DoF with the bootstrap: the memory's second image was seen 3° tilted though its pose says
    nadir (the plan's attitude). The robot matches it, tilted; its own commands say the camera is off
    the plan's attitude by more than half a pixel's worth: the camera is levelled (position and yaw
    kept) and the element's task runs again in 4 DoF, logged. Without the hold it ends tilted."""
    from servonav.geometry import pose_to_matrix

    first = nadir(-0.1, 0.0, 0.25)
    tilted = nadir(-0.095, 0.0, 0.25) @ pose_to_matrix([0, 0, 0, np.deg2rad(3.0), 0, 0])
    images = [render(scene, camera, M)[0] for M in (first, tilted)]
    mem = SensoryMemory([matrix_to_pose(first), matrix_to_pose(nadir(-0.095, 0.0, 0.25))], images, {}, {})
    st = ServoSettings.make(dof=6, feature=FeatureSpec("zn"), eps_v=1e-5, eps_t=400, bootstrap=True)
    out = {}
    for hold in (True, False):
        robot = KinematicRobot(lambda M: render(scene, camera, M), first)
        out[hold] = hybrid_servo_navigation(robot, mem, camera, st, truth=robot.true_pose,
                                            level_px=0.5 if hold else None, lost_ratio=0.99)
    tilt = {h: np.degrees(np.arccos(np.clip(r.final_wMc[2, 2] * -1.0, -1, 1))) for h, r in out.items()}
    assert tilt[False] > 2.5, tilt
    assert tilt[True] < 0.2, tilt
    assert any("levelled" in line for line in out[True].recoveries), out[True].recoveries
    assert not any("levelled" in line for line in out[False].recoveries)


def _dense_chain(scene, camera):
    """Elements 8 mm apart with one more element a ground pixel (1.25 mm at 25 cm, f = 200 px) after
    element 2, as a split edge or a detour leaves them."""
    xs = [-0.1, -0.092, -0.084, -0.08275, -0.076, -0.068]
    poses = [nadir(x, 0.0, 0.25) for x in xs]
    return SensoryMemory([matrix_to_pose(M) for M in poses],
                         [render(scene, camera, M)[0] for M in poses], {}, {}), poses


def _place_verdict(scene, camera, mem, index, at, apart):
    from servonav.lost import lost_targets, lost_verdict
    from servonav.navigation import NavigationResult

    st = ServoSettings.make(dof=2, feature=FeatureSpec("zn"))
    target, lost_target = memory_targets(mem, camera, st), lost_targets(mem, camera, st)
    img, mask = render(scene, camera, at)
    res = NavigationResult(False, "", costs=[0.1])
    positions = np.asarray([p[:3] for p in mem.poses])
    # floor -1: the place test (correlation above an unrelated place's) decides, not the ratio test
    why = lost_verdict((img, mask), target, lost_target, index, res, positions, apart, None, 0.8, 0.5, -1.0)
    return why, res


def test_the_place_test_does_not_tell_a_pixel_apart_from_its_element(scene, camera):
    """At element 2, with element 3 one ground pixel further: a robot that converged 0.9 px off
    element 2, towards element 3, is nearer element 3. Compared with element 3 the place test calls
    it lost (a false alarm: 0.9 px is within every tolerance); compared with the nearest element at
    least PLACE_APART_PX ground pixels away, element 4, it is at element 2."""
    from servonav.lost import PLACE_APART_PX, place_neighbour

    mem, poses = _dense_chain(scene, camera)
    g = 0.25 / camera.fx
    positions = np.asarray([p[:3] for p in mem.poses])
    assert place_neighbour(2, positions, PLACE_APART_PX * g) == 4  # element 3 is too near
    assert place_neighbour(2, positions, 0.0) == 3
    off = nadir(-0.084 + 0.9 * g, 0.0, 0.25)
    why, _ = _place_verdict(scene, camera, mem, 2, off, apart=0.0)  # against element 3
    assert why is not None and "nearer the neighbouring element" in why
    why, res = _place_verdict(scene, camera, mem, 2, off, apart=PLACE_APART_PX * g)
    assert why is None and res.place_correlations[-1] > 0.5


def test_the_place_test_still_finds_a_robot_at_another_element(scene, camera):
    """Converged on element 4's place while servoing to element 2: lost, with the dense rule too."""
    from servonav.lost import PLACE_APART_PX

    mem, poses = _dense_chain(scene, camera)
    why, _ = _place_verdict(scene, camera, mem, 2, poses[4], apart=PLACE_APART_PX * 0.25 / camera.fx)
    assert why is not None and "nearer the neighbouring element" in why


def _verdict(scene, camera, mem, index, at, calibrated: bool):
    """The lost check alone (no place floor: the calibrated contrast, else the neighbour-cost ratio,
    decides) on the image seen at ``at``, with the servo's last cost that image's own."""
    from servonav.lost import frame_cost, lost_targets, lost_verdict
    from servonav.navigation import NavigationResult

    st = ServoSettings.make(dof=2, feature=FeatureSpec("zn"))
    target, lost_target = memory_targets(mem, camera, st), lost_targets(mem, camera, st)
    frame = render(scene, camera, at)
    res = NavigationResult(False, "", costs=[frame_cost(target(index), frame)])
    positions = np.asarray([p[:3] for p in mem.poses])
    cal = neighbour_costs(mem, lost_target) if calibrated else None
    return lost_verdict(frame, target, lost_target, index, res, positions, 0.0, cal, 0.8, 0.5, None), res


def test_the_calibrated_contrast_verdict_fires_on_a_false_minimum_only(scene, camera):
    """At its element the seen contrast is the model's (≈ 1, not lost); halfway to the neighbour it is
    about 0 (under lost_contrast 0.5: lost, said by the contrast)."""
    mem, poses = _chain(scene, camera, step=0.01, n=4)
    why, res = _verdict(scene, camera, mem, 1, poses[1], calibrated=True)
    assert why is None and res.place_contrasts[-1] == pytest.approx(1.0, abs=0.05)
    half = nadir(-0.09 + 0.005, 0.0, 0.25)
    why, res = _verdict(scene, camera, mem, 1, half, calibrated=True)
    assert res.place_contrasts[-1] < 0.5
    assert why is not None and "differs" in why and "as the model predicts at element 1" in why


def test_the_uncalibrated_ratio_verdict_fires_above_0_8(scene, camera):
    """Without calibration: at the element the cost ratio to the neighbour is near 0 (not lost);
    halfway it is about 1: above LOST_RATIO 0.8, lost, said by the ratio (a looser 1.25 would not)."""
    from servonav.lost import LOST_RATIO

    assert LOST_RATIO == 0.8
    mem, poses = _chain(scene, camera, step=0.01, n=4)
    why, res = _verdict(scene, camera, mem, 1, poses[1], calibrated=False)
    assert why is None and res.neighbour_ratios[-1] < 0.1
    why, res = _verdict(scene, camera, mem, 1, nadir(-0.09 + 0.005, 0.0, 0.25), calibrated=False)
    assert 0.8 < res.neighbour_ratios[-1] < 1.25, res.neighbour_ratios[-1]
    assert why is not None and "x the cost to the neighbouring element, above 0.8" in why


def test_a_lost_alarm_gets_one_recovery_by_the_bootstrap(scene, camera):
    """A robot 70 mm off the first element (beyond the bootstrap's hop bound of 15 mm, and the ZN
    servo's basin) converges in a false minimum and the lost check fires. With the bootstrap its
    registration, without the hop bound, moves the robot once and the element's task runs again: the
    memory completes, the recovery logged. Without the bootstrap the same robot ends lost."""
    step, n = 0.01, 4
    poses = [nadir(-0.1 + step * k, 0.0, 0.25) for k in range(n)]
    mem = SensoryMemory([matrix_to_pose(M) for M in poses], [render(scene, camera, M)[0] for M in poses],
                        {}, {})
    out = {}
    for boot in (True, False):
        st = ServoSettings.make(dof=2, feature=FeatureSpec("zn"), bootstrap=boot)
        mem.lost_calibration = neighbour_costs(mem, memory_targets(mem, camera, st))
        robot = KinematicRobot(lambda M: render(scene, camera, M), nadir(-0.03, 0.0, 0.25))
        out[boot] = hybrid_servo_navigation(robot, mem, camera, st, truth=robot.true_pose,
                                            goal_wMc=poses[-1])
    assert out[True].completed and out[True].final_position_error < 1e-3, out[True].reason
    assert len(out[True].recoveries) == 1 and out[True].recoveries[0].startswith("element 0: lost")
    assert "applied" in out[True].recoveries[0]
    assert not out[False].completed and out[False].outcome.name == "LOST" and not out[False].recoveries
