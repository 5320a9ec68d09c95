"""Genericity of the SNA planner: a non-camera sensor (range profile over a height map), same code."""

from __future__ import annotations

import numpy as np

from servonav.geometry import integrate, nadir
from servonav.planning import (
    Planner,
    PlanParams,
    ServoNavigability,
    convergence_domain,
    lattice_directions,
)
from servonav.sensors.altimeter import RangeProfileSensor, synthetic_heightmap
from servonav.servo import ServoSettings, current_error

ST = ServoSettings.make(dof=2, eps_d=1e-3)


def test_range_interaction_matrix_matches_finite_differences():
    terrain = synthetic_heightmap((600.0, 400.0), 2.0, seed=1)
    sensor = RangeProfileSensor(terrain, (10, 10), 4.0)
    goal = nadir(10.0, -5.0, 80.0, yaw=0.3)
    target = sensor.target(ST, *sensor.measure(goal), goal)
    for j in (0, 1, 2, 5):
        tw = np.zeros(6)
        tw[j] = 0.25 if j < 3 else 2e-3
        e1, _ = current_error(target, *sensor.measure(integrate(goal, tw)))
        e0, _ = current_error(target, *sensor.measure(integrate(goal, -tw)))
        fd = (e1 - e0) / (2 * tw[j])
        err = np.linalg.norm(fd - target.L[:, j]) / np.linalg.norm(target.L[:, j])
        assert err < 0.1, (j, err)  # bilinear heights vs central-difference slopes


def test_range_profile_domain_and_detour_around_a_flat_lake():
    lake = (-35.0, -40.0, 35.0, 40.0)  # zero gradient: the range servo is singular there
    terrain = synthetic_heightmap((600.0, 400.0), 2.0, seed=1, flat=[lake])
    sensor = RangeProfileSensor(terrain, (10, 10), 4.0)  # a 36 m wide beam array
    chk = ServoNavigability(sensor, ST)
    dom = convergence_domain(chk, nadir(0.0, 80.0, 80.0), lattice_directions(2), 2.0, 15, workers=2)
    assert dom.d_min >= 2.0
    a, b = nadir(-80.0, 0.0, 80.0), nadir(80.0, 0.0, 80.0)
    res = Planner(sensor, chk, PlanParams(domain=10.0, workers=2)).plan([a, b])
    assert res.success, res.reason
    assert res.pairs[0].edges_rejected > 0
    path = res.path_poses
    ys = np.array([M[1, 3] for M in path])
    assert np.max(np.abs(ys)) > 40.0 - 18.0  # every beam array on the path sees some slope
    for pa, pb in zip(path[:-1], path[1:], strict=True):
        assert ServoNavigability(sensor, ST).judge_edge(pa, pb).navigable
    assert res.to_json()["memory_size"] == len(path)
