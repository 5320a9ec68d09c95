"""The README's Results table is generated from the benchmarks' own output files."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _module(name: str):
    spec = importlib.util.spec_from_file_location(name, ROOT / "benchmarks" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_readme_table_matches_result_files():
    readme = _module("readme")
    text = (ROOT / "README.md").read_text()
    assert text == readme.render(text, readme.load_results()), (
        "README Results table is stale: run python benchmarks/readme.py")


def test_results_files_are_complete():
    for path in sorted((ROOT / "benchmarks" / "results").glob("*.json")):
        doc = json.loads(path.read_text())
        assert doc["name"] == path.stem
        for key in ("what", "summary", "rows", "date", "git_revision", "machine", "command"):
            assert key in doc, f"{path.name}: {key} missing"
        assert doc["summary"] and "|" not in doc["summary"]


def test_save_and_render_round_trip(tmp_path, monkeypatch):
    results, readme = _module("_results"), _module("readme")
    monkeypatch.setattr(results, "RESULTS", tmp_path)
    import numpy as np
    results.save("bench_x", [{"n": np.int64(3), "t": np.float32(0.5)}], summary="3 in 0.5 s", what="a test")
    doc = json.loads((tmp_path / "bench_x.json").read_text())
    assert doc["rows"] == [{"n": 3, "t": 0.5}] and doc["machine"]["cpus"] >= 1
    thesis = {"nodes": 1369, "memory": 37, "planning_s": 145.1, "image": "640x512", "dof": 2, "workers": 1}
    results.save("bench_planning", [{"nodes": np.int64(1369), "memory": 37, "planning_s": 1.25,
                                     "image": "320x240", "dof": 2, "workers": 2}],
                 summary="37 images", what="planning", meta={"thesis": thesis})
    out = readme.render(f"intro\n{readme.BEGIN}\nold\n{readme.END}\ntail\n", readme.load_results(tmp_path))
    assert "| thesis | 640×512 | 2 | 1 | 1369 | 37 | 145.1 s |" in out
    assert "| servonav | 320×240 | 2 | 2 | 1369 | 37 | 1.2 s |" in out
    assert "2 benchmarks in all" in out
    assert out.startswith("intro\n") and out.endswith("tail\n")
    assert "old" not in out
    with pytest.raises(ValueError):
        results.save("bench_y", [], summary="a | b", what="x")
    with pytest.raises(ValueError):
        readme.render("no markers", [])


def test_the_staleness_report_counts_commits_since_the_measured_code_changed():
    import subprocess

    stale = _module("stale")
    head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True,
                          text=True).stdout.strip()
    if not head:
        pytest.skip("not a git checkout")
    assert stale.staleness({"name": "bench_servo", "git_revision": head}) == (0, "current")
    assert stale.staleness({"name": "bench_servo", "git_revision": head + "+dirty"})[1] == \
        "measured on uncommitted code"
    assert stale.staleness({"name": "bench_servo", "git_revision": "unknown"})[0] is None
    first = subprocess.run(["git", "rev-list", "--max-parents=0", "HEAD"], cwd=ROOT, capture_output=True,
                           text=True).stdout.split()[0]
    n, verdict = stale.staleness({"name": "bench_servo", "git_revision": first[:7]})
    assert n > 0 and verdict.startswith("stale: ")


@pytest.mark.parametrize("name", ["bench_defaults", "bench_missions", "bench_outdated", "bench_switching"])
def test_a_summary_is_what_its_rows_say(name, monkeypatch):
    """For the benchmarks whose summary is a function of their rows, the summary in the results file
    (the README's cell) is recomputed from the rows: a figure edited in a row, or in the summary,
    fails here."""
    doc = json.loads((ROOT / "benchmarks" / "results" / f"{name}.json").read_text())
    monkeypatch.syspath_prepend(str(ROOT / "benchmarks"))
    mod = _module(name)
    if hasattr(mod, "os"):  # a summary that names the machine's CPUs names the recorded ones
        monkeypatch.setattr(mod.os, "cpu_count", lambda: doc["machine"]["cpus"])
    args = (doc["meta"]["wind_std_m_s"],) if name == "bench_switching" else ()
    assert mod.summary(doc["rows"], *args) == doc["summary"]


def test_an_edited_row_figure_fails_the_check():
    doc = json.loads((ROOT / "benchmarks" / "results" / "bench_defaults.json").read_text())
    import sys

    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        mod = _module("bench_defaults")
    finally:
        sys.path.remove(str(ROOT / "benchmarks"))
    rows = [dict(r) for r in doc["rows"]]
    row = next(r for r in rows if r.get("memory"))
    row["memory"] = 999
    assert mod.summary(rows) != mod.summary(doc["rows"])
