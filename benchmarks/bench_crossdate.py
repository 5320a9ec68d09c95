"""Navigation on real imagery from another date: the NAIP 2009 orthophoto as the model, each later
summer as the world, for four positioning methods.

Methods (all in the one servo loop, 2 DoF, Gauss-Newton): plain ZN; GZN (σ = 1 px); 4-level
pyramid ZN (``[servo] levels = 4``); bootstrap + pyramid (``bootstrap = true``, ``levels = 4``);
pyramid MIND (``feature = "mind"``, ``levels = 4``, and 3); bootstrap + pyramid MIND (the bootstrap's
search then on MIND's correlation); the same with the final registration (``final_registration =
"cfog"``: when the task ends on ‖u‖ < ε_v, one CFOG registration of at most 5 px moves the robot;
planning is unchanged, so its missions navigate bootstrap + pyramid MIND's plans).

Scene as benchmarks/bench_outdated.py (b): 160 x 120 camera, f = 75 px, 250 m above the 5 m GSD
NAIP tiles: a 533 x 400 m view at 3.3 m per image pixel. Success = final error within 2 ground
pixels (2 x 3.3 m) of the goal.

(a) Single tasks: seeded goals, starts at a fraction of the view's smaller side (400 m) in a seeded
    direction; the robot renders the world, the target is rendered from the model (hybrid
    configuration); the task ends on ‖u‖ < ε_v (no ground truth).
(b) Chains: memory images rendered from the model every ``spacing`` (a fraction of the view's
    smaller side) along seeded polylines, navigated by the navigation stage (thesis ‖u‖ < ε_v
    switching, lost check on); reached, lost, false completion (completed but not at the end).
(c) Missions (unless ``--no-missions``): bench_outdated's NAIP mission with goals ``--half`` x 2 apart,
    and ``--segments`` - 1 seeded goal pairs as far apart elsewhere on the scene, planned on the model
    with each method's law (virtual domain; and with ``planning.domain_ratio`` = RATIO for ZN and
    pyramid MIND), navigated in each world; the final-registration method also in 4 DoF (vx, vy, vz,
    wz) and 6 DoF at domain_ratio RATIO, in 4 DoF without the navigation's altitude check and in 6 DoF
    without its attitude hold, and in 6 DoF from a start rolled by TILTED_DEG, with the robot's
    odometry only and with an IMU (the attitude hold's two sources of gravity); in 4 and 6 DoF with
    an altimeter (ALT_M, σ), and in 6 DoF with an IMU and an altimeter (the altitude hold).
(d) What the data allows: where the ZN, MIND and CFOG costs of the world against the model's goal
    image are least, within ±20 m of the goal (the years' content registration and changes put it
    there); and where the model's view of the goal sits in the world over PLACE_WIDE times the view
    each way (the CFOG cost's minimum, refined between grid points: the two tiles' relative
    registration there), and the single tasks' ends measured from that place; and where the final
    registration (CFOG over every shift) of the world's view against the model's goal image puts the
    goal, seen from the goal itself and from 4 places LOOK of the view away (the recommended method's
    own ceiling, and whether moving to look again would help).
(e) 4 DoF (vx, vy, vz, wz) and 6 DoF: hybrid single tasks from 40 m away, 20 m higher, up to ±10°
    of yaw (and ±3° of roll and pitch); bootstrap + pyramid MIND also with the gate at psr 3; in 6
    DoF the final-registration method also on a robot with an IMU (gravity to 0.2°, σ per axis) and
    the task's attitude hold (servo.level_twist); in 4 DoF on a robot with an altimeter (ALT_M, σ)
    and in 6 DoF with both, and the task's altitude hold (servo.altitude_hold).
(f) The ViSP scenario of bench_servo (6 DoF): iterations of GN beside its coarse-to-fine and bootstrap
    variants.

    python benchmarks/bench_crossdate.py [--years 2010,2015,2020] [--tasks 6] [--paths 2] [--no-missions]
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _results import save  # noqa: E402
from bench_outdated import NAIP, NAIP_FX, NAIP_SCALE, naip_mission  # noqa: E402

from servonav.camera import Camera  # noqa: E402
from servonav.features import FeatureSpec  # noqa: E402
from servonav.geometry import matrix_to_pose, nadir, pose_to_matrix  # noqa: E402
from servonav.lost import lost_targets, place_floors  # noqa: E402
from servonav.memory import SensoryMemory, camera_sensor, feature_info  # noqa: E402
from servonav.mission import load_mission  # noqa: E402
from servonav.navigation import hybrid_servo_navigation  # noqa: E402
from servonav.pns import (
    navigate_mission,  # noqa: E402
    plan_mission,  # noqa: E402
)
from servonav.registration import _vertex, similarity_displacement, similarity_registration  # noqa: E402
from servonav.render import render  # noqa: E402
from servonav.servo import (  # noqa: E402
    FINAL_REGISTRATION_SIGMA,
    LEVEL_PX,
    current_error,
    make_target,
    positioning_task,
)
from servonav.worlds.kinematic import KinematicRobot  # noqa: E402

YEARS = "2010,2012,2014,2015,2016,2017,2018,2019,2020"
METHODS = {
    "ZN": {"feature": FeatureSpec("zn")},
    "GZN": {"feature": FeatureSpec("gzn", 1.0)},
    "pyramid ZN": {"feature": FeatureSpec("zn"), "levels": 4},
    "bootstrap + pyramid": {"feature": FeatureSpec("zn"), "levels": 4, "bootstrap": True},
    "pyramid MIND": {"feature": FeatureSpec("mind", 1.0), "levels": 4},
    "pyramid MIND (3 levels)": {"feature": FeatureSpec("mind", 1.0), "levels": 3},
    "bootstrap + pyramid MIND": {"feature": FeatureSpec("mind", 1.0), "levels": 4, "bootstrap": True},
}
BOOT = "bootstrap + pyramid MIND"
FINAL = f"{BOOT} + final registration"
METHODS[FINAL] = METHODS[BOOT] | {"final_registration": "cfog"}
NO_LOST = "pyramid MIND (3 levels)"  # its chains are navigated with the lost check off too
# Missions are also planned with d_min = RATIO x the virtual one (planning.domain_ratio): the single
# tasks (a) show the cross-date basin at about a quarter of the view, about half the virtual d_min.
RATIO, RATIO_METHODS = 0.5, ("ZN", "pyramid MIND", BOOT, FINAL)
RATIO_LABEL = f"domain_ratio {RATIO}"
# Single tasks only, variants of bootstrap + pyramid MIND: without each of the bootstrap's two rules
# ("coarse levels after it" lets the coarse levels run after an applied bootstrap, where the rule is
# the finest level only; "bootstrap_psr 3" lowers the gate below its default 4, the 95th percentile
# between unrelated views), and with a quarter of bench_outdated's ε_v (the task stops later).
EPS_V_TIGHT = 0.0002 * NAIP_SCALE / 4  # m/s
TIGHT = f"eps_v {EPS_V_TIGHT:g} m/s"
PSR3 = f"{BOOT}, bootstrap_psr 3"  # (a), and (e): the 4-DoF failures are mostly refused bootstraps
# And the final registration without its restart (a shift beyond final_registration_px refused).
NO_RESTART = f"{FINAL}, no restart"
ABLATIONS = {f"{BOOT}, coarse levels after it": {}, PSR3: {"bootstrap_psr": 3.0},
             f"{BOOT}, {TIGHT}": {"eps_v": EPS_V_TIGHT},
             NO_RESTART: {"final_registration": "cfog", "final_registration_restart": False}}
CEILING = ("zn", "mind", "cfog")  # (d): the features whose cost minimum is located
PLACE_WIDE = 3  # (d): and where the goal view sits over this many times the view each way (CFOG)
LOOK = 0.125  # (d): the final registration also seen from 4 places this fraction of the view away
FOUR_DOF = ("ZN", "pyramid MIND", BOOT, FINAL)  # (e), in 4 and 6 DoF, and PSR3
DOF = {4: (0, 1, 2, 5), 6: (0, 1, 2, 3, 4, 5)}
NO_ALTITUDE = f"{FINAL}, {RATIO_LABEL}, 4 DoF, no altitude check"  # missions (c): the navigation's check off
NO_LEVEL = f"{FINAL}, {RATIO_LABEL}, 6 DoF, no attitude hold"  # missions (c): the navigation's hold off
# missions (c), 6 DoF: the robot starts rolled by TILTED_DEG, with its odometry only (the hold takes the
# start to be in the memory's attitude) and with an IMU
TILTED_DEG = 2.0
TILTED = f"{FINAL}, {RATIO_LABEL}, 6 DoF, start {TILTED_DEG:g}° rolled"
IMU_DEG = 0.2  # (c) and (e), 6 DoF: a robot whose IMU reads gravity to this σ per axis (degrees)
TILTED_IMU = f"{TILTED}, IMU ({IMU_DEG:g}°)"
IMU_HOLD = f"{FINAL}, IMU ({IMU_DEG:g}°) attitude hold"  # (e): and the task's attitude hold
# (c) and (e), 4 and 6 DoF: a robot whose altimeter reads the height to this σ (metres): the altitude hold
ALT_M = 0.5
ALTIMETER = f"altimeter ({ALT_M:g} m)"
ALT4 = f"{FINAL}, {RATIO_LABEL}, 4 DoF, {ALTIMETER}"
ALT6 = f"{FINAL}, {RATIO_LABEL}, 6 DoF, {ALTIMETER}"
IMU_ALT6 = f"{FINAL}, {RATIO_LABEL}, 6 DoF, IMU ({IMU_DEG:g}°) + {ALTIMETER}"
ALT_HOLD = f"{FINAL}, {ALTIMETER} altitude hold"  # (e), 4 DoF
IMU_ALT_HOLD = f"{FINAL}, IMU ({IMU_DEG:g}°) + {ALTIMETER} holds"  # (e), 6 DoF
# servo settings a plan does not depend on
RUN_TIME = ("final_registration", "final_registration_px", "final_registration_restart")


def world_files(years: list[str]) -> tuple[Path | None, dict[str, Path]]:
    tifs = sorted(NAIP.glob("*.tif")) if NAIP.is_dir() else []
    model = next((t for t in tifs if "_2009" in t.stem), None)
    worlds = {y: t for y in years for t in tifs if f"_{y}" in t.stem}
    return model, worlds


def random_goals(scene, view: tuple[float, float], margin: float, n: int, rng) -> list[np.ndarray]:
    """``n`` nadir poses whose view, moved by up to ``margin`` metres, stays on the scene."""
    w, h = scene.size_m
    hx, hy = w / 2 - view[0] / 2 - margin, h / 2 - view[1] / 2 - margin
    return [nadir(float(rng.uniform(-hx, hx)), float(rng.uniform(-hy, hy)), 0.25 * NAIP_SCALE)
            for _ in range(n)]


def hybrid_task(m, settings, goal: np.ndarray, start: np.ndarray, imu: float | None = None, seed: int = 0,
                altimeter: float | None = None, coarse_after_bootstrap: bool = False):
    """One hybrid task: the target rendered from the model at ``goal``, the robot in the world from
    ``start``, to the navigability criterion; with ``imu`` (its σ, rad) or ``altimeter`` (σ, m) the
    robot has an IMU or an altimeter and the task the attitude and altitude holds; with
    ``coarse_after_bootstrap`` an applied bootstrap leaves the coarse levels to run (an ablation)."""
    cam = m.camera
    target = make_target(settings, cam, *render(m.scene, cam, goal), goal)
    robot = KinematicRobot(lambda M: render(m.world_scene, cam, M), start, imu=imu, imu_seed=seed,
                           altimeter=altimeter)
    return positioning_task(robot, target, settings, "navigability", goal, robot.true_pose, log=False,
                            level_px=None if imu is None and altimeter is None else LEVEL_PX,
                            coarse_after_bootstrap=coarse_after_bootstrap)


def single_tasks(m, settings, offsets: list[float], n: int, seed: int, coarse_after_bootstrap: bool = False
                 ) -> dict[float, dict]:
    """Success rate (final error < 2 ground pixels) of hybrid tasks from each offset (metres)."""
    cam, z = m.camera, 0.25 * NAIP_SCALE
    view = cam.ground_footprint(z)
    tol = 2 * z / cam.fx
    out = {}
    for off in offsets:
        rng = np.random.default_rng(seed)
        errs, ends, iters, secs, refused = [], [], 0, 0.0, 0
        for goal in random_goals(m.scene, view, off, n, rng):
            a = rng.uniform(0, 2 * np.pi)
            start = goal.copy()
            start[:2, 3] += off * np.array([np.cos(a), np.sin(a)])
            r = hybrid_task(m, settings, goal, start, coarse_after_bootstrap=coarse_after_bootstrap)
            errs.append(r.position_error)
            ends.append([float(v) for v in r.final_wMc[:2, 3] - goal[:2, 3]])
            iters += r.iterations
            secs += r.seconds
            refused += bool(r.bootstrap is not None and not r.bootstrap.get("applied"))
        errs = np.asarray(errs)
        out[off] = {"success": float(np.mean(errs < tol)), "success_3px": float(np.mean(errs < 1.5 * tol)),
                    "median_error_m": float(np.median(errs)),
                    "ms": 1e3 * secs / max(iters, 1), "bootstrap_refused": refused, "tasks": n,
                    "ends_m": ends}
    return out


def quarter_goals(m, n: int, seed: int) -> list[np.ndarray]:
    """The goals of :func:`single_tasks` from a quarter of the view with ``seed`` (random_goals draws
    every goal before the tasks draw their directions, so these are the same poses)."""
    cam, z = m.camera, 0.25 * NAIP_SCALE
    return random_goals(m.scene, cam.ground_footprint(z), 0.25 * 120 * z / cam.fx, n,
                        np.random.default_rng(seed))


def ceiling(m, spec: FeatureSpec, n: int, seed: int, reach: float = 20.0, step: float = 2.0,
            wide: int = 1) -> list[tuple[float, float]]:
    """What the data allows: for the single tasks' goals, where (dx, dy, m from the goal) the
    feature's cost of the world against the model's goal image is least over a ``reach`` x
    ``reach`` grid (``step`` m) of positions around it. The two years' content registration and the
    changes between them put it there; no method that minimises this cost ends nearer.

    With ``wide`` > 1 the images are ``wide`` times the camera's each way (the same focal length and
    height) and the minimum is refined between grid points by a parabola each way: where the
    model's view of the goal sits in the world over an area ``wide``² times the camera's, i.e. the
    two tiles' relative registration there (NAIP's own accuracy: 6 m at 95 % per product), which a
    single view's content changes barely move."""
    cam = m.camera
    st = dataclasses.replace(m.settings, feature=spec, levels=1)
    grid = np.arange(-reach, reach + step / 2, step)
    shot = cam if wide == 1 else Camera(cam.width * wide, cam.height * wide, cam.fx, cam.fy)
    out = []
    for goal in quarter_goals(m, n, seed):
        target = make_target(st, shot, *render(m.scene, shot, goal), goal)
        costs = np.empty((grid.size, grid.size))
        for i, dy in enumerate(grid):
            for j, dx in enumerate(grid):
                M = goal.copy()
                M[:2, 3] += (dx, dy)
                e, common = current_error(target, *render(m.world_scene, shot, M))
                costs[i, j] = float(np.dot(e, e)) / max(int(common.sum()), 1)
        i, j = np.unravel_index(int(np.argmin(costs)), costs.shape)
        dx, dy = float(grid[j]), float(grid[i])
        if wide > 1:  # between grid points: the parabola's vertex each way
            if 0 < j < grid.size - 1:
                dx += step * _vertex(-costs[i, j - 1], -costs[i, j], -costs[i, j + 1])
            if 0 < i < grid.size - 1:
                dy += step * _vertex(-costs[i - 1, j], -costs[i, j], -costs[i + 1, j])
        out.append((dx, dy))
    return out


