"""``servonav teach MISSION.toml --out DIR``: the PT&R teaching stage (thesis 3.4.2).

Samples the straight lines between the goals every ``[ptr] step`` from the last goal backwards,
renders the model, applies the GZN transform (``[servo] sigma``) and keeps the images of the selection
criteria (a goal, or ``dC/ds < [ptr] eps_slope``). Writes ``DIR/memory/`` and ``DIR/teach.json``.
"""

from __future__ import annotations

from pathlib import Path

from ..geometry import matrix_to_pose
from ..io import write_json
from ..mission import load_mission
from ..progress import progress
from ..ptr import TeachError, line_candidates, mission_teach_parameters, ptr_feature, teach


def run(args) -> int:
    m = load_mission(args.mission, need="teach")
    spec = ptr_feature(m)
    step, eps_slope = mission_teach_parameters(m)
    try:
        total = sum(len(line_candidates(a, b, step)) for a, b in zip(m.goals, m.goals[1:], strict=False))
        with progress("teaching", total=total) as update:
            res = teach(m.scene, m.camera, m.goals, spec, step, eps_slope, m.digest(),
                        on_candidate=lambda k, c: update(1, info=f"C = {c:.3f}"))
    except TeachError as exc:
        raise m.error(f"goals[{exc.index}].pose", exc.reason) from None
    out = Path(args.out)
    res.memory.mission_keys = m.digest_parts()
    res.memory.save(out / "memory")
    data = res.to_json() | {"goal_poses": [matrix_to_pose(g).tolist() for g in m.goals],
                            "mission": str(Path(args.mission).resolve()), "frame": m.frame.to_json(),
                            "step_m": step,
                            "eps_slope": eps_slope, "eps_d": eps_slope,  # (old name of the key)
                            "feature": {"kind": spec.kind, "sigma": spec.sigma}}
    write_json(out / "teach.json", data)
    print(f"visual memory of {len(res.memory)} GZN images from {len(res.candidates)} candidates "
          f"(goals at elements {res.memory.goal_indices}) in {res.seconds:.2f} s")
    print(f"wrote {out / 'memory'} and {out / 'teach.json'}")
    return 0
