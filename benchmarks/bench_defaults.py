"""Should coarse to fine be the default? The thesis-scale missions and the demo, planned then
navigated, with the plain servo (the thesis' law, today's default) beside the keys that widen the
basin: ``levels = 4`` (a Gaussian pyramid of the feature in the one loop), ``bootstrap = true``
(one registration when each task starts) and ``final_registration = "cfog"``.

Missions: bench_missions' (thesis bench geometry, 160 x 120 camera, f = 150 px, all usable CPUs; the
MuJoCo row left out: its EGL context must not exist before the next variant's planners fork) and the
shipped demo (``servonav demo``: 320 x 240, f = 300 px, planned on demo.png, navigated in
demo_newer.png). Each variant plans its own missions: the domains d_min (hybrid and virtual, 2 DoF)
are measured with its law, the missions spaced by them. Per mission: d_min, memory size, planning
seconds, reached, final error, navigation iterations and seconds; per variant the sums, and the ratio
of its time to the plain one's (the same process, one after the other).

    python benchmarks/bench_defaults.py [--quick] [--variants plain,levels 4]
"""

from __future__ import annotations

import argparse
import os
import re
import statistics
import tempfile
import time
from pathlib import Path

from _results import save
from bench_missions import HALF, NAIP, missions, run, write

from servonav.apps.demo import install_demo
from servonav.mission import load_mission
from servonav.pns import mission_domain

VARIANTS = {
    "plain (thesis)": "",
    "levels 4": "levels = 4",
    "levels 4 + bootstrap": "levels = 4\nbootstrap = true",
    "levels 4 + bootstrap + final registration": 'levels = 4\nbootstrap = true\nfinal_registration = "cfog"',
}


def demo_file(tmp: Path, servo: str) -> Path:
    """The shipped demo mission with ``servo`` lines added to its ``[servo]`` table."""
    path = install_demo(tmp / "demo")
    text = path.read_text()
    path.write_text(re.sub(r"^\[servo\]\n", lambda m: m.group(0) + servo + "\n", text, count=1, flags=re.M))
    return path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="goals 165 mm apart, coarser δ (bench_missions')")
    ap.add_argument("--variants", default=",".join(VARIANTS), help="comma-separated names of VARIANTS")
    args = ap.parse_args()
    half, delta = (0.0825, 0.004) if args.quick else (HALF, 0.002)
    tifs = sorted(NAIP.glob("*.tif")) if NAIP.is_dir() else []
    pair = tuple(next((t for t in tifs if f"_{y}" in t.stem), None) for y in (2009, 2020))
    naip = pair if None not in pair else None
    rows, t_all = [], time.perf_counter()
    print("| variant | mission | d_min (mm) | memory | planning s | reached | final error (mm) | "
          "iterations | navigation s |\n|---|---|---|---|---|---|---|---|---|")
    for variant in args.variants.split(","):
        servo = VARIANTS[variant]
        tmp = Path(tempfile.mkdtemp(prefix="servonav-defaults-"))
        base = load_mission(write(tmp, "domain", half, delta, servo=servo))
        t0 = time.perf_counter()
        dom = {("hybrid", 2): mission_domain(base, "hybrid").d_min,
               ("virtual", 2): mission_domain(base, "virtual").d_min}
        rows.append({"variant": variant, "mission": "domains", "hybrid_d_min_m": dom[("hybrid", 2)],
                     "virtual_d_min_m": dom[("virtual", 2)], "planning_s": time.perf_counter() - t0})
        print(f"| {variant} | domains: hybrid / virtual 2 DoF | {dom[('hybrid', 2)] * 1e3:.1f} / "
              f"{dom[('virtual', 2)] * 1e3:.1f} | | {rows[-1]['planning_s']:.1f} | | | | |", flush=True)
        jobs = [(name, kw) for name, _, kw in missions(dom, naip) if kw.get("robot") is None]
        for name, kw in jobs + [("demo", None)]:
            if kw is None:
                path, scale = demo_file(tmp, servo), 1.0
            else:
                scale = kw.get("scale", 1.0)
                path = write(tmp, name, half, delta, servo=servo, **kw)
            r = {"variant": variant, "mission": name} | run(path, scale)[0]
            rows.append(r)
            k = 1e3 / scale
            err = "—" if r.get("final_error_m") is None else f"{r['final_error_m'] * k:.3f}"
            print(f"| {variant} | {name} | {r['d_min_m'] * k:.1f} | {r['memory']} | {r['planning_s']:.1f} | "
                  f"{'yes' if r['reached'] else 'no'} | {err} | {r.get('iterations', 0)} | "
                  f"{r.get('navigation_s', 0.0):.1f} |", flush=True)
        save_rows(rows, args, time.perf_counter() - t_all)
    print(f"\n{summary(rows)}\ntotal {time.perf_counter() - t_all:.0f} s")


def summary(rows: list[dict]) -> str:
    """Per variant: missions reached, memory images, planning + navigation seconds (and the ratio to the
    first variant's), median iterations, the 2-DoF hybrid and the 6-DoF d_min, the 4 + 6 DoF planning
    seconds."""
    parts, base = [], None
    for variant in dict.fromkeys(r["variant"] for r in rows):
        rs = [r for r in rows if r["variant"] == variant and r["mission"] != "domains"]
        if not rs:
            continue
        dom = next(r for r in rows if r["variant"] == variant and r["mission"] == "domains")
        secs = sum(r["planning_s"] + r.get("navigation_s", 0.0) for r in rs) + dom["planning_s"]
        base = base or secs
        six = [r for r in rs if r["dof"] == 6]
        high = sum(r["planning_s"] for r in rs if r["dof"] > 2)
        its = statistics.median(r.get("iterations", 0) for r in rs)
        parts.append(f"{variant}: {sum(bool(r['reached']) for r in rs)}/{len(rs)} reached, "
                     f"{sum(r['memory'] for r in rs)} images, {secs:.0f} s ({secs / base:.2f}x; 4 + 6 DoF "
                     f"planning {high:.1f} s), median {its:.0f} "
                     f"iterations, d_min 2 DoF {dom['hybrid_d_min_m'] * 1e3:.0f} mm"
                     + (f", 6 DoF {six[0]['d_min_m'] * 1e3:.0f} mm" if six else ""))
    return "; ".join(parts) + f" (160×120 bench missions and the 320×240 demo, {os.cpu_count()} CPUs)"


def save_rows(rows: list[dict], args, seconds: float) -> None:
    save("bench_defaults", rows, summary=summary(rows),
         what="coarse to fine as the default? the thesis-scale missions and the demo with the plain servo "
              "beside levels 4, + bootstrap, + final registration",
         meta={"quick": args.quick, "variants": args.variants, "seconds": seconds})


if __name__ == "__main__":
    main()
