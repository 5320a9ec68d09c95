"""PT&R experiments of thesis 3.6 in the simulated quadrotor world, plus PT&R against PNS.

1. Positioning (3.6.1), two-threshold servo/hover switch (ε_min < C < ε_max), quadrotor with the
   Eq. 3.7 attitude approximation and 184 ms latency: indoor hover drift (pure hover vs the switch),
   indoor gusts (a "fan"), outdoor crossroad at 10 m with a pedestrian crossing the view.
2. Navigation (3.6.2), round trips: indoor 55 cm straight line at 0.9 m over a 4 m print; outdoor
   ("parking") 8 m at 13 m altitude over a model that is a *snapshot taken at 30 m* (the world rendered
   from 30 m is the model's texture). Then a second round trip from where the first ended.
3. PT&R against PNS on a textureless-zone mission (a uniform rectangle across the straight line):
   PT&R teaches the straight line and fails in the zone; PNS (servonav.pns.plan_mission) detours.

    python benchmarks/bench_ptr.py [--out DIR] [--only positioning,roundtrip,pns]
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

import cv2
import numpy as np
from _results import save

from servonav.camera import Camera
from servonav.features import FeatureSpec
from servonav.geometry import nadir
from servonav.io import write_json
from servonav.mission import load_mission
from servonav.pns import mission_robot, mission_world
from servonav.ptr import HOVER_RATIO, hover_servo, repeat, teach
from servonav.ptr_root import mission_teach_parameters, ptr_feature, ptr_settings
from servonav.render import render
from servonav.scene import PlanarScene
from servonav.servo import ServoSettings, make_target
from servonav.synth import aerial_texture
from servonav.worlds.quadrotor import QuadrotorRobot
from servonav.worlds.world import Occluder, World

PI = np.pi


# -- 1. positioning -----------------------------------------------------------------------------------


def positioning(out: Path) -> list[dict]:
    """The three positioning experiments, each with pure hover as the baseline, and the switch with
    the thesis' threshold ratio (ε_min = 0.7 ε_max) and with ours (ε_min = 0.01: servo on any change)."""
    rows = []
    spec = FeatureSpec("gzn", 3.0)
    st = ServoSettings.make(4, feature=spec, gain=1.0, dt=1 / 30)
    eps_max, seconds = 1.8, 60.0
    thresholds = {"thesis ratio": HOVER_RATIO * eps_max, "ours": 0.01}
    n = int(seconds * 30)
    indoor = PlanarScene(aerial_texture(1024, 1024, seed=7), (4.0, 4.0))
    outdoor = PlanarScene(aerial_texture(2048, 2048, seed=11), (60.0, 60.0))
    cam = Camera(160, 120, 100.0, 100.0)
    cases = [
        ("indoor hybrid servoing (hover drift)", indoor, 0.9, {"drift_std": 0.02}, [], {}),
        ("indoor gusty (fan)", indoor, 0.9, {"wind_std": 0.03, "drift_std": 0.02}, [], {}),
        ("outdoor crossroad + pedestrian", outdoor, 10.0, {"wind_std": 0.05, "drift_std": 0.02},
         # a dark 0.8 x 1.6 m figure with its shadow walking across the view at 1.4 m/s from t = 0
         [Occluder((0.8, 1.6), (-8.0, 1.0), (1.4, 0.0), 30.0)],
         {"gain": 1.1, "offset": -10.0, "noise_std": 2.0}),
    ]
    for name, scene, alt, dist, occ, photo in cases:
        g = nadir(0.0, 0.0, alt)
        img, mask = render(scene, cam, g)
        target = make_target(st, cam, img, mask, g)
        for servo, label in ((False, "ours"), (True, "thesis ratio"), (True, "ours")):
            eps_min = thresholds[label]
            world = World(scene, cam, seed=3, occluders=occ, **photo)
            robot = QuadrotorRobot(world, g, **dist)
            r = hover_servo(robot, target, st, eps_min, eps_max, n, robot.true_pose, g, servo=servo)
            costs = np.asarray(r.costs)
            row = {"experiment": name, "eps_min": eps_min, "eps_max": eps_max,
                   "mode": f"switch, ε_min {eps_min:.2g} ({label})" if servo else "hover only",
                   "held_s": r.iterations / 30, "failed": r.failed, "reason": r.reason,
                   "servo_fraction": r.servo_fraction, "median_error_m": float(np.median(r.position_errors)),
                   "max_error_m": r.max_error, "max_cost": float(costs.max()), "seconds": r.seconds}
            if occ:
                vis = [k for k in range(r.iterations) if _occluder_in_view(occ[0], k / 30, cam, alt)]
                row["occluded_s"] = len(vis) / 30
                row["servo_while_occluded"] = (sum(r.modes[k] == "servo" for k in vis if k < len(r.modes))
                                               / max(len(vis), 1))
            rows.append(row)
    hdr = (f"{'experiment':36s} {'mode':30s} {'held s':>7s} {'servo %':>8s} {'median mm':>10s} "
           f"{'max mm':>8s} {'max C':>6s}  outcome")
    print(hdr)
    print("-" * len(hdr))
    for r in rows:
        print(f"{r['experiment']:36s} {r['mode']:30s} {r['held_s']:7.1f} {100 * r['servo_fraction']:8.0f} "
              f"{r['median_error_m'] * 1e3:10.1f} {r['max_error_m'] * 1e3:8.1f} {r['max_cost']:6.2f}  "
              f"{r['reason']}")
        if "occluded_s" in r:
            print(f"{'':36s} pedestrian in view {r['occluded_s']:.1f} s; servoing during "
                  f"{100 * r['servo_while_occluded']:.0f} % of it")
    print(f"(ε_max = {eps_max}, per-pixel GZN cost σ = {spec.sigma} px; 4 DoF, gain 1, "
          "30 Hz, latency 184 ± 11 ms)")
    write_json(out / "positioning.json", rows)
    return rows


