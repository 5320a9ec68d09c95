"""Planning at aerial scale: two goals 500 m apart at 150 m over a 4 km x 3 km aerial texture.

320x240 camera, 300 px focal (a 160 x 120 m footprint), 2 DoF, ZN, Gauss-Newton. The virtual
convergence domain (δ = 1 m) gives d_min, then the SNA stage plans the visual memory with all cores.
Evaluation criteria scaled to the altitude: ε_d = 0.1 m (the thesis' 0.5 mm at ~0.5 m is 1e-3 of the
altitude; we use 7e-4). Scenes: the synthetic aerial texture (always), and NAIP 2020 at its 5 m GSD
when ../shared/data/naip is present.

Kinggraph-3 row (thesis ch. 8, aerial robots): 4 DoF (vx vy vz wz), m = 3, two goals 500 m apart at
150 m and 200 m over the synthetic scene; virtual domain over the 26 directions (δ = 5 m), planned
with each path cost (distance, memory, energy) and navigated by the kinematic robot with
servonav.pns.navigate_mission (thesis switching ‖u‖ < ε_v).

    python benchmarks/bench_planning.py [--workers N] [--no-naip] [--no-3d]
"""

from __future__ import annotations

import argparse
import dataclasses
import glob
import time
from pathlib import Path

import numpy as np
from _results import save

from servonav.camera import Camera
from servonav.geometry import nadir
from servonav.planning import Planner, PlanParams, ServoNavigability
from servonav.planning.stage import BLOCKS
from servonav.scene import PlanarScene
from servonav.sensors.plane_camera import CameraSensor
from servonav.servo import ServoSettings
from servonav.synth import aerial_texture

NAIP = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "naip"


def scenes(use_naip: bool):
    t = time.perf_counter()
    yield "synthetic aerial 4x3 km (2 m GSD)", PlanarScene(aerial_texture(2000, 1500, seed=7),
                                                             (4000.0, 3000.0)), time.perf_counter() - t
    files = sorted(glob.glob(str(NAIP / "*2020*.tif")))
    if use_naip and files:
        t = time.perf_counter()
        yield "NAIP 2020 (5 m GSD)", PlanarScene.from_file(files[0], gsd_m=5.0), time.perf_counter() - t


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--workers", type=int, default=0)
    ap.add_argument("--no-naip", action="store_true")
    ap.add_argument("--no-3d", action="store_true", help="skip the kinggraph-3 aerial row")
    ap.add_argument("--d-min", type=float, default=5.0,
                    help="also plan the synthetic scene with this given d_min (m); 0 = skip")
    args = ap.parse_args()
    cam = Camera(320, 240, 300.0, 300.0)
    st = ServoSettings.make(dof=2, eps_d=0.1)
    goals = [nadir(-250.0, 0.0, 150.0), nadir(250.0, 0.0, 150.0)]
    params = PlanParams(graph_dim=2, domain="virtual", delta=1.0, margin=0.5, workers=args.workers,
                        max_extent_steps=80)
    rows = []
    runs = []
    for name, scene, t_scene in scenes(not args.no_naip):
        runs.append((name, scene, t_scene, params))
        if args.d_min > 0 and not runs[1:]:
            runs.append((f"{name}, given d_min {args.d_min:g} m", scene, 0.0,
                         dataclasses.replace(params, domain=args.d_min)))
    for name, scene, t_scene, params in runs:
        sensor = CameraSensor(scene, cam)
        planner = Planner(sensor, ServoNavigability(sensor, st), params)
        res = planner.plan(goals)
        j = res.to_json()
        dom = res.pairs[0].domain
        print(f"\n== {name} (texture built/read in {t_scene:.1f} s), {res.workers} workers")
        if dom is not None:
            print("extents (m), direction 0 = +X, counter-clockwise:",
                  " ".join(f"{e:.0f}" for e in dom.extents), f"-> d_min {res.d_min:.1f} m",
                  f"({dom.tasks} domain tasks, {dom.iterations} iterations)")
        print(f"nodes {j['nodes_initial']} initial / {j['nodes_final']} final, reinit "
              f"{j['reinitializations']}, searches {j['searches']}, edges judged {j['edges_evaluated']},"
              f" rejected {j['edges_rejected']}, memory {j['memory_size']} images, success {res.success}")
        print("time split (s): " + ", ".join(f"{b} {res.time_split[b]:.2f}" for b in BLOCKS)
              + f"; total {res.seconds:.1f} s")
        y = np.array([p[1] for p in j["path_poses"]])
        print(f"path: {len(y)} poses, max |y| off the straight line {np.max(np.abs(y)):.1f} m")
        rows.append((name, res.d_min, j["nodes_initial"], j["memory_size"], j["edges_evaluated"],
                     res.seconds, j["edges_rejected"], res.workers, res.success))
    print("\n| scene | d_min (m) | nodes | memory | edges judged | planning (s) |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r[0]} | {r[1]:.1f} | {r[2]} | {r[3]} | {r[4]} | {r[5]:.1f} |")
    print("thesis (C++, one task at a time): 1369 nodes, 37 images in 145.1 s; ex situ 35 images "
          "in 2286.5 s")
    keys = ("scene", "d_min_m", "nodes", "memory", "edges_judged", "planning_s", "edges_rejected",
            "workers", "success")
    table = [dict(zip(keys, r, strict=True), image="320x240", dof=2, graph="kinggraph-2") for r in rows]
    kg3 = [] if args.no_3d else kinggraph3(args.workers)
    first = table[0]
    parts = [f"{first['nodes']} nodes, {first['memory']} images in {first['planning_s']:.1f} s "
             f"(320×240, 2 DoF, {first['workers']} workers; thesis 1369 nodes, 37 images in 145.1 s at "
             "640×512, 2 DoF, one task at a time)"]
    for r in table[1:]:
        label = "given d_min" if "given" in r["scene"] else "NAIP 2020"
        parts.append(f"{label}: {r['nodes']} nodes, {r['edges_rejected']} edges rejected, "
                     f"{r['memory']} images in {r['planning_s']:.1f} s")
    if kg3:
        r = kg3[0]
        parts.append(f"kinggraph-3 (4 DoF): {r['nodes']} nodes, {r['memory']} images in "
                     f"{r['planning_s']:.1f} s, reached {r['reached']}")
    save("bench_planning", table + kg3, summary="; ".join(parts),
         what="500 m mission at 150 m over a 4 × 3 km aerial texture (320×240, 300 px, 2 DoF, ZN); NAIP "
              "2020; kinggraph-3", meta={"workers": args.workers, "thesis": {
                  "nodes": 1369, "memory": 37, "planning_s": 145.1, "image": "640x512", "dof": 2,
                  "workers": 1}})


