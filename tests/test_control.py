"""The control law (control.ControlLaw) against plain least squares: the Gauss-Newton twist is
``-λ (L_vᵀ L_v)⁻¹ L_vᵀ e_v`` over exactly the pixels that still see the texture."""

from __future__ import annotations

import numpy as np
import pytest

from servonav.control import ControlLaw


def _law(n=400, dof=(0, 1, 2, 5), seed=0):
    rng = np.random.default_rng(seed)
    L = rng.normal(size=(n, 6)).astype(np.float32)
    support = rng.random(n) > 0.1
    return ControlLaw(L, support, dof, gain=0.7), L, support, rng


def _lstsq(L, e, rows, dof, gain):
    A = L[rows][:, dof].astype(np.float64)
    u = np.zeros(6)
    u[list(dof)] = -gain * np.linalg.lstsq(A, e[rows].astype(np.float64), rcond=None)[0]
    return u


def test_gauss_newton_is_least_squares_on_the_support():
    law, L, support, rng = _law()
    e = (rng.normal(size=L.shape[0]) * support).astype(np.float32)
    np.testing.assert_allclose(law.velocity(e), _lstsq(L, e, support, (0, 1, 2, 5), 0.7), rtol=1e-4,
                               atol=1e-7)


def test_pixels_that_stop_seeing_the_texture_leave_the_normal_equations():
    """A third of the support lost (its error zeroed, as the servo does): the twist is the least
    squares of the pixels left, not of the old LᵀL with the lost rows' zero errors (which would
    shrink the step by about the lost fraction)."""
    law, L, support, rng = _law(seed=1)
    valid = support.copy()
    valid[np.flatnonzero(support)[::3]] = False
    e = (rng.normal(size=L.shape[0]) * valid).astype(np.float32)
    u = law.velocity(e, valid)
    np.testing.assert_allclose(u, _lstsq(L, e, valid, (0, 1, 2, 5), 0.7), rtol=1e-4, atol=1e-7)
    stale = _lstsq(L, e, support, (0, 1, 2, 5), 0.7)  # the lost rows kept in LᵀL
    assert np.linalg.norm(u - stale) > 0.1 * np.linalg.norm(u)


def test_uncontrolled_dof_get_no_command():
    law, L, support, rng = _law(dof=(0, 1))
    u = law.velocity((rng.normal(size=L.shape[0]) * support).astype(np.float32))
    assert np.all(u[2:] == 0) and np.any(u[:2] != 0)


def test_an_unknown_law_is_refused():
    with pytest.raises(ValueError, match="unknown control law"):
        ControlLaw(np.ones((10, 6), np.float32), np.ones(10, bool), (0, 1), law="newton")


def test_every_dof_of_a_targets_rows_reads_them_without_a_copy():
    """make_target keeps ``L`` as the transpose of (6, N) rows: the normal equations of all six DoF
    read those rows themselves (no second (6, N) array per target); a subset, or another layout, is
    copied contiguous. Either way the same values and the same ``LᵀL``."""
    from servonav.control import normal_equations

    rng = np.random.default_rng(1)
    LT = rng.normal(size=(6, 500)).astype(np.float32)
    support = rng.random(500) > 0.2
    LsT, H = normal_equations(LT.T, support, range(6))
    assert np.shares_memory(LsT, LT) and LsT.flags.c_contiguous
    copied, H2 = normal_equations(np.ascontiguousarray(LT.T), support, range(6))  # (N, 6) rows
    assert not np.shares_memory(copied, LT) and copied.flags.c_contiguous
    np.testing.assert_array_equal(LsT, copied)
    np.testing.assert_array_equal(H, H2)
    sub, _ = normal_equations(LT.T, support, (0, 1, 2, 5))
    assert not np.shares_memory(sub, LT) and sub.flags.c_contiguous
    np.testing.assert_array_equal(sub, LT[[0, 1, 2, 5]])
