"""Memory-access switching criteria: the thesis' ‖u‖ < ε_v (the robot stops at every element, an
open problem of ch. 8) against look-ahead switching that keeps the robot moving.

Same mission for every criterion: a straight-line memory every 1 cm over the shipped demo print
(1.0 x 0.75 m) at 0.25 m altitude, 160 x 120 camera, f = 150 px, ZN, start on
the first element. Cases: kinematic arm 2 and 4 DoF in the model, 2 DoF in a changed world
(gain 1.3, offset −20, gamma 0.8, noise 3, blur 0.8), and the quadrotor (Eq. 3.7, 184 ms latency,
gusts) at 30 Hz on a 4 x 3 m print at 1 m. Reported per criterion: time to goal (robot seconds),
mean speed, speed at the switches (median), iterations with ‖u‖ < 2 ε_v ("stopped"), final error.

The quadrotor runs with several seeds of the gusts (std 5 mm/s per axis, ‖gust‖ about 8 mm/s) and two
ε_v: 2 mm/s (below the gusts: the robot's ‖u‖ rarely falls under it while it fights them) and
ε_v = 2 × the gust std = 10 mm/s (sized to them).

    python benchmarks/bench_switching.py [--seeds 1,2,3]
"""

from __future__ import annotations

import argparse
from importlib.resources import files

import numpy as np
from _results import save

from servonav.camera import Camera
from servonav.features import FeatureSpec
from servonav.geometry import matrix_to_pose, nadir
from servonav.memory import SensoryMemory, camera_sensor, feature_info
from servonav.navigation import hybrid_servo_navigation
from servonav.render import render
from servonav.scene import PlanarScene
from servonav.servo import ServoSettings
from servonav.synth import aerial_texture
from servonav.worlds.kinematic import KinematicRobot
from servonav.worlds.quadrotor import QuadrotorRobot
from servonav.worlds.world import World

CRITERIA = ("velocity", "cost", "blend")


def memory(scene, camera, spec, n, step, z, x0):
    poses = [nadir(x0 + step * i, 0.01, z) for i in range(n)]
    imgs = [render(scene, camera, p)[0] for p in poses]
    return SensoryMemory([matrix_to_pose(p) for p in poses], imgs, camera_sensor(camera),
                         feature_info(spec)), poses


