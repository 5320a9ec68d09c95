"""PT&R outdoors: teach step and selection threshold scaled to the view, an update criterion that
does not need the world to equal the model."""

import pytest

from servonav.camera import Camera
from servonav.features import FeatureSpec
from servonav.geometry import nadir
from servonav.ptr import ground_pixel, repeat, teach, teach_parameters
from servonav.scene import PlanarScene
from servonav.servo import ServoSettings
from servonav.synth import aerial_texture
from servonav.worlds.kinematic import KinematicRobot
from servonav.worlds.world import World

SPEC = FeatureSpec("gzn", 1.0)


@pytest.fixture(scope="module")
def big_scene():
    """A 400 x 300 m aerial texture (0.5 m texels)."""
    return PlanarScene(aerial_texture(800, 600, seed=1), (400.0, 300.0))


def test_defaults_give_tens_of_images_for_100_m_at_60_m(big_scene):
    scene = big_scene
    cam = Camera(160, 120, 150.0, 150.0)
    goals = [nadir(-50.0, 0.0, 60.0), nadir(50.0, 0.0, 60.0)]
    step, eps_d = teach_parameters(cam, goals)
    assert step == ground_pixel(cam, goals) == 0.4  # one ground pixel
    res = teach(scene, cam, goals, SPEC, step, eps_d)
    assert len(res.candidates) == 251
    assert 10 <= len(res.memory) < 100, len(res.memory)
    # The thesis' per-metre values at this scale: every candidate kept (dC/ds per metre is small).
    assert len(teach(scene, cam, goals, SPEC, 1.0, 1.0).memory) == 101


def test_dimensionless_threshold_scales_with_the_view(big_scene):
    """The same line and scene seen from twice as high with twice the focal length: the same image
    sequence, so the same memory size."""
    scene = big_scene
    sizes = []
    for z, f in ((60.0, 150.0), (120.0, 300.0)):
        cam = Camera(160, 120, f, f)
        goals = [nadir(-50.0, 0.0, z), nadir(50.0, 0.0, z)]
        sizes.append(len(teach(scene, cam, goals, SPEC, *teach_parameters(cam, goals)).memory))
    assert sizes[0] == sizes[1]


def test_update_from_the_element_floor_in_a_changed_world(scene, camera):
    """World = a newer survey with sensor noise: the per-pixel GZN cost never falls under ε_e, so
    the thesis update criterion stays on element 0; with the floor criterion the leg completes. A
    robot started 15 cm off the path meets floors too, but the lost check stops it."""
    goals = [nadir(-0.15, 0.0, 0.25), nadir(0.15, 0.0, 0.25)]
    newer = PlanarScene(aerial_texture(640, 480, seed=3, newer=True, change_amount=1.0), scene.size_m)
    st = ServoSettings.make(2, feature=SPEC, eps_t=200)

    def leg(step, patience):
        mem = teach(scene, camera, goals, SPEC, step, 40.0).memory
        robot = KinematicRobot(World(newer, camera, noise_std=20.0, seed=1).view, goals[0])
        return mem, repeat(robot, mem, camera, st, 0.01, truth=robot.true_pose,
                           floor_patience=patience).legs[0]

    mem, thesis = leg(0.002, None)
    assert not thesis.completed and thesis.memory_updates == 0
    assert min(thesis.costs) > 0.01  # the world never matches the model to eps_e
    mem, floor = leg(0.002, 10)
    assert floor.completed and floor.memory_updates == len(mem) - 1
    assert floor.final_position_error < 5e-3
    off = KinematicRobot(World(newer, camera, noise_std=20.0, seed=1).view, nadir(-0.15, 0.15, 0.25))
    astray = repeat(off, mem, camera, st, 0.01, truth=off.true_pose, floor_patience=10).legs[0]
    assert not astray.completed and "lost" in astray.reason  # a floor far off the path is no element
