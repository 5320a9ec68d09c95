"""Outdated mesh (thesis ch. 7, failed after 225 of 495 mm): plain ZN against robust M-estimators.

The plan is made on the model only (it does not depend on the world), once per scene; the robot then
navigates the same memory three times, with ``[servo] robust = "none" | "huber" | "tukey"``.

(a) Thesis scale, as benchmarks/bench_missions.py: the shipped demo model (servonav/data/demo.png,
    1.0 x 0.75 m print), goals 495 mm apart at 0.25 m, 160 x 120 camera f = 150 px, 2 DoF, the
    67 cm arm; the world is ``servonav.synth``'s newer survey of the same place at change strength
    0.4 (the shipped demo_newer.png) and 1.0 (40 % of the fields and 15 % of the buildings changed).
(b) Where ../shared/data/naip/ exists: the 2009 NAIP orthophoto (5 m GSD, 4.7 x 3.6 km) as the
    model, later summers as the world (gaps 1-11 years); 160 x 120 camera f = 75 px at 250 m (a
    533 x 400 m view, 3.3 m per pixel), goals 1.5 km apart, δ = 2 m, ε_d = 0.5 m, ε_v = 0.2 m (the
    thesis lengths scaled by 1000).

Printed per world: reached (final error < 10 ε_d), distance travelled / goal distance, final error,
iterations, and the navigation's median ms per iteration.

    python benchmarks/bench_outdated.py [--quick] [--years 2010,2014,2020]
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import tempfile
import time
from importlib.resources import files
from pathlib import Path

import cv2
from _results import save

from servonav.camera import Camera
from servonav.features import FeatureSpec
from servonav.geometry import nadir, pose_to_matrix
from servonav.mission import load_mission
from servonav.pns import navigate_mission, plan_mission
from servonav.profiles import FIELD_THRESHOLDS, View
from servonav.render import render
from servonav.scene import PlanarScene
from servonav.servo import ServoSettings, current_error, make_target
from servonav.synth import DEMO_TEXTURE, aerial_texture

DATA = files("servonav") / "data"
NAIP = Path(__file__).resolve().parents[2] / "shared" / "data" / "naip"
ROBUST = ("none", "huber", "tukey")

TEMPLATE = """
profile = "thesis"
[scene]
texture = "{model}"
{model_size}
[world]
texture = "{world}"
{world_size}
seed = 1
noise_std = 1.0
{robot}
[camera]
width = {width}
height = {height}
fx = {fx}
[servo]
feature = "zn"
dof = 2
eps_d = {eps_d}
eps_o = {eps_o}
eps_t = 400
eps_v = {eps_v}
[planning]
graph_dim = 2
domain = "virtual"
delta = {delta}
[[goals]]
pose = [{x0}, 0.0, {z}, 3.141592653589793, 0.0, 0.0]
[[goals]]
pose = [{x1}, 0.0, {z}, 3.141592653589793, 0.0, 0.0]
[start]
pose = [{xs}, {ys}, {z}, 3.141592653589793, 0.0, 0.0]
"""


def demo_mission(tmp: Path, amount: float, half: float, delta: float) -> Path:
    """The bench_missions outdated-mesh mission with the newer survey at change strength ``amount``."""
    t = DEMO_TEXTURE
    world = tmp / f"newer_{amount:.2f}.png"
    cv2.imwrite(str(world), aerial_texture(t["width"], t["height"], t["seed"], newer=True,
                                           change_amount=amount))
    size = "size_m = [1.0, 0.75]"
    p = tmp / f"outdated_{amount:.2f}.toml"
    p.write_text(TEMPLATE.format(
        model=DATA / "demo.png", model_size=size, world=world, world_size=size,
        robot="reach_m = 0.67\nbase = [0.0, 0.0, -0.2]\ntilt_limit_rad = 0.1", width=160, height=120,
        fx=150.0,
        eps_d=0.0005, eps_o=0.001, eps_v=0.0002,
        delta=delta, x0=-half, x1=half, xs=-half + 0.003, ys=0.002, z=0.25))
    return p


NAIP_SCALE, NAIP_FX = 1000.0, 75.0


def naip_mission(tmp: Path, model: Path, world: Path, half: float, scale: int = 1) -> Path:
    """NAIP model year against a world year: the thesis lengths scaled by NAIP_SCALE (0.25 m -> 250 m),
    a 160 x 120 camera of focal NAIP_FX px, or ``scale`` times as many pixels each way (the same view)."""
    s = NAIP_SCALE
    th = field_thresholds(0.25 * s, NAIP_FX)  # the 160 x 120 view's, for every ``scale`` (same view)
    p = tmp / f"naip_{world.stem}{'' if scale == 1 else f'_x{scale}'}.toml"
    p.write_text(TEMPLATE.format(model=model, model_size="", world=world, world_size="", robot="",
                                 width=160 * scale, height=120 * scale, fx=NAIP_FX * scale,
                                 eps_d=th["eps_d"], eps_o=th["eps_o"], eps_v=th["eps_v"], delta=th["delta"],
                                 x0=-half, x1=half, xs=-half + 0.003 * s, ys=0.002 * s, z=0.25 * s))
    return p


def field_thresholds(altitude_m: float, fx: float) -> dict[str, float]:
    """The thresholds the field profile derives for a view at ``altitude_m`` with focal ``fx`` px
    (servonav.profiles): these missions name the thesis profile and the methods one by one, with the
    thresholds a user's mission would get."""
    view = View(altitude_m, fx, 160, 120)
    return {k: view.to_si(t.field, "px", t.kind) for (_, k), t in FIELD_THRESHOLDS.items()}


