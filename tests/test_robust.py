"""Robust M-estimators in the servo loop (``[servo] robust = "huber" | "tukey"``, beyond the thesis).

Scene: the 0.8 x 0.6 m aerial print, 160 x 120 camera 0.25 m above it. The desired image always comes
from the model; the world differs from it by a changed "building" (an 80 x 80 px = 10 x 10 cm patch of
the texture replaced by another part of the print, 1/3 of the view) or an occluder. The tasks run to
the navigability criterion (‖u‖ < ε_v, what the navigation stage uses) so that the final error is
where each law converges, not where it first crossed ε_d.
"""

from __future__ import annotations

import numpy as np
import pytest

from servonav.control import ControlLaw
from servonav.features import FeatureSpec
from servonav.geometry import nadir, pose_to_matrix
from servonav.mission import MissionError, load_mission
from servonav.render import render
from servonav.scene import PlanarScene
from servonav.servo import ServoSettings, current_error, make_target, positioning_task
from servonav.worlds.kinematic import KinematicRobot
from servonav.worlds.world import Occluder, World

GOAL = nadir(0.0, 0.0, 0.25)
OFFSET = {2: [0.012, -0.008, 0, 0, 0, 0], 4: [0.01, -0.008, 0.01, 0, 0, 0.05],
          6: [0.01, -0.008, 0.01, 0.02, -0.02, 0.05]}


@pytest.fixture(scope="module")
def changed_scene(aerial_tex) -> PlanarScene:
    """The print with a 10 x 10 cm block replaced by another part of it (a rebuilt block)."""
    tex = aerial_tex.copy()
    tex[190:270, 330:410] = aerial_tex[20:100, 20:100]
    return PlanarScene(tex, (0.8, 0.6))


def servo(model, world, camera, dof, robust, criterion="navigability", **kw):
    kw = {"eps_o": 1e-3, "eps_t": 400, "eps_v": 1e-5} | kw
    st = ServoSettings.make(dof=dof, feature=FeatureSpec("zn"), robust=robust, **kw)
    target = make_target(st, camera, *render(model, camera, GOAL), GOAL)
    robot = KinematicRobot(world.view, GOAL @ pose_to_matrix(OFFSET[dof]))
    return positioning_task(robot, target, st, criterion, GOAL, robot.true_pose)


@pytest.mark.parametrize("dof", [4, 6])
def test_robust_converges_closer_on_a_changed_building(scene, changed_scene, camera, dof):
    world = World(changed_scene, camera)
    plain = servo(scene, world, camera, dof, "none")
    assert plain.converged, plain.reason
    assert plain.position_error > 2e-3  # the changed block pulls plain ZN millimetres off the goal
    for robust in ("huber", "tukey"):
        r = servo(scene, world, camera, dof, robust)
        assert r.converged, (robust, r.reason)
        assert r.position_error < 0.5 * plain.position_error, (robust, r.position_error)
    tukey = servo(scene, world, camera, dof, "tukey")
    assert tukey.position_error < 5e-4  # redescending: the changed block is ignored, within ε_d


def test_robust_converges_closer_with_an_occluder(scene, camera):
    world = World(scene, camera, occluders=[Occluder((0.06, 0.05), (0.04, 0.02), value=30.0)])
    plain = servo(scene, world, camera, 4, "none")
    for robust in ("huber", "tukey"):
        r = servo(scene, world, camera, 4, robust)
        assert r.converged, r.reason
        assert r.position_error < 0.5 * plain.position_error, (robust, r.position_error,
                                                                plain.position_error)


@pytest.mark.parametrize("dof", [2, 4, 6])
@pytest.mark.parametrize("robust", ["none", "huber", "tukey"])
def test_unchanged_world_reaches_eps_d(scene, camera, dof, robust):
    r = servo(scene, World(scene, camera), camera, dof, robust, criterion="evaluation")
    assert r.converged, r.reason
    assert r.position_error < 5e-4


@pytest.mark.parametrize("law,dof", [("levenberg-marquardt", 4), ("gradient", 2)])
def test_robust_other_laws(scene, changed_scene, camera, law, dof):
    """The weighted H_w also serves LM (H_w + μ diag H_w) and the normalised gradient (λmax(H_w))."""
    r = servo(scene, World(changed_scene, camera), camera, dof, "tukey", law=law, eps_t=1000)
    assert r.converged, r.reason
    assert r.position_error < 5e-4


