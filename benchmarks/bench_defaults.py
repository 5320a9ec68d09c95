"""Which defaults? The thesis-scale missions, the demo and a user's NAIP mission, planned then navigated,
with each profile (``profile = "thesis"``: the thesis' law and constants; ``"field"``, the default: the
cross-date method and every threshold derived from the view, servonav.profiles), and the thesis profile
with the keys that widen the basin one by one: ``levels = 4`` (a Gaussian pyramid of the feature in the
one loop), ``bootstrap = true`` (one registration when each task starts) and ``final_registration =
"cfog"``.

Missions: bench_missions' (thesis bench geometry, 160 x 120 camera, f = 150 px, all usable CPUs; the
MuJoCo row left out: its EGL context must not exist before the next variant's planners fork; the thesis
variants name the thesis bench's thresholds, the field one none), the shipped demo (``servonav demo``:
320 x 240, f = 300 px, planned on demo.png, navigated in demo_newer.png; the thesis variants with the
keys the demo named before the profiles) and, where ../shared/data/naip exists, a user's mission that
names only map, world, camera, dof and goals: the NAIP 2009 tile as the map, 2016 as the world with
sensor noise 2, WGS84 goals 1.4 km apart at 500 m, 160 x 120, f = 75 px (6.7 m per ground pixel).
Each variant plans its own missions: the domains d_min (hybrid and virtual, 2 DoF) are measured with
its law, the missions spaced by them. Per mission: d_min, memory size, planning seconds, reached,
final error (and in ground pixels), navigation iterations and seconds; per variant the sums, and the
ratio of its time to the first one's (the same process, one after the other). Then the 4- and 6-DoF
missions planned with each profile in turn, ``--rounds`` times (a machine whose speed drifts over
minutes: the median of each, over the same minutes): the README's 4 + 6 DoF planning times.

    python benchmarks/bench_defaults.py [--quick] [--variants thesis,field]
"""

from __future__ import annotations

import argparse
import os
import re
import statistics
import tempfile
import time
from pathlib import Path

from _results import round_ratios, save
from bench_missions import HALF, NAIP, missions, run, write

from servonav.apps.demo import install_demo
from servonav.mission import MissionError, load_mission
from servonav.pns import mission_domain, plan_mission

# name: (profile, more [servo] lines)
VARIANTS = {
    "thesis": ("thesis", ""),
    "thesis + levels 4": ("thesis", "levels = 4"),
    "thesis + levels 4 + bootstrap": ("thesis", "levels = 4\nbootstrap = true"),
    "thesis + levels 4 + bootstrap + final registration": (
        "thesis", 'levels = 4\nbootstrap = true\nfinal_registration = "cfog"'),
    "field": ("field", ""),
}
# What the demo named before the profiles (the thesis variants keep it)
THESIS_DEMO = ('feature = "zn"\nlaw = "gauss-newton"\neps_d = 0.0005\neps_o = 0.001\neps_t = 1000\n'
               'eps_v = 0.00001', '[planning]\ngraph_dim = 2\ndomain = "virtual"\ndelta = 0.008\n')
USER = "NAIP user mission (2009 map, 2016 world + noise 2, 1.4 km at 500 m)"
USER_YEARS = (2009, 2016)  # the user's NAIP mission: map, world
USER_ALTITUDE, USER_APART, USER_NOISE = 500.0, 1400.0, 2.0  # m, m, grey levels


def demo_file(tmp: Path, profile: str, servo: str) -> Path:
    """The shipped demo mission in ``profile`` with ``servo`` lines added to its ``[servo]`` table (the
    thesis profile with the keys the demo named before the profiles)."""
    path = install_demo(tmp / f"demo-{profile}")
    text = path.read_text()
    if profile == "thesis":
        servo = f"{THESIS_DEMO[0]}\n{servo}"
        text = f'profile = "thesis"\n{text}'.replace("[[goals]]", f"{THESIS_DEMO[1]}\n[[goals]]", 1)
    path.write_text(re.sub(r"^\[servo\]\n", lambda m: m.group(0) + servo + "\n", text, count=1, flags=re.M))
    return path


CROSS = "bench_crossdate's missions (NAIP 2009 model, each later summer, 3 goal pairs 800 m apart at 250 m)"
THRESHOLD_LINES = re.compile(r"^(profile|feature|eps_d|eps_o|eps_t|eps_v|delta) = .*\n", re.M)


