"""Shared fixtures: small deterministic scenes and cameras (no files, no network)."""

from __future__ import annotations

import numpy as np
import pytest

from servonav.camera import Camera
from servonav.scene import PlanarScene
from servonav.synth import aerial_texture


@pytest.fixture(scope="session")
def aerial_tex() -> np.ndarray:
    return aerial_texture(640, 480, seed=3)


@pytest.fixture(scope="session")
def scene(aerial_tex) -> PlanarScene:
    """A 0.8 x 0.6 m print of an aerial texture (thesis bench scale)."""
    return PlanarScene(aerial_tex, (0.8, 0.6))


@pytest.fixture(scope="session")
def camera() -> Camera:
    """160 x 120 camera, 200 px focal: a 0.2 x 0.15 m footprint at 0.25 m."""
    return Camera(160, 120, 200.0, 200.0)


@pytest.fixture(scope="session")
def interaction_columns():
    """``check(settings, camera) -> [(rel, scale)] * 6``: each column of the analytic interaction
    matrix at a tilted pose over a smooth texture against the central difference of the error along
    that twist (h = 2e-5 m or rad over dt = 1 s): the relative error and the least-squares scale."""
    from servonav.geometry import pose_to_matrix
    from servonav.render import render
    from servonav.servo import current_error, make_target
    from servonav.synth import smooth_texture
    from servonav.worlds.kinematic import integrate

    scene = PlanarScene(smooth_texture(640, 480, seed=2), (0.8, 0.6))

    def check(settings, cam: Camera) -> list[tuple[float, float]]:
        goal = pose_to_matrix([0.02, -0.01, 0.25, np.pi - 0.1, 0.05, 0.1])
        view = lambda M: render(scene, cam, M)  # noqa: E731
        target = make_target(settings, cam, *view(goal), goal)
        h, out = 2e-5, []
        for j in range(6):
            tw = np.zeros(6)
            tw[j] = h
            e1, c1 = current_error(target, *view(integrate(goal, tw)))
            e0, c0 = current_error(target, *view(integrate(goal, -tw)))
            sup = target.support & c1 & c0
            fd = ((e1 - e0) / (2 * h))[sup].astype(np.float64)
            col = target.L[sup, j].astype(np.float64)
            out.append((np.linalg.norm(fd - col) / np.linalg.norm(fd), np.dot(fd, col) / np.dot(col, col)))
        return out

    return check


@pytest.fixture(scope="session")
def shipped_scene() -> PlanarScene:
    """The demo print the package ships (servonav/data/demo.png, 1.0 x 0.75 m)."""
    from importlib.resources import files

    return PlanarScene.from_file(files("servonav") / "data" / "demo.png", (1.0, 0.75))


def _changed(texture: np.ndarray, blocks: int = 6, seed: int = 0) -> np.ndarray:
    """The texture with each of blocks x blocks tiles under its own affine grey change, half of them
    inverted: fields that changed crop, a lake that changed colour."""
    rng = np.random.default_rng(seed)
    out = texture.astype(np.float32).copy()
    h, w = out.shape
    for i in range(blocks):
        for j in range(blocks):
            sl = (slice(i * h // blocks, (i + 1) * h // blocks),
                  slice(j * w // blocks, (j + 1) * w // blocks))
            a = rng.uniform(0.5, 1.2) * (-1 if rng.random() < 0.5 else 1)
            out[sl] = np.clip(a * (out[sl] - 128) + 128 + rng.uniform(-30, 30), 0, 255)
    return out


@pytest.fixture(scope="session")
def changed_shipped_world(shipped_scene) -> PlanarScene:
    """The shipped scene seen years later: each of 6 x 6 tiles under its own affine grey change,
    half of them inverted (fields that changed crop, a lake that changed colour)."""
    return shipped_scene.with_texture(_changed(shipped_scene.texture))
