"""Photometric servoing speed and convergence: the classic ViSP scenario, and ms per stage.

    python benchmarks/bench_servo.py [--repeats 30] [--no-visp]

1. ViSP's ``photometricVisualServoing`` scenario: ``Klimt.pgm`` (Debian ``visp-images-data``) on a
   0.6 x 0.43 m plane, 320x240 camera (870 px, principal point 160, 120), desired pose 1 m above the
   centre, start ``cMo = (0, 0, 1.2, θu = 15°, -5°, 20°)``, 6 DoF, success = 0.5 mm and 0.5 mrad.
   Ours: the same gain 1.2 (ViSP's λ·dt = 30 x 0.04) and the same Levenberg-Marquardt schedule
   (μ = 0.01, then 1e-4 after 90 iterations), exact ZN Jacobian or plain luminance; and plain
   Gauss-Newton. Where ``libvisp-dev`` is installed, ViSP 3.5
   runs the same scenario in the same command (benchmarks/visp/photometric_reference.cpp).
2. Median milliseconds per iteration for render / feature / control at 320x240 and 640x512.
"""

from __future__ import annotations

import argparse
import json
import shutil
import statistics
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np
from _results import save

from servonav.camera import Camera
from servonav.features import FeatureSpec
from servonav.geometry import homogeneous, inverse, nadir, pose_to_matrix, rotation_from_thetau
from servonav.render import render
from servonav.scene import PlanarScene, read_texture
from servonav.servo import ServoSettings, current_error, make_target, positioning_task
from servonav.synth import aerial_texture
from servonav.worlds.kinematic import KinematicRobot

KLIMT = Path("/usr/share/visp-images-data/ViSP-images/Klimt/Klimt.pgm")
HERE = Path(__file__).resolve().parent


def visp_start() -> np.ndarray:
    """ViSP's start cMo = (0, 0, 1.2, 15°, -5°, 20°) as wMc in our world (object frame = Rx(π) of W)."""
    wMo = homogeneous(rotation_from_thetau([np.pi, 0, 0]), np.zeros(3))
    cMo = pose_to_matrix([0, 0, 1.2, *np.radians([15, -5, 20])])
    return wMo @ inverse(cMo)


def ours(feature: str, law: str = "levenberg-marquardt") -> dict:
    scene = PlanarScene(read_texture(KLIMT)[0], (0.6, 0.43))
    cam = Camera(320, 240, 870, 870, 160, 120)
    view = lambda M: render(scene, cam, M)  # noqa: E731
    goal = pose_to_matrix([0, 0, 1, np.pi, 0, 0])
    st = ServoSettings.make(dof=6, feature=FeatureSpec(feature), law=law, gain=1.2, mu=0.01,
                            mu_switch=90, eps_d=5e-4, eps_o=5e-4, eps_t=1500, patience=10_000)
    target = make_target(st, cam, *view(goal), goal)
    robot = KinematicRobot(view, visp_start())
    r = positioning_task(robot, target, st, "evaluation", goal, robot.true_pose, log=False)
    return {"who": f"servonav ({feature}, {law})", "converged": r.converged, "iterations": r.iterations,
            "ms_per_iteration": r.ms_per_iteration, "position_error_m": r.position_error,
            "rotation_error_rad": float(np.linalg.norm(r.rotation_error))}


def visp() -> dict | None:
    if shutil.which("pkg-config") is None:
        return None
    flags = subprocess.run(["pkg-config", "--cflags", "--libs", "visp"], capture_output=True, text=True)
    if flags.returncode != 0:
        return None
    with tempfile.TemporaryDirectory() as tmp:
        exe = Path(tmp) / "ref"
        cmd = ["g++", "-O2", str(HERE / "visp" / "photometric_reference.cpp"), *flags.stdout.split(),
               "-o", str(exe)]
        if subprocess.run(cmd, capture_output=True).returncode != 0:
            return None
        out = subprocess.run([str(exe), str(KLIMT)], capture_output=True, text=True)
    res = json.loads(out.stdout.strip().splitlines()[-1])
    return {"who": "ViSP 3.5 (luminance, LM->GN)", **res}


