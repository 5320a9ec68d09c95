import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from servonav.geometry import (
    exponential_map,
    integrate,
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
