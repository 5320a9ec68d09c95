import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")  # the test extra: skip, not a collection error
from hypothesis import example, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from servonav.geometry import (  # noqa: E402
    exponential_map,
    homogeneous,
    integrate,
    interpolate_poses,
    inverse,
    matrix_to_pose,
    pose_error,
    pose_to_matrix,
    rotation_from_thetau,
    thetau_from_rotation,
    velocity_twist_matrix,
)

angles = st.floats(-3.0, 3.0)
coords = st.floats(-10.0, 10.0)
pose_st = st.tuples(coords, coords, coords, angles, angles, angles).map(np.array)


@settings(max_examples=60, deadline=None)
@given(pose_st)
@example(np.array([0.0, 0.0, 0.0, 0.0, 1.572265625, 2.7195799920778505]))  # θ 2.3e-4 short of π
def test_pose_roundtrip(p):
    M = pose_to_matrix(p)
    assert np.allclose(pose_to_matrix(matrix_to_pose(M)), M, atol=1e-9)
    assert np.allclose(M[:3, :3] @ M[:3, :3].T, np.eye(3), atol=1e-12)


@settings(max_examples=60, deadline=None)
@given(pose_st, pose_st, pose_st)
def test_group_laws(a, b, c):
    A, B, C = (pose_to_matrix(p) for p in (a, b, c))
    assert np.allclose((A @ B) @ C, A @ (B @ C), atol=1e-9)
    assert np.allclose(A @ inverse(A), np.eye(4), atol=1e-9)
    assert np.allclose(inverse(A @ B), inverse(B) @ inverse(A), atol=1e-9)


def test_rotation_vector_near_pi():
    for axis in ([1, 0, 0], [0, 1, 0], [1, 1, 0], [1, -2, 3]):
        u = np.array(axis, float) / np.linalg.norm(axis)
        for theta in (np.pi, np.pi - 1e-7, np.pi - 1e-3):
            R = rotation_from_thetau(theta * u)
            assert np.allclose(rotation_from_thetau(thetau_from_rotation(R)), R, atol=1e-7)


@settings(max_examples=40, deadline=None)
@given(st.tuples(*[st.floats(-1, 1)] * 6).map(np.array), st.floats(0.01, 2.0))
def test_exponential_map_composes(v, dt):
    E = exponential_map(v, dt)
    assert np.allclose(E @ exponential_map(v, dt), exponential_map(v, 2 * dt), atol=1e-9)
    assert np.allclose(exponential_map(-v, dt), inverse(E), atol=1e-9)


def test_exponential_map_matches_small_steps():
    v = np.array([0.1, -0.2, 0.05, 0.3, -0.1, 0.2])
    M = np.eye(4)
    for _ in range(2000):
        M = M @ (np.eye(4) + np.block([[_skew(v[3:]), v[:3, None]], [np.zeros((1, 4))]]) / 2000)
    assert np.allclose(M, exponential_map(v, 1.0), atol=1e-3)


def _skew(w):
    return np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])


@settings(max_examples=40, deadline=None)
@given(pose_st, st.tuples(*[st.floats(-1, 1)] * 6).map(np.array))
def test_twist_transformation(p, v):
    """aVb maps a body twist in b to the same motion expressed in a."""
    aMb = pose_to_matrix(p)
    h = 1e-6
    # Motion of frame b: aMb @ exp(v h); seen in a: exp(aVb v h) @ aMb.
    left = exponential_map(velocity_twist_matrix(aMb) @ v, h) @ aMb
    right = aMb @ exponential_map(v, h)
    assert np.allclose(left, right, atol=1e-9)