def registration_ceiling(m, n: int, seed: int, look: float = LOOK) -> list[list[tuple[float, float]]]:
    """What the final registration's own estimate allows: for the single tasks' goals, where (dx, dy,
    m from the goal's coordinates) the final registration (CFOG over every shift, as the servo's
    ``final_registration = "cfog"``) of the world's view against the model's goal image puts the
    goal, seen from the goal itself (first) and from 4 places ``look`` x the view away along the
    image axes. A task that ends on that registration ends no nearer than its estimate from the
    goal; a robot that moved and looked again would gain where the looks' errors are independent
    (their correlation says whether they are)."""
    cam, z = m.camera, 0.25 * NAIP_SCALE
    view = cam.ground_footprint(z)
    spec = FeatureSpec("cfog", FINAL_REGISTRATION_SIGMA)
    center = (float(cam.cx), float(cam.cy))
    steps = [(0.0, 0.0)] + [(sx * look * view[0], sy * look * view[1])
                            for sx, sy in ((1, 0), (-1, 0), (0, 1), (0, -1))]

    def seen(scene, M):  # the camera's image at M, NaN where it has no data
        img, mask = render(scene, cam, M)
        return np.where(mask, img, np.nan).astype(np.float32)

    out = []
    for goal in quarter_goals(m, n, seed):
        desired = seen(m.scene, goal)
        ests = []
        for dx, dy in steps:
            M = goal.copy()
            M[:2, 3] += (dx, dy)
            sim = similarity_registration(desired, seen(m.world_scene, M), center, spec=spec)
            est = M @ similarity_displacement(sim, cam, z)  # where the registration puts the goal
            ests.append((float(est[0, 3] - goal[0, 3]), float(est[1, 3] - goal[1, 3])))
        out.append(ests)
    return out