KG3_MISSION = """
profile = "thesis"
[scene]
texture = "aerial.png"
size_m = [4000.0, 3000.0]
[camera]
width = 320
height = 240
fx = 300.0
fy = 300.0
[servo]
dof = ["vx", "vy", "vz", "wz"]
eps_d = 0.1
eps_o = 1e-3
[planning]
graph_dim = 3
domain = {domain}
delta = 5.0
max_extent_steps = 20
workers = {workers}
cost = "{cost}"
[[goals]]
pose = [-250.0, 0.0, 150.0, 3.141592653589793, 0.0, 0.0]
[[goals]]
pose = [250.0, 0.0, 200.0, 3.141592653589793, 0.0, 0.0]
"""


def kinggraph3(workers: int) -> list[dict]:
    """The kinggraph-3 aerial mission, planned with each cost and navigated (module doc)."""
    import tempfile

    import cv2

    from servonav.mission import load_mission
    from servonav.pns import navigate_mission, plan_mission

    rows, d_min = [], None
    with tempfile.TemporaryDirectory() as tmp:
        cv2.imwrite(str(Path(tmp) / "aerial.png"), aerial_texture(2000, 1500, seed=7))
        for cost in ("distance", "memory", "energy"):
            path = Path(tmp) / f"{cost}.toml"
            path.write_text(KG3_MISSION.format(domain='"virtual"' if d_min is None else d_min,
                                               workers=workers, cost=cost))
            m = load_mission(path)
            res, mem = plan_mission(m)
            j = res.to_json()
            dom = res.pairs[0].domain
            if dom is not None:
                d_min = res.d_min
                print(f"\n== kinggraph-3, 4 DoF: 26 extents (m) {' '.join(f'{e:.0f}' for e in dom.extents)}"
                      f" -> d_min {d_min:.0f} m ({dom.tasks} tasks, {dom.seconds:.1f} s)")
            if mem is None:
                rows.append((cost, j["nodes_final"], 0, res.seconds, None, 0, 0.0, False, 0.0))
                continue
            nav, out = navigate_mission(m, mem)
            z = np.array([p[2] for p in j["path_poses"]])
            climb = float(np.sum(np.clip(np.diff(z), 0, None)))
            rows.append((cost, j["nodes_final"], j["memory_size"], res.seconds,
                         out["final_position_error_m"], nav.iterations, nav.seconds, nav.reached_goal,
                         climb))
    print("\n| kinggraph-3 cost | nodes | memory | planning (s) | climb (m) | final error (m) | "
          "iterations | navigation (s) | reached |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        e = "-" if r[4] is None else f"{r[4]:.4f}"
        print(f"| {r[0]} | {r[1]} | {r[2]} | {r[3]:.1f} | {r[8]:.0f} | {e} | {r[5]} | {r[6]:.1f} | {r[7]} |")
    print("(planning of the memory and energy rows reuses the d_min of the distance row)")
    keys = ("cost", "nodes", "memory", "planning_s", "final_error_m", "iterations", "navigation_s",
            "reached", "climb_m")
    return [dict(zip(keys, r, strict=True), scene="kinggraph-3 synthetic", image="320x240", dof=4,
                 graph="kinggraph-3") for r in rows]


if __name__ == "__main__":
    main()
