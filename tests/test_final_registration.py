"""CFOG (channel features of orientated gradients) and the positioning task's final registration."""

from pathlib import Path

import numpy as np
import pytest

from servonav.camera import Camera
from servonav.features import CFOG_CHANNELS, FeatureSpec, cfog, feature, image_cost
from servonav.geometry import matrix_to_pose, nadir
from servonav.memory import SensoryMemory, camera_sensor, feature_info
from servonav.mission import MissionError, load_mission
from servonav.navigation import hybrid_servo_navigation
from servonav.registration import feature_search
from servonav.render import render
from servonav.servo import ServoSettings, make_target, positioning_task
from servonav.synth import smooth_texture
from servonav.worlds.kinematic import KinematicRobot

CAM = Camera(160, 120, 150.0, 150.0)  # 0.27 x 0.2 m view at 0.25 m
PX = 0.25 / CAM.fx  # metres per image pixel at the goal's height


def test_cfog_is_invariant_to_contrast_changes_and_inversion():
    img = smooth_texture(160, 120, seed=4).astype(np.float32)
    mask = np.ones(img.shape, bool)
    ch, valid = cfog(img, mask, 1.0)
    assert ch.shape == (CFOG_CHANNELS, 120, 160) and valid.all()
    norm = np.sqrt((ch * ch).sum(axis=0))
    assert float(ch.min()) >= 0 and float(norm.max()) <= 1.0 + 1e-5 and float(np.median(norm)) > 0.99
    for changed in (255 - img, 0.4 * img + 60):  # inversion, affine change
        ch2, _ = cfog(changed, mask, 1.0)
        assert float(np.abs(ch2 - ch).max()) < 1e-3
    spec = FeatureSpec("cfog", 1.0)
    assert image_cost(spec, 255 - img, img) < 1e-4
    s, m = feature(spec, img)
    assert s.shape == m.shape == (CFOG_CHANNELS * img.size,)
    assert abs(float(s[m].mean())) < 1e-4 and float(s[m].std()) == pytest.approx(1.0, abs=1e-3)
    nodata = mask.copy()
    nodata[60, 80] = False  # a no-data pixel spoils its filters' support only
    _, v2 = cfog(img, nodata, 1.0)
    assert not v2[60, 80] and not v2[60, 84] and v2[60, 100] and v2.sum() > 0.9 * v2.size


def test_cfog_interaction_matrix_against_finite_differences(interaction_columns):
    """As MIND's (test_mind.py): each channel an image attached to the scene, its own gradients."""
    st = ServoSettings.make(dof=6, feature=FeatureSpec("cfog", 1.0))
    for j, (rel, scale) in enumerate(interaction_columns(st, Camera(160, 120, 200.0, 200.0))):
        assert rel < 0.35, (j, rel)
        assert 0.85 < scale < 1.25, (j, scale)


def test_cfog_search_finds_the_place_on_changed_imagery(shipped_scene, changed_shipped_world):
    """The model's view against the world's (tiles re-contrasted, half inverted) 4 px away: CFOG's
    correlation peak is at the displacement, the grey levels' is not."""
    goal = nadir(-0.15, -0.1, 0.25)
    here = goal.copy()
    here[:2, 3] += (3 * PX, -2 * PX)  # 3 px right, 2 px "down" in the world frame
    d, dm = render(shipped_scene, CAM, goal)
    w, wm = render(changed_shipped_world, CAM, here)
    d, w = np.where(dm, d, np.nan), np.where(wm, w, np.nan)
    pc = feature_search(d, w, FeatureSpec("cfog", 1.0))
    assert np.hypot(*(np.asarray(pc.shift) - (-3.0, -2.0))) < 0.5, pc.shift
    assert np.hypot(*(np.asarray(feature_search(d, w, FeatureSpec("zn")).shift) - (-3.0, -2.0))) > 2


def _stopped_early(model, world, start, goal, **kw):
    """A 2-DoF task whose ε_v is so loose that it ends on its first image, where it started."""
    st = ServoSettings.make(dof=2, feature=FeatureSpec("mind", 1.0), eps_v=1e3, **kw)
    target = make_target(st, CAM, *render(model, CAM, goal), goal)
    robot = KinematicRobot(lambda M: render(world, CAM, M), start)
    return positioning_task(robot, target, st, "navigability", goal, robot.true_pose, log=False)


