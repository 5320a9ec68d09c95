"""``servonav navigate MISSION.toml --memory DIR/memory --out DIR2``: the SNA navigation stage.

Loads the memory (refused if it was planned for another mission, camera or feature), puts the robot
of ``[world]`` at ``[start]`` (default: the first goal) and runs hybrid servo navigation through the
memory; writes ``DIR2/navigation.json`` and ``DIR2/navigation.geojson`` (map coordinates), and with
``--mcap FILE`` an MCAP log of the flight (ROS 2 messages). A mission that runs but misses its goal exits 0.
"""

from __future__ import annotations

from pathlib import Path

from ..errors import Terminated
from ..mcaplog import recording
from ..mission import load_mission
from ..outcome import element_text
from ..pns import mission_memory, navigate_mission
from ..progress import progress
from . import cross_date_hint, learn_into, verdict_line, write_records


def navigate_with_progress(mission, memory, switching: str | None = None, wrap_robot=None,
                           learn: bool = False):
    """:func:`~servonav.pns.navigate_mission` with a progress bar over the memory elements."""
    with progress("navigating", total=len(memory)) as update:
        state = {"index": 0}

        def tick(k, index, cost, u):
            if index != state["index"]:
                update(index - state["index"], info=element_text(index, len(memory)))
                state["index"] = index

        return navigate_mission(mission, memory, switching=switching, on_iteration=tick,
                                wrap_robot=wrap_robot, learn=learn)


def run(args) -> int:
    m = load_mission(args.mission, need="mission")
    memory = mission_memory(m, args.memory)
    out = Path(args.out)
    with recording(getattr(args, "mcap", None)) as rec:
        try:
            res, data = navigate_with_progress(m, memory, getattr(args, "switching", None),
                                               None if rec is None else rec.wrap,
                                               getattr(args, "learn", False))
        except (KeyboardInterrupt, Terminated) as exc:  # stopped: keep what was flown, then stop
            if hasattr(exc, "data"):
                write_records(out, exc.data, rec, memory)
            raise
        if getattr(args, "learn", False):
            data["learned"] = learn_into(out, args, m, memory, res.views, res.completed, res.outcome.value)
        write_records(out, data, rec, memory)
    print(verdict_line(m, res, data))
    if res.final_registration is not None:
        print(f"final registration at the last element: {res.final_registration['reason']}")
    for line in res.lost_overrides:
        print(f"lost alarm overruled: {line}")
    for line in res.restarts:
        print(f"task restarted: {line}")
    hint = cross_date_hint(res.outcome, m.settings, m.planning)
    if hint:
        print(hint)
    print(f"wrote {out / 'navigation.json'} and {out / 'navigation.geojson'}")
    return 0