def crossdate_rows(tmp: Path, profile: str, tifs: list[Path]) -> list[dict]:
    """bench_crossdate's missions (c) in ``profile``, naming no threshold or method: planned on the 2009
    tile, navigated in every later summer; one row per goal pair and year."""
    from bench_crossdate import segment_mission, segments
    from bench_outdated import naip_mission

    from servonav.pns import navigate_mission, plan_mission

    years = {t.stem.split("_")[-1][:4]: t for t in tifs}
    model = years.pop("2009", None)
    if model is None or not years:
        return []
    rows = []
    for seg, (a, b) in enumerate(segments(3, 400.0)):
        plan = memory = None
        for year, world in sorted(years.items()):
            path = segment_mission(naip_mission(tmp, model, world, 400.0), a, b, {})
            path.write_text(f'profile = "{profile}"\n' + THRESHOLD_LINES.sub("", path.read_text()))
            row = {"variant": profile, "mission": CROSS, "segment": seg, "year": year, "dof": 2}
            try:
                m = load_mission(path)
                if plan is None:
                    t0 = time.perf_counter()
                    plan, memory = plan_mission(m)
                    row["planning_s"] = time.perf_counter() - t0
                if memory is None:
                    rows.append(row | {"reached": False, "memory": 0, "reason": plan.reason})
                    continue
                res, nav = navigate_mission(m, memory)
            except MissionError as exc:  # the thesis' constants at 250 m: refused before any work
                rows.append(row | {"reached": False, "memory": 0, "reason": exc.reason})
                continue
            rows.append(row | {"reached": bool(res.reached_goal), "memory": len(memory),
                               "final_error_m": res.final_position_error, "iterations": res.iterations,
                               "navigation_s": res.seconds, "reason": res.reason,
                               "ground_px_m": m.view.ground_px, "goal_tolerance_m": nav["goal_tolerance_m"],
                               "d_min_m": plan.d_min, "lost": res.outcome.value == "lost"})
            print(f"| {profile} | crossdate goals {seg}, {year} | {plan.d_min:.1f} m | {len(memory)} | "
                  f"{row.get('planning_s', 0.0):.1f} | {'yes' if res.reached_goal else 'no'} | "
                  f"{res.final_position_error:.2f} m | {res.iterations} | {res.seconds:.1f} |", flush=True)
    return rows


