"""The newer surfaces under careless or hostile input: route names, damaged MCAP logs, the robot link's
options, an --out that cannot be written. Each refused with exit 2 and one line naming the option, key
or file and the reason."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest

from servonav.cli import main
from servonav.mission import MissionError, load_mission

HERE = Path(__file__).resolve().parent
DATA = HERE.parents[0] / "src" / "servonav" / "data"
THESIS_QUICK = HERE / "data" / "thesis_quick.toml"


def quick(folder: Path, extra: str = "") -> Path:
    for tex in ("demo.png", "demo_newer.png"):
        shutil.copy(DATA / tex, folder / tex)
    p = folder / "m.toml"
    p.write_text(THESIS_QUICK.read_text() + extra)
    return p


def one_line_error(capsys, rc: int, *words: str) -> str:
    err = capsys.readouterr().err
    assert rc == 2, err
    assert "Traceback" not in err and "internal error" not in err, err
    line = err.strip().splitlines()[-1]
    for w in words:
        assert w in line, line
    return line


@pytest.mark.parametrize("name", ["..", ".", ".hidden"])
def test_a_route_name_cannot_leave_the_routes_folder(tmp_path, name):
    p = quick(tmp_path, f'\n[[routes]]\ngoals = [0, 1]\nname = "{name}"\n')
    with pytest.raises(MissionError) as info:
        load_mission(p)
    assert info.value.key == "routes[0].name"


def test_route_names_that_differ_only_in_case_collide(tmp_path):
    p = quick(tmp_path, '\n[[routes]]\ngoals = [0, 1]\nname = "North"\n'
                        '[[routes]]\ngoals = [1, 0]\nname = "north"\n')
    with pytest.raises(MissionError, match="listed twice") as info:
        load_mission(p)
    assert info.value.key == "routes[1].name"


@pytest.fixture(scope="module")
def planned(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("surfaces")
    assert main(["plan", str(quick(d)), "--out", str(d / "plan")]) == 0
    return d


def _twist_mcap(path: Path) -> None:
    from mcap_ros2.writer import Writer

    with open(path, "wb") as f:
        w = Writer(f)
        schema = w.register_msgdef("geometry_msgs/msg/Twist", "geometry_msgs/Vector3 linear\n"
                                   "geometry_msgs/Vector3 angular\n================================\n"
                                   "MSG: geometry_msgs/Vector3\nfloat64 x\nfloat64 y\nfloat64 z\n")
        for k in range(3):
            w.write_message("/cmd_vel", schema, {"linear": {"x": 0.1 * k, "y": 0.0, "z": 0.0},
                                                 "angular": {"x": 0.0, "y": 0.0, "z": 0.0}},
                            log_time=k * 10**8)
        w.finish()


@pytest.mark.parametrize("kind", ["random", "truncated", "empty", "eight bytes", "corrupt chunk", "twist"])
def test_a_damaged_or_wrong_mcap_log_is_refused_naming_it(planned, tmp_path, capsys, kind):
    pytest.importorskip("mcap_ros2")
    log = tmp_path / "flight.mcap"
    good = tmp_path / "good.mcap"
    _twist_mcap(good)
    data = good.read_bytes()
    log.write_bytes({"random": bytes(range(256)) * 16,
                     "truncated": data[: len(data) // 2], "empty": b"", "eight bytes": data[:8],
                     "corrupt chunk": data[:40] + bytes(len(data) - 80) + data[-40:], "twist": data}[kind])
    topic = ["--topic", "/cmd_vel"] if kind in ("twist", "corrupt chunk", "truncated") else []
    rc = main(["replay", str(planned / "m.toml"), "--memory", str(planned / "plan" / "memory"),
               "--frames", str(log), "--out", str(tmp_path / "r"), *topic])
    line = one_line_error(capsys, rc, str(log))
    if kind == "twist":
        assert "geometry_msgs/msg/Twist, not sensor_msgs/msg/Image" in line
    elif kind != "corrupt chunk":
        assert "not a readable MCAP file" in line, line


@pytest.mark.parametrize("args,option", [
    (["--mavlink", "foo"], "--mavlink"), (["--mavlink", ""], "--mavlink"),
    (["--mavlink", "udpout:127.0.0.1:99999"], "--mavlink"), (["--timeout", "0"], "--timeout"),
    (["--timeout", "-1"], "--timeout"), (["--timeout", "nan"], "--timeout"),
    (["--home-height", "inf"], "--home-height"),
])
def test_fly_options_are_checked_before_anything_runs(planned, tmp_path, capsys, args, option):
    base = {"--mavlink": "udpout:127.0.0.1:14540", "--timeout": "2"}
    for k in range(0, len(args), 2):
        base[args[k]] = args[k + 1]
    flat = [x for kv in base.items() for x in kv]
    with pytest.raises(SystemExit) as info:
        main(["fly", str(planned / "m.toml"), "--memory", str(planned / "plan" / "memory"),
              "--images", "127.0.0.1:5600", "--out", str(tmp_path / "f"), *flat])
    one_line_error(capsys, info.value.code, f"argument {option}")


@pytest.mark.parametrize("args,option", [
    (["--rate", "0"], "--rate"), (["--rate", "-5"], "--rate"), (["--rate", "nan"], "--rate"),
    (["--wait", "-1"], "--wait"), (["--mavlink-port", "99999"], "--mavlink-port"),
    (["--image-port", "-1"], "--image-port"), (["--seconds", "-1"], "--seconds"),
])
def test_vehicle_options_are_checked_before_anything_runs(planned, tmp_path, capsys, args, option):
    with pytest.raises(SystemExit) as info:
        main(["vehicle", str(planned / "m.toml"), "--out", str(tmp_path / "v"), *args])
    one_line_error(capsys, info.value.code, f"argument {option}")


def test_an_out_that_cannot_be_written_is_refused_before_any_work(planned, capsys):
    rc = main(["plan", str(planned / "m.toml"), "--out", "/proc/servonav-out"])
    one_line_error(capsys, rc, "--out", "cannot write in /proc")


def test_a_vehicle_port_in_use_names_its_option(planned, tmp_path, capsys):
    import socket

    with socket.create_server(("127.0.0.1", 0)) as busy:
        port = busy.getsockname()[1]
        rc = main(["vehicle", str(planned / "m.toml"), "--image-port", str(port), "--wait", "1",
                   "--out", str(tmp_path / "v")])
    one_line_error(capsys, rc, "--image-port", f"127.0.0.1:{port}", "choose another port")


def test_a_terminated_vehicle_writes_its_record(planned, tmp_path):
    import json
    import signal
    import subprocess
    import sys
    import time

    env = dict(os.environ, PYTHONPATH=str(HERE.parents[0] / "src"))
    p = subprocess.Popen([sys.executable, "-m", "servonav.cli", "vehicle", str(planned / "m.toml"),
                          "--image-port", "0", "--mavlink-port", "0", "--wait", "30",
                          "--out", str(tmp_path / "v")],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        line = p.stdout.readline()  # "vehicle (...) waiting: ..."
        assert "waiting" in line, line + p.stderr.read()
        time.sleep(0.3)
        p.send_signal(signal.SIGTERM)
        assert p.wait(timeout=20) == 143
    finally:
        p.kill()
        p.wait()
    rec = json.loads((tmp_path / "v" / "vehicle.json").read_text())
    assert rec["ended"] == "terminated (SIGTERM)" and rec["frames_sent"] == 0


def test_a_terminated_logged_navigation_keeps_its_record_and_log(planned, tmp_path):
    """SIGTERM while ``navigate --mcap`` flies: exit 143, navigation.json says ``interrupted`` with
    the trajectory flown so far, the MCAP log is closed and readable, no temporary file is left."""
    import json
    import signal
    import subprocess
    import sys
    import time

    pytest.importorskip("mcap_ros2")
    from mcap.reader import make_reader

    slow = tmp_path / "slow.toml"  # heavy sensor noise: every element runs its budget, seconds in all
    slow.write_text((planned / "m.toml").read_text().replace("noise_std = 1.0", "noise_std = 60.0"))
    for tex in ("demo.png", "demo_newer.png"):
        shutil.copy(planned / tex, tmp_path / tex)
    log, out = tmp_path / "nav" / "f.mcap", tmp_path / "nav"
    env = dict(os.environ, PYTHONPATH=str(HERE.parents[0] / "src"))
    p = subprocess.Popen([sys.executable, "-m", "servonav.cli", "navigate", str(slow), "--memory",
                          str(planned / "plan" / "memory"), "--out", str(out), "--mcap", str(log)],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    tmp = log.with_name(".f.mcap.tmp")
    deadline = time.time() + 180  # a loaded machine: wait for the frames, never signal before them
    while time.time() < deadline and not (tmp.exists() and tmp.stat().st_size > 200_000):
        time.sleep(0.05)
    assert tmp.exists() and tmp.stat().st_size > 200_000, "no frames logged in 180 s"
    assert p.poll() is None, "the navigation ended before the signal"
    p.send_signal(signal.SIGTERM)
    stdout, stderr = p.communicate(timeout=60)
    assert p.returncode == 143, stderr
    assert "terminated" in stderr and "Traceback" not in stderr
    nav = json.loads((out / "navigation.json").read_text())
    assert nav["outcome"] == "interrupted" and not nav["reached_goal"]
    assert nav["reason"].startswith("interrupted (SIGTERM) at element ") and len(nav["trajectory"]) > 2
    assert not tmp.exists() and log.is_file()
    with open(log, "rb") as f:
        topics = {ch.topic for _, ch, _ in make_reader(f).iter_messages()}
    assert {"/camera/image", "/cmd_vel", "/cost"} <= topics
    # and the next run works, into the same folder
    p = subprocess.run([sys.executable, "-m", "servonav.cli", "navigate", str(planned / "m.toml"),
                        "--memory", str(planned / "plan" / "memory"), "--out", str(out), "--mcap",
                        str(log)], capture_output=True, text=True, env=env, timeout=120)
    assert p.returncode == 0, p.stderr
    assert json.loads((out / "navigation.json").read_text())["outcome"] == "completed"


@pytest.mark.parametrize("times,words", [
    (["0.0", "nan", "0.2"], "'nan' is not a finite number"),
    (["0.0", "inf", "0.2"], "'inf' is not a finite number"),
    (["0.0", "0.2", "0.1"], "is before the previous frame's 0.2 s"),
])
def test_bad_frame_times_are_refused_naming_the_line(planned, tmp_path, capsys, times, words):
    import cv2
    import numpy as np

    frames = tmp_path / "frames"
    frames.mkdir()
    for k in range(3):
        cv2.imwrite(str(frames / f"f{k}.png"), np.full((120, 160), 100 + k, np.uint8))
    rows = "".join(f"f{k}.png,{t}\n" for k, t in enumerate(times))
    (frames / "times.csv").write_text("file,seconds\n" + rows)
    rc = main(["replay", str(planned / "m.toml"), "--memory", str(planned / "plan" / "memory"),
               "--frames", str(frames), "--out", str(tmp_path / "r")])
    one_line_error(capsys, rc, "times.csv", words)


def _geo_mission(tmp_path, world_box, crs="EPSG:32614", world_crs="EPSG:32614"):
    import numpy as np
    import rasterio
    from rasterio.transform import from_origin

    from servonav.synth import aerial_texture

    def tif(name, box, crs_):
        img = aerial_texture(400, 300, seed=5)
        t = from_origin(box[0], box[3], (box[2] - box[0]) / 400, (box[3] - box[1]) / 300)
        with rasterio.open(tmp_path / name, "w", driver="GTiff", width=400, height=300, count=1,
                           dtype=np.uint8, crs=crs_, transform=t) as ds:
            ds.write(img, 1)

    tif("model.tif", (620000.0, 3350000.0, 620200.0, 3350150.0), crs)
    if world_box is not None:
        tif("world.tif", world_box, world_crs)
    world = '[world]\ntexture = "world.tif"\n' if world_box is not None else ""
    p = tmp_path / "m.toml"
    p.write_text(f'profile = "thesis"\n[scene]\ntexture = "model.tif"\n{world}[camera]\nwidth = 80\n'
                 "height = 60\nfx = 100.0\n[servo]\ndof = 2\n[planning]\ndomain = 6.0\n"
                 "[[goals]]\nx = -10.0\ny = 0.0\naltitude_m = 40.0\n[[goals]]\nx = 10.0\ny = 0.0\n"
                 "altitude_m = 40.0\n")
    return p


def test_a_world_raster_that_does_not_overlap_the_scene_is_refused(tmp_path):
    p = _geo_mission(tmp_path, (630000.0, 3350000.0, 630200.0, 3350150.0))  # 10 km east
    with pytest.raises(MissionError, match="does not overlap the scene") as info:
        load_mission(p)
    assert info.value.key == "world.texture"


def test_a_geotiff_with_a_transform_but_no_crs_is_said_to_be_taken_as_metres(tmp_path):
    from servonav.errors import MissionWarning

    p = _geo_mission(tmp_path, None, crs=None)
    with pytest.warns(MissionWarning, match=r"scene\.texture: model\.tif has a geotransform but no CRS"):
        m = load_mission(p)
    assert m.frame.crs is None and m.scene.size_m == pytest.approx((200.0, 150.0))


def _vehicle(planned: Path, out: Path, env: dict):
    """A simulated vehicle on free ports: the process and the (MAVLink, images) addresses it prints."""
    import re
    import subprocess
    import sys

    p = subprocess.Popen([sys.executable, "-m", "servonav.cli", "vehicle", str(planned / "m.toml"),
                          "--image-port", "0", "--mavlink-port", "0", "--wait", "20", "--seconds", "30",
                          "--rate", "200", "--out", str(out)], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, env=env)
    line = p.stdout.readline()
    m = re.search(r"udpin:([\d.]+):(\d+), images tcp ([\d.]+):(\d+)", line)
    assert m, line + p.stderr.read()
    return p, f"udpout:{m.group(1)}:{m.group(2)}", f"{m.group(3)}:{m.group(4)}"


@pytest.mark.parametrize("sig", ["SIGTERM", "SIGKILL"])
def test_fly_stopped_at_a_seeded_moment_leaves_its_record_whole_or_absent(planned, tmp_path, sig):
    import json
    import random
    import signal
    import subprocess
    import sys
    import time

    pytest.importorskip("pymavlink")
    pytest.importorskip("mcap_ros2")
    from mcap.reader import make_reader

    env = dict(os.environ, PYTHONPATH=str(HERE.parents[0] / "src"))
    out = tmp_path / "fly"
    for attempt in range(2):  # the second run, after the signal, must work
        veh, mav, img = _vehicle(planned, tmp_path / f"veh{attempt}", env)
        try:
            p = subprocess.Popen([sys.executable, "-m", "servonav.cli", "fly", str(planned / "m.toml"),
                                  "--memory", str(planned / "plan" / "memory"), "--mavlink", mav,
                                  "--images", img, "--timeout", "5", "--mcap", str(out / "f.mcap"),
                                  "--out", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                 text=True, env=env)
            if attempt == 0:
                time.sleep(random.Random(f"fly-{sig}").uniform(1.5, 2.5))
                if p.poll() is None:
                    p.send_signal(getattr(signal, sig))
            _, err = p.communicate(timeout=120)
        finally:
            veh.kill()
            veh.wait()
        assert "Traceback" not in err, err
        if attempt == 0 and p.returncode in (143, -9, -15):  # -15: before the handler (a slow start)
            visible = [e for e in out.iterdir() if not e.name.startswith(".")] if out.exists() else []
            for e in visible:  # whole or absent
                if e.suffix == ".json":
                    assert json.loads(e.read_text())["outcome"] in ("interrupted", "completed", "lost")
                elif e.suffix == ".mcap":
                    with open(e, "rb") as f:
                        assert sum(1 for _ in make_reader(f).iter_messages()) > 0
            if p.returncode == 143:
                assert {e.name for e in visible} >= {"navigation.json", "f.mcap"}
                assert not (out / ".f.mcap.tmp").exists()
        else:
            assert p.returncode == 0, err
    assert json.loads((out / "navigation.json").read_text())["memory_size"] >= 2