def run_case(name, make_robot, mem, poses, camera, st, budget, criteria=CRITERIA, base=None) -> list[dict]:
    """Navigate ``mem`` with each switching criterion; print and return the rows (``base``: the time
    to goal the "vs ε_v" column divides by, default the first criterion's)."""
    rows = []
    for sw in criteria:
        robot = make_robot()
        r = hybrid_servo_navigation(robot, mem, camera, st, switching=sw, truth=robot.true_pose,
                                    goal_wMc=poses[-1], max_iterations=budget)
        v = np.asarray(r.velocity_norms)
        at = [i - 1 for i in r.switch_iterations[1:]]
        rows.append((name, sw, r.completed, r.time_s, r.mean_speed or 0.0,
                     float(np.median(v[at])) if at else float("nan"),
                     int((v < 2 * st.eps_v).sum()), r.final_position_error * 1e3, r.iterations))
    base = rows[0][3] if base is None else base
    out = []
    for row in rows:
        name, sw, ok, t, speed, vsw, stopped, err, its = row
        print(f"| {name} | {sw} | {'yes' if ok else 'no'} | {t:.2f} | {t / base:.2f} | {speed * 1e3:.2f} | "
              f"{vsw * 1e3:.3f} | {stopped} | {err:.3f} | {its} |", flush=True)
        out.append({"case": name, "switching": sw, "completed": ok, "time_to_goal_s": t,
                    "vs_velocity": t / base, "mean_speed_m_s": speed, "switch_speed_m_s": vsw,
                    "stopped_iterations": stopped, "final_error_m": err / 1e3, "iterations": its,
                    "eps_v": st.eps_v, "dof": len(st.dof)})
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="1,2,3", help="quadrotor gust seeds")
    args = ap.parse_args()
    tex = np.asarray(PlanarScene.from_file(files("servonav") / "data" / "demo.png", (1.0, 0.75)).texture)
    scene = PlanarScene(tex, (1.0, 0.75))
    camera = Camera(160, 120, 150.0, 150.0)
    spec = FeatureSpec("zn")
    mem, poses = memory(scene, camera, spec, 21, 0.01, 0.25, -0.1)
    print("| case | switching | completed | time to goal (s) | vs ε_v | mean speed (mm/s) | "
          "speed at switches (mm/s) | stopped iterations | final error (mm) | iterations |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    rows = []
    for dof in (2, 4):
        st = ServoSettings.make(dof=dof, feature=spec, eps_o=1e-3)
        rows += run_case(f"arm {dof} DoF, world = model",
                         lambda: KinematicRobot(World(scene, camera).view, poses[0]), mem, poses, camera, st,
                         8000)
    st = ServoSettings.make(dof=2, feature=spec, eps_o=1e-3)

    def changed():
        w = World(scene, camera, 1.3, -20.0, 0.8, 3.0, 0.8, seed=1)
        return KinematicRobot(w.view, poses[0], sense=w.frame)

    rows += run_case("arm 2 DoF, changed world", changed, mem, poses, camera, st, 8000)
    big = PlanarScene(aerial_texture(1024, 768, seed=5), (4.0, 3.0))
    gspec = FeatureSpec("gzn", 1.0)
    qmem, qposes = memory(big, camera, gspec, 21, 0.03, 1.0, -0.3)
    wind = 0.005
    for seed in (int(v) for v in args.seeds.split(",")):
        def quad(seed=seed):
            return QuadrotorRobot(World(big, camera, seed=seed), qposes[0], wind_std=wind)

        for eps_v, criteria in ((2e-3, ("velocity",)), (2 * wind, CRITERIA)):
            qst = ServoSettings.make(dof=4, feature=gspec, gain=1.0, dt=1 / 30, eps_v=eps_v, eps_t=1500)
            rows += run_case(f"quadrotor 4 DoF, 184 ms latency, gusts 5 mm/s, seed {seed}, ε_v = "
                             f"{eps_v * 1e3:.0f} mm/s", quad, qmem, qposes, camera, qst, 8000, criteria)
    save("bench_switching", rows, summary=summary(rows, wind),
         what="thesis ‖u‖ < ε_v switching against our `cost` / `blend` switching (160×120)",
         meta={"image": "160x120", "wind_std_m_s": wind, "seeds": args.seeds})


def summary(rows: list[dict], wind: float) -> str:
    arm = [r for r in rows if r["case"].startswith("arm") and r["switching"] != "velocity"]
    quad = [r for r in rows if r["case"].startswith("quadrotor")]
    n_seeds = len({r["case"].split("seed ")[1].split(",")[0] for r in quad})

    def done(sw, eps_v):
        rs = [r for r in quad if r["switching"] == sw and abs(r["eps_v"] - eps_v) < 1e-9]
        ok = [r["time_to_goal_s"] for r in rs if r["completed"]]
        span = "" if not ok else (f" in {ok[0]:.0f} s" if len(ok) == 1 else
                                  f" in {min(ok):.0f}–{max(ok):.0f} s")
        return f"{len(ok)}/{len(rs)}{span}"

    ratios = [r["vs_velocity"] for r in arm]
    return (f"time to goal {min(ratios):.2f}–{max(ratios):.2f}x of ε_v switching on the arm; quadrotor "
            f"(184 ms latency, gusts 5 mm/s, {n_seeds} seeds): thesis "
            f"criterion completes {done('velocity', 2e-3)} at ε_v = 2 mm/s, {done('velocity', 2 * wind)} at "
            f"ε_v = {2 * wind * 1e3:.0f} mm/s; cost {done('cost', 2 * wind)}, "
            f"blend {done('blend', 2 * wind)}")


if __name__ == "__main__":
    main()
