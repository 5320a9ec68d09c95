"""Planning that scales: thesis resolution, mission length, route networks, workers and engines.

(a) The thesis' nominal mission at its own image size: 640 x 512, f = 600 px (56°), 25 cm above a
    1 m print (500 x 500 texels, 2 mm each), goals 495 mm apart, 2 DoF ZN, virtual domain, δ = 2 mm,
    ε_d = 0.5 mm; on a synthetic aerial texture and on a 500 x 500 crop of NAIP 2020 (real imagery,
    where ../shared/data/naip is present). Each plan is one `servonav plan` process (its peak
    resident memory is measured); the memory is then replayed by the navigation stage in the model
    (kinematic robot) and its final error compared with ε_d. Rows with refine = "local" (this
    planner) and refine = "reinit" (the thesis' graph update, max_reinit 4).
(b) Cost growth against mission length: 0.25 ... 4 km at 150 m, 320 x 240, f = 300 px, 2 DoF ZN,
    virtual domain (δ = 1 m, ε_d = 0.1 m), lattice margin 0.25, over a synthetic aerial texture
    (2 m GSD) and NAIP 2020 (5 m GSD); the growth exponent is the log-log slope of edges judged and
    of seconds against memory images. Against the number of routes: a depot and 200 drop points
    (150 to 400 m away, seeded) over NAIP, planned as one route network (one memory per route),
    domains re-used within 1 km; the cumulative cost after 1, 10, 50 and 200 routes.
(c) Speed-up against workers: 10 routes of that network with the local engine (1, 2 workers) and a
    local Ray cluster (2 CPUs); the memories of every engine and worker count are compared byte for
    byte.
(d) Map size (``--maps``): one 400 m mission at 150 m (160 x 120, f = 160 px, field profile, 2 DoF)
    planned over maps of the same place and centre at 0.5 m: 2000² (4 Mpx), a 4000² crop, 10000²
    (100 Mpx), 20000² (400 Mpx; tiled, deflate GeoTIFFs made from servonav.synth in a temporary
    folder) and a VRT mosaic of the 400 Mpx map's four 100 Mpx quarters. Each plan is one process:
    wall time and peak resident memory; the memories are compared byte for byte; a navigation whose
    world is the 400 Mpx map flies the memory. Saved as bench_scale_maps.json.

    python benchmarks/bench_scale.py [--quick] [--no-naip] [--out DIR]
    python benchmarks/bench_scale.py --maps

Thesis (C++, one task at a time, 640 x 512, 2 DoF): nominal mission planned in 145.1 s (1369
nodes, 37 images).
"""

from __future__ import annotations

import argparse
import glob
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _results import save  # noqa: E402

from servonav.camera import Camera  # noqa: E402
from servonav.geometry import nadir  # noqa: E402
from servonav.planning import Planner, PlanParams, ServoNavigability  # noqa: E402
from servonav.planning.stage import EARLY_EXIT_RATIO  # noqa: E402
from servonav.scene import PlanarScene, read_texture  # noqa: E402
from servonav.sensors.plane_camera import CameraSensor  # noqa: E402
from servonav.servo import ServoSettings  # noqa: E402
from servonav.synth import aerial_texture  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
NAIP = ROOT / ".." / "shared" / "data" / "naip"
THESIS_S = 145.1
PI = 3.141592653589793


def naip_tile() -> Path | None:
    files = sorted(glob.glob(str(NAIP / "*2020*.tif")))
    return Path(files[0]) if files else None


def thesis_texture(kind: str) -> np.ndarray:
    """500 x 500 grey texels (a 1 m print at 2 mm per texel)."""
    if kind == "synthetic":
        return aerial_texture(500, 500, seed=3)
    grey, _ = read_texture(naip_tile())
    return np.clip(grey[200:700, 400:900], 0, 255).astype(np.uint8)


THESIS_MISSION = """
profile = "thesis"
[scene]
texture = "{tex}"
size_m = [1.0, 1.0]
[camera]
width = {w}
height = {h}
fx = {f}
[servo]
feature = "zn"
dof = 2
eps_d = 0.0005
[planning]
domain = "virtual"
delta = 0.002
workers = {workers}
refine = "{refine}"
max_reinit = {max_reinit}
early_exit = {early}
domain_search = "{search}"
[[goals]]
pose = [-0.2475, 0.0, 0.25, {pi}, 0.0, 0.0]
[[goals]]
pose = [0.2475, 0.0, 0.25, {pi}, 0.0, 0.0]
"""


