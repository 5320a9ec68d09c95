"""Global bootstrap: registration (feature search, log-polar yaw and scale), its twist and gate."""

from pathlib import Path

import numpy as np
import pytest

from servonav.camera import Camera
from servonav.features import FeatureSpec
from servonav.geometry import inverse, matrix_to_pose, nadir, pose_to_matrix
from servonav.registration import (
    bootstrap,
    feature_search,
    phase_correlation,
    similarity_displacement,
    similarity_registration,
)
from servonav.render import render
from servonav.scene import PlanarScene
from servonav.servo import ServoSettings, bootstrap_twist, make_target, positioning_task
from servonav.worlds.kinematic import KinematicRobot

CAM = Camera(160, 120, 150.0, 150.0)
GOAL = nadir(-0.2, -0.1, 0.25)


def test_phase_correlation_finds_a_shift_and_rejects_noise():
    rng = np.random.default_rng(0)
    a = rng.random((120, 160)).astype(np.float32)
    b = np.roll(a, (7, -12), axis=(0, 1))
    pc = phase_correlation(a, b)
    assert pc.shift == pytest.approx((-12, 7), abs=0.3)
    assert pc.psr > 20
    noise = phase_correlation(a, rng.random((120, 160)).astype(np.float32))
    assert noise.psr < 8
    with pytest.raises(ValueError):
        phase_correlation(a, a[:, :100])


def test_feature_search_finds_the_shift_through_a_contrast_inversion(shipped_scene):
    """The search maximises the feature's own correlation: MIND's finds a view whose grey levels
    were inverted and unevenly lit (a lake that turned from dark to bright), ZN's cannot."""
    desired, _ = render(shipped_scene, CAM, GOAL)
    current, _ = render(shipped_scene, CAM, GOAL @ pose_to_matrix([0.03, -0.02, 0, 0, 0, 0]))
    gain = np.linspace(0.5, 1.5, current.shape[1], dtype=np.float32)[None]
    changed = (1.0 - current) * gain
    want = (-0.03 * CAM.fx / 0.25, 0.02 * CAM.fy / 0.25)  # image v points along -Y
    same = feature_search(desired, current, FeatureSpec("zn"))
    assert same.shift == pytest.approx(want, abs=0.5) and same.peak > 0.9
    mind = feature_search(desired, changed, FeatureSpec("mind", 1.0))
    assert mind.shift == pytest.approx(want, abs=0.5) and mind.psr > 4
    zn = feature_search(desired, changed, FeatureSpec("zn"))
    assert np.hypot(zn.shift[0] - want[0], zn.shift[1] - want[1]) > 2 or zn.peak < 0.2
    with pytest.raises(ValueError):
        feature_search(desired, desired[:, :100], FeatureSpec("zn"))


@pytest.mark.parametrize("offset", [
    [0.05, 0.02, 0, 0, 0, 0],
    [0.03, -0.04, 0.03, 0, 0, 0.3],
    [-0.06, 0.0, -0.02, 0, 0, -0.5],
])
def test_registration_recovers_translation_yaw_scale(shipped_scene, offset):
    """The displacement from the current camera to the desired one, from the two images alone."""
    start = GOAL @ pose_to_matrix(offset)
    desired, _ = render(shipped_scene, CAM, GOAL)
    current, _ = render(shipped_scene, CAM, start)
    yaw_scale = offset[2] != 0 or offset[5] != 0
    sim = similarity_registration(desired, current, (CAM.cx, CAM.cy), yaw_scale)
    got = matrix_to_pose(similarity_displacement(sim, CAM, 0.25))
    want = matrix_to_pose(inverse(start) @ GOAL)
    assert np.linalg.norm(got[:3] - want[:3]) < 0.004  # 4 mm of a 7 cm offset (2.4 px)
    assert abs(got[5] - want[5]) < 0.01


def test_registration_of_yaw_alone_keeps_the_scale(shipped_scene):
    """With the height known (``scale=False``: the altitude hold) the yaw and translation are
    registered and the scale is 1 exactly, no vertical displacement; with the scale free, the same
    views at one height still register near 1."""
    start = GOAL @ pose_to_matrix([0.03, -0.02, 0, 0, 0, 0.25])
    desired, _ = render(shipped_scene, CAM, GOAL)
    current, _ = render(shipped_scene, CAM, start)
    want = matrix_to_pose(inverse(start) @ GOAL)
    sim = similarity_registration(desired, current, (CAM.cx, CAM.cy), True, scale=False)
    got = matrix_to_pose(similarity_displacement(sim, CAM, 0.25))
    assert sim.scale == 1.0 and got[2] == pytest.approx(0.0, abs=1e-12)
    assert np.linalg.norm(got[:2] - want[:2]) < 0.004 and abs(got[5] - want[5]) < 0.01
    free = similarity_registration(desired, current, (CAM.cx, CAM.cy), True)
    assert abs(free.scale - 1.0) < 0.02


