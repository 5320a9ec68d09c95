"""Memories that learn: a completed run's views become experiences of a new memory (the input one
untouched), a lost run adds nothing, a tampered experience is refused, the number per element is
bounded, and navigation servoes on the image that looks most like what the camera sees."""

import json

import numpy as np
import pytest

from servonav.experiences import choose, learned, provenance
from servonav.features import FeatureSpec
from servonav.geometry import matrix_to_pose, nadir
from servonav.memory import Experience, SensoryMemory
from servonav.mission import MissionError
from servonav.navigation import hybrid_servo_navigation
from servonav.render import render
from servonav.scene import PlanarScene
from servonav.servo import ServoSettings
from servonav.synth import aerial_texture
from servonav.worlds.kinematic import KinematicRobot

SETTINGS = ServoSettings.make(dof=2, feature=FeatureSpec("mind", 1.0), levels=3, bootstrap=True,
                              eps_v=1e-4, eps_t=300)


@pytest.fixture(scope="module")
def changed():
    """A world of another 'season': the same place, its fields changed and noisy."""
    wt = aerial_texture(640, 480, seed=3, newer=True, change_amount=1.0).astype(np.float32)
    wt += np.random.default_rng(1).normal(0, 6, wt.shape).astype(np.float32)
    return PlanarScene(wt, (0.8, 0.6))


def _chain(scene, camera, n=4, step=0.012):
    poses = [nadir(-0.05 + step * k, 0.01, 0.25) for k in range(n)]
    return SensoryMemory([matrix_to_pose(M) for M in poses], [render(scene, camera, M)[0] for M in poses],
                         camera.description(), SETTINGS.feature.description()), poses


def _fly(world, camera, memory, poses, start=None, learn=True):
    robot = KinematicRobot(lambda M: render(world, camera, M), poses[0] if start is None else start)
    return hybrid_servo_navigation(robot, memory, camera, SETTINGS, truth=robot.true_pose,
                                   goal_wMc=poses[-1], learn=learn)


def test_a_completed_run_learns_and_the_input_memory_stays_byte_identical(scene, changed, camera, tmp_path):
    memory, poses = _chain(scene, camera)
    memory.save(tmp_path / "in")
    before = {p.name: p.read_bytes() for p in (tmp_path / "in").iterdir()}
    loaded = SensoryMemory.load(tmp_path / "in")
    res = _fly(changed, camera, loaded, poses)
    assert res.completed and res.final_position_error < 2 * 0.25 / camera.fx, res.reason
    assert sorted(res.views) == list(range(len(memory)))
    new, report = learned(loaded, res.views, res.completed, res.outcome.value,
                          provenance("june", "changed.png", "2026-06-01"))
    assert report["kept"] == len(memory), report
    new.save(tmp_path / "out")
    assert {p.name: p.read_bytes() for p in (tmp_path / "in").iterdir()} == before  # never in place
    again = SensoryMemory.load(tmp_path / "out")  # versioned, checksummed, loads like any other
    assert json.loads((tmp_path / "out" / "manifest.json").read_text())["version"] == 4
    assert [len(xs) for xs in again.experiences] == [1] * len(memory)
    assert again.experiences[0][0].run == "june" and again.experiences[0][0].date == "2026-06-01"
    np.testing.assert_array_equal(again.measurements[2], memory.measurements[2])
    # the next flight in that world servoes on the experience, and says so
    res2 = _fly(changed, camera, again, poses, learn=False)
    assert res2.completed, res2.reason
    assert [c["source"] for c in res2.experience_choices] == ["experience"] * len(memory)
    assert res2.to_json()["experience_choices"][0]["world"] == "changed.png"


def test_a_lost_run_adds_nothing(scene, changed, camera):
    memory, poses = _chain(scene, camera)
    res = _fly(changed, camera, memory, poses, start=nadir(0.3, -0.2, 0.25))  # another place
    assert not res.completed
    new, report = learned(memory, res.views, res.completed, res.outcome.value, provenance("r", "w"))
    assert new is None and report["kept"] == 0 and "nothing learned" in report["reason"]


def test_a_view_off_its_element_is_not_kept_and_the_bound_drops_the_oldest(scene, camera):
    memory, poses = _chain(scene, camera)
    off = render(scene, camera, nadir(-0.05 + 0.004, 0.01, 0.25))[0]  # 4 mm = 3.2 px off element 0
    at = render(scene, camera, poses[1])[0]
    new, report = learned(memory, {0: off, 1: at}, True, "completed", provenance("a", "w"), limit=2)
    assert [e["kept"] for e in report["elements"]] == [False, True], report
    for run in ("b", "c"):
        new, _ = learned(new, {1: at}, True, "completed", provenance(run, "w"), limit=2)
    assert [x.run for x in new.experiences[1]] == ["b", "c"] and new.experiences[0] == []


def test_a_tampered_experience_is_refused(scene, camera, tmp_path):
    memory, poses = _chain(scene, camera)
    new = memory.with_experiences({0: Experience(memory.measurements[0], "r")}, 3)
    new.save(tmp_path / "m")
    f = tmp_path / "m" / "000000.x00.npy"
    data = bytearray(f.read_bytes())
    data[-5] ^= 0xFF
    f.write_bytes(bytes(data))
    with pytest.raises(MissionError, match="checksum") as info:
        SensoryMemory.load(tmp_path / "m")
    assert info.value.key == "experiences[0][0].sha256"


def test_choose_takes_the_image_most_like_the_view(scene, changed, camera):
    memory, poses = _chain(scene, camera, n=2)
    seen = render(changed, camera, poses[0])
    xs = memory.with_experiences({0: Experience(seen[0], "r")}, 3)
    assert choose(xs, 0, seen).index == 1  # the world looks like the experience
    assert choose(xs, 0, render(scene, camera, poses[0])).index == 0  # ... or like the model
    assert choose(xs, 1, seen) is None  # no experience there: the model, as without learning


def test_a_memory_whose_elements_learned_nothing_flies_as_its_input(scene, changed, camera):
    """Empty experience lists (a completed run that kept no view): the same flight, frame for frame
    (no frame taken to choose among candidates that are not there)."""
    memory, poses = _chain(scene, camera)
    out = []
    for m in (memory, memory.with_experiences({}, 3)):
        robot = KinematicRobot(lambda M: render(changed, camera, M), poses[0])
        frames: list[int] = []
        robot.image = lambda frames=frames, image=robot.image: frames.append(1) or image()
        r = hybrid_servo_navigation(robot, m, camera, SETTINGS, truth=robot.true_pose, goal_wMc=poses[-1])
        out.append((len(frames), r.iterations, r.costs, r.experience_choices))
    assert out[0] == out[1], (out[0][:2], out[1][:2])
