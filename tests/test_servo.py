import dataclasses

import numpy as np
import pytest

from servonav.features import FeatureSpec, image_cost
from servonav.geometry import nadir, pose_to_matrix
from servonav.outcome import Outcome
from servonav.render import render
from servonav.servo import ServoSettings, make_target, positioning_task
from servonav.worlds.kinematic import KinematicRobot


def run(scene, camera, start, goal, dof=2, feature="zn", law="gauss-newton", **kw):
    st = ServoSettings.make(dof=dof, feature=FeatureSpec(feature), law=law, eps_o=1e-3, **kw)
    view = lambda M: render(scene, camera, M)  # noqa: E731
    target = make_target(st, camera, *view(goal), goal)
    robot = KinematicRobot(view, start)
    return positioning_task(robot, target, st, "evaluation", goal, robot.true_pose)


@pytest.mark.parametrize("feature", ["luminance", "zn", "gzn"])
def test_interaction_matrix_matches_finite_differences(camera, feature, interaction_columns):
    """On a smooth texture every column of the analytic L (exact ZN terms included) equals the
    central difference of the error along that twist: relative error under 10 % and a least-squares
    scale within 5 % of 1 (a wrong focal, depth or normalisation factor fails)."""
    st = ServoSettings.make(dof=6, feature=FeatureSpec(feature, 1.5))
    for j, (rel, scale) in enumerate(interaction_columns(st, camera)):
        assert rel < 0.1, (j, rel)
        assert abs(scale - 1.0) < 0.05, (j, scale)


@pytest.mark.parametrize("texture", ["synthetic", "shipped"])
@pytest.mark.parametrize("dof,offset", [
    (2, [0.015, -0.01, 0, 0, 0, 0]),
    (4, [0.01, 0.008, 0.02, 0, 0, 0.08]),
    (6, [0.01, -0.008, 0.015, 0.03, -0.02, 0.05]),
])
def test_converges_from_centimetres(scene, shipped_scene, camera, dof, offset, texture):
    goal = nadir(0.05, 0.02, 0.25) if texture == "synthetic" else nadir(-0.3, -0.1, 0.25)
    start = goal @ pose_to_matrix(np.array([0, 0, 0, 0, 0, 0]) + offset)
    res = run(scene if texture == "synthetic" else shipped_scene, camera, start, goal, dof=dof)
    assert res.converged and res.outcome is Outcome.CONVERGED, res.reason
    assert res.position_error < 5e-4


@pytest.mark.parametrize("law", ["levenberg-marquardt", "gradient"])
def test_other_laws_converge(scene, camera, law):
    goal = nadir(0.0, 0.0, 0.25)
    res = run(scene, camera, nadir(0.008, -0.006, 0.25), goal, law=law, eps_t=800)
    assert res.converged and res.outcome is Outcome.CONVERGED, res.reason


def test_fails_when_view_leaves_texture(scene, shipped_scene, camera):
    for sc, x in ((scene, 0.42), (shipped_scene, 0.52)):  # start view mostly beyond the east edge
        goal = nadir(x - 0.42, 0.0, 0.25)
        res = run(sc, camera, nadir(x, 0.0, 0.25), goal)
        assert not res.converged and res.outcome is Outcome.LEFT_TEXTURE
        assert "texture" in res.reason and res.to_json()["outcome"] == "left the texture"


def test_textureless_view_is_singular(camera):
    from servonav.scene import PlanarScene

    flat = PlanarScene(np.full((300, 400), 90.0, np.float32), (0.8, 0.6))
    res = run(flat, camera, nadir(0.01, 0, 0.25), nadir(0, 0, 0.25))
    assert not res.converged and res.outcome is Outcome.SINGULAR and "singular" in res.reason


def test_navigability_criterion_without_ground_truth(scene, camera):
    st = ServoSettings.make(dof=2, feature=FeatureSpec("zn"))
    goal = nadir(0.0, 0.0, 0.25)
    view = lambda M: render(scene, camera, M)  # noqa: E731
    target = make_target(st, camera, *view(goal), goal)
    robot = KinematicRobot(view, nadir(0.01, 0.01, 0.25))
    res = positioning_task(robot, target, st, "navigability")
    assert res.converged and res.final_wMc is None
    assert np.linalg.norm(robot.wMc[:3, 3] - goal[:3, 3]) < 1e-3


