"""Planning at aerial scale: two goals 500 m apart at 150 m over a 4 km x 3 km aerial texture.

320x240 camera, 300 px focal (a 160 x 120 m footprint), 2 DoF, ZN, Gauss-Newton. The virtual
convergence domain (δ = 1 m) gives d_min, then the SNA stage plans the visual memory with all cores.
Evaluation criteria scaled to the altitude: ε_d = 0.1 m (the thesis' 0.5 mm at ~0.5 m is 1e-3 of the
altitude; we use 7e-4). Scenes: the synthetic aerial texture (always), and NAIP 2020 at its 5 m GSD
when ../shared/data/naip is present.

    python benchmarks/bench_planning.py [--workers N] [--no-naip]
"""

from __future__ import annotations

import argparse
import dataclasses
import glob
import time
from pathlib import Path

import numpy as np

from servonav.camera import Camera
from servonav.geometry import nadir
from servonav.planning import Planner, PlanParams, ServoNavigability
from servonav.planning.stage import BLOCKS
from servonav.scene import PlanarScene
from servonav.sensors.camera import CameraSensor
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
                     res.seconds))
    print("\n| scene | d_min (m) | nodes | memory | edges judged | planning (s) |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r[0]} | {r[1]:.1f} | {r[2]} | {r[3]} | {r[4]} | {r[5]:.1f} |")
    print("thesis (C++, one task at a time): 1369 nodes, 37 images in 145.1 s; ex situ 35 images "
          "in 2286.5 s")


if __name__ == "__main__":
    main()
