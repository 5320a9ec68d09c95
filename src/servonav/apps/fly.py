"""``servonav fly MISSION.toml --memory DIR/memory --mavlink URL --images HOST:PORT --out DIR2``: the
navigation stage driving a vehicle over the robot link (:mod:`servonav.link`): frames in over TCP,
MAVLink body-frame velocity setpoints out. No ground truth: ``navigation.json`` says whether memory
access completed the memory (``reached_goal`` = ``completed``, ``ground_truth`` false) and why it
ended (a lost link is a stated reason after ``--timeout`` seconds, never a hang). With ``--altimeter``
(and ``--home-height``) or ``--imu`` the vehicle's telemetry is the robot's altimeter or IMU for the
navigation's holds (:mod:`servonav.link`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import Terminated
from ..geometry import matrix_to_pose
from ..mcaplog import recording
from ..mission import MissionError, load_mission
from ..navigation import hybrid_servo_navigation
from ..pns import in_file, mission_access, mission_memory
from . import cross_date_hint, write_records


def parse_address(text: str, key: str) -> tuple[str, int]:
    """``HOST:PORT`` -> ``(host, port)``; bad input names ``key``."""
    host, sep, port = text.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise MissionError(key, "", f"expected HOST:PORT, got {text!r}")
    return host, int(port)


def run(args) -> int:
    from ..link import LinkRobot

    m = load_mission(args.mission, need="mission")
    memory = mission_memory(m, args.memory)
    images = parse_address(args.images, "--images")
    if not np.isfinite(args.home_height):
        raise MissionError("--home-height", "", f"expected a finite height in metres, got {args.home_height}")
    with recording(args.mcap) as rec:
        try:
            link = LinkRobot(args.mavlink, images, m.camera.shape, timeout_s=args.timeout,
                             altimeter=args.altimeter, home_height_m=args.home_height, imu=args.imu)
        except (OSError, ValueError) as exc:
            raise MissionError("--images", "", f"cannot reach the vehicle at {args.images}: {exc}") from None
        robot = link if rec is None else rec.wrap(link)
        interrupted = None
        try:
            with in_file(m):
                res = hybrid_servo_navigation(robot, memory, m.camera, m.settings,
                                              switching=mission_access(m, args.switching),
                                              max_iterations=m.settings.eps_t * len(memory))
        except (KeyboardInterrupt, Terminated) as exc:  # stopped: keep the record of the flight, then stop
            if not hasattr(exc, "result"):
                raise
            res, interrupted = exc.result, exc
        finally:
            link.close()
        rate = link.frames / res.seconds if res.seconds > 0 else None
        data = res.to_json() | {
            "mission": str(m.path.resolve()), "frame": m.frame.to_json(), "ground_truth": False, **m.stamp(),
            "goal_poses": [matrix_to_pose(g).tolist() for g in m.goals],
            "memory_size": len(memory),
            "link": {"mavlink": args.mavlink, "images": args.images, "frames": link.frames,
                     "frames_skipped": link.skipped, "commands": link.commands, "frames_per_s": rate,
                     "fault": link.fault, "altimeter": args.altimeter, "home_height_m": args.home_height,
                     "imu": args.imu, "telemetry": link.telemetry},
        }
        out = Path(args.out)
        write_records(out, data, rec, memory)
    if interrupted is not None:
        raise interrupted
    print(f"{'completed the memory' if res.completed else 'did not complete the memory'}: {res.reason}; "
          f"{link.frames} frames, {link.commands} setpoints"
          + (f", {rate:.1f} frames/s" if rate else ""))
    for asked, kind, name in ((args.altimeter, "GLOBAL_POSITION_INT", "altimeter"),
                              (args.imu, "ATTITUDE", "IMU")):
        if asked and not link.telemetry[kind]:
            print(f"warning: --{name.lower()} asked for, but the vehicle sent no {kind}: the navigation ran "
                  f"without its {name}")
    hint = cross_date_hint(res.outcome, m.settings, m.planning)
    if hint:
        print(hint)
    print(f"wrote {out / 'navigation.json'}")
    return 0
