"""Rotation matrices, ZYZ Euler angles, unit quaternions (wxyz) and the SO(3) exp/log maps."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from odv.spatial.kernel import rotation_error

Array = NDArray[np.float64]

#: |sin(theta)| below which ZYZ angles are treated as singular (theta = 0 or pi).
EULER_SINGULAR_TOL = 1e-9


def skew(v: ArrayLike) -> Array:
    """[v x]: the matrix with ``skew(v) @ u == cross(v, u)`` (the paper's ``[p x]``)."""
    v = np.asarray(v, dtype=float)
    S = np.zeros(v.shape[:-1] + (3, 3))
    S[..., 0, 1], S[..., 0, 2] = -v[..., 2], v[..., 1]
    S[..., 1, 0], S[..., 1, 2] = v[..., 2], -v[..., 0]
    S[..., 2, 0], S[..., 2, 1] = -v[..., 1], v[..., 0]
    return S


def unskew(S: ArrayLike) -> Array:
    """The vector of the skew-symmetric part of ``S`` (inverse of :func:`skew`)."""
    S = np.asarray(S, dtype=float)
    return 0.5 * np.stack(
        [S[..., 2, 1] - S[..., 1, 2], S[..., 0, 2] - S[..., 2, 0], S[..., 1, 0] - S[..., 0, 1]],
        axis=-1,
    )


def _rot(angle: ArrayLike, i: int, j: int, k: int) -> Array:
    a = np.asarray(angle, dtype=float)
    c, s = np.cos(a), np.sin(a)
    R = np.zeros(a.shape + (3, 3))
    R[..., k, k] = 1.0
    R[..., i, i], R[..., i, j] = c, -s
    R[..., j, i], R[..., j, j] = s, c
    return R


def rot_x(angle: ArrayLike) -> Array:
    """Rotation by ``angle`` about X (rad)."""
    return _rot(angle, 1, 2, 0)


def rot_y(angle: ArrayLike) -> Array:
    """Rotation by ``angle`` about Y (rad)."""
    return _rot(angle, 2, 0, 1)


def rot_z(angle: ArrayLike) -> Array:
    """Rotation by ``angle`` about Z (rad)."""
    return _rot(angle, 0, 1, 2)


def R_from_euler_zyz(phi: ArrayLike, theta: ArrayLike, psi: ArrayLike) -> Array:
    """R = Rz(phi) Ry(theta) Rz(psi): the paper's Z-Y-Z Euler angles (intrinsic)."""
    return rot_z(phi) @ rot_y(theta) @ rot_z(psi)


def euler_zyz_from_R(R: ArrayLike, tol: float = EULER_SINGULAR_TOL) -> tuple[Array, Array, Array]:
    """ZYZ angles (phi, theta, psi) of ``R`` with theta in [0, pi].

    On the singular set (sin theta < ``tol``: theta = 0 or pi) only phi + psi (theta = 0) or
    phi - psi (theta = pi) is defined; there phi = 0 is chosen and the whole rotation about Z
    goes to psi. No division is involved, so the result is finite everywhere.
    """
    R = np.asarray(R, dtype=float)
    s_theta = np.hypot(R[..., 0, 2], R[..., 1, 2])
    theta = np.arctan2(s_theta, R[..., 2, 2])
    regular = s_theta >= tol
    phi = np.where(regular, np.arctan2(R[..., 1, 2], R[..., 0, 2]), 0.0)
    psi_regular = np.arctan2(R[..., 2, 1], -R[..., 2, 0])
    # theta = 0: R = Rz(phi + psi); theta = pi: R = Rz(phi - psi) Ry(pi), R[1,0] = sin(psi - phi).
    up = R[..., 2, 2] > 0.0
    psi_singular = np.where(
        up, np.arctan2(R[..., 1, 0], R[..., 0, 0]), np.arctan2(R[..., 1, 0], -R[..., 0, 0])
    )
    psi = np.where(regular, psi_regular, psi_singular)
    return phi, theta, psi


def is_rotation(R: ArrayLike, tol: float = 1e-9) -> bool:
    """True when the 3x3 ``R`` is orthonormal with determinant +1 (to ``tol``: the entries
    of R^T R - I and det R - 1, odv.spatial.kernel.rotation_error)."""
    R = np.asarray(R, dtype=float)
    return R.shape == (3, 3) and bool(rotation_error(np.ascontiguousarray(R).reshape(9)) <= tol)


def so3_exp(w: ArrayLike) -> Array:
    """exp([w x]): the rotation by |w| rad about w/|w| (Rodrigues, series near zero)."""
    w = np.asarray(w, dtype=float)
    th2 = np.sum(w * w, axis=-1)[..., None, None]
    th = np.sqrt(th2)
    small = th2 < 1e-12
    safe = np.where(small, 1.0, th)
    a = np.where(small, 1.0 - th2 / 6.0, np.sin(safe) / safe)
    b = np.where(small, 0.5 - th2 / 24.0, (1.0 - np.cos(safe)) / (safe * safe))
    K = skew(w)
    return np.eye(3) + a * K + b * (K @ K)


def so3_log(R: ArrayLike) -> Array:
    """The rotation vector w with so3_exp(w) = R, |w| in [0, pi]."""
    return _quat_to_rotvec(quat_from_R(R))


def quat_from_R(R: ArrayLike) -> Array:
    """Unit quaternion (w, x, y, z), w >= 0, of a rotation matrix (Shepperd's method), or of
    each of a stack of them."""
    R = np.asarray(R, dtype=float)
    if R.shape == (3, 3) and np.isfinite(R).all():
        return _quat_from_one_R(R)
    tr = np.trace(R, axis1=-2, axis2=-1)
    cands = np.stack(
        [
            np.stack([1 + tr, R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0],
                      R[..., 1, 0] - R[..., 0, 1]], axis=-1),
            np.stack([R[..., 2, 1] - R[..., 1, 2], 1 + 2 * R[..., 0, 0] - tr,
                      R[..., 0, 1] + R[..., 1, 0], R[..., 0, 2] + R[..., 2, 0]], axis=-1),
            np.stack([R[..., 0, 2] - R[..., 2, 0], R[..., 0, 1] + R[..., 1, 0],
                      1 + 2 * R[..., 1, 1] - tr, R[..., 1, 2] + R[..., 2, 1]], axis=-1),
            np.stack([R[..., 1, 0] - R[..., 0, 1], R[..., 0, 2] + R[..., 2, 0],
                      R[..., 1, 2] + R[..., 2, 1], 1 + 2 * R[..., 2, 2] - tr], axis=-1),
        ],
        axis=-2,
    )
    diag = np.stack([tr, R[..., 0, 0], R[..., 1, 1], R[..., 2, 2]], axis=-1)
    best = np.argmax(diag, axis=-1)
    q = np.take_along_axis(cands, best[..., None, None], axis=-2)[..., 0, :]
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(q[..., :1] < 0.0, -q, q)


