"""End to end: ``servonav demo --quick`` and every subcommand on the shipped (small) demo mission.

Each command runs as a user runs it (a subprocess, not on a terminal: progress bars stay quiet) and its
JSON keys are those of INTERFACE.md.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from servonav.apps.demo import install_demo
from servonav.synth import demo_textures

DATA = Path(__file__).resolve().parents[1] / "src" / "servonav" / "data"
PLAN_KEYS = ("d_min_m", "nodes_initial", "reinitializations", "edges_evaluated", "edges_rejected",
             "memory_size", "path_poses", "seconds", "mission")
NAV_KEYS = ("reached_goal", "final_pose", "final_position_error_m", "memory_updates", "iterations",
            "trajectory", "seconds", "mission", "costs", "velocity_norms", "switch_iterations")


def servonav(*args: str, cwd: Path | None = None, timeout: float = 240) -> subprocess.CompletedProcess:
    r = subprocess.run([sys.executable, "-m", "servonav.cli", *args], capture_output=True, text=True,
                       cwd=cwd, timeout=timeout)
    return r


def _ok(r: subprocess.CompletedProcess) -> str:
    assert r.returncode == 0, f"exit {r.returncode}\n{r.stdout}\n{r.stderr}"
    assert "Traceback" not in r.stderr
    assert not any(c in r.stderr for c in "━█▏"), "a progress bar was drawn off a terminal"
    return r.stdout


@pytest.fixture(scope="module")
def demo(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("demo") / "out"
    stdout = _ok(servonav("demo", "--out", str(out), "--quick"))
    assert "report.html" in stdout and str(out.resolve() / "report.html") in stdout
    return out


def test_shipped_data_is_small_and_regenerates():
    files = sorted(DATA.glob("*.png"))
    assert {p.name for p in files} == {"demo.png", "demo_newer.png"}
    assert sum(p.stat().st_size for p in files) < 1.5e6
    model, newer = demo_textures()
    for path, img in zip(files, (model, newer), strict=True):
        shipped = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
        assert shipped.shape == img.shape
        assert np.abs(shipped.astype(float) - img).mean() < 0.5  # deterministic generator
    diff = np.abs(model.astype(float) - newer)
    assert 5 < diff.mean() < 60  # the newer survey differs, but it is the same place


def test_install_demo_copies_the_mission_and_textures(tmp_path):
    path = install_demo(tmp_path, quick=False)
    assert path.name == "demo.toml"
    assert {p.name for p in tmp_path.iterdir()} == {"demo.toml", "demo.png", "demo_newer.png"}


def test_quick_demo_plans_navigates_and_reports(demo):
    plan = json.loads((demo / "plan.json").read_text())
    nav = json.loads((demo / "navigation.json").read_text())
    for k in PLAN_KEYS:
        assert k in plan, k
    for k in NAV_KEYS:
        assert k in nav, k
    assert plan["memory_size"] >= 3 and len(plan["path_poses"]) == plan["memory_size"]
    assert (demo / "memory" / "manifest.json").is_file()
    assert nav["reached_goal"] and nav["final_position_error_m"] < 2e-3
    assert nav["memory_updates"] == plan["memory_size"] - 1
    for name in ("trajectory.png", "cost_velocity.png", "domain.png", "memory_strip.png", "comparison.png"):
        assert (demo / name).stat().st_size > 10_000, name
    html = (demo / "report.html").read_text()
    assert html.count("<img ") == 5 and "reached the goal" in html
    assert not list(demo.glob("demo*.png"))  # the textures stay in input/, out of the report


def test_full_demo_reaches_the_goal(tmp_path):
    """The README's first command: the whole demo mission, around its textureless patch, in the
    newer world; the lost check must not stop a robot that follows its memory."""
    out = tmp_path / "out"
    _ok(servonav("demo", "--out", str(out)))
    plan = json.loads((out / "plan.json").read_text())
    nav = json.loads((out / "navigation.json").read_text())
    assert plan["edges_rejected"] > 0  # the patch bends the path
    assert nav["reached_goal"], nav["reason"]
    assert nav["final_position_error_m"] < 2e-3
    assert nav["memory_updates"] == plan["memory_size"] - 1


@pytest.fixture(scope="module")
def mission(demo) -> Path:
    return demo / "input" / "demo_quick.toml"


def test_plan_command(mission, tmp_path):
    out = tmp_path / "plan"
    stdout = _ok(servonav("plan", str(mission), "--out", str(out)))
    plan = json.loads((out / "plan.json").read_text())
    for k in PLAN_KEYS:
        assert k in plan, k
    assert plan["nodes_initial"] >= 9 and plan["memory_size"] >= 3
    assert (out / "memory" / "manifest.json").is_file() and "plan.json" in stdout


def test_navigate_command(mission, demo, tmp_path):
    out = tmp_path / "nav"
    stdout = _ok(servonav("navigate", str(mission), "--memory", str(demo / "memory"), "--out", str(out)))
    assert "reached the goal" in stdout and "hint:" not in stdout
    nav = json.loads((out / "navigation.json").read_text())
    for k in NAV_KEYS:
        assert k in nav, k
    assert nav["reached_goal"] and nav["final_position_error_m"] < 2e-3
    assert len(nav["trajectory"]) >= 2 and len(nav["final_pose"]) == 6


def test_navigate_refuses_a_memory_of_another_mission(mission, demo, tmp_path):
    other = tmp_path / "other.toml"
    # the field profile derives planning.delta = 0.6 ground px; named 0.8 px, the memory differs
    other.write_text(mission.read_text().replace("[servo]\n", '[planning]\ndelta = "0.8 px"\n\n[servo]\n'))
    for tex in ("demo.png", "demo_newer.png"):
        (tmp_path / tex).write_bytes((mission.parent / tex).read_bytes())
    r = servonav("navigate", str(other), "--memory", str(demo / "memory"), "--out", str(tmp_path / "o"))
    assert r.returncode == 2 and "mission_digest" in r.stderr and "Traceback" not in r.stderr


def test_a_lost_navigation_says_so_in_the_units_of_its_scale(mission, demo, tmp_path):
    """A world unlike the model (the newer survey shifted by a third of the print): the robot is lost,
    the verdict names the goal tolerance and its source, lengths are in millimetres (a 25 cm scale),
    and no hint: the field profile already sets every key for a model from another date."""
    lost = tmp_path / "lost.toml"
    lost.write_text(mission.read_text().replace('"demo_newer.png"', '"shifted.png"'))
    (tmp_path / "demo.png").write_bytes((mission.parent / "demo.png").read_bytes())
    newer = cv2.imread(str(mission.parent / "demo_newer.png"))
    cv2.imwrite(str(tmp_path / "shifted.png"), np.roll(newer, (210, 330), axis=(0, 1)))
    out = tmp_path / "o"
    stdout = _ok(servonav("navigate", str(lost), "--memory", str(demo / "memory"), "--out", str(out)))
    nav = json.loads((out / "navigation.json").read_text())
    assert nav["outcome"] in ("lost", "diverged", "budget") and not nav["reached_goal"], nav["reason"]
    assert "hint:" not in stdout
    assert re.search(r"did not reach the goal \(tolerance 3\.333 mm, derived: servo\.goal_tolerance\)",
                     stdout), stdout
    assert re.search(r"final error \d+\.\d{3} mm, travelled", stdout)  # in millimetres at 25 cm


def test_domain_command(mission, tmp_path):
    out = tmp_path / "dom"
    _ok(servonav("domain", str(mission), "--out", str(out)))
    dom = json.loads((out / "domain.json").read_text())
    assert len(dom["extents_m"]) == 8 and dom["d_min_m"] == min(dom["extents_m"]) > 0
    assert dom["seconds"] > 0
    _ok(servonav("report", str(out)))
    assert (out / "domain.png").is_file() and (out / "report.html").is_file()


def test_servo_command(mission, tmp_path):
    text = mission.read_text().split("[[goals]]")[0]
    text += ("[initial]\npose = [0.008, -0.006, 0.25, 3.141592653589793, 0.0, 0.0]\n"
             "[desired]\npose = [0.0, 0.0, 0.25, 3.141592653589793, 0.0, 0.0]\n")
    task = mission.parent / "task.toml"
    task.write_text(text)
    out = tmp_path / "servo"
    _ok(servonav("servo", str(task), "--out", str(out), "--config", "hybrid"))
    res = json.loads((out / "servo.json").read_text())
    assert res["converged"] and res["position_error_m"] < 1e-3 and res["ms_per_iteration"] > 0
    _ok(servonav("report", str(out)))
    assert (out / "servo_cost_velocity.png").is_file()


def test_teach_and_repeat_commands(mission, tmp_path):
    teach = tmp_path / "teach"
    _ok(servonav("teach", str(mission), "--out", str(teach)))
    t = json.loads((teach / "teach.json").read_text())
    for k in ("memory_size", "path_poses", "seconds"):
        assert k in t
    assert t["memory_size"] >= 2 and (teach / "memory" / "manifest.json").is_file()
    rep = tmp_path / "repeat"
    _ok(servonav("repeat", str(mission), "--memory", str(teach / "memory"), "--out", str(rep),
                 "--round-trip"))
    nav = json.loads((rep / "navigation.json").read_text())
    for k in NAV_KEYS:
        assert k in nav, k
    assert len(nav["legs"]) == 2
    # measured (field profile): 0.05 mm and 1.5 mm; within 2 ground pixels (1/600 m at 25 cm, f = 150)
    for leg in nav["legs"]:
        assert leg["reached_goal"] and leg["final_position_error_m"] < 2 * 0.25 / 150, leg
    assert nav["profile"] == "field" and nav["settings"]["servo.eps_d"]["source"] == "derived"
    _ok(servonav("report", str(teach)))
    assert (teach / "trajectory.png").is_file() and (teach / "memory_strip.png").is_file()


def test_every_subcommand_has_help():
    for cmd in ("demo", "servo", "domain", "plan", "navigate", "teach", "repeat", "report"):
        out = _ok(servonav(cmd, "--help"))
        assert "usage:" in out and ("--out" in out or cmd == "report")
