"""``servonav replay MISSION.toml --memory DIR/memory --frames PATH --out DIR2``: the navigation stage,
open loop, on recorded frames (a folder of images or an MCAP image topic) -> ``DIR2/replay.json``:
per frame the command it would have sent (camera-frame twist), the cost and the memory element."""

from __future__ import annotations

from pathlib import Path

from ..io import write_json
from ..mission import MissionError, load_mission
from ..pns import mission_memory, replay_mission
from ..replay import FramesError, read_frames


def run(args) -> int:
    m = load_mission(args.mission, need="mission")
    memory = mission_memory(m, args.memory)
    try:
        data = replay_mission(m, memory, read_frames(args.frames, args.topic, m.settings.dt), args.switching)
    except FramesError as exc:
        raise MissionError("--frames", "", str(exc)) from None
    out = Path(args.out)
    write_json(out / "replay.json", data)
    print(f"{data['frames_evaluated']} frames evaluated, {data['memory_updates']} memory updates: "
          f"{data['reason']}")
    print(f"wrote {out / 'replay.json'}")
    return 0
