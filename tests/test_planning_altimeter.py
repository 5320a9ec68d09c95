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
from servonav.servo import ServoSettings

ST = ServoSettings.make(dof=2, eps_d=1e-3)


def test_range_interaction_matrix_matches_finite_differences():
    terrain = synthetic_heightmap((600.0, 400.0), 2.0, seed=1)
    sensor = RangeProfileSensor(terrain, (10, 10), 4.0)
    goal = nadir(10.0, -5.0, 80.0, yaw=0.3)
    target = sensor.target(ST, *sensor.measure(goal), goal)
    for j in (0, 1, 2, 5):
        tw = np.zeros(6)
        tw[j] = 0.25 if j < 3 else 2e-3
        e1, _ = target.error(*sensor.measure(integrate(goal, tw)))
        e0, _ = target.error(*sensor.measure(integrate(goal, -tw)))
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
    # the thesis' graph update: the local split of rejected edges judges 1778 edges around the lake
    # (232 here) for the same detour, 30 s of the suite
    res = Planner(sensor, chk, PlanParams(domain=10.0, workers=2, refine="reinit")).plan([a, b])
    assert res.success, res.reason
    assert res.pairs[0].edges_rejected > 0
    path = res.path_poses
    ys = np.array([M[1, 3] for M in path])
    assert np.max(np.abs(ys)) > 40.0 - 18.0  # every beam array on the path sees some slope
    for pa, pb in zip(path[:-1], path[1:], strict=True):
        assert ServoNavigability(sensor, ST).judge_edge(pa, pb).navigable
    assert res.to_json()["memory_size"] == len(path)


def _write_geotiff(path, heights, scale=(2.0, 2.0), nodata: str | None = None) -> None:
    import tifffile

    tags = [(33550, "d", 3, (scale[0], scale[1], 0.0), False),
            (33922, "d", 6, (0.0, 0.0, 0.0, 321498.0, 4298018.0, 0.0), False)]
    if nodata is not None:
        tags.append((42113, "s", 0, nodata, False))
    tifffile.imwrite(str(path), heights.astype(np.float32), extratags=tags)


def test_heightmap_from_geotiff_pixel_scale_and_nodata(tmp_path):
    import pytest

    from servonav.sensors.altimeter import HeightMap

    rng = np.random.default_rng(0)
    h = (10.0 + rng.standard_normal((40, 60))).astype(np.float32)
    _write_geotiff(tmp_path / "dsm.tif", h, scale=(2.0, 3.0))
    hm = HeightMap.from_file(tmp_path / "dsm.tif")
    assert hm.size_m == (120.0, 120.0)  # 60 px x 2 m, 40 px x 3 m
    np.testing.assert_array_equal(hm.heights, h)
    assert HeightMap.from_file(tmp_path / "dsm.tif", gsd_m=1.0).size_m == (60.0, 40.0)
    # a texel centre: column c, row r is at x = -60 + 2 (c + ½), y = 60 − 3 (r + ½)
    assert float(hm.sample(hm.heights, np.array(-60 + 2 * 10.5), np.array(60 - 3 * 5.5))) == \
        pytest.approx(h[5, 10], abs=1e-4)
    # the dtm convention: -9999 = no data, masked (NaN), never a height
    d = h.copy()
    d[10:20, 30:45] = -9999.0
    _write_geotiff(tmp_path / "dtm.tif", d, nodata="-9999")
    hm = HeightMap.from_file(tmp_path / "dtm.tif")
    assert np.isnan(hm.heights[10:20, 30:45]).all() and np.isfinite(hm.heights[:10]).all()
    assert np.nanmin(hm.heights) > 0 and hm.valid_fraction == pytest.approx(1 - 150 / 2400)
    sensor = RangeProfileSensor(hm, (4, 4), 2.0)
    x_hole, y_hole = -60 + 2 * 37.5, 40 - 2 * 15.0  # the no-data block's centre (120 x 80 m map)
    r, mask = sensor.measure(nadir(x_hole, y_hole, 50.0))
    assert not mask.any() and np.isnan(r).all()
    assert not sensor.valid(nadir(x_hole, y_hole, 50.0)) and sensor.valid(nadir(-30.0, 0.0, 50.0))
    r, mask = sensor.measure(nadir(x_hole - 15.0, y_hole, 50.0))  # on the block's edge
    assert 0 < mask.sum() < mask.size and np.all(r[mask] > 30.0)
    d[:] = -9999.0
    _write_geotiff(tmp_path / "empty.tif", d, nodata="-9999")
    with pytest.raises(ValueError, match="no valid height"):
        HeightMap.from_file(tmp_path / "empty.tif")
    tifffile_plain = tmp_path / "plain.tif"
    import tifffile

    tifffile.imwrite(str(tifffile_plain), h)
    with pytest.raises(ValueError, match="no georeference"):
        HeightMap.from_file(tifffile_plain)


def test_range_memory_navigated_by_the_one_navigation_stage():
    """The altimeter's planned memory drives a robot through the same navigation code as a camera's:
    the sensor makes the targets (range differences, no image feature), the robot moves and arrives."""
    from servonav.geometry import matrix_to_pose, pose_error
    from servonav.memory import SensoryMemory
    from servonav.navigation import hybrid_servo_navigation
    from servonav.sensors.altimeter import RangeTarget
    from servonav.worlds.kinematic import KinematicRobot

    terrain = synthetic_heightmap((600.0, 400.0), 2.0, seed=1)
    sensor = RangeProfileSensor(terrain, (10, 10), 4.0)
    a, b = nadir(-60.0, 0.0, 80.0), nadir(60.0, 0.0, 80.0)
    res = Planner(sensor, ServoNavigability(sensor, ST), PlanParams(domain=10.0, workers=1)).plan([a, b])
    assert res.success, res.reason
    poses = res.path_poses
    memory = SensoryMemory([matrix_to_pose(M) for M in poses], [sensor.measure(M)[0] for M in poses],
                           sensor.description(), sensor.feature_description(ST))
    assert isinstance(sensor.target(ST, *sensor.measure(a), a), RangeTarget)
    robot = KinematicRobot(sensor.measure, nadir(-57.0, 2.0, 80.0))
    nav = hybrid_servo_navigation(robot, memory, sensor, ST, truth=robot.true_pose, goal_wMc=b)
    assert nav.completed, nav.reason
    assert pose_error(robot.true_pose(), b)[0] < 0.05  # metres, from 117 m away
    assert nav.distance_travelled > 100.0