def plan_process(mission: Path, out: Path) -> tuple[dict, float, float]:
    """`servonav plan` in a child process: (plan.json, peak resident memory MB, CPU seconds of the
    process and its workers, imports included)."""
    env = dict(os.environ, PYTHONPATH=str(ROOT / "src"))
    proc = subprocess.Popen([sys.executable, "-m", "servonav.cli", "plan", str(mission), "--out", str(out)],
                            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, status, usage = os.wait4(proc.pid, 0)
    err = proc.stderr.read().decode() if proc.stderr else ""
    if os.waitstatus_to_exitcode(status) != 0:
        raise RuntimeError(f"servonav plan failed: {err[-500:]}")
    cpu = usage.ru_utime + usage.ru_stime
    return json.loads((out / "plan.json").read_text()), usage.ru_maxrss / 1024.0, cpu


def replay(mission: Path, memory: Path) -> tuple[float, bool, float]:
    """Navigate the memory in the model: (final error m, reached, seconds)."""
    from servonav.memory import SensoryMemory
    from servonav.mission import load_mission
    from servonav.pns import navigate_mission

    m = load_mission(mission)
    mem = SensoryMemory.load(memory)
    t = time.perf_counter()
    res, _ = navigate_mission(m, mem)
    return float(res.final_position_error), bool(res.reached_goal), time.perf_counter() - t


def part_a(tmp: Path, kinds: list[str], quick: bool) -> list[dict]:
    rows = []
    cpus = len(os.sched_getaffinity(0))
    for kind in kinds:
        tex = tmp / f"thesis_{kind}.png"
        cv2.imwrite(str(tex), thesis_texture(kind))
        runs = [(1, "local", 20, True, "bisect")]
        if not quick:  # all workers; without the early exit; sweep; the thesis' planner alone
            runs += [(cpus, "local", 20, True, "bisect"), (1, "local", 20, False, "bisect"),
                     (1, "local", 20, True, "sweep"), (1, "reinit", 4, False, "sweep")]
        for workers, refine, max_reinit, early, search in runs:
            name = f"{kind}_{workers}_{refine}_{early}_{search}"
            mission = tmp / f"{name}.toml"
            mission.write_text(THESIS_MISSION.format(tex=tex, w=640, h=512, f=600.0, workers=workers,
                                                     refine=refine, max_reinit=max_reinit, pi=PI,
                                                     early=str(early).lower(), search=search))
            pj, rss, cpu = plan_process(mission, tmp / name)
            row = {"part": "a", "scene": kind, "image": "640x512", "dof": 2, "workers": workers,
                   "refine": refine, "early_exit": early, "domain_search": search,
                   "success": pj["success"],
                   "seconds": pj["seconds"], "cpu_s": cpu,
                   "d_min_mm": 1e3 * pj["d_min_m"], "nodes": pj["nodes_initial"],
                   "edges_judged": pj["edges_evaluated"], "edges_rejected": pj["edges_rejected"],
                   "edges_split": pj["edges_split"], "reinitializations": pj["reinitializations"],
                   "searches": pj["searches"], "memory_images": pj["memory_size"],
                   "domain_s": pj["time_split_s"]["domain"], "rss_mb": rss,
                   "replay_error_mm": None, "reached": None}
            if pj["success"] and workers == 1 and refine == "local" and early and search == "bisect" \
                    and not quick:
                err, reached, _ = replay(mission, tmp / name / "memory")
                row["replay_error_mm"], row["reached"] = 1e3 * err, reached
            rows.append(row)
            print_row_a(row)
    return rows


def print_row_a(r: dict) -> None:
    rep = "—" if r["replay_error_mm"] is None else f"{r['replay_error_mm']:.3f} mm"
    print(f"| {r['scene']} | {r['image']} | {r['dof']} | {r['workers']} | {r['refine']}"
          f"{'' if r['early_exit'] else ', no early exit'}, {r['domain_search']} | "
          f"{'yes' if r['success'] else 'no'} | {r['seconds']:.1f} (domain {r['domain_s']:.1f}) | "
          f"{r['cpu_s']:.1f} | "
          f"{r['d_min_mm']:.0f} | {r['nodes']} | {r['edges_judged']} / {r['edges_rejected']} / "
          f"{r['edges_split']} | {r['reinitializations']} | {r['memory_images']} | {r['rss_mb']:.0f} | "
          f"{rep} |",
          flush=True)


def aerial_scene(kind: str) -> PlanarScene:
    if kind == "synthetic":
        return PlanarScene(aerial_texture(2200, 2200, seed=7), (4400.0, 4400.0))
    return PlanarScene.from_file(naip_tile(), gsd_m=5.0)


def aerial_planner(scene: PlanarScene, workers: int = 0, margin: float = 0.25) -> Planner:
    cam = Camera(320, 240, 300.0, 300.0)
    st = ServoSettings.make(dof=2, eps_d=0.1)
    sensor = CameraSensor(scene, cam)
    p = PlanParams(graph_dim=2, domain="virtual", delta=1.0, margin=margin, workers=workers,
                   max_extent_steps=80)
    return Planner(sensor, ServoNavigability(sensor, st, give_up_ratio=EARLY_EXIT_RATIO), p)


def part_b_length(kinds: list[str], lengths: list[float]) -> list[dict]:
    rows = []
    for kind in kinds:
        scene = aerial_scene(kind)
        for L in lengths:
            pl = aerial_planner(scene, workers=1)
            c0 = time.process_time()
            res = pl.plan([nadir(-L / 2, 0.0, 150.0), nadir(L / 2, 0.0, 150.0)])
            cpu = time.process_time() - c0
            j = res.to_json()
            r = {"part": "b-length", "scene": kind, "length_m": L, "image": "320x240", "dof": 2,
                 "workers": res.workers, "success": res.success, "seconds": res.seconds, "cpu_s": cpu,
                 "domain_s": res.time_split["domain"], "d_min_m": res.d_min, "nodes": j["nodes_initial"],
                 "edges_judged": j["edges_evaluated"], "edges_rejected": j["edges_rejected"],
                 "edges_split": j["edges_split"], "reinitializations": j["reinitializations"],
                 "memory_images": j["memory_size"]}
            rows.append(r)
            print(f"| {kind} | {L / 1e3:g} | {'yes' if r['success'] else 'no: ' + res.reason} | "
                  f"{r['d_min_m']:.0f} | {r['nodes']} | {r['edges_judged']} / {r['edges_rejected']} / "
                  f"{r['edges_split']} | {r['reinitializations']} | {r['memory_images']} | "
                  f"{r['seconds']:.1f} (domain {r['domain_s']:.1f}) | {cpu:.1f} |", flush=True)
    return rows


def ex_situ_case() -> dict:
    """The issue's case: 1 km² of NAIP at 0.5 m/px (the tile's 200 x 200 central pixels, resampled),
    150 m, 320 x 240, f = 300 px, goals 400 m apart, virtual domain, lattice margin 0.5, 1 worker."""
    grey, _ = read_texture(naip_tile())
    cy, cx = grey.shape[0] // 2, grey.shape[1] // 2
    crop = cv2.resize(grey[cy - 100:cy + 100, cx - 100:cx + 100], (2000, 2000), interpolation=cv2.INTER_CUBIC)
    scene = PlanarScene(crop.astype(np.float32), (1000.0, 1000.0))
    pl = aerial_planner(scene, workers=1, margin=0.5)
    c0 = time.process_time()
    res = pl.plan([nadir(-200.0, 0.0, 150.0), nadir(200.0, 0.0, 150.0)])
    j = res.to_json()
    r = {"part": "b-exsitu", "scene": "naip 1 km² @ 0.5 m/px", "length_m": 400.0, "image": "320x240",
         "dof": 2, "workers": 1, "success": res.success, "reason": res.reason, "seconds": res.seconds,
         "cpu_s": time.process_time() - c0, "d_min_m": res.d_min, "nodes": j["nodes_initial"],
         "edges_judged": j["edges_evaluated"], "edges_rejected": j["edges_rejected"],
         "edges_split": j["edges_split"], "reinitializations": j["reinitializations"],
         "memory_images": j["memory_size"]}
    print(f"ex situ, NAIP 1 km² at 0.5 m/px, goals 400 m apart (320 x 240, 2 DoF, 1 worker): "
          f"{'navigable' if r['success'] else res.reason}; d_min {r['d_min_m']:.0f} m, {r['nodes']} nodes, "
          f"{r['edges_judged']} edges judged, {r['edges_rejected']} rejected ({r['edges_split']} split), "
          f"{r['reinitializations']} re-inits, {r['memory_images']} images, {r['cpu_s']:.1f} CPU s "
          "(issue: disconnected after 2393 edges, 1281 rejected, 20 re-inits)", flush=True)
    return r


def growth_exponent(rows: list[dict], y: str) -> float | None:
    pts = [(r["memory_images"], r[y]) for r in rows if r["success"] and r["memory_images"] > 1 and r[y] > 0]
    if len(pts) < 3:
        return None
    x, v = np.log([p[0] for p in pts]), np.log([p[1] for p in pts])
    return float(np.polyfit(x, v, 1)[0])


NETWORK = """
profile = "thesis"
[scene]
texture = "{tex}"
gsd_m = 5.0
[camera]
width = 320
height = 240
fx = 300.0
[servo]
feature = "zn"
dof = 2
eps_d = 0.1
[planning]
domain = "virtual"
delta = 1.0
margin = 0.25
max_extent_steps = 80
workers = {workers}
engine = "{engine}"
domain_reuse_m = {reuse}
edge_cache = false
[depot]
goal = 0
{goals}
"""


def network_mission(tmp: Path, n: int, workers: int, engine: str, reuse: float, tag: str,
                    seed: int = 5) -> Path:
    rng = np.random.default_rng(seed)
    ang = rng.uniform(0, 2 * np.pi, 200)[:n]
    rad = rng.uniform(150.0, 400.0, 200)[:n]
    pts = [(0.0, 0.0)] + [(float(r * np.cos(a)), float(r * np.sin(a))) for a, r in zip(ang, rad, strict=True)]
    goals = "\n".join(f"[[goals]]\npose = [{x:.3f}, {y:.3f}, 150.0, {PI}, 0.0, 0.0]" for x, y in pts)
    p = tmp / f"net_{tag}.toml"
    p.write_text(NETWORK.format(tex=naip_tile(), workers=workers, engine=engine, reuse=reuse, goals=goals))
    return p


def plan_network(mission: Path):
    from servonav.mission import load_mission
    from servonav.pns import plan_mission_routes

    m = load_mission(mission)
    t, c = time.perf_counter(), cpu_now()
    plans, _ = plan_mission_routes(m)
    return plans, time.perf_counter() - t, cpu_now() - c


def cpu_now() -> float:
    """CPU seconds of this process and its reaped children (the pool workers)."""
    import resource

    a, b = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return a.ru_utime + a.ru_stime + b.ru_utime + b.ru_stime


def part_b_routes(tmp: Path, counts: list[int]) -> list[dict]:
    n = max(counts)
    plans, total, cpu = plan_network(network_mission(tmp, n, 0, "local", 1000.0, f"routes{n}"))
    route_s = [p.result.seconds for p in plans]
    shared = total - sum(route_s)  # domains (evaluated first) and memory building
    rows = []
    for k in counts:
        sub = plans[:k]
        js = [p.result.to_json() for p in sub]
        r = {"part": "b-routes", "routes": k, "scene": "naip", "image": "320x240", "dof": 2,
             "workers": plans[0].result.workers, "planned": sum(p.memory is not None for p in sub),
             "seconds": sum(route_s[:k]) + shared, "shared_s": shared,
             "cpu_s_all_routes": cpu,
             "edges_judged": sum(j["edges_evaluated"] for j in js),
             "edges_rejected": sum(j["edges_rejected"] for j in js),
             "reinitializations": sum(j["reinitializations"] for j in js),
             "memory_images": sum(j["memory_size"] for j in js),
             "domains": len({id(pp.domain) for p in sub for pp in p.result.pairs})}
        rows.append(r)
        print(f"| {k} | {r['planned']} | {r['domains']} | {r['edges_judged']} / {r['edges_rejected']} | "
              f"{r['reinitializations']} | {r['memory_images']} | {r['seconds']:.1f} |", flush=True)
    print(f"all {n} routes: {total:.1f} s wall, {cpu:.1f} CPU s (this process and its workers)")
    return rows


def memory_signature(plans) -> list[bytes]:
    return [b"".join(np.ascontiguousarray(m).tobytes() for m in p.memory.measurements)
            + np.asarray(p.memory.poses).tobytes() if p.memory is not None else b"" for p in plans]


def part_c(tmp: Path, n: int, ray_ok: bool) -> list[dict]:
    rows, sigs = [], {}
    cpus = len(os.sched_getaffinity(0))
    runs = [("local", 1), ("local", cpus)] + ([("ray", cpus)] if ray_ok else [])
    for engine, w in runs:
        plans, secs, _ = plan_network(network_mission(tmp, n, w, engine, 1000.0, f"c_{engine}_{w}"))
        sigs[(engine, w)] = memory_signature(plans)
        rows.append({"part": "c", "engine": engine, "workers": w, "routes": n, "seconds": secs,
                     "edges_judged": sum(p.result.to_json()["edges_evaluated"] for p in plans)})
    base = rows[0]["seconds"]
    ref = sigs[("local", 1)]
    for r in rows:
        r["speedup"] = base / r["seconds"]
        r["identical"] = sigs[(r["engine"], r["workers"])] == ref
        print(f"| {r['engine']} | {r['workers']} | {r['routes']} | {r['seconds']:.1f} | {r['speedup']:.2f} | "
              f"{'yes' if r['identical'] else 'NO'} |", flush=True)
    if ray_ok:
        import ray

        ray.shutdown()
    return rows


def plot(rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(9, 3.6))
    for kind in sorted({r["scene"] for r in rows if r["part"] == "b-length"}):
        sub = [r for r in rows if r["part"] == "b-length" and r["scene"] == kind and r["success"]]
        x = [r["memory_images"] for r in sub]
        ax[0].loglog(x, [r["edges_judged"] for r in sub], "o-", label=f"{kind}: edges judged")
        ax[0].loglog(x, [r["cpu_s"] for r in sub], "s--", label=f"{kind}: CPU seconds")
    ax[0].set_xlabel("memory images (mission length 0.25-4 km)")
    ax[0].legend(fontsize=7)
    sub = [r for r in rows if r["part"] == "b-routes"]
    if sub:
        ax[1].loglog([r["routes"] for r in sub], [r["seconds"] for r in sub], "o-", label="seconds")
        ax[1].loglog([r["routes"] for r in sub], [r["edges_judged"] for r in sub], "s--",
                     label="edges judged")
        ax[1].set_xlabel("routes (depot network over NAIP)")
        ax[1].legend(fontsize=7)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=80)
    print(f"figure: {path}")