def test_zn_invariant_to_affine_illumination(scene, camera):
    img, _ = render(scene, camera, nadir())
    spec = FeatureSpec("zn")
    assert image_cost(spec, 1.3 * img - 20, img) < 1e-6
    assert image_cost(FeatureSpec("luminance"), 1.3 * img - 20, img) > 100


def test_visp_photometric_scenario():
    """ViSP's photometricVisualServoing scenario converges in fewer iterations than ViSP (250 here)."""
    import sys
    from pathlib import Path

    klimt = Path("/usr/share/visp-images-data/ViSP-images/Klimt/Klimt.pgm")
    if not klimt.is_file():
        pytest.skip("visp-images-data not installed")
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    from bench_servo import ours

    r = ours("zn")
    assert r["converged"] and r["iterations"] <= 250
    assert r["position_error_m"] < 5e-4 and r["rotation_error_rad"] < 5e-4


# Each stopping criterion of the loop, pinned: the outcome it gives and the iteration it fires at,
# with the others out of the way.
def test_evaluation_criterion_needs_every_angle_within_eps_o(scene, camera):
    """At the goal's position, but 0.02 rad off in yaw, which a 2-DoF task does not control: the
    evaluation criterion (ε_d and each of the three angles under ε_o) never holds; the task stalls."""
    goal = nadir(0.0, 0.0, 0.25)
    start = goal @ pose_to_matrix(np.array([0, 0, 0, 0, 0, 0.02]))
    res = run(scene, camera, start, goal, eps_t=60)
    assert res.outcome is not Outcome.CONVERGED and not res.converged, res.reason
    assert res.position_error < 1e-3  # the position alone would have passed ε_d


def test_false_convergence_fires_where_the_command_crawls_far_from_the_goal(scene, camera):
    """A gain so low that ‖u‖ is under 3 ε_v while the step is under a fifth of the 1 cm still to
    go: with the planner's rule on, the task fails at its first iteration as a false convergence;
    without it, it crawls on."""
    goal = nadir(0.0, 0.0, 0.25)
    start = nadir(0.01, 0.0, 0.25)
    res = run(scene, camera, start, goal, gain=0.01, eps_v=1e-3, false_convergence=True, eps_t=50)
    assert res.outcome is Outcome.FALSE_CONVERGENCE and res.iterations == 1, (res.outcome, res.reason)
    off = run(scene, camera, start, goal, gain=0.01, eps_v=1e-3, false_convergence=False, eps_t=50)
    assert off.outcome is not Outcome.FALSE_CONVERGENCE and off.iterations > 1


def test_stall_fires_after_five_still_iterations(scene, camera):
    """A command that moves the camera less than a hundredth of ε_d per iteration, far from the goal:
    the task stops as stalled after 5 such iterations, not at its budget."""
    goal = nadir(0.0, 0.0, 0.25)
    res = run(scene, camera, nadir(0.01, 0.0, 0.25), goal, gain=1e-6, eps_t=200)
    assert res.outcome is Outcome.STALLED and res.iterations == 5, (res.outcome, res.iterations)
    assert "stalled" in res.reason and "mm from the goal" in res.reason


def test_divergence_fires_after_patience_rising_costs(scene, camera):
    """A command of the wrong sign (a negative gain is refused, so a robot that inverts it): the
    cost rises every iteration and the task stops as diverged after ``patience`` of them."""
    goal = nadir(0.0, 0.0, 0.25)
    st = ServoSettings.make(dof=2, feature=FeatureSpec("zn"), eps_o=1e-3, patience=4, eps_t=200,
                            gain=0.2)
    view = lambda M: render(scene, camera, M)  # noqa: E731
    target = make_target(st, camera, *view(goal), goal)

    class Inverted(KinematicRobot):
        def command(self, twist, dt):
            super().command(-np.asarray(twist), dt)

    robot = Inverted(view, nadir(0.004, 0.0, 0.25))
    res = positioning_task(robot, target, st, "evaluation", goal, robot.true_pose)
    assert res.outcome is Outcome.DIVERGED, (res.outcome, res.reason)
    assert res.iterations <= 4 + 2 and "4 iterations in a row" in res.reason


