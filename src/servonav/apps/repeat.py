"""``servonav repeat MISSION.toml --memory DIR/memory --out DIR2 [--round-trip]``: PT&R repeat stage.

Loads the taught memory (refused if it was taught for another mission, camera or feature), puts the
robot of ``[world]`` at ``[start]`` (default: the first goal) and runs hybrid GZN servo navigation
with the update criterion (``[ptr] eps_e``); ``--round-trip`` comes back through the reversed memory.
Writes ``DIR2/navigation.json`` (the keys of ``navigate`` plus ``legs``). A repeat that runs but
misses a goal exits 0.
"""

from __future__ import annotations

from pathlib import Path

from ..mcaplog import recording
from ..mission import load_mission
from ..outcome import element_text
from ..pns import mission_memory
from ..progress import progress
from ..ptr_root import ptr_feature, repeat_mission
from . import learn_into, length_text, write_records


def run(args) -> int:
    m = load_mission(args.mission, need="mission")
    memory = mission_memory(m, args.memory, ptr_feature(m))
    with recording(getattr(args, "mcap", None)) as rec:
        n_legs, n = (2 if args.round_trip else 1), len(memory)
        with progress("repeating", total=n_legs * n) as update:
            state = {"at": 0}

            def tick(leg: int, index: int) -> None:
                at = leg * n + index
                if at != state["at"]:
                    update(at - state["at"], info=f"leg {leg + 1}/{n_legs}, {element_text(index, n)}")
                    state["at"] = at

            res, data = repeat_mission(m, memory, args.round_trip, None if rec is None else rec.wrap, tick,
                                       learn=getattr(args, "learn", False))
        out = Path(args.out)
        if getattr(args, "learn", False):
            outcome = res.legs[-1].outcome.value if res.legs else "not started"
            data["learned"] = learn_into(out, args, m, memory, res.views(), res.completed, outcome)
        write_records(out, data, rec, memory, geojson=False)
    scale = m.view.depth_m
    for k, leg in enumerate(data["legs"]):
        err = leg["final_position_error_m"]
        err_s = "n/a" if err is None else length_text(err, scale)
        print(f"leg {k + 1}: {'reached' if leg['reached_goal'] else 'did not reach'} its goal "
              f"(final error {err_s}, tolerance {length_text(data['arrival_tolerance_m'], scale)}): "
              f"{leg['reason']}")
    print(f"{data['memory_updates']} memory updates, {data['iterations']} iterations, "
          f"travelled {data['distance_travelled_m'] or 0:.3f} m in {data['seconds']:.2f} s")
    print(f"wrote {out / 'navigation.json'}")
    return 0
