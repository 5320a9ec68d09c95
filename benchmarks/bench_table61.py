"""Table 6.1 at the thesis scale: convergence-domain extents per direction, in the real and hybrid
configurations (2 DoF) and the virtual one (2 / 4 / 6 DoF).

Goals 495 mm apart, δ = 2 mm, ε_d = 0.5 mm, ε_o = 1.74e-6 rad, ε_t = 500, ZN, Gauss-Newton, centre
ξ_C = midpoint of the goals. Camera: the thesis used 640x512 px behind a 13 mm lens (≈ 1226 px focal
with 10.6 µm binned pixels); we keep its field of view at half the resolution (320x256 px, 613 px
focal), 0.5 m above a 1.2 m x 0.9 m print (1 mm per texel) of the synthetic aerial texture: a
0.26 m x 0.21 m footprint. The thesis' print and altitude are not given, so the extents compare in
shape (anisotropy, 4/6 DoF vs 2 DoF), not to the millimetre. ``--full-res`` runs the thesis' 640x512.

Each configuration runs twice: under the thesis' evaluation criteria alone (ε_d, ε_o, ε_t) and with
our false-convergence rule (``[planning] false_convergence``, on by default in planning), which also
fails a task whose ‖u‖ falls under 3 ε_v far from its goal. Only the first row compares with the
thesis; the second shows the rule's effect.

The "world" standing in for the thesis' real bench is the same print under other light and through a
real camera: gain 1.15, offset -10, gamma 0.9, Gaussian noise σ = 2 grey levels, blur σ = 0.6 px.
Hybrid: current images from that world, desired images from the model. Real: both from the world.

    python benchmarks/bench_table61.py [--workers N] [--full-res]
"""

from __future__ import annotations

import argparse
import dataclasses
import os

from _results import save

from servonav.camera import Camera
from servonav.control import dof_indices
from servonav.geometry import nadir
from servonav.planning import ServoNavigability, convergence_domain, lattice_directions
from servonav.scene import PlanarScene
from servonav.sensors.plane_camera import CameraSensor
from servonav.servo import ServoSettings
from servonav.synth import aerial_texture
from servonav.worlds.kinematic import KinematicRobot
from servonav.worlds.world import World

