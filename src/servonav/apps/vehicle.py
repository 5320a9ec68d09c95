"""``servonav vehicle MISSION.toml --mavlink-port P --image-port Q``: the ``[world]`` robot at ``[start]``
(default: the first goal) as a simulated vehicle behind the robot link (:class:`~servonav.link.VehicleSim`):
MAVLink setpoints in on ``udpin:HOST:P``, frames out on TCP ``HOST:Q``, at ``--rate`` frames per second,
``[servo] dt`` seconds of robot time per frame. Runs until the ground station disconnects (or
``--seconds``); writes ``DIR/vehicle.json`` with the true final pose."""

from __future__ import annotations

from pathlib import Path

from ..geometry import matrix_to_pose
from ..io import write_json
from ..mission import load_mission
from ..pns import mission_robot, mission_world


def run(args) -> int:
    from ..link import VehicleSim

    m = load_mission(args.mission, need="mission")
    world = mission_world(m)
    start = m.start if m.start is not None else m.goals[0]
    robot = mission_robot(m, world, start)
    sim = VehicleSim(robot, m.settings.dt, args.rate, host=args.host, mav_port=args.mavlink_port,
                     image_port=args.image_port, accept_timeout_s=args.wait)
    telemetry = sim.streams  # the robot's own IMU and altimeter (link.py)
    print(f"vehicle ({m.world.robot}) waiting: MAVLink udpin:{args.host}:{args.mavlink_port}, "
          f"images tcp {sim.image_address[0]}:{sim.image_address[1]}"
          + (f", telemetry {', '.join(telemetry)}" if telemetry else ""), flush=True)
    sim.start()
    sim.join(args.seconds)
    sim.stop()
    sim.join(5.0)
    data = {"mission": str(m.path.resolve()), "frame": m.frame.to_json(), "robot": m.world.robot,
            "frames_sent": sim.frames_sent, "telemetry": telemetry, "setpoints": sim.setpoints,
            "hover_periods": sim.hover_periods,
            "start_pose": matrix_to_pose(start).tolist(),
            "final_pose": matrix_to_pose(robot.true_pose()).tolist(),
            "ended": sim.error or "stopped"}
    out = Path(args.out)
    write_json(out / "vehicle.json", data)
    print(f"vehicle: {sim.frames_sent} frames sent, {sim.setpoints} setpoints, {sim.hover_periods} hover "
          f"periods; {data['ended']}")
    print(f"wrote {out / 'vehicle.json'}")
    return 0
