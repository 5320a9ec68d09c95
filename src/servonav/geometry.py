"""Rigid-body geometry: poses, homogeneous matrices, twists and the SE(3) exponential map.

Conventions (thesis ch. 2.1, ViSP naming):

* ``aMb`` is a 4x4 homogeneous matrix: the pose of frame *b* expressed in frame *a*, so that
  ``wMo = wMc @ cMo`` chains frames.
* A *pose vector* is ``[X, Y, Z, rx, ry, rz]``: position (metres) plus rotation vector θu (radians).
* A *twist* (velocity) is ``[vx, vy, vz, wx, wy, wz]`` expressed in the moving (camera) frame.
"""

from __future__ import annotations

import numpy as np

_EPS = 1e-12
GRAVITY = np.array([0.0, 0.0, -1.0])  # its direction in the world (model) frame: Z is up


def skew(w: np.ndarray) -> np.ndarray:
    """Skew-symmetric matrix ``[w]x`` (3, 3) of a 3-vector ``w`` (3,), so that
    ``skew(a) @ b == cross(a, b)`` (in whatever frame and unit ``a`` is given)."""
    wx, wy, wz = np.asarray(w, dtype=float)
    return np.array([[0.0, -wz, wy], [wz, 0.0, -wx], [-wy, wx, 0.0]])


def rotation_from_thetau(thetau: np.ndarray) -> np.ndarray:
    """Rotation matrix (3, 3) from a rotation vector θu (3,) [rad] (Rodrigues' formula): the rotation
    of angle θ = ‖θu‖ about the unit axis u, both expressed in the frame being rotated from."""
    tu = np.asarray(thetau, dtype=float)
    theta = float(np.linalg.norm(tu))
    if theta < _EPS:
        return np.eye(3) + skew(tu)
    k = skew(tu / theta)
    return np.eye(3) + np.sin(theta) * k + (1.0 - np.cos(theta)) * (k @ k)


def thetau_from_rotation(R: np.ndarray) -> np.ndarray:
    """Rotation vector θu (3,) [rad] of a rotation matrix ``R`` (3, 3), θ in [0, π]; the inverse of
    :func:`rotation_from_thetau`. Robust near 0 and π."""
    R = np.asarray(R, dtype=float)
    cos_t = np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0)
    vee = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])  # 2 sin θ u
    sin_t = 0.5 * float(np.linalg.norm(vee))
    theta = float(np.arctan2(sin_t, cos_t))  # well conditioned at every θ (arccos is not near π)
    if theta < 1e-6:
        return 0.5 * vee
    if np.pi - theta > 1e-4:
        return theta / (2.0 * sin_t) * vee
    # Near π: axis from the symmetric part (R + Rᵀ) / 2 - cos θ I = (1 - cos θ) u uᵀ, whose skew part
    # sin θ [u]x is left out (of the order of π - θ, it would tilt the axis by as much), sign from the
    # skew part.
    S = 0.5 * (R + R.T) - cos_t * np.eye(3)
    i = int(np.argmax(np.diag(S)))
    axis = S[:, i] / max(np.linalg.norm(S[:, i]), _EPS)
    if np.dot(axis, vee) < 0:
        axis = -axis
    return theta * axis