def run(path: Path, label: str, scale_mm: float = 1.0) -> list[dict]:
    """Plan ``path`` once (model only), navigate it with each estimator; print and return the rows."""
    m = load_mission(path)
    t0 = time.perf_counter()
    plan, memory = plan_mission(m)
    plan_s = time.perf_counter() - t0
    goal_d = float(((m.goals[-1][:3, 3] - m.start[:3, 3]) ** 2).sum() ** 0.5)
    rows = []
    if memory is None:
        print(f"| {label} | — | not planned: {plan.reason} | | | | | |", flush=True)
        return rows
    for robust in ROBUST:
        m.settings = dataclasses.replace(m.settings, robust=robust)
        t1 = time.perf_counter()
        res, _ = navigate_mission(m, memory)
        nav_s = time.perf_counter() - t1
        row = dict(label=label, robust=robust, reached=res.reached_goal, travelled=res.distance_travelled,
                   goal=goal_d, error=res.final_position_error, iterations=res.iterations,
                   ms=1e3 * nav_s / max(res.iterations, 1), reason=res.reason, memory=len(memory))
        rows.append(row)
        unit = "mm" if scale_mm == 1.0 else "m"
        k = 1e3 if scale_mm == 1.0 else 1.0
        print(f"| {label} | {robust} | {'yes' if row['reached'] else 'no'} | "
              f"{row['travelled'] * k:.0f} / {goal_d * k:.0f} {unit} | {row['error'] * k:.2f} {unit} | "
              f"{row['iterations']} | {row['ms']:.2f} | {len(memory)} (plan {plan_s:.0f} s) | "
              f"{row['reason'][:60]} |", flush=True)
    return rows


def iteration_times(width: int, height: int, repeats: int = 50) -> dict:
    """Median ms of the control law alone and of a whole iteration (render + error + control), 6 DoF
    ZN, for each estimator, on bench_servo's aerial scene and pose."""
    f = 300.0 * width / 320
    cam = Camera(width, height, f, f)
    scene = PlanarScene(aerial_texture(1600, 1200, seed=1), (400.0, 300.0))
    goal = nadir(0, 0, 100.0)
    pose = goal @ pose_to_matrix([0.5, -0.3, 0.4, 0.002, -0.001, 0.01])
    out = {}
    for robust in ROBUST:
        st = ServoSettings.make(dof=6, feature=FeatureSpec("zn"), robust=robust)
        target = make_target(st, cam, *render(scene, cam, goal), goal)
        law = target.law(st)
        ctl, tot = [], []
        for _ in range(repeats):
            t0 = time.perf_counter()
            e, _ = current_error(target, *render(scene, cam, pose))
            t1 = time.perf_counter()
            law.velocity(e, None)
            t2 = time.perf_counter()
            ctl.append(t2 - t1)
            tot.append(t2 - t0)
        out[robust] = (1e3 * statistics.median(ctl), 1e3 * statistics.median(tot))
    return out


