import json
import subprocess
import sys

import cv2
import pytest

from servonav.cli import main
from servonav.synth import aerial_texture

TASK = """
[scene]
texture = "tex.png"
size_m = [0.8, 0.6]

[world]
gain = 1.2
offset = -10.0
noise_std = 1.0

[camera]
width = 160
height = 120
fx = 200.0
fy = 200.0

[servo]
feature = "zn"
dof = 2
eps_o = 0.001

[initial]
pose = [0.012, -0.008, 0.25, 3.141592653589793, 0.0, 0.0]

[desired]
pose = [0.0, 0.0, 0.25, 3.141592653589793, 0.0, 0.0]
"""


@pytest.fixture()
def task(tmp_path):
    cv2.imwrite(str(tmp_path / "tex.png"), aerial_texture(640, 480, seed=3))
    p = tmp_path / "task.toml"
    p.write_text(TASK)
    return p


@pytest.mark.parametrize("config", ["virtual", "hybrid", "real"])
def test_servo_command_writes_json(task, tmp_path, config):
    out = tmp_path / f"out-{config}"
    assert main(["servo", str(task), "--out", str(out), "--config", config]) == 0
    res = json.loads((out / "servo.json").read_text())
    for key in ("converged", "iterations", "final_pose", "position_error_m", "rotation_error_rad",
                "seconds", "ms_per_iteration"):
        assert key in res
    if config == "virtual":
        assert res["converged"] and res["position_error_m"] < 5e-4


def test_a_pose_off_in_a_dof_the_servo_leaves_out_is_warned_of(task, tmp_path, capsys):
    """A 2-DoF task whose initial camera is tilted 5°: no task corrects the tilt, and the command says
    so in one line (with the view shift it causes) before it runs; a nadir one says nothing."""
    assert main(["servo", str(task), "--out", str(tmp_path / "a")]) == 0
    assert "warning" not in capsys.readouterr().err
    tilted = "pose = [0.012, -0.008, 0.25, 3.0543261909900767, 0.0, 0.0]"  # pi - 5 degrees about x
    task.write_text(TASK.replace("pose = [0.012, -0.008, 0.25, 3.141592653589793, 0.0, 0.0]", tilted))
    assert main(["servo", str(task), "--out", str(tmp_path / "b")]) == 0
    err = capsys.readouterr().err
    assert "servonav servo: warning: " in err and "desired: differs from the robot's start in wx by" in err
    assert "(vx, vy) does not control" in err and "about 0.0219 m" in err and "Traceback" not in err


def test_bad_task_exit_code_2(task, tmp_path, capsys):
    task.write_text(TASK.replace("fx = 200.0", "fx = -3.0"))
    assert main(["servo", str(task), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "task.toml" in err and "camera.fx" in err and "Traceback" not in err


def test_console_script_help():
    r = subprocess.run([sys.executable, "-m", "servonav.cli", "--help"], capture_output=True, text=True)
    assert r.returncode == 0 and "servo" in r.stdout and "plan" in r.stdout


def test_unwritable_output_is_a_clear_error(task, capsys):
    assert main(["servo", str(task), "--out", "/proc/servonav-cannot-write-here"]) == 2
    err = capsys.readouterr().err
    assert "/proc/servonav-cannot-write-here" in err and "Traceback" not in err


def test_the_robots_altimeter_holds_the_height_of_a_servo_task(task, tmp_path, capsys):
    """``servonav servo`` runs the navigation's sensor holds: with ``[world] altimeter_std_m`` a 4-DoF
    task started 3 cm high is brought to the desired height by the altimeter and servoes x, y and yaw;
    without it the image servoes vz too."""
    text = task.read_text().replace("dof = 2", "dof = 4").replace(
        "[0.012, -0.008, 0.25,", "[0.012, -0.008, 0.28,")
    runs = {}
    for name, extra in (("altimeter", "altimeter_std_m = 0.0001\n"), ("none", "")):
        p = tmp_path / f"{name}.toml"
        p.write_text(text.replace("[world]\n", "[world]\n" + extra))
        out = tmp_path / name
        assert main(["servo", str(p), "--out", str(out), "--config", "hybrid"]) == 0
        runs[name] = json.loads((out / "servo.json").read_text())
    held, plain = runs["altimeter"], runs["none"]
    assert held["held_height"] and 2 not in held["dof"] and held["converged"]
    assert abs(held["final_pose"][2] - 0.25) < 5e-4
    assert plain["held_height"] is None and 2 in plain["dof"]
    assert "sensor hold:" in capsys.readouterr().out