def test_integrate_and_pose_error():
    wMc = pose_to_matrix([0, 0, 1, np.pi, 0, 0])
    moved = integrate(wMc, [0.1, 0, 0, 0, 0, 0], 1.0)
    dpos, drot = pose_error(moved, wMc)
    assert np.isclose(dpos, 0.1) and np.allclose(drot, 0)
    assert np.isclose(moved[0, 3], 0.1)  # camera x = world X for a nadir camera
    moved = integrate(wMc, [0, 0.1, 0, 0, 0, 0], 1.0)
    assert np.isclose(moved[1, 3], -0.1)  # camera y (down the image) = world -Y (south)


# -- scipy.spatial.transform.Rotation and scipy.linalg.expm as independent oracles ------------------

rotvec_st = st.tuples(angles, angles, angles).map(np.array).filter(lambda v: np.linalg.norm(v) < 3.1)


@settings(max_examples=60, deadline=None)
@given(rotvec_st)
def test_rotations_match_scipy(tu):
    from scipy.spatial.transform import Rotation

    R = rotation_from_thetau(tu)
    assert np.allclose(R, Rotation.from_rotvec(tu).as_matrix(), atol=1e-12)
    assert np.allclose(thetau_from_rotation(R), Rotation.from_matrix(R).as_rotvec(), atol=1e-9)


@settings(max_examples=60, deadline=None)
@given(pose_st, pose_st)
def test_pose_error_matches_scipy(a, b):
    from scipy.spatial.transform import Rotation

    wMa, wMb = pose_to_matrix(a), pose_to_matrix(b)
    dpos, drot = pose_error(wMa, wMb)
    Ra, Rb = Rotation.from_rotvec(a[3:]), Rotation.from_rotvec(b[3:])
    assert np.isclose(dpos, np.linalg.norm(a[:3] - b[:3]))
    ref = (Rb.inv() * Ra).as_rotvec()
    if np.linalg.norm(ref) < np.pi - 1e-3:  # at π the axis sign is arbitrary
        assert np.allclose(drot, np.abs(ref), atol=1e-8)


@settings(max_examples=40, deadline=None)
@given(st.tuples(*[st.floats(-1, 1)] * 6).map(np.array), st.floats(0.01, 2.0))
def test_exponential_map_matches_matrix_exponential(v, dt):
    """exp of the se(3) matrix [[ [w]x, v ], [0, 0]] * dt (scipy.linalg.expm, Padé)."""
    from scipy.linalg import expm

    xi = np.zeros((4, 4))
    xi[:3, :3], xi[:3, 3] = _skew(v[3:]), v[:3]
    assert np.allclose(exponential_map(v, dt), expm(xi * dt), atol=1e-9)


def test_interpolation_matches_scipy_slerp():
    from scipy.spatial.transform import Rotation, Slerp

    pa = np.array([0.1, -0.2, 0.3, np.pi - 0.2, 0.1, 0.3])
    pb = np.array([-0.3, 0.4, 0.5, 0.2, -0.4, 1.2])
    slerp = Slerp([0.0, 1.0], Rotation.from_rotvec([pa[3:], pb[3:]]))
    for s in (0.0, 0.25, 0.5, 0.9, 1.0):
        p = interpolate_poses(pa, pb, s)
        assert np.allclose(p[:3], (1 - s) * pa[:3] + s * pb[:3])
        assert np.allclose(pose_to_matrix(p)[:3, :3], slerp([s]).as_matrix()[0], atol=1e-9)


def test_velocity_twist_matrix_matches_scipy_adjoint():
    """aVb = [[R, [t]x R], [0, R]] with R from scipy: a rotation plus a lever arm."""
    from scipy.spatial.transform import Rotation

    R = Rotation.from_euler("xyz", [0.3, -0.5, 1.1]).as_matrix()
    t = np.array([0.4, -0.1, 0.7])
    V = velocity_twist_matrix(homogeneous(R, t))
    v, w = np.array([0.1, 0.2, -0.3]), np.array([0.05, -0.02, 0.1])
    out = V @ np.concatenate([v, w])
    assert np.allclose(out[3:], R @ w) and np.allclose(out[:3], R @ v + np.cross(t, R @ w))
