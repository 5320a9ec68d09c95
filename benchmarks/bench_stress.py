"""Stress: many ``servonav plan`` processes at once on the quick demo mission, none may hang.

Every plan runs in its own process group with its worker pool (``[planning] workers``), all started
together; each has a time limit, after which its whole group is killed and counted as a hang. After
the run no process carrying the run's tag (planners and workers, orphans included) may remain, and
every memory must load. Prints one row per plan count and saves ``results/bench_stress.json``.

    python benchmarks/bench_stress.py [--plans 50] [--workers 2] [--limit 600]
"""

from __future__ import annotations

import argparse
import os
import shutil
import signal
import statistics
import subprocess
import sys
import tempfile
import time
import uuid
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _results import save  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "src" / "servonav" / "data"


def tagged(tag: str) -> list[int]:
    """Live processes whose environment carries ``tag``."""
    out = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            if f"SERVONAV_STRESS_TAG={tag}".encode() in (d / "environ").read_bytes() and \
                    (d / "stat").read_text().rsplit(")", 1)[-1].split()[0] != "Z":
                out.append(int(d.name))
        except OSError:
            continue
    return out


def pss_mb(pids: list[int]) -> float:
    total = 0
    for p in pids:
        try:
            for line in Path(f"/proc/{p}/smaps_rollup").read_text().splitlines():
                if line.startswith("Pss:"):
                    total += int(line.split()[1])
        except OSError:
            continue
    return total / 1024


def stress(n: int, workers: int, limit: float) -> dict:
    from servonav.memory import SensoryMemory

    tag = uuid.uuid4().hex
    work = Path(tempfile.mkdtemp(prefix="servonav-stress-"))
    for f in ("demo.png", "demo_newer.png"):
        shutil.copy(DATA / f, work / f)
    text = (DATA / "demo_quick.toml").read_text() + f"\n[planning]\nworkers = {workers}\n"
    (work / "mission.toml").write_text(text)
    env = dict(os.environ, PYTHONPATH=str(ROOT / "src"), SERVONAV_STRESS_TAG=tag)
    t0 = time.perf_counter()
    cmd = [sys.executable, "-m", "servonav.cli", "plan", "mission.toml", "--out"]
    logs = [open(work / f"err{i}.txt", "w+b") for i in range(n)]  # noqa: SIM115 - closed below
    procs = [subprocess.Popen([*cmd, f"o{i}"], cwd=work, env=env, stdout=subprocess.DEVNULL,
                              stderr=logs[i], start_new_session=True) for i in range(n)]
    ends: dict[int, float] = {}
    peak_procs, peak_pss = 0, 0.0
    while len(ends) < n:
        now = time.perf_counter() - t0
        for i, p in enumerate(procs):
            if i not in ends and p.poll() is not None:
                ends[i] = now
        live = tagged(tag)
        peak_procs = max(peak_procs, len(live))
        if len(ends) < n and int(now) % 2 == 0:
            peak_pss = max(peak_pss, pss_mb(live))
        if now > limit:
            break
        time.sleep(0.2)
    hung = [i for i in range(n) if i not in ends]
    for i in hung:  # kill the whole group of a stuck plan (planner and workers)
        try:
            os.killpg(procs[i].pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        procs[i].wait()
        print(f"plan {i} stuck after {limit:.0f} s: killed")
    wall = time.perf_counter() - t0
    errors = []
    for i, (p, log) in enumerate(zip(procs, logs, strict=True)):
        log.seek(0)
        if i not in hung and p.returncode != 0:
            errors.append((i, p.returncode, log.read().decode(errors="replace").strip()[-300:]))
        log.close()
    for i, rc, err in errors:
        print(f"plan {i} exit {rc}: {err}")
    time.sleep(1.0)
    left = tagged(tag)
    loaded = 0
    for i in range(n):
        try:
            SensoryMemory.load(work / f"o{i}" / "memory")
            loaded += 1
        except Exception as exc:  # noqa: BLE001 - counted and printed
            print(f"plan {i}: memory does not load ({exc})")
    shutil.rmtree(work, ignore_errors=True)
    times = sorted(ends.values())
    return {"plans": n, "workers_each": workers, "wall_s": round(wall, 1),
            "median_plan_s": round(statistics.median(times), 1) if times else None,
            "slowest_plan_s": round(times[-1], 1) if times else None, "hangs": len(hung),
            "errors": len(errors), "memories_loaded": loaded, "processes_left": len(left),
            "peak_processes": peak_procs, "peak_pss_mb": round(peak_pss)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plans", type=int, default=50)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--limit", type=float, default=600.0, help="seconds before a plan counts as hung")
    ap.add_argument("--no-save", action="store_true")
    args = ap.parse_args()
    row = stress(args.plans, args.workers, args.limit)
    cols = list(row)
    print(" | ".join(cols))
    print(" | ".join(str(row[c]) for c in cols))
    ok = row["hangs"] == 0 and row["errors"] == 0 and row["processes_left"] == 0
    if not args.no_save:
        save("bench_stress", [row],
             summary=f"{row['plans']} concurrent plans ({row['workers_each']} workers each, 160×120, 2 DoF) "
                     f"in "
                     f"{row['wall_s']} s: {row['hangs']} hangs, {row['errors']} errors, "
                     f"{row['processes_left']} processes left, {row['memories_loaded']} memories load",
             what="many concurrent plans on the quick demo mission: no hang, no orphan, every memory whole",
             meta={"limit_s": args.limit, "mission": "demo_quick.toml"})
    sys.exit(0 if ok else 1)


if __name__ == "__main__":
    main()
