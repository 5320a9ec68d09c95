"""PNS instantiation of the planner: camera over a planar textured scene, ZN, 2 DoF; CLI commands."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from servonav.camera import Camera
from servonav.cli import main
from servonav.geometry import nadir, pose_to_matrix
from servonav.memory import SensoryMemory, camera_sensor, feature_info
from servonav.mission import load_mission
from servonav.planning import Planner, PlanParams, ServoNavigability
from servonav.render import render
from servonav.scene import PlanarScene
from servonav.sensors.plane_camera import CameraSensor
from servonav.servo import ServoSettings

CAM = Camera(80, 60, 100.0, 100.0)  # footprint 0.2 x 0.15 m at 0.25 m


def test_plan_detours_around_a_textureless_zone(aerial_tex):
    patch = (-0.12, -0.13, 0.12, 0.13)  # across the straight line, larger than a view
    scene = PlanarScene(aerial_tex, (0.8, 0.6), textureless=[patch])
    st = ServoSettings.make(dof=2, eps_d=5e-4)
    sensor = CameraSensor(scene, CAM)
    a, b = nadir(-0.2, 0.0, 0.25), nadir(0.2, 0.0, 0.25)
    res = Planner(sensor, ServoNavigability(sensor, st), PlanParams(domain=0.025, workers=2)).plan([a, b])
    assert res.success, res.reason
    path = res.path_poses
    assert res.pairs[0].edges_rejected > 0
    assert max(abs(M[1, 3]) for M in path) > 0.13 - 0.075  # a view at the path sees texture
    assert len(path) > 17  # longer than the straight row (⌈0.4/0.025⌉ + 1 = 17)
    fresh = ServoNavigability(CameraSensor(scene, CAM), st)  # re-verify every stored edge
    for pa, pb in zip(path[:-1], path[1:], strict=True):
        v = fresh.judge_edge(pa, pb)
        assert v.navigable, v.reason
        assert v.position_error < st.eps_d


def test_straight_line_without_obstacle(scene):
    st = ServoSettings.make(dof=2)
    sensor = CameraSensor(scene, CAM)
    a, b = nadir(-0.1, 0.0, 0.25), nadir(0.1, 0.05, 0.25)
    res = Planner(sensor, ServoNavigability(sensor, st), PlanParams(domain=0.02, workers=1)).plan([a, b])
    assert res.success and res.pairs[0].edges_rejected == 0
    assert len(res.path_poses) == 12 == res.pairs[0].edges_evaluated + 1  # ⌈0.112/0.02⌉ + 1


def _mission(tmp_path, aerial_tex, planning: str) -> str:
    cv2.imwrite(str(tmp_path / "ortho.png"), aerial_tex)
    text = f"""