def _quat_from_one_R(R: Array) -> Array:
    """quat_from_R of one finite matrix in scalar arithmetic: the same operations in the same
    order, so the same numbers, about 30 times faster than the stacked form (a run's set-up
    converts a few hundred rotations)."""
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = R.tolist()
    tr = r00 + r11 + r22
    diag = (tr, r00, r11, r22)
    best = diag.index(max(diag))  # the first of equal ones, as np.argmax
    if best == 0:
        q = (1 + tr, r21 - r12, r02 - r20, r10 - r01)
    elif best == 1:
        q = (r21 - r12, 1 + 2 * r00 - tr, r01 + r10, r02 + r20)
    elif best == 2:
        q = (r02 - r20, r01 + r10, 1 + 2 * r11 - tr, r12 + r21)
    else:
        q = (r10 - r01, r02 + r20, r12 + r21, 1 + 2 * r22 - tr)
    a = np.array(q)
    a /= np.linalg.norm(a, axis=-1, keepdims=True)
    return -a if a[0] < 0.0 else a


def R_from_quat(quat_wxyz: ArrayLike) -> Array:
    """Rotation matrix of a quaternion (w, x, y, z); the quaternion is normalised first."""
    q = np.asarray(quat_wxyz, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    R = np.empty(q.shape[:-1] + (3, 3))
    R[..., 0, 0] = 1 - 2 * (y * y + z * z)
    R[..., 0, 1] = 2 * (x * y - w * z)
    R[..., 0, 2] = 2 * (x * z + w * y)
    R[..., 1, 0] = 2 * (x * y + w * z)
    R[..., 1, 1] = 1 - 2 * (x * x + z * z)
    R[..., 1, 2] = 2 * (y * z - w * x)
    R[..., 2, 0] = 2 * (x * z - w * y)
    R[..., 2, 1] = 2 * (y * z + w * x)
    R[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return R


def _quat_to_rotvec(q: Array) -> Array:
    v = q[..., 1:]
    s = np.linalg.norm(v, axis=-1)
    angle = 2.0 * np.arctan2(s, q[..., 0])
    small = s < 1e-12
    scale = np.where(small, 2.0 / np.where(small, q[..., 0], 1.0), angle / np.where(small, 1.0, s))
    return v * scale[..., None]
