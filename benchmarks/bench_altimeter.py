"""The non-camera SNA sensor on real data: a downward range profile over a 2 m DSM (and DTM).

Scene model: ../shared/data/elevation/dsm.tif (566 x 518 m residential district, buildings and trees
7-39 m, NAD83 / UTM 18N, read with :meth:`HeightMap.from_file`: pixel scale from the GeoTIFF, centred
on the origin) and dtm.tif (bare terrain, no-data -9999 masked). Skips cleanly when absent.

Sensor: :class:`RangeProfileSensor`, a 16 x 16 array of altimeter beams 3 m apart (a 45 m square),
gimballed (beams along -Z). Robot: kinematic, 2 DoF (vx, vy) at constant altitude Z = 80 m (41 m above
the highest roof). Servo: the range profile itself, exact interaction matrix, Gauss-Newton,
ε_d = 5 cm. Per scene: the virtual convergence domain (δ = 2 m, ≤ 30 steps) around the centre of the
two goals gives d_min; the SNA stage plans (``cost`` = distance and memory); then the robot navigates
the memory with the thesis memory access (one positioning task per element until ‖u‖ < ε_v, the one
servo loop), its ranges with seeded Gaussian noise (σ = 2 cm; the switch ‖u‖ < ε_v uses ε_v = 1 cm per
iteration, since noise of that size keeps ‖u‖ above the thesis' 1e-4). Reached = final error < 10 ε_d.
A lattice node is usable when ≥ 90 % of its beams measure (the DTM's 18 no-data blobs, removed
buildings, would otherwise exclude most nodes of a 45 m array); the servo uses the beams that measure.
The "memory" rows reuse the d_min of the "distance" rows (planning time without the domain).

    python benchmarks/bench_altimeter.py [--workers N]
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

import numpy as np
from _results import save

from servonav.geometry import matrix_to_pose, nadir
from servonav.memory import SensoryMemory
from servonav.navigation import hybrid_servo_navigation
from servonav.planning import Planner, PlanParams, ServoNavigability
from servonav.planning.stage import BLOCKS
from servonav.sensors.altimeter import HeightMap, RangeProfileSensor
from servonav.servo import ServoSettings
from servonav.worlds.kinematic import KinematicRobot

DATA = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "elevation"
Z = 80.0
NOISE = 0.02  # m, range noise of the robot's sensor
EPS_V = 0.01  # m/iteration, the memory-access switch ‖u‖ < ε_v under that noise (thesis 1e-4 is noise-free)


def navigate(sensor: RangeProfileSensor, st: ServoSettings, poses: list[np.ndarray], seed: int = 0):
    """Thesis memory access over the planned poses: servo to each element until ‖u‖ < ε_v.

    Returns ``(final_error_m, iterations, seconds, completed)``."""
    rng = np.random.default_rng(seed)

    def view(wMc):
        r, mask = sensor.measure(wMc)
        return (r + rng.normal(0.0, NOISE, r.shape)).astype(np.float32), mask

    st = dataclasses.replace(st, eps_v=EPS_V)
    robot = KinematicRobot(view, poses[0])
    memory = SensoryMemory([matrix_to_pose(M) for M in poses],
                           [sensor.measure(M)[0] for M in poses], sensor.description(), {})
    t0 = time.perf_counter()
    res = hybrid_servo_navigation(
        robot, memory, sensor, st, truth=robot.true_pose, goal_wMc=poses[-1], start_index=1)
    return res.final_position_error, res.iterations, time.perf_counter() - t0, res.completed


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--workers", type=int, default=0)
    args = ap.parse_args()
    files = [(n, DATA / f"{n}.tif") for n in ("dsm", "dtm") if (DATA / f"{n}.tif").is_file()]
    if not files:
        print(f"skipped: no elevation data under {DATA.resolve()}")
        return
    st = ServoSettings.make(dof=2, eps_d=0.05)
    goals = [nadir(-150.0, -100.0, Z), nadir(150.0, 100.0, Z)]
    base = PlanParams(graph_dim=2, domain="virtual", delta=2.0, margin=0.5, workers=args.workers,
                      max_extent_steps=30)
    rows = []
    for name, path in files:
        t = time.perf_counter()
        hm = HeightMap.from_file(path)
        t_read = time.perf_counter() - t
        h = hm.heights
        print(f"\n== {name}.tif: {hm.size_m[0]:.0f} x {hm.size_m[1]:.0f} m, heights "
              f"{np.nanmin(h):.1f}-{np.nanmax(h):.1f} m, no-data {100 * (1 - hm.valid_fraction):.2f} % "
              f"(read in {t_read:.2f} s)")
        sensor = RangeProfileSensor(hm, (16, 16), 3.0)
        d_min = None
        for cost in ("distance", "memory"):
            p = dataclasses.replace(base, cost=cost, domain=base.domain if d_min is None else d_min)
            res = Planner(sensor, ServoNavigability(sensor, st), p).plan(goals)
            j = res.to_json()
            dom = res.pairs[0].domain
            if dom is not None:
                print("extents (m), direction 0 = +X, counter-clockwise:",
                      " ".join(f"{e:.0f}" for e in dom.extents), f"-> d_min {res.d_min:.0f} m")
                d_min = res.d_min
            print(f"[{cost}] nodes {j['nodes_initial']}/{j['nodes_final']}, reinit "
                  f"{j['reinitializations']}, edges judged {j['edges_evaluated']}, rejected "
                  f"{j['edges_rejected']}, memory {j['memory_size']}, success {res.success}; time (s): "
                  + ", ".join(f"{b} {res.time_split[b]:.2f}" for b in BLOCKS))
            if not res.success:
                rows.append((name, cost, res.d_min, j["nodes_final"], 0, res.seconds, None, 0, 0.0, False,
                             j["edges_rejected"], j["edges_evaluated"]))
                continue
            err, iters, t_nav, done = navigate(sensor, st, res.path_poses)
            rows.append((name, cost, res.d_min, j["nodes_final"], j["memory_size"], res.seconds, err,
                         iters, t_nav, done and err < 10 * st.eps_d, j["edges_rejected"],
                         j["edges_evaluated"]))
    print("\n| model | cost | d_min (m) | nodes | memory | planning (s) | final error (m) | iterations "
          "| navigation (s) | reached |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        e = "-" if r[6] is None else f"{r[6]:.3f}"
        print(f"| {r[0]} | {r[1]} | {r[2]:.0f} | {r[3]} | {r[4]} | {r[5]:.2f} | {e} | {r[7]} | "
              f"{r[8]:.2f} | {r[9]} |")
    keys = ("model", "cost", "d_min_m", "nodes", "memory", "planning_s", "final_error_m", "iterations",
            "navigation_s", "reached", "edges_rejected", "edges_evaluated")
    table = [dict(zip(keys, r, strict=True)) for r in rows]
    parts = []
    for r in table:
        if r["cost"] != "distance":
            continue
        err = "not planned" if r["final_error_m"] is None else \
            f"{'reached' if r['reached'] else 'not reached'}, {r['final_error_m'] * 1e3:.0f} mm final error"
        parts.append(f"{r['model'].upper()}: {r['nodes']} nodes, {r['edges_rejected']} of "
                     f"{r['edges_evaluated']} edges rejected, {r['memory']} elements, "
                     f"{r['planning_s']:.2f} s, {err}")
    save("bench_altimeter", table, summary="; ".join(parts) + " (16×16 beams, 2 DoF)",
         what="a non-camera SNA sensor: a range-beam array over the real DSM/DTM, planned and navigated "
              "by the same code", meta={"workers": args.workers, "altitude_m": Z, "noise_m": NOISE,
                                        "eps_v": EPS_V})


if __name__ == "__main__":
    main()
