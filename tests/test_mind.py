"""MIND, the appearance-invariant feature: invariance, interaction matrix, servo on changed imagery."""

import numpy as np
import pytest

from servonav.camera import Camera
from servonav.features import MIND_CHANNELS, FeatureSpec, feature, image_cost, mind
from servonav.geometry import nadir
from servonav.render import render
from servonav.servo import ServoSettings, make_target, positioning_task
from servonav.synth import smooth_texture
from servonav.worlds.kinematic import KinematicRobot

CAM = Camera(160, 120, 150.0, 150.0)  # 0.27 x 0.2 m view at 0.25 m


def test_mind_is_invariant_to_local_contrast_changes_and_inversion():
    img = smooth_texture(160, 120, seed=4).astype(np.float32)
    mask = np.ones(img.shape, bool)
    ch, valid = mind(img, mask, 1.0)
    assert ch.shape == (MIND_CHANNELS, 120, 160) and valid.all()
    assert float(ch.min()) > 0 and float(ch.max()) <= 1.0 + 1e-6
    for changed in (255 - img, 0.4 * img + 60):  # inversion, affine change
        ch2, _ = mind(changed, mask, 1.0)
        assert float(np.abs(ch2 - ch).max()) < 1e-3
    # ZN is invariant to the affine change but not to the inversion; MIND is to both
    spec = FeatureSpec("mind", 1.0)
    assert image_cost(spec, 255 - img, img) < 1e-4
    assert image_cost(FeatureSpec("zn"), 255 - img, img) > 3.9  # ZN cost 2 (1 - ρ), ρ = -1
    s, m = feature(spec, img)
    assert s.shape == m.shape == (MIND_CHANNELS * img.size,)
    assert abs(float(s[m].mean())) < 1e-4 and float(s[m].std()) == pytest.approx(1.0, abs=1e-3)
    nodata = mask.copy()
    nodata[60, 80] = False  # a no-data pixel spoils its patches only
    _, v2 = mind(img, nodata, 1.0)
    assert not v2[60, 80] and not v2[60, 84] and v2[60, 100] and v2.sum() > 0.95 * v2.size


def test_mind_interaction_matrix_against_finite_differences(interaction_columns):
    """Each channel is treated as an image attached to the scene (its own gradients, Eq. 2.24); the
    descriptor is not a smooth function of the grey levels, so the analytic columns agree with the
    central differences of the error to ~25 %, with the right sign and scale (a wrong focal, depth or
    normalisation factor fails)."""
    st = ServoSettings.make(dof=6, feature=FeatureSpec("mind", 1.0))
    for j, (rel, scale) in enumerate(interaction_columns(st, Camera(160, 120, 200.0, 200.0))):
        assert rel < 0.35, (j, rel)
        assert 0.85 < scale < 1.25, (j, scale)


def _task(model, world, start, goal, spec, levels):
    st = ServoSettings.make(dof=2, feature=spec, levels=levels)
    target = make_target(st, CAM, *render(model, CAM, goal), goal)
    robot = KinematicRobot(lambda M: render(world, CAM, M), start)
    return positioning_task(robot, target, st, "navigability", goal, robot.true_pose, log=False)


def test_pyramid_mind_reaches_the_goal_on_changed_imagery(shipped_scene, changed_shipped_world):
    """World = the model with its tiles re-contrasted and half of them inverted. From 2.5 cm (12 % of
    the view) in 6 directions, 2 DoF: ZN and pyramid ZN end far from the goal, pyramid MIND within
    2 ground pixels (3.3 mm) from most."""
    world = changed_shipped_world
    goal = nadir(-0.15, -0.1, 0.25)
    tol = 2 * 0.25 / CAM.fx
    starts = []
    for i in range(6):
        a = 2 * np.pi * i / 6
        s = goal.copy()
        s[:2, 3] += 0.025 * np.array([np.cos(a), np.sin(a)])
        starts.append(s)

    def hits(spec, levels):
        return sum(_task(shipped_scene, world, s, goal, spec, levels).position_error < tol for s in starts)

    assert hits(FeatureSpec("zn"), 4) <= 2
    assert hits(FeatureSpec("mind", 1.0), 4) >= 5


def test_the_finest_level_runs_before_a_task_ends(shipped_scene):
    """A coarse level that converges hands over to the finer one: the task's stopping criterion is
    judged on the finest level's own command, never on the coarse command of the switch."""
    goal = nadir(-0.2, -0.1, 0.25)
    start = goal.copy()
    start[:2, 3] += (0.02, -0.015)
    for spec in (FeatureSpec("zn"), FeatureSpec("mind", 1.0)):
        r = _task(shipped_scene, shipped_scene, start, goal, spec, 3)
        assert r.converged and len(r.level_switches) == 2
        assert r.iterations > r.level_switches[-1]
        assert r.position_error < 2 * 0.25 / CAM.fx