profile = "thesis"
[scene]
texture = "ortho.png"
size_m = [0.8, 0.6]
[camera]
width = 80
height = 60
fx = 100.0
fy = 100.0
[servo]
dof = 2
[planning]
{planning}
[[goals]]
pose = [-0.08, 0.0, 0.25, 3.141592653589793, 0.0, 0.0]
[[goals]]
pose = [0.08, 0.0, 0.25, 3.141592653589793, 0.0, 0.0]
[[goals]]
pose = [0.08, 0.08, 0.25, 3.141592653589793, 0.0, 0.0]
"""
    p = tmp_path / "mission.toml"
    p.write_text(text)
    return str(p)


def test_plan_command_memory_round_trip(tmp_path, aerial_tex):
    path = _mission(tmp_path, aerial_tex, "domain = 0.03\nworkers = 1")
    out = tmp_path / "out"
    assert main(["plan", path, "--out", str(out)]) == 0
    plan = json.loads((out / "plan.json").read_text())
    for key in ("d_min_m", "nodes_initial", "reinitializations", "edges_evaluated", "edges_rejected",
                "memory_size", "path_poses", "seconds", "goal_poses", "time_split_s",
                "rejected_edges", "lattice_positions", "mission"):
        assert key in plan, key
    assert set(plan["time_split_s"]) == {"domain", "tessellation", "graph", "search", "memory",
                                         "navigability"}
    assert plan["d_min_m"] == 0.03
    m = load_mission(path)
    mem = SensoryMemory.load(out / "memory", mission_digest=m.digest(), sensor=camera_sensor(m.camera),
                             feature=feature_info(m.settings.feature))
    assert len(mem) == plan["memory_size"] == len(plan["path_poses"])
    n0, n1 = (pp["path_length"] for pp in plan["pairs"])
    assert n0 >= 7 and n1 >= 4  # at least the straight rows (⌈0.16/0.03⌉ + 1, ⌈0.08/0.03⌉ + 1)
    assert plan["memory_size"] == n0 + n1 - 1  # two pairs, the middle goal stored once
    assert mem.goal_indices == [0, n0 - 1, n0 + n1 - 2]
    np.testing.assert_allclose(np.array(mem.poses), np.array(plan["path_poses"]), atol=1e-12)
    for pose, img in zip(mem.poses, mem.measurements, strict=True):
        ref, _ = render(m.scene, m.camera, pose_to_matrix(pose))
        np.testing.assert_array_equal(np.isnan(img), np.isnan(ref))
        np.testing.assert_allclose(img[~np.isnan(img)], ref[~np.isnan(ref)])


def test_domain_command(tmp_path, aerial_tex):
    path = _mission(tmp_path, aerial_tex, "delta = 0.01\nmax_extent_steps = 4\nworkers = 2")
    out = tmp_path / "dom"
    assert main(["domain", path, "--out", str(out), "--dof", "2"]) == 0
    d = json.loads((out / "domain.json").read_text())
    assert len(d["extents_m"]) == 8 and len(d["directions"]) == 8
    assert d["d_min_m"] == min(d["extents_m"]) > 0
    assert d["config"] == "virtual" and d["dof"] == [0, 1] and d["delta_m"] == 0.01
    assert main(["domain", path, "--out", str(out), "--config", "hybrid"]) == 0
    assert json.loads((out / "domain.json").read_text())["config"] == "hybrid"
    assert main(["domain", path, "--out", str(out), "--dof", "7"]) == 2


def test_empty_domain_is_a_clear_error(tmp_path, aerial_tex, capsys):
    path = _mission(tmp_path, aerial_tex, "domain = \"virtual\"\ndelta = 0.2\nworkers = 1")
    assert main(["plan", path, "--out", str(tmp_path / "o")]) == 2
    assert "planning.domain" in capsys.readouterr().err


@pytest.mark.parametrize("dof", [4])
def test_virtual_domain_positive(scene, dof):
    st = ServoSettings.make(dof=dof, eps_o=1e-3)
    from servonav.planning import convergence_domain, lattice_directions

    chk = ServoNavigability(CameraSensor(scene, CAM), st)
    dom = convergence_domain(chk, nadir(0.0, 0.0, 0.25), lattice_directions(2), 0.01, 3)
    assert dom.d_min >= 0.01 and dom.tasks >= 8


def test_featureless_midpoint_domain_moves_to_textured_poses(tmp_path, aerial_tex):
    """A textureless zone over the goals' midpoint: the domain is evaluated at the nearest textured
    poses along the segment (said in plan.json / domain.json) and the planner finds the detour."""
    cv2.imwrite(str(tmp_path / "ortho.png"), aerial_tex)
    text = """