def _law_and_error(scene, changed_scene, camera, robust, c=None,
                   pose=(0.003, -0.002, 0.004, 0.01, 0, 0.02)):
    st = ServoSettings.make(dof=6, feature=FeatureSpec("zn"))
    target = make_target(st, camera, *render(scene, camera, GOAL), GOAL)
    img, mask = render(changed_scene, camera, GOAL @ pose_to_matrix(pose))
    e, common = current_error(target, img, mask)
    return target, ControlLaw(target.L, target.support, st.dof, robust=robust, robust_c=c), e, common


def test_weighted_normal_matrix_is_exact(scene, changed_scene, camera):
    """H_w = P w (the 21 column products) equals Lᵀ W L; with c → ∞ the law is the plain one."""
    target, law, e, _ = _law_and_error(scene, changed_scene, camera, "huber")
    u = law.velocity(e)
    w = law.weights.astype(np.float64)
    L = target.L.astype(np.float64)
    g = L.T @ (w * e)
    H = L.T @ (L * w[:, None])
    np.testing.assert_allclose(u, -np.linalg.solve(H, g), rtol=2e-3, atol=1e-6)
    _, wide, _, _ = _law_and_error(scene, changed_scene, camera, "huber", c=1e12)
    plain = ControlLaw(target.L, target.support, tuple(range(6)))
    # float32 H_w against the float64 plain H: 1e-5 relative, times cond(H)
    np.testing.assert_allclose(wide.velocity(e), plain.velocity(e), rtol=5e-3, atol=1e-6)
    assert not hasattr(plain, "P")  # the plain law pays nothing for the option


def test_tukey_rejects_the_changed_block(scene, changed_scene, camera):
    """Near the goal (0.5 mm off), pixels of the rebuilt block get (near-)zero Tukey weight, the rest
    keep most of theirs."""
    import cv2

    near = (0.0005, -0.0003, 0.0005, 0.001, 0, 0.002)
    _, law, e, common = _law_and_error(scene, changed_scene, camera, "tukey", pose=near)
    law.velocity(e)
    w = law.weights.reshape(camera.height, camera.width)
    a = render(scene, camera, GOAL)[0]
    b = render(changed_scene, camera, GOAL)[0]
    changed = cv2.dilate((np.abs(a - b) > 1).astype(np.uint8), np.ones((9, 9), np.uint8)) > 0
    inside = cv2.erode(changed.astype(np.uint8), np.ones((25, 25), np.uint8)) > 0
    assert 0.1 < changed.mean() < 0.6 and inside.sum() > 500
    assert np.mean(w[inside] < 0.2) > 0.5  # most of the changed block is (nearly) rejected
    assert np.median(w[~changed & common.reshape(w.shape)]) > 0.7
    assert not np.any(w[~common.reshape(w.shape)])  # off the common support: weight 0


def test_lost_pixels_are_excluded(scene, camera):
    """Pixels valid at the goal but missing now get weight 0 (the robust H is on the common support)."""
    st = ServoSettings.make(dof=2, feature=FeatureSpec("zn"), robust="huber")
    target = make_target(st, camera, *render(scene, camera, GOAL), GOAL)
    law = target.law(st)
    img, mask = render(scene, camera, GOAL)
    mask = mask.copy()
    mask[:, :40] = False
    e, common = current_error(target, np.where(mask, img, np.nan), mask)
    law.velocity(e, common)
    assert np.all(law.weights[~common] == 0)
    assert np.linalg.norm(law.velocity(e, common)) < 1e-4  # at the goal: no motion


def test_mission_key(tmp_path, aerial_tex):
    import cv2

    cv2.imwrite(str(tmp_path / "tex.png"), aerial_tex)
    body = ('[scene]\ntexture = "tex.png"\nsize_m = [0.8, 0.6]\n[camera]\nwidth = 160\nheight = 120\n'
            'fx = 200.0\n[servo]\nrobust = "{r}"\n[[goals]]\npose = [0.0, 0.0, 0.25, 3.14159, 0, 0]\n'
            '[[goals]]\npose = [0.1, 0.0, 0.25, 3.14159, 0, 0]\n')
    p = tmp_path / "m.toml"
    p.write_text(body.format(r="tukey"))
    assert load_mission(p).settings.robust == "tukey"
    p.write_text(body.replace('robust = "{r}"\n', ""))
    assert load_mission(p).settings.robust == "none"
    p.write_text(body.format(r="cauchy"))
    with pytest.raises(MissionError, match="servo.robust"):
        load_mission(p)
    with pytest.raises(ValueError, match="robust"):
        ControlLaw(np.ones((4, 6)), np.ones(4, bool), (0, 1), robust="cauchy")
