"""Benchmark results as files: every benchmark saves its table here, the README is generated from them.

    from _results import save
    save("bench_servo", rows, summary="ZN + LM: 229 iterations ...", what="ViSP's scenario ...")

writes ``benchmarks/results/bench_servo.json``: the rows (one dict per printed table row), the one-line
summary that becomes the "measured" cell of the README's Results table, what the benchmark shows, the
command line, the machine, the UTC date and the git revision it ran on. ``python benchmarks/readme.py``
rebuilds the README table from these files; ``tests/test_readme_results.py`` fails when they disagree.
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import platform
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results"


def _plain(o: Any) -> Any:
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def git_revision() -> str:
    """Short revision of the checkout the benchmark ran from, with ``+dirty`` for uncommitted edits."""
    top = Path(__file__).resolve().parents[1]
    try:
        rev = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=top, capture_output=True,
                             text=True, timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no", "--", "src"],
                               cwd=top, capture_output=True, text=True, timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return (rev or "unknown") + ("+dirty" if dirty else "")


def machine() -> dict:
    """What the figures were measured on."""
    try:
        cpus = len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        cpus = os.cpu_count() or 1
    try:
        mem = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**30
    except (ValueError, OSError, AttributeError):
        mem = None
    return {"cpus": cpus, "memory_gib": None if mem is None else round(mem, 1),
            "processor": platform.machine(), "system": platform.system(),
            "python": platform.python_version(), "numpy": np.__version__, "gpu": None}


def round_ratios(rows: list[dict], profile: str, baseline: str = "thesis") -> list[float]:
    """Per interleaved round, the ratio of ``profile``'s summed times (each row's ``runs_s``, one per
    round) to ``baseline``'s: the two measured seconds apart, the machine's drift between rounds
    left out (bench_defaults' interleaved planning)."""
    n = len(rows[0]["runs_s"])
    return [sum(r["runs_s"][i] for r in rows if r["profile"] == profile)
            / max(sum(r["runs_s"][i] for r in rows if r["profile"] == baseline), 1e-9) for i in range(n)]


def save(name: str, rows: list[dict], *, summary: str, what: str, meta: dict | None = None) -> Path:
    """Write ``results/NAME.json`` atomically and return its path.

    Parameters
    ----------
    name : the benchmark's name, e.g. ``"bench_servo"`` (also its README row).
    rows : one dict per printed table row (numbers as numbers; NumPy scalars and arrays accepted).
    summary : one line, the README's "measured" cell (built from ``rows``, never typed by hand).
    what : one line, the README's "what it shows" cell.
    meta : anything else worth keeping (parameters, image size, DoF, workers, thesis values).
    """
    if "\n" in summary or "|" in summary or "\n" in what or "|" in what:
        raise ValueError("summary and what must be one line without '|' (they become table cells)")
    doc = {
        "name": name,
        "what": what,
        "summary": summary,
        "rows": rows,
        "meta": meta or {},
        "command": " ".join([Path(sys.argv[0]).name, *sys.argv[1:]]),
        "date": _dt.datetime.now(_dt.timezone.utc).replace(microsecond=0).isoformat(),
        "git_revision": git_revision(),
        "machine": machine(),
    }
    RESULTS.mkdir(parents=True, exist_ok=True)
    path = RESULTS / f"{name}.json"
    fd, tmp = tempfile.mkstemp(prefix=f".{name}.", suffix=".tmp", dir=RESULTS)
    try:
        with os.fdopen(fd, "w") as fh:
            json.dump(doc, fh, indent=1, default=_plain, allow_nan=True)
            fh.write("\n")
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    print(f"results: {path}")
    return path