def data_limited(rows: list[dict], method: str, feature: str, tol: float) -> tuple[int, int] | None:
    """Of ``method``'s single tasks from a quarter of the view (whose goals are the ceiling's) that end
    beyond ``tol`` of the goal: how many, and how many of them end within ``tol`` of where the
    ``feature``'s cost is least (:func:`ceiling`), i.e. on the data's own content minimum."""
    minima = {r["year"]: r["minima_m"] for r in rows if r["part"] == "ceiling" and r["feature"] == feature}
    fails = near = 0
    for r in rows:
        if r["part"] != "single" or r["method"] != method or r["offset_fraction"] != 0.25:
            continue
        if r["year"] not in minima:
            return None
        for end, low in zip(r["ends_m"], minima[r["year"]], strict=True):
            if np.hypot(*end) >= tol:
                fails += 1
                near += bool(np.hypot(end[0] - low[0], end[1] - low[1]) < tol)
    return fails, near


def registration_summary(looks: list, tol: float) -> tuple[float, float, float]:
    """Of :func:`registration_ceiling`'s estimates: the share within ``tol`` from the goal itself, of
    the median of all looks, and the correlation of the other looks' errors (x and y) with the goal's
    (over the estimates within 3 ``tol``: a far peak is another question)."""
    e = np.asarray(looks, float)  # (goals, looks, 2)
    at = float(np.mean(np.hypot(*e[:, 0].T) < tol))
    med = float(np.mean(np.hypot(*np.median(e, axis=1).T) < tol))
    near = np.hypot(e[..., 0], e[..., 1]) < 3 * tol
    pairs = [(e[g, 0, k], e[g, j, k]) for g in range(len(e)) for j in range(1, e.shape[1]) for k in (0, 1)
             if near[g, 0] and near[g, j]]
    corr = float(np.corrcoef(np.asarray(pairs).T)[0, 1]) if len(pairs) > 2 else float("nan")
    return at, med, corr


