"""Beyond the thesis (ch. 8): other path costs (memory size, climbing energy) and the kinggraph-3 of
aerial robots (altitude band, a 4-DoF mission over an aerial scene planned and navigated)."""

from __future__ import annotations

import itertools
import json

import cv2
import numpy as np
import pytest
from scipy.sparse.csgraph import dijkstra
from test_planning import PositionSensor, ReachChecker

from servonav.camera import Camera
from servonav.geometry import matrix_to_pose, nadir
from servonav.mission import MissionError, load_mission
from servonav.planning import KingGraph, Planner, PlanParams, astar, tessellate
from servonav.planning.kinggraph import CLIMB_WEIGHT, TIE
from servonav.planning.tessellate import default_band
from servonav.pns import navigate_mission, plan_mission
from servonav.scene import PlanarScene
from servonav.sensors.plane_camera import CameraSensor

COSTS = ("distance", "memory", "energy")


def _path_cost(g: KingGraph, path: list[int], cost: str) -> float:
    """The cost of a path recomputed from the node positions (independent of the edge weights)."""
    out = 0.0
    for p, q in itertools.pairwise(path):
        d = g.lattice.position(g.index(q)) - g.lattice.position(g.index(p))
        if cost == "distance":
            out += float(np.linalg.norm(d))
        elif cost == "memory":
            out += 1.0 + TIE * float(np.linalg.norm(d)) / g.lattice.spacing
        else:
            out += float(np.hypot(d[0], d[1])) + CLIMB_WEIGHT * max(0.0, float(d[2]))
    return out


@pytest.mark.parametrize("cost", COSTS)
@pytest.mark.parametrize("m", [1, 2, 3])
def test_astar_equals_dijkstra_under_each_cost(cost, m):
    rng = np.random.default_rng(10 * m + COSTS.index(cost))
    a = nadir(0, 0, 5.0)
    b = nadir(3.0, 1.0, 6.5) if m == 3 else nadir(3.0, 1.0 if m == 2 else 0.0, 5.0)
    lat = tessellate(a, b, 0.45 if m < 3 else 0.8, m, 0.5)
    for trial in range(5):
        g = KingGraph(lat, cost=cost)
        n_cut = int(0.3 * g.n_nodes * len(g.offsets)) if trial else 0
        for u in rng.integers(0, g.n_nodes, n_cut):
            v = list(g.neighbours(int(u)))
            if v:
                g.remove_edge(int(u), v[rng.integers(len(v))][0])
        path, c, _ = astar(g)
        dist = dijkstra(g.to_csgraph(), indices=g.start)[g.goal]
        if path is None:
            assert np.isinf(dist)
            continue
        assert c == pytest.approx(dist, rel=1e-9, abs=1e-12)
        assert c == pytest.approx(_path_cost(g, path, cost), rel=1e-9)
        assert path[0] == g.start and path[-1] == g.goal
        assert all((p, q) not in g.removed for p, q in itertools.pairwise(path))  # no removed edge used
        # the heuristic never overestimates the true remaining cost (admissible)
        rest = dijkstra(g.to_csgraph().T, indices=g.goal)
        for u in rng.integers(0, g.n_nodes, 50):
            if np.isfinite(rest[u]):
                assert g.heuristic(int(u), g.goal) <= rest[u] + 1e-9


def test_memory_cost_gives_no_more_images_on_a_detour():
    # unusable measurements: a wall across the straight line (x = 0.6, y <= 0.2) capped by a bar
    # towards +x at y = 0.2; the shortest detour passes below the wall, the one with fewest images
    # above it (12 vs 11 images on this lattice of spacing 0.1)
    holes = [(0.48, 0.18, 0.82, 0.22), (0.58, -0.32, 0.62, 0.22)]
    goals = [nadir(0, 0, 1), nadir(1, 0, 1)]
    sizes, paths = {}, {}
    for cost in ("distance", "memory"):
        chk = ReachChecker(reach=0.15, holes=holes)  # spacing 0.1: straight and diagonal moves only
        res = Planner(PositionSensor(), chk, PlanParams(domain=0.1, workers=1, cost=cost)).plan(goals)
        assert res.success, res.reason
        assert res.to_json()["memory_size"] == len(res.path_poses)
        sizes[cost], paths[cost] = len(res.path_poses), res.path_poses
        for M, (x0, y0, x1, y1) in itertools.product(res.path_poses, holes):  # both avoid the holes
            assert not (x0 <= M[0, 3] <= x1 and y0 <= M[1, 3] <= y1)
    assert sizes["memory"] <= sizes["distance"]
    assert sizes["memory"] < sizes["distance"]  # the distance-optimal detour is not image-optimal
    length = {k: sum(np.linalg.norm(p[:3, 3] - q[:3, 3]) for p, q in itertools.pairwise(v))
              for k, v in paths.items()}
    assert length["distance"] <= length["memory"] + 1e-9


