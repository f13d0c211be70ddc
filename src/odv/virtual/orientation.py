"""Orientation impedance laws of the virtual object about the compliance centre C.

Two laws, selected by ``VirtualObjectParams.orientation_law``:

``euler_zyz`` -- the paper's eqs. (3)-(6). S is C rotated by -pi/2 about Y_C, the error is the
ZYZ angles of G seen from S minus (0, pi/2, 0) (eq. 3), and the restoring torque is
``-^G R_S ^S R_ThetaOmega [K_Theta phi_GC + D_Theta ^S R_OmegaTheta (w_G - w_C)_S]`` (eq. 4).
Eq. (6) divides by sin dtheta: below ``sin_min`` the division is clamped (regularised) and the
call reports it as singular.

``quaternion`` -- singularity-free: the potential U = 2 q_v^T K_Theta q_v of the unit quaternion
q_CG = (w, q_v) of G relative to C (q_v in C's = G's coordinates of the rotation axis) gives the
torque in G ``-2 (w I - [q_v x]) K_Theta q_v`` (smooth on all of SO(3), even in q, so the
double cover does not matter), and the damping ``-^G R_C D_Theta ^C R_G (w_G - w_C)_G``.

At G = C both reduce to ``-K_Theta delta_C - D_Theta (w_G - w_C)_C`` with delta_C the small
rotation vector of G relative to C in C's axes: entry i of K_Theta, D_Theta acts about C's axis
i. (Derivation in docs/virtual_model.md.)
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

#: ^S R_C = Ry(pi/2): S is C rotated by -pi/2 about Y_C, so R_CS = Ry(-pi/2).
R_SC = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])
R_SC.setflags(write=False)


def euler_error(R_CG: Array) -> tuple[Array, float]:
    """Eq. (3): phi_GC = (dphi, dtheta - pi/2, dpsi) and sin(dtheta), from ^C R_G.

    (dphi, dtheta, dpsi) are the ZYZ angles of ^S R_G = ^S R_C ^C R_G with dtheta in [0, pi];
    on the singular set (sin dtheta ~ 0) dphi = 0 and the whole rotation about Z goes to dpsi
    (as in :func:`odv.spatial.euler_zyz_from_R`).
    """
    # ^S R_G = Ry(pi/2) ^C R_G: rows (r2, r1, -r0) of R_CG.
    a02, a12, a22 = R_CG[2, 2], R_CG[1, 2], -R_CG[0, 2]
    st = math.hypot(a02, a12)
    dtheta = math.atan2(st, a22)
    if st >= 1e-12:
        dphi = math.atan2(a12, a02)
        dpsi = math.atan2(R_CG[0, 1] * -1.0, R_CG[0, 0])  # atan2(R_SG[2,1], -R_SG[2,0])
    else:
        dphi = 0.0
        # R_SG[1,0], R_SG[0,0] = R_CG[1,0], R_CG[2,0]
        dpsi = math.atan2(R_CG[1, 0], R_CG[2, 0] if a22 > 0.0 else -R_CG[2, 0])
    return np.array([dphi, dtheta - 0.5 * math.pi, dpsi]), st


def euler_torque(
    R_CG: Array, w_rel_G: Array, K: Array, D: Array, sin_min: float
) -> tuple[Array, float]:
    """Eq. (4)'s impedance torque on G, in G, and sin(dtheta) (the law is singular near 0).

    ``w_rel_G`` is ^G w_G - ^G R_O ^O w_C. Returns the torque that appears on the right-hand
    side of Euler's equation (minus the two impedance terms of eq. 4 / eq. 10).
    """
    phi_GC, st = euler_error(R_CG)
    dphi, theta = phi_GC[0], phi_GC[1] + 0.5 * math.pi
    cf, sf, ct = math.cos(dphi), math.sin(dphi), math.cos(theta)
    R_SG = R_SC @ R_CG
    w_S = R_SG @ w_rel_G  # ^S R_G ^G w_G - ^S R_O ^O w_C
    sc = max(st, sin_min)  # regularised sin(dtheta) for eq. (6)
    # eq. (6): ^S R_OmegaTheta (w_S) = Euler-angle rates of G seen from S
    rates = np.array([
        (-cf * ct * w_S[0] - sf * ct * w_S[1]) / sc + w_S[2],
        -sf * w_S[0] + cf * w_S[1],
        (cf * w_S[0] + sf * w_S[1]) / sc,
    ])
    g = K @ phi_GC + D @ rates
    # eq. (5): ^S R_ThetaOmega applied to the generalised impedance force
    tau_S = np.array([-sf * g[1] + cf * st * g[2], cf * g[1] + sf * st * g[2], g[0] + ct * g[2]])
    return -(R_SG.T @ tau_S), st


def euler_potential(R_CG: Array, K: Array) -> float:
    """0.5 phi_GC^T K_Theta phi_GC: the nominal energy of the Euler-law spring.

    The law's torque is ^S R_ThetaOmega K phi (eq. 4), not the gradient of this function
    (which would use the inverse transpose of eq. 5), so this is a bookkeeping value only.
    """
    phi, _ = euler_error(R_CG)
    return 0.5 * float(phi @ K @ phi)


def quaternion_torque(quat_CG_wxyz: Array, R_GC: Array, w_rel_G: Array, K: Array,
                      D: Array) -> Array:
    """Singularity-free law: -grad of 2 q_v^T K q_v minus damping, torque on G in G."""
    w = quat_CG_wxyz[0]
    qv = quat_CG_wxyz[1:]
    Kq = K @ qv
    cx = np.array([qv[1] * Kq[2] - qv[2] * Kq[1], qv[2] * Kq[0] - qv[0] * Kq[2],
                   qv[0] * Kq[1] - qv[1] * Kq[0]])  # q_v x K q_v
    tau = -2.0 * (w * Kq - cx)
    return tau - R_GC @ (D @ (R_GC.T @ w_rel_G))


def quaternion_potential(quat_CG_wxyz: Array, K: Array) -> float:
    """U = 2 q_v^T K_Theta q_v (= K theta^2 / 2 for small theta; 2 k at theta = pi)."""
    qv = np.asarray(quat_CG_wxyz)[1:]
    return 2.0 * float(qv @ K @ qv)
