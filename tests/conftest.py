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