@pytest.mark.parametrize("offset", [[0.03, -0.02, 0.02, 0, 0, 0.2], [-0.02, 0.03, -0.02, 0, 0, -0.25]])
def test_yaw_and_scale_hypotheses_register_a_changed_view(shipped_scene, changed_shipped_world, monkeypatch,
                                                        offset):
    """Across a change of contrast (tiles re-contrasted, half inverted), the yaw-scale hypotheses
    scored by MIND's correlation register the view even when the log-polar estimate is wrong (here
    forced so); scored by ZN's, they do not."""
    import servonav.registration as reg

    world = changed_shipped_world
    start = GOAL @ pose_to_matrix(offset)
    desired, _ = render(shipped_scene, CAM, GOAL)
    current, _ = render(world, CAM, start)
    want = matrix_to_pose(inverse(start) @ GOAL)
    monkeypatch.setattr(reg, "rotation_scale", lambda a, b: (1.0, 1.4))

    def error(kind):
        sim = similarity_registration(desired, current, (CAM.cx, CAM.cy), True, FeatureSpec(kind, 1.0))
        got = matrix_to_pose(similarity_displacement(sim, CAM, 0.25))
        return np.linalg.norm(got[:3] - want[:3]), abs(got[5] - want[5])

    pos, yaw = error("mind")
    assert pos < 0.006 and yaw < np.deg2rad(3)  # a 5° grid, 6 mm of a 4 cm offset
    assert error("zn")[0] > 0.02


def _bootstrap(scene, start, **kw):
    desired, _ = render(scene, CAM, GOAL)
    current, _ = render(scene, CAM, start)
    return bootstrap(desired, current, CAM, 0.25, rotation_and_scale=False, spec=FeatureSpec("zn"),
                     min_psr=8.0, **kw)


def test_gate_refuses_weak_or_too_far_peaks_and_says_so(shipped_scene):
    near = GOAL @ pose_to_matrix([0.05, 0.02, 0, 0, 0, 0])
    twist, dec = _bootstrap(shipped_scene, near, max_displacement=0.1)
    assert twist is not None and dec.applied and dec.cost_after < dec.cost_before
    assert np.linalg.norm(twist[:2] - [-0.05, -0.02]) < 0.003
    twist, dec = _bootstrap(shipped_scene, near, max_displacement=0.02)  # the plan expects 2 cm
    assert twist is None and not dec.applied and "beyond" in dec.reason
    elsewhere = nadir(0.3, 0.2, 0.25)  # no overlap with the desired view: no true peak
    twist, dec = _bootstrap(shipped_scene, elsewhere, max_displacement=None)
    assert twist is None and not dec.applied and dec.reason.startswith("refused")


@pytest.mark.parametrize("dof", [2, 4, 6])
def test_bootstrap_then_pyramid_from_a_quarter_of_the_view(shipped_scene, dof):
    """From 6.7 cm (a quarter of the 27 cm view), plain ZN fails; bootstrap + pyramid arrives, and
    the result logs the gate's decision."""
    off = [0.047, 0.047, 0, 0, 0, 0]
    if dof >= 4:
        off[2], off[5] = 0.02, 0.3
    if dof == 6:
        off[3], off[4] = 0.03, -0.02
    start = GOAL @ pose_to_matrix(off)
    view = lambda M: render(shipped_scene, CAM, M)  # noqa: E731
    out = {}
    for name, kw in (("plain", {}), ("bootstrap", {"levels": 4, "bootstrap": True})):
        st = ServoSettings.make(dof=dof, feature=FeatureSpec("zn"), eps_o=1e-3, **kw)
        target = make_target(st, CAM, *view(GOAL), GOAL)
        robot = KinematicRobot(view, start)
        out[name] = positioning_task(robot, target, st, "navigability", GOAL, robot.true_pose, log=False)
    assert out["plain"].position_error > 0.005
    res = out["bootstrap"]
    assert res.converged and res.position_error < 5e-4
    assert res.bootstrap["applied"] and res.bootstrap["reason"].startswith("applied")
    assert res.to_json()["bootstrap"]["psr"] > 8
    assert res.level_switches == []  # after the bootstrap, the finest level only