def test_final_registration_moves_a_converged_task_onto_the_goal(shipped_scene, changed_shipped_world):
    goal = nadir(-0.15, -0.1, 0.25)
    start = goal.copy()
    start[:2, 3] += (3 * PX, 2 * PX)  # 3.6 px off
    off = _stopped_early(shipped_scene, changed_shipped_world, start, goal)
    assert off.converged and off.position_error > 3 * PX and off.final_registration is None
    on = _stopped_early(shipped_scene, changed_shipped_world, start, goal, final_registration="cfog")
    assert on.converged and on.position_error < 0.5 * PX, on.position_error / PX
    assert on.final_registration["applied"] and on.final_registration["reason"].startswith("applied")
    assert on.iterations == off.iterations + 1  # the one move
    assert on.to_json()["final_registration"]["applied"]
    # a shift beyond final_registration_px, without a restart, is refused and logged; the robot stays
    far = _stopped_early(shipped_scene, changed_shipped_world, start, goal, final_registration="cfog",
                         final_registration_px=2.0, final_registration_restart=False)
    assert not far.final_registration["applied"] and "beyond" in far.final_registration["reason"]
    assert far.position_error == pytest.approx(off.position_error)


def test_final_registration_is_a_run_time_key(tmp_path):
    """``[servo] final_registration`` reaches the settings and leaves the mission digest (a memory
    planned without it navigates with it)."""
    from importlib.resources import files

    data = files("servonav") / "data"
    text = (Path(__file__).resolve().parent / "data" / "thesis_quick.toml").read_text()
    for name in ("demo.png", "demo_newer.png"):
        text = text.replace(f'texture = "{name}"', f'texture = "{data / name}"')
    base, with_it = tmp_path / "a.toml", tmp_path / "b.toml"
    base.write_text(text)
    keys = 'final_registration = "cfog"\nfinal_registration_px = 3\n'
    with_it.write_text(text.replace("[servo]\n", f"[servo]\n{keys}", 1))
    a, b = load_mission(base), load_mission(with_it)
    assert a.settings.final_registration == "none"
    assert b.settings.final_registration == "cfog" and b.settings.final_registration_px == 3.0
    assert a.digest() == b.digest()
    with_it.write_text(text.replace("[servo]\n", '[servo]\nfinal_registration = "sift"\n', 1))
    with pytest.raises(MissionError, match="servo.final_registration"):
        load_mission(with_it)


def test_navigation_records_the_last_elements_final_registration(shipped_scene, changed_shipped_world):
    """A memory of two images 3 px apart and an ε_v so loose that each element's task ends on its
    first image: only the last element's final registration moves the robot, onto the goal, and the
    navigation result says so."""
    poses = [nadir(-0.15, -0.1, 0.25), nadir(-0.15 + 3 * PX, -0.1, 0.25)]
    spec = FeatureSpec("mind", 1.0)
    mem = SensoryMemory([matrix_to_pose(p) for p in poses], [render(shipped_scene, CAM, p)[0] for p in poses],
                        camera_sensor(CAM), feature_info(spec))
    robot = KinematicRobot(lambda M: render(changed_shipped_world, CAM, M), poses[0])
    st = ServoSettings.make(dof=2, feature=spec, eps_v=1e3, final_registration="cfog")
    res = hybrid_servo_navigation(robot, mem, CAM, st, truth=robot.true_pose, goal_wMc=poses[-1],
                                  lost_ratio=None)
    assert res.completed and res.final_position_error < 0.5 * PX, (res.reason, res.final_position_error)
    assert res.to_json()["final_registration"]["applied"]


def test_a_final_registration_beyond_its_bound_restarts_the_task(shipped_scene, changed_shipped_world):
    """A task that ends 15 px from its goal (a false minimum, here an ε_v that stops it at once):
    the final registration finds the goal beyond final_registration_px, the robot moves there and
    the task runs again; the restart is logged. Without the key, or beyond bootstrap_max, the robot
    stays."""
    goal = nadir(-0.15, -0.1, 0.25)
    start = goal.copy()
    start[:2, 3] += (12 * PX, -9 * PX)  # 15 px off
    on = _stopped_early(shipped_scene, changed_shipped_world, start, goal, final_registration="cfog")
    assert on.converged and on.position_error < 0.5 * PX, on.position_error / PX
    assert len(on.restarts) == 1 and on.restarts[0]["kept"] and on.restarts[0]["reason"].startswith("restart")
    assert on.final_registration["applied"] and on.to_json()["restarts"][0]["kept"]
    for kw in ({"final_registration_restart": False}, {"bootstrap_max": 5 * PX}):
        off = _stopped_early(shipped_scene, changed_shipped_world, start, goal, final_registration="cfog",
                             **kw)
        assert off.converged and not off.restarts and off.position_error > 14 * PX
        assert not off.final_registration["applied"] and "beyond" in off.final_registration["reason"]


