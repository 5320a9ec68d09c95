"""Held-out appearance: the cross-date method on worlds that differ from the model in ways it was not
tuned on (another band, a coarser sensor, a contrast inversion), against plain ZN.

The model is the NAIP 2009 orthophoto (R, G, B: grey = luminance), as in bench_crossdate. The worlds
are derived from later summers at run time, in a temporary folder (the data may not be committed):

* ``NIR YYYY``: the near-infrared band alone of summer YYYY (vegetation bright, water black: another
  sensor's response as well as another date);
* ``coarse YYYY``: summer YYYY's luminance at half the resolution (Gaussian σ 1 px, area-averaged to
  10 m per pixel, cubic back to the 5 m grid): a coarser satellite;
* ``inverted YYYY``: summer YYYY's luminance inverted (255 - grey): what a thermal or NIR band does to
  water and roads.

Scene, camera and criteria as bench_crossdate: 160 x 120, f = 75 px at 250 m (3.3 m per image pixel),
success = within 2 ground pixels (2 x 3.3 m); Gauss-Newton, 1 worker. (a) single tasks from a quarter
of the view (hybrid configuration, the task ends on ‖u‖ < ε_v); (b) missions: bench_crossdate's 3 goal
pairs 800 m apart, planned on the model (virtual domain x ``domain_ratio`` 0.5), navigated in every
world: reached within 2 px, completed off the goal, lost. Methods: ZN and bootstrap + pyramid MIND +
final registration (the README's keys for a model from another date), 2 DoF; the latter also in 4 DoF
(vx, vy, vz, wz) with an altimeter (σ 0.5 m) and in 6 DoF with an IMU (σ 0.2°) and the altimeter.
(c) The same missions with the README's keys, 2 DoF, on a 320 x 240 camera of focal 150 px (the same
view: twice the pixels each way, 1.7 m per image pixel, the keys' pixel sizes unchanged): reached
within 2 of its pixels (3.3 m) and within 2 of the 160 x 120 camera's (6.7 m).

    python benchmarks/bench_appearance.py [--tasks 10] [--segments 3]
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _results import save  # noqa: E402
from bench_crossdate import (  # noqa: E402
    ALT_M,
    DOF,
    FINAL,
    IMU_DEG,
    METHODS,
    RATIO,
    missions,
    single_tasks,
    world_files,
)
from bench_outdated import NAIP, NAIP_FX, NAIP_SCALE, naip_mission  # noqa: E402

from servonav.mission import load_mission  # noqa: E402

WORLDS = (("NIR", "2016"), ("NIR", "2020"), ("coarse", "2016"), ("inverted", "2012"))
ZN = "ZN"
RECOMMENDED = "bootstrap + pyramid MIND + final registration"
ALT4 = f"{RECOMMENDED}, 4 DoF, altimeter ({ALT_M:g} m)"
IMU_ALT6 = f"{RECOMMENDED}, 6 DoF, IMU ({IMU_DEG:g}°) + altimeter ({ALT_M:g} m)"
RUNS = {ZN: METHODS["ZN"], RECOMMENDED: METHODS[FINAL],
        ALT4: METHODS[FINAL] | {"dof": DOF[4], "world": {"altimeter_std_m": ALT_M}},
        IMU_ALT6: METHODS[FINAL] | {"dof": DOF[6],
                                    "world": {"altimeter_std_m": ALT_M, "imu_std_deg": IMU_DEG}}}


def derived_world(kind: str, source: Path, folder: Path) -> Path:
    """Write the ``kind`` world (module doc) of the NAIP GeoTIFF ``source`` into ``folder``: one band,
    uint8, the source's georeference."""
    import rasterio

    with rasterio.open(source) as ds:
        bands = ds.read().astype(np.float32)
        profile = ds.profile | {"count": 1, "dtype": "uint8"}
    grey = 0.299 * bands[0] + 0.587 * bands[1] + 0.114 * bands[2]
    if kind == "NIR":
        out = bands[3]
    elif kind == "coarse":
        h, w = grey.shape
        small = cv2.resize(cv2.GaussianBlur(grey, (0, 0), 1.0), (w // 2, h // 2),
                           interpolation=cv2.INTER_AREA)
        out = cv2.resize(small, (w, h), interpolation=cv2.INTER_CUBIC)
    elif kind == "inverted":
        out = 255.0 - grey
    else:
        raise ValueError(f"unknown world kind {kind!r}")
    path = folder / f"{source.stem}_{kind}.tif"
    with rasterio.open(path, "w", **profile) as dst:
        dst.write(np.clip(np.rint(out), 0, 255).astype(np.uint8), 1)
    return path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tasks", type=int, default=10, help="single tasks per world")
    ap.add_argument("--segments", type=int, default=3, help="missions: goal pairs")
    ap.add_argument("--half", type=float, default=400.0, help="missions: half the goal distance (m)")
    args = ap.parse_args()
    model, sources = world_files(sorted({y for _, y in WORLDS}))
    if model is None or not sources:
        print(f"skipped: no NAIP 2009 model and later GeoTIFFs in {NAIP}")
        return
    tmp = Path(tempfile.mkdtemp(prefix="servonav-appearance-"))
    t0 = time.perf_counter()
    worlds = {f"{k} {y}": derived_world(k, sources[y], tmp) for k, y in WORLDS if y in sources}
    z, fx = 0.25 * NAIP_SCALE, NAIP_FX
    side = 120 * z / fx
    print(f"NAIP 2009 model (grey), worlds {', '.join(worlds)}; 160 x 120 px, f = {fx:.0f} px at {z:.0f} m, "
          f"success = final error < {2 * z / fx:.1f} m (2 ground pixels)\n")
    rows = []
    print(f"## (a) single tasks from 1/4 view ({0.25 * side:.0f} m), {args.tasks} per world, 2 DoF\n")
    print("| method | " + " | ".join(worlds) + " | all |\n|---|" + "---|" * (len(worlds) + 1))
    for name in (ZN, RECOMMENDED):
        per = []
        for i, (label, world) in enumerate(worlds.items()):
            m = load_mission(naip_mission(tmp, model, world, args.half))
            st = dataclasses.replace(m.settings, **RUNS[name])
            r = single_tasks(m, st, [0.25 * side], args.tasks, seed=2000 + i)[0.25 * side]
            per.append(r["success"])
            rows.append({"part": "single", "method": name, "world": label, "offset_m": 0.25 * side} | r)
        print(f"| {name} | " + " | ".join(f"{100 * s:.0f} %" for s in per)
              + f" | {100 * np.mean(per):.0f} % |", flush=True)
    print(f"\n## (b) missions: {args.segments} goal pairs {2 * args.half:.0f} m apart, "
          f"domain_ratio {RATIO}\n")
    print("| method | goals | world | reached | final error | lost | ms/it. | end |\n" + "|---" * 8 + "|")
    runs = {k: v | {"planning": {"domain_ratio": RATIO}} for k, v in RUNS.items()}
    for r in missions(model, worlds, tmp, args.half, runs, args.segments):
        rows.append({"part": "mission", "world": r.pop("year")} | r)
    big = f"{RECOMMENDED}, 320×240"
    print(f"\n## (c) {big}: the missions of (b) with twice the pixels each way\n")
    for r in missions(model, worlds, tmp, args.half, {big: runs[RECOMMENDED]}, args.segments, scale=2):
        rows.append({"part": "mission", "world": r.pop("year")} | r)
    print("\n| method | single tasks within 2 px | missions reached | completed off the goal | lost |")
    print("|---|---|---|---|---|")
    parts = []
    for name in (*RUNS, big):
        single = [r["success"] for r in rows if r["part"] == "single" and r["method"] == name]
        mis = [r for r in rows if r["part"] == "mission" and r["method"] == name]
        reached = sum(bool(r.get("reached_2px")) for r in mis)
        off = [r["final_error_m"] for r in mis if r.get("false_completion")]
        lost = sum(bool(r.get("lost")) for r in mis)
        s = f"{100 * np.mean(single):.0f} %" if single else "-"
        print(f"| {name} | {s} | {reached}/{len(mis)} | {len(off)} | {lost} |")
        wide = sum(r.get("planned") and r["final_error_m"] < 2 * z / fx for r in mis) if name == big else None
        parts.append(f"{name}: " + (f"single tasks {s}, " if single else "")
                     + f"missions {reached}/{len(mis)} reached"
                     + (f" within 2 of its pixels ({wide}/{len(mis)} within the 160×120 camera's)" if wide
                        is not None else "") + f", {len(off)} completed off the goal"
                     + (f" ({', '.join(f'{e:.1f} m' for e in off)})" if off else "") + f", {lost} lost")
    seconds = time.perf_counter() - t0
    print(f"\n{seconds:.0f} s")
    save("bench_appearance", rows,
         summary="; ".join(parts) + f" (worlds {', '.join(worlds)}; 160×120, 1/4-view tasks, "
         f"{args.segments} goal pairs x {len(worlds)} worlds, 2 DoF unless stated)",
         what="held-out appearance, NAIP 2009 model against worlds it was not tuned on: a later summer's "
         "near-infrared band, a coarser sensor (10 m), a contrast inversion; ZN beside the cross-date keys",
         meta={"worlds": list(worlds), "image": [160, 120], "fx": fx, "altitude_m": z, "workers": 1,
               "tasks": args.tasks, "segments": args.segments, "domain_ratio": RATIO, "seconds": seconds})


if __name__ == "__main__":
    main()