def test_refused_bootstrap_leaves_the_robot_to_the_servo(shipped_scene):
    st = ServoSettings.make(dof=2, feature=FeatureSpec("zn"), eps_o=1e-3, bootstrap=True,
                            bootstrap_max=0.01)
    view = lambda M: render(shipped_scene, CAM, M)  # noqa: E731
    target = make_target(st, CAM, *view(GOAL), GOAL)
    start = GOAL @ pose_to_matrix([0.02, 0.0, 0, 0, 0, 0])
    robot = KinematicRobot(view, start)
    res = positioning_task(robot, target, st, "evaluation", GOAL, robot.true_pose)
    assert not res.bootstrap["applied"] and "beyond" in res.bootstrap["reason"]
    assert res.converged  # the servo alone, from where the robot was
    first = res.poses[0][:3]
    assert np.linalg.norm(first - start[:3, 3]) < 0.005  # no 2 cm jump on the first iteration


def test_bootstrap_in_an_evaluation_task_with_early_exit(shipped_scene):
    """Planning's evaluation tasks (early exit on moving away) with the bootstrap's first move."""
    st = ServoSettings.make(dof=2, feature=FeatureSpec("zn"), eps_o=1e-3, bootstrap=True, levels=4,
                            give_up_ratio=3.0)
    view = lambda M: render(shipped_scene, CAM, M)  # noqa: E731
    target = make_target(st, CAM, *view(GOAL), GOAL)
    robot = KinematicRobot(view, GOAL @ pose_to_matrix([0.047, 0.047, 0, 0, 0, 0]))
    res = positioning_task(robot, target, st, "evaluation", GOAL, robot.true_pose)
    assert res.bootstrap["applied"] and res.converged


def test_bootstrap_carries_a_memory_chain_across_changed_appearance(shipped_scene, changed_shipped_world):
    """Memory images every 8 cm (40 % of the view's short side) from the model, navigated in a world
    whose tiles were re-contrasted and half inverted, pyramid MIND: each element's bootstrap (gated
    by the hop) registers the view and the robot arrives; without it the pyramid alone loses the
    chain and ends far from the last element."""
    from servonav.lost import lost_targets, place_floors
    from servonav.memory import SensoryMemory, camera_sensor, feature_info
    from servonav.navigation import hybrid_servo_navigation

    world = changed_shipped_world
    poses = [nadir(x, -0.05 + 0.1 * np.sin(4 * x), 0.25) for x in np.arange(-0.3, 0.3 + 1e-9, 0.08)]
    out = {}
    for boot in (False, True):
        st = ServoSettings.make(dof=2, feature=FeatureSpec("mind", 1.0), levels=4, bootstrap=boot)
        memory = SensoryMemory([matrix_to_pose(M) for M in poses],
                               [render(shipped_scene, CAM, M)[0] for M in poses],
                               camera_sensor(CAM), feature_info(st.feature))
        memory.lost_floors = place_floors(memory, lost_targets(memory, CAM, st),
                                          lambda M: render(shipped_scene, CAM, M), CAM)
        start = poses[0].copy()
        start[:2, 3] += (0.02, 0.015)
        robot = KinematicRobot(lambda M: render(world, CAM, M), start)
        out[boot] = hybrid_servo_navigation(robot, memory, CAM, st, truth=robot.true_pose,
                                            goal_wMc=poses[-1], max_iterations=st.eps_t * len(poses))
    assert out[True].completed and out[True].final_position_error < 2 * 0.25 / CAM.fx
    assert out[False].final_position_error > 0.05


def test_a_lost_alarm_gets_one_recovery_by_the_bootstrap(shipped_scene):
    """Memory every 2 cm; the robot starts 6.6 cm from element 0, so the start-of-task bootstrap is
    refused by the hop gate (3 cm) and plain ZN converges in a false minimum: without the bootstrap
    the lost check ends the mission there; with it, the lost alarm's recovery (the registration
    without the hop bound) moves the robot and the mission completes. From an unrelated place the
    recovery's gate refuses and the robot stays lost."""
    from servonav.memory import SensoryMemory
    from servonav.navigation import hybrid_servo_navigation

    poses = [nadir(x, -0.1, 0.25) for x in (-0.2, -0.18, -0.16)]
    memory = SensoryMemory([matrix_to_pose(M) for M in poses],
                           [render(shipped_scene, CAM, M)[0] for M in poses], {}, {})

    def run(start, boot):
        st = ServoSettings.make(dof=2, feature=FeatureSpec("zn"), bootstrap=boot)
        robot = KinematicRobot(lambda M: render(shipped_scene, CAM, M), start)
        return hybrid_servo_navigation(robot, memory, CAM, st, truth=robot.true_pose, goal_wMc=poses[-1])

    start = poses[0].copy()
    start[:2, 3] += (0.047, 0.047)
    plain = run(start, False)
    assert not plain.completed and "element 0 of 0–2: lost" in plain.reason and not plain.recoveries
    res = run(start, True)
    assert res.completed and res.final_position_error < 1e-3
    assert len(res.recoveries) == 1 and res.recoveries[0].startswith("element 0: lost")
    assert "applied" in res.to_json()["recoveries"][0]
    far = run(nadir(0.35, 0.25, 0.25), True)
    assert not far.completed and "lost" in far.reason and not far.recoveries