def test_a_weak_restart_that_ends_on_a_higher_cost_goes_back(shipped_scene, changed_shipped_world):
    """A restart on a peak below bootstrap_psr is on trial: where the world near the goal is noise
    (the cost there is higher than where the task had stopped), the robot goes back to where it was."""
    goal = nadir(-0.15, -0.1, 0.25)
    start = goal.copy()
    start[:2, 3] += (12 * PX, -9 * PX)
    noise = np.random.default_rng(0).uniform(0, 255, (CAM.height, CAM.width)).astype(np.float32)

    def world(M):
        near_goal = np.hypot(*(M[:2, 3] - goal[:2, 3])) < 5 * PX
        return (noise, np.ones(noise.shape, bool)) if near_goal else render(changed_shipped_world, CAM, M)

    st = ServoSettings.make(dof=2, feature=FeatureSpec("mind", 1.0), eps_v=1e3, final_registration="cfog",
                            bootstrap_psr=1e3)  # every peak counts as weak
    target = make_target(st, CAM, *render(shipped_scene, CAM, goal), goal)
    robot = KinematicRobot(world, start)
    res = positioning_task(robot, target, st, "navigability", goal, robot.true_pose, log=False)
    assert res.converged and len(res.restarts) == 1
    r = res.restarts[0]
    assert not r["kept"] and "gone back" in r["reason"] and r["cost_there"] >= r["cost_left"]
    assert np.hypot(*(robot.true_pose()[:2, 3] - start[:2, 3])) < 0.1 * PX  # back where it stopped
    assert not res.final_registration["applied"]  # and no second restart


def _one_image_navigation(model, world) -> dict:
    """A one-image memory, the robot 12 px from it, an ε_v that ends its task on the first image:
    the navigation with the final registration's restart off (False) and on (True)."""
    goal = nadir(-0.15 + 12 * PX, -0.1, 0.25)
    spec = FeatureSpec("mind", 1.0)
    mem = SensoryMemory([matrix_to_pose(goal)], [render(model, CAM, goal)[0]], camera_sensor(CAM),
                        feature_info(spec))
    out = {}
    for restart in (False, True):
        robot = KinematicRobot(lambda M: render(world, CAM, M), nadir(-0.15, -0.1, 0.25))
        st = ServoSettings.make(dof=2, feature=spec, eps_v=1e3, final_registration="cfog",
                                final_registration_restart=restart)
        out[restart] = hybrid_servo_navigation(robot, mem, CAM, st, truth=robot.true_pose, goal_wMc=goal)
    return out


def test_navigation_logs_an_elements_restart(shipped_scene, changed_shipped_world):
    """A one-image memory, the robot 12 px from it and an ε_v that ends the task on its first image:
    with the restart the final registration moves the robot there, the task runs again and the
    navigation result logs it; without it the robot ends where it stopped."""
    out = _one_image_navigation(shipped_scene, changed_shipped_world)
    assert out[False].final_position_error > 10 * PX and not out[False].restarts
    moved = out[True]
    assert moved.completed and moved.final_position_error < 0.5 * PX, moved.reason
    assert moved.restarts[0].startswith("element 0: restart")
    assert moved.to_json()["restarts"] == moved.restarts


def test_a_restart_whose_servo_carries_the_robot_beyond_bootstrap_max_goes_back(shipped_scene,
                                                                               changed_shipped_world):
    """A control law that stops at once, then, on the first image after the restart, jumps 40 px:
    the robot is then further than bootstrap_max from where the restart left, the restart fails its
    trial and the robot goes back there (its own commands, integrated)."""
    from servonav.control import LawWrapper

    class JumpAfterRestart(LawWrapper):
        calls = 0

        def velocity(self, e, valid=None):
            self.calls += 1
            return np.array([40 * PX if self.calls == 2 else 0.0, 0, 0, 0, 0, 0])

    goal = nadir(-0.15, -0.1, 0.25)
    start = goal.copy()
    start[:2, 3] += (12 * PX, -9 * PX)  # 15 px off
    st = ServoSettings.make(dof=2, feature=FeatureSpec("mind", 1.0), eps_v=1e-3 * PX,
                            final_registration="cfog", bootstrap_max=20 * PX)
    target = make_target(st, CAM, *render(shipped_scene, CAM, goal), goal)
    robot = KinematicRobot(lambda M: render(changed_shipped_world, CAM, M), start)
    res = positioning_task(robot, target, st, "navigability", goal, robot.true_pose, log=False,
                           law=JumpAfterRestart(target.law(st)))
    assert res.converged and len(res.restarts) == 1, res.reason
    r = res.restarts[0]
    assert not r["kept"] and "took the robot" in r["reason"], r
    assert np.hypot(*(robot.true_pose()[:2, 3] - start[:2, 3])) < 0.1 * PX  # back where it had stopped
    assert not res.final_registration["applied"]


