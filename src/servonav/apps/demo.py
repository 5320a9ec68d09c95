"""``servonav demo --out DIR [--quick]``: the whole PNS mission on the shipped demo scene.

Copies the shipped mission (``servonav/data/demo.toml``, or the smaller ``demo_quick.toml``) and its
two textures into ``DIR/input/``, plans on the model (``demo.png``: SNA path-planning stage, verified edges,
visual memory), navigates the robot in the newer world (``demo_newer.png``: other illumination, some
buildings rebuilt, sensor noise) and writes ``plan.json``, ``memory/``, ``navigation.json``, the
figures and ``report.html`` into ``DIR``.
"""

from __future__ import annotations

import shutil
import time
from importlib import resources
from pathlib import Path

from ..io import write_json
from ..mission import MissionError, load_mission, read_toml
from ..progress import progress
from ..report import write_report

DATA = "servonav.data"


def install_demo(out: Path, quick: bool = False) -> Path:
    """Copy the shipped demo mission and the textures it names into ``out``; returns the mission path."""
    name = "demo_quick.toml" if quick else "demo.toml"
    out.mkdir(parents=True, exist_ok=True)
    src = resources.files(DATA)
    with resources.as_file(src / name) as mission:
        data = read_toml(mission)
        textures = {data["scene"]["texture"], (data.get("world") or {}).get("texture")} - {None}
        for tex in sorted(textures):
            with resources.as_file(src / tex) as t:
                shutil.copyfile(t, out / tex)
        shutil.copyfile(mission, out / name)
    return out / name


def run(args) -> int:
    from ..pns import plan_mission
    from . import verdict_line
    from .navigate import navigate_with_progress

    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise MissionError(out, "", "--out exists and is not a folder")
    t0 = time.perf_counter()
    mission = load_mission(install_demo(out / "input", args.quick), need="mission")
    v = mission.view
    print(f"demo mission {mission.path} ({mission.camera.width}x{mission.camera.height} camera, "
          f"{len(mission.goals)} goals; profile {mission.profile!r}, {v.ground_px * 1e3:.3g} mm per "
          f"ground pixel at {v.depth_m:g} m)")

    with progress("planning") as update:
        plan, memory = plan_mission(mission, progress=update)
    plan_json = plan.to_json() | {"frame": mission.frame.to_json(), **mission.stamp()}
    write_json(out / "plan.json", plan_json)
    print(f"plan: {plan.reason}; d_min {plan.d_min * 1e3:.1f} mm, {plan_json['nodes_initial']} lattice "
          f"nodes, {plan_json['edges_evaluated']} edges evaluated ({plan_json['edges_rejected']} rejected), "
          f"memory of {plan_json['memory_size']} images in {plan.seconds:.1f} s")
    if memory is not None:
        memory.save(out / "memory")
        nav, nav_json = navigate_with_progress(mission, memory)
        write_json(out / "navigation.json", nav_json)
        print(f"navigation: {verdict_line(mission, nav, nav_json)}")
    else:
        print("navigation skipped: no visual memory was planned")
    report = write_report(out, title="servonav demo: PNS mission on the shipped scene")
    print(f"wrote {out / 'plan.json'}, {out / 'memory'}"
          + (f", {out / 'navigation.json'}" if memory is not None else ""))
    print(f"figures: {', '.join(sorted(p.name for p in out.glob('*.png')))}")
    print(f"report: {report.resolve()}")
    print(f"total {time.perf_counter() - t0:.1f} s")
    return 0