def test_energy_cost_goes_around_rather_than_over():
    # a wall across the segment up to 1.25 m (goals at 1 m): over it is shorter, around it is level
    wall = (0.35, -0.35, 0.65, 0.35)

    class WallChecker(ReachChecker):
        def judge(self, wMc_a, target, wMc_b):
            v = super().judge(wMc_a, target, wMc_b)
            x, y, z = target
            if wall[0] <= x <= wall[2] and wall[1] <= y <= wall[3] and z < 1.25:
                return type(v)(False, "wall", 1, target_unusable=True)
            return v

    goals = [nadir(0, 0, 1), nadir(1, 0, 1)]
    out = {}
    for cost in ("distance", "energy"):
        p = PlanParams(graph_dim=3, domain=0.1, workers=1, cost=cost, margin=0.5)
        res = Planner(PositionSensor(), WallChecker(reach=0.2), p).plan(goals)
        assert res.success, res.reason
        z = np.array([M[2, 3] for M in res.path_poses])
        y = np.array([M[1, 3] for M in res.path_poses])
        out[cost] = (z.max(), np.abs(y).max())
    assert out["distance"][0] >= 1.25 - 1e-9  # over the wall
    assert out["energy"][0] == pytest.approx(1.0)  # never climbs
    assert out["energy"][1] > 0.35  # around the wall


def test_unknown_cost_is_refused(tmp_path, aerial_tex):
    with pytest.raises(ValueError, match="path cost"):
        KingGraph(tessellate(nadir(0, 0, 1), nadir(1, 0, 1), 0.2), cost="time")
    path = _aerial_mission(tmp_path, aerial_tex, 'cost = "time"')
    with pytest.raises(MissionError, match="planning.cost"):
        load_mission(path)


def test_kinggraph3_tessellation_altitude_band_and_views():
    a, b = nadir(-50.0, 0.0, 100.0), nadir(40.0, 20.0, 130.0)
    lat = tessellate(a, b, 12.0, 3, 0.5)
    np.testing.assert_allclose(lat.pose(lat.start), a, atol=1e-9)
    np.testing.assert_allclose(lat.pose(lat.goal), b, atol=1e-9)
    assert lat.z_band == default_band(100.0, 130.0) == (50.0, 260.0)
    assert lat.axes[2, 2] > 0.9  # axis 3 is (nearly) vertical, tilted with the climbing segment
    z = lat.positions()[:, 2].reshape(lat.shape)
    for layer in range(lat.shape[2]):  # no layer lies entirely outside the band
        assert z[..., layer].max() >= 50.0 - 1e-9 and z[..., layer].min() <= 260.0 + 1e-9
    wide, full = tessellate(a, b, 12.0, 3, 1.0), tessellate(a, b, 12.0, 3, 1.0, z_band=(-1e9, 1e9))
    assert wide.shape[2] < full.shape[2] == full.shape[1]  # the layers under half the altitude are cut
    assert full.positions()[:, 2].min() < wide.positions()[:, 2].min() < 50.0
    np.testing.assert_allclose(wide.pose(wide.start), a, atol=1e-9)
    np.testing.assert_allclose(wide.pose(wide.goal), b, atol=1e-9)
    g = KingGraph(lat)
    usable = [n for n in range(g.n_nodes) if g.usable(n)]
    assert all(50.0 - 1e-9 <= g.pose(n)[2, 3] <= 260.0 + 1e-9 for n in usable)
    assert len(usable) < g.n_nodes
    # the camera excludes nodes whose view leaves the scene; a higher view leaves it sooner
    scene = PlanarScene(np.full((200, 260), 128, np.uint8), (260.0, 200.0))
    sensor = CameraSensor(scene, Camera(80, 60, 100.0, 100.0))
    gc = KingGraph(lat, sensor.valid)
    ok = np.array([gc.usable(n) for n in range(gc.n_nodes)]).reshape(lat.shape)
    assert ok[lat.start] and ok[lat.goal]
    inband = np.array([lat.in_band(gc.index(n)) for n in range(gc.n_nodes)]).reshape(lat.shape)
    frac = [ok[..., k].sum() / max(inband[..., k].sum(), 1) for k in range(lat.shape[2])]
    assert ok.sum() < inband.sum() and frac[-1] < frac[0] == 1.0  # higher views leave it sooner
    for n in range(gc.n_nodes):  # usable = in the band and the whole footprint on the scene
        x, y, zz = gc.pose(n)[:3, 3]
        sees = abs(x) + 0.395 * zz <= 130.0 and abs(y) + 0.295 * zz <= 100.0  # corners at ±39.5 px
        assert ok.ravel()[n] == (sees and lat.in_band(gc.index(n)))
    with pytest.raises(ValueError, match="altitude band"):
        tessellate(a, b, 12.0, 3, 0.5, z_band=(110.0, 300.0))