def test_a_refused_final_registration_at_the_goal_is_not_an_arrival(shipped_scene, changed_shipped_world,
                                                                    monkeypatch):
    """The last element's task ends 12 px off (an ε_v that stops it at once) and its final
    registration finds the goal beyond final_registration_px with no restart to go there: the robot
    is not at the goal, the navigation says lost, naming the registration (the arrival gap test,
    which would also see this, disabled); with the restart it completes at the goal."""
    import servonav.lost as lost

    monkeypatch.setattr(lost, "ARRIVAL_GAP", np.inf)
    out = _one_image_navigation(shipped_scene, changed_shipped_world)
    assert not out[False].completed and "registers" in out[False].reason, out[False].reason
    assert out[False].final_position_error > 10 * PX
    assert out[True].completed and out[True].final_position_error < 0.5 * PX, out[True].reason


@pytest.mark.parametrize("max_width", [None, 160])
def test_a_prepared_target_registers_as_an_unprepared_one_without_its_half(shipped_scene,
                                                                           changed_shipped_world, max_width):
    """prepare_registrations makes the desired image's half of the final registration with the target:
    the decision is the unprepared target's to the bit, the registration derives nothing of the desired
    image any more (the process cache stays empty), and a bootstrap of another feature still works."""
    import dataclasses

    from servonav import registration
    from servonav.servo import bootstrap_twist, final_registration_twist, prepare_registrations

    cam = Camera(320, 240, 300.0, 300.0)
    goal = nadir(-0.15, -0.1, 0.25)
    here = goal.copy()
    here[:2, 3] += (7 * 0.25 / cam.fx, -3 * 0.25 / cam.fx)
    st = ServoSettings.make(dof=2, feature=FeatureSpec("mind"), final_registration="cfog",
                            max_width=max_width)
    plain = make_target(st, cam, *render(shipped_scene, cam, goal), goal)
    prepared = prepare_registrations(dataclasses.replace(plain), st)
    frame = render(changed_shipped_world, cam, here)
    registration.clear_reference_cache()
    expected = final_registration_twist(plain, frame, st)
    registration.clear_reference_cache()
    got = final_registration_twist(prepared, frame, st)
    assert not registration._REFERENCE_SPECTRA  # nothing of the desired image derived again
    assert got[1] == expected[1] and np.array_equal(got[0], expected[0])
    assert got[1]["shift_px"] == pytest.approx([-7, -3], abs=0.5)  # the camera moved 7 px right, 3 px up
    boot = bootstrap_twist(prepared, frame, dataclasses.replace(st, bootstrap_psr=0.0, bootstrap_max=None))
    assert boot[1] == bootstrap_twist(plain, frame, dataclasses.replace(st, bootstrap_psr=0.0,
                                                                        bootstrap_max=None))[1]
    # a navigation's targets come prepared
    from servonav.navigation import memory_targets

    mem = SensoryMemory([matrix_to_pose(goal)], [render(shipped_scene, cam, goal)[0]], camera_sensor(cam),
                        feature_info(st.feature))
    assert "_references" in memory_targets(mem, cam, st)(0).__dict__
    bare = dataclasses.replace(st, final_registration="none")
    assert "_references" not in memory_targets(mem, cam, bare)(0).__dict__


def test_a_prepared_reference_with_no_data_registers_as_the_plain_image():
    """A desired image with a no-data border (part of the view off the map) takes the masked
    transforms: a prepared Reference gives every search the plain array's result, to the bit."""
    from servonav import registration

    img = smooth_texture(320, 240, seed=5).astype(np.float32)
    ref, moving = img.copy(), np.roll(img, (3, -5), axis=(0, 1))
    ref[:, :20] = np.nan  # off the map
    spec = FeatureSpec("cfog", 1.0)
    prepared = registration.Reference(ref)
    prepared.prepare(spec, 160)
    small = registration.reduced(moving, 160)
    for search, plain, kept in (
            (lambda r: registration.pyramid_search(r, moving, spec, 160), ref, prepared),
            (lambda r: registration.feature_search(r, small, spec), registration.reduced(ref, 160),
             prepared.reduced(160))):
        registration.clear_reference_cache()
        expected = search(plain)
        registration.clear_reference_cache()
        assert search(kept) == expected
        assert not registration._REFERENCE_SPECTRA  # the prepared half read, nothing derived again
    assert registration.pyramid_search(prepared, moving, spec, 160).shift == pytest.approx((-5, 3), abs=0.3)
