"""``servonav teach MISSION.toml --out DIR``: the PT&R teaching stage (thesis 3.4.2).

Samples the straight lines between the goals every ``[ptr] step`` from the last goal backwards,
renders the model, applies the GZN transform (``[servo] sigma``) and keeps the images of the selection
criteria (a goal, or ``dC/ds < [ptr] eps_slope``). Writes ``DIR/memory/`` and ``DIR/teach.json``.
"""

from __future__ import annotations

from pathlib import Path

from ..io import write_json
from ..mission import load_mission
from ..progress import progress
from ..ptr_root import teach_candidates, teach_mission


def run(args) -> int:
    m = load_mission(args.mission, need="teach")
    with progress("teaching", total=teach_candidates(m)) as update:
        res, data = teach_mission(m, on_candidate=lambda k, c: update(1, info=f"C = {c:.3f}"))
    out = Path(args.out)
    res.memory.save(out / "memory")
    write_json(out / "teach.json", data)
    kind = data["feature"]["kind"].upper()
    print(f"visual memory of {len(res.memory)} {kind} images from {len(res.candidates)} candidates "
          f"(goals at elements {res.memory.goal_indices}) in {res.seconds:.2f} s")
    print(f"wrote {out / 'memory'} and {out / 'teach.json'}")
    return 0
