"""Figures and the self-contained HTML report, checked in headless Chromium when it is installed."""

from __future__ import annotations

import base64
import json
import re
import shutil
import subprocess
from pathlib import Path

import cv2
import numpy as np
import pytest

from servonav.cli import main
from servonav.geometry import matrix_to_pose, pose_to_matrix
from servonav.io import write_json
from servonav.memory import SensoryMemory, camera_sensor, feature_info
from servonav.mission import load_mission
from servonav.pns import navigate_mission
from servonav.render import render
from servonav.report import FIGURES, make_figures, write_report
from servonav.synth import aerial_texture

MISSION = """\
[scene]
texture = "tex.png"
size_m = [0.8, 0.6]

[world]
texture = "newer.png"
gain = 1.1
offset = -5.0

[camera]
width = 160
height = 120
fx = 200.0
fy = 200.0

[servo]
eps_o = 0.001
eps_t = 600
eps_v = 0.00001

[[goals]]
pose = [-0.03, 0.0, 0.25, 3.141592653589793, 0.0, 0.0]

[[goals]]
pose = [0.03, 0.01, 0.25, 3.141592653589793, 0.0, 0.0]
"""
EXPECTED = ["trajectory.png", "cost_velocity.png", "domain.png", "memory_strip.png", "comparison.png"]


def _outputs(folder: Path) -> Path:
    """A small mission's output folder: a straight-line memory, hand-made plan/domain JSON (as in
    contracts.md) and a real navigation.json."""
    folder.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(folder / "tex.png"), aerial_texture(640, 480, seed=3))
    cv2.imwrite(str(folder / "newer.png"), aerial_texture(640, 480, seed=3, newer=True, change_amount=0.3))
    (folder / "mission.toml").write_text(MISSION)
    m = load_mission(folder / "mission.toml")
    a, b = matrix_to_pose(m.goals[0]), matrix_to_pose(m.goals[1])
    poses = [a + (b - a) * s for s in np.linspace(0, 1, 7)]
    imgs = [render(m.scene, m.camera, pose_to_matrix(p))[0] for p in poses]
    memory = SensoryMemory(poses, imgs, camera_sensor(m.camera), feature_info(m.settings.feature),
                           m.digest(), [0, len(poses) - 1])
    memory.save(folder / "memory")
    lattice = [[x, y, 0.25] for x in np.linspace(-0.03, 0.03, 7) for y in np.linspace(-0.025, 0.035, 7)]
    mission = str((folder / "mission.toml").resolve())
    write_json(folder / "plan.json", {
        "mission": mission, "d_min_m": 0.01, "nodes_initial": 49, "reinitializations": 0,
        "edges_evaluated": 7, "edges_rejected": 1, "memory_size": 7, "path_poses": poses, "seconds": 1.5,
        "goal_poses": [a, b], "time_split_s": {"domain": 1.0, "tessellation": 0.0, "graph": 0.0,
                                               "search": 0.01, "memory": 0.1, "navigability": 0.4},
        "rejected_edges": [[lattice[0], lattice[8]]], "lattice_positions": lattice})
    center = (a + b) / 2
    write_json(folder / "domain.json", {
        "mission": mission, "extents_m": [0.012, 0.01, 0.014, 0.016, 0.012, 0.01, 0.012, 0.018],
        "d_min_m": 0.01, "seconds": 2.0, "config": "virtual", "dof": [0, 1],
        "directions": [[np.cos(t), np.sin(t)] for t in np.arange(8) * np.pi / 4], "center_pose": center,
        "delta_m": 0.002})
    res, data = navigate_mission(m, memory)
    write_json(folder / "navigation.json", data)
    return folder


@pytest.fixture(scope="module")
def outputs(tmp_path_factory) -> Path:
    folder = _outputs(tmp_path_factory.mktemp("report") / "out")
    make_figures(folder)
    return folder


def test_navigation_fixture_is_real(outputs):
    nav = json.loads((outputs / "navigation.json").read_text())
    assert nav["reached_goal"] and nav["final_position_error_m"] < 1e-3
    assert len(nav["switch_iterations"]) == 6


def test_every_figure_is_drawn(outputs):
    for name in EXPECTED:
        img = cv2.imread(str(outputs / name))
        assert img is not None, name
        h, w = img.shape[:2]
        assert w >= 400 and h >= 200, (name, img.shape)
        assert img.std() > 10, f"{name} looks blank"


def test_trajectory_figure_shows_the_scene(outputs):
    img = cv2.imread(str(outputs / "trajectory.png"), cv2.IMREAD_GRAYSCALE)
    # The texture under the poses makes a busy picture, not a plain white plot.
    assert (img < 200).mean() > 0.3


