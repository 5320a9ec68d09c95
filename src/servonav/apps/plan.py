"""``servonav plan MISSION.toml --out DIR``: SNA path-planning stage -> ``DIR/memory/`` (the visual
memory), ``DIR/plan.json`` and ``DIR/plan.geojson`` (memory poses, path, lattice, rejected edges,
goals in map coordinates)."""

from __future__ import annotations

from pathlib import Path

from ..gis import write_geojson
from ..io import write_json
from ..mission import load_mission
from ..planning import plan_mission
from ..planning.stage import BLOCKS
from ..progress import progress


def run(args) -> int:
    m = load_mission(args.mission)
    out = Path(args.out)
    with progress("planning") as update:
        res, memory = plan_mission(m, update)
    data = res.to_json() | {"frame": m.frame.to_json()}
    if memory is not None:
        memory.save(out / "memory")
        data["memory"] = str((out / "memory").resolve())
    write_json(out / "plan.json", data)
    write_geojson(out / "plan.geojson", data)
    split = ", ".join(f"{b} {res.time_split[b]:.2f}" for b in BLOCKS)
    print(f"d_min {res.d_min:.4g} m; {data['nodes_initial']} nodes initially, "
          f"{data['reinitializations']} re-initializations; {data['edges_evaluated']} edges judged, "
          f"{data['edges_rejected']} rejected; memory of {data['memory_size']} elements; "
          f"{res.seconds:.1f} s on {res.workers} workers")
    print(f"time split (s): {split}")
    if not res.success:
        print(f"planning failed: {res.reason}")
    else:
        print(f"wrote {out / 'memory'}")
    print(f"wrote {out / 'plan.json'} and {out / 'plan.geojson'}")
    return 0
