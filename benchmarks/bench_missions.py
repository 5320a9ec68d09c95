"""The missions of thesis ch. 6-7 at the thesis scale (goals 495 mm apart), planned then navigated.

Scene: the shipped demo print (1.0 x 0.75 m, servonav/data/demo.png), 160 x 120 camera, f = 150 px,
0.25 m above it (the thesis used 640 x 512 and a 13 mm lens; we keep the geometry, not the pixel
count, so that the whole table runs in a few minutes on 2 cores). The "real" scene is the simulated
world: the same print under a mild illumination change and sensor noise (gain 1.1, offset -8,
noise 1) for the nominal missions; the newer survey (demo_newer.png) for the outdated mesh. The arm
reaches 67 cm from its base and its wrist lets the camera tilt at most 0.1 rad from the nadir.

Missions: nominal (hybrid d_min, 2 DoF), nominal ex situ (virtual d_min), approximated 4 and 6 DoF
(d_min = virtual d_min of that DoF × r, r = hybrid/virtual 2-DoF d_min, Eq. 7.1), textureless zone (a
uniform patch over the straight line, in model and world), outdated mesh. Each row: ours beside the
thesis' (|N|, graph time, memory size, planning time, reached, distance travelled).

    python benchmarks/bench_missions.py [--quick]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from importlib.resources import files
from pathlib import Path

from servonav.mission import load_mission
from servonav.navigation import navigate_mission
from servonav.planning import plan_mission
from servonav.planning.stage import mission_domain

DATA = files("servonav") / "data"
HALF = 0.2475  # goals 495 mm apart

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
[scene]
texture = "{scene_tex}"
size_m = [1.0, 0.75]
textureless = {textureless}
[world]
texture = "{world_tex}"
size_m = [1.0, 0.75]
gain = {gain}
offset = {offset}
noise_std = 1.0
textureless = {textureless}
seed = 1
reach_m = 0.67
base = [0.0, 0.0, -0.2]
tilt_limit_rad = 0.1
[camera]
width = 160
height = 120
fx = 150.0
[servo]
feature = "zn"
dof = {dof}
eps_d = 0.0005
eps_o = 0.001
eps_t = 400
eps_v = 0.0002
[planning]
graph_dim = 2
domain = {domain}
delta = {delta}
[[goals]]
pose = [{x0}, 0.0, 0.25, 3.141592653589793, 0.0, 0.0]
[[goals]]
pose = [{x1}, 0.0, 0.25, 3.141592653589793, 0.0, 0.0]
[start]
pose = [{xs}, 0.002, 0.25, 3.141592653589793, 0.0, 0.0]
"""


def write(tmp: Path, name: str, half: float, delta: float, dof=2, domain='"virtual"', world="demo.png",
          gain=1.1, offset=-8.0, textureless="[]") -> Path:
    p = tmp / (name.replace(" ", "_") + ".toml")
    p.write_text(TEMPLATE.format(scene_tex=DATA / "demo.png", world_tex=DATA / world, gain=gain,
                                 offset=offset, textureless=textureless, dof=dof, domain=domain,
                                 delta=delta, x0=-half, x1=half, xs=-half + 0.003))
    return p


def fmt(v, f="{:.1f}"):
    return "—" if v is None else (f.format(v) if isinstance(v, float) else str(v))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="goals 165 mm apart, coarser δ")
    args = ap.parse_args()
    half, delta = (0.0825, 0.004) if args.quick else (HALF, 0.002)
    tmp = Path(tempfile.mkdtemp(prefix="servonav-missions-"))
    t0 = time.perf_counter()
    base = load_mission(write(tmp, "domain", half, delta))
    dom = {("hybrid", 2): mission_domain(base, "hybrid").d_min,
           ("virtual", 2): mission_domain(base, "virtual").d_min}
    for dof in (4, 6):
        m = load_mission(write(tmp, f"domain{dof}", half, delta, dof=dof))
        dom[("virtual", dof)] = mission_domain(m, "virtual").d_min
    r = dom[("hybrid", 2)] / dom[("virtual", 2)]
    print(f"convergence domains d_min (mm): hybrid 2 DoF {dom[('hybrid', 2)] * 1e3:.0f} (thesis 14), "
          f"virtual 2 DoF {dom[('virtual', 2)] * 1e3:.0f} (18), virtual 4 DoF "
          f"{dom[('virtual', 4)] * 1e3:.0f} (16), virtual 6 DoF {dom[('virtual', 6)] * 1e3:.0f} (16); "
          f"r = {r:.2f} (thesis 14/18 = 0.78); {time.perf_counter() - t0:.1f} s")
    zone = f"[[{-0.06}, {-0.04}, {0.06}, {0.04}]]"
    missions = {
        "nominal": dict(domain=dom[("hybrid", 2)]),
        "nominal ex situ": dict(domain=dom[("virtual", 2)]),
        "approximated 4 DoF": dict(dof=4, domain=dom[("virtual", 4)] * r),
        "approximated 6 DoF": dict(dof=6, domain=dom[("virtual", 6)] * r),
        "textureless zone": dict(domain=dom[("virtual", 2)], textureless=zone),
        "outdated mesh": dict(domain=dom[("virtual", 2)], world="demo_newer.png", gain=1.0, offset=0.0),
    }
    print()
    print("| mission | d_min (mm) | |N| ours / thesis | graph s ours / thesis | memory ours / thesis | "
          "planning s ours / thesis | reached ours / thesis | travelled mm ours / thesis | why it ended |")
    print("|---|---|---|---|---|---|---|---|---|")
    for name, kw in missions.items():
        kw = dict(kw)
        kw["domain"] = f"{kw['domain']:.6f}"
        m = load_mission(write(tmp, name, half, delta, **kw))
        plan, memory = plan_mission(m)
        pj = plan.to_json()
        th = THESIS[name]
        graph_s = pj["time_split_s"].get("graph")
        if memory is None:
            reached, travelled, why = "not planned", None, plan.reason
        else:
            res, nav = navigate_mission(m, memory)
            reached = "yes" if res.reached_goal else "no"
            travelled = res.distance_travelled * 1e3
            why = f"{res.reason}; final error {res.final_position_error * 1e3:.2f} mm"
        print(f"| {name} | {pj['d_min_m'] * 1e3:.1f} | {pj['nodes_initial']} / {fmt(th[0])} | "
              f"{fmt(graph_s, '{:.2f}')} / {fmt(th[1])} | {pj['memory_size']} / {th[2]} | "
              f"{pj['seconds']:.1f} / {th[3]} | {reached} / {th[4]} | {fmt(travelled, '{:.0f}')} / "
              f"{fmt(th[5])} | {why} |", flush=True)
    print(f"\ntotal {time.perf_counter() - t0:.1f} s (missions in {tmp})")


if __name__ == "__main__":
    main()
