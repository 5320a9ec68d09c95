"""The normalisation calculus of the ZN interaction matrix, exactly: for any image I and any
luminance interaction L_I, the ZN feature's derivative along each column, by central differences of
the normalisation itself (no rendering, so no interpolation error), equals features.zn_interaction
to a relative 1e-6. Dropping its ``- mean(L_I)`` or ``- Ĩ mean(Ĩ L_I)`` term is off by over 10 %."""

from __future__ import annotations

import numpy as np
import pytest

from servonav.features import normalize, zn_interaction


def _case(seed=0, n=(48, 64)):
    rng = np.random.default_rng(seed)
    image = (100 + 40 * rng.random(n)).astype(np.float64)
    mask = rng.random(n) > 0.2
    L_I = rng.normal(size=(n[0] * n[1], 6)) + 0.8 * (image.reshape(-1, 1) - 100) / 40  # correlated with I
    return image, mask, L_I


def _fd(image, mask, L_I, h=1e-4):
    """(N, 6): d ZN(I + t L_I[:, j]) / dt at t = 0, central differences in double precision."""
    out = np.zeros_like(L_I)
    for j in range(6):
        step = L_I[:, j].reshape(image.shape)
        plus = _zn(image + h * step, mask)
        minus = _zn(image - h * step, mask)
        out[:, j] = ((plus - minus) / (2 * h)).reshape(-1)
    return out


def _zn(image, mask):
    v = image[mask]
    out = np.zeros_like(image)
    out[mask] = (v - v.mean()) / v.std()
    return out


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_zn_interaction_is_the_derivative_of_the_normalisation(seed):
    image, mask, L_I = _case(seed)
    s, _, std = normalize(image.astype(np.float32), mask)
    flat_mask = mask.reshape(-1)
    L = zn_interaction(L_I.T.astype(np.float32), s.reshape(-1), flat_mask, std).T.astype(np.float64)
    fd = _fd(image, mask, L_I)
    for j in range(6):
        rel = np.linalg.norm(L[flat_mask, j] - fd[flat_mask, j]) / np.linalg.norm(fd[flat_mask, j])
        assert rel < 1e-5, (j, rel)
    assert np.all(L[~flat_mask] == 0)


def test_a_dropped_term_is_far_off():
    """The two normalisation terms matter here by well over the exact code's error."""
    image, mask, L_I = _case(3)
    flat = mask.reshape(-1)
    s, _, std = normalize(image.astype(np.float32), mask)
    sv, Lv = s.reshape(-1)[flat].astype(np.float64), L_I[flat]
    fd = _fd(image, mask, L_I)[flat]
    no_mean = (Lv - sv[:, None] * (sv[:, None] * Lv).mean(axis=0)) / std
    no_scale = (Lv - Lv.mean(axis=0)) / std
    for wrong in (no_mean, no_scale):
        rel = np.linalg.norm(wrong - fd) / np.linalg.norm(fd)
        assert rel > 0.1, rel


def test_luminance_interaction_is_eq_2_24_for_every_channel():
    """The factored single-precision matrix of stacked channels equals Eq. 2.24 written out in double,
    row by row, to float32 rounding (a plane's per-pixel depth)."""
    from servonav.camera import Camera
    from servonav.features import luminance_interaction

    cam = Camera(40, 30, 50.0, 55.0, 19.0, 14.5)
    rng = np.random.default_rng(4)
    gu, gv = rng.normal(size=(2, 3, 30, 40))
    x, y = cam.normalized_grid
    iz = 2.0 + 0.3 * x - 0.2 * y
    LT = luminance_interaction(cam, gu, gv, iz)
    assert LT.shape == (6, 3 * 30 * 40) and LT.dtype == np.float32
    for c in range(3):
        Ix, Iy = gu[c] * cam.fx, gv[c] * cam.fy
        ref = [Ix * iz, Iy * iz, -(x * Ix + y * Iy) * iz, -Ix * x * y - Iy * (1 + y * y),
               Ix * (1 + x * x) + Iy * x * y, -Ix * y + Iy * x]
        for j in range(6):
            got = LT[j, c * 1200:(c + 1) * 1200].reshape(30, 40)
            assert np.abs(got - ref[j]).max() <= 1e-5 * np.abs(ref[j]).max(), (c, j)
