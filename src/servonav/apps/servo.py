"""``servonav servo TASK.toml --out DIR [--config virtual|hybrid|real]``: one positioning task."""

from __future__ import annotations

from pathlib import Path

from ..io import write_json
from ..mcaplog import recording
from ..mission import load_mission
from ..pns import mission_robot, mission_world
from ..servo import LEVEL_PX, make_target, positioning_task
from ..worlds.world import World
from . import length_text


def run(args) -> int:
    m = load_mission(args.mission, need="task")
    config = args.config
    model = World(m.scene, m.camera)  # the model: ideal camera on the scene texture
    world = mission_world(m) if config in ("hybrid", "real") else model
    # Desired image: from the model (virtual, hybrid) or from the world (real).
    source = world if config == "real" else model
    img, mask = source.view(m.desired)
    target = make_target(m.settings, m.camera, img, mask, m.desired)
    with recording(getattr(args, "mcap", None)) as rec:
        robot = mission_robot(m, world, m.initial)
        if rec is not None:
            robot = rec.wrap(robot)
        # the robot's own IMU and altimeter take the DoF they measure (the navigation's sensor holds;
        # without either the holds do nothing)
        res = positioning_task(robot, target, m.settings, "evaluation", m.desired, robot.true_pose,
                               level_px=LEVEL_PX)
        if rec is not None:
            rec.finish(res.costs, [0] * len(res.costs), desired=lambda i: img)
    out = Path(args.out)
    data = res.to_json() | {"config": config, "task": str(Path(args.mission).resolve()),
                            "frame": m.frame.to_json(), **m.stamp()}
    write_json(out / "servo.json", data)
    state = "converged" if res.converged else "did not converge"
    eps = m.settings.eps_d
    print(f"{state} after {res.iterations} iterations ({res.reason}); position error "
          f"{length_text(res.position_error, m.view.depth_m)} (eps_d {length_text(eps, m.view.depth_m)}, "
          f"{m.effective['servo.eps_d']['source']}); {res.ms_per_iteration:.2f} ms/iteration")
    for line in (res.levelled, res.held_height):
        if line:
            print(f"sensor hold: {line}")
    print(f"wrote {out / 'servo.json'}")
    return 0


