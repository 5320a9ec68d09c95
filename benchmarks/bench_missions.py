"""The missions of thesis ch. 6-7 at the thesis scale (goals 495 mm apart), planned then navigated.

Scene: the shipped demo print (1.0 x 0.75 m, servonav/data/demo.png), 160 x 120 camera, f = 150 px,
0.25 m above it (a 267 x 200 mm view; the thesis used 640 x 512 and a 13 mm lens). The "real" scene
is the simulated world: the same print under a mild illumination change and sensor noise (gain 1.1,
offset -8, noise 1). The kinematic arm reaches 67 cm from its base (the thesis arm); it has no wrist
limit (none is known for the thesis arm).

Missions: nominal (hybrid d_min, 2 DoF), nominal ex situ (virtual d_min), approximated 4 and 6 DoF
(``[planning] domain = "estimated"``: the virtual d_min of that DoF × r, r = hybrid / virtual 2-DoF
d_min, Eq. 7.1), the 6-DoF mission again on MuJoCo's UR5e with its real joint ranges (the thesis'
failed on a joint limit; skipped without MuJoCo), textureless zone (a uniform patch over the straight
line, in model and world), outdated mesh: our synthetic newer survey (demo_newer.png, a mild change)
and, where ../shared/data/naip exists, the real analogue of the thesis' ten-year-old mesh: NAIP 2009
as the model, NAIP 2020 as the world, at the thesis' relative scale (every length × 3000: 750 m
altitude, a 800 x 600 m view at one 5 m texel per pixel, goals 1485 m apart, δ = 6 m, ε_d = 1.5 m).

Each mission is planned at 160 x 120 with all cores, then again at the thesis' 640 x 512 (f = 600 px,
the same horizontal field of view) with one worker and the same d_min, and navigated at both (the
thesis: 640 x 512, tasks one at a time). Each row: ours beside the thesis' (|N|, graph time, memory
size, planning time, reached, distance travelled).

    python benchmarks/bench_missions.py [--quick] [--no-hires] [--hires-plan-only] [--hires-skip ...]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from importlib.resources import files
from pathlib import Path

from _results import save

from servonav.mission import load_mission
from servonav.pns import mission_domain, navigate_mission, plan_mission
from servonav.worlds.mujoco_common import unavailable_reason

DATA = files("servonav") / "data"
NAIP = Path(__file__).resolve().parents[2] / "shared" / "data" / "naip"
HALF = 0.2475  # goals 495 mm apart
NAIP_SCALE = 3000.0  # NAIP rows: every thesis length x 3000 (0.25 m -> 750 m: one 5 m texel per pixel)

# thesis ch. 7: |N|, graph seconds, memory size, planning seconds, reached, travelled (mm)
THESIS = {
    "nominal": (1369, 10.1, 37, 145.1, "yes", 495),
    "nominal ex situ": (841, None, 35, 2286.5, "yes", 495),
    "approximated 4 DoF": (None, None, 42, 169.3, "yes", 495),
    "approximated 6 DoF": (None, None, 42, 177.5, "no (joint limit)", None),
    "textureless zone": (None, None, 35, 2245.8, "yes", 495),
    "outdated mesh": (None, None, 34, 1831.7, "no", 225),
}

TEMPLATE = """
profile = "{profile}"
[scene]
texture = "{scene_tex}"
{size}
textureless = {textureless}
[world]
texture = "{world_tex}"
{size}
gain = {gain}
offset = {offset}
noise_std = 1.0
textureless = {textureless}
seed = 1
{robot}
[camera]
width = {width}
height = {height}
fx = {fx}
[servo]
dof = {dof}
{thresholds}
{servo}
[planning]
graph_dim = 2
domain = {domain}
{delta}
workers = {workers}
[[goals]]
pose = [{x0}, 0.0, {z}, 3.141592653589793, 0.0, 0.0]
[[goals]]
pose = [{x1}, 0.0, {z}, 3.141592653589793, 0.0, 0.0]
[start]
pose = [{xs}, {ys}, {z}, 3.141592653589793, 0.0, 0.0]
"""
ARM = "reach_m = {reach}\nbase = [0.0, 0.0, {base}]"  # the thesis arm: 67 cm reach, no wrist limit
SIZES = {"160x120": (160, 120, 150.0), "640x512": (640, 512, 600.0)}


def write(tmp: Path, name: str, half: float, delta: float, dof=2, domain='"virtual"', world=None,
          scene=None, gain=1.1, offset=-8.0, textureless="[]", robot="kinematic", scale=1.0,
          size="160x120", workers=0, servo="", profile="thesis") -> Path:
    """A mission file: the thesis bench (``scale`` 1) or the same geometry with every length × scale;
    ``domain`` a quoted TOML string or a d_min in thesis-bench metres (scaled too); ``servo``: more
    ``[servo]`` lines (TOML). ``profile`` "thesis" names the thesis bench's ZN and thresholds (ε_d
    0.5 mm, ε_v 0.2 mm/s, δ, scaled); "field" names none: the profile derives them from the view."""
    w, h, fx = SIZES[size]
    arm = (ARM.format(reach=0.67 * scale, base=-0.2 * scale) if robot == "kinematic"
           else f'robot = "{robot}"')
    tex_size = "size_m = [1.0, 0.75]" if scene is None else ""
    p = tmp / (name.replace(" ", "_").replace(",", "") + f"_{size}.toml")
    p.write_text(TEMPLATE.format(
        scene_tex=scene or DATA / "demo.png", world_tex=world or scene or DATA / "demo.png",
        size=tex_size, gain=gain, offset=offset, textureless=textureless, robot=arm, width=w, height=h,
        fx=fx, dof=dof, profile=profile, thresholds=(
            f'feature = "zn"\neps_d = {0.0005 * scale}\neps_o = 0.001\neps_t = 400\neps_v = {0.0002 * scale}'
            if profile == "thesis" else ""), delta=f"delta = {delta * scale}" if profile == "thesis" else "",
        domain=domain if isinstance(domain, str) else f"{domain * scale:.9g}",
        workers=workers, servo=servo, x0=-half * scale, x1=half * scale, xs=(-half + 0.003) * scale,
        ys=0.002 * scale, z=0.25 * scale))
    return p


def fmt(v, f="{:.1f}"):
    return "—" if v is None else (f.format(v) if isinstance(v, float) else str(v))


def run(path: Path, scale: float, navigate: bool = True, planned=None) -> tuple[dict, tuple]:
    """Plan (or take ``planned``, the ``(plan, memory)`` of the same model) and (``navigate``)
    navigate one mission file; the row of its results (lengths in m) and ``(plan, memory)``."""
    m = load_mission(path)
    plan, memory = planned or plan_mission(m)
    pj = plan.to_json()
    row = {"d_min_m": pj["d_min_m"], "nodes": pj["nodes_initial"], "graph_s": pj["time_split_s"]["graph"],
           "memory": pj["memory_size"], "planning_s": pj["seconds"], "workers": plan.workers,
           "image": f"{m.camera.width}x{m.camera.height}", "dof": len(m.settings.dof),
           "robot": m.world.robot, "scale": scale, "planned": memory is not None}
    est = (pj["pairs"][0].get("domain") or {}).get("estimate")
    if est:
        row["estimate"] = est
    if planned is not None:
        row["planning_s"] = 0.0  # the memory of the kinematic row, navigated by another robot
    if memory is None:
        return row | {"reached": None, "reason": plan.reason}, (plan, memory)
    if not navigate:
        return row | {"reached": None, "reason": "not navigated"}, (plan, memory)
    res, nav = navigate_mission(m, memory)
    return row | {"reached": bool(res.reached_goal), "completed": bool(res.completed),
                  "travelled_m": res.distance_travelled, "goal_distance_m": nav["goal_distance_m"],
                  "final_error_m": res.final_position_error, "reason": res.reason,
                  "iterations": res.iterations, "navigation_s": res.seconds}, (plan, memory)


def missions(dom: dict, naip: tuple[Path, Path] | None) -> list[tuple[str, str, dict]]:
    """(name, thesis row, write() keywords) of every mission (module doc)."""
    zone = f"[[{-0.06}, {-0.04}, {0.06}, {0.04}]]"
    out = [
        ("nominal", "nominal", dict(domain=dom[("hybrid", 2)])),
        ("nominal ex situ", "nominal ex situ", dict(domain=dom[("virtual", 2)])),
        ("approximated 4 DoF", "approximated 4 DoF", dict(dof=4, domain='"estimated"')),
        ("approximated 6 DoF", "approximated 6 DoF", dict(dof=6, domain='"estimated"')),
    ]
    out += [
        ("textureless zone", "textureless zone", dict(domain=dom[("virtual", 2)], textureless=zone)),
        ("outdated mesh, synthetic newer survey", "outdated mesh",
         dict(domain=dom[("virtual", 2)], world=DATA / "demo_newer.png", gain=1.0, offset=0.0)),
    ]
    if naip is not None:
        out.append(("outdated mesh, NAIP 2009 → 2020", "outdated mesh",
                    dict(domain='"virtual"', scene=naip[0], world=naip[1], gain=1.0, offset=0.0,
                         scale=NAIP_SCALE)))
    if not unavailable_reason():  # last: MuJoCo's EGL context must not exist before the planners fork
        out.append(("approximated 6 DoF, MuJoCo UR5e", "approximated 6 DoF",
                    dict(dof=6, domain='"estimated"', robot="mujoco-arm", memory_of="approximated 6 DoF")))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="goals 165 mm apart, coarser δ")
    ap.add_argument("--no-hires", action="store_true", help="skip the 640x512, one-worker column")
    ap.add_argument("--hires-plan-only", action="store_true", help="640x512: plan, do not navigate")
    ap.add_argument("--hires-skip", default="6 DoF,NAIP",
                    help="missions whose name contains one of these (comma-separated) skip the 640x512 "
                         "column ('' = none): 6 DoF plans for many minutes there on 2 cores; NAIP's 5 m "
                         "texels would be magnified 4x")
    args = ap.parse_args()
    half, delta = (0.0825, 0.004) if args.quick else (HALF, 0.002)
    tmp = Path(tempfile.mkdtemp(prefix="servonav-missions-"))
    t0 = time.perf_counter()
    base = load_mission(write(tmp, "domain", half, delta))
    dom = {("hybrid", 2): mission_domain(base, "hybrid").d_min,
           ("virtual", 2): mission_domain(base, "virtual").d_min}
    print(f"convergence domains d_min (mm, 160x120, {os.cpu_count()} workers): hybrid 2 DoF "
          f"{dom[('hybrid', 2)] * 1e3:.0f} (thesis 14), virtual 2 DoF {dom[('virtual', 2)] * 1e3:.0f} "
          f"(18); {time.perf_counter() - t0:.1f} s", flush=True)
    tifs = sorted(NAIP.glob("*.tif")) if NAIP.is_dir() else []
    pair = tuple(next((t for t in tifs if f"_{y}" in t.stem), None) for y in (2009, 2020))
    naip = pair if None not in pair else None
    rows = []
    print("\n| mission | image, workers | d_min (mm) | |N| ours / thesis | graph s ours / thesis | "
          "memory ours / thesis | planning s ours / thesis | reached ours / thesis | travelled ours / "
          "thesis (mm) | why it ended |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    sizes = [("160x120", 0)] + ([] if args.no_hires else [("640x512", 1)])
    plans: dict[tuple[str, str], tuple] = {}
    for name, thesis, kw in missions(dom, naip):
        kw = dict(kw)
        scale = kw.get("scale", 1.0)
        k = 1e3 / scale  # lengths in thesis-bench millimetres
        source = kw.pop("memory_of", None)
        skip = [w for w in args.hires_skip.split(",") if w and w in name]
        for size, workers in (sizes[:1] if skip else sizes):
            navigate = size == "160x120" or not (args.hires_plan_only or kw.get("robot") == "mujoco-arm")
            path = write(tmp, name, half, delta, size=size, workers=workers, **kw)
            r, plans[(name, size)] = run(path, scale, navigate, plans.get((source, size)))
            kw["domain"] = r["d_min_m"] / scale  # the 640x512 column plans with the same d_min
            th = THESIS[thesis]
            r |= {"mission": name, "thesis": dict(zip(("nodes", "graph_s", "memory", "planning_s",
                                                       "reached", "travelled_mm"), th, strict=True)),
                  "thesis_image": "640x512", "thesis_workers": 1}
            rows.append(r)
            print(row_line(r, th, k), flush=True)
            save_rows(rows, args, dom, time.perf_counter() - t0, partial=True)
    total = time.perf_counter() - t0
    print(f"\ntotal {total:.1f} s (missions in {tmp})")
    save_rows(rows, args, dom, total, partial=False)


def save_rows(rows: list[dict], args, dom: dict, seconds: float, partial: bool) -> None:
    """Save the rows so far (after every row: a run cut short keeps what it measured)."""
    text = summary(rows) + ("; run cut short: later rows missing" if partial else "")
    save("bench_missions", rows, summary=text,
         what="the ch. 7 missions at the thesis scale, planned then navigated (kinematic 67 cm arm, MuJoCo "
              "UR5e for 6 DoF, NAIP 2009 → 2020 for the outdated mesh), at 160×120 and 640×512",
         meta={"quick": args.quick, "domains_m": {f"{c} {d} DoF": v for (c, d), v in dom.items()},
               "naip_scale": NAIP_SCALE, "seconds": seconds, "hires_skip": args.hires_skip,
               "hires_plan_only": args.hires_plan_only, "complete": not partial})


def row_line(r: dict, th: tuple, k: float) -> str:
    """The printed table row of a result ``r`` (lengths × ``k``: thesis-bench millimetres)."""
    reached = {True: "yes", False: "no", None: "—"}[r["reached"]]
    why = r["reason"]
    if r.get("final_error_m") is not None:
        why += f"; final error {r['final_error_m'] * k:.2f} mm" + (" (bench-equivalent)" if k != 1e3 else "")
    travelled = None if r.get("travelled_m") is None else r["travelled_m"] * k
    return (f"| {r['mission']} | {r['image']}, {r['workers']} | {r['d_min_m'] * k:.1f} | {r['nodes']} / "
            f"{fmt(th[0])} | {r['graph_s']:.2f} / {fmt(th[1])} | {r['memory']} / {th[2]} | "
            f"{r['planning_s']:.1f} / {th[3]} | {reached} / {th[4]} | {fmt(travelled, '{:.0f}')} / "
            f"{fmt(th[5])} | {why} |")


def summary(rows: list[dict]) -> str:
    """One line: per mission reached or not at 160x120 / 640x512, and the planning times."""
    def cell(r):
        if r["reached"] is None:
            return "planned" if r["planned"] else "not planned"
        return "reached" if r["reached"] else "not reached"

    parts = []
    for name in dict.fromkeys(r["mission"] for r in rows):
        rs = [r for r in rows if r["mission"] == name]
        parts.append(f"{name}: " + " / ".join(cell(r) for r in rs))
    lo = [r for r in rows if r["image"] == "160x120" and r["planning_s"] > 0]  # > 0: planned here
    hi = [r for r in rows if r["image"] == "640x512" and r["planning_s"] > 0]
    out = "; ".join(parts) + f" (160×120, {lo[0]['workers']} workers"
    if hi:
        out += " / 640×512, 1 worker"
    out += f"); planning {min(r['planning_s'] for r in lo):.0f}–{max(r['planning_s'] for r in lo):.0f} s"
    if hi:
        out += f" / {min(r['planning_s'] for r in hi):.0f}–{max(r['planning_s'] for r in hi):.0f} s"
    return out + " (thesis 640×512, one task at a time: 145–2286 s)"


if __name__ == "__main__":
    main()
