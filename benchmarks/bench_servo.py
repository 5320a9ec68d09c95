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
3. The field profile's servo against plain ZN (``--profiles``): Klimt at 160x120, 320x240 and 640x480
   (f = 435, 870, 1740 px: the same 0.37 x 0.28 m view 1 m above the print), 6 DoF, from one start
   5 cm and 2.9° off (``START``); both tasks judged by the same evaluation criteria (0.5 mm, 0.5 mrad)
   in the same process. ZN: Gauss-Newton on the thesis' feature. Field: the field profile's method and
   rate keys (pyramid MIND, 4 levels, the finest at most 320 px wide, the bootstrap; its CFOG final
   registration, which acts only on the navigability criterion, every shift on the level at most
   160 px wide and its peak refined on the finest level, is timed as one call on the converged
   image, cold, and counted in the whole task; its desired image's half is made with the target, as
   the navigation makes an element's (servo.prepare_registrations, in the interaction matrix's
   time), and the whole task is also given with that half made at the end), twice: with the plan's
   hop (START, as the navigation and the planner decide the bootstrap and its yaw and scale search
   from it) and with the hop unknown (the bootstrap and its search always: a first element). Per
   size: iterations, ms per iteration, the whole task (the median of TASK_RUNS runs, the servos'
   runs in turn; each registration the median of CALL_RUNS cold calls), the interaction matrix (the
   target, made once per element), the stages of one finest-level iteration (render, feature +
   error, solve), the bootstrap (translation; with yaw and scale) and the final registration, and
   the frames per second a navigation at that rate sustains.
