"""Outputs for GIS and robot tools, and recorded flights: GeoJSON in the raster's CRS (read back with
shapely), MCAP logs with ROS 2 schemas (read back with rosbags, an independent reader), replay of
recorded frames (a folder and an MCAP file) through the navigation stage."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from servonav.cli import main
from servonav.geometry import pose_to_matrix, rotation_from_thetau
from servonav.mission import load_mission
from servonav.render import render

rasterio = pytest.importorskip("rasterio")
shapely = pytest.importorskip("shapely")
pytest.importorskip("mcap_ros2")
from test_geo import MISSION, MODEL_BOX, UTM, place, write_geotiff  # noqa: E402

GOALS = ("[[goals]]\neasting = 620088.0\nnorthing = 3350078.0\naltitude_m = 50.0\n"
         "[[goals]]\neasting = 620112.0\nnorthing = 3350084.0\naltitude_m = 50.0\n"
         "[start]\neasting = 620089.5\nnorthing = 3350077.0\naltitude_m = 50.0\n")


@pytest.fixture(scope="module")
def flown(tmp_path_factory):
    """A plan and a navigation recorded to MCAP over a UTM 14N GeoTIFF."""
    from servonav.synth import aerial_texture

    d = tmp_path_factory.mktemp("flown")
    write_geotiff(d / "model.tif", place(aerial_texture(800, 640, seed=11), MODEL_BOX, 0.25), MODEL_BOX)
    (d / "m.toml").write_text(MISSION.format(world="", goals=GOALS))
    assert main(["plan", str(d / "m.toml"), "--out", str(d / "plan")]) == 0
    assert main(["navigate", str(d / "m.toml"), "--memory", str(d / "plan" / "memory"),
                 "--out", str(d / "nav"), "--mcap", str(d / "nav" / "flight.mcap")]) == 0
    return d


def test_geojson_in_the_raster_crs_round_trips_through_shapely(flown):
    from shapely.geometry import mapping, shape

    plan = json.loads((flown / "plan" / "plan.json").read_text())
    nav = json.loads((flown / "nav" / "navigation.json").read_text())
    origin = np.array(plan["frame"]["origin"])
    for name, data in (("plan/plan.geojson", plan), ("nav/navigation.geojson", nav)):
        fc = json.loads((flown / name).read_text())
        assert fc["type"] == "FeatureCollection"
        assert fc["crs"]["properties"]["name"] == "urn:ogc:def:crs:EPSG::32614"
        kinds = {}
        for f in fc["features"]:
            geom = shape(f["geometry"])
            assert geom.is_valid and not geom.is_empty
            assert shape(mapping(geom)).equals(geom)  # round trip
            kinds.setdefault(f["properties"]["kind"], []).append(geom)
        memory = kinds["memory"]
        poses = np.array(data["path_poses"] if "path_poses" in data else data["memory_poses"])
        assert len(memory) == len(poses)
        for geom, pose in zip(memory, poses, strict=True):  # map coordinates = origin + local
            np.testing.assert_allclose([geom.x, geom.y], pose[:2] + origin, atol=1e-6)
        assert kinds["path"][0].geom_type == "LineString" and len(kinds["goal"]) == 2
        assert MODEL_BOX[0] < kinds["goal"][0].x < MODEL_BOX[2]
        assert MODEL_BOX[1] < kinds["goal"][0].y < MODEL_BOX[3]
    fc = json.loads((flown / "plan" / "plan.geojson").read_text())
    assert {"lattice"} <= {f["properties"]["kind"] for f in fc["features"]}
    traj = [f for f in json.loads((flown / "nav" / "navigation.geojson").read_text())["features"]
            if f["properties"]["kind"] == "trajectory"]
    assert len(shape(traj[0]["geometry"]).coords) == len(nav["trajectory"])


def test_mcap_read_back_by_rosbags(flown):
    from rosbags.highlevel import AnyReader

    nav = json.loads((flown / "nav" / "navigation.json").read_text())
    with AnyReader([flown / "nav" / "flight.mcap"]) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        types = {c.topic: c.msgtype for c in reader.connections}
        last = {}
        for conn, _t, raw in reader.messages():
            last[conn.topic] = reader.deserialize(raw, conn.msgtype)
    n = nav["iterations"]
    assert types == {"/camera/image": "sensor_msgs/msg/Image", "/camera/desired": "sensor_msgs/msg/Image",
                     "/cmd_vel": "geometry_msgs/msg/TwistStamped",
                     "/true_pose": "geometry_msgs/msg/PoseStamped", "/cost": "std_msgs/msg/Float64",
                     "/memory_index": "std_msgs/msg/Int32"}
    elements = nav["memory_updates"] + 1
    assert counts["/camera/image"] == n  # one frame per iteration (no drops in this world)
    assert counts["/cmd_vel"] == n - elements  # the iteration that converges on an element sends none
    assert counts["/true_pose"] == counts["/cmd_vel"] + 1  # the start, then after every command
    assert counts["/cost"] == counts["/memory_index"] == len(nav["costs"]) == n
    assert counts["/camera/desired"] == len(set(nav["memory_index"])) == elements
    img = last["/camera/image"]
    assert (img.width, img.height, img.encoding) == (80, 60, "mono8") and len(img.data) == 80 * 60
    p = last["/true_pose"].pose.position
    np.testing.assert_allclose([p.x, p.y, p.z], nav["final_pose"][:3], atol=1e-9)
    assert last["/memory_index"].data == nav["memory_index"][-1]
    assert last["/cost"].data == pytest.approx(nav["costs"][-1])


def _frames_near_the_memory(m, memory, offset: np.ndarray, n: int):
    """A known trajectory: a straight approach to the first memory element from ``offset`` (m, world
    XY) to a tenth of it, with a slow yaw; its frames rendered from the model."""
    frames, poses = [], []
    for k in range(n):
        s = 1.0 - 0.9 * k / (n - 1)
        pose = np.array(memory.poses[0], dtype=float)
        pose[:2] += s * offset
        img, _ = render(m.scene, m.camera, pose_to_matrix(pose))
        frames.append(img)
        poses.append(pose)
    return frames, poses


def _check_points_back(rows, poses, memory):
    """Every command's ground velocity points from the frame's pose to its memory element."""
    cosines = []
    for row, pose in zip(rows, poses, strict=False):
        R = rotation_from_thetau(pose[3:6])
        v = (R @ np.asarray(row["command"][:3]))[:2]
        to_mem = np.asarray(memory.poses[row["memory_index"]][:2]) - pose[:2]
        cosines.append(float(v @ to_mem / (np.linalg.norm(v) * np.linalg.norm(to_mem) + 1e-12)))
    return np.array(cosines)


def test_replay_of_frames_points_back_to_the_memory(flown, tmp_path):
    from servonav.memory import SensoryMemory

    m = load_mission(flown / "m.toml")
    memory = SensoryMemory.load(flown / "plan" / "memory")
    offset = np.array([1.2, -0.9])  # metres off the first element
    frames, poses = _frames_near_the_memory(m, memory, offset, 12)
    folder = tmp_path / "frames"
    folder.mkdir()
    lines = []
    for k, img in enumerate(frames):
        u8 = np.clip(np.rint(np.nan_to_num(img)), 0, 255).astype(np.uint8)
        cv2.imwrite(str(folder / f"f{k:04d}.png"), u8)
        lines.append(f"f{k:04d}.png,{0.1 * k:.3f}")
    (folder / "times.csv").write_text("file,seconds\n" + "\n".join(lines) + "\n")
    out = tmp_path / "replay"
    assert main(["replay", str(flown / "m.toml"), "--memory", str(flown / "plan" / "memory"),
                 "--frames", str(folder), "--out", str(out)]) == 0
    rep = json.loads((out / "replay.json").read_text())
    assert rep["frames_evaluated"] == 12 and rep["outcome"] == "frames_exhausted"
    assert rep["reason"].startswith("every recorded frame used (12 frames) at element ")
    assert "fault" not in rep["reason"]
    assert rep["frame"]["crs"] == UTM
    assert [r["time_s"] for r in rep["frames"]] == pytest.approx([0.1 * k for k in range(12)])
    cos = _check_points_back(rep["frames"], poses, memory)
    assert np.all(cos > 0.8) and np.mean(cos) > 0.9, cos
    assert all(r["memory_index"] == 0 for r in rep["frames"])  # never at rest on element 0: no switch


def test_replay_of_the_recorded_mcap(flown, tmp_path):
    """The navigation's own MCAP replayed: on the frames of the first element (before the flight
    switched) the replay sends the flight's commands again, within the mono8 rounding of the log."""
    nav = json.loads((flown / "nav" / "navigation.json").read_text())
    out = tmp_path / "replay"
    assert main(["replay", str(flown / "m.toml"), "--memory", str(flown / "plan" / "memory"),
                 "--frames", str(flown / "nav" / "flight.mcap"), "--out", str(out)]) == 0
    rep = json.loads((out / "replay.json").read_text())
    k1 = nav["switch_iterations"][0]  # iterations spent on element 0 in the flight
    assert rep["frames_evaluated"] >= k1
    rows = rep["frames"][: k1 - 1]
    norms = np.array([np.linalg.norm(r["command"]) for r in rows])
    np.testing.assert_allclose(norms[:10], nav["velocity_norms"][:10], rtol=0.05, atol=1e-3)  # m/s
    costs = np.array([r["cost"] for r in rows])
    np.testing.assert_allclose(costs[:10], nav["costs"][:10], rtol=0.05, atol=2e-4)  # rounding floor
    assert all(r["memory_index"] == 0 for r in rows)


