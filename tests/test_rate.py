"""The field pipeline at camera rate: the servo's finest level at most ``max_width`` pixels wide (its
registrations too), and the bootstrap and its yaw and scale search only where the plan's hop needs
them (servonav.registration.hop_needs_bootstrap, hop_needs_similarity)."""

from __future__ import annotations

import dataclasses
from types import SimpleNamespace

import numpy as np
import pytest
from test_profiles import mission_text, write

from servonav.camera import Camera
from servonav.features import FeatureSpec, finest_level, pyramid_levels
from servonav.geometry import nadir, pose_to_matrix
from servonav.mission import load_mission
from servonav.navigation import Retries, element_settings
from servonav.registration import hop_needs_bootstrap, hop_needs_similarity
from servonav.render import render
from servonav.scene import PlanarScene
from servonav.servo import ServoSettings, bootstrap_twist, make_target, positioning_task
from servonav.synth import aerial_texture
from servonav.worlds.kinematic import KinematicRobot

PI = np.pi


def _scene() -> PlanarScene:
    return PlanarScene(aerial_texture(1200, 900, seed=4), (400.0, 300.0))


def _mind(**kw) -> ServoSettings:
    base = dict(dof=4, feature=FeatureSpec("mind"), levels=3, eps_d=0.5, eps_o=1e-3, eps_t=200)
    return ServoSettings.make(**base | kw)


def test_finest_level_is_the_first_at_most_max_width():
    assert finest_level(640, None) == 0 and finest_level(320, 320) == 0
    assert finest_level(640, 320) == 1 and finest_level(641, 320) == 2 and finest_level(1280, 160) == 3
    # the coarse levels count down from the finest one
    assert [lv.level for lv in pyramid_levels(3, (480, 640), 12, first=1)] == [3, 2]


def test_a_wide_camera_is_servoed_on_the_level_at_most_max_width_and_converges():
    cam = Camera(320, 240, 300.0, 300.0)
    scene = _scene()
    goal = nadir(0.0, 0.0, 100.0)
    st = _mind(max_width=160)
    target = make_target(st, cam, *render(scene, cam, goal), goal)
    assert target.mapping.level == 1 and target.s.size == 8 * 160 * 120
    assert [t.mapping.level for t in target.coarse] == [3, 2]
    assert target.image.shape == (240, 320) and target.camera == cam  # the registrations read them
    start = goal @ pose_to_matrix([4.0, -3.0, 0.0, 0.0, 0.0, 0.04])
    robot = KinematicRobot(lambda M: render(scene, cam, M), start)
    r = positioning_task(robot, target, st, "evaluation", goal, robot.true_pose, log=False)
    assert r.converged and r.position_error < st.eps_d, r.reason


def test_a_camera_within_max_width_is_servoed_whole():
    cam = Camera(160, 120, 150.0, 150.0)
    scene = _scene()
    goal = nadir(0.0, 0.0, 100.0)
    img, mask = render(scene, cam, goal)
    a = make_target(_mind(max_width=320), cam, img, mask, goal)
    b = make_target(_mind(), cam, img, mask, goal)
    assert a.mapping is None and np.array_equal(a.s, b.s) and np.array_equal(a.L, b.L)
    assert [t.mapping.level for t in a.coarse] == [t.mapping.level for t in b.coarse]


def test_the_bootstrap_registers_on_a_level_at_most_160_px_and_reports_camera_pixels():
    cam = Camera(640, 480, 600.0, 600.0)
    scene = _scene()
    goal = nadir(0.0, 0.0, 100.0)
    st = dataclasses.replace(_mind(max_width=320, bootstrap=True), bootstrap_similarity=False)
    target = make_target(st, cam, *render(scene, cam, goal), goal)
    start = goal @ pose_to_matrix([6.0, 4.0, 0.0, 0.0, 0.0, 0.0])  # 36 and 24 px of the camera
    twist, dec = bootstrap_twist(target, render(scene, cam, start), st)
    assert twist is not None and dec["registered_width_px"] == 160
    assert dec["displacement_m"] == pytest.approx(np.hypot(6.0, 4.0), abs=0.5)  # 3 camera px
    assert np.hypot(*dec["shift_px"]) == pytest.approx(np.hypot(36.0, 24.0), abs=3.0)


def test_hops_need_the_bootstrap_and_its_search_only_beyond_the_servos_reach():
    a = nadir(0.0, 0.0, 100.0)
    f, z, px = 150.0, 100.0, 5.0  # 5 px = 3.33 m at 100 m

    def hop(dx=0.0, dz=0.0, yaw_deg=0.0):
        return a @ pose_to_matrix([dx, 0.0, dz, 0.0, 0.0, np.radians(yaw_deg)])

    lattice = hop(dx=30.0)  # one attitude and height: a translation
    assert hop_needs_bootstrap(a, lattice, f, z, px) and not hop_needs_similarity(a, lattice)
    assert not hop_needs_bootstrap(a, hop(dx=2.0), f, z, px)  # 3 px: the servo's own
    assert hop_needs_bootstrap(a, hop(dx=2.0), None, z, px)  # no camera: unknown, run it
    assert not hop_needs_similarity(a, hop(yaw_deg=3.0, dz=5.0))  # within a step of the grid
    assert hop_needs_similarity(a, hop(yaw_deg=8.0)) and hop_needs_bootstrap(a, hop(yaw_deg=8.0), f, z, px)
    assert hop_needs_similarity(a, hop(dz=-12.0))  # 12 % lower: beyond the 8 % scale step