profile = "thesis"
[scene]
texture = "ortho.png"
size_m = [0.8, 0.6]
textureless = [[-0.12, -0.13, 0.12, 0.13]]
[camera]
width = 80
height = 60
fx = 100.0
[servo]
dof = 2
[planning]
delta = 0.01
max_extent_steps = 3
workers = 2
[[goals]]
pose = [-0.2, 0.0, 0.25, 3.141592653589793, 0.0, 0.0]
[[goals]]
pose = [0.2, 0.0, 0.25, 3.141592653589793, 0.0, 0.0]
"""
    path = tmp_path / "mission.toml"
    path.write_text(text)
    out = tmp_path / "out"
    assert main(["plan", str(path), "--out", str(out)]) == 0
    plan = json.loads((out / "plan.json").read_text())
    dom = plan["pairs"][0]["domain"]
    assert "midpoint" in dom["center_note"] and len(dom["other_centers"]) == 1
    assert abs(dom["center_pose"][0]) > 0.12 - 0.1  # a view there sees texture
    assert plan["d_min_m"] == min(dom["d_min_m"], dom["other_centers"][0]["d_min_m"]) > 0
    assert plan["success"] and plan["edges_rejected"] > 0
    assert max(abs(p[1]) for p in plan["path_poses"]) > 0.13 - 0.075  # the detour
    assert main(["domain", str(path), "--out", str(tmp_path / "dom")]) == 0
    assert "midpoint" in json.loads((tmp_path / "dom" / "domain.json").read_text())["center_note"]


def test_domain_real_and_estimated(tmp_path, aerial_tex):
    """``domain --config real`` (both images from the world) and ``domain = "estimated"``
    (r × virtual d_min, r = hybrid / virtual at 2 DoF) written into plan.json."""
    path = _mission(tmp_path, aerial_tex, "delta = 0.01\nmax_extent_steps = 3\nworkers = 1")
    text = open(path).read().replace("[camera]", "[world]\ngain = 1.2\nnoise_std = 2.0\n[camera]")
    open(path, "w").write(text)
    out = tmp_path / "dom"
    assert main(["domain", path, "--out", str(out), "--config", "real"]) == 0
    d = json.loads((out / "domain.json").read_text())
    assert d["config"] == "real" and d["d_min_m"] > 0 and d["false_convergence"] is True
    text = text.replace("delta = 0.01", 'delta = 0.01\ndomain = "estimated"\nfalse_convergence = false')
    open(path, "w").write(text.replace("dof = 2", "dof = 4\neps_o = 0.001"))
    assert main(["plan", path, "--out", str(tmp_path / "p")]) == 0
    plan = json.loads((tmp_path / "p" / "plan.json").read_text())
    est = plan["pairs"][0]["domain"]["estimate"]
    assert plan["false_convergence"] is False
    assert plan["pairs"][0]["domain"]["criteria"] == "evaluation (eps_d, eps_o, eps_t)"
    r = est["hybrid_2dof_d_min_m"] / est["virtual_2dof_d_min_m"]
    assert est["r"] == pytest.approx(r)
    assert plan["pairs"][0]["d_min_m"] == pytest.approx(r * est["virtual_d_min_m"])
    assert plan["d_min_m"] > 0


def test_an_edge_is_judged_by_one_positioning_task_from_its_start(aerial_tex):
    """The verdict is that of one task started at a: the robot sees exactly the verdict's images, and a
    task that fails does not get a second try from where the first one ended."""
    from servonav.worlds.kinematic import KinematicRobot

    scene = PlanarScene(aerial_tex, (0.8, 0.6))
    sensor = CameraSensor(scene, CAM)
    seen = []

    def robot(wMc):
        def view(M):
            seen.append(1)
            return sensor.measure(M)

        return KinematicRobot(view, wMc)

    st = ServoSettings.make(dof=2, eps_d=5e-4)
    chk = ServoNavigability(sensor, st, robot)
    b = nadir(0.0, 0.0, 0.25)
    for a in (nadir(0.004, 0.0, 0.25), nadir(0.15, 0.0, 0.25)):  # one that converges, one that does not
        seen.clear()
        v = chk.judge_edge(a, b)
        assert len(seen) == v.iterations, v.reason


def test_domain_ratio_scales_the_evaluated_d_min(tmp_path, scene, aerial_tex, capsys):
    """planning.domain_ratio (Eq. 6.2's r, given): d_min = ratio x the evaluated one, the evaluated
    one kept in the plan; outside (0, 1] the mission is refused naming the key."""
    st = ServoSettings.make(dof=2)
    sensor = CameraSensor(scene, CAM)
    a, b = nadir(-0.1, 0.0, 0.25), nadir(0.1, 0.0, 0.25)
    kw = dict(domain="virtual", delta=0.01, max_extent_steps=6, workers=1)
    full = Planner(sensor, ServoNavigability(sensor, st), PlanParams(**kw)).plan([a, b])
    half = Planner(sensor, ServoNavigability(sensor, st), PlanParams(domain_ratio=0.5, **kw)).plan([a, b])
    assert full.success and half.success and full.d_min > 0
    assert half.d_min == pytest.approx(0.5 * full.d_min)
    assert len(half.path_poses) > len(full.path_poses)
    assert half.pairs[0].domain.estimate["evaluated_d_min_m"] == pytest.approx(full.d_min)
    for bad in ("0", "1.5", "true"):
        path = _mission(tmp_path, aerial_tex, f"domain_ratio = {bad}\nworkers = 1")
        assert main(["plan", path, "--out", str(tmp_path / "o")]) == 2
        assert "planning.domain_ratio" in capsys.readouterr().err