MAP_GSD, MAP_BLOCK = 0.5, 1000  # metres per pixel; synthetic blocks of the virtual place (px)
MAP_MISSION = """
[scene]
texture = "{tex}"
{world}
[camera]
width = 160
height = 120
fx = 160.0
[servo]
dof = 2
[[goals]]
x = -200.0
y = 0.0
altitude_m = 150.0
[[goals]]
x = 200.0
y = 0.0
altitude_m = 150.0
{start}
"""


def map_strip(r0: int, c0: int, rows: int, cols: int, bases: list[np.ndarray]) -> np.ndarray:
    """Pixels ``rows x cols`` of the virtual place from ``(r0, c0)`` (pixels from its centre): blocks of
    MAP_BLOCK px, each a flip of one of the four synthetic ``bases``, the four around the centre
    distinct."""
    out = np.empty((rows, cols), np.uint8)
    for bi in range(r0 // MAP_BLOCK, -(-(r0 + rows) // MAP_BLOCK)):
        for bj in range(c0 // MAP_BLOCK, -(-(c0 + cols) // MAP_BLOCK)):
            b = bases[(bi % 2) * 2 + bj % 2]
            b = b[::-1] if (bi // 2) % 2 else b
            b = b[:, ::-1] if (bj // 2) % 2 else b
            y0, x0 = max(bi * MAP_BLOCK, r0), max(bj * MAP_BLOCK, c0)
            y1, x1 = min((bi + 1) * MAP_BLOCK, r0 + rows), min((bj + 1) * MAP_BLOCK, c0 + cols)
            out[y0 - r0:y1 - r0, x0 - c0:x1 - c0] = b[y0 - bi * MAP_BLOCK:y1 - bi * MAP_BLOCK,
                                                     x0 - bj * MAP_BLOCK:x1 - bj * MAP_BLOCK]
    return out


def write_map(path: Path, r0: int, c0: int, rows: int, cols: int, bases: list[np.ndarray]) -> Path:
    """The place's pixels ``[r0, r0 + rows) x [c0, c0 + cols)`` (from its centre) as a tiled, deflate
    GeoTIFF in UTM 14N, written strip by strip (memory of one strip)."""
    import rasterio
    from rasterio.transform import from_origin
    from rasterio.windows import Window

    t = from_origin(600000.0 + c0 * MAP_GSD, 3350000.0 - r0 * MAP_GSD, MAP_GSD, MAP_GSD)
    with rasterio.open(path, "w", driver="GTiff", width=cols, height=rows, count=1, dtype="uint8",
                       crs="EPSG:32614", transform=t, tiled=True, blockxsize=512, blockysize=512,
                       compress="deflate", BIGTIFF="IF_SAFER") as ds:
        for y in range(0, rows, 2048):
            h = min(2048, rows - y)
            ds.write(map_strip(r0 + y, c0, h, cols, bases), 1, window=Window(0, y, cols, h))
    return path


def run_process(args: list[str]) -> tuple[float, float]:
    """``servonav ARGS`` in a child process: (wall seconds, peak resident memory MB)."""
    env = dict(os.environ, PYTHONPATH=str(ROOT / "src"))
    t = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-m", "servonav.cli", *args], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t
    if os.waitstatus_to_exitcode(status) != 0:
        err = proc.stderr.read().decode() if proc.stderr else ""
        raise RuntimeError(f"servonav {args[0]} failed: {err[-500:]}")
    return wall, usage.ru_maxrss / 1024.0


def memory_files(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def part_d(tmp: Path, quick: bool) -> list[dict]:
    """Map size as an axis (module doc, (d))."""
    from servonav.geo import write_vrt

    t = time.perf_counter()
    bases = [aerial_texture(MAP_BLOCK, MAP_BLOCK, seed=40 + k) for k in range(4)]
    big = 8000 if quick else 20000
    half = big // 2
    maps = {"2000² (4 Mpx)": write_map(tmp / "m4.tif", -1000, -1000, 2000, 2000, bases),
            "4000² crop (16 Mpx)": write_map(tmp / "crop.tif", -2000, -2000, 4000, 4000, bases)}
    if not quick:
        maps["10000² (100 Mpx)"] = write_map(tmp / "m100.tif", -5000, -5000, 10000, 10000, bases)
    maps[f"{big}² ({big * big / 1e6:.0f} Mpx)"] = write_map(tmp / "big.tif", -half, -half, big, big, bases)
    quarters = [write_map(tmp / f"q{i}{j}.tif", -half + i * half, -half + j * half, half, half, bases)
                for i in (0, 1) for j in (0, 1)]
    maps[f"VRT of 4 x {half}² tiles"] = write_vrt(tmp / "mosaic.vrt", quarters)
    print(f"maps written in {time.perf_counter() - t:.0f} s")
    rows, memories = [], {}
    for label, tex in maps.items():
        mission = tmp / f"{tex.stem}.toml"
        mission.write_text(MAP_MISSION.format(tex=tex.name, world="", start=""))
        out = tmp / f"out-{tex.stem}"
        wall, rss = run_process(["plan", str(mission), "--out", str(out)])
        plan = json.loads((out / "plan.json").read_text())
        memories[label] = memory_files(out / "memory")
        rows.append({"part": "d", "map": label, "map_mpx": round(_pixels(tex) / 1e6, 1),
                     "file_mb": round(_file_mb(tex), 1), "planning_s": round(wall, 2), "rss_mb": round(rss),
                     "memory_size": plan["memory_size"], "navigable": plan.get("navigable", True),
                     "memory_sha256": _sha(memories[label])})
        print(f"| {label} | {rows[-1]['file_mb']} | {wall:.1f} | {rss:.0f} | {plan['memory_size']} |")
    crop = next(k for k in memories if "crop" in k)
    for r in rows:
        r["memory_identical_to_crop"] = memories[r["map"]] == memories[crop]
    big_label = [k for k in maps if k.startswith(f"{big}²")][0]
    nav = tmp / "nav.toml"
    nav.write_text(MAP_MISSION.format(tex="big.tif", world='[world]\ntexture = "big.tif"',
                                      start="[start]\nx = -196.0\ny = 3.0\naltitude_m = 150.0"))
    wall, rss = run_process(["navigate", str(nav), "--memory", str(tmp / "out-big" / "memory"),
                             "--out", str(tmp / "nav")])
    res = json.loads((tmp / "nav" / "navigation.json").read_text())
    rows.append({"part": "d-navigation", "map": big_label, "navigation_s": round(wall, 2),
                 "rss_mb": round(rss), "reached_goal": res["reached_goal"],
                 "final_position_error_m": res["final_position_error_m"]})
    print(f"navigation, world = {big_label}: reached {res['reached_goal']}, "
          f"{res['final_position_error_m']:.2f} m, {wall:.1f} s, {rss:.0f} MB")
    return rows


def _pixels(path: Path) -> int:
    import rasterio

    with rasterio.open(path) as ds:
        return ds.width * ds.height


def _file_mb(path: Path) -> float:
    files = [path] + (sorted(path.parent.glob("q*.tif")) if path.suffix == ".vrt" else [])
    return sum(f.stat().st_size for f in files) / 2**20


def _sha(files: dict[str, bytes]) -> str:
    import hashlib

    h = hashlib.sha256()
    for name, data in files.items():
        h.update(name.encode() + hashlib.sha256(data).digest())
    return h.hexdigest()[:16]


def main_maps(quick: bool) -> None:
    """Part (d) alone: the table, then bench_scale_maps.json (not with --quick)."""
    print("\n(d) map size: a 400 m mission at 150 m (160 x 120, f = 160 px, field profile, 2 DoF), "
          "0.5 m maps of one place and centre")
    print("| map | file MB | planning s | max RSS MB | memory images |")
    print("|---|---|---|---|---|")
    with tempfile.TemporaryDirectory(prefix="servonav-maps-") as tmp:
        rows = part_d(Path(tmp), quick)
    plans = [r for r in rows if r["part"] == "d"]
    crop = next(r for r in plans if "crop" in r["map"])
    big = max(plans, key=lambda r: (r["map_mpx"], "VRT" not in r["map"]))
    nav = rows[-1]
    identical = all(r["memory_identical_to_crop"] for r in plans if r["map_mpx"] >= crop["map_mpx"])
    print(f"memories of the crop, the {big['map']} map and the mosaic byte-identical: {identical}")
    summary = (f"{big['map']}: planning {big['planning_s']:.1f} s, {big['rss_mb']:.0f} MB max RSS "
               f"({big['planning_s'] / crop['planning_s']:.2f}x the 4000² crop's {crop['planning_s']:.1f} s, "
               f"{crop['rss_mb']:.0f} MB); memories of crop, map and VRT mosaic "
               f"{'byte-identical' if identical else 'DIFFER'}; navigation over it "
               f"{'reached' if nav['reached_goal'] else 'not reached'}")
    if not quick:
        save("bench_scale_maps", rows, summary=summary,
             what="planning time and memory against the map's size: 4 to 400 Mpx and a VRT mosaic",
             meta={"gsd_m": MAP_GSD, "mission": "400 m at 150 m, 160x120, f = 160 px, field, 2 DoF"})


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer rows (a smoke test, a few minutes)")
    ap.add_argument("--no-naip", action="store_true")
    ap.add_argument("--maps", action="store_true", help="part (d) alone: map size as an axis")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "out"), help="figure folder (ignored by git)")
    args = ap.parse_args()
    naip = naip_tile() is not None and not args.no_naip
    kinds = ["synthetic"] + (["naip"] if naip else [])
    tmp = Path(tempfile.mkdtemp(prefix="servonav-scale-"))
    t0 = time.perf_counter()
    print("\n(a) thesis nominal mission (640 x 512, f = 600 px, 2 DoF ZN, virtual domain, δ = 2 mm); thesis: "
          f"{THESIS_S} s, 1369 nodes, 37 images (C++, one task at a time, 640 x 512, 2 DoF)")
    print("| scene | image | DoF | workers | refine, domain search | navigable | wall s | CPU s | d_min mm "
          "| nodes | edges judged / rejected / split | re-inits | images | RSS MB | replay error |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    rows = part_a(tmp, kinds, args.quick)
    lengths = [250.0, 500.0, 1000.0] if args.quick else [250.0, 500.0, 1000.0, 2000.0, 4000.0]
    print("\n(b) growth with mission length (320 x 240, f = 300 px, 150 m, 2 DoF ZN, 1 worker)")
    print("| scene | km | navigable | d_min m | nodes | edges judged / rejected / split | re-inits | "
          "images | wall s | CPU s |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    rows += part_b_length(kinds if not args.quick else ["synthetic"], lengths)
    if naip:
        rows.append(ex_situ_case())
    expo = {k: {y: growth_exponent([r for r in rows if r["part"] == "b-length" and r["scene"] == k], y)
                for y in ("edges_judged", "cpu_s")} for k in kinds}
    for k, e in expo.items():
        if e["edges_judged"] is not None:
            print(f"growth exponent ({k}): edges judged ~ images^{e['edges_judged']:.2f}, "
                  f"CPU seconds ~ images^{e['cpu_s']:.2f}")
    ray_ok = False
    if naip:
        counts = [1, 10] if args.quick else [1, 10, 50, 200]
        print("\n(b) route networks over NAIP (depot + drops 150-400 m away, all workers, local engine)")
        print("| routes | planned | domains | edges judged / rejected | re-inits | images | seconds |")
        print("|---|---|---|---|---|---|---|")
        rows += part_b_routes(tmp, counts)
        from servonav.planning.engine import ray_available

        ray_ok = ray_available()
        print("\n(c) speed-up against workers (10 routes over NAIP)"
              + ("" if ray_ok else "; Ray not installed"))
        print("| engine | workers | routes | seconds | speed-up | memories identical |")
        print("|---|---|---|---|---|---|")
        rows += part_c(tmp, 3 if args.quick else 10, ray_ok)
    plot(rows, Path(args.out) / "bench_scale.png")
    a = [r for r in rows if r["part"] == "a" and r["refine"] == "local" and r["early_exit"]
         and r["domain_search"] == "bisect"]
    a1 = [r for r in a if r["workers"] == 1]
    routes = [r for r in rows if r["part"] == "b-routes"]
    parts = [", ".join(f"thesis nominal 640×512 2 DoF 1 worker {r['scene']}: {r['cpu_s']:.1f} CPU s, "
                       f"{r['edges_judged']} edges ({r['edges_rejected']} rejected), "
                       f"{r['reinitializations']} re-inits, {r['rss_mb']:.0f} MB" for r in a1)
             + f" (thesis {THESIS_S} s, 640×512, 2 DoF, one task at a time)"]
    e = expo.get("synthetic", {})
    if e.get("cpu_s") is not None:
        parts.append(f"length exponent {e['cpu_s']:.2f} (CPU s) / {e['edges_judged']:.2f} (edges)")
    if routes:
        parts.append(f"{routes[-1]['routes']} NAIP routes in {routes[-1]['seconds']:.0f} s")
    if not args.quick:
        save("bench_scale", rows, summary="; ".join(parts),
             what="thesis nominal at 640×512, cost against mission length and routes, workers and engines",
             meta={"exponents": expo, "thesis_seconds": THESIS_S, "quick": args.quick})
    print(f"\ntotal {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    if "--maps" in sys.argv[1:]:
        main_maps("--quick" in sys.argv[1:])
    else:
        main()