def polyline(start_xy, heading: float, spacing: float, hops: int, rng) -> list[np.ndarray]:
    """Positions every ``spacing`` m along a path that turns by up to ±30° at each hop."""
    p = np.asarray(start_xy, float)
    out = [p.copy()]
    for _ in range(hops):
        heading += rng.uniform(-np.pi / 6, np.pi / 6)
        p = p + spacing * np.array([np.cos(heading), np.sin(heading)])
        out.append(p.copy())
    return out


def chains(m, settings, spacing: float, length: float, paths: int, seed: int,
           lost_check: bool = True) -> list[dict]:
    """Memories rendered from the model along seeded paths, navigated in the world (with the lost
    check, or without it: then a robot in a false minimum completes)."""
    cam, z = m.camera, 0.25 * NAIP_SCALE
    view = cam.ground_footprint(z)
    tol = 2 * z / cam.fx
    hops = max(1, round(length / spacing))
    rows = []
    rng = np.random.default_rng(seed)
    w, h = m.scene.size_m
    for _ in range(paths):
        # A path that stays on the scene: start near the centre, head anywhere.
        for _try in range(50):
            xy = rng.uniform(-0.25, 0.25, 2) * np.array([w, h])
            pts = polyline(xy, float(rng.uniform(0, 2 * np.pi)), spacing, hops, rng)
            if all(abs(p[0]) < w / 2 - view[0] and abs(p[1]) < h / 2 - view[1] for p in pts):
                break
        poses = [nadir(p[0], p[1], z) for p in pts]
        images = [render(m.scene, cam, M)[0] for M in poses]
        memory = SensoryMemory([matrix_to_pose(M) for M in poses], images, camera_sensor(cam),
                               feature_info(settings.feature))
        lost_target = lost_targets(memory, cam, settings)  # the place test's floors, as planning does
        memory.lost_floors = place_floors(memory, lost_target, lambda M: render(m.scene, cam, M), cam)
        robot = KinematicRobot(lambda M: render(m.world_scene, cam, M), poses[0])
        res = hybrid_servo_navigation(robot, memory, cam, settings, truth=robot.true_pose,
                                      goal_wMc=poses[-1], max_iterations=settings.eps_t * len(poses),
                                      **({} if lost_check else {"lost_ratio": None}))
        err = res.final_position_error
        rows.append({"completed": res.completed, "reached": bool(res.completed and err < tol),
                     "lost": "lost" in res.reason, "false_completion": bool(res.completed and err >= tol),
                     "elements": len(poses), "followed": res.memory_updates, "final_error_m": err,
                     "ms": 1e3 * res.seconds / max(res.iterations, 1), "reason": res.reason})
    return rows


def segments(n: int, half: float, seed: int = 7) -> list[tuple[tuple[float, float], tuple[float, float]]]:
    """Goal pairs ``2 half`` apart: bench_outdated's (along x through the centre), then ``n - 1``
    seeded ones anywhere on the NAIP scene (centre within ±1200 x ±900 m, any heading)."""
    out = [((-half, 0.0), (half, 0.0))]
    rng = np.random.default_rng(seed)
    while len(out) < n:
        c = rng.uniform((-1200, -900), (1200, 900))
        a = rng.uniform(0, 2 * np.pi)
        d = half * np.array([np.cos(a), np.sin(a)])
        out.append((tuple(c - d), tuple(c + d)))
    return out


def segment_mission(base: Path, a: tuple[float, float], b: tuple[float, float], planning: dict,
                    start_roll_deg: float = 0.0, world: dict | None = None) -> Path:
    """bench_outdated's NAIP mission file with its goals at ``a`` -> ``b`` (start 3 m, 2 m off ``a``,
    as there, rolled by ``start_roll_deg``) and ``planning`` and ``world`` keys added."""
    z = 0.25 * NAIP_SCALE
    text = base.read_text()
    head, _, _ = text.partition("[[goals]]")
    extra = "".join(f"{k} = {v}\n" for k, v in planning.items())
    head = head.replace("[planning]\n", "[planning]\n" + extra)
    head = head.replace("[world]\n", "[world]\n" + "".join(f"{k} = {v}\n" for k, v in (world or {}).items()))
    pose = "pose = [{:.3f}, {:.3f}, " + f"{z}, {{:.12f}}, 0.0, 0.0]\n"
    body = ("[[goals]]\n" + pose.format(*a, np.pi) + "[[goals]]\n" + pose.format(*b, np.pi)
            + "[start]\n" + pose.format(a[0] + 3.0, a[1] + 2.0, np.pi + np.deg2rad(start_roll_deg)))
    tag = abs(hash((a, b, tuple(planning.items()), start_roll_deg, tuple((world or {}).items()))))
    out = base.with_name(f"{base.stem}_{tag}.toml")
    out.write_text(head + body)
    return out