def _occluder_in_view(o: Occluder, t: float, cam: Camera, alt: float) -> bool:
    fw, fh = cam.ground_footprint(alt)
    c = o.corners(t)
    return bool(c[:, 0].max() > -fw / 2 and c[:, 0].min() < fw / 2 and c[:, 1].max() > -fh / 2
                and c[:, 1].min() < fh / 2)


# -- 2. round trips -----------------------------------------------------------------------------------


def write_mission(folder: Path, texture: np.ndarray, size_m, camera: Camera, goals, *, ptr: dict,
                  servo: dict, world: dict, world_texture: np.ndarray | None = None,
                  world_size=None, textureless=None) -> Path:
    """A mission folder (texture PNGs + mission.toml) for the CLI and load_mission."""
    folder.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(folder / "model.png"), np.clip(texture, 0, 255).astype(np.uint8))
    lines = ['profile = "thesis"', "[scene]", 'texture = "model.png"', f"size_m = [{size_m[0]}, {size_m[1]}]"]
    if textureless:
        lines.append(f"textureless = {[list(r) for r in textureless]}")
    lines += ["", "[world]"]
    if world_texture is not None:
        cv2.imwrite(str(folder / "world.png"), np.clip(world_texture, 0, 255).astype(np.uint8))
        lines += ['texture = "world.png"', f"size_m = [{world_size[0]}, {world_size[1]}]"]
    if textureless:
        lines.append(f"textureless = {[list(r) for r in textureless]}")
    lines += [f"{k} = {_toml(v)}" for k, v in world.items()]
    lines += ["", "[camera]", f"width = {camera.width}", f"height = {camera.height}", f"fx = {camera.fx}",
              "", "[servo]"] + [f"{k} = {_toml(v)}" for k, v in servo.items()]
    lines += ["", "[ptr]"] + [f"{k} = {_toml(v)}" for k, v in ptr.items()]
    for g in goals:
        lines += ["", "[[goals]]", f"pose = [{g[0]}, {g[1]}, {g[2]}, {PI}, 0.0, 0.0]"]
    path = folder / "mission.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


def _toml(v) -> str:
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, bool):
        return "true" if v else "false"
    return repr(v)


def run_round_trips(path: Path, trips: int = 2) -> dict:
    """Teach, then ``trips`` consecutive round trips of the mission's robot (the second starts where
    the first ended)."""
    m = load_mission(path)
    p = m.raw.ptr
    t = teach(m.scene, m.camera, m.goals, ptr_feature(m), *mission_teach_parameters(m), m.digest())
    world = mission_world(m)
    robot = mission_robot(m, world, m.goals[0])
    st = ptr_settings(m)
    out = {"memory_size": len(t.memory), "teach_s": t.seconds, "trips": []}
    for _ in range(trips):
        r = repeat(robot, t.memory, m.camera, st, p.eps_e, round_trip=True, truth=robot.true_pose,
                   settle_iterations=p.settle, max_iterations=st.eps_t * len(t.memory))
        data = r.to_json()
        out["trips"].append(data)
        if not r.reached_goal:
            break
    return out


