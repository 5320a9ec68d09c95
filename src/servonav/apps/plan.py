"""``servonav plan MISSION.toml --out DIR``: SNA path-planning stage -> ``DIR/memory/`` (the visual
memory), ``DIR/plan.json`` and ``DIR/plan.geojson`` (memory poses, path, lattice, rejected edges,
goals in map coordinates)."""

from __future__ import annotations

from pathlib import Path

from ..gis import write_geojson
from ..io import write_json
from ..mission import load_mission
from ..planning.stage import BLOCKS
from ..pns import plan_mission
from ..progress import progress


def run_routes(m, out: Path) -> int:
    """A route network: ``OUT/routes/NAME/memory`` per route, ``OUT/routes.json``, ``OUT/plan.json``."""
    from ..planning.routes import routes_index
    from ..pns import plan_mission_routes

    cache = out / "edge_cache" if m.planning.edge_cache else None
    with progress("planning routes") as update:
        plans, seconds = plan_mission_routes(m, update, cache)
    for p in plans:
        if p.memory is not None:
            p.memory.save(out / "routes" / p.route.name / "memory")
    index = routes_index(plans, seconds, m.planning.engine, plans[0].result.workers if plans else 1)
    write_json(out / "routes.json", index)
    each = [p.result.to_json() for p in plans]
    data = {
        "success": all(p.result.success for p in plans), "mission": str(m.path.resolve()), **m.stamp(),
        "reason": "; ".join(sorted({p.result.reason for p in plans})),
        "d_min_m": min(j["d_min_m"] for j in each),
        "path_poses": [q for j in each for q in j["path_poses"]],
        "seconds": seconds, "routes": index["index"], "workers": index["workers"],
        **{k: sum(j[k] for j in each) for k in ("nodes_initial", "reinitializations", "edges_evaluated",
                                                "edges_rejected", "edges_split", "edges_cached",
                                                "memory_size", "searches")},
    }
    write_json(out / "plan.json", data)
    print(f"{index['routes_planned']} of {index['routes']} routes planned in {seconds:.1f} s; "
          f"{data['edges_evaluated']} edges judged ({data['edges_cached']} more from the edge cache), "
          f"{data['edges_rejected']} rejected, {data['reinitializations']} re-initializations; "
          f"{data['memory_size']} memory elements")
    print(f"wrote {out / 'routes'}, {out / 'routes.json'}, {out / 'plan.json'}")
    return 0


def run(args) -> int:
    m = load_mission(args.mission)
    out = Path(args.out)
    if m.raw.routes or m.raw.depot is not None:
        return run_routes(m, out)
    cache = out / "edge_cache" if m.planning.edge_cache else None
    with progress("planning") as update:
        res, memory = plan_mission(m, update, cache)
    data = res.to_json() | {"frame": m.frame.to_json(), **m.stamp()}
    if memory is not None:
        memory.save(out / "memory")
        data["memory"] = str((out / "memory").resolve())
    write_json(out / "plan.json", data)
    write_geojson(out / "plan.geojson", data)
    split = ", ".join(f"{b} {res.time_split[b]:.2f}" for b in BLOCKS)
    print(f"d_min {res.d_min:.4g} m; {data['nodes_initial']} nodes initially, "
          f"{data['reinitializations']} re-initializations; {data['edges_evaluated']} edges judged "
          f"({data['edges_cached']} more from the edge cache), {data['edges_rejected']} rejected, "
          f"{data['edges_split']} split; memory of {data['memory_size']} elements; "
          f"{res.seconds:.1f} s on {res.workers} workers")
    print(f"time split (s): {split}")
    if not res.success:
        print(f"planning failed: {res.reason}")
    else:
        print(f"wrote {out / 'memory'}")
    print(f"wrote {out / 'plan.json'} and {out / 'plan.geojson'}")
    return 0
