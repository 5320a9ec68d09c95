"""``servonav domain MISSION.toml --out DIR [--config virtual|hybrid|real] [--dof N]``: the convergence
domain around the centre of the first two goals -> ``DIR/domain.json``."""

from __future__ import annotations

import dataclasses
from pathlib import Path

from ..control import dof_indices
from ..io import write_json
from ..mission import MissionError, load_mission
from ..pns import mission_domain
from ..progress import progress


def parse_dof(text: str | None):
    """``--dof`` as 2 | 4 | 6 or DoF names ("vx,vy,wz"); None = keep the mission's."""
    if text is None:
        return None
    try:
        return dof_indices(int(text) if text.strip().isdigit() else text)
    except ValueError as exc:
        raise MissionError("--dof", "", str(exc)) from None


def run(args) -> int:
    m = load_mission(args.mission)
    settings = m.settings
    dof = parse_dof(args.dof)
    if dof is not None:
        settings = dataclasses.replace(settings, dof=dof)
    if args.config in ("hybrid", "real") and m.raw.world is None:
        print(f"note: no [world] table; the {args.config} world is the ideal model")
    n_dirs = 3 ** m.planning.graph_dim - 1
    with progress(f"convergence domain ({args.config})", total=n_dirs) as update:
        res = mission_domain(m, args.config, settings,
                             lambda j: update(info=f"{j + 1}/{n_dirs} directions"))
    out = Path(args.out)
    write_json(out / "domain.json", res.to_json() | {"mission": str(Path(args.mission).resolve()),
                                                     "frame": m.frame.to_json()})
    ext = " ".join(f"{e * 1e3:.1f}" for e in res.extents)
    print(f"{args.config} {len(settings.dof)} DoF: extents (mm, direction 0 = +X, counter-clockwise): "
          f"{ext}; d_min {res.d_min * 1e3:.1f} mm; {res.tasks} tasks in {res.seconds:.1f} s")
    if res.note:
        print(f"note: {res.note}")
    print(f"wrote {out / 'domain.json'}")
    return 0