"""

from __future__ import annotations

import argparse
import dataclasses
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


# part 3's start in the desired camera's frame: 5 cm along the optical axis and 2.9° of yaw (plain ZN
# with Gauss-Newton in 6 DoF leaves the print from 5 mm of lateral offset on this scene: the columns
# of vx and wy, vy and wx, nearly coincide for a plane seen 1 m away)
START = (0.0, 0.0, 0.05, 0.0, 0.0, 0.05)


TASK_RUNS = 15  # runs of each task in part 3 (the median one is reported: a 320 x 240 ZN task is ~10 ms)
CALL_RUNS = 7  # cold calls of each registration in part 3 (their median is reported)


def _median_ms(fn, repeats: int) -> float:
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return 1e3 * statistics.median(out)


def field_settings(base: dict, start: np.ndarray, goal: np.ndarray, cam: Camera, hop_known: bool
                   ) -> ServoSettings:
    """The field profile's servo (its method and rate keys); with ``hop_known``, the bootstrap and its
    search as a plan's hop decides them (servo.hop_settings: what the navigation and the planner do),
    else both on (an element whose start is unknown)."""
    from servonav.profiles import FIELD_METHOD, FIELD_RATE
    from servonav.servo import hop_settings

    method = {key: v for (table, key), v in (FIELD_METHOD | FIELD_RATE).items() if table == "servo"}
    st = ServoSettings.make(**base, **method | {"feature": FeatureSpec(method["feature"])})
    # the camera 1 m above the print: the depth is its height; no gate (the bench's own criteria)
    return hop_settings(st, start if hop_known else None, goal, cam.fx, float(goal[2, 3]), None)


def field_against_zn(width: int, height: int, repeats: int) -> list[dict]:
    """Part 3 of the module doc at one image size: the ZN row and the field rows."""
    from servonav.registration import clear_reference_cache
    from servonav.servo import bootstrap_twist, final_registration_twist, prepare_registrations

    f = 1740.0 * width / 640
    cam = Camera(width, height, f, f)
    scene = PlanarScene(read_texture(KLIMT)[0], (0.6, 0.43))
    view = lambda M: render(scene, cam, M)  # noqa: E731
    goal = pose_to_matrix([0, 0, 1, np.pi, 0, 0])
    start = goal @ pose_to_matrix(START)
    base = dict(dof=6, gain=1.0, eps_d=5e-4, eps_o=5e-4, eps_t=1500, patience=10_000)
    runs = (("zn", "zn", ServoSettings.make(**base, feature=FeatureSpec("zn"))),
            ("field", "field, the plan's hop", field_settings(base, start, goal, cam, True)),
            ("field", "field, hop unknown", field_settings(base, start, goal, cam, False)))
    out = []
    img, mask = view(start)
    targets, made_ms = [], []
    for _, _, st in runs:  # as the navigation makes an element's target (memory_targets)
        t0 = time.perf_counter()
        targets.append(prepare_registrations(make_target(st, cam, *view(goal), goal), st))
        made_ms.append(1e3 * (time.perf_counter() - t0))
    # each servo's task from the same start, TASK_RUNS times, the servos in turn (a machine whose speed
    # drifts: ZN and the field timed over the same seconds); each its median run
    tasks: list[list] = [[] for _ in runs]
    for _ in range(TASK_RUNS):
        for (_, _, st), target, done in zip(runs, targets, tasks, strict=True):
            clear_reference_cache()  # each run cold, as an element's first task is
            robot = KinematicRobot(view, start)
            done.append(positioning_task(robot, target, st, "evaluation", goal, robot.true_pose, log=False))
    for (profile, name, st), target, target_ms, done in zip(runs, targets, made_ms, tasks, strict=True):
        r = sorted(done, key=lambda t: t.seconds)[len(done) // 2]
        law = target.law(st)
        e, _ = current_error(target, img, mask)
        row = {"table": "field against zn", "image": f"{width}x{height}", "dof": 6, "workers": 1,
               "who": name, "profile": profile, "converged": r.converged, "iterations": r.iterations,
               "ms_per_iteration": r.ms_per_iteration, "task_s": r.seconds,
               "position_error_m": r.position_error, "target_ms": target_ms,
               "render_ms": _median_ms(lambda: view(start), repeats),
               "feature_ms": _median_ms(lambda t=target: current_error(t, img, mask), repeats),
               "control_ms": _median_ms(lambda lw=law, e=e: lw.velocity(e, None), repeats),
               "finest_px": (f"{target.levels[-1].mapping.camera(cam).width}" if target.mapping
                             else str(width)),
               "bootstrap_run": bool(st.bootstrap), "bootstrap_similarity": bool(
                   st.bootstrap and st.bootstrap_similarity and 5 in st.dof)}
        row["finest_iteration_ms"] = row["render_ms"] + row["feature_ms"] + row["control_ms"]
        if profile == "field":  # each registration cold (the process's spectra not kept)
            def cold(fn) -> float:
                def call() -> None:
                    clear_reference_cache()
                    fn()
                return _median_ms(call, CALL_RUNS)

            row["bootstrap_ms"] = cold(lambda t=target, s=st: bootstrap_twist(
                t, (img, mask), dataclasses.replace(s, bootstrap_similarity=False)))
            row["similarity_bootstrap_ms"] = cold(lambda t=target, s=st: bootstrap_twist(
                t, (img, mask), dataclasses.replace(s, bootstrap_similarity=True)))
            near = view(r.final_wMc if r.final_wMc is not None else goal)
            row["final_registration_ms"] = cold(
                lambda t=target, s=st, n=near: final_registration_twist(t, n, s))
            # the same target unprepared (a copy keeps none of it): the desired image's half at the end
            bare = dataclasses.replace(target)
            row["final_registration_unprepared_ms"] = cold(
                lambda t=bare, s=st, n=near: final_registration_twist(t, n, s))
        row["frames_per_s"] = 1e3 / max(r.ms_per_iteration, 1e-9)
        out.append(row)
    zn = out[0]
    for fd in out[1:]:
        fd["per_iteration_vs_zn"] = fd["ms_per_iteration"] / zn["ms_per_iteration"]
        fd["finest_iteration_vs_zn"] = fd["finest_iteration_ms"] / zn["finest_iteration_ms"]
        fd["task_vs_zn"] = (fd["task_s"] + 1e-3 * fd["final_registration_ms"]) / zn["task_s"]
        fd["task_unprepared_vs_zn"] = (fd["task_s"] + 1e-3 * fd["final_registration_unprepared_ms"]
                                       ) / zn["task_s"]
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=50)
    ap.add_argument("--no-visp", action="store_true")
    ap.add_argument("--profiles", action="store_true", help="part 3 only: the field servo against ZN")
    args = ap.parse_args()
    if args.profiles:
        return profiles_table(args.repeats)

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


def profiles_table(repeats: int) -> None:
    """Part 3: print and save ``results/bench_servo_profiles.json``."""
    if not KLIMT.is_file():
        print(f"skipped: {KLIMT} not found (`apt-get install visp-images-data`)")
        return
    print("## The field servo against plain ZN (Klimt, 6 DoF, start 5 cm and 2.9° off, one process)\n")
    print("| image | servo | finest level px | converged | iterations | ms/iteration | task s | interaction "
          "matrix ms | render ms | feature + error ms | solve ms | bootstrap ms (run) | yaw/scale "
          "bootstrap ms | final registration ms (reference half made at the end) | frames/s |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    rows = []
    nan = float("nan")
    for w, h in ((160, 120), (320, 240), (640, 480)):
        for r in field_against_zn(w, h, repeats):
            rows.append(r)
            run = "" if r["profile"] == "zn" else (" (yes)" if r["bootstrap_run"] else " (no)")
            print(f"| {r['image']} | {r['who']} | {r['finest_px']} | {r['converged']} | {r['iterations']} | "
                  f"{r['ms_per_iteration']:.2f} | {r['task_s']:.3f} | {r['target_ms']:.0f} | "
                  f"{r['render_ms']:.2f} | {r['feature_ms']:.2f} | {r['control_ms']:.2f} | "
                  f"{r.get('bootstrap_ms', nan):.0f}{run} | {r.get('similarity_bootstrap_ms', nan):.0f} | "
                  f"{r.get('final_registration_ms', nan):.0f} "
                  f"({r.get('final_registration_unprepared_ms', nan):.0f}) | {r['frames_per_s']:.0f} |",
                  flush=True)
    zn = {r["image"]: r for r in rows if r["who"] == "zn"}
    parts = [f"{r['image'].replace('x', '×')} {r['who']}: {r['ms_per_iteration']:.1f} ms per iteration "
             f"({r['per_iteration_vs_zn']:.2f}x ZN's {zn[r['image']]['ms_per_iteration']:.1f}; an iteration "
             f"on the finest level {r['finest_iteration_vs_zn']:.2f}x), whole task with the final "
             f"registration {r['task_vs_zn']:.2f}x ZN's ({r['iterations']} against "
             f"{zn[r['image']]['iterations']} iterations; {r['task_unprepared_vs_zn']:.2f}x with the "
             f"target's reference half made at the end)" for r in rows if r["profile"] == "field"]
    summary = "; ".join(parts)
    print(f"\n{summary}")
    save("bench_servo_profiles", rows, summary=summary + " (6 DoF, one process)",
         what="the field profile's servo (pyramid MIND, 4 levels, the finest at most 320 px wide, the "
              "bootstrap as the plan's hop decides or always, CFOG final registration) against plain ZN on "
              "ViSP's Klimt scene at 160×120, 320×240 and 640×480, per iteration, per stage and to converge",
         meta={"repeats": repeats, "start_offset": list(START)})


if __name__ == "__main__":
    main()
