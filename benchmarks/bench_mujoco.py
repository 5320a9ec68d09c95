"""The thesis bench and the drone in MuJoCo with PLANNED memories; time per iteration split into
render, servo and physics.

Missions (:mod:`servonav.worlds.mujoco_missions`, written as ordinary TOML files):

* the thesis bench: the UR5e (``robot = "mujoco-arm"``) with goals 40 cm apart at 15 cm over a 1 m
  print, 2 and 4 DoF; memory from :func:`servonav.planning.plan_mission` on our renderer with the
  virtual domain, and (``--hybrid``, default on) with the hybrid domain: the convergence-domain tasks
  run by the MuJoCo arm in the world; navigation through :func:`servonav.navigation.navigate_mission`;
* the quadrotor (``robot = "mujoco-drone"``) at 100 m over a 500 m scene, two goals 44.7 m apart,
  100 ms simulated image latency, then its camera-pipeline latency; the same with the body-fixed
  camera (``gimbal = false``), without and with ``derotate``.

Render / physics are the medians of the robot's ``image()`` / ``command()`` wall times; servo is the
mean of the rest of each iteration (features, control law, memory access). Usage:
``python benchmarks/bench_mujoco.py [--size 160x120] [--no-hybrid]``.
"""

from __future__ import annotations

import argparse
import tempfile
import time

import numpy as np

from servonav.mission import load_mission
from servonav.navigation import navigate_mission
from servonav.planning import plan_mission
from servonav.worlds import factory
from servonav.worlds.mujoco_common import unavailable_reason
from servonav.worlds.mujoco_missions import bench_mission, drone_mission


class Timed:
    """Wraps a robot to time its ``image`` (render) and ``command`` (physics) calls."""

    def __init__(self, robot) -> None:
        self.robot, self.render_s, self.physics_s = robot, [], []

    @property
    def fault(self):
        return self.robot.fault

    def true_pose(self):
        return self.robot.true_pose()

    def image(self):
        t = time.perf_counter()
        out = self.robot.image()
        self.render_s.append(time.perf_counter() - t)
        return out

    def command(self, twist, dt):
        t = time.perf_counter()
        self.robot.command(twist, dt)
        self.physics_s.append(time.perf_counter() - t)


class Instrumented:
    """Context: the factory's robots of ``navigate_mission`` come wrapped in :class:`Timed`."""

    def __enter__(self):
        self.original, self.robots = factory.make_robot, []

        def make(*args, **kw):
            self.robots.append(Timed(self.original(*args, **kw)))
            return self.robots[-1]

        factory.make_robot = make
        return self

    def __exit__(self, *exc):
        factory.make_robot = self.original


HEADER = ("| mission | domain | d_min (mm) | nodes | memory | plan (s) | iterations | reached | "
          "final error (mm) | render | servo | physics | total (ms/it) |")


def run(name: str, path) -> dict:
    mission = load_mission(path)
    t0 = time.perf_counter()
    plan, memory = plan_mission(mission)
    plan_s = time.perf_counter() - t0
    j = plan.to_json()
    if memory is None:
        print(f"| {name} | {mission.planning.domain} | planning failed: {plan.reason} |")
        return {}
    with Instrumented() as inst:
        t0 = time.perf_counter()
        res, out = navigate_mission(mission, memory)
        total = time.perf_counter() - t0
    timed = inst.robots[-1]
    n = max(res.iterations, 1)
    render, physics = 1e3 * np.median(timed.render_s), 1e3 * np.median(timed.physics_s)
    servo = 1e3 * (total - sum(timed.render_s) - sum(timed.physics_s)) / n
    print(f"| {name} | {mission.planning.domain} | {1e3 * j['d_min_m']:.0f} | {j['nodes_initial']} | "
          f"{j['memory_size']} | {plan_s:.1f} | {res.iterations} | {'yes' if out['reached_goal'] else 'NO'} "
          f"| {1e3 * out['final_position_error_m']:.3f} | {render:.2f} | {servo:.2f} | {physics:.2f} | "
          f"{1e3 * total / n:.2f} |")
    return {"robot": timed.robot, "result": res, "json": out, "plan": j, "plan_s": plan_s}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", default="160x120", help="image size WxH (focal 200 px per 160 px of width)")
    ap.add_argument("--no-hybrid", action="store_true", help="skip the hybrid-domain (in situ) plans")
    args = ap.parse_args()
    reason = unavailable_reason()
    if reason:
        print(f"skipped: {reason}")
        return 0
    w, h = (int(v) for v in args.size.split("x"))
    print(f"image {w}x{h}; render/physics: median ms per call; servo: mean ms of the rest of an iteration\n")
    print(HEADER)
    print("|---" * (HEADER.count("|") - 1) + "|")
    hybrid = []
    with tempfile.TemporaryDirectory() as tmp:
        for dof in (2, 4):
            run(f"UR5e bench {dof} DoF, 40 cm", bench_mission(tmp, dof=dof, size=(w, h)))
        if not args.no_hybrid:
            for dof in (2, 4):
                out = run(f"UR5e bench {dof} DoF, 40 cm",
                          bench_mission(tmp, dof=dof, domain="hybrid", size=(w, h)))
                if out:
                    dom = out["plan"]["pairs"][0]["domain"]
                    hybrid.append((dof, out["plan"]["time_split_s"]["domain"], dom["tasks"],
                                   dom["iterations"], dom["extents_m"]))
        drone = run("quadrotor 100 m, 4 DoF", drone_mission(tmp, size=(w, h)))
        run("quadrotor, body-fixed camera", drone_mission(tmp, size=(w, h), gimbal=False, name="f.toml"))
        run("quadrotor, fixed + derotate", drone_mission(tmp, size=(w, h), gimbal=False, derotate=True,
                                                         name="fd.toml"))
    for dof, secs, tasks, iters, ext in hybrid:
        print(f"\nhybrid domain {dof} DoF (the MuJoCo arm runs the domain tasks): {secs:.1f} s for {tasks} "
              f"tasks, {iters} iterations; extents (mm) {[round(1e3 * e) for e in ext]}")
    if drone:
        lat = drone["robot"].latency()
        print(f"\nquadrotor: travelled {drone['result'].distance_travelled:.1f} m for a "
              f"{drone['json']['goal_distance_m']:.1f} m mission; camera pipeline ({lat['frames']} frames): "
              f"median {lat['pipeline_ms_median']:.2f} ms, p90 {lat['pipeline_ms_p90']:.2f} ms, max "
              f"{lat['pipeline_ms_max']:.2f} ms; simulated latency {lat['simulated_latency_s'] * 1e3:.0f} ms "
              f"-> image age {lat['image_age_s'] * 1e3:.1f} ms (the thesis' quadrotor: 184 ms)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