CRITERIA = {False: "thesis (ε_d, ε_o, ε_t)", True: "+ false convergence"}
THESIS = {
    "real 2 DoF": [16, 14, 22, 46, 20, 18, 24, 30],
    "hybrid 2 DoF": [16, 14, 18, 42, 24, 20, 28, 36],
    "virtual 2 DoF": [26, 18, 28, 48, 22, 18, 26, 32],
    "virtual 4 DoF": [16, 18, 22, 16, 16, 18, 22, 16],
    "virtual 6 DoF": [18, 20, 22, 16, 16, 20, 24, 18],
}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--workers", type=int, default=0)
    ap.add_argument("--full-res", action="store_true", help="640x512 px, 1226 px focal")
    ap.add_argument("--cap", type=int, default=40, help="max steps per direction (x 2 mm)")
    args = ap.parse_args()
    cam = Camera(640, 512, 1226.0, 1226.0) if args.full_res else Camera(320, 256, 613.0, 613.0)
    scene = PlanarScene(aerial_texture(1200, 900, seed=11), (1.2, 0.9))
    sensor = CameraSensor(scene, cam)
    base = ServoSettings.make(dof=2, eps_d=5e-4, eps_o=1.74e-6, eps_t=500)
    center = nadir(0.0, 0.0, 0.5)  # midpoint of goals (-0.2475, 0) and (0.2475, 0)
    dirs = lattice_directions(2)
    world = World(scene, cam, gain=1.15, offset=-10.0, gamma=0.9, noise_std=2.0, blur_sigma=0.6, seed=0)
    workers = max(1, args.workers or os.cpu_count() or 1)
    image = f"{cam.width}x{cam.height}"

    def in_world(wMc):
        return KinematicRobot(world.view, wMc)

    configs = [("real", 2, CameraSensor(scene, cam, view=world.view), in_world),
               ("hybrid", 2, sensor, in_world)] + [("virtual", d, sensor, None) for d in (2, 4, 6)]
    ours: dict[tuple[str, bool], object] = {}
    print(f"camera {image}, f = {cam.fx:.0f} px, footprint {cam.ground_footprint(0.5)[0] * 1e3:.0f} x "
          f"{cam.ground_footprint(0.5)[1] * 1e3:.0f} mm; {workers} workers (directions in parallel)")
    for config, dof, desired, robot in configs:
        st = dataclasses.replace(base, dof=dof_indices(dof))
        for fc in (False, True):
            checker = ServoNavigability(desired, st, robot, false_convergence=fc)
            dom = convergence_domain(checker, center, dirs, 0.002, args.cap, args.workers, config, st.dof)
            name = f"{config} {dof} DoF"
            ours[(name, fc)] = dom
            why = sorted({" ".join(r.split(":")[0].split()[:2]) for r in dom.reasons})
            print(f"{name}, {CRITERIA[fc]}: {dom.tasks} tasks, {dom.iterations} iterations, "
                  f"{dom.seconds:.1f} s ({1e3 * dom.seconds / max(dom.iterations, 1):.2f} ms/iteration "
                  f"wall); capped {sum(dom.capped)}; first failures: {why}", flush=True)
    print("\nextents (mm), direction 0 = +X then counter-clockwise; '>' = reached the cap. Thesis: 640x512, "
          f"one task at a time; ours: {image}, {workers} workers\n")
    print("| configuration | criteria | " + " | ".join(str(j) for j in range(8)) + " | min |")
    print("|---" * 11 + "|")
    rows = []
    for name, ext in THESIS.items():
        print(f"| thesis {name} | thesis | " + " | ".join(str(e) for e in ext) + f" | {min(ext)} |")
        rows.append({"who": "thesis", "configuration": name, "criteria": CRITERIA[False],
                     "extents_m": [e / 1e3 for e in ext], "d_min_m": min(ext) / 1e3, "image": "640x512",
                     "dof": int(name.split()[1]), "workers": 1})
        for fc in (False, True):
            dom = ours[(name, fc)]
            cells = [(">" if c else "") + f"{e * 1e3:.0f}" for e, c in zip(dom.extents, dom.capped,
                                                                            strict=True)]
            print(f"| ours {name} | {CRITERIA[fc]} | " + " | ".join(cells) + f" | {dom.d_min * 1e3:.0f} |")
            rows.append({"who": "ours", "configuration": name, "criteria": CRITERIA[fc],
                         "false_convergence": fc, "extents_m": dom.extents, "d_min_m": dom.d_min,
                         "capped": dom.capped, "failure_reasons": dom.reasons, "tasks": dom.tasks,
                         "iterations": dom.iterations, "seconds": dom.seconds, "image": image,
                         "dof": int(name.split()[1]), "workers": workers})
    for fc in (False, True):
        r = ours[("virtual 2 DoF", fc)].d_min
        h = ours[("hybrid 2 DoF", fc)].d_min
        print(f"{CRITERIA[fc]}: d_min ratio hybrid / virtual 2 DoF (r of Eq. 7.1) ours "
              f"{h / r if r else float('nan'):.2f}, thesis {14 / 18:.2f}; 4 DoF / 2 DoF ours "
              f"{ours[('virtual 4 DoF', fc)].d_min / r if r else float('nan'):.2f}, 6 DoF / 2 DoF ours "
              f"{ours[('virtual 6 DoF', fc)].d_min / r if r else float('nan'):.2f}, thesis {16 / 18:.2f}")

    def mins(fc):
        return " / ".join(f"{ours[(n, fc)].d_min * 1e3:.0f}" for n in THESIS)

    seconds = sum(d.seconds for d in ours.values())
    summary = (f"d_min real / hybrid 2 DoF, virtual 2 / 4 / 6 DoF: thesis criteria {mins(False)} mm, with "
               f"the false-convergence rule {mins(True)} mm; thesis "
               + " / ".join(str(min(e)) for e in THESIS.values())
               + f" mm (ours {image.replace('x', '×')}, {workers} workers, {seconds:.0f} s for all ten; "
               "thesis 640×512, "
               "one task at a time)")
    save("bench_table61", rows, summary=summary,
         what="Table 6.1: convergence-domain extents, real / hybrid (2 DoF) and virtual 2 / 4 / 6 DoF, "
              "goals 495 mm apart, δ = 2 mm, thesis criteria and with our false-convergence rule",
         meta={"image": image, "focal_px": cam.fx, "workers": workers, "cap_steps": args.cap,
               "altitude_m": 0.5, "print_m": [1.2, 0.9]})


if __name__ == "__main__":
    main()
