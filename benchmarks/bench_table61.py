"""Table 6.1 at the thesis scale: convergence-domain extents per direction, in the real and hybrid
configurations (2 DoF) and the virtual one (2 / 4 / 6 DoF).

Goals 495 mm apart, δ = 2 mm, ε_d = 0.5 mm, ε_o = 1.74e-6 rad, ε_t = 500, ZN, Gauss-Newton, centre
ξ_C = midpoint of the goals. Camera: the thesis used 640x512 px behind a 13 mm lens (≈ 1226 px focal
with 10.6 µm binned pixels); we keep its field of view at half the resolution (320x256 px, 613 px
focal), 0.5 m above a 1.2 m x 0.9 m print (1 mm per texel) of the synthetic aerial texture: a
0.26 m x 0.21 m footprint. The thesis' print and altitude are not given, so the extents compare in
shape (anisotropy, 4/6 DoF vs 2 DoF), not to the millimetre.

The "world" standing in for the thesis' real bench is the same print under other light and through a
real camera: gain 1.15, offset -10, gamma 0.9, Gaussian noise σ = 2 grey levels, blur σ = 0.6 px.
Hybrid: current images from that world, desired images from the model. Real: both from the world.

    python benchmarks/bench_table61.py [--workers N] [--full-res]
"""

from __future__ import annotations

import argparse
import dataclasses

from servonav.camera import Camera
from servonav.control import dof_indices
from servonav.geometry import nadir
from servonav.planning import ServoNavigability, convergence_domain, lattice_directions
from servonav.scene import PlanarScene
from servonav.sensors.camera import CameraSensor
from servonav.servo import ServoSettings
from servonav.synth import aerial_texture
from servonav.worlds.kinematic import KinematicRobot
from servonav.worlds.world import World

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
    ours = {}
    world = World(scene, cam, gain=1.15, offset=-10.0, gamma=0.9, noise_std=2.0, blur_sigma=0.6, seed=0)

    def in_world(wMc):
        return KinematicRobot(world.view, wMc)

    st2 = dataclasses.replace(base, dof=dof_indices(2))
    for config, checker in (
        ("real", ServoNavigability(CameraSensor(scene, cam, view=world.view), st2, in_world)),
        ("hybrid", ServoNavigability(sensor, st2, in_world)),
    ):
        dom = convergence_domain(checker, center, dirs, 0.002, args.cap, args.workers, config, st2.dof)
        ours[f"{config} 2 DoF"] = dom
        print(f"{config} 2 DoF: {dom.tasks} tasks, {dom.iterations} iterations, {dom.seconds:.1f} s")
    print(f"camera {cam.width}x{cam.height}, f = {cam.fx:.0f} px, footprint "
          f"{cam.ground_footprint(0.5)[0] * 1e3:.0f} x {cam.ground_footprint(0.5)[1] * 1e3:.0f} mm")
    for dof in (2, 4, 6):
        st = dataclasses.replace(base, dof=dof_indices(dof))
        dom = convergence_domain(ServoNavigability(sensor, st), center, dirs, 0.002, args.cap,
                                 args.workers, "virtual", st.dof)
        ours[f"virtual {dof} DoF"] = dom
        print(f"virtual {dof} DoF: {dom.tasks} tasks, {dom.iterations} iterations, "
              f"{dom.seconds:.1f} s ({1e3 * dom.seconds / max(dom.iterations, 1):.2f} ms/iteration "
              f"wall); capped {sum(dom.capped)}")
    print("\nextents (mm), direction 0 = +X then counter-clockwise; '>' = reached the cap\n")
    print("| configuration | " + " | ".join(str(j) for j in range(8)) + " | min |")
    print("|---" * 10 + "|")
    for name, ext in THESIS.items():
        print(f"| thesis {name} | " + " | ".join(str(e) for e in ext) + f" | {min(ext)} |")
    for name, dom in ours.items():
        cells = [(">" if c else "") + f"{e * 1e3:.0f}" for e, c in zip(dom.extents, dom.capped,
                                                                        strict=True)]
        print(f"| ours {name} | " + " | ".join(cells) + f" | {dom.d_min * 1e3:.0f} |")
    r = ours["virtual 2 DoF"].d_min
    print(f"d_min ratio hybrid / virtual 2 DoF (r of Eq. 7.1): ours {ours['hybrid 2 DoF'].d_min / r:.2f}, "
          f"thesis {14 / 18:.2f}")
    for dof in (4, 6):
        print(f"d_min ratio {dof} DoF / 2 DoF: ours {ours[f'virtual {dof} DoF'].d_min / r:.2f}, "
              f"thesis {16 / 18:.2f}")


if __name__ == "__main__":
    main()
