"""``servonav vehicle MISSION.toml --mavlink-port P --image-port Q``: the ``[world]`` robot at ``[start]``
(default: the first goal) as a simulated vehicle behind the robot link (:class:`~servonav.link.VehicleSim`):
MAVLink setpoints in on ``udpin:HOST:P``, frames out on TCP ``HOST:Q``, at ``--rate`` frames per second,
``[servo] dt`` seconds of robot time per frame. Runs until the ground station disconnects (or
``--seconds``); writes ``DIR/vehicle.json`` with the true final pose."""

from __future__ import annotations

from pathlib import Path

from ..errors import Terminated
from ..geometry import matrix_to_pose
from ..io import write_json
from ..mission import MissionError, load_mission
from ..pns import mission_robot, mission_world


def _vehicle(VehicleSim, robot, dt: float, args):
    """The simulated vehicle on the asked ports; a port that cannot be bound names its option."""
    import socket

    for option, port, kind in (("--image-port", args.image_port, socket.SOCK_STREAM),
                               ("--mavlink-port", args.mavlink_port, socket.SOCK_DGRAM)):
        with socket.socket(socket.AF_INET, kind) as s:
            try:
                s.bind((args.host, port))
            except OSError as exc:
                raise MissionError(option, "", f"cannot listen on {args.host}:{port} "
                                   f"({exc.strerror or exc}): choose another port") from None
    try:
        return VehicleSim(robot, dt, args.rate, host=args.host, mav_port=args.mavlink_port,
                          image_port=args.image_port, accept_timeout_s=args.wait)
    except OSError as exc:
        raise MissionError("--host", "", f"cannot listen on {args.host} ({exc.strerror or exc})") from None


def run(args) -> int:
    from ..link import VehicleSim

    m = load_mission(args.mission, need="mission")
    world = mission_world(m)
    start = m.start if m.start is not None else m.goals[0]
    robot = mission_robot(m, world, start)
    sim = _vehicle(VehicleSim, robot, m.settings.dt, args)
    telemetry = sim.streams  # the robot's own IMU and altimeter (link.py)
    print(f"vehicle ({m.world.robot}) waiting: MAVLink {sim.mavlink_address.replace('udpout', 'udpin')}, "
          f"images tcp {sim.image_address[0]}:{sim.image_address[1]}"
          + (f", telemetry {', '.join(telemetry)}" if telemetry else ""), flush=True)
    sim.start()
    ended = None
    try:
        sim.join(args.seconds)
    except (Terminated, KeyboardInterrupt) as exc:  # the record is written all the same
        ended = "terminated (SIGTERM)" if isinstance(exc, Terminated) else "interrupted (SIGINT)"
        raise
    finally:
        sim.stop()
        sim.join(5.0)
        data = {"mission": str(m.path.resolve()), "frame": m.frame.to_json(), "robot": m.world.robot,
                "frames_sent": sim.frames_sent, "telemetry": telemetry, "setpoints": sim.setpoints,
                "hover_periods": sim.hover_periods,
                "start_pose": matrix_to_pose(start).tolist(),
                "final_pose": matrix_to_pose(robot.true_pose()).tolist(),
                "ended": ended or sim.error or "stopped"}
        out = Path(args.out)
        write_json(out / "vehicle.json", data)
    print(f"vehicle: {sim.frames_sent} frames sent, {sim.setpoints} setpoints, {sim.hover_periods} hover "
          f"periods; {data['ended']}")
    print(f"wrote {out / 'vehicle.json'}")
    return 0
