"""numba kernels of the control cycle: observer, virtual model, controller, fused into one call.

Each kernel repeats, in scalar code, the arithmetic of the reference block it replaces
(``odv.estimation.observer``, ``odv.virtual.model``, ``odv.control.model_following`` and
``odv.control.scara``, ``odv.cycle``), with the paper's equation numbers in the comments.
The tests (tests/test_fast_*.py) compare every kernel with its block to 1e-9 relative.

The parameters and the state of all blocks live in two contiguous float64 arrays ``P`` and
``S`` (offsets below; matrices row-major, flags and counters stored as exact floats), so one
cycle is one call with five arguments. All kernels are compiled with ``cache=True``: the
machine code is stored next to this file in ``__pycache__`` and loaded on the next start.
No ``fastmath``: it would reorder the sums and break the bit-for-bit agreement.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# ---------------------------------------------------------------- layout of P and S
# (kept in this file: numba freezes these constants into the cached machine code, and its
# cache is invalidated by this file's modification time only)


class _Layout:
    def __init__(self) -> None:
        self.size = 0

    def add(self, n: int) -> int:
        o = self.size
        self.size += n
        return o


_p = _Layout()
# --- observer (HandlingWrenchObserver)
OB_M = _p.add(1)
OB_I = _p.add(9)
OB_R_EB = _p.add(9)
OB_R_BE = _p.add(9)
OB_P_EB_E = _p.add(3)
OB_P_BE_B = _p.add(3)
OB_MG_O = _p.add(3)
OB_B0 = _p.add(18)
OB_B1 = _p.add(18)
OB_B2 = _p.add(18)
OB_A1 = _p.add(18)
OB_A2 = _p.add(18)
OB_EASY = _p.add(1)
# --- cycle geometry
CY_MASK = _p.add(6)
CY_R_GB = _p.add(9)
CY_R_GE = _p.add(9)
CY_P_GB_G = _p.add(3)
CY_P_GE_G = _p.add(3)
CY_R_EB = _p.add(9)
CY_P_EB_E = _p.add(3)
# --- virtual model (VirtualModel, compliance centre fixed)
VM_M = _p.add(1)
VM_I = _p.add(9)
VM_I_INV = _p.add(9)
VM_K_P = _p.add(9)
VM_D_P = _p.add(9)
VM_K_T = _p.add(9)
VM_D_T = _p.add(9)
VM_MG_O = _p.add(3)
VM_AXES_C = _p.add(1)
VM_EULER = _p.add(1)
VM_SIN_MIN = _p.add(1)
VM_H = _p.add(1)
VM_SUBSTEPS = _p.add(1)
VM_P_C = _p.add(3)
VM_Q_C = _p.add(4)
VM_R_C = _p.add(9)
VM_QCONJ_C = _p.add(4)
# --- controller (ModelFollowingController + ScaraModel)
CT_DT = _p.add(1)
CT_KP = _p.add(1)
CT_KD = _p.add(1)
CT_TAU_MAX = _p.add(3)
CT_DOB_A = _p.add(1)
CT_ELBOW = _p.add(1)
CT_FFW = _p.add(1)
CT_FSMOOTH = _p.add(1)
CT_HFC = _p.add(1)
CT_DC = _p.add(1)
CT_STHR = _p.add(1)
CT_DLS = _p.add(1)
CT_HOLD = _p.add(1)
CT_NAN_D = _p.add(3)
CT_L = _p.add(3)
CT_AB = _p.add(6)  # a01, b01, a02, b02, a12, b12
CT_DIAG = _p.add(3)  # d0, d1, d2
CT_ARM = _p.add(3)
CT_VISC = _p.add(3)
CT_COUL = _p.add(3)
P_SIZE = _p.size

_s = _Layout()
# --- observer
SO_S1 = _s.add(18)
SO_S2 = _s.add(18)
SO_Y = _s.add(18)
SO_U = _s.add(18)
SO_FHAT = _s.add(6)
SO_FBM = _s.add(6)
SO_R_OB = _s.add(9)
# --- cycle outputs
SC_F_BA_B_HAT = _s.add(6)
SC_F_A_E_O_HAT = _s.add(6)
SC_X_REF = _s.add(3)
SC_XD_REF = _s.add(3)
SC_XDD_REF = _s.add(3)
SC_TAU = _s.add(3)
SC_PHI_PREV = _s.add(1)
SC_READY = _s.add(1)
# --- virtual model
SV_Y = _s.add(13)  # p_OG, q_OG (wxyz), v_OG_G, w_OG_G
SV_R = _s.add(9)
SV_ACC = _s.add(6)  # dv_OG_G, dw_OG_G at the end of the step
SV_LAST_SIN = _s.add(1)
SV_SING_COUNT = _s.add(1)
SV_SINGULAR = _s.add(1)
SV_TIME = _s.add(1)
SV_K = _s.add(4 * 13)  # RK4 stages (scratch)
SV_YT = _s.add(13)  # stage state (scratch)
# --- controller
ST_Q_REF = _s.add(3)
ST_QD_REF = _s.add(3)
ST_QDD_REF = _s.add(3)
ST_D_HAT = _s.add(3)
ST_TAU_H = _s.add(3)
ST_TAU_CMD = _s.add(3)
ST_TAU = _s.add(3)
ST_P_PREV = _s.add(3)
ST_U_PREV = _s.add(3)
ST_HAVE_REF = _s.add(1)
ST_DOB_PRIMED = _s.add(1)
ST_MANIP = _s.add(1)
ST_SINGULAR = _s.add(1)
ST_UNREACHABLE = _s.add(1)
ST_SATURATED = _s.add(1)
ST_STEPS = _s.add(1)
ST_SING_COUNT = _s.add(1)
ST_UNREACH_COUNT = _s.add(1)
ST_SAT_COUNT = _s.add(1)
ST_NONFINITE_COUNT = _s.add(1)
# --- scratch of cycle_step (preallocated here, so that a cycle allocates nothing)
SC_SCRATCH = _s.add(64)
# --- Euler-ZYZ errors (dphi, dtheta - pi/2, dpsi) of the last vim_deriv call (eq. 3), which
#     vim_step leaves at the new state: vim_energy_after_step reuses them
SV_EANG = _s.add(3)
S_SIZE = _s.size

HALF_PI = 0.5 * math.pi
TWO_PI = 2.0 * math.pi


# ---------------------------------------------------------------- 3-vector / 3x3 helpers
@njit(cache=True, inline="always")
def _mv(A, o, x0, x1, x2):
    """(A x) for the row-major 3x3 at A[o:o+9]."""
    return (A[o] * x0 + A[o + 1] * x1 + A[o + 2] * x2,
            A[o + 3] * x0 + A[o + 4] * x1 + A[o + 5] * x2,
            A[o + 6] * x0 + A[o + 7] * x1 + A[o + 8] * x2)


@njit(cache=True, inline="always")
def _mtv(A, o, x0, x1, x2):
    """(A^T x) for the row-major 3x3 at A[o:o+9]."""
    return (A[o] * x0 + A[o + 3] * x1 + A[o + 6] * x2,
            A[o + 1] * x0 + A[o + 4] * x1 + A[o + 7] * x2,
            A[o + 2] * x0 + A[o + 5] * x1 + A[o + 8] * x2)


@njit(cache=True, inline="always")
def _cross(a0, a1, a2, b0, b1, b2):
    return (a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0)


@njit(cache=True, inline="always")
def _mm(A, a, B, b, C, c):
    """C = A B for row-major 3x3 blocks (C may not alias A or B)."""
    for i in range(3):
        for j in range(3):
            C[c + 3 * i + j] = (A[a + 3 * i] * B[b + j] + A[a + 3 * i + 1] * B[b + 3 + j]
                                + A[a + 3 * i + 2] * B[b + 6 + j])


@njit(cache=True, inline="always")
def _R_from_q(q0, q1, q2, q3, R, o):
    """Rotation matrix of a (not necessarily unit) quaternion wxyz (VirtualModel._R_from_q)."""
    n = 1.0 / (q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3)
    R[o] = 1 - 2 * n * (q2 * q2 + q3 * q3)
    R[o + 1] = 2 * n * (q1 * q2 - q0 * q3)
    R[o + 2] = 2 * n * (q1 * q3 + q0 * q2)
    R[o + 3] = 2 * n * (q1 * q2 + q0 * q3)
    R[o + 4] = 1 - 2 * n * (q1 * q1 + q3 * q3)
    R[o + 5] = 2 * n * (q2 * q3 - q0 * q1)
    R[o + 6] = 2 * n * (q1 * q3 - q0 * q2)
    R[o + 7] = 2 * n * (q2 * q3 + q0 * q1)
    R[o + 8] = 1 - 2 * n * (q1 * q1 + q2 * q2)


@njit(cache=True, inline="always")
def _wrap(a):
    """Angle in (-pi, pi] (odv.control.scara._wrap)."""
    a = np.fmod(a + math.pi, TWO_PI)
    if a <= 0.0:
        a += TWO_PI
    return a - math.pi


@njit(cache=True, inline="always")
def _unwrap(angle, previous):
    """odv.cycle.unwrap: angle + 2 pi k nearest previous (Python's floored %)."""
    x = angle - previous + math.pi
    r = np.fmod(x, TWO_PI)
    if r != 0.0 and (r < 0.0) != (TWO_PI < 0.0):
        r += TWO_PI
    return previous + r - math.pi


# ---------------------------------------------------------------- observer (eqs. 13-23)
@njit(cache=True, inline="always")
def observer_step(P, S, F_m_E, R_OE, v_OE_O, w_OE_O):
    """HandlingWrenchObserver.step: ^E F_m, R_OE (row-major 9), twist of E in O -> ^B F_hat.

    Writes the estimate to S[SO_FHAT:SO_FHAT+6] (eq. 19).
    """
    _observer(P, S, F_m_E, R_OE, 0, v_OE_O[0], v_OE_O[1], v_OE_O[2], w_OE_O[0], w_OE_O[1],
              w_OE_O[2])


@njit(cache=True, inline="always")
def _observer(P, S, F_m_E, A, ao, vE0, vE1, vE2, wE0, wE1, wE2):
    """observer_step with R_OE at A[ao:ao+9] and the twist as scalars (no array views)."""
    u = S
    uo = SO_U
    # R_OB = R_OE R_EB; R_BO = R_OB^T
    for i in range(3):
        for j in range(3):
            S[SO_R_OB + 3 * i + j] = (A[ao + 3 * i] * P[OB_R_EB + j]
                                      + A[ao + 3 * i + 1] * P[OB_R_EB + 3 + j]
                                      + A[ao + 3 * i + 2] * P[OB_R_EB + 6 + j])
    o = SO_R_OB
    # w_OB_B = R_BO w_OE_O (rigid attachment)
    wB0, wB1, wB2 = _mtv(S, o, wE0, wE1, wE2)
    # v_OB_O = v_OE_O + w x p_EB_O (eq. 20 input, then in B)
    pe = OB_P_EB_E
    p0 = A[ao] * P[pe] + A[ao + 1] * P[pe + 1] + A[ao + 2] * P[pe + 2]
    p1 = A[ao + 3] * P[pe] + A[ao + 4] * P[pe + 1] + A[ao + 5] * P[pe + 2]
    p2 = A[ao + 6] * P[pe] + A[ao + 7] * P[pe + 1] + A[ao + 8] * P[pe + 2]
    c0, c1, c2 = _cross(wE0, wE1, wE2, p0, p1, p2)
    vB0, vB1, vB2 = _mtv(S, o, c0 + vE0, c1 + vE1, c2 + vE2)
    u[uo + 0], u[uo + 1], u[uo + 2] = vB0, vB1, vB2
    u[uo + 3], u[uo + 4], u[uo + 5] = wB0, wB1, wB2
    # eq. (14): ^B F_Bm = [R_BE f; [^B p_EB x] R_BE f + R_BE n]
    f0, f1, f2 = _mv(P, OB_R_BE, F_m_E[0], F_m_E[1], F_m_E[2])
    n0, n1, n2 = _mv(P, OB_R_BE, F_m_E[3], F_m_E[4], F_m_E[5])
    pb = OB_P_BE_B
    x0, x1, x2 = _cross(P[pb], P[pb + 1], P[pb + 2], f0, f1, f2)
    n0 += x0
    n1 += x1
    n2 += x2
    fb = SO_FBM
    S[fb], S[fb + 1], S[fb + 2], S[fb + 3], S[fb + 4], S[fb + 5] = f0, f1, f2, n0, n1, n2
    g = OB_MG_O
    t0, t1, t2 = _mtv(S, o, P[g], P[g + 1], P[g + 2])  # m ^B R_O ^O g
    easy = P[OB_EASY] != 0.0
    if easy:
        u[uo + 12], u[uo + 13], u[uo + 14] = f0 + t0, f1 + t1, f2 + t2
        u[uo + 15], u[uo + 16], u[uo + 17] = n0, n1, n2
    else:
        m = P[OB_M]
        a0, a1, a2 = _cross(wB0, wB1, wB2, vB0, vB1, vB2)
        u[uo + 6] = a0 * m - t0  # m w x v - m ^B g (eq. 19, first row)
        u[uo + 7] = a1 * m - t1
        u[uo + 8] = a2 * m - t2
        i0, i1, i2 = _mv(P, OB_I, wB0, wB1, wB2)
        b0, b1, b2 = _cross(wB0, wB1, wB2, i0, i1, i2)  # w x (I w) (eq. 19, second row)
        u[uo + 9], u[uo + 10], u[uo + 11] = b0, b1, b2
        u[uo + 12], u[uo + 13], u[uo + 14] = f0, f1, f2
        u[uo + 15], u[uo + 16], u[uo + 17] = n0, n1, n2
    # biquad bank, transposed direct form II (eqs. 18, 20, 22, 23)
    for i in range(18):
        ui = u[uo + i]
        y = P[OB_B0 + i] * ui + S[SO_S1 + i]
        S[SO_S1 + i] = (P[OB_B1 + i] * ui - P[OB_A1 + i] * y) + S[SO_S2 + i]
        S[SO_S2 + i] = P[OB_B2 + i] * ui - P[OB_A2 + i] * y
        S[SO_Y + i] = y
    y = SO_Y
    F = SO_FHAT
    if easy:
        for i in range(6):
            S[F + i] = -S[y + 12 + i]
    else:
        # eq. (19): m a_bar + [m w x v - m g] - f_bar_m;  I dw_bar + w x I w - n_bar_m
        m = P[OB_M]
        for i in range(3):
            S[F + i] = (m * S[y + i] + S[y + 6 + i]) - S[y + 12 + i]
        d0, d1, d2 = _mv(P, OB_I, S[y + 3], S[y + 4], S[y + 5])
        S[F + 3] = (d0 + S[y + 9]) - S[y + 15]
        S[F + 4] = (d1 + S[y + 10]) - S[y + 16]
        S[F + 5] = (d2 + S[y + 11]) - S[y + 17]


# ---------------------------------------------------------------- virtual model (eqs. 2-10)
@njit(cache=True, inline="always")
def _euler_torque(W, ro, w0, w1, w2, P, S):
    """odv.virtual.orientation.euler_torque: eqs. (3)-(6), torque on G in G, and sin dtheta.

    The angle errors go to S[SV_EANG:SV_EANG+3]. cos/sin of the angles are read off the
    matrix instead of evaluated from the angles (same numbers to rounding, ~1e-16):
    cos dphi = a02 / sin dtheta, sin dphi = a12 / sin dtheta, cos theta = a22 (the third
    column of ^S R_G is (cos dphi sin dtheta, sin dphi sin dtheta, cos dtheta)).
    """
    # eq. (3): ZYZ angles of ^S R_G = Ry(pi/2) ^C R_G
    a02, a12, a22 = W[ro + 8], W[ro + 5], -W[ro + 2]
    st = math.hypot(a02, a12)
    dtheta = math.atan2(st, a22)
    if st >= 1e-12:
        dphi = math.atan2(a12, a02)
        dpsi = math.atan2(W[ro + 1] * -1.0, W[ro + 0])
        cf, sf = a02 / st, a12 / st
    else:
        dphi = 0.0
        dpsi = math.atan2(W[ro + 3], W[ro + 6] if a22 > 0.0 else -W[ro + 6])
        cf, sf = 1.0, 0.0
    e0, e1, e2 = dphi, dtheta - HALF_PI, dpsi
    S[SV_EANG], S[SV_EANG + 1], S[SV_EANG + 2] = e0, e1, e2
    ct = a22
    # R_SG = R_SC R_CG: rows (r2, r1, -r0) of R_CG
    s00, s01, s02 = W[ro + 6], W[ro + 7], W[ro + 8]
    s10, s11, s12 = W[ro + 3], W[ro + 4], W[ro + 5]
    s20, s21, s22 = -W[ro + 0], -W[ro + 1], -W[ro + 2]
    wS0 = s00 * w0 + s01 * w1 + s02 * w2
    wS1 = s10 * w0 + s11 * w1 + s12 * w2
    wS2 = s20 * w0 + s21 * w1 + s22 * w2
    sc = max(st, P[VM_SIN_MIN])  # regularised sin(dtheta) for eq. (6)
    # eq. (6): Euler-angle rates of G seen from S
    r0 = (-cf * ct * wS0 - sf * ct * wS1) / sc + wS2
    r1 = -sf * wS0 + cf * wS1
    r2 = (cf * wS0 + sf * wS1) / sc
    k0, k1, k2 = _mv(P, VM_K_T, e0, e1, e2)
    d0, d1, d2 = _mv(P, VM_D_T, r0, r1, r2)
    g0, g1, g2 = k0 + d0, k1 + d1, k2 + d2
    # eq. (5): ^S R_ThetaOmega g
    t0 = -sf * g1 + cf * st * g2
    t1 = cf * g1 + sf * st * g2
    t2 = g0 + ct * g2
    # -(R_SG^T tau_S)
    x0 = -(s00 * t0 + s10 * t1 + s20 * t2)
    x1 = -(s01 * t0 + s11 * t1 + s21 * t2)
    x2 = -(s02 * t0 + s12 * t1 + s22 * t2)
    return x0, x1, x2, st


@njit(cache=True, inline="always")
def vim_deriv(P, S, F, Y, yo, out, oo, scratch):
    """VirtualModel._deriv for a fixed compliance centre: eqs. (2)/(7), (4)/(10), (8).

    State Y[yo:yo+13] = (p_OG, q_OG wxyz, v_OG_G, w_OG_G); wrench F (6,) at G in G.
    ``scratch`` holds >= 18 floats. Updates S[SV_LAST_SIN] with the smallest sin dtheta.
    """
    _deriv(P, S, F, 0, Y, yo, out, oo, scratch, 0)


@njit(cache=True, inline="always")
def _deriv(P, S, F, fo, Y, yo, out, oo, W, wo):
    """vim_deriv with the wrench at F[fo:fo+6] and 18 scratch floats at W[wo:] (no views)."""
    p0, p1, p2 = Y[yo], Y[yo + 1], Y[yo + 2]
    q0, q1, q2, q3 = Y[yo + 3], Y[yo + 4], Y[yo + 5], Y[yo + 6]
    v0, v1, v2 = Y[yo + 7], Y[yo + 8], Y[yo + 9]
    w0, w1, w2 = Y[yo + 10], Y[yo + 11], Y[yo + 12]
    _R_from_q(q0, q1, q2, q3, W, wo)
    pc = VM_P_C
    d0, d1, d2 = p0 - P[pc], p1 - P[pc + 1], p2 - P[pc + 2]  # p_CG_O
    r0, r1, r2 = _mv(W, wo, v0, v1, v2)  # v_rel_O = R v - v_C (C at rest)
    if P[VM_AXES_C] != 0.0:  # eq. (7): ^G R_C K_P ^C R_O p_GC
        a0, a1, a2 = _mtv(P, VM_R_C, d0, d1, d2)
        b0, b1, b2 = _mtv(P, VM_R_C, r0, r1, r2)
        k0, k1, k2 = _mv(P, VM_K_P, a0, a1, a2)
        c0, c1, c2 = _mv(P, VM_D_P, b0, b1, b2)
        e0, e1, e2 = _mv(P, VM_R_C, k0 + c0, k1 + c1, k2 + c2)
        fi0, fi1, fi2 = _mtv(W, wo, e0, e1, e2)
    else:  # eq. (2): K_P ^G R_O p_GC + D_P ^G R_O (p_dot_G - p_dot_C)
        a0, a1, a2 = _mtv(W, wo, d0, d1, d2)
        b0, b1, b2 = _mtv(W, wo, r0, r1, r2)
        k0, k1, k2 = _mv(P, VM_K_P, a0, a1, a2)
        c0, c1, c2 = _mv(P, VM_D_P, b0, b1, b2)
        fi0, fi1, fi2 = k0 + c0, k1 + c1, k2 + c2
    g = VM_MG_O
    gG0, gG1, gG2 = _mtv(W, wo, P[g], P[g + 1], P[g + 2])
    m = P[VM_M]
    x0, x1, x2 = _cross(w0, w1, w2, v0, v1, v2)
    # eq. (9): dv/dt = F_G / m_d - w x v (body-frame derivative, eq. 8)
    out[oo + 7] = ((F[fo] - fi0) + gG0) / m - x0
    out[oo + 8] = ((F[fo + 1] - fi1) + gG1) / m - x1
    out[oo + 9] = ((F[fo + 2] - fi2) + gG2) / m - x2
    # eq. (4) / (10): orientation impedance (C at rest: w_rel_G = w)
    if P[VM_EULER] != 0.0:
        # R_CG = R_C^T R, at W[wo+9:wo+18]
        for i in range(3):
            for j in range(3):
                W[wo + 9 + 3 * i + j] = (P[VM_R_C + i] * W[wo + j]
                                         + P[VM_R_C + 3 + i] * W[wo + 3 + j]
                                         + P[VM_R_C + 6 + i] * W[wo + 6 + j])
        t0, t1, t2, st = _euler_torque(W, wo + 9, w0, w1, w2, P, S)
        if st < S[SV_LAST_SIN]:
            S[SV_LAST_SIN] = st
    else:
        qc = VM_QCONJ_C
        aw, ax, ay, az = P[qc], P[qc + 1], P[qc + 2], P[qc + 3]
        e0 = aw * q0 - ax * q1 - ay * q2 - az * q3
        e1 = aw * q1 + ax * q0 + ay * q3 - az * q2
        e2 = aw * q2 - ax * q3 + ay * q0 + az * q1
        e3 = aw * q3 + ax * q2 - ay * q1 + az * q0
        nr = 1.0 / math.sqrt(e0 * e0 + e1 * e1 + e2 * e2 + e3 * e3)
        e0 *= nr
        e1 *= nr
        e2 *= nr
        e3 *= nr
        # R_GC = R^T R_C
        for i in range(3):
            for j in range(3):
                W[wo + 9 + 3 * i + j] = (W[wo + i] * P[VM_R_C + j]
                                         + W[wo + 3 + i] * P[VM_R_C + 3 + j]
                                         + W[wo + 6 + i] * P[VM_R_C + 6 + j])
        kq0, kq1, kq2 = _mv(P, VM_K_T, e1, e2, e3)
        cx0, cx1, cx2 = _cross(e1, e2, e3, kq0, kq1, kq2)
        tq0 = -2.0 * (e0 * kq0 - cx0)
        tq1 = -2.0 * (e0 * kq1 - cx1)
        tq2 = -2.0 * (e0 * kq2 - cx2)
        h0, h1, h2 = _mtv(W, wo + 9, w0, w1, w2)
        j0, j1, j2 = _mv(P, VM_D_T, h0, h1, h2)
        l0, l1, l2 = _mv(W, wo + 9, j0, j1, j2)
        t0, t1, t2 = tq0 - l0, tq1 - l1, tq2 - l2
    i0, i1, i2 = _mv(P, VM_I, w0, w1, w2)
    y0, y1, y2 = _cross(w0, w1, w2, i0, i1, i2)
    n0, n1, n2 = _mv(P, VM_I_INV, (F[fo + 3] - y0) + t0, (F[fo + 4] - y1) + t1,
                          (F[fo + 5] - y2) + t2)
    out[oo + 10], out[oo + 11], out[oo + 12] = n0, n1, n2
    # eq. (8) kinematics: ^O p_dot_G = ^O R_G ^G p_dot_G ; q_dot = q (x) (0, w) / 2
    out[oo], out[oo + 1], out[oo + 2] = r0, r1, r2
    out[oo + 3] = -0.5 * (q1 * w0 + q2 * w1 + q3 * w2)
    out[oo + 4] = 0.5 * (q0 * w0 + q2 * w2 - q3 * w1)
    out[oo + 5] = 0.5 * (q0 * w1 + q3 * w0 - q1 * w2)
    out[oo + 6] = 0.5 * (q0 * w2 + q1 * w1 - q2 * w0)


@njit(cache=True, inline="always")
def vim_step(P, S, F, scratch):
    """VirtualModel.step: RK4 with the wrench at G in G held, ``substeps`` steps per dt;
    then R_OG and the accelerations at the new state (what point_state reads)."""
    _vim_step(P, S, F, 0, scratch, 0)


@njit(cache=True, inline="always")
def _vim_step(P, S, F, fo, W, wo):
    """vim_step with the wrench at F[fo:fo+6] and scratch at W[wo:wo+18]."""
    h = P[VM_H]
    y = SV_Y
    k = SV_K
    yt = SV_YT
    S[SV_LAST_SIN] = 1.0
    for _ in range(int(P[VM_SUBSTEPS])):
        _deriv(P, S, F, fo, S, y, S, k, W, wo)
        for i in range(13):
            S[yt + i] = S[k + i] * (0.5 * h) + S[y + i]
        _deriv(P, S, F, fo, S, yt, S, k + 13, W, wo)
        for i in range(13):
            S[yt + i] = S[k + 13 + i] * (0.5 * h) + S[y + i]
        _deriv(P, S, F, fo, S, yt, S, k + 26, W, wo)
        for i in range(13):
            S[yt + i] = S[k + 26 + i] * h + S[y + i]
        _deriv(P, S, F, fo, S, yt, S, k + 39, W, wo)
        for i in range(13):  # y += h/6 (k1 + 2 k2 + 2 k3 + k4)
            S[y + i] += (((S[k + i] + (S[k + 13 + i] + S[k + 26 + i]) * 2.0) + S[k + 39 + i])
                         * (h / 6.0))
        qq = 0.0
        for i in range(4):
            qq += S[y + 3 + i] * S[y + 3 + i]
        nr = 1.0 / math.sqrt(qq)
        for i in range(4):
            S[y + 3 + i] *= nr
        if S[y + 3] < 0.0:
            for i in range(4):
                S[y + 3 + i] *= -1.0
        S[SV_TIME] += h
    _R_from_q(S[y + 3], S[y + 4], S[y + 5], S[y + 6], S, SV_R)
    singular = P[VM_EULER] != 0.0 and S[SV_LAST_SIN] < P[VM_SIN_MIN]
    S[SV_SINGULAR] = 1.0 if singular else 0.0
    if singular:
        S[SV_SING_COUNT] += 1.0
    # accelerations at the end of the step (VirtualModel._accel, which the cycle's
    # point_state call evaluates right after the step, also updating sin_dtheta_min)
    _deriv(P, S, F, fo, S, y, S, yt, W, wo)
    for i in range(3):
        S[SV_ACC + i] = S[yt + 7 + i]
        S[SV_ACC + 3 + i] = S[yt + 10 + i]


@njit(cache=True)
def vim_energy(P, S):
    """VirtualModel.energy (fixed C): kinetic + springs about C + virtual gravity [J]."""
    return _vim_energy(P, S, False)


@njit(cache=True)
def vim_energy_after_step(P, S):
    """vim_energy right after vim_step (or cycle_step): the Euler-angle errors of the new
    state are those vim_step's last vim_deriv call (at that state, from the same R_OG bits)
    left in S[SV_EANG:], so the four atan2/hypot of eq. (3) are not evaluated again."""
    return _vim_energy(P, S, True)


@njit(cache=True, inline="always")
def _vim_energy(P, S, after_step):
    y = SV_Y
    v0, v1, v2 = S[y + 7], S[y + 8], S[y + 9]
    w0, w1, w2 = S[y + 10], S[y + 11], S[y + 12]
    i0, i1, i2 = _mv(P, VM_I, w0, w1, w2)
    ke = 0.5 * P[VM_M] * (v0 * v0 + v1 * v1 + v2 * v2) + 0.5 * (w0 * i0 + w1 * i1 + w2 * i2)
    pc = VM_P_C
    c0, c1, c2 = S[y] - P[pc], S[y + 1] - P[pc + 1], S[y + 2] - P[pc + 2]
    if P[VM_AXES_C] != 0.0:
        d0, d1, d2 = _mtv(P, VM_R_C, c0, c1, c2)
    else:
        d0, d1, d2 = _mtv(S, SV_R, c0, c1, c2)
    k0, k1, k2 = _mv(P, VM_K_P, d0, d1, d2)
    g = VM_MG_O
    U = 0.5 * (d0 * k0 + d1 * k1 + d2 * k2) - (P[g] * S[y] + P[g + 1] * S[y + 1]
                                                 + P[g + 2] * S[y + 2])
    if P[VM_EULER] != 0.0 and after_step:
        e0, e1, e2 = S[SV_EANG], S[SV_EANG + 1], S[SV_EANG + 2]
        k0, k1, k2 = _mv(P, VM_K_T, e0, e1, e2)
        U += 0.5 * (e0 * k0 + e1 * k1 + e2 * k2)
    elif P[VM_EULER] != 0.0:
        RCG = S[SC_SCRATCH:SC_SCRATCH + 9]
        for i in range(3):
            for j in range(3):
                RCG[3 * i + j] = (P[VM_R_C + i] * S[SV_R + j] + P[VM_R_C + 3 + i] * S[SV_R + 3 + j]
                                  + P[VM_R_C + 6 + i] * S[SV_R + 6 + j])
        a02, a12, a22 = RCG[8], RCG[5], -RCG[2]
        st = math.hypot(a02, a12)
        dtheta = math.atan2(st, a22)
        if st >= 1e-12:
            dphi = math.atan2(a12, a02)
            dpsi = math.atan2(RCG[1] * -1.0, RCG[0])
        else:
            dphi = 0.0
            dpsi = math.atan2(RCG[3], RCG[6] if a22 > 0.0 else -RCG[6])
        e0, e1, e2 = dphi, dtheta - HALF_PI, dpsi
        k0, k1, k2 = _mv(P, VM_K_T, e0, e1, e2)
        U += 0.5 * (e0 * k0 + e1 * k1 + e2 * k2)
    else:
        qc = VM_QCONJ_C
        aw, ax, ay, az = P[qc], P[qc + 1], P[qc + 2], P[qc + 3]
        q0, q1, q2, q3 = S[y + 3], S[y + 4], S[y + 5], S[y + 6]
        e1 = aw * q1 + ax * q0 + ay * q3 - az * q2
        e2 = aw * q2 - ax * q3 + ay * q0 + az * q1
        e3 = aw * q3 + ax * q2 - ay * q1 + az * q0
        k0, k1, k2 = _mv(P, VM_K_T, e1, e2, e3)
        U += 2.0 * (e1 * k0 + e2 * k1 + e3 * k2)
    return ke + U


# ---------------------------------------------------------------- controller
@njit(cache=True, inline="always")
def _finite3(x):
    return math.isfinite(x[0]) and math.isfinite(x[1]) and math.isfinite(x[2])


@njit(cache=True, inline="always")
def _finite3o(x, o):
    return math.isfinite(x[o]) and math.isfinite(x[o + 1]) and math.isfinite(x[o + 2])


@njit(cache=True)
def _solve_rates(P, q_0, q_1, q_2, x0, x1, x2, lam):
    """ScaraModel.solve_rates: qd with J_E(q) qd = xd, exact or damped least squares."""
    t1 = q_0
    t2 = t1 + q_1
    t3 = t2 + q_2
    return _solve_rates_sc(P, math.sin(t1), math.sin(t2), math.sin(t3), math.cos(t1),
                           math.cos(t2), math.cos(t3), x0, x1, x2, lam)


@njit(cache=True, inline="always")
def _solve_rates_sc(P, sn1, sn2, sn3, cs1, cs2, cs3, x0, x1, x2, lam):
    """_solve_rates with sin/cos of the absolute angles t1, t2, t3 given (computed once per
    cycle for both calls and J_dot qd)."""
    l1, l2, l3 = P[CT_L], P[CT_L + 1], P[CT_L + 2]
    w3 = x2
    ux = x0 + l3 * sn3 * w3
    uy = x1 - l3 * cs3 * w3
    ax, ay = -l1 * sn1, l1 * cs1
    bx, by = -l2 * sn2, l2 * cs2
    if lam <= 0.0:
        det = ax * by - bx * ay  # = l1 l2 sin q2
        w1 = (by * ux - bx * uy) / det
        w2 = (-ay * ux + ax * uy) / det
    else:
        lam2 = lam * lam
        s00 = ax * ax + bx * bx + lam2
        s01 = ax * ay + bx * by
        s11 = ay * ay + by * by + lam2
        det = s00 * s11 - s01 * s01
        y0 = (s11 * ux - s01 * uy) / det
        y1 = (-s01 * ux + s00 * uy) / det
        w1 = ax * y0 + ay * y1
        w2 = bx * y0 + by * y1
    return w1, w2 - w1, w3 - w2


@njit(cache=True)
def _fallback(P, S, qd):
    """ModelFollowingController._fallback (non-finite input)."""
    S[ST_DOB_PRIMED] = 0.0
    if P[CT_HOLD] != 0.0:
        return
    tau = ST_TAU
    if _finite3(qd):
        for i in range(3):
            lim = P[CT_TAU_MAX + i]
            t = -P[CT_NAN_D + i] * qd[i]
            S[tau + i] = min(lim, max(-lim, t))
    else:
        for i in range(3):
            S[tau + i] = 0.0
    for i in range(3):
        S[ST_TAU_CMD + i] = S[tau + i]


@njit(cache=True)
def controller_step(P, S, q, qd, x_ref, xd_ref, xdd_ref, F_hat):
    """ModelFollowingController.step (IK, DLS, computed torque, handling-force compensation,
    momentum DOB, saturation, non-finite guard). Writes the torque to S[ST_TAU:ST_TAU+3]."""
    u1 = q[0]
    u2 = u1 + q[1]
    u3 = u2 + q[2]
    _controller(P, S, q, qd, x_ref, 0, xd_ref, 0, xdd_ref, 0, F_hat, 0, math.sin(u1),
                math.sin(u2), math.sin(u3), math.cos(u1), math.cos(u2), math.cos(u3))


@njit(cache=True, inline="always")
def _controller(P, S, q, qd, X, xo, XD, xdo, XDD, xddo, FH, fo, su1, su2, su3, cu1, cu2,
                cu3):
    """controller_step with x_ref, xd_ref, xdd_ref, F_hat at X[xo:], XD[xdo:], XDD[xddo:],
    FH[fo:] (no array views) and sin/cos of the measured absolute angles q1, q1 + q2,
    q1 + q2 + q3 given (cycle_step has them from the kinematics of E)."""
    S[ST_STEPS] += 1.0
    if not (_finite3(q) and _finite3(qd) and _finite3o(X, xo) and _finite3o(XD, xdo)
            and _finite3o(XDD, xddo)):
        S[ST_NONFINITE_COUNT] += 1.0
        _fallback(P, S, qd)
        return
    l1, l2, l3 = P[CT_L], P[CT_L + 1], P[CT_L + 2]
    # 2. inverse kinematics (ScaraModel.ik_into), continuous in time
    have = S[ST_HAVE_REF] != 0.0
    qr = ST_Q_REF
    n0 = S[qr] if have else q[0]
    n2 = S[qr + 2] if have else q[2]
    x, y, phi = X[xo], X[xo + 1], X[xo + 2]
    wx = x - l3 * math.cos(phi)
    wy = y - l3 * math.sin(phi)
    D = (wx * wx + wy * wy - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)
    ok = -1.0 <= D <= 1.0
    if not ok:
        D = 1.0 if D > 1.0 else -1.0
    q2 = math.acos(D)
    if P[CT_ELBOW] < 0.0:
        q2 = -q2
    sq2 = math.sin(q2)
    q1 = math.atan2(wy, wx) - math.atan2(l2 * sq2, l1 + l2 * math.cos(q2))
    q1 = n0 + _wrap(q1 - n0)
    q3 = phi - q1 - q2
    q3 = n2 + _wrap(q3 - n2)
    S[qr], S[qr + 1], S[qr + 2] = q1, q2, q3
    S[ST_HAVE_REF] = 1.0
    S[ST_UNREACHABLE] = 0.0 if ok else 1.0
    if not ok:
        S[ST_UNREACH_COUNT] += 1.0
    s2 = abs(sq2)
    S[ST_MANIP] = s2
    lam = 0.0
    th = P[CT_STHR]
    singular = s2 < th
    S[ST_SINGULAR] = 1.0 if singular else 0.0
    if singular:
        r = s2 / th
        lam = P[CT_DLS] * math.sqrt(1.0 - r * r)
        S[ST_SING_COUNT] += 1.0
    # sin/cos of the reference's absolute angles: shared by both rate solves and J_dot qd
    t1 = q1
    t2 = t1 + q2
    t3 = t2 + q3
    st1, st2, st3 = math.sin(t1), math.sin(t2), math.sin(t3)
    ct1, ct2, ct3 = math.cos(t1), math.cos(t2), math.cos(t3)
    qd0, qd1, qd2 = _solve_rates_sc(P, st1, st2, st3, ct1, ct2, ct3, XD[xdo], XD[xdo + 1],
                                    XD[xdo + 2], lam)
    S[ST_QD_REF], S[ST_QD_REF + 1], S[ST_QD_REF + 2] = qd0, qd1, qd2
    # J_dot qd at q_ref (ScaraModel.jdot_qd)
    w1 = qd0
    w2 = w1 + qd1
    w3 = w2 + qd2
    a1, a2, a3 = l1 * w1 * w1, l2 * w2 * w2, l3 * w3 * w3
    j0 = -(a1 * ct1 + a2 * ct2 + a3 * ct3)
    j1 = -(a1 * st1 + a2 * st2 + a3 * st3)
    qa0, qa1, qa2 = _solve_rates_sc(P, st1, st2, st3, ct1, ct2, ct3, XDD[xddo] - j0,
                                    XDD[xddo + 1] - j1, XDD[xddo + 2] - 0.0, lam)
    S[ST_QDD_REF], S[ST_QDD_REF + 1], S[ST_QDD_REF + 2] = qa0, qa1, qa2
    # 3. computed torque with the nominal model: M(q) (ScaraModel.mass_matrix)
    a01, b01 = P[CT_AB], P[CT_AB + 1]
    a02, b02 = P[CT_AB + 2], P[CT_AB + 3]
    a12, b12 = P[CT_AB + 4], P[CT_AB + 5]
    d0, d1, d2 = P[CT_DIAG], P[CT_DIAG + 1], P[CT_DIAG + 2]
    c1, sn1 = math.cos(q[1]), math.sin(q[1])
    q12 = q[1] + q[2]
    c2, sn2 = math.cos(q[2]), math.sin(q[2])
    c12, s12 = math.cos(q12), math.sin(q12)
    m01 = a01 * c1 - b01 * sn1
    m02 = a02 * c12 - b02 * s12
    m12 = a12 * c2 - b12 * sn2
    M22 = d2 + P[CT_ARM + 2]
    M12 = m12 + d2
    M11 = d1 + 2.0 * m12 + d2 + P[CT_ARM + 1]
    M02 = m02 + m12 + d2
    M01 = m01 + m02 + d1 + 2.0 * m12 + d2
    M00 = d0 + d1 + d2 + 2.0 * (m01 + m02 + m12) + P[CT_ARM]
    # coriolis and M_dot qd (ScaraModel._theta_terms, angles -q2, -(q2 + q3), -q3):
    # cos is even and sin odd, exactly so in IEEE arithmetic with glibc's libm
    cA, sA = c1, -sn1
    cB, sB = c12, -s12
    cC, sC = c2, -sn2
    fp01 = -a01 * sA + b01 * cA
    fp02 = -a02 * sB + b02 * cB
    fp12 = -a12 * sC + b12 * cC
    v0 = qd[0]
    v1 = v0 + qd[1]
    v2 = v1 + qd[2]
    ct0 = -(fp01 * v1 * v1 + fp02 * v2 * v2)
    ct1 = -(-fp01 * v0 * v0 + fp12 * v2 * v2)
    ct2 = -(-fp02 * v0 * v0 - fp12 * v1 * v1)
    cc2 = ct2
    cc1 = ct1 + ct2
    cc0 = ct0 + ct1 + ct2
    kp, kd = P[CT_KP], P[CT_KD]
    e0 = qa0 + kd * (qd0 - qd[0]) + kp * (q1 - q[0])
    e1 = qa1 + kd * (qd1 - qd[1]) + kp * (q2 - q[1])
    e2 = qa2 + kd * (qd2 - qd[2]) + kp * (q3 - q[2])
    tc0 = M00 * e0 + M01 * e1 + M02 * e2 + cc0
    tc1 = M01 * e0 + M11 * e1 + M12 * e2 + cc1
    tc2 = M02 * e0 + M12 * e1 + M22 * e2 + cc2
    f0 = f1 = f2 = 0.0
    if P[CT_FFW] != 0.0:
        vs = P[CT_FSMOOTH]
        f0 = P[CT_VISC] * qd0 + P[CT_COUL] * math.tanh(qd0 / vs)
        f1 = P[CT_VISC + 1] * qd1 + P[CT_COUL + 1] * math.tanh(qd1 / vs)
        f2 = P[CT_VISC + 2] * qd2 + P[CT_COUL + 2] * math.tanh(qd2 / vs)
        tc0 += f0
        tc1 += f1
        tc2 += f2
    # 4. handling-force compensation: J_E(q)^T (f_x, f_y, n_z)
    hfc = P[CT_HFC] != 0.0
    th = ST_TAU_H
    if _finite3o(FH, fo) and math.isfinite(FH[fo + 3]) and math.isfinite(FH[fo + 4]) \
            and math.isfinite(FH[fo + 5]):
        z1, z2, z3 = l1 * su1, l2 * su2, l3 * su3
        y1, y2, y3 = l1 * cu1, l2 * cu2, l3 * cu3
        fx, fy, nz = FH[fo], FH[fo + 1], FH[fo + 5]
        S[th] = -(z1 + z2 + z3) * fx + (y1 + y2 + y3) * fy + nz
        S[th + 1] = -(z2 + z3) * fx + (y2 + y3) * fy + nz
        S[th + 2] = -z3 * fx + y3 * fy + nz
    else:
        if hfc:
            S[ST_NONFINITE_COUNT] += 1.0
        S[th] = S[th + 1] = S[th + 2] = 0.0
    if hfc:
        tc0 -= S[th]
        tc1 -= S[th + 1]
        tc2 -= S[th + 2]
    # 5. disturbance observer (momentum form): M qdd + c = tau + d
    mo0 = M00 * qd[0] + M01 * qd[1] + M02 * qd[2]
    mo1 = M01 * qd[0] + M11 * qd[1] + M12 * qd[2]
    mo2 = M02 * qd[0] + M12 * qd[1] + M22 * qd[2]
    dh = ST_D_HAT
    if S[ST_DOB_PRIMED] != 0.0:
        a = P[CT_DOB_A]
        b = 1.0 - a
        inv_dt = 1.0 / P[CT_DT]
        S[dh] = a * S[dh] + b * ((mo0 - S[ST_P_PREV]) * inv_dt - S[ST_U_PREV])
        S[dh + 1] = a * S[dh + 1] + b * ((mo1 - S[ST_P_PREV + 1]) * inv_dt - S[ST_U_PREV + 1])
        S[dh + 2] = a * S[dh + 2] + b * ((mo2 - S[ST_P_PREV + 2]) * inv_dt - S[ST_U_PREV + 2])
    if P[CT_DC] != 0.0:
        tc0 -= S[dh]
        tc1 -= S[dh + 1]
        tc2 -= S[dh + 2]
    S[ST_TAU_CMD], S[ST_TAU_CMD + 1], S[ST_TAU_CMD + 2] = tc0, tc1, tc2
    # 6. saturation
    sat = False
    for i in range(3):
        lim = P[CT_TAU_MAX + i]
        t = S[ST_TAU_CMD + i]
        if t > lim:
            t, sat = lim, True
        elif t < -lim:
            t, sat = -lim, True
        S[ST_TAU + i] = t
    S[ST_SATURATED] = 1.0 if sat else 0.0
    if sat:
        S[ST_SAT_COUNT] += 1.0
    # observer memory (M_dot qd, ScaraModel.mdot_qd)
    g01 = fp01 * (v0 - v1)
    g02 = fp02 * (v0 - v2)
    g12 = fp12 * (v1 - v2)
    pp0 = g01 * v1 + g02 * v2
    pp1 = g01 * v0 + g12 * v2
    pp2 = g02 * v0 + g12 * v1
    md2 = pp2
    md1 = pp1 + pp2
    md0 = pp0 + pp1 + pp2
    S[ST_P_PREV], S[ST_P_PREV + 1], S[ST_P_PREV + 2] = mo0, mo1, mo2
    uu0 = S[ST_TAU] - f0 + md0 - cc0
    uu1 = S[ST_TAU + 1] - f1 + md1 - cc1
    uu2 = S[ST_TAU + 2] - f2 + md2 - cc2
    if hfc:
        uu0 += S[th]
        uu1 += S[th + 1]
        uu2 += S[th + 2]
    S[ST_U_PREV], S[ST_U_PREV + 1], S[ST_U_PREV + 2] = uu0, uu1, uu2
    S[ST_DOB_PRIMED] = 1.0


# ---------------------------------------------------------------- the fused cycle
@njit(cache=True)
def cycle_step(P, S, q, qd, F_m_E):
    """odv.cycle.ControlCycle.step: kinematics -> observer (eqs. 19, 27, 26) -> VIM (eqs. 2-10)
    -> reference of E -> controller. The torque is left in S[SC_TAU:SC_TAU+3]."""
    W = SC_SCRATCH  # scratch in S: R_OE at W, FG at W + 15, VIM at W + 21, R_OB at W + 45
    l1, l2, l3 = P[CT_L], P[CT_L + 1], P[CT_L + 2]
    # E's pose and twist from the joint measurements (ScaraModel.fk_E, jacobian_E)
    t1 = q[0]
    t2 = t1 + q[1]
    t3 = t2 + q[2]
    sn1, sn2, sn3 = math.sin(t1), math.sin(t2), math.sin(t3)
    cs1, cs2, cs3 = math.cos(t1), math.cos(t2), math.cos(t3)
    s1, s2, s3 = l1 * sn1, l2 * sn2, l3 * sn3
    c1, c2, c3 = l1 * cs1, l2 * cs2, l3 * cs3
    # phi_E = t3 (x_E, y_E are not needed: the observer uses the pose's rotation only)
    v0 = -(s1 + s2 + s3) * qd[0] + -(s2 + s3) * qd[1] + -s3 * qd[2]
    v1 = (c1 + c2 + c3) * qd[0] + (c2 + c3) * qd[1] + c3 * qd[2]
    wz = 1.0 * qd[0] + 1.0 * qd[1] + 1.0 * qd[2]
    # R_OE = rot_z(phi_E); twist of E in O
    cz, sz = cs3, sn3  # cos, sin of phi_E
    S[W], S[W + 1], S[W + 2] = cz, -sz, 0.0
    S[W + 3], S[W + 4], S[W + 5] = sz, cz, 0.0
    S[W + 6], S[W + 7], S[W + 8] = 0.0, 0.0, 1.0
    # observer (eq. 19), planar components (eq. 27)
    _observer(P, S, F_m_E, S, W, v0, v1, 0.0, 0.0, 0.0, wz)
    Fb = SC_F_BA_B_HAT
    for i in range(6):
        S[Fb + i] = S[SO_FHAT + i] * P[CY_MASK + i]
    # moved to G (eq. 26): shift_wrench(F, R_GB, p_GB_G)
    f0, f1, f2 = _mv(P, CY_R_GB, S[Fb], S[Fb + 1], S[Fb + 2])
    n0, n1, n2 = _mv(P, CY_R_GB, S[Fb + 3], S[Fb + 4], S[Fb + 5])
    p = CY_P_GB_G
    x0, x1, x2 = _cross(P[p], P[p + 1], P[p + 2], f0, f1, f2)
    g = W + 15
    S[g], S[g + 1], S[g + 2], S[g + 3], S[g + 4], S[g + 5] = f0, f1, f2, n0 + x0, n1 + x1, n2 + x2
    _vim_step(P, S, S, g, S, W + 21)
    # E's reference: the point E fixed in the virtual object (VirtualModel.point_state)
    y = SV_Y
    R = SV_R
    r0, r1, r2 = P[CY_P_GE_G], P[CY_P_GE_G + 1], P[CY_P_GE_G + 2]
    vv0, vv1, vv2 = S[y + 7], S[y + 8], S[y + 9]
    w0, w1, w2 = S[y + 10], S[y + 11], S[y + 12]
    dw0, dw1, dw2 = S[SV_ACC + 3], S[SV_ACC + 4], S[SV_ACC + 5]
    cw0, cw1, cw2 = _cross(w0, w1, w2, vv0, vv1, vv2)
    aG0, aG1, aG2 = S[SV_ACC] + cw0, S[SV_ACC + 1] + cw1, S[SV_ACC + 2] + cw2
    wr0, wr1, wr2 = _cross(w0, w1, w2, r0, r1, r2)
    Rr0, Rr1, Rr2 = _mv(S, R, r0, r1, r2)
    pX0, pX1 = S[y] + Rr0, S[y + 1] + Rr1
    vX0, vX1, _ = _mv(S, R, vv0 + wr0, vv1 + wr1, vv2 + wr2)
    _, _, wX2 = _mv(S, R, w0, w1, w2)
    e0, e1, e2 = _cross(dw0, dw1, dw2, r0, r1, r2)
    g0, g1, g2 = _cross(w0, w1, w2, wr0, wr1, wr2)
    aX0, aX1, _ = _mv(S, R, (aG0 + e0) + g0, (aG1 + e1) + g1, (aG2 + e2) + g2)
    _, _, dwX2 = _mv(S, R, dw0, dw1, dw2)
    # heading of X = R_OG R_GE: entries (1,0) and (0,0)
    ge = CY_R_GE
    RX10 = S[R + 3] * P[ge] + S[R + 4] * P[ge + 3] + S[R + 5] * P[ge + 6]
    RX00 = S[R] * P[ge] + S[R + 1] * P[ge + 3] + S[R + 2] * P[ge + 6]
    phi_ref = _unwrap(math.atan2(RX10, RX00), S[SC_PHI_PREV])
    S[SC_PHI_PREV] = phi_ref
    x, xd, xdd = SC_X_REF, SC_XD_REF, SC_XDD_REF
    S[x], S[x + 1], S[x + 2] = pX0, pX1, phi_ref
    S[xd], S[xd + 1], S[xd + 2] = vX0, vX1, wX2
    S[xdd], S[xdd + 1], S[xdd + 2] = aX0, aX1, dwX2
    # handling-force compensation input: the masked estimate at E, in O
    rb = W + 45
    _mm(S, W, P, CY_R_EB, S, rb)
    pe0, pe1, pe2 = _mv(S, W, P[CY_P_EB_E], P[CY_P_EB_E + 1], P[CY_P_EB_E + 2])
    fo0, fo1, fo2 = _mv(S, rb, S[Fb], S[Fb + 1], S[Fb + 2])
    no0, no1, no2 = _mv(S, rb, S[Fb + 3], S[Fb + 4], S[Fb + 5])
    k0, k1, k2 = _cross(pe0, pe1, pe2, fo0, fo1, fo2)
    Fa = SC_F_A_E_O_HAT
    S[Fa], S[Fa + 1], S[Fa + 2] = fo0, fo1, fo2
    S[Fa + 3], S[Fa + 4], S[Fa + 5] = no0 + k0, no1 + k1, no2 + k2
    _controller(P, S, q, qd, S, x, S, xd, S, xdd, S, Fa, sn1, sn2, sn3, cs1, cs2, cs3)
    for i in range(3):
        S[SC_TAU + i] = S[ST_TAU + i]