def stage_times(width: int, height: int, repeats: int) -> dict:
    """Median ms of render, feature+error and control for one iteration at a given size."""
    f = 300.0 * width / 320
    cam = Camera(width, height, f, f)
    scene = PlanarScene(aerial_texture(1600, 1200, seed=1), (400.0, 300.0))
    goal = nadir(0, 0, 100.0)
    st = ServoSettings.make(dof=6, feature=FeatureSpec("zn"))
    target = make_target(st, cam, *render(scene, cam, goal), goal)
    law = target.law(st)
    pose = goal @ pose_to_matrix([0.5, -0.3, 0.4, 0.002, -0.001, 0.01])
    t = {"render": [], "feature": [], "control": []}
    for _ in range(repeats):
        t0 = time.perf_counter()
        img, mask = render(scene, cam, pose)
        t1 = time.perf_counter()
        e, common = current_error(target, img, mask)
        t2 = time.perf_counter()
        law.velocity(e, None)
        t3 = time.perf_counter()
        t["render"].append(t1 - t0)
        t["feature"].append(t2 - t1)
        t["control"].append(t3 - t2)
    return {k: 1e3 * statistics.median(v) for k, v in t.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=50)
    ap.add_argument("--no-visp", action="store_true")
    args = ap.parse_args()

    print("## ViSP photometric servoing scenario (6 DoF, success = 0.5 mm and 0.5 mrad)\n")
    rows, ref, stages = [], None, {}
    if KLIMT.is_file():
        rows = [ours("luminance"), ours("zn"), ours("zn", "gauss-newton")]
        ref = None if args.no_visp else visp()
        if ref is not None:
            rows.append(ref)
        print("| run | converged | iterations | ms/iteration | position error (mm) | rotation error (mrad) |")
        print("|---|---|---|---|---|---|")
        for r in rows:
            print(f"| {r['who']} | {r['converged']} | {r['iterations']} | {r['ms_per_iteration']:.2f} | "
                  f"{1e3 * r['position_error_m']:.3f} | {1e3 * r['rotation_error_rad']:.3f} |")
        if ref is not None:
            print(f"\nspeed-up per iteration vs ViSP: "
                  f"{ref['ms_per_iteration'] / rows[1]['ms_per_iteration']:.1f}x (zn), "
                  f"{ref['ms_per_iteration'] / rows[0]['ms_per_iteration']:.1f}x (luminance)")
        else:
            print("\n(ViSP not found: `apt-get install libvisp-dev` for the side-by-side run)")
    else:
        print(f"skipped: {KLIMT} not found (`apt-get install visp-images-data`)")

    print(f"\n## Median ms per iteration by stage (ZN, 6 DoF, {args.repeats} repeats)\n")
    print("| image | render | feature + error | control | total |")
    print("|---|---|---|---|---|")
    for w, h in ((320, 240), (640, 512)):
        t = stage_times(w, h, args.repeats)
        stages[f"{w}x{h}"] = sum(t.values())
        print(f"| {w}x{h} | {t['render']:.3f} | {t['feature']:.3f} | {t['control']:.3f} | "
              f"{sum(t.values()):.3f} |")
    table = [{"table": "visp scenario", "image": "320x240", "dof": 6, "workers": 1, **r} for r in rows]
    table += [{"table": "stage times", "image": k, "dof": 6, "workers": 1, "ms_per_iteration": v}
              for k, v in stages.items()]
    parts = []
    if rows:
        zn = rows[1]
        parts.append(f"ZN + LM: {zn['iterations']} iterations at {zn['ms_per_iteration']:.2f} ms")
    if ref is not None:
        parts.append(f"ViSP: {ref['iterations']} iterations at {ref['ms_per_iteration']:.1f} ms "
                     f"({ref['ms_per_iteration'] / rows[1]['ms_per_iteration']:.1f}x per iteration)")
    elif rows:
        parts.append("ViSP not installed here")
    summary = (", ".join(parts) + " (both 320×240, 6 DoF, one process); " if parts else "") + \
        "; ".join(f"{k.replace('x', '×')} iteration {v:.2f} ms" for k, v in stages.items())
    save("bench_servo", table, summary=summary,
         what="ViSP's photometric-servoing scenario (Klimt, 6 DoF, to 0.5 mm / 0.5 mrad), ViSP 3.5 run "
              "in the same command; ms per iteration by stage",
         meta={"repeats": args.repeats})


if __name__ == "__main__":
    main()