NAIP = Path(__file__).resolve().parents[2] / "shared" / "data" / "naip"


@pytest.mark.skipif(not any(NAIP.glob("*_2009*.tif")) or not any(NAIP.glob("*_2012*.tif")),
                    reason="../shared/data/naip absent")
def test_a_translation_bootstrap_near_its_target_is_not_refused_by_interpolation():
    """NAIP 2009 model, 2012 world, a robot 3.6 m from its element (a planned mission's start): the
    search puts the element 1.2 px away (psr 4.5), where warping the image to check the cost blurs
    it more than the shift gains (1.12 against 1.06). A translation's peak is its own check: the
    bootstrap applies it, and the task then skips the coarse levels, which from there walked 255 m
    away."""
    model = PlanarScene.from_file(next(NAIP.glob("*_2009*.tif")))
    world = PlanarScene.from_file(next(NAIP.glob("*_2012*.tif")))
    cam = Camera(160, 120, 75.0, 75.0)
    element, start = nadir(-939.8, -74.3, 250.0), nadir(-936.8, -72.3, 250.0)
    d, dm = render(model, cam, element)
    w, wm = render(world, cam, start)
    d, w = np.where(dm, d, np.nan).astype(np.float32), np.where(wm, w, np.nan).astype(np.float32)
    kw = {"rotation_and_scale": False, "spec": FeatureSpec("mind", 1.0), "min_psr": 4.0,
          "max_displacement": 60.0}
    assert bootstrap(d, w, cam, 250.0, check_cost=True, **kw)[0] is None  # what the cost check did
    st = ServoSettings.make(dof=2, feature=FeatureSpec("mind", 1.0), bootstrap=True, bootstrap_max=60.0)
    twist, dec = bootstrap_twist(make_target(st, cam, *render(model, cam, element), element), (w, wm), st)
    assert dec["applied"] and np.linalg.norm(twist[:2] - (-3.0, 2.0)) < 0.6  # camera y = −world y


@pytest.mark.parametrize("kind", ["zn", "mind", "cfog"])
def test_single_precision_search_matches_double(kind):
    """The correlations run in single precision (registration.SPECTRA_DTYPE): on a view with a masked
    border and noise the peak, its shift and its psr are those of double precision to 1e-5."""
    from servonav import registration
    from servonav.synth import aerial_texture

    tex = aerial_texture(260, 200, seed=4).astype(np.float32)
    ref = tex[30:150, 40:200].copy()
    mov = tex[41:161, 23:183].copy() + np.random.default_rng(1).normal(0, 15, (120, 160)).astype(np.float32)
    mov[:, :12] = np.nan  # a border without data
    out = {dtype: registration.feature_search(ref, mov, registration.FeatureSpec(kind, 1.0), dtype=dtype)
           for dtype in (np.float64, np.float32)}
    a, b = out[np.float64], out[np.float32]
    np.testing.assert_allclose(b.shift, a.shift, atol=1e-5)
    assert b.psr == pytest.approx(a.psr, rel=1e-5) and b.peak == pytest.approx(a.peak, abs=1e-5)
    np.testing.assert_allclose(a.shift, (17.0, -11.0), atol=0.5)  # and it is the right one


