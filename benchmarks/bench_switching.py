"""Memory-access switching criteria: the thesis' ‖u‖ < ε_v (the robot stops at every element, an
open problem of ch. 8) against look-ahead switching that keeps the robot moving.

Same mission for every criterion: a straight-line memory every 1 cm over the shipped demo print
(1.0 x 0.75 m) at 0.25 m altitude, 160 x 120 camera, f = 150 px, ZN, start on
the first element. Cases: kinematic arm 2 and 4 DoF in the model, 2 DoF in a changed world
(gain 1.3, offset −20, gamma 0.8, noise 3, blur 0.8), and the quadrotor (Eq. 3.7, 184 ms latency,
gusts) at 30 Hz on a 4 x 3 m print at 1 m. Reported per criterion: time to goal (robot seconds),
mean speed, speed at the switches (median), iterations with ‖u‖ < 2 ε_v ("stopped"), final error.

    python benchmarks/bench_switching.py
"""

from __future__ import annotations

from importlib.resources import files

import numpy as np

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


def run_case(name, make_robot, mem, poses, camera, st, budget):
    rows = []
    for sw in CRITERIA:
        robot = make_robot()
        r = hybrid_servo_navigation(robot, mem, camera, st, switching=sw, truth=robot.true_pose,
                                    goal_wMc=poses[-1], max_iterations=budget)
        v = np.asarray(r.velocity_norms)
        at = [i - 1 for i in r.switch_iterations[1:]]
        rows.append((name, sw, r.completed, r.time_s, r.mean_speed or 0.0,
                     float(np.median(v[at])) if at else float("nan"),
                     int((v < 2 * st.eps_v).sum()), r.final_position_error * 1e3, r.iterations))
    base = rows[0][3]
    for row in rows:
        name, sw, ok, t, speed, vsw, stopped, err, its = row
        print(f"| {name} | {sw} | {'yes' if ok else 'no'} | {t:.2f} | {t / base:.2f} | {speed * 1e3:.2f} | "
              f"{vsw * 1e3:.3f} | {stopped} | {err:.3f} | {its} |")


def main() -> None:
    tex = np.asarray(PlanarScene.from_file(files("servonav") / "data" / "demo.png", (1.0, 0.75)).texture)
    scene = PlanarScene(tex, (1.0, 0.75))
    camera = Camera(160, 120, 150.0, 150.0)
    spec = FeatureSpec("zn")
    mem, poses = memory(scene, camera, spec, 21, 0.01, 0.25, -0.1)
    print("| case | switching | completed | time to goal (s) | vs ε_v | mean speed (mm/s) | "
          "speed at switches (mm/s) | stopped iterations | final error (mm) | iterations |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for dof in (2, 4):
        st = ServoSettings.make(dof=dof, feature=spec, eps_o=1e-3)
        run_case(f"arm {dof} DoF, world = model", lambda: KinematicRobot(World(scene, camera).view, poses[0]),
                 mem, poses, camera, st, 8000)
    st = ServoSettings.make(dof=2, feature=spec, eps_o=1e-3)

    def changed():
        w = World(scene, camera, 1.3, -20.0, 0.8, 3.0, 0.8, seed=1)
        return KinematicRobot(w.view, poses[0], sense=w.frame)

    run_case("arm 2 DoF, changed world", changed, mem, poses, camera, st, 8000)
    big = PlanarScene(aerial_texture(1024, 768, seed=5), (4.0, 3.0))
    gspec = FeatureSpec("gzn", 1.0)
    qmem, qposes = memory(big, camera, gspec, 21, 0.03, 1.0, -0.3)
    qst = ServoSettings.make(dof=4, feature=gspec, gain=1.0, dt=1 / 30, eps_v=2e-3, eps_t=1500)
    run_case("quadrotor 4 DoF, 184 ms latency, gusts 5 mm/s",
             lambda: QuadrotorRobot(World(big, camera, seed=2), qposes[0], wind_std=0.005),
             qmem, qposes, camera, qst, 8000)


if __name__ == "__main__":
    main()