def homogeneous(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Homogeneous matrix ``aMb`` (4, 4) from the rotation ``aRb`` (3, 3) and the translation ``atb``
    (3,) [m] of frame b in frame a."""
    M = np.eye(4)
    M[:3, :3] = R
    M[:3, 3] = t
    return M


def pose_to_matrix(pose: np.ndarray) -> np.ndarray:
    """Pose vector ``[X, Y, Z, θux, θuy, θuz]`` (6,) -> homogeneous matrix ``wMc`` (4, 4): position
    [m] of the camera in the world frame and its orientation as a rotation vector [rad]."""
    p = np.asarray(pose, dtype=float).reshape(6)
    return homogeneous(rotation_from_thetau(p[3:]), p[:3])


def matrix_to_pose(M: np.ndarray) -> np.ndarray:
    """Homogeneous matrix ``wMc`` (4, 4) -> pose vector ``[X, Y, Z, θux, θuy, θuz]`` (6,): position
    [m] and rotation vector [rad], as :func:`pose_to_matrix` takes them."""
    M = np.asarray(M, dtype=float)
    return np.concatenate([M[:3, 3], thetau_from_rotation(M[:3, :3])])


def inverse(M: np.ndarray) -> np.ndarray:
    """Inverse of a rigid transform (4, 4), ``bMa`` from ``aMb``, without a general matrix inverse
    (translation in the same unit, metres here)."""
    R = M[:3, :3]
    return homogeneous(R.T, -R.T @ M[:3, 3])


def velocity_twist_matrix(aMb: np.ndarray) -> np.ndarray:
    """Velocity twist transformation ``aVb`` (6, 6, Eq. 2.6) of ``aMb`` (4, 4): maps a twist
    ``(v [m/s], ω [rad/s])`` (6,) expressed in frame *b* to the same motion expressed in frame *a*."""
    R, t = aMb[:3, :3], aMb[:3, 3]
    V = np.zeros((6, 6))
    V[:3, :3] = R
    V[:3, 3:] = skew(t) @ R
    V[3:, 3:] = R
    return V


def exponential_map(twist: np.ndarray, dt: float = 1.0) -> np.ndarray:
    """Displacement ``c(t)Mc(t+dt)`` (4, 4) produced by a constant camera-frame twist
    ``(vx, vy, vz, wx, wy, wz)`` (6,) [m/s, rad/s] held for ``dt`` seconds.

    The SE(3) exponential of ``twist * dt`` (as ViSP's ``vpExponentialMap::direct``); the
    translation is in metres, in the camera frame at time t.
    """
    xi = np.asarray(twist, dtype=float).reshape(6) * dt
    v, w = xi[:3], xi[3:]
    theta = float(np.linalg.norm(w))
    R = rotation_from_thetau(w)
    if theta < 1e-9:
        Vm = np.eye(3) + 0.5 * skew(w)
    else:
        k = skew(w)
        Vm = (
            np.eye(3)
            + (1.0 - np.cos(theta)) / theta**2 * k
            + (theta - np.sin(theta)) / theta**3 * (k @ k)
        )
    return homogeneous(R, Vm @ v)


def integrate(wMc: np.ndarray, twist: np.ndarray, dt: float = 1.0) -> np.ndarray:
    """New camera pose ``wMc`` (4, 4) after the camera-frame twist ``twist`` (6,) [m/s, rad/s] is held
    for ``dt`` seconds: ``wMc @ exp(twist dt)``."""
    return wMc @ exponential_map(twist, dt)


def pose_error(wMa: np.ndarray, wMb: np.ndarray) -> tuple[float, np.ndarray]:
    """Position error [m] (Euclidean, world frame) and per-axis rotation error ``|θu|`` (3,) [rad] of
    the pose ``wMa`` (4, 4) with respect to ``wMb`` (4, 4).

    The rotation error is the rotation vector of ``bRa`` (absolute value per component), which is what
    the evaluation criterion ε_o bounds "each angle error".
    """
    dpos = float(np.linalg.norm(wMa[:3, 3] - wMb[:3, 3]))
    dR = wMb[:3, :3].T @ wMa[:3, :3]
    return dpos, np.abs(thetau_from_rotation(dR))


def interpolate_poses(pa: np.ndarray, pb: np.ndarray, s: float) -> np.ndarray:
    """Pose vector (6,) at fraction ``s`` (0 at ``pa``, 1 at ``pb``; pose vectors (6,) of
    :func:`pose_to_matrix`): linear in position [m], geodesic in rotation."""
    Ma, Mb = pose_to_matrix(pa), pose_to_matrix(pb)
    dR = Ma[:3, :3].T @ Mb[:3, :3]
    R = Ma[:3, :3] @ rotation_from_thetau(s * thetau_from_rotation(dR))
    t = (1.0 - s) * Ma[:3, 3] + s * Mb[:3, 3]
    return matrix_to_pose(homogeneous(R, t))


def nadir(x: float = 0.0, y: float = 0.0, z: float = 0.25, yaw: float = 0.0) -> np.ndarray:
    """``wMc`` (4, 4) of a camera at ``(x, y, z)`` [m] in the world frame (Z up) looking straight
    down, image top to the north (+Y) when ``yaw = 0``; ``yaw`` [rad] turns the camera
    counter-clockwise about the world Z axis."""
    R = rotation_from_thetau([np.pi, 0.0, 0.0]) @ rotation_from_thetau([0.0, 0.0, -yaw])
    return homogeneous(R, [x, y, z])


def plane_inverse_depth(wMc: np.ndarray) -> tuple[np.ndarray, float]:
    """Coefficients of the inverse depth of the world plane Z = 0 seen from ``wMc`` (4, 4, camera in
    the world).

    ``1/Z(x, y) = a[0] * x + a[1] * y + a[2]`` [1/m] in normalized camera coordinates (x, y of
    :attr:`servonav.camera.Camera.normalized_grid`); returned as ``(a, h)``, ``a`` (3,), where ``h``
    is the camera height above the plane [m]. ``1/Z <= 0`` means the pixel looks above the horizon.
    """
    h = float(wMc[2, 3])
    n_c = wMc[2, :3]  # world Z axis expressed in the camera frame
    if abs(h) < 1e-12:
        return np.zeros(3), h
    return -n_c / h, h
