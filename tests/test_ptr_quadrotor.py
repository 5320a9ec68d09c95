"""PT&R on the simulated quadrotor (Eq. 3.7 attitude approximation, 184 ms latency): positioning with
the servo/hover switch under drift and a pedestrian crossing the view (thesis 3.6.1), and a round
trip with null commands after each memory update (3.5)."""

from __future__ import annotations

import numpy as np
import pytest

from servonav.camera import Camera
from servonav.features import FeatureSpec
from servonav.geometry import nadir
from servonav.ptr import hover_servo, repeat, teach
from servonav.render import render
from servonav.scene import PlanarScene
from servonav.servo import ServoSettings, make_target
from servonav.synth import aerial_texture
from servonav.worlds.quadrotor import QuadrotorRobot
from servonav.worlds.world import Occluder, World

SPEC = FeatureSpec("gzn", 3.0)


@pytest.fixture(scope="module")
def bench():
    """A 4 m print seen from 0.9 m by a 160x120 camera (1.44 x 1.08 m footprint)."""
    return PlanarScene(aerial_texture(512, 512, seed=7), (4.0, 4.0)), Camera(160, 120, 100.0, 100.0)


def _hold(scene, cam, servo, occluders=(), seconds=20.0, drift=0.02):
    g = nadir(0.0, 0.0, 0.9)
    st = ServoSettings.make(4, feature=SPEC, gain=1.0, dt=1 / 30)
    img, mask = render(scene, cam, g)
    target = make_target(st, cam, img, mask, g)
    robot = QuadrotorRobot(World(scene, cam, seed=3, occluders=list(occluders)), g, drift_std=drift)
    return hover_servo(robot, target, st, 0.01, 1.8, int(seconds * 30), robot.true_pose, g, servo=servo)


def test_quadrotor_drifts_away_in_hover_and_the_switch_holds_it(bench):
    scene, cam = bench
    hover = _hold(scene, cam, servo=False)
    held = _hold(scene, cam, servo=True)
    assert hover.modes.count("servo") == 0 and hover.final_error > 0.1  # drifted off
    assert not held.failed and held.iterations == 20 * 30
    assert held.max_error < 0.05 and np.median(held.position_errors) < 0.03
    assert hover.max_error > 3 * held.max_error


def test_pedestrian_raises_the_cost_and_the_servo_rides_it_out(bench):
    scene, cam = bench
    # a dark 0.3 x 0.6 m figure crossing the 1.44 m wide view at 0.2 m/s
    walker = Occluder((0.3, 0.6), (-1.0, 0.1), (0.2, 0.0), 20.0)
    clear = _hold(scene, cam, servo=True, drift=0.0, seconds=12.0)
    occluded = _hold(scene, cam, servo=True, occluders=[walker], drift=0.0, seconds=12.0)
    assert not occluded.failed
    assert max(occluded.costs) > 5 * max(clear.costs[5:])
    assert "servo" in occluded.modes
    assert occluded.max_error < 0.05  # robust to the partial occlusion


def test_quadrotor_round_trip(bench):
    scene, cam = bench
    goals = [nadir(-0.15, 0.0, 0.9), nadir(0.15, 0.0, 0.9)]
    mem = teach(scene, cam, goals, SPEC, 0.01, 6.0).memory
    st = ServoSettings.make(4, feature=SPEC, gain=1.0, dt=1 / 30, eps_t=600)
    robot = QuadrotorRobot(World(scene, cam, seed=1), goals[0], drift_std=0.005)
    res = repeat(robot, mem, cam, st, 0.05, round_trip=True, truth=robot.true_pose, settle_iterations=20)
    assert [leg.completed for leg in res.legs] == [True, True]
    assert res.reached_goal
    assert res.legs[1].final_position_error < 0.02
