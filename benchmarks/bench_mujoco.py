"""The thesis bench and the drone in MuJoCo with PLANNED memories; time per iteration split into
render, servo and physics.

Missions (:mod:`servonav.worlds.mujoco_missions`, written as ordinary TOML files):

* the thesis bench: the UR5e (``robot = "mujoco-arm"``) with goals 40 cm apart at 15 cm over a 1 m
  print, 2 and 4 DoF; memory from :func:`servonav.pns.plan_mission` on our renderer with the
  virtual domain, and (``--hybrid``, default on) with the hybrid domain: the convergence-domain tasks
  run by the MuJoCo arm in the world; navigation through :func:`servonav.pns.navigate_mission`;
* the quadrotor (``robot = "mujoco-drone"``) at 100 m over a 500 m scene, two goals 41.2 m apart,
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
from _results import save

from servonav.mission import load_mission
from servonav.pns import navigate_mission, plan_mission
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


HEADER = ("| mission | domain | d_min (mm) | nodes | memory | plan (s) | iterations | reached | "
          "final error (mm) | render | servo | physics | total (ms/it) |")


def plan(name: str, path) -> dict:
    """Plan a mission file; returns what :func:`navigate` needs."""
    mission = load_mission(path)
    t0 = time.perf_counter()
    res, memory = plan_mission(mission)
    return {"name": name, "mission": mission, "plan": res, "memory": memory,
            "plan_s": time.perf_counter() - t0}


def navigate(p: dict) -> dict:
    """Navigate a planned mission with the timed robot; prints its table row."""
    mission, j = p["mission"], p["plan"].to_json()
    head = f"| {p['name']} | {mission.planning.domain} | {1e3 * j['d_min_m']:.0f} | {j['nodes_initial']} | "
    row = {"mission": p["name"], "domain": str(mission.planning.domain), "d_min_m": j["d_min_m"],
           "nodes": j["nodes_initial"], "memory": j["memory_size"], "plan_s": p["plan_s"],
           "image": f"{mission.camera.width}x{mission.camera.height}", "dof": len(mission.settings.dof),
           "workers": p["plan"].workers}
    if p["memory"] is None:
        print(head + f"planning failed: {p['plan'].reason} |")
        return p | {"row": row | {"reached": False, "reason": p["plan"].reason}}
    robots: list[Timed] = []

    def timed_robot(robot):  # the robot navigate_mission makes, its rendering and physics timed
        robots.append(Timed(robot))
        return robots[-1]

    t0 = time.perf_counter()
    res, out = navigate_mission(mission, p["memory"], wrap_robot=timed_robot)
    total = time.perf_counter() - t0
    timed = robots[-1]
    n = max(res.iterations, 1)
    render, physics = 1e3 * np.median(timed.render_s), 1e3 * np.median(timed.physics_s)
    servo = 1e3 * (total - sum(timed.render_s) - sum(timed.physics_s)) / n
    print(head + f"{j['memory_size']} | {p['plan_s']:.1f} | {res.iterations} | "
          f"{'yes' if out['reached_goal'] else 'NO'} | {1e3 * out['final_position_error_m']:.3f} | "
          f"{render:.2f} | {servo:.2f} | {physics:.2f} | {1e3 * total / n:.2f} |")
    if not out["reached_goal"]:
        print(f"  {p['name']}: {res.reason}")
    row |= {"iterations": res.iterations, "reached": out["reached_goal"], "reason": res.reason,
            "final_error_m": out["final_position_error_m"], "render_ms": render, "servo_ms": servo,
            "physics_ms": physics, "total_ms_per_iteration": 1e3 * total / n}
    return p | {"robot": timed.robot, "result": res, "json": out, "row": row}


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
    with tempfile.TemporaryDirectory() as tmp:
        # every plan first: the hybrid domain forks workers that render, which EGL allows only
        # from a process that has not rendered yet
        plans = [plan(f"UR5e bench {dof} DoF, 40 cm", bench_mission(tmp, dof=dof, size=(w, h)))
                 for dof in (2, 4)]
        # the thesis' 6-DoF mission (goals 495 mm apart) on the UR5e with its real joint ranges
        plans.append(plan("UR5e bench 6 DoF, 49.5 cm",
                          bench_mission(tmp, dof=6, distance=0.495, size=(w, h), name="six.toml")))
        if not args.no_hybrid:
            plans += [plan(f"UR5e bench {dof} DoF, 40 cm",
                           bench_mission(tmp, dof=dof, domain="hybrid", size=(w, h))) for dof in (2, 4)]
        plans += [plan("quadrotor 100 m, 4 DoF", drone_mission(tmp, size=(w, h))),
                  plan("quadrotor, body-fixed camera",
                       drone_mission(tmp, size=(w, h), gimbal=False, name="f.toml")),
                  plan("quadrotor, fixed + derotate",
                       drone_mission(tmp, size=(w, h), gimbal=False, derotate=True, name="fd.toml"))]
        print(f"image {w}x{h}; render/physics: median ms per call; servo: mean ms of the rest of an "
              "iteration; final error in mm\n")
        print(HEADER)
        print("|---" * (HEADER.count("|") - 1) + "|")
        done = [navigate(p) for p in plans]
    for p in done:
        if p["mission"].planning.domain == "hybrid" and p["memory"] is not None:
            dom = p["plan"].to_json()["pairs"][0]["domain"]
            print(f"\nhybrid domain, {p['name']} (the MuJoCo arm runs the domain tasks, "
                  f"{p['plan'].workers} workers): {p['plan'].time_split['domain']:.1f} s for "
                  f"{dom['tasks']} tasks, {dom['iterations']} iterations; extents (mm) "
                  f"{[round(1e3 * e) for e in dom['extents_m']]}")
    rows = [p["row"] for p in done]
    drone = next((p for p in done if p["name"].startswith("quadrotor 100") and "robot" in p), None)
    if drone:
        lat = drone["robot"].latency()
        traj = np.asarray(drone["json"]["trajectory"])
        print(f"\nquadrotor: travelled {drone['result'].distance_travelled:.1f} m for a "
              f"{drone['json']['goal_distance_m']:.1f} m mission (horizontal path "
              f"{np.linalg.norm(np.diff(traj[:, :2], axis=0), axis=1).sum():.1f} m, vertical "
              f"{np.abs(np.diff(traj[:, 2])).sum():.1f} m); camera pipeline ({lat['frames']} frames): "
              f"median {lat['pipeline_ms_median']:.2f} ms, p90 {lat['pipeline_ms_p90']:.2f} ms, max "
              f"{lat['pipeline_ms_max']:.2f} ms; simulated latency {lat['simulated_latency_s'] * 1e3:.0f} ms "
              f"-> image age {lat['image_age_s'] * 1e3:.1f} ms (the thesis' quadrotor: 184 ms)")
        rows[done.index(drone)]["pipeline_ms_median"] = lat["pipeline_ms_median"]

    def mm(r):
        return "not planned" if "final_error_m" not in r else (
            f"{1e3 * r['final_error_m']:.3f} mm" + ("" if r["reached"] else f" NOT reached ({r['reason']})"))

    arm = [r for r in rows if r["mission"].startswith("UR5e") and r["domain"] == "virtual"]
    quad = next((r for r in rows if r["mission"].startswith("quadrotor 100")), None)
    its = [r["total_ms_per_iteration"] for r in arm if "total_ms_per_iteration" in r]
    summary = ("UR5e (real joint ranges): " + "; ".join(f"{r['dof']} DoF {mm(r)}" for r in arm)
               + (f"; {min(its):.0f}–{max(its):.0f} ms per iteration" if its else ""))
    if quad is not None:
        summary += f"; drone: {mm(quad)}"
        if "pipeline_ms_median" in quad:
            summary += f", camera pipeline {quad['pipeline_ms_median']:.1f} ms"
    save("bench_mujoco", rows, summary=summary + f" ({w}×{h})",
         what="MuJoCo UR5e at the thesis bench (40 cm, and the 6-DoF mission at 49.5 cm, at 15 cm over "
              "a 1 m print) and a drone at 100 m, memories planned on our renderer",
         meta={"image": f"{w}x{h}", "hybrid": not args.no_hybrid})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