def round_trips(out: Path) -> dict:
    cam = Camera(160, 120, 100.0, 100.0)
    results = {}
    # Indoor (3.6.2): 55 cm at 0.9 m over a 4 m print; the world is the print under other lights.
    tex = aerial_texture(1024, 1024, seed=7).astype(np.float32)
    indoor = write_mission(
        out / "indoor", tex, (4.0, 4.0), cam, [(-0.275, 0.0, 0.9), (0.275, 0.0, 0.9)],
        ptr={"step": 0.01, "eps_slope": 6.0, "eps_e": 0.05},  # settle: the thesis' 20 (default)
        servo={"feature": "gzn", "sigma": 3.0, "dof": 4, "gain": 1.0, "dt": 1 / 30, "eps_t": 600},
        world={"robot": "quadrotor", "gain": 1.2, "offset": -15.0, "noise_std": 2.0, "wind_std": 0.01,
               "seed": 1},
    )
    # Outdoor "parking": the world is a 60 m aerial image; the model is the snapshot the drone took
    # from 30 m (640x480, f = 500 px); flight at 13 m with a 160x120 f = 125 px camera (10.4 cm/px).
    # Measured: with a 320x240 f = 250 px flight camera (5.2 cm/px, finer than the 6 cm/px model, as
    # in the thesis) the first leg completed 11 of 12 elements and then never met eps_e at the last.
    world_tex = aerial_texture(2048, 2048, seed=11).astype(np.float32)
    world_scene = PlanarScene(world_tex, (60.0, 60.0))
    snap_cam = Camera(640, 480, 500.0, 500.0)
    snap, _ = render(world_scene, snap_cam, nadir(0.0, 0.0, 30.0))
    snap_size = snap_cam.ground_footprint(30.0)
    ocam = Camera(160, 120, 125.0, 125.0)
    outdoor = write_mission(
        out / "outdoor", snap, snap_size, ocam, [(-4.0, 0.0, 13.0), (4.0, 0.0, 13.0)],
        ptr={"step": 0.1, "eps_slope": 0.5, "eps_e": 0.05},
        servo={"feature": "gzn", "sigma": 2.0, "dof": 4, "gain": 1.0, "dt": 1 / 30, "eps_t": 900},
        world={"robot": "quadrotor", "gain": 0.9, "offset": 10.0, "noise_std": 2.0, "wind_std": 0.1,
               "seed": 2},
        world_texture=world_tex, world_size=(60.0, 60.0),
    )
    print(f"outdoor model: snapshot {snap_cam.width}x{snap_cam.height} from 30 m = "
          f"{snap_size[0]:.1f} x {snap_size[1]:.1f} m at {snap_size[0] / snap_cam.width * 100:.1f} cm/px; "
          f"flight camera at 13 m: {13 / ocam.fx * 100:.1f} cm/px")
    hdr = (f"{'mission':8s} {'memory':>6s} {'trip':>4s} {'leg':>3s} {'reached':>7s} {'error mm':>9s} "
           f"{'updates':>7s} {'iter':>6s} {'flight s':>8s}  reason")
    print(hdr)
    print("-" * len(hdr))
    for name, path in (("indoor", indoor), ("outdoor", outdoor)):
        t0 = time.perf_counter()
        res = run_round_trips(path)
        res["wall_s"] = time.perf_counter() - t0
        results[name] = res
        for k, trip in enumerate(res["trips"]):
            for j, leg in enumerate(trip["legs"]):
                err = leg["final_position_error_m"]
                ok = str(leg["reached_goal"])
                print(f"{name:8s} {res['memory_size']:6d} {k + 1:4d} {j + 1:3d} {ok:>7s} "
                      f"{'-' if err is None else f'{err * 1e3:.1f}':>9s} {leg.get('memory_updates', 0):7d} "
                      f"{leg.get('iterations', 0):6d} {leg.get('iterations', 0) / 30:8.1f}  {leg['reason']}")
        write_json(out / f"{name}_roundtrips.json", res)
    return results


# -- 3. PT&R against PNS ------------------------------------------------------------------------------