def missions(model: Path, worlds: dict[str, Path], tmp: Path, half: float, methods, n_segments: int,
             scale: int = 1) -> list[dict]:
    """Plan each goal pair on the model with each method's law; navigate it in every world (the camera
    ``scale`` times bench_outdated's pixels each way, the same view)."""
    rows = []
    first = next(iter(worlds.values()))
    cache: dict[tuple, tuple] = {}  # a method that differs only at run time navigates the same plan
    for name, kw in methods.items():
        kw = dict(kw)
        planning, navigation = kw.pop("planning", {}), kw.pop("navigation", {})
        roll, world_keys = kw.pop("start_roll_deg", 0.0), kw.pop("world", {})  # navigation only
        for seg, (a, b) in enumerate(segments(n_segments, half)):
            m = load_mission(segment_mission(naip_mission(tmp, model, first, half, scale), a, b, planning))
            m.settings = dataclasses.replace(m.settings, **kw)
            key = (seg, m.digest(), repr(dataclasses.replace(
                m.settings, **{k: getattr(type(m.settings)(), k) for k in RUN_TIME})))
            if key not in cache:
                t0 = time.perf_counter()
                cache[key] = (*plan_mission(m), time.perf_counter() - t0)
            plan, memory, plan_s = cache[key]
            print(f"  {name}, goals {seg}: plan {plan_s:.0f} s, d_min {plan.d_min:.1f} m, "
                  f"{len(memory) if memory else 0} images, {plan.to_json()['edges_rejected']} edges "
                  f"rejected", flush=True)
            for year, world in worlds.items():
                wm = load_mission(segment_mission(naip_mission(tmp, model, world, half, scale), a, b,
                                                  planning, roll, world_keys))
                wm.settings = m.settings
                if memory is None:
                    rows.append({"method": name, "segment": seg, "year": year, "planned": False,
                                 "reason": plan.reason})
                    continue
                t1 = time.perf_counter()
                res, _ = navigate_mission(wm, memory, **navigation)
                err = res.final_position_error
                off = res.final_wMc[:3, 3] - wm.goals[-1][:3, 3]  # horizontally and vertically
                tol = 2 * 0.25 * NAIP_SCALE / wm.camera.fx
                rows.append({"method": name, "segment": seg, "year": year, "planned": True,
                             "image": list(wm.camera.shape[::-1]), "d_min_m": plan.d_min,
                             "images": len(memory),
                             "edges_rejected": plan.to_json()["edges_rejected"],
                             "plan_s": plan_s, "completed": res.completed, "reached_2px": bool(err < tol),
                             "false_completion": bool(res.completed and err >= tol),
                             "lost": "lost" in res.reason, "final_error_m": err,
                             "final_error_xy_m": float(np.hypot(off[0], off[1])),
                             "final_error_z_m": float(off[2]),
                             "ms": 1e3 * (time.perf_counter() - t1) / max(res.iterations, 1),
                             "reason": res.reason})
                r = rows[-1]
                print(f"| {name} | {seg} | {year} | {'yes' if r['reached_2px'] else 'no'} | {err:.1f} m | "
                      f"{'lost' if r['lost'] else ''} | {r['ms']:.2f} | {res.reason[:60]} |", flush=True)
    return rows


def dof_tasks(m, settings, n: int, seed: int, dof: tuple[int, ...], off: float = 40.0,
              climb: float = 20.0, yaw_deg: float = 10.0, tilt_deg: float = 3.0,
              imu: float | None = None, altimeter: float | None = None) -> list[float]:
    """Final errors (m) of hybrid tasks in ``dof`` (4: vx, vy, vz, wz; 6: all) from ``off`` m away,
    ``climb`` m higher, up to ±``yaw_deg`` of yaw and, in 6 DoF, ±``tilt_deg`` of roll and pitch;
    with ``imu`` (σ, rad) or ``altimeter`` (σ, m), the robot's IMU or altimeter and the task's holds."""
    cam, z = m.camera, 0.25 * NAIP_SCALE
    st = dataclasses.replace(settings, dof=dof)
    rng = np.random.default_rng(seed)
    out = []
    for goal in random_goals(m.scene, cam.ground_footprint(z), off + climb, n, rng):
        a, yaw = rng.uniform(0, 2 * np.pi), np.deg2rad(rng.uniform(-yaw_deg, yaw_deg))
        tilt = np.deg2rad(rng.uniform(-tilt_deg, tilt_deg, 2)) if len(dof) == 6 else np.zeros(2)
        start = goal.copy()
        start[:3, 3] += (off * np.cos(a), off * np.sin(a), climb)
        start = start @ pose_to_matrix([0, 0, 0, tilt[0], tilt[1], yaw])
        out.append(hybrid_task(m, st, goal, start, imu, seed=len(out), altimeter=altimeter).position_error)
    return out