def test_a_pyramid_planning_task_that_settled_off_its_goal_fails_and_one_converging_does_not():
    """Planning's settled rule (beyond the thesis): on a pyramid's finest level, a best cost that does
    not fall by 1 % in 30 images ends the task; a falling one, or a coarse level, never does; and
    only the planner's checkers of a pyramid get it (the thesis profile's single level never)."""
    from types import SimpleNamespace

    from servonav.planning.navigability import ServoNavigability
    from servonav.servo import Settled

    def run(costs, fine=True):
        s = SimpleNamespace(finest_image=fine, cost=None, fine_best=None, fine_since=0, dpos=0.05)
        for k, c in enumerate(costs):
            s.cost = c
            if (v := Settled(30).check(s)) is not None:
                return k, v
        return None

    flat = run([1.0] + [0.999] * 40)
    assert flat[0] == 30 and flat[1][0] is Outcome.DIVERGED and "planning.early_exit" in flat[1][1]
    assert run([0.98 ** k for k in range(200)]) is None  # converging: 2 % an image
    assert run([1.0] * 40, fine=False) is None
    slow = [1.0] * 25 + [0.95] + [0.95] * 29  # it fell by 5 % at image 25: counted again from there
    assert run(slow) is None and run(slow + [0.95]) is not None
    pyramid = ServoSettings.make(dof=2, feature=FeatureSpec("mind", 1.0), levels=4)
    sensor = SimpleNamespace()
    settled = ServoNavigability(sensor, pyramid, give_up_ratio=1.25, settle_images=30)
    assert settled.settings.settle_images == 30
    assert ServoNavigability(sensor, pyramid, give_up_ratio=0.0, settle_images=30).settings.settle_images == 0
    single = ServoSettings.make(dof=2, feature=FeatureSpec("zn"))
    assert ServoNavigability(sensor, single, give_up_ratio=1.25, settle_images=30).settings.settle_images == 0


def test_a_pyramid_planning_task_that_stops_nearing_its_goal_fails_and_one_nearing_it_does_not():
    """Planning's progress rule (beyond the thesis): a true position error that does not fall 1 %
    below its least in 15 images, on any level, ends the task; one that falls, even slowly or after
    a detour shorter than that, never does; only the planner's checkers of a pyramid with the
    bootstrap get it."""
    from types import SimpleNamespace

    from servonav.planning.navigability import ServoNavigability
    from servonav.servo import NoProgress

    def run(errors):
        s = SimpleNamespace(dpos=None, near=np.inf, near_since=0)
        for k, d in enumerate(errors):
            s.dpos = d
            if (v := NoProgress(15).check(s)) is not None:
                return k, v
        return None

    crawl = run([0.1 * 0.9 ** k for k in range(12)] + [0.03] * 30)  # least at image 12, then flat
    assert crawl[0] == 12 + 15 and crawl[1][0] is Outcome.DIVERGED and "planning.early_exit" in crawl[1][1]
    assert run([0.1 * 0.985 ** k for k in range(300)]) is None  # 1.5 % an image: nearing it
    detour = [0.1] + [0.12] * 14 + [0.09 * 0.95 ** k for k in range(40)]  # 14 images off, then nearer
    assert run(detour) is None
    assert run([0.1] + [0.12] * 15) is not None
    pyramid = ServoSettings.make(dof=2, feature=FeatureSpec("mind", 1.0), levels=4, bootstrap=True)
    sensor = SimpleNamespace()
    assert ServoNavigability(sensor, pyramid, give_up_ratio=1.25, progress_images=15
                             ).settings.progress_images == 15
    unbooted = dataclasses.replace(pyramid, bootstrap=False)  # a pyramid alone may approach slowly
    assert ServoNavigability(sensor, unbooted, give_up_ratio=1.25, progress_images=15
                             ).settings.progress_images == 0
    assert ServoNavigability(sensor, pyramid, give_up_ratio=0.0, progress_images=15
                             ).settings.progress_images == 0
    single = ServoSettings.make(dof=2, feature=FeatureSpec("zn"))
    assert ServoNavigability(sensor, single, give_up_ratio=1.25, progress_images=15
                             ).settings.progress_images == 0