def user_mission(tmp: Path, profile: str, tifs: list[Path]) -> Path | None:
    """The user's NAIP mission (module doc) in ``profile``; None without the data."""
    import pyproj
    import rasterio

    model, world = (next((t for t in tifs if f"_{y}" in t.stem), None) for y in USER_YEARS)
    if model is None or world is None:
        return None
    with rasterio.open(model) as ds:
        b, crs = ds.bounds, ds.crs
    to_wgs = pyproj.Transformer.from_crs(crs, "EPSG:4326", always_xy=True)
    e, n = 0.5 * (b.left + b.right), 0.5 * (b.bottom + b.top)
    goals = [to_wgs.transform(e + dx, n) for dx in (-USER_APART / 2, USER_APART / 2)]
    text = (f'profile = "{profile}"\n[scene]\ntexture = "{model}"\n[world]\ntexture = "{world}"\n'
            f"noise_std = {USER_NOISE}\nseed = 1\n[camera]\nwidth = 160\nheight = 120\nfx = 75.0\n"
            "[servo]\ndof = 2\n")
    text += "".join(f"[[goals]]\nlat = {lat!r}\nlon = {lon!r}\naltitude_m = {USER_ALTITUDE}\n"
                    for lon, lat in goals)
    p = tmp / f"naip_user_{profile}.toml"
    p.write_text(text)
    return p


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="goals 165 mm apart, coarser δ (bench_missions')")
    ap.add_argument("--variants", default=",".join(VARIANTS), help="comma-separated names of VARIANTS")
    ap.add_argument("--rounds", type=int, default=5, help="interleaved planning rounds of both profiles")
    args = ap.parse_args()
    half, delta = (0.0825, 0.004) if args.quick else (HALF, 0.002)
    tifs = sorted(NAIP.glob("*.tif")) if NAIP.is_dir() else []
    pair = tuple(next((t for t in tifs if f"_{y}" in t.stem), None) for y in (2009, 2020))
    naip = pair if None not in pair else None
    rows, t_all = [], time.perf_counter()
    print("| variant | mission | d_min | memory | planning s | reached | final error (ground px) | "
          "iterations | navigation s |\n|---|---|---|---|---|---|---|---|---|")
    for variant in args.variants.split(","):
        profile, servo = VARIANTS[variant]
        tmp = Path(tempfile.mkdtemp(prefix="servonav-defaults-"))
        base = load_mission(write(tmp, "domain", half, delta, servo=servo, profile=profile))
        t0 = time.perf_counter()
        dom = {("hybrid", 2): mission_domain(base, "hybrid").d_min,
               ("virtual", 2): mission_domain(base, "virtual").d_min}
        rows.append({"variant": variant, "mission": "domains", "hybrid_d_min_m": dom[("hybrid", 2)],
                     "virtual_d_min_m": dom[("virtual", 2)], "planning_s": time.perf_counter() - t0})
        print(f"| {variant} | domains: hybrid / virtual 2 DoF | {dom[('hybrid', 2)] * 1e3:.1f} / "
              f"{dom[('virtual', 2)] * 1e3:.1f} | | {rows[-1]['planning_s']:.1f} | | | | |", flush=True)
        jobs = [(name, kw) for name, _, kw in missions(dom, naip) if kw.get("robot") is None]
        jobs += [("demo", None)]
        if not servo and tifs:
            jobs += [(USER, "user")]
        for name, kw in jobs:
            if kw is None:
                path, scale = demo_file(tmp, profile, servo), 1.0
            elif kw == "user":
                path, scale = user_mission(tmp, profile, tifs), 1.0
                if path is None:
                    continue
            else:
                scale = kw.get("scale", 1.0)
                path = write(tmp, name, half, delta, servo=servo, profile=profile, **kw)
            m = load_mission(path)
            g = m.view.ground_px
            r = {"variant": variant, "mission": name, "profile": profile, "ground_px_m": g,
                 "goal_tolerance_m": m.settings.goal_tolerance, "dof": len(m.settings.dof)}
            t1 = time.perf_counter()
            try:
                r |= run(path, scale)[0]
            except MissionError as exc:  # the thesis' constants at 500 m: refused before any work
                r |= {"reached": False, "reason": exc.reason, "memory": 0, "d_min_m": 0.0,
                      "planning_s": time.perf_counter() - t1}
            rows.append(r)
            k = 1e3 / scale
            unit = "m" if g * scale > 0.1 else "mm"
            k = 1.0 if unit == "m" else k
            err = "—" if r.get("final_error_m") is None else (
                f"{r['final_error_m'] * k:.3f} {unit} ({r['final_error_m'] / g:.2f} px)")
            print(f"| {variant} | {name} | {r['d_min_m'] * k:.1f} {unit} | {r['memory']} | "
                  f"{r['planning_s']:.1f} | {'yes' if r['reached'] else 'no'} | {err} | "
                  f"{r.get('iterations', 0)} | {r.get('navigation_s', 0.0):.1f} |", flush=True)
        if variant == "field":  # each early-exit rule's effect (planning only): the missions without it
            for name, rules in ABLATIONS.items():
                rows += ablation_rows(tmp, half, delta, dom, naip, name, rules)
        save_rows(rows, args, time.perf_counter() - t_all)
    if {"thesis", "field"} <= set(args.variants.split(",")):
        rows += interleaved_rows(half, delta, args.rounds)
        save_rows(rows, args, time.perf_counter() - t_all)
    for profile in ("thesis", "field"):
        if tifs and not args.quick:
            rows += crossdate_rows(Path(tempfile.mkdtemp(prefix="servonav-defaults-")), profile, tifs)
            save_rows(rows, args, time.perf_counter() - t_all)
    print(f"\n{summary(rows)}\ntotal {time.perf_counter() - t_all:.0f} s")


# the field profile's planning without one of its early exit's rules on a pyramid (PYRAMID_RULES)
ABLATIONS = {
    "field, without the settled rule": ("progress",),
    "field, without the progress rule": ("settled",),
}
INTERLEAVED = "planning, interleaved"


def interleaved_rows(half: float, delta: float, rounds: int) -> list[dict]:
    """The 4- and 6-DoF missions planned (not navigated) with each profile in turn, ``rounds`` times
    (thesis 4, field 4, thesis 6, field 6, again): on a machine whose speed drifts over minutes, the
    median of each and the ratio of the two profiles' sums are measured over the same minutes."""
    tmp = Path(tempfile.mkdtemp(prefix="servonav-defaults-"))
    none = {("hybrid", 2): 0.0, ("virtual", 2): 0.0}  # the 4- and 6-DoF missions estimate their own
    jobs = [(name, kw) for name, _, kw in missions(none, None)
            if kw.get("dof", 2) > 2 and not kw.get("robot")]
    paths = {(profile, name, kw["dof"]): write(tmp, f"{profile} {name}", half, delta, profile=profile, **kw)
             for name, kw in jobs for profile in ("thesis", "field")}
    runs: dict[tuple, list[float]] = {k: [] for k in paths}
    for _ in range(rounds):
        for key, path in paths.items():
            t0 = time.perf_counter()
            plan_mission(load_mission(path))
            runs[key].append(time.perf_counter() - t0)
    out = [{"variant": INTERLEAVED, "profile": profile, "mission": name, "dof": dof, "runs_s": times,
            "planning_s": statistics.median(times)} for (profile, name, dof), times in runs.items()]
    for r in out:
        print(f"| {INTERLEAVED} | {r['profile']}, {r['mission']} | | | {r['planning_s']:.1f} (median of "
              f"{rounds}) | | | | |", flush=True)
    return out