def visp_scenario() -> list[dict]:
    """bench_servo's ViSP scenario (Klimt, 320 x 240, 6 DoF, λ = 1.2, to 0.5 mm / 0.5 mrad):
    iterations of plain Gauss-Newton against the coarse-to-fine and bootstrap variants."""
    from bench_servo import KLIMT, visp_start

    from servonav.camera import Camera
    from servonav.geometry import pose_to_matrix
    from servonav.scene import PlanarScene, read_texture
    from servonav.servo import ServoSettings

    if not KLIMT.is_file():
        return []
    scene = PlanarScene(read_texture(KLIMT)[0], (0.6, 0.43))
    cam = Camera(320, 240, 870, 870, 160, 120)
    goal = pose_to_matrix([0, 0, 1, np.pi, 0, 0])
    rows = []
    for label, kw in (("GN", {}), ("GN, levels 2", {"levels": 2}), ("GN, levels 3", {"levels": 3}),
                      ("GN, bootstrap", {"bootstrap": True}),
                      ("GN, bootstrap + levels 3", {"bootstrap": True, "levels": 3})):
        st = ServoSettings.make(dof=6, feature=FeatureSpec("zn"), law="gauss-newton", gain=1.2,
                                eps_d=5e-4, eps_o=5e-4, eps_t=1500, patience=10_000, **kw)
        target = make_target(st, cam, *render(scene, cam, goal), goal)
        robot = KinematicRobot(lambda M: render(scene, cam, M), visp_start())
        r = positioning_task(robot, target, st, "evaluation", goal, robot.true_pose, log=False)
        rows.append({"part": "visp", "method": label, "converged": r.converged, "iterations": r.iterations,
                     "ms": r.ms_per_iteration, "position_error_m": r.position_error})
        print(f"| {label} | {'yes' if r.converged else 'no'} | {r.iterations} | {r.ms_per_iteration:.2f} |",
              flush=True)
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--years", default=YEARS)
    ap.add_argument("--tasks", type=int, default=6, help="single tasks per year and offset")
    ap.add_argument("--paths", type=int, default=2, help="chains per year")
    ap.add_argument("--half", type=float, default=400.0, help="missions: half the goal distance (m)")
    ap.add_argument("--no-missions", action="store_true")
    ap.add_argument("--methods", default=",".join(METHODS), help="comma-separated subset of the methods")
    ap.add_argument("--no-visp", action="store_true")
    ap.add_argument("--segments", type=int, default=3,
                    help="missions: goal pairs (the first is bench_outdated's)")
    ap.add_argument("--no-save", action="store_true")
    args = ap.parse_args()
    years = [y.strip() for y in args.years.split(",") if y.strip()]
    unknown = [k for k in args.methods.split(",") if k not in METHODS]
    if unknown:
        ap.error(f"unknown method(s) {', '.join(unknown)}; expected some of {', '.join(METHODS)}")
    methods = {k: METHODS[k] for k in args.methods.split(",")}
    mission_methods = methods | {f"{k}, {RATIO_LABEL}": METHODS[k] | {"planning": {"domain_ratio": RATIO}}
                                 for k in RATIO_METHODS if k in methods}
    if FINAL in methods:  # and in 4 and 6 DoF, without the altitude check (4) and the attitude hold (6)
        for dof in (4, 6):
            mission_methods[f"{FINAL}, {RATIO_LABEL}, {dof} DoF"] = (
                METHODS[FINAL] | {"dof": DOF[dof], "planning": {"domain_ratio": RATIO}})
        mission_methods[NO_ALTITUDE] = mission_methods[f"{FINAL}, {RATIO_LABEL}, 4 DoF"] | {
            "navigation": {"altitude_tolerance": None}}
        mission_methods[NO_LEVEL] = mission_methods[f"{FINAL}, {RATIO_LABEL}, 6 DoF"] | {
            "navigation": {"level_px": None}}
        mission_methods[TILTED] = (mission_methods[f"{FINAL}, {RATIO_LABEL}, 6 DoF"]
                                   | {"start_roll_deg": TILTED_DEG})
        mission_methods[TILTED_IMU] = mission_methods[TILTED] | {"world": {"imu_std_deg": IMU_DEG}}
        for name, dof, world in ((ALT4, 4, {"altimeter_std_m": ALT_M}), (ALT6, 6, {"altimeter_std_m": ALT_M}),
                                 (IMU_ALT6, 6, {"altimeter_std_m": ALT_M, "imu_std_deg": IMU_DEG})):
            mission_methods[name] = mission_methods[f"{FINAL}, {RATIO_LABEL}, {dof} DoF"] | {"world": world}
    if BOOT in methods:  # and with the tighter ε_v
        mission_methods[f"{BOOT}, {RATIO_LABEL}, {TIGHT}"] = (METHODS[BOOT] | {"eps_v": EPS_V_TIGHT}
                                                             | {"planning": {"domain_ratio": RATIO}})
    model, worlds = world_files(years)
    if model is None or not worlds:
        print(f"skipped: no NAIP 2009 model and later GeoTIFFs in {NAIP}")
        return
    tmp = Path(tempfile.mkdtemp(prefix="servonav-crossdate-"))
    t0 = time.perf_counter()
    z, fx = 0.25 * NAIP_SCALE, NAIP_FX
    side = 120 * z / fx
    fractions = (0.1, 0.25)
    spacing_fraction, length = 0.1, 400.0
    print(f"NAIP 2009 model, worlds {', '.join(worlds)}; 160 x 120 px, f = {fx:.0f} px at {z:.0f} m "
          f"(view {160 * z / fx:.0f} x {side:.0f} m, {z / fx:.2f} m per pixel), 2 DoF, Gauss-Newton; "
          f"success = final error < {2 * z / fx:.1f} m (2 ground pixels)\n")
    rows = []
    print("## (a) single tasks: success rate against the offset (fraction of the 400 m side), "
          f"{args.tasks} seeded tasks per year and offset\n")
    print("| method | " + " | ".join(f"{f:.2f} view ({f * side:.0f} m)" for f in fractions)
          + f" | {fractions[-1]:.2f} view, within 3 px | ms/iteration |\n|---|"
          + "---|" * (len(fractions) + 2))
    single_methods = methods | ({k: METHODS[BOOT] | kw for k, kw in ABLATIONS.items()} if BOOT in methods
                                else {})
    for name, kw in single_methods.items():
        per = {f: [] for f in fractions}
        ms = []
        for year, world in worlds.items():
            m = load_mission(naip_mission(tmp, model, world, args.half))
            st = dataclasses.replace(m.settings, **kw)
            res = single_tasks(m, st, [f * side for f in fractions], args.tasks, seed=int(year),
                               coarse_after_bootstrap=name.endswith("coarse levels after it"))
            for f in fractions:
                r = res[f * side]
                per[f].append(r["success"])
                ms.append(r["ms"])
                rows.append({"part": "single", "method": name, "year": year, "offset_fraction": f,
                             "offset_m": f * side} | r)
        wide = [r["success_3px"] for r in rows if r["part"] == "single" and r["method"] == name
                and r["offset_fraction"] == fractions[-1]]
        print(f"| {name} | " + " | ".join(f"{100 * np.mean(per[f]):.0f} %" for f in fractions)
              + f" | {100 * np.mean(wide):.0f} % | {statistics.median(ms):.2f} |", flush=True)

    print(f"\n## (b) chains: memory every {spacing_fraction:.2f} view ({spacing_fraction * side:.0f} m) "
          f"along {args.paths} seeded {length:.0f} m paths per year\n")
    print("| method | reached | lost | false completions | median final error | ms/iteration |")
    print("|---|---|---|---|---|---|")
    variants = [(k, kw, True) for k, kw in methods.items()]
    variants += [(k, kw, False) for k, kw in methods.items() if k == NO_LOST]
    variants += [(NO_RESTART, METHODS[BOOT] | ABLATIONS[NO_RESTART], True)] if FINAL in methods else []
    for name, kw, lost_check in variants:
        out = []
        if not lost_check:
            name += ", no lost check"
        for year, world in worlds.items():
            m = load_mission(naip_mission(tmp, model, world, args.half))
            st = dataclasses.replace(m.settings, **kw)
            for r in chains(m, st, spacing_fraction * side, length, args.paths, seed=int(year),
                            lost_check=lost_check):
                out.append(r)
                rows.append({"part": "chain", "method": name, "year": year} | r)
        n = len(out)
        print(f"| {name} | {sum(r['reached'] for r in out)}/{n} | {sum(r['lost'] for r in out)}/{n} | "
              f"{sum(r['false_completion'] for r in out)} | "
              f"{np.median([r['final_error_m'] for r in out]):.1f} m | "
              f"{np.median([r['ms'] for r in out]):.2f} |", flush=True)

    if not args.no_missions:
        print(f"\n## (c) missions: goals {2 * args.half:.0f} m apart, planned on the model per method, "
              "navigated in each world\n")
        print("| method | goals | world | reached (2 px) | final error | lost | ms/iteration | why it ended "
              "|\n|---|---|---|---|---|---|---|---|")
        for r in missions(model, worlds, tmp, args.half, mission_methods, args.segments):
            rows.append({"part": "mission"} | r)

    print("\n## (d) what the data allows: distance from the goal to the cost minimum over ±20 m "
          "(2 m grid), the single tasks' goals\n")
    print("| feature | minimum within 2 px | median distance |\n|---|---|---|")
    for kind in CEILING:
        dists = []
        for year, world in worlds.items():
            m = load_mission(naip_mission(tmp, model, world, args.half))
            where = ceiling(m, FeatureSpec(kind, 1.0), args.tasks, seed=int(year))
            d = [float(np.hypot(*w)) for w in where]
            dists += d
            rows.append({"part": "ceiling", "feature": kind, "year": year, "distances_m": d,
                         "minima_m": [list(w) for w in where]})
        print(f"| {kind} | {100 * np.mean(np.asarray(dists) < 2 * z / fx):.0f} % | "
              f"{np.median(dists):.1f} m |", flush=True)
    # per year: the final registration's own estimate of the goal, from the goal and from 4 looks
    # around it; and where the model's goal view sits in the world over PLACE_WIDE x the view each way
    # (the tiles' relative registration there), the single tasks' ends measured from it as well
    places, near_place, looks = [], [], []
    for year, world in worlds.items():
        m = load_mission(naip_mission(tmp, model, world, args.half))
        est = registration_ceiling(m, args.tasks, seed=int(year))
        looks += est
        rows.append({"part": "registration", "feature": "cfog", "year": year, "look": LOOK,
                     "estimates_m": [[list(e) for e in g] for g in est]})
        where = ceiling(m, FeatureSpec("cfog", 1.0), args.tasks, seed=int(year), reach=8.0, wide=PLACE_WIDE)
        places += where
        rows.append({"part": "place", "feature": "cfog", "year": year, "wide": PLACE_WIDE,
                     "offsets_m": [list(w) for w in where]})
        near_place += [float(np.hypot(e[0] - w[0], e[1] - w[1])) < 2 * z / fx for r in rows
                       if r["part"] == "single" and r["method"] == FINAL and r["year"] == year
                       and r["offset_fraction"] == 0.25 for e, w in zip(r["ends_m"], where, strict=True)]
    offset = float(np.median([np.hypot(*w) for w in places])) if places else float("nan")
    place_rate = float(np.mean(near_place)) if near_place else None
    print(f"\nthe model's goal views in the world, over {PLACE_WIDE}x the view each way (CFOG): median "
          f"{offset:.1f} m from the goal's coordinates; {FINAL} single tasks from 1/4 view within 2 px of "
          f"that place: " + ("—" if place_rate is None else f"{100 * place_rate:.0f} %"), flush=True)
    reg = registration_summary(looks, 2 * z / fx)
    print("\nthe final registration's estimate of the goal from the goal itself within 2 px: "
          f"{100 * reg[0]:.0f} %; the median of it and 4 looks {LOOK:g} of the view away: "
          f"{100 * reg[1]:.0f} %; correlation of the looks' errors with the goal's: {reg[2]:.2f}", flush=True)
    limited = data_limited(rows, FINAL, "cfog", 2 * z / fx)
    if limited:
        print(f"\n{FINAL}, single tasks from 1/4 view ending beyond 2 px: {limited[0]}, of which "
              f"{limited[1]} within 2 px of where the data's CFOG cost is least (the years' content "
              "there, not the goal's coordinates)", flush=True)

    four = {k: methods[k] for k in FOUR_DOF if k in methods}
    if BOOT in methods:
        four[PSR3] = METHODS[BOOT] | ABLATIONS[PSR3]
    print("\n## (e) 4 and 6 DoF: starts 40 m off, 20 m higher, up to ±10° of yaw (and ±3° of roll and "
          f"pitch in 6 DoF), {args.tasks} tasks per year\n")
    print("| method | DoF | within 2 px | within 11 m | median final error |\n|---|---|---|---|---|")
    runs = [(dof, name, kw, None, None) for dof in (DOF[4], DOF[6]) for name, kw in four.items()]
    if FINAL in methods:  # and a robot with an IMU or an altimeter: the lone task's holds
        runs += [(DOF[6], IMU_HOLD, METHODS[FINAL], np.deg2rad(IMU_DEG), None),
                 (DOF[4], ALT_HOLD, METHODS[FINAL], None, ALT_M),
                 (DOF[6], IMU_ALT_HOLD, METHODS[FINAL], np.deg2rad(IMU_DEG), ALT_M)]
    for dof, name, kw, imu, alt in runs:
        errs = []
        for year, world in worlds.items():
            m = load_mission(naip_mission(tmp, model, world, args.half))
            errs += dof_tasks(m, dataclasses.replace(m.settings, **kw), args.tasks,
                              seed=int(year) + 7, dof=dof, imu=imu, altimeter=alt)
        rows.append({"part": "dof", "method": name, "dof": len(dof), "errors_m": errs})
        e = np.asarray(errs)
        print(f"| {name} | {len(dof)} | {np.sum(e < 2 * z / fx)}/{e.size} | {np.sum(e < 11)}/{e.size} | "
              f"{np.median(e):.1f} m |", flush=True)

    print("\n## (f) ViSP scenario (bench_servo: Klimt, 320 x 240, 6 DoF, λ = 1.2, to 0.5 mm / 0.5 mrad)\n")
    print("| law | converged | iterations | ms/iteration |\n|---|---|---|---|")
    visp = [] if args.no_visp else visp_scenario()
    if not visp:
        print("skipped: no Klimt.pgm (Debian visp-images-data)")
    rows += visp
    total = time.perf_counter() - t0
    print(f"\ntotal {total:.0f} s")
    if args.no_save:
        return
    single = [r for r in rows if r["part"] == "single" and r["offset_fraction"] == 0.25]
    chain = [r for r in rows if r["part"] == "chain"]
    mis = [r for r in rows if r["part"] == "mission"]

    on = [r for r in chain + mis if not r["method"].endswith("no lost check")]
    late = [r["final_error_m"] for r in on if r.get("false_completion")]
    # the recommended configurations' (FINAL at domain_ratio RATIO, 2, 4 and 6 DoF): where they are off
    kept = [r for r in mis if r["method"].startswith(f"{FINAL}, {RATIO_LABEL}") and r.get("false_completion")
            and r["method"] not in (NO_ALTITUDE, NO_LEVEL, TILTED)]
    off = [r["final_error_m"] for r in chain if r["method"].endswith("no lost check")
           and r.get("false_completion")]
    plans: dict[str, dict[int, tuple[float, int]]] = {}
    for r in mis:
        if r.get("planned"):
            plans.setdefault(r["method"], {})[r["segment"]] = (r["d_min_m"], r["images"])
    mission_names = list(dict.fromkeys(r["method"] for r in mis))
    ceil = {k: np.mean([d < 2 * z / fx for r in rows if r["part"] == "ceiling" and r["feature"] == k
                        for d in r["distances_m"]])
            for k in CEILING}

    def rate(rs, name, key="success"):
        v = [r[key] for r in rs if r["method"] == name]
        return f"{100 * np.mean(v):.0f} %" if v else "—"

    def reached(rs, name, key):
        v = [r for r in rs if r["method"] == name]
        return f"{sum(bool(r.get(key)) for r in v)}/{len(v)}"

    chain_names = list(dict.fromkeys(r["method"] for r in chain))
    summary = ("single tasks from 1/4 view: " + ", ".join(f"{k} {rate(single, k)}"
                                                         for k in dict.fromkeys(r["method"] for r in single))
               + f" (within 3 px: {BOOT} {rate(single, BOOT, 'success_3px')}, "
               + f"{FINAL} {rate(single, FINAL, 'success_3px')}; cost minimum within 2 px: "
               + ", ".join(f"{k} {100 * v:.0f} %" for k, v in ceil.items()) + ")"
               + (f"; {FINAL} single tasks ending beyond 2 px: {limited[0]}, {limited[1]} of them within "
                  "2 px of the data's CFOG cost minimum" if limited else "")
               + (f"; the model's goal views sit {offset:.1f} m (median) from the goals' coordinates in the "
                  f"world (CFOG over {PLACE_WIDE}x the view each way: the tiles' registration), {FINAL} "
                  f"single tasks within 2 px of that place {100 * place_rate:.0f} %" if place_rate is not None
                  else "")
               + (f"; the final registration's own estimate of the goal (CFOG, from the goal itself) within "
                  f"2 px {100 * reg[0]:.0f} %, the median of it and 4 looks {LOOK:g} of the view away "
                  f"{100 * reg[1]:.0f} % (the looks' errors correlate {reg[2]:.2f} with the goal's)"
                  if looks else "")
               + "; chains reached: " + ", ".join(f"{k} {reached(chain, k, 'reached')}" for k in chain_names)
               + (("; missions within 2 px (3 goal pairs x 9 years): " + ", ".join(
                   f"{k} {reached(mis, k, 'reached_2px')}" for k in mission_names)) if mis else "")
               + "; plans d_min (goal pair 0): " + ", ".join(
                   f"{k} {plans[k][0][0]:.0f} m" for k in mission_names if 0 in plans.get(k, {}))
               + f"; completions beyond 2 px with the lost check: {len(late)}"
               + (f" ({min(late):.0f}-{max(late):.0f} m)" if late else "")
               + f" ({FINAL} and its variants: "
               + f"{sum(r['method'].startswith(FINAL) and bool(r.get('false_completion')) for r in on)})"
               + f", without it: {len(off)}" + (f" ({min(off):.0f}-{max(off):.0f} m)" if off else "")
               + f"; those of {FINAL}, {RATIO_LABEL} (2, 4 and 6 DoF, and with the robot's sensors): "
               + (", ".join(f"{r['final_error_m']:.1f} m ({r['final_error_xy_m']:.1f} m horizontally, "
                            f"{r['final_error_z_m']:+.1f} m vertically; "
                            f"{r['method'].removeprefix(f'{FINAL}, {RATIO_LABEL}').lstrip(', ') or '2 DoF'})"
                            for r in kept) or "none")
               + "".join(f"; {r['dof']} DoF {r['method']}: {sum(e < 2 * z / fx for e in r['errors_m'])}/"
                         f"{len(r['errors_m'])}" for r in rows if r["part"] == "dof")
               + "".join(f"; ViSP 6 DoF {r['method']}: {r['iterations']} it." for r in visp
                         if r["method"] in ("GN", "GN, levels 3", "GN, bootstrap")))
    save("bench_crossdate", rows, summary=summary,
         what=("NAIP 2009 model against each later summer (160×120, 2 DoF unless stated, 3.3 m/px): ZN, GZN, "
               "pyramid ZN, bootstrap + pyramid, pyramid MIND, bootstrap + pyramid MIND, and with the "
               "final registration (CFOG); single "
               "tasks, memory chains, planned missions, and where each feature's cost minimum lies"),
         meta={"years": list(worlds), "tasks_per_offset": args.tasks, "paths": args.paths,
               "offset_fractions": list(fractions), "spacing_fraction": spacing_fraction,
               "image": [160, 120], "fx": fx, "altitude_m": z, "dof": 2, "workers": 1,
               "missions_goal_distance_m": None if args.no_missions else 2 * args.half,
               "seconds": total})


if __name__ == "__main__":
    main()
