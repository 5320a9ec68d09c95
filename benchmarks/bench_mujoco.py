"""Time per navigation iteration in MuJoCo, split into render, servo and physics.

Runs the thesis bench (UR5e, goals 40 cm apart at 15 cm over a 1 m print, 2 and 4 DoF, memory from
our renderer every 8 mm) and the quadrotor (two goals at 30 m over a 200 m scene, 100 ms simulated
image latency), then prints one table (milliseconds per iteration, medians over iterations where
per-iteration) and the drone's camera pipeline latency. Usage: ``python benchmarks/bench_mujoco.py
[--size 160x120]``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from servonav.camera import Camera
from servonav.geometry import nadir
from servonav.navigation import hybrid_servo_navigation
from servonav.scene import PlanarScene
from servonav.servo import ServoSettings
from servonav.synth import aerial_texture
from servonav.worlds.mujoco_common import segment_memory, unavailable_reason


class Timed:
    """Wraps a robot to time its ``image`` (render) and ``command`` (physics) calls."""

    def __init__(self, robot) -> None:
        self.robot, self.render_s, self.physics_s = robot, [], []

    @property
    def fault(self):
        return self.robot.fault

    def image(self):
        t = time.perf_counter()
        out = self.robot.image()
        self.render_s.append(time.perf_counter() - t)
        return out

    def command(self, twist, dt):
        t = time.perf_counter()
        self.robot.command(twist, dt)
        self.physics_s.append(time.perf_counter() - t)


def run(name, robot, memory, camera, settings, goal):
    timed = Timed(robot)
    t0 = time.perf_counter()
    res = hybrid_servo_navigation(timed, memory, camera, settings, switching="cost",
                                  truth=robot.true_pose, goal_wMc=goal)
    total = time.perf_counter() - t0
    n = max(res.iterations, 1)
    render, physics = 1e3 * np.median(timed.render_s), 1e3 * np.median(timed.physics_s)
    servo = 1e3 * (total - sum(timed.render_s) - sum(timed.physics_s)) / n
    print(f"| {name:22} | {len(memory):4} | {res.iterations:5} | {'yes' if res.completed else 'no ':3} | "
          f"{1e3 * res.final_position_error:9.3f} | {render:7.2f} | {servo:6.2f} | {physics:7.2f} | "
          f"{1e3 * total / n:7.2f} |")
    return res


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", default="160x120", help="image size WxH (focal scales with width)")
    args = ap.parse_args()
    reason = unavailable_reason()
    if reason:
        print(f"skipped: {reason}")
        return 0
    from servonav.worlds.mujoco_arm import MujocoArm, base_for
    from servonav.worlds.mujoco_drone import MujocoDrone

    w, h = (int(v) for v in args.size.split("x"))
    cam = Camera(w, h, 200.0 * w / 160, 200.0 * w / 160)
    print(f"image {w}x{h}; ms per iteration (render/physics: medians; servo: mean of the rest)\n")
    print("| mission                | mem  | iter  | ok  | err (mm)  "
          "| render  | servo  | physics | total   |")
    print("|---|---|---|---|---|---|---|---|---|")
    bench = PlanarScene(aerial_texture(1000, 1000, seed=3), (1.0, 1.0))
    goals = [nadir(-0.2, 0.0, 0.15), nadir(0.2, 0.0, 0.15)]
    for dof in (2, 4):
        st = ServoSettings.make(dof=dof)
        memory = segment_memory(bench, cam, st, goals, spacing=0.008)
        arm = MujocoArm(bench, cam, nadir(-0.196, 0.003, 0.15), base=base_for(goals))
        run(f"UR5e bench {dof} DoF", arm, memory, cam, st, goals[-1])
        arm.close()
    scene = PlanarScene(aerial_texture(1024, 1024, seed=5), (200.0, 200.0))
    goals = [nadir(-10.0, 0.0, 30.0), nadir(10.0, 5.0, 30.0)]
    st = ServoSettings.make(dof=4, gain=1.0, dt=0.2, eps_v=0.05, eps_t=300)
    memory = segment_memory(scene, cam, st, goals, spacing=2.0)
    drone = MujocoDrone(scene, cam, nadir(-9.5, 0.4, 30.5, 0.02), latency_s=0.1)
    run("quadrotor 30 m, 4 DoF", drone, memory, cam, st, goals[-1])
    lat = drone.latency()
    print(f"\nquadrotor camera pipeline ({lat['frames']} frames): median {lat['pipeline_ms_median']:.2f} ms, "
          f"p90 {lat['pipeline_ms_p90']:.2f} ms, max {lat['pipeline_ms_max']:.2f} ms; simulated latency "
          f"{lat['simulated_latency_s'] * 1e3:.0f} ms -> image age {lat['image_age_s'] * 1e3:.1f} ms "
          f"(the thesis' quadrotor: 184 ms)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