def ptr_vs_pns(out: Path) -> dict | None:
    try:
        from servonav.pns import plan_mission
    except ImportError as exc:
        print(f"PNS not available ({exc}); skipped")
        return None
    from servonav.pns import navigate_mission

    cam = Camera(160, 120, 200.0, 200.0)
    tex = aerial_texture(640, 480, seed=3).astype(np.float32)
    zone = (-0.08, -0.22, 0.08, -0.02)  # across the line y = -0.1, larger than the 0.2 x 0.15 m view
    path = write_mission(
        out / "textureless", tex, (0.8, 0.6), cam, [(-0.15, -0.1, 0.25), (0.15, -0.1, 0.25)],
        ptr={"step": 0.005, "eps_slope": 40.0, "eps_e": 0.01},
        servo={"feature": "gzn", "sigma": 2.0, "dof": 2, "eps_t": 300, "eps_v": 1e-5},
        world={"robot": "kinematic"}, textureless=[zone],
    )
    m = load_mission(path)
    res = {}
    t0 = time.perf_counter()
    t = teach(m.scene, m.camera, m.goals, ptr_feature(m), *mission_teach_parameters(m), m.digest())
    robot = mission_robot(m, mission_world(m), m.goals[0])
    r = repeat(robot, t.memory, m.camera, ptr_settings(m), m.raw.ptr.eps_e, truth=robot.true_pose)
    leg = r.legs[0]
    res["PT&R"] = {"memory": len(t.memory), "reached": leg.reached_goal, "error_m": leg.final_position_error,
                   "travelled_m": leg.distance_travelled, "reason": leg.reason,
                   "seconds": time.perf_counter() - t0,
                   "max_offset_m": float(np.max(np.abs(np.asarray(leg.trajectory)[:, 1] + 0.1)))}
    t0 = time.perf_counter()
    # PNS with its own feature (ZN, thesis ch. 5) on the same scene, goals and servo settings
    pm = dataclasses.replace(m, settings=dataclasses.replace(m.settings, feature=FeatureSpec("zn")))
    plan, memory = plan_mission(pm)
    nav, data = navigate_mission(pm, memory, switching="velocity")
    poses = np.asarray(memory.poses)
    res["PNS"] = {"memory": len(memory), "reached": nav.reached_goal, "error_m": nav.final_position_error,
                  "travelled_m": nav.distance_travelled, "reason": nav.reason,
                  "seconds": time.perf_counter() - t0,
                  "max_offset_m": float(np.max(np.abs(poses[:, 1] + 0.1)))}
    print(f"textureless zone {zone} m across the line y = -0.1 m (goals 0.3 m apart at 0.25 m)")
    hdr = f"{'system':6s} {'memory':>6s} {'reached':>7s} {'error mm':>9s} {'travelled m':>11s} " \
          f"{'max |y+0.1| mm':>14s} {'s':>6s}  reason"
    print(hdr)
    print("-" * len(hdr))
    for k, v in res.items():
        err = "-" if v["error_m"] is None else f"{v['error_m'] * 1e3:.1f}"
        print(f"{k:6s} {v['memory']:6d} {str(v['reached']):>7s} {err:>9s} {v['travelled_m'] or 0:11.3f} "
              f"{v['max_offset_m'] * 1e3:14.1f} {v['seconds']:6.1f}  {v['reason']}")
    write_json(out / "ptr_vs_pns.json", res)
    return res


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="bench_out/ptr")
    ap.add_argument("--only", default="positioning,roundtrip,pns")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    only = set(args.only.split(","))
    rows, parts = [], []
    if "positioning" in only:
        print("== positioning experiments (3.6.1) ==")
        pos = positioning(out)
        rows += [{"part": "positioning", **r} for r in pos]
        modes = dict.fromkeys(r["mode"] for r in pos)
        held = {m: sum(not r["failed"] for r in pos if r["mode"] == m) for m in modes}
        parts.append("positioning held 60 s: " + ", ".join(f"{m} {k}/3" for m, k in held.items()))
        print()
    if "roundtrip" in only:
        print("== round trips (3.6.2) ==")
        trips = round_trips(out)
        for name, res in trips.items():
            legs = [leg for trip in res["trips"] for leg in trip["legs"]]
            errs = [e for e in (leg["final_position_error_m"] for leg in legs) if e is not None]
            rows.append({"part": "round trip", "mission": name, "memory": res["memory_size"],
                         "legs": legs, "wall_s": res["wall_s"]})
            ok = sum(leg["reached_goal"] for leg in legs)
            parts.append(f"{name} round trips: {ok}/{len(legs)} legs reached"
                         + (f" ({min(errs) * 1e3:.0f}–{max(errs) * 1e3:.0f} mm)" if errs else ""))
        print()
    if "pns" in only:
        print("== PT&R against PNS, textureless zone ==")
        vs = ptr_vs_pns(out)
        if vs:
            rows += [{"part": "PT&R vs PNS", "system": k, **v} for k, v in vs.items()]
            parts.append("textureless zone: " + ", ".join(
                f"{k} {'reached' if v['reached'] else 'not reached'}"
                + ("" if v["error_m"] is None else f" ({v['error_m'] * 1e3:.0f} mm off)")
                for k, v in vs.items()))
    if only == {"positioning", "roundtrip", "pns"}:
        save("bench_ptr", rows, summary="; ".join(parts) + " (160×120, quadrotor 4 DoF, 184 ms latency)",
             what="PT&R: servo/hover switch (drift, gusts, pedestrian; thesis and our thresholds), indoor "
                  "55 cm and outdoor 8 m round trips (20 null commands after an update), PT&R vs PNS on a "
                  "textureless zone")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