def _aerial_mission(tmp_path, aerial_tex, planning: str = "") -> str:
    """A 400 x 300 m aerial print, 80x60 camera (80 x 60 m footprint at 100 m), 4 DoF (vx vy vz wz)."""
    cv2.imwrite(str(tmp_path / "ortho.png"), aerial_tex)
    (tmp_path / "aerial.toml").write_text(f"""
[scene]
texture = "ortho.png"
size_m = [400.0, 300.0]
[camera]
width = 80
height = 60
fx = 100.0
fy = 100.0
[servo]
dof = ["vx", "vy", "vz", "wz"]
eps_d = 0.05
eps_o = 1e-3
[planning]
graph_dim = 3
domain = 12.0
workers = 2
{planning}
[[goals]]
pose = [-50.0, 0.0, 100.0, 3.141592653589793, 0.0, 0.0]
[[goals]]
pose = [40.0, 20.0, 130.0, 3.141592653589793, 0.0, 0.0]
""")
    return str(tmp_path / "aerial.toml")


def test_aerial_kinggraph3_mission_planned_and_navigated(tmp_path, aerial_tex):
    m = load_mission(_aerial_mission(tmp_path, aerial_tex))
    assert m.planning.graph_dim == 3 and m.settings.dof == (0, 1, 2, 5)
    res, mem = plan_mission(m)
    assert res.success, res.reason
    j = json.loads(json.dumps(res.to_json()))
    assert j["nodes_initial"] > 1000 and j["memory_size"] == len(mem) >= 9  # ⌈95.4 / 12⌉ + 1
    z = np.array([p[2] for p in j["path_poses"]])
    assert z[0] == pytest.approx(100.0) and z[-1] == pytest.approx(130.0)
    assert len(np.unique(np.round(z, 3))) >= 3  # the memory climbs through several altitudes
    assert np.all((z >= 50.0) & (z <= 260.0))
    assert len({round(p[2], 3) for p in j["lattice_positions"]}) > 5  # a 3-D lattice
    nav, out = navigate_mission(m, mem)
    assert nav.reached_goal, nav.reason
    assert out["final_position_error_m"] < 10 * m.settings.eps_d
    final = matrix_to_pose(nav.final_wMc)
    assert final[2] == pytest.approx(130.0, abs=0.5)
    assert nav.memory_updates == len(mem) - 1


def test_aerial_memory_cost_not_larger(tmp_path, aerial_tex):
    sizes = {}
    for cost in ("distance", "memory"):
        d = tmp_path / cost
        d.mkdir()
        res, mem = plan_mission(load_mission(_aerial_mission(d, aerial_tex, f'cost = "{cost}"')))
        assert res.success, res.reason
        sizes[cost] = len(mem)
    assert sizes["memory"] <= sizes["distance"]
