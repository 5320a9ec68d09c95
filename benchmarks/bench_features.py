"""Why ZN (thesis ch. 3.3), measured: navigation with luminance, ZN and GZN features when the world
differs from the model by illumination (gain 1.3, offset -20, gamma 0.8), noise σ = 3 and blur σ = 0.8.

Scene: the shipped demo print (1.0 x 0.75 m), 160 x 120 camera (f = 150 px) 0.25 m above it; a memory
rendered from the model every 1 or 2 cm on a straight 20 cm line; kinematic robot, thesis switching
(‖u‖ < ε_v). Prints reached / final error / iterations per spacing, feature, world and DoF.

    python benchmarks/bench_features.py
"""

from __future__ import annotations

import time
from importlib.resources import files

from _results import save

from servonav.camera import Camera
from servonav.features import FeatureSpec
from servonav.geometry import matrix_to_pose, nadir
from servonav.memory import SensoryMemory
from servonav.navigation import hybrid_servo_navigation
from servonav.render import render
from servonav.scene import PlanarScene
from servonav.servo import ServoSettings
from servonav.worlds.kinematic import KinematicRobot
from servonav.worlds.world import World

CHANGED = dict(gain=1.3, offset=-20.0, gamma=0.8, noise_std=3.0, blur_sigma=0.8, seed=1)


def main() -> None:
    scene = PlanarScene.from_file(files("servonav") / "data" / "demo.png", (1.0, 0.75))
    cam = Camera(160, 120, 150.0, 150.0)
    print("| spacing | feature | world | DoF | reached (< 0.5 mm) | final error (mm) | iterations | s |")
    print("|---|---|---|---|---|---|---|---|")
    rows = []
    for step, dof in ((0.01, 2), (0.01, 4), (0.02, 2), (0.02, 4)):
        poses = [nadir(-0.1 + step * k, 0.02, 0.25) for k in range(int(round(0.2 / step)) + 1)]
        images = [render(scene, cam, M)[0] for M in poses]
        memory = SensoryMemory([matrix_to_pose(M) for M in poses], images, {}, {})
        for world_name, kw in (("ideal", {}), ("changed", CHANGED)):
            for kind in ("luminance", "zn", "gzn"):
                st = ServoSettings.make(dof=dof, feature=FeatureSpec(kind, 1.0), eps_o=1e-3, eps_t=500)
                world = World(scene, cam, **kw)
                robot = KinematicRobot(world.view, nadir(-0.1 + 0.003, 0.018, 0.25))
                t0 = time.perf_counter()
                res = hybrid_servo_navigation(robot, memory, cam, st, truth=robot.true_pose,
                                              goal_wMc=poses[-1])
                err = res.final_position_error
                ok = res.completed and err < st.eps_d
                rows.append({"spacing_m": step, "feature": kind, "world": world_name, "dof": dof,
                             "reached": bool(ok), "completed": res.completed, "final_error_m": err,
                             "iterations": res.iterations, "reason": res.reason,
                             "seconds": time.perf_counter() - t0})
                print(f"| {step * 100:.0f} cm | {kind} | {world_name} | {dof} | {'yes' if ok else 'no'} | "
                      f"{err * 1e3:.3f} | {res.iterations} | {time.perf_counter() - t0:.1f} |", flush=True)
    hard = [r for r in rows if r["spacing_m"] == 0.02 and r["dof"] == 4 and r["world"] == "changed"]
    summary = "2 cm memory, 4 DoF, changed light: " + ", ".join(
        f"{r['feature']} {'reached' if r['reached'] else 'not reached'} ({r['final_error_m'] * 1e3:.3f} mm)"
        for r in hard) + f"; {sum(r['reached'] for r in rows)}/{len(rows)} runs reach (160×120)"
    save("bench_features", rows, summary=summary,
         what="luminance / ZN / GZN when the world's light changes (gain 1.3, offset −20, γ 0.8, noise 3, "
              "blur 0.8)", meta={"image": f"{cam.width}x{cam.height}", "changed": CHANGED})


if __name__ == "__main__":
    main()