def ablation_rows(tmp: Path, half: float, delta: float, dom: dict, naip, variant: str,
                  rules: tuple[str, ...]) -> list[dict]:
    """The field profile's 4- and 6-DoF missions planned with only the early exit's ``rules`` on a
    pyramid (``plan_mission(rules=...)``, :data:`servonav.planning.stage.PYRAMID_RULES`: the settled
    rule, SETTLE_IMAGES, and the progress rule, PROGRESS_IMAGES): the left-out rule's effect on their
    plans and planning time, in the same process."""
    out = []
    for name, _, kw in missions(dom, naip):
        if kw.get("dof", 2) == 2 or kw.get("robot") is not None:
            continue
        m = load_mission(write(tmp, name, half, delta, profile="field", **kw))
        t0 = time.perf_counter()
        plan, memory = plan_mission(m, rules=rules)
        out.append({"variant": variant, "mission": name, "dof": kw["dof"], "d_min_m": plan.d_min,
                    "memory": 0 if memory is None else len(memory), "planning_s": time.perf_counter() - t0})
        print(f"| {variant} | {name} | {plan.d_min * 1e3:.1f} mm | {out[-1]['memory']} | "
              f"{out[-1]['planning_s']:.1f} | (not navigated) | | | |", flush=True)
    return out


def summary(rows: list[dict]) -> str:
    """Per variant: missions reached, memory images, planning + navigation seconds (and the ratio to the
    first variant's), median iterations, the 2-DoF hybrid and the 6-DoF d_min, the 4 + 6 DoF planning
    seconds."""
    parts, base = [], None
    for variant in dict.fromkeys(r["variant"] for r in rows):
        rs = [r for r in rows if r["variant"] == variant and r["mission"] not in ("domains", USER, CROSS)]
        if not rs:
            continue
        if variant == INTERLEAVED:
            tot = {p: sum(r["planning_s"] for r in rs if r["profile"] == p) for p in ("thesis", "field")}
            per = round_ratios(rs, "field")
            parts.append(f"4 + 6 DoF planning interleaved (median of {len(rs[0]['runs_s'])} rounds): field "
                         f"{tot['field']:.1f} s, thesis {tot['thesis']:.1f} s "
                         f"({tot['field'] / max(tot['thesis'], 1e-9):.2f}x; {min(per):.2f}x to "
                         f"{max(per):.2f}x round by round)")
            continue
        if variant in ABLATIONS:
            parts.append(f"{variant}: 4 + 6 DoF planning {sum(r['planning_s'] for r in rs):.1f} s, d_min "
                         + ", ".join(f"{r['d_min_m'] * 1e3:.1f} mm" for r in rs)
                         + f", {sum(r['memory'] for r in rs)} images")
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
    for profile in ("thesis", "field"):
        cs = [r for r in rows if r["mission"] == CROSS and r["variant"] == profile]
        if cs:
            ok = [r for r in cs if r["reached"]]
            why = "" if ok else f" ({cs[0]['reason'][:90]})"
            errs = sorted(r["final_error_m"] for r in ok)
            lost = sum(r.get("lost", False) for r in cs)
            parts.append(f"{CROSS}, {profile}: {len(ok)}/{len(cs)} reached within 2 ground px"
                         + (f" (median {errs[len(errs) // 2]:.2f} m), {lost} lost" if ok else why))
    for r in rows:
        if r["mission"] in (USER, "demo"):
            err = r.get("final_error_m")
            g = r["ground_px_m"]
            how = "no memory" if err is None else (f"{err:.3g} m ({err / g:.2f} ground px)" if g > 0.1 else
                                                    f"{err * 1e3:.3g} mm ({err / g:.2f} ground px)")
            parts.append(f"{'NAIP user mission' if r['mission'] == USER else 'demo'}, {r['variant']}: "
                         f"{'reached' if r['reached'] else 'not reached'}, {how}, {r['memory']} images, "
                         f"planning {r['planning_s']:.1f} s, navigation {r.get('navigation_s', 0.0):.1f} s"
                         + ("" if r["reached"] else f" ({r.get('reason', '')[:90]})"))
    return "; ".join(parts) + (f" (160×120 bench missions, the 320×240 demo, the NAIP mission at 160×120, "
                               f"2 DoF unless stated, {os.cpu_count()} CPUs)")


def save_rows(rows: list[dict], args, seconds: float) -> None:
    save("bench_defaults", rows, summary=summary(rows),
         what="which defaults? the thesis-scale missions, the demo and a NAIP mission that names only map, "
              "camera, dof and goals, with the thesis profile (and levels 4, + bootstrap, + final "
              "registration) and the field profile",
         meta={"quick": args.quick, "variants": args.variants, "seconds": seconds})


if __name__ == "__main__":
    main()