def test_report_is_self_contained(outputs):
    path = write_report(outputs)
    text = path.read_text()
    pngs = sorted(outputs.glob("*.png"))
    imgs = re.findall(r'<img [^>]*src="data:image/png;base64,([^"]+)"', text)
    assert len(imgs) == len(pngs) >= len(EXPECTED)
    for b64 in imgs:
        data = base64.b64decode(b64)
        assert cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR) is not None
    assert "http://" not in text and "https://" not in text  # nothing to fetch
    for key in ("d_min_m", "edges_rejected", "final_position_error_m", "extents_m", "time_split_s"):
        assert key in text
    for name in EXPECTED:
        assert FIGURES[name].split(" ")[0] in text


def test_report_command_regenerates_missing_figures(outputs, tmp_path, capsys):
    folder = tmp_path / "copy"
    shutil.copytree(outputs, folder)
    (folder / "trajectory.png").unlink()
    (folder / "report.html").unlink(missing_ok=True)
    assert main(["report", str(folder)]) == 0
    assert (folder / "trajectory.png").is_file() and (folder / "report.html").is_file()
    assert "report.html" in capsys.readouterr().out


def test_report_without_the_scene_still_draws(outputs, tmp_path):
    folder = tmp_path / "moved"
    folder.mkdir()
    for name in ("plan.json", "navigation.json"):
        data = json.loads((outputs / name).read_text())
        data["mission"] = str(tmp_path / "gone.toml")
        write_json(folder / name, data)
    drawn = {p.name for p in make_figures(folder)}
    assert {"trajectory.png", "cost_velocity.png"} <= drawn
    assert "comparison.png" not in drawn  # needs the scene and world: skipped, not faked


def test_report_of_a_missing_folder_is_bad_input(tmp_path, capsys):
    assert main(["report", str(tmp_path / "nothing")]) == 2
    assert "not found" in capsys.readouterr().err


CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


@pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed (Debian package 'chromium')")
def test_report_shows_every_figure_in_chromium(outputs, tmp_path):
    path = write_report(outputs)
    n = len(re.findall(r"<img ", path.read_text()))
    cmd = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
           "--disable-component-update", "--disable-sync", "--no-first-run", "--disable-dev-shm-usage",
           f"--user-data-dir={tmp_path / 'profile'}", "--virtual-time-budget=10000", "--dump-dom",
           path.resolve().as_uri()]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    body = re.search(r"<body[^>]*>", r.stdout)
    assert body, r.stdout[:500]
    total = re.search(r'data-images-total="(\d+)"', body.group(0))
    decoded = re.search(r'data-images-decoded="(\d+)"', body.group(0))
    assert total and decoded, body.group(0)
    assert int(total.group(1)) == n >= len(EXPECTED)
    assert int(decoded.group(1)) == n


def test_trajectory_figure_keeps_north_up_and_east_right(tmp_path):
    """A known trajectory over a known texture lands on the right pixels: a flipped axis (texture
    origin, X or Y) or a transposed image moves the green line off the white north-east quadrant."""
    from servonav.report.figures import COLORS, trajectory_figure
    from servonav.scene import PlanarScene

    tex = np.full((200, 200), 40, np.uint8)  # dark, except the north-east quadrant
    tex[:100, 100:] = 255  # rows from the top = north, columns from the left = west
    scene = PlanarScene(tex, (0.4, 0.4))
    traj = [[0.03 + 0.15 * s, 0.05 + 0.1 * s, 0.25, np.pi, 0, 0] for s in np.linspace(0, 1, 20)]
    path = trajectory_figure(tmp_path / "t.png", scene, navigation={
        "trajectory": traj, "goal_poses": [[-0.15, -0.15, 0.25, np.pi, 0, 0], traj[-1]]})
    img = cv2.imread(str(path))[..., ::-1].astype(int)  # RGB
    green = np.array([int(COLORS["trajectory"][i:i + 2], 16) for i in (1, 3, 5)])
    # the scene area of the figure, from its three dark quadrants
    dark = np.all((img > 50) & (img < 75), axis=-1)  # the dark texture (value 40 at alpha 0.9)
    drows, dcols = np.nonzero(dark)
    top, bottom = np.percentile(drows, [0.5, 99.5])
    left, right = np.percentile(dcols, [0.5, 99.5])
    rows, cols = np.nonzero(np.abs(img - green).sum(axis=-1) < 40)
    inside = (rows > top) & (rows < bottom) & (cols > left) & (cols < right)  # not the legend's
    rows, cols = rows[inside], cols[inside]
    assert len(rows) > 50
    mid_r, mid_c = (top + bottom) / 2, (left + right) / 2
    assert rows.max() < mid_r + 3 and cols.min() > mid_c - 3  # the line is in the north-east quadrant
    # north-east is white under the line; south-west dark
    assert img[int(rows.mean()), int(cols.mean()) + 12].mean() > 200
    assert img[int(2 * mid_r - rows.mean()), int(2 * mid_c - cols.mean())].mean() < 90
    # and it rises to the right with the slope of the data (0.1 m north per 0.15 m east)
    slope = np.polyfit(cols, rows, 1)[0]  # image rows grow southwards
    assert abs(slope + 0.1 / 0.15) < 0.1, slope
