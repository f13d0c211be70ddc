"""The Newton-Euler regressor of a rigid object held by a wrist F/T sensor (eq. R1-R3 of
docs/identification.md; the paper's eqs. (15)-(16) written about E instead of B).

The sensor at E reports F_m_E = [f; n], the wrench the robot applies to the object at E, in E
(docs/frames.md). With no operator, Newton and Euler about E give (c = p_EB_E the centre of
mass, h = m c the first moment, I_E the inertia about E's origin in E axes)

    f = m (a - g) + [dw x] h + [w x][w x] h                       (R1)
    n = I_E dw + w x (I_E w) - (a - g) x h                          (R2)

where a = a_OE_E is the inertial acceleration of E's origin expressed in E (no gravity in it;
a = d/dt v_OE_E + w x v_OE_E) and g = g_E = R_EO g_O. Both are linear in the ten inertial
parameters pi = [m, h_x, h_y, h_z, Ixx, Ixy, Ixz, Iyy, Iyz, Izz] (Atkeson, An & Hollerbach
1986):  F_m_E = Y(a, w, dw, g) pi.  A sensor bias b (constant in the sensor frame) adds
F_meas = Y pi + b, i.e. the extended regressor [Y, I_6] acting on theta = [pi; b].
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from odv.spatial import skew

Array = NDArray[np.float64]

#: Names of the ten inertial parameters, in the order of the regressor's columns.
PARAMETER_NAMES = ("m", "mc_x", "mc_y", "mc_z", "I_xx", "I_xy", "I_xz", "I_yy", "I_yz", "I_zz")
#: Names of the six sensor-bias components (force then torque, in E).
BIAS_NAMES = ("b_fx", "b_fy", "b_fz", "b_nx", "b_ny", "b_nz")
#: All sixteen unknowns of the extended regressor, in column order.
THETA_NAMES = PARAMETER_NAMES + BIAS_NAMES


def inertia_dot_matrix(w: ArrayLike) -> Array:
    """L(w) with L(w) @ [Ixx, Ixy, Ixz, Iyy, Iyz, Izz] = I @ w for a symmetric I; (..., 3, 6)."""
    w = np.asarray(w, dtype=float)
    L = np.zeros(w.shape[:-1] + (3, 6))
    wx, wy, wz = w[..., 0], w[..., 1], w[..., 2]
    L[..., 0, 0], L[..., 0, 1], L[..., 0, 2] = wx, wy, wz
    L[..., 1, 1], L[..., 1, 3], L[..., 1, 4] = wx, wy, wz
    L[..., 2, 2], L[..., 2, 4], L[..., 2, 5] = wx, wy, wz
    return L


def regressor(a_OE_E: ArrayLike, w_OE_E: ArrayLike, dw_OE_E: ArrayLike, g_E: ArrayLike) -> Array:
    """Y with F_m_E = Y @ pi (eqs. R1, R2); inputs (..., 3), output (..., 6, 10).

    ``a_OE_E``: inertial acceleration of E's origin in E axes (m/s^2, gravity not included);
    ``w_OE_E``, ``dw_OE_E``: angular velocity (rad/s) and acceleration (rad/s^2) of E in O,
    in E axes; ``g_E``: gravity in E axes (m/s^2, e.g. R_EO @ (0, 0, -9.81)).

    Example: at rest, upright, ``regressor(0, 0, 0, (0, 0, -9.81)) @ pi`` is
    (0, 0, 9.81 m, 9.81 h_y, -9.81 h_x, 0): the robot holds the weight up.
    """
    a = np.asarray(a_OE_E, dtype=float)
    w = np.asarray(w_OE_E, dtype=float)
    dw = np.asarray(dw_OE_E, dtype=float)
    g = np.asarray(g_E, dtype=float)
    a, w, dw, g = np.broadcast_arrays(a, w, dw, g)
    s = a - g  # the "specific force" of E's origin
    Sw = skew(w)
    Y = np.zeros(s.shape[:-1] + (6, 10))
    Y[..., :3, 0] = s  # R1: m (a - g)
    Y[..., :3, 1:4] = skew(dw) + Sw @ Sw  # R1: ([dw x] + [w x]^2) h
    Y[..., 3:, 1:4] = -skew(s)  # R2: -(a - g) x h
    Y[..., 3:, 4:] = inertia_dot_matrix(dw) + Sw @ inertia_dot_matrix(w)  # R2: I dw + w x I w
    return Y


def regressor_with_bias(
    a_OE_E: ArrayLike, w_OE_E: ArrayLike, dw_OE_E: ArrayLike, g_E: ArrayLike
) -> Array:
    """[Y, I_6] (eq. R3): F_meas = Y pi + b; output (..., 6, 16)."""
    Y = regressor(a_OE_E, w_OE_E, dw_OE_E, g_E)
    out = np.zeros(Y.shape[:-1] + (16,))
    out[..., :10] = Y
    out[..., :, 10:] = np.eye(6)
    return out


def sensor_wrench(
    pi: ArrayLike, a_OE_E: ArrayLike, w_OE_E: ArrayLike, dw_OE_E: ArrayLike, g_E: ArrayLike
) -> Array:
    """F_m_E = Y pi: the wrench the robot applies to the object at E, in E; (..., 6)."""
    return np.einsum("...ij,j->...i", regressor(a_OE_E, w_OE_E, dw_OE_E, g_E), np.asarray(pi))
