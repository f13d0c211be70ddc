"""Reference solution of eqs. (2)-(10) with scipy's ``solve_ivp`` (for tests and benchmarks).

An independent code path from :class:`odv.virtual.VirtualModel`: the state carries the rotation
matrix ^O R_G (9 entries, dR/dt = R [w x]) instead of a quaternion, the equations are written
with the paper's matrices as printed (^G R_S, ^S R_ThetaOmega = E_zyz, ^S R_OmegaTheta =
E_zyz^-1 from :mod:`odv.spatial`), and an adaptive high-order integrator (DOP853) is restarted
at every sample so the zero-order-held wrench is reproduced exactly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.integrate import solve_ivp

from odv.spatial import E_zyz, E_zyz_inv, euler_zyz_from_R, rot_y, skew, so3_exp, unskew
from odv.virtual.params import VirtualObjectParams

Array = NDArray[np.float64]


def _cross(a: Array, b: Array) -> Array:
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]])


@dataclass(frozen=True)
class ReferenceTrajectory:
    """Samples at t[k] (k = 0..N) of the reference solution."""

    t: Array
    p_OG: Array  # (N+1, 3)
    R_OG: Array  # (N+1, 3, 3)
    v_OG_G: Array  # (N+1, 3)
    w_OG_G: Array  # (N+1, 3)


def reference_rhs(
    params: VirtualObjectParams,
    F_Ga_G: Array,
    R_OC0: Array,
    p_OC0: Array,
    v_OC_O: Array,
    w_OC_O: Array,
    t0C: float,
):
    """The right-hand side f(t, y) of eq. (8) with (9), (10), y = [p_OG, R_OG (row-major), v, w].

    C moves with the constant twist (v_OC_O, w_OC_O) from the pose (R_OC0, p_OC0) at t0C.
    """
    m = params.mass
    I_G = np.array(params.inertia_G)
    I_inv = np.linalg.inv(I_G)
    K_P, D_P = np.array(params.K_P), np.array(params.D_P)
    K_T, D_T = np.array(params.K_Theta), np.array(params.D_Theta)
    g_v = np.array(params.gravity_v)
    R_CS = rot_y(-np.pi / 2)  # S: C rotated by -pi/2 about Y_C
    f_Ga, n_Ga = F_Ga_G[:3], F_Ga_G[3:]

    P_T = 0.5 * np.trace(K_T) * np.eye(3) - K_T
    rotating_C = bool(np.any(w_OC_O))
    R_OC_fixed = np.array(R_OC0, dtype=float)

    def rhs(t: float, y: Array) -> Array:
        p_OG = y[0:3]
        R_OG = y[3:12].reshape(3, 3)
        v, w = y[12:15], y[15:18]
        R_GO = R_OG.T
        R_OC = so3_exp(w_OC_O * (t - t0C)) @ R_OC0 if rotating_C else R_OC_fixed
        p_OC = p_OC0 + v_OC_O * (t - t0C)
        p_GC = p_OG - p_OC  # the paper's ^O p_GC = ^O p_G - ^O p_C
        p_GC_dot = R_OG @ v - v_OC_O
        if params.compliance_axes == "G":  # eq. (9) with eq. (2)
            F_G = (f_Ga - m * _cross(w, v) + R_GO @ (m * g_v)
                   - D_P @ R_GO @ p_GC_dot - K_P @ R_GO @ p_GC)
        else:  # eq. (7): ^G R_C K_P ^C R_O
            R_GC = R_GO @ R_OC
            F_G = (f_Ga - m * _cross(w, v) + R_GO @ (m * g_v)
                   - R_GC @ D_P @ R_GC.T @ R_GO @ p_GC_dot - R_GC @ K_P @ R_GC.T @ R_GO @ p_GC)
        R_OS = R_OC @ R_CS
        R_SG = R_OS.T @ R_OG
        w_rel_S = R_SG @ w - R_OS.T @ w_OC_O  # ^S R_G ^G w_G - ^S R_O ^O w_C
        if params.orientation_law == "euler_zyz":
            dphi, dtheta, dpsi = euler_zyz_from_R(R_SG)
            phi_GC = np.array([dphi, dtheta - np.pi / 2, dpsi])  # eq. (3)
            E = E_zyz(dphi, dtheta)  # eq. (5) ^S R_ThetaOmega
            Einv = E_zyz_inv(dphi, dtheta)  # eq. (6) ^S R_OmegaTheta
            R_GS = R_SG.T
            tau = -(R_GS @ E @ D_T @ Einv @ w_rel_S) - R_GS @ E @ K_T @ phi_GC  # eq. (10)
        else:
            # U = 2 q_v^T K q_v written on the matrix: U = tr(P (I - ^C R_G)) with
            # P = tr(K)/2 I - K, whose body-frame gradient gives tau = -2 vee(skew(P ^C R_G)).
            R_CG = R_OC.T @ R_OG
            tau = (-2.0 * unskew(P_T @ R_CG)
                   - R_CG.T @ D_T @ R_CG @ (R_SG.T @ w_rel_S))
        N_G = n_Ga - _cross(w, I_G @ w) + tau  # eq. (10)
        dy = np.empty(18)
        dy[0:3] = R_OG @ v  # eq. (8), first row
        dy[3:12] = (R_OG @ skew(w)).ravel()  # SO(3) kinematics instead of eq. (8)'s Euler rates
        dy[12:15] = F_G / m  # eq. (8): d/dt ^G p_dot_G = m_d^-1 F_G
        dy[15:18] = I_inv @ N_G  # eq. (8): d/dt ^G w_G = ^G I_G^-1 N_G
        return dy

    return rhs


def simulate_reference(
    params: VirtualObjectParams,
    dt: float,
    F_samples: ArrayLike,
    R_OG0: ArrayLike | None = None,
    p_OG0: ArrayLike | None = None,
    v_OG_G0: ArrayLike | None = None,
    w_OG_G0: ArrayLike | None = None,
    v_OC_O: ArrayLike | None = None,
    w_OC_O: ArrayLike | None = None,
    rtol: float = 1e-10,
    atol: float = 1e-12,
) -> ReferenceTrajectory:
    """Integrate eqs. (2)-(10) over len(F_samples) samples of ``dt``, wrench k held on [k dt,
    (k+1) dt). C starts at the parameters' pose and moves with the constant twist given."""
    F = np.asarray(F_samples, dtype=float).reshape(-1, 6)
    n = F.shape[0]
    R0 = np.array(params.R_OC if R_OG0 is None else R_OG0, dtype=float)
    y = np.concatenate([
        np.array(params.p_OC if p_OG0 is None else p_OG0, dtype=float),
        R0.ravel(),
        np.zeros(3) if v_OG_G0 is None else np.asarray(v_OG_G0, dtype=float),
        np.zeros(3) if w_OG_G0 is None else np.asarray(w_OG_G0, dtype=float),
    ])
    vC = np.zeros(3) if v_OC_O is None else np.asarray(v_OC_O, dtype=float)
    wC = np.zeros(3) if w_OC_O is None else np.asarray(w_OC_O, dtype=float)
    R_OC0, p_OC0 = np.array(params.R_OC), np.array(params.p_OC)
    out = np.empty((n + 1, 18))
    out[0] = y
    for k in range(n):
        rhs = reference_rhs(params, F[k], R_OC0, p_OC0, vC, wC, 0.0)
        sol = solve_ivp(rhs, (k * dt, (k + 1) * dt), y, method="DOP853", rtol=rtol, atol=atol)
        if not sol.success:
            raise RuntimeError(f"reference integration failed at sample {k}: {sol.message}")
        y = sol.y[:, -1]
        out[k + 1] = y
    t = dt * np.arange(n + 1, dtype=float)
    return ReferenceTrajectory(t, out[:, 0:3].copy(), out[:, 3:12].reshape(-1, 3, 3).copy(),
                               out[:, 12:15].copy(), out[:, 15:18].copy())