HEADER = ("| world | robust | reached | travelled / goal distance | final error | iterations | "
          "ms/iteration | memory | why it ended |\n|---|---|---|---|---|---|---|---|---|")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="shorter missions (goals 165 mm / 800 m apart)")
    ap.add_argument("--years", default="2010,2012,2014,2016,2018,2020", help="NAIP world years")
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="servonav-outdated-"))
    t0 = time.perf_counter()

    print("## ms per iteration, 6 DoF ZN: control law alone / whole iteration (median of 50)\n")
    print("| image | " + " | ".join(ROBUST) + " | robust / plain (whole iteration) |")
    print("|---|---|---|---|---|")
    rows = []
    for w, h in ((320, 240), (640, 512)):
        t = iteration_times(w, h)
        rows += [{"part": "ms per iteration", "image": f"{w}x{h}", "robust": r, "control_ms": t[r][0],
                  "iteration_ms": t[r][1]} for r in ROBUST]
        cells = " | ".join(f"{t[r][0]:.3f} / {t[r][1]:.3f}" for r in ROBUST)
        ratio = ", ".join(f"{r} {t[r][1] / t['none'][1]:.2f}x" for r in ROBUST[1:])
        print(f"| {w}x{h} | {cells} | {ratio} |", flush=True)
    print()

    half, delta = (0.0825, 0.004) if args.quick else (0.2475, 0.002)
    print(f"## (a) outdated mesh at the thesis scale: demo model, newer survey as the world "
          f"(goals {2e3 * half:.0f} mm apart; thesis: failed after 225 of 495 mm)\n")
    print(HEADER)
    for amount in (0.4, 1.0):
        rows += [{"part": "demo", "change": amount, **r}
                 for r in run(demo_mission(tmp, amount, half, delta), f"demo newer, change {amount:.1f}")]

    print("\n## (b) NAIP 2009 model, later summers as the world\n")
    tifs = sorted(NAIP.glob("*.tif")) if NAIP.is_dir() else []
    model = next((t for t in tifs if "_2009" in t.stem), None)
    if model is None:
        print(f"skipped: no NAIP GeoTIFFs in {NAIP}")
    else:
        years = [y.strip() for y in args.years.split(",") if y.strip()]
        nhalf = 400.0 if args.quick else 750.0
        z, fx = 0.25 * NAIP_SCALE, NAIP_FX
        print(f"({z:.0f} m altitude, 160 x 120 px f = {fx:.0f} px: a {160 * z / fx:.0f} x "
              f"{120 * z / fx:.0f} m view at {z / fx:.1f} m per pixel; goals {2 * nhalf:.0f} m apart; "
              f"δ = {0.002 * NAIP_SCALE:.1f} m, "
              f"ε_d = {0.0005 * NAIP_SCALE:.1f} m; reached = final error < {0.005 * NAIP_SCALE:.0f} m; the "
              "tie points of the years differ by up to 2 m)\n")
        print(HEADER)
        for y in years:
            world = next((t for t in tifs if f"_{y}" in t.stem), None)
            if world is None:
                print(f"| {y} | — | no file | | | | | | |")
                continue
            rows += [{"part": "naip", "world_year": int(y), **r} for r in
                     run(naip_mission(tmp, model, world, nhalf), f"2009 → {y} ({int(y) - 2009} y)",
                         scale_mm=0.0)]
    print(f"\ntotal {time.perf_counter() - t0:.1f} s (missions in {tmp})")
    save("bench_outdated", rows, summary=summary(rows),
         what="robust M-estimators (Huber, Tukey) against plain ZN on outdated meshes (demo survey; NAIP "
              "2009 model against 2010–2020 worlds)", meta={"quick": args.quick, "years": args.years,
                                                             "image": "160x120"})


def summary(rows: list[dict]) -> str:
    demo = [r for r in rows if r["part"] == "demo"]
    naip = [r for r in rows if r["part"] == "naip"]
    out = f"demo: {sum(r['reached'] for r in demo)}/{len(demo)} runs reach"
    if naip:
        ok = [r for r in naip if r["reached"]]
        best = min(naip, key=lambda r: r["error"])
        out += (f"; NAIP: {len(ok)}/{len(naip)} runs reach within {0.005 * NAIP_SCALE:.0f} m (best: "
                f"{best['label']}, {best['robust']}, {best['error']:.1f} m)")
    times = {r["robust"]: r["iteration_ms"] for r in rows if r["part"] == "ms per iteration"
             and r["image"] == "320x240"}
    if times:
        out += ("; whole iteration at 320×240: " + ", ".join(f"{k} {v:.2f} ms" for k, v in times.items()))
    return out + " (160×120 missions, 2 DoF)"


if __name__ == "__main__":
    main()