def test_the_navigation_runs_the_bootstrap_and_its_search_as_the_plans_hop_needs():
    poses = [np.r_[x, 0.0, 100.0, PI, 0.0, 0.0] for x in (0.0, 40.0, 42.0)]
    turned = pose_to_matrix(poses[1]) @ pose_to_matrix([0.0, 0.0, 0.0, 0.0, 0.0, np.radians(12.0)])
    from servonav.geometry import matrix_to_pose
    poses.append(matrix_to_pose(turned) + np.r_[40.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    route = SimpleNamespace(memory=SimpleNamespace(poses=poses), focal=150.0, spacing=40.0,
                            positions=np.asarray([p[:3] for p in poses]))
    st = _mind(bootstrap=True)
    at = [element_settings(st, route, k, Retries(), None) for k in range(4)]
    assert at[0].bootstrap and at[0].bootstrap_similarity  # the start: its hop unknown
    assert at[1].bootstrap and not at[1].bootstrap_similarity  # a lattice hop: a translation
    assert not at[2].bootstrap  # 2 m = 3 px: within the servo's reach
    assert at[3].bootstrap and at[3].bootstrap_similarity  # 12° of yaw


def test_the_planner_judges_a_hop_with_the_settings_the_navigation_runs_it_with():
    """One rule (servo.hop_settings) for the planner's tasks and the navigation's elements: the gate
    at the hop the plan expects (unless set), the bootstrap only beyond the servo's reach, its search
    only for a turn or a change of height; a task whose start is unknown keeps both."""
    from servonav.planning.navigability import ServoNavigability
    from servonav.servo import hop_settings

    a, far, near = nadir(0.0, 0.0, 100.0), nadir(40.0, 0.0, 100.0), nadir(2.0, 0.0, 100.0)
    st = _mind(bootstrap=True)
    lattice = hop_settings(st, a, far, 150.0, 100.0, 60.0)
    assert lattice.bootstrap and not lattice.bootstrap_similarity and lattice.bootstrap_max == 60.0
    assert not hop_settings(st, a, near, 150.0, 100.0, 3.0).bootstrap  # 3 px: the servo's own
    first = hop_settings(st, None, far, 150.0, 100.0, 60.0)
    assert first.bootstrap and first.bootstrap_similarity and first.bootstrap_max == 60.0
    assert hop_settings(dataclasses.replace(st, bootstrap_max=9.0), a, far, 150.0, 100.0, 60.0
                        ).bootstrap_max == 9.0
    off = _mind()
    assert hop_settings(off, a, far, 150.0, 100.0, 60.0) is off

    seen = []

    class Sensor:  # a stand-in sensor: the planner's task records the settings it is run with
        def measure(self, wMc):
            return np.zeros((2, 2), np.float32), np.ones((2, 2), bool)

    import servonav.planning.navigability as nav

    def task(robot, target, settings, *args, **kw):
        seen.append(settings)
        return SimpleNamespace(converged=True, reason="", iterations=1, position_error=0.0, seconds=0.0,
                               outcome=None)

    checker = ServoNavigability(Sensor(), st)
    target = SimpleNamespace(camera=Camera(160, 120, 150.0, 150.0), depth=100.0)
    original, nav.positioning_task = nav.positioning_task, task
    try:
        checker.judge(a, target, far)
        checker.judge(a, target, near)
    finally:
        nav.positioning_task = original
    poses = [np.r_[x, 0.0, 100.0, PI, 0.0, 0.0] for x in (0.0, 40.0)]
    route = SimpleNamespace(memory=SimpleNamespace(poses=poses), focal=150.0, spacing=40.0,
                            positions=np.asarray([p[:3] for p in poses]))
    element = element_settings(st, route, 1, Retries(), None)
    assert (seen[0].bootstrap, seen[0].bootstrap_similarity, seen[0].bootstrap_max) == (
        element.bootstrap, element.bootstrap_similarity, element.bootstrap_max) == (True, False, 60.0)
    assert not seen[1].bootstrap and seen[1].bootstrap_max == pytest.approx(3.0)


def test_mission_digest_holds_max_width_only_where_it_caps(tmp_path):
    narrow = load_mission(write(tmp_path, mission_text(profile="field"), "a.toml"))
    assert narrow.settings.max_width == 320 and "servo.max_width" not in narrow.digest_parts()
    assert narrow.effective["servo.max_width"]["value"] == 320
    wide_text = mission_text(profile="field").replace("width = 160\nheight = 120\nfx = 150.0\nfy = 150.0",
                                                      "width = 640\nheight = 480\nfx = 600.0\nfy = 600.0")
    wide = load_mission(write(tmp_path, wide_text, "b.toml"))
    assert wide.settings.max_width == 320 and "servo.max_width" in wide.digest_parts()
    thesis = load_mission(write(tmp_path, mission_text(profile="thesis"), "c.toml"))
    assert thesis.settings.max_width is None
