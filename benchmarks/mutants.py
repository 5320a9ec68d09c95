"""Deliberate bugs in the core, one at a time: which ones the behaviour tests catch.

    python benchmarks/mutants.py               # every mutant, against the core's behaviour tests
    python benchmarks/mutants.py --list        # the mutants only
    python benchmarks/mutants.py --only lost   # the mutants whose name holds "lost"

Each mutant is one edit of one line of ``src/servonav`` (an operator flipped, a term dropped, a
threshold loosened, a check skipped), applied to a copy of the checkout in a temporary folder; the
tests named in ``TESTS`` run against that copy (``pytest -x``, stopping at the first failure). A mutant
is *killed* when a test fails, *survives* when all pass, and is *invalid* when its text is no longer
in the file (the code moved: update the mutant). A survivor is either a missing test or an equivalent
mutant (the same behaviour): ``EQUIVALENT`` states why for those. The kill rate per module is saved in
``results/mutants.json``.

We chose a list of hand-written mutants over a generic tool (mutmut, cosmic-ray) because the behaviour
tests take tens of seconds each: a generic tool's thousands of mutants of the core would take days on a
small machine, where these target the decisions that matter (which check fired, which term of an
interaction matrix, which pixels leave LᵀL).
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _results import save  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
TESTS = ["tests/test_servo.py", "tests/test_lost_check.py", "tests/test_navigation.py",
         "tests/test_robust.py", "tests/test_control.py",
         "tests/test_interaction.py", "tests/test_planning.py", "tests/test_planning_costs.py",
         "tests/test_attitude_hold.py", "tests/test_experiences.py", "tests/test_rate.py",
         "tests/test_registration.py", "tests/test_final_registration.py"]

# name -> (file under src/servonav, the exact text, its mutant)
MUTANTS: dict[str, tuple[str, str, str]] = {
    "lost: calibrated place-contrast verdict flipped": (
        "lost.py", "    if contrast < lost_contrast:", "    if contrast > lost_contrast:"),
    "lost: uncalibrated cost-ratio threshold 0.8 -> 1.25": (
        "lost.py", "LOST_RATIO = 0.8 ", "LOST_RATIO = 1.25 "),
    "lost: uncalibrated ratio verdict flipped": (
        "lost.py", "    if ratio > lost_ratio:", "    if ratio < lost_ratio:"),
    "lost: place test floor comparison flipped": (
        "lost.py", "    if place.correlation <= floor:", "    if place.correlation > floor:"),
    "lost: nearer-the-neighbour test dropped": (
        "lost.py", "    if place.cost_element >= place.cost_other:", "    if False:"),
    "lost: place contrast without the appearance correlation": (
        "lost.py", "    return (cost_neighbour - cost) / (alpha * model_neighbour_cost)",
        "    return (cost_neighbour - cost) / model_neighbour_cost"),
    "control: lost pixels kept in LᵀL": (
        "control.py", "            if lost.any():", "            if False:"),
    "features: ZN interaction matrix without the Ĩ·mean(Ĩ L) term": (
        "features.py", "        row -= np.multiply(s, np.float32(mean_sL), out=tmp)\n", "        pass\n"),
    "features: ZN interaction matrix without the mean(L) term": (
        "features.py", "        row -= np.float32(mean_L)\n", "        pass\n"),
    "features: ZN interaction matrix not divided by σ": (
        "features.py",
        "    scale = np.where(mask, np.float32(1.0 / std), np.float32(0.0)).astype(np.float32)",
        "    scale = np.where(mask, np.float32(1.0), np.float32(0.0)).astype(np.float32)"),
    "control: the command's sign flipped": (
        "control.py", "        u[self.dof] = -self.gain * (solver @ g)",
        "        u[self.dof] = self.gain * (solver @ g)"),
    "servo: navigability criterion 10x looser": (
        "servo.py", "        if s.finest_image and s.un < self.eps_v:",
        "        if s.finest_image and s.un < 10 * self.eps_v:"),
    "servo: evaluation criterion 10x looser in position": (
        "servo.py", "        if dpos < self.eps_d and np.all(drot < self.eps_o):",
        "        if dpos < 10 * self.eps_d and np.all(drot < self.eps_o):"),
    "servo: evaluation criterion on any angle instead of each": (
        "servo.py", "        if dpos < self.eps_d and np.all(drot < self.eps_o):",
        "        if dpos < self.eps_d and np.any(drot < self.eps_o):"),
    "servo: false convergence never fires": (
        "servo.py", "and s.un * self.dt < 0.2 * s.dpos:", "and s.un * self.dt < 0.0 * s.dpos:"),
    "servo: stall never fires": (
        "servo.py", "        if s.stalled >= self.images:", "        if s.stalled >= 1000 * self.images:"),
    "servo: divergence never fires": (
        "servo.py", "        if s.frame is not None and s.rising >= self.patience:",
        "        if s.frame is not None and s.rising >= 10 ** 9:"),
    "navigation: the lost alarm's recovery never runs": (
        "navigation.py",
        "        if not verdict.why or not self.settings.bootstrap or index in done or frame is None:",
        "        if True:"),
    "navigation: the attitude hold's retry never runs": (
        "navigation.py", "        if retry is None:\n            return False",
        "        if True:\n            return False"),
    "experiences: a view off its element kept": (
        "experiences.py", "        ok = bool(pc.psr >= KEEP_PSR and off <= KEEP_PX)",
        "        ok = bool(pc.psr >= KEEP_PSR)"),
    "experiences: a run that did not complete learns": (
        "experiences.py", "    if not completed:\n", "    if False:\n"),
    "experiences: the least alike candidate chosen": (
        "experiences.py", "    best = int(np.argmax(peaks))", "    best = int(np.argmin(peaks))"),
    "rate: the yaw and scale search on every hop": (
        "registration.py", "    return yaw > YAW_STEP + 1e-9 or ratio > SCALE_STEP + 1e-9",
        "    return True"),
    "rate: the bootstrap on a hop within the servo's reach": (
        "registration.py", "    return float(np.linalg.norm(bMa[:2, 3])) * focal_px / depth_m > within_px",
        "    return True"),
    "rate: max_width ignored": (
        "features.py", "    while max_width and width > max_width:", "    while False:"),
    "registration: box sums over the other image's overlap": (
        "registration.py", "    s = side * np.where(i <= p - h, i, i - p)",
        "    s = -side * np.where(i <= p - h, i, i - p)"),
    "registration: a target's prepared reference half not read": (
        "registration.py",
        "        return _reference_spectra(spec, self.image, dtype) if hit is None else hit",
        "        return _reference_spectra(spec, self.image, dtype)"),
    "registration: the pyramid search's fine peak without its parabola": (
        "registration.py", "    return float(c[0] + sx), float(c[1] + sy)",
        "    return float(c[0]), float(c[1])"),
    "planning: a bisection step runs on after its failure": (
        "planning/convergence_domain.py", '    stop = (lambda o: not o[0]) if search == "bisect" else None',
        "    stop = None"),
    "rate: the planner judges a hop without the navigation's gate": (
        "servo.py", "    if settings.bootstrap_max is None and gate is not None:",
        "    if False:"),
    "planning: the domain's prior ignored": (
        "planning/convergence_domain.py",
        '    elif search == "bisect" and prior is not None and 1 <= prior <= max_steps:',
        '    elif search == "bisect" and prior is not None and 1 <= prior <= max_steps and False:'),
    "planning: a settled probe never fails": (
        "servo.py", '_stalled(s, s.cost, "fine_best", "fine_since", self.fraction) >= self.images:',
        '_stalled(s, s.cost, "fine_best", "fine_since", self.fraction) >= 1000 * self.images:'),
    "planning: a probe that stops nearing its goal never fails": (
        "servo.py", '_stalled(s, s.dpos, "near", "near_since", self.fraction) >= self.images:',
        '_stalled(s, s.dpos, "near", "near_since", self.fraction) >= 1000 * self.images:'),
    "planning: a bootstrap servo's first domain from the cap down": (
        "planning/stage.py",
        "    return (1.0 - MIN_OVERLAP) * min(cam.width / cam.fx, cam.height / cam.fy) * height",
        "    return math.inf"),
    "planning: A* heuristic inflated (not admissible)": (
        "planning/astar.py", "                heapq.heappush(heap, (nd + h(v, g), nd, v))",
        "                heapq.heappush(heap, (nd + 3 * h(v, g), nd, v))"),
    "planning: A* keeps the longer way": (
        "planning/astar.py", "            if nd < dist.get(v, float(\"inf\")):",
        "            if nd > dist.get(v, 0.0):"),
}
# name -> why it behaves as the original (a survivor that is not a missing test)
EQUIVALENT: dict[str, str] = {}


def module_of(name: str) -> str:
    return MUTANTS[name][0].removesuffix(".py").replace("/", ".")


def run_one(name: str, work: Path, timeout: float) -> tuple[str, float, str]:
    """Apply mutant ``name`` in ``work`` (a copy of the checkout), run the tests, restore."""
    rel, old, new = MUTANTS[name]
    path = work / "src" / "servonav" / rel
    text = path.read_text()
    if text.count(old) != 1:
        return "invalid", 0.0, f"the text is {'not' if old not in text else 'more than once'} in {rel}"
    path.write_text(text.replace(old, new))
    t = time.perf_counter()
    try:
        r = subprocess.run([sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", *TESTS],
                           cwd=work, capture_output=True, text=True, timeout=timeout,
                           env={"PYTHONPATH": str(work / "src"), "PATH": "/usr/bin:/bin",
                                "HOME": str(work), "MUJOCO_GL": "egl"})
        failed = [line for line in r.stdout.splitlines() if line.startswith("FAILED")]
        verdict = "killed" if r.returncode != 0 else "survived"
        by = failed[0].removeprefix("FAILED ").split(" - ")[0] if failed else ""
    except subprocess.TimeoutExpired:
        verdict, by = "killed", f"timed out after {timeout:.0f} s"
    finally:
        path.write_text(text)
    return verdict, time.perf_counter() - t, by


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--list", action="store_true", help="list the mutants and stop")
    ap.add_argument("--only", default="", help="run the mutants whose name contains this")
    ap.add_argument("--timeout", type=float, default=900.0, help="seconds per mutant")
    args = ap.parse_args()
    names = [n for n in MUTANTS if args.only in n]
    if args.list:
        print("\n".join(names))
        return 0
    rows = []
    with tempfile.TemporaryDirectory(prefix="servonav-mutants-") as tmp:
        work = Path(tmp) / "checkout"
        shutil.copytree(ROOT, work, ignore=shutil.ignore_patterns(".git", "*.egg-info", "__pycache__",
                                                                  "site", "out", ".pytest_cache"))
        print(f"{'mutant':62} {'verdict':9} {'s':>6}  first failing test")
        for name in names:
            verdict, secs, by = run_one(name, work, args.timeout)
            if verdict == "survived" and name in EQUIVALENT:
                verdict, by = "equivalent", EQUIVALENT[name]
            rows.append({"mutant": name, "module": module_of(name), "verdict": verdict,
                         "seconds": secs, "killed_by": by})
            print(f"{name:62} {verdict:9} {secs:6.1f}  {by}", flush=True)
    modules = {}
    for r in rows:
        m = modules.setdefault(r["module"], [0, 0])
        if r["verdict"] != "invalid" and r["verdict"] != "equivalent":
            m[0] += r["verdict"] == "killed"
            m[1] += 1
    print("\nkill rate per module: " + ", ".join(f"{m} {k}/{n}" for m, (k, n) in modules.items()))
    if not args.only:
        save("mutants", rows, what="deliberate bugs in the core (one line each) against the behaviour tests: "
             "which test kills each",
             summary="killed per module: " + ", ".join(f"{m} {k}/{n}" for m, (k, n) in modules.items())
             + f"; {sum(r['verdict'] == 'survived' for r in rows)} surviving, "
             f"{sum(r['verdict'] == 'invalid' for r in rows)} invalid",
             meta={"tests": TESTS})
    return 0 if all(r["verdict"] in ("killed", "equivalent") for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