@pytest.mark.parametrize("kind", ["zn", "mind", "cfog"])
def test_full_views_correlate_by_box_sums_as_the_masked_transforms_do(kind):
    """Two views without a masked pixel take their overlaps' statistics from integral images (one
    inverse transform instead of six): the ρ surface is the masked transforms' to 1e-5, its peak at
    the same shift, and a full view against a masked one takes the transforms."""
    import dataclasses

    from servonav import registration
    from servonav.synth import aerial_texture

    tex = aerial_texture(260, 200, seed=4).astype(np.float32)
    ref = tex[30:150, 40:200].copy()
    mov = tex[41:161, 23:183].copy() + np.random.default_rng(1).normal(0, 15, (120, 160)).astype(np.float32)
    spec = registration.FeatureSpec(kind, 1.0)
    A, B = registration._spectra(spec, ref), registration._spectra(spec, mov)
    assert A.full and B.full
    box = registration._surface(A, B, 0.6)
    fft = registration._surface(dataclasses.replace(A, full=False), dataclasses.replace(B, full=False), 0.6)
    np.testing.assert_array_equal(box[1], fft[1])
    np.testing.assert_allclose(box[0][box[1]], fft[0][fft[1]], atol=1e-5)
    assert np.argmax(box[0]) == np.argmax(fft[0])
    np.testing.assert_allclose(registration.feature_search(ref, mov, spec).shift, (17.0, -11.0), atol=0.5)
    mov[:, :12] = np.nan
    M = registration._spectra(spec, mov)
    assert not M.full
    np.testing.assert_allclose(registration._search(A, M, 0.6).shift, (17.0, -11.0), atol=0.5)


def test_a_flat_overlap_is_not_scored_whatever_the_precision():
    """Shifts whose overlap is flat in one view (a uniform field: most of this moving view) have no
    correlation; scored, the transforms' rounding made ρ reach 1215 there (box sums in double against a
    single-precision cross term). They are left out alike by the full views' box sums and the masked
    transforms, in single and double precision."""
    import dataclasses

    from servonav import registration
    from servonav.synth import aerial_texture

    tex = np.full((400, 400), 116.0, np.float32)
    texture = aerial_texture(400, 400, seed=4).astype(np.float32)
    tex[:, :150], tex[300:, :] = texture[:, :150], texture[300:, :]  # an L of texture, uniform elsewhere
    ref, mov = tex[100:220, 120:280].copy(), tex[190:310, 160:320].copy()  # mov: 10 textured rows
    spec = registration.FeatureSpec("mind", 1.0)
    for dtype in (np.float32, np.float64):
        A, B = registration._spectra(spec, ref, dtype), registration._spectra(spec, mov, dtype)
        box = registration._surface(A, B, 0.6)
        masked = dataclasses.replace(A, full=False), dataclasses.replace(B, full=False)
        fft = registration._surface(*masked, 0.6)
        np.testing.assert_array_equal(box[1], fft[1])
        assert box[0].max() <= 1.0 and fft[0].max() <= 1.0
        assert box[0].max() == pytest.approx(fft[0].max(), abs=1e-6)


@pytest.mark.parametrize("masked", [False, True])
def test_the_pyramid_search_finds_the_full_resolution_shift(masked):
    """Every shift on the level at most 160 px wide, then a climb at full resolution from its peak:
    the same shift as the search over every full-resolution shift (full views and masked ones),
    each climbed shift's ρ that of the full-resolution surface; the psr is the coarse level's."""
    import cv2

    from servonav import registration
    from servonav.synth import aerial_texture

    tex = aerial_texture(700, 520, seed=6).astype(np.float32)
    spec = registration.FeatureSpec("cfog", 1.0)
    rng = np.random.default_rng(2)
    for _ in range(3):
        du, dv = rng.uniform(-25, 25, 2)
        moved = cv2.warpAffine(tex, np.float32([[1, 0, du], [0, 1, dv]]), tex.shape[::-1])
        ref, mov = tex[90:330, 120:440].copy(), moved[90:330, 120:440].copy()
        if masked:
            mov[:30] = np.nan
        whole = registration.feature_search(ref, mov, spec)
        pyramid = registration.pyramid_search(ref, mov, spec, 160)
        assert pyramid.shift == pytest.approx(whole.shift, abs=1e-3)
        assert pyramid.shift == pytest.approx((du, dv), abs=0.3)
        coarse = registration.feature_search(registration.reduced(ref, 160), registration.reduced(mov, 160),
                                             spec)
        assert pyramid.psr == coarse.psr
    A, B = registration._spectra(spec, ref), registration._spectra(spec, mov)
    rho, valid = registration._surface(A, B, 0.6)
    shifts = [(round(du), round(dv)), (round(du) + 1, round(dv) - 1), (0, 0)]
    for s, r in zip(shifts, registration._rho_many(A, B, shifts, 0.6), strict=True):
        assert r == pytest.approx(rho[s[1], s[0]], abs=1e-5)
    far = (int(0.9 * 320), 0)  # an overlap under 60 %: not a shift
    assert registration._rho_many(A, B, [far], 0.6)[0] == -np.inf and not valid[far[1], far[0]]
    small = registration.reduced(ref, 160), registration.reduced(mov, 160)
    assert registration.pyramid_search(*small, spec, 160) == registration.feature_search(*small, spec)
