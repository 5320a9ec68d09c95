import json

import numpy as np
import pytest

from servonav.camera import Camera
from servonav.features import FeatureSpec
from servonav.memory import SensoryMemory, camera_sensor, feature_info
from servonav.mission import MissionError


def make_memory(n=3):
    rng = np.random.default_rng(0)
    imgs = [rng.uniform(0, 255, (12, 16)).astype(np.float32) for _ in range(n)]
    imgs[0][0, 0] = np.nan
    poses = [np.array([0.01 * i, 0, 0.25, np.pi, 0, 0]) for i in range(n)]
    return SensoryMemory(poses, imgs, camera_sensor(Camera(16, 12, 20.0, 20.0)),
                         feature_info(FeatureSpec("zn")), "abc", [0, n - 1])


def test_roundtrip(tmp_path):
    mem = make_memory()
    mem.save(tmp_path / "memory")
    back = SensoryMemory.load(tmp_path / "memory", mission_digest="abc")
    assert len(back) == 3 and back.goal_indices == [0, 2]
    assert np.isnan(back.measurements[0][0, 0])
    assert np.allclose(np.nan_to_num(back.measurements[1]), np.nan_to_num(mem.measurements[1]))
    assert np.allclose(back.poses[2], mem.poses[2])


def test_corrupt_file_refused(tmp_path):
    make_memory().save(tmp_path / "m")
    f = tmp_path / "m" / "000001.npy"
    data = bytearray(f.read_bytes())
    data[-3] ^= 0xFF
    f.write_bytes(bytes(data))
    with pytest.raises(MissionError, match="checksum"):
        SensoryMemory.load(tmp_path / "m")


def test_mismatch_and_version_refused(tmp_path):
    make_memory().save(tmp_path / "m")
    with pytest.raises(MissionError, match="digest"):
        SensoryMemory.load(tmp_path / "m", mission_digest="other")
    with pytest.raises(MissionError, match="feature"):
        SensoryMemory.load(tmp_path / "m", feature=feature_info(FeatureSpec("gzn", 2.0)))
    man = json.loads((tmp_path / "m" / "manifest.json").read_text())
    man["version"] = 99
    (tmp_path / "m" / "manifest.json").write_text(json.dumps(man))
    with pytest.raises(MissionError, match="version"):
        SensoryMemory.load(tmp_path / "m")


def test_missing_element_refused(tmp_path):
    make_memory().save(tmp_path / "m")
    (tmp_path / "m" / "000002.npy").unlink()
    with pytest.raises(MissionError, match="missing"):
        SensoryMemory.load(tmp_path / "m")


def test_atomic_save_keeps_old_memory_on_failure(tmp_path):
    make_memory(2).save(tmp_path / "m")
    bad = make_memory(2)
    bad.measurements[1] = object()  # cannot be saved
    with pytest.raises((TypeError, ValueError)):
        bad.save(tmp_path / "m")
    assert len(SensoryMemory.load(tmp_path / "m")) == 2
    assert [p.name for p in tmp_path.iterdir()] == ["m"]  # no temporary left behind
