"""Moving wrenches and twists between points and frames: eqs. (1), (13), (14), (25), (26).

A pose is a pair (R_AB, p_AB_A): the orientation of B in A and the vector from A's origin to
B's, expressed in A. A wrench F_A = [f; n] acts at A's origin with components in A; a twist
V_A = [v; w] is the velocity of the point at A's origin and the angular velocity, in A.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from odv.spatial.rotation import skew

Array = NDArray[np.float64]


def wrench_transform(R_BA: ArrayLike, p_BA_B: ArrayLike) -> Array:
    """The 6x6 matrix of eqs. (1), (13), (14), (26): F_B = X @ F_A.

    ``R_BA`` is the orientation of A in B and ``p_BA_B`` the vector from B to A in B (the
    paper's ^B p_AB, "position of A observed from B"): the force is rotated and its moment
    about B gains p_BA x f.
    """
    R = np.asarray(R_BA, dtype=float)
    X = np.zeros(R.shape[:-2] + (6, 6))
    X[..., :3, :3] = R
    X[..., 3:, 3:] = R
    X[..., 3:, :3] = skew(p_BA_B) @ R
    return X


def twist_transform(R_BA: ArrayLike, p_BA_B: ArrayLike) -> Array:
    """The 6x6 matrix with V_B = X @ V_A for a rigid body: v_B = R v_A + p_BA x (R w_A).

    It is the inverse transpose of :func:`wrench_transform`, so F_B . V_B = F_A . V_A.
    """
    R = np.asarray(R_BA, dtype=float)
    X = np.zeros(R.shape[:-2] + (6, 6))
    X[..., :3, :3] = R
    X[..., 3:, 3:] = R
    X[..., :3, 3:] = skew(p_BA_B) @ R
    return X


def shift_wrench(F_A: ArrayLike, R_BA: ArrayLike, p_BA_B: ArrayLike) -> Array:
    """The wrench F_A moved to B's origin and expressed in B (eq. 1 with H -> G)."""
    F_A = np.asarray(F_A, dtype=float)
    R = np.asarray(R_BA, dtype=float)
    f = np.einsum("...ij,...j->...i", R, F_A[..., :3])
    n = np.einsum("...ij,...j->...i", R, F_A[..., 3:]) + np.cross(np.asarray(p_BA_B), f)
    return np.concatenate([f, n], axis=-1)


def shift_twist(V_A: ArrayLike, R_BA: ArrayLike, p_BA_B: ArrayLike) -> Array:
    """The rigid-body twist V_A seen at B's origin and expressed in B."""
    V_A = np.asarray(V_A, dtype=float)
    R = np.asarray(R_BA, dtype=float)
    w = np.einsum("...ij,...j->...i", R, V_A[..., 3:])
    v = np.einsum("...ij,...j->...i", R, V_A[..., :3]) + np.cross(np.asarray(p_BA_B), w)
    return np.concatenate([v, w], axis=-1)


def invert(R_AB: ArrayLike, p_AB_A: ArrayLike) -> tuple[Array, Array]:
    """(R_BA, p_BA_B) from (R_AB, p_AB_A)."""
    R_BA = np.swapaxes(np.asarray(R_AB, dtype=float), -1, -2)
    return R_BA, -np.einsum("...ij,...j->...i", R_BA, np.asarray(p_AB_A, dtype=float))


def compose(
    R_AB: ArrayLike, p_AB_A: ArrayLike, R_BC: ArrayLike, p_BC_B: ArrayLike
) -> tuple[Array, Array]:
    """(R_AC, p_AC_A) from the poses of B in A and of C in B."""
    R_AB = np.asarray(R_AB, dtype=float)
    p = np.asarray(p_AB_A, dtype=float) + np.einsum("...ij,...j->...i", R_AB, np.asarray(p_BC_B))
    return R_AB @ np.asarray(R_BC, dtype=float), p