def test_replay_bad_frames_are_exit_2(flown, tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    (tmp_path / "big").mkdir()
    cv2.imwrite(str(tmp_path / "big" / "x.png"), np.zeros((10, 12), np.uint8))
    for frames, words in ((tmp_path / "empty", "no image files"), (tmp_path / "nope.txt", "not a folder"),
                          (tmp_path / "big", "12x10 px")):
        assert main(["replay", str(flown / "m.toml"), "--memory", str(flown / "plan" / "memory"),
                     "--frames", str(frames), "--out", str(tmp_path / "o")]) == 2
        err = capsys.readouterr().err
        assert words in err and "--frames" in err and len(err.splitlines()) == 1


def test_mcap_without_the_package_is_a_clear_error(flown, tmp_path, capsys, monkeypatch):
    import servonav.mcaplog as mcaplog

    monkeypatch.setattr(mcaplog, "unavailable_reason", lambda: "MCAP logs need mcap (test)")
    assert main(["navigate", str(flown / "m.toml"), "--memory", str(flown / "plan" / "memory"),
                 "--out", str(tmp_path / "n"), "--mcap", str(tmp_path / "x.mcap")]) == 2
    err = capsys.readouterr().err
    assert "--mcap" in err and "MCAP logs need mcap" in err
    assert not (tmp_path / "n" / "navigation.json").exists()


def test_geojson_of_a_plain_picture_is_in_local_metres(tmp_path):
    from servonav.gis import feature_collection

    fc = feature_collection({"frame": {"crs": None, "origin": [0.0, 0.0]},
                             "path_poses": [[0, 0, 1, np.pi, 0, 0], [1, 0, 1, np.pi, 0, 0]],
                             "goal_poses": [[0, 0, 1, np.pi, 0, 0]]})
    assert "crs" not in fc
    assert fc["features"][0]["geometry"]["coordinates"] == [0.0, 0.0, 1.0]
    assert fc["features"][0]["properties"]["yaw_deg"] == pytest.approx(0.0)


def test_servo_records_mcap(tmp_path):
    from rosbags.highlevel import AnyReader

    from servonav.synth import aerial_texture

    cv2.imwrite(str(tmp_path / "tex.png"), aerial_texture(320, 240, seed=4))
    (tmp_path / "task.toml").write_text(
        'profile = "thesis"\n[scene]\ntexture = "tex.png"\nsize_m = [0.8, 0.6]\n'
        '[camera]\nwidth = 80\nheight = 60\n'
        "fx = 100.0\n[servo]\ndof = 2\n[initial]\npose = [0.01, -0.008, 0.25, 3.141592653589793, 0, 0]\n"
        "[desired]\npose = [0.0, 0.0, 0.25, 3.141592653589793, 0, 0]\n")
    assert main(["servo", str(tmp_path / "task.toml"), "--out", str(tmp_path / "o"),
                 "--mcap", str(tmp_path / "o" / "servo.mcap")]) == 0
    res = json.loads((tmp_path / "o" / "servo.json").read_text())
    assert res["converged"] and res["frame"] == {"crs": None, "origin": [0.0, 0.0]}
    with AnyReader([tmp_path / "o" / "servo.mcap"]) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
    assert counts["/camera/desired"] == 1 and counts["/cost"] == counts["/camera/image"] > 3
    assert counts["/true_pose"] == counts["/cmd_vel"] + 1


def test_repeat_records_mcap(tmp_path, aerial_tex):
    from rosbags.highlevel import AnyReader
    from test_ptr import MISSION as PTR_MISSION

    cv2.imwrite(str(tmp_path / "tex.png"), aerial_tex)
    (tmp_path / "m.toml").write_text(PTR_MISSION)
    assert main(["teach", str(tmp_path / "m.toml"), "--out", str(tmp_path / "t")]) == 0
    assert main(["repeat", str(tmp_path / "m.toml"), "--memory", str(tmp_path / "t" / "memory"),
                 "--out", str(tmp_path / "r"), "--mcap", str(tmp_path / "r" / "repeat.mcap")]) == 0
    nav = json.loads((tmp_path / "r" / "navigation.json").read_text())
    teach = json.loads((tmp_path / "t" / "teach.json").read_text())
    assert nav["frame"] == teach["frame"] == {"crs": None, "origin": [0.0, 0.0]}
    with AnyReader([tmp_path / "r" / "repeat.mcap"]) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
    assert counts["/cost"] == counts["/memory_index"] == len(nav["costs"]) > 0
    assert counts["/camera/desired"] == len(set(nav["memory_index"]))
    assert counts["/true_pose"] == counts["/cmd_vel"] + 1



def test_mcap_records_the_sensors_the_navigation_read(tmp_path, scene, camera):
    """A robot with an IMU and an altimeter (two memory images, 4 DoF, a start 2 cm high): the log
    holds the altimeter's readings the navigation's altitude hold took and the IMU's gravity, once per
    instant read."""
    from rosbags.highlevel import AnyReader

    from servonav.features import FeatureSpec
    from servonav.geometry import matrix_to_pose, nadir
    from servonav.mcaplog import McapRecorder
    from servonav.memory import SensoryMemory
    from servonav.navigation import hybrid_servo_navigation
    from servonav.servo import ServoSettings
    from servonav.worlds.kinematic import KinematicRobot

    poses = [nadir(-0.1, 0.0, 0.25), nadir(-0.095, 0.0, 0.25)]
    mem = SensoryMemory([matrix_to_pose(M) for M in poses], [render(scene, camera, M)[0] for M in poses],
                        {}, {})
    st = ServoSettings.make(dof=4, feature=FeatureSpec("zn"), eps_v=1e-5, eps_t=400)
    rec = McapRecorder(tmp_path / "flight.mcap")
    kin = KinematicRobot(lambda M: render(scene, camera, M), nadir(-0.1, 0.0, 0.27), altimeter=0.0, imu=0.0)
    robot = rec.wrap(kin)
    res = hybrid_servo_navigation(robot, mem, camera, st, lost_ratio=None)
    robot.gravity_direction()
    robot.gravity_direction()  # the same instant: logged once
    rec.finish(res.costs, res.memory_index)
    assert res.completed, res.reason
    values = {}
    with AnyReader([tmp_path / "flight.mcap"]) as reader:
        for conn, _t, raw in reader.messages():
            if conn.topic in ("/altitude", "/gravity"):
                values.setdefault(conn.topic, []).append(reader.deserialize(raw, conn.msgtype))
    heights = [m.data for m in values["/altitude"]]
    assert heights[0] == pytest.approx(0.27) and heights[-1] == pytest.approx(0.25, abs=1e-3)  # its move
    stamps = [(g.header.stamp.sec, g.header.stamp.nanosec) for g in values["/gravity"]]
    assert len(stamps) == len(set(stamps)) >= 2
    g = values["/gravity"][-1]
    assert (g.header.frame_id, g.vector.z) == ("camera", pytest.approx(1.0))


@pytest.mark.parametrize("moment", ["while flying", "while the log is closed"])
def test_a_log_stopped_at_any_moment_is_whole_or_absent(tmp_path, monkeypatch, moment):
    """A signal while the run records, or while the log's summary is written, leaves no
    half-written file and no temporary: the log is absent, never half."""
    pytest.importorskip("mcap_ros2")
    from servonav import mcaplog

    path = tmp_path / "f.mcap"
    if moment == "while the log is closed":
        def stopped(self, *args, **kwargs):
            self.write("/cost", {"data": 1.0}, 0.0)
            raise KeyboardInterrupt

        monkeypatch.setattr(mcaplog.McapRecorder, "finish", stopped)
    with pytest.raises(KeyboardInterrupt), mcaplog.recording(path) as rec:
        rec.write("/cost", {"data": 0.5}, 0.0)
        if moment == "while flying":
            raise KeyboardInterrupt
        rec.finish([0.5], [0])
    assert sorted(p.name for p in tmp_path.iterdir()) == []
    monkeypatch.undo()
    with mcaplog.recording(path) as rec:  # and the next run writes its log whole
        rec.finish([0.5], [0])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.mcap"]


def test_a_signal_while_the_records_are_written_waits_until_they_are_whole(tmp_path):
    """SIGTERM arriving while navigation.json and the MCAP log are written (the run over) is delivered
    once both are whole: the command still stops (Terminated), with both records complete."""
    pytest.importorskip("mcap_ros2")
    import os
    import signal

    from servonav import mcaplog
    from servonav.apps import write_records
    from servonav.cli import _sigterm_unwinds
    from servonav.errors import Terminated

    class Memory:
        measurements = [np.zeros((4, 4), np.float32)]

    class Recorder(mcaplog.McapRecorder):
        def finish(self, *args, **kwargs):
            os.kill(os.getpid(), signal.SIGTERM)  # mid-way through the log's summary
            return super().finish(*args, **kwargs)

    rec = Recorder(tmp_path / "f.mcap")
    with pytest.raises(Terminated), _sigterm_unwinds():
        write_records(tmp_path, {"outcome": "completed", "trajectory": [], "costs": [0.5, 0.25],
                                 "memory_index": [0, 0]}, rec, Memory())
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.mcap", "navigation.geojson", "navigation.json"]
    from mcap.reader import make_reader

    with open(tmp_path / "f.mcap", "rb") as f:
        assert sum(1 for _ in make_reader(f).iter_messages()) == 5  # 2 costs, 2 indices, 1 desired image
