"""numba kernels of the virtual internal model (VIM), eqs. (2)-(10): the code that runs.

:class:`odv.virtual.model.VirtualModel` is a thin wrapper over these functions: it validates
its inputs and fills two float64 arrays, and every number it reports was computed here.

* ``P`` (:data:`P_SIZE` floats): the constants of one ``VirtualObjectParams`` and sample time
  (mass, inertia and its inverse, K/D matrices row-major, m_d g_v, flags as 0.0/1.0, the RK4
  step h = dt / substeps and the number of substeps).
* ``S`` (:data:`S_SIZE` floats): the state (p_OG, q_OG wxyz, v_OG_G, w_OG_G at :data:`S_Y`),
  R_OG (row-major, :data:`S_R`), the accelerations at the state (:data:`S_ACC`), the
  singularity flag and counter, the time, the wrench held over the last step, the compliance
  centre (its pose when set, its constant twist in O, the time since then, and its pose now),
  the wrench-free terms of the rates at the state, and the scratch of the integrator. Nothing
  is allocated in a kernel.

Entry points (the fused control cycle calls them from its own compiled code):

* :func:`vim_step` ``(P, S, F, fo)``: one period with the wrench ``F[fo:fo+6]`` = [f; n] at G
  in G held (zero-order hold); classical RK4, ``substeps`` steps per period; the quaternion
  is renormalised (and its sign kept w >= 0) after each step. Afterwards S holds the new
  state, R_OG, C's pose and the accelerations at the new state.
* :func:`vim_update` ``(P, S)``: after the state or the compliance centre was written into S
  directly: C's pose at S[S_C_T], R_OG and the accelerations (with the held wrench).
* :func:`vim_energy`, :func:`vim_kinetic_energy`, :func:`vim_potential_energy` ``(P, S)``.

The compliance centre moves with the constant twist (S_C_V: velocity of C's origin, S_C_W:
^O w_C, both in O) from its pose (S_C_P0, S_C_Q0) at S_C_T = 0: at time t,
p_OC = p_OC0 + v_C t and q_OC = exp(w_C t) (x) q_OC0, evaluated at each RK4 stage time.

Compiled with ``cache=True`` (the machine code is stored in ``__pycache__`` next to this file;
numba invalidates it by this file's modification time, which is why the layout constants live
here: they are frozen into the machine code). No ``fastmath`` (the NaN checks must hold);
``error_model="numpy"``: no check for a division by zero (every divisor is a validated
parameter or guarded), whose branches cost the hot path. ``NUMBA_DISABLE_JIT=1`` runs
the same functions as plain Python (for a debugger).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from odv.arrays import Layout
from odv.spatial.kernel import cross as _cross
from odv.spatial.kernel import mtm as _mtm
from odv.spatial.kernel import mtv as _mtv
from odv.spatial.kernel import mv as _mv

__all__ = [
    "P_SIZE",
    "S_ACC",
    "S_R",
    "S_SINGULAR",
    "S_SING_COUNT",
    "S_SIZE",
    "S_TIME",
    "S_Y",
    "vim_energy",
    "vim_kinetic_energy",
    "vim_potential_energy",
    "vim_step",
    "vim_update",
]


# ---------------------------------------------------------------- layout of P and S
_p = Layout()
P_M = _p.add(1)  #: m_d [kg]
P_I = _p.add(9)  #: ^G I_G, row-major
P_I_INV = _p.add(9)  #: its inverse
P_K_P = _p.add(9)
P_D_P = _p.add(9)
P_K_T = _p.add(9)  #: K_Theta
P_D_T = _p.add(9)  #: D_Theta
P_MG_O = _p.add(3)  #: m_d g_v in O [N]
P_AXES_C = _p.add(1)  #: 1.0: eq. (7), K_P/D_P along C's axes; 0.0: eq. (2), along G's
P_EULER = _p.add(1)  #: 1.0: Euler-ZYZ law (eqs. 3-6); 0.0: quaternion law
P_SIN_MIN = _p.add(1)  #: euler_sin_min
P_H = _p.add(1)  #: RK4 step h = dt / substeps [s]
P_SUBSTEPS = _p.add(1)  #: RK4 steps per period (an integer as a float)
P_SIZE = _p.size

_s = Layout()
S_Y = _s.add(13)  #: p_OG (3), q_OG wxyz (4), v_OG_G (3), w_OG_G (3)
S_R = _s.add(9)  #: R_OG, row-major, of the quaternion at S_Y + 3
S_ACC = _s.add(6)  #: dv_OG_G, dw_OG_G at the state (and the held wrench, C now)
S_SINGULAR = _s.add(1)  #: 1.0 when the last step came within euler_sin_min of eq. (6)'s pole
S_SING_COUNT = _s.add(1)  #: number of such steps since the reset
S_TIME = _s.add(1)  #: time since the reset [s]
S_SIN_LAST = _s.add(1)  #: smallest |sin dtheta| of the last step's RK4 stages (1: none)
S_F = _s.add(6)  #: the wrench [f; n] at G in G held over the last step
# compliance centre C
S_C_P0 = _s.add(3)  #: p_OC when set
S_C_Q0 = _s.add(4)  #: q_OC (wxyz) when set
S_C_V = _s.add(3)  #: velocity of C's origin in O [m/s] (constant)
S_C_W = _s.add(3)  #: ^O w_C [rad/s] (constant)
S_C_T = _s.add(1)  #: time since C was set [s]
S_C_MOVING = _s.add(1)  #: 1.0 if v_C or w_C is not zero
S_C_ROTATING = _s.add(1)  #: 1.0 if w_C is not zero
S_C_P = _s.add(3)  #: p_OC now (at a stage time inside vim_step)
S_C_Q = _s.add(4)  #: q_OC now
S_C_R = _s.add(9)  #: R_OC now, row-major
S_C_QCONJ = _s.add(4)  #: conjugate of q_OC now
#: the wrench-free terms of the last evaluation of the rates (_deriv): F_I (3), m_d ^G g_v
#: (3), w x v (3), w x I w (3), the orientation torque (3), sin dtheta (1)
S_T = _s.add(16)
S_K1_READY = _s.add(1)  #: 1.0: S_K's first stage is the rates at the state (_accelerations)
# scratch
S_K = _s.add(4 * 13)  #: RK4 stages
S_YT = _s.add(13)  #: stage state
S_W = _s.add(18)  #: R_OG at a stage (9), then R_CG or R_GC (9)
S_SIZE = _s.size

HALF_PI = 0.5 * math.pi


# ---------------------------------------------------------------- quaternions
@njit(cache=True, error_model="numpy", inline="always")
def _R_from_q(q0, q1, q2, q3, R, o):
    """Rotation matrix (row-major, at R[o:o+9]) of a not necessarily unit quaternion wxyz."""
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


@njit(cache=True, error_model="numpy", inline="always")
def _quat_mul(aw, ax, ay, az, bw, bx, by, bz):
    """Hamilton product a (x) b of quaternions wxyz."""
    return (aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw)


# ---------------------------------------------------------------- the compliance centre
@njit(cache=True, error_model="numpy", inline="always")
def _centre_at(S, tau):
    """C's pose tau after S[S_C_T] into S_C_P, S_C_Q, S_C_R, S_C_QCONJ."""
    t = S[S_C_T] + tau
    p0, v = S_C_P0, S_C_V
    if S[S_C_MOVING] != 0.0:
        for i in range(3):
            S[S_C_P + i] = S[p0 + i] + S[v + i] * t
    else:
        for i in range(3):
            S[S_C_P + i] = S[p0 + i]
    q = S_C_Q0
    if S[S_C_ROTATING] != 0.0:
        # unit quaternion of the rotation vector w_C t (in O), applied on the left
        w0, w1, w2 = S[S_C_W], S[S_C_W + 1], S[S_C_W + 2]
        th = math.sqrt(w0 * w0 + w1 * w1 + w2 * w2) * t
        h = 0.5 * th
        s = 0.5 * t * (math.sin(h) / h if th > 1e-8 else 1.0 - th * th / 24.0)
        c0, c1, c2, c3 = _quat_mul(math.cos(h), w0 * s, w1 * s, w2 * s,
                                   S[q], S[q + 1], S[q + 2], S[q + 3])
    else:
        c0, c1, c2, c3 = S[q], S[q + 1], S[q + 2], S[q + 3]
    S[S_C_Q], S[S_C_Q + 1], S[S_C_Q + 2], S[S_C_Q + 3] = c0, c1, c2, c3
    S[S_C_QCONJ], S[S_C_QCONJ + 1], S[S_C_QCONJ + 2], S[S_C_QCONJ + 3] = c0, -c1, -c2, -c3
    _R_from_q(c0, c1, c2, c3, S, S_C_R)


# ---------------------------------------------------------------- orientation laws
@njit(cache=True, error_model="numpy", inline="always")
def _euler_error(W, ro):
    """Eq. (3) from ^C R_G at W[ro:ro+9]: phi_GC = (dphi, dtheta - pi/2, dpsi), sin dtheta,
    and cos dphi, sin dphi, cos dtheta.

    (dphi, dtheta, dpsi) are the ZYZ angles of ^S R_G = Ry(pi/2) ^C R_G, dtheta in [0, pi]; on
    the singular set (sin dtheta < 1e-12) dphi = 0 and the whole rotation about Z goes to dpsi.
    The third column of ^S R_G is (cos dphi sin dtheta, sin dphi sin dtheta, cos dtheta), so
    cos/sin of dphi and cos dtheta are read off the matrix.
    """
    a02, a12, a22 = W[ro + 8], W[ro + 5], -W[ro + 2]  # rows (r2, r1, -r0) of R_CG
    st = math.hypot(a02, a12)
    dtheta = math.atan2(st, a22)
    if st >= 1e-12:
        dphi = math.atan2(a12, a02)
        dpsi = math.atan2(-W[ro + 1], W[ro])
        cf, sf = a02 / st, a12 / st
    else:
        dphi = 0.0
        dpsi = math.atan2(W[ro + 3], W[ro + 6] if a22 > 0.0 else -W[ro + 6])
        cf, sf = 1.0, 0.0
    return dphi, dtheta - HALF_PI, dpsi, st, cf, sf, a22


@njit(cache=True, error_model="numpy", inline="always")
def _euler_torque(P, W, ro, w0, w1, w2):
    """Eqs. (3)-(6): the impedance torque on G in G, and sin dtheta.

    ``W[ro:ro+9]`` is ^C R_G, (w0, w1, w2) the relative angular velocity ^G w_G - ^G R_O ^O w_C.
    Returns -^G R_S ^S R_ThetaOmega [K_Theta phi_GC + D_Theta ^S R_OmegaTheta w_S], with
    eq. (6)'s 1/sin dtheta clamped to 1/euler_sin_min.
    """
    e0, e1, e2, st, cf, sf, ct = _euler_error(W, ro)
    # R_SG = R_SC R_CG: rows (r2, r1, -r0) of R_CG
    s00, s01, s02 = W[ro + 6], W[ro + 7], W[ro + 8]
    s10, s11, s12 = W[ro + 3], W[ro + 4], W[ro + 5]
    s20, s21, s22 = -W[ro], -W[ro + 1], -W[ro + 2]
    wS0 = s00 * w0 + s01 * w1 + s02 * w2
    wS1 = s10 * w0 + s11 * w1 + s12 * w2
    wS2 = s20 * w0 + s21 * w1 + s22 * w2
    sc = max(st, P[P_SIN_MIN])  # regularised sin(dtheta) for eq. (6)
    # eq. (6): Euler-angle rates of G seen from S
    r0 = (-cf * ct * wS0 - sf * ct * wS1) / sc + wS2
    r1 = -sf * wS0 + cf * wS1
    r2 = (cf * wS0 + sf * wS1) / sc
    k0, k1, k2 = _mv(P, P_K_T, e0, e1, e2)
    d0, d1, d2 = _mv(P, P_D_T, r0, r1, r2)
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


@njit(cache=True, error_model="numpy", inline="always")
def _quaternion_torque(P, W, ro, e0, e1, e2, e3, w0, w1, w2):
    """Singularity-free law: -grad of 2 q_v^T K_Theta q_v minus damping, on G in G.

    (e0, e1, e2, e3) is the unit q_CG, ``W[ro:ro+9]`` is ^G R_C and (w0, w1, w2) the relative
    angular velocity in G: -2 (w K q_v - q_v x K q_v) - ^G R_C D_Theta ^C R_G w_rel.
    """
    kq0, kq1, kq2 = _mv(P, P_K_T, e1, e2, e3)
    cx0, cx1, cx2 = _cross(e1, e2, e3, kq0, kq1, kq2)
    tq0 = -2.0 * (e0 * kq0 - cx0)
    tq1 = -2.0 * (e0 * kq1 - cx1)
    tq2 = -2.0 * (e0 * kq2 - cx2)
    h0, h1, h2 = _mtv(W, ro, w0, w1, w2)
    j0, j1, j2 = _mv(P, P_D_T, h0, h1, h2)
    l0, l1, l2 = _mv(W, ro, j0, j1, j2)
    return tq0 - l0, tq1 - l1, tq2 - l2


# ---------------------------------------------------------------- dynamics
# not inline="always": vim_step evaluates it five times, and inlining all five at numba's IR
# level takes the first compile from ~12 s to ~47 s for ~0.2 us less per step
@njit(cache=True, error_model="numpy")
def _deriv(P, S, Y, yo, tau, out, oo):
    """Right-hand side at Y[yo:yo+13], stage time tau: eqs. (2)/(7), (4)/(10), (8), (9).

    The wrench is S[S_F:S_F+6]. Writes the terms that do not depend on it to S_T, d/dt of
    (p_OG, q_OG, v_OG_G, w_OG_G) to out[oo:oo+13] (_rates) and lowers S[S_SIN_LAST] to the
    Euler law's sin dtheta when that is smaller.
    """
    if S[S_C_MOVING] != 0.0:
        _centre_at(S, tau)
    p0, p1, p2 = Y[yo], Y[yo + 1], Y[yo + 2]
    q0, q1, q2, q3 = Y[yo + 3], Y[yo + 4], Y[yo + 5], Y[yo + 6]
    v0, v1, v2 = Y[yo + 7], Y[yo + 8], Y[yo + 9]
    w0, w1, w2 = Y[yo + 10], Y[yo + 11], Y[yo + 12]
    W = S_W
    _R_from_q(q0, q1, q2, q3, S, W)  # R_OG at the stage
    # eq. (2) / (7): the paper's p_GC is ^O p_G - ^O p_C
    pc, vc, rc = S_C_P, S_C_V, S_C_R
    d0, d1, d2 = p0 - S[pc], p1 - S[pc + 1], p2 - S[pc + 2]
    r0, r1, r2 = _mv(S, W, v0, v1, v2)  # ^O p_dot_G = R_OG v
    u0, u1, u2 = r0 - S[vc], r1 - S[vc + 1], r2 - S[vc + 2]  # ^O p_dot_G - ^O p_dot_C
    if P[P_AXES_C] != 0.0:  # eq. (7): ^G R_C [K_P ^C R_O p_GC + D_P ^C R_O (p_dot_G - p_dot_C)]
        a0, a1, a2 = _mtv(S, rc, d0, d1, d2)
        b0, b1, b2 = _mtv(S, rc, u0, u1, u2)
        k0, k1, k2 = _mv(P, P_K_P, a0, a1, a2)
        c0, c1, c2 = _mv(P, P_D_P, b0, b1, b2)
        e0, e1, e2 = _mv(S, rc, k0 + c0, k1 + c1, k2 + c2)
        fi0, fi1, fi2 = _mtv(S, W, e0, e1, e2)
    else:  # eq. (2): K_P ^G R_O p_GC + D_P ^G R_O (p_dot_G - p_dot_C)
        a0, a1, a2 = _mtv(S, W, d0, d1, d2)
        b0, b1, b2 = _mtv(S, W, u0, u1, u2)
        k0, k1, k2 = _mv(P, P_K_P, a0, a1, a2)
        c0, c1, c2 = _mv(P, P_D_P, b0, b1, b2)
        fi0, fi1, fi2 = k0 + c0, k1 + c1, k2 + c2
    g = P_MG_O
    T = S_T
    S[T], S[T + 1], S[T + 2] = fi0, fi1, fi2
    S[T + 3], S[T + 4], S[T + 5] = _mtv(S, W, P[g], P[g + 1], P[g + 2])  # m_d ^G R_O g_v
    S[T + 6], S[T + 7], S[T + 8] = _cross(w0, w1, w2, v0, v1, v2)
    # eq. (4) / (10): orientation impedance, with w_rel_G = ^G w_G - ^G R_O ^O w_C
    if S[S_C_ROTATING] != 0.0:
        c0, c1, c2 = _mtv(S, W, S[S_C_W], S[S_C_W + 1], S[S_C_W + 2])
        wr0, wr1, wr2 = w0 - c0, w1 - c1, w2 - c2
    else:
        wr0, wr1, wr2 = w0, w1, w2
    st = 1.0
    if P[P_EULER] != 0.0:
        _mtm(S, rc, S, W, S, W + 9)  # ^C R_G = R_OC^T R_OG
        t0, t1, t2, st = _euler_torque(P, S, W + 9, wr0, wr1, wr2)
    else:
        qc = S_C_QCONJ
        e0, e1, e2, e3 = _quat_mul(S[qc], S[qc + 1], S[qc + 2], S[qc + 3], q0, q1, q2, q3)
        nr = 1.0 / math.sqrt(e0 * e0 + e1 * e1 + e2 * e2 + e3 * e3)  # q_CG, unit
        _mtm(S, W, S, rc, S, W + 9)  # ^G R_C = R_OG^T R_OC
        t0, t1, t2 = _quaternion_torque(P, S, W + 9, e0 * nr, e1 * nr, e2 * nr, e3 * nr,
                                        wr0, wr1, wr2)
    i0, i1, i2 = _mv(P, P_I, w0, w1, w2)
    S[T + 9], S[T + 10], S[T + 11] = _cross(w0, w1, w2, i0, i1, i2)
    S[T + 12], S[T + 13], S[T + 14], S[T + 15] = t0, t1, t2, st
    _rates(P, S, out, oo)
    # eq. (8) kinematics: ^O p_dot_G = ^O R_G ^G p_dot_G; q_dot = q (x) (0, w) / 2
    out[oo], out[oo + 1], out[oo + 2] = r0, r1, r2
    out[oo + 3] = -0.5 * (q1 * w0 + q2 * w1 + q3 * w2)
    out[oo + 4] = 0.5 * (q0 * w0 + q2 * w2 - q3 * w1)
    out[oo + 5] = 0.5 * (q0 * w1 + q3 * w0 - q1 * w2)
    out[oo + 6] = 0.5 * (q0 * w2 + q1 * w1 - q2 * w0)


@njit(cache=True, error_model="numpy", inline="always")
def _rates(P, S, out, oo):
    """dv/dt and dw/dt into out[oo+7:oo+13] from the terms at S_T and the wrench at S_F;
    S_SIN_LAST lowered to the Euler law's sin dtheta when that is smaller."""
    T, F, m = S_T, S_F, P[P_M]
    # eq. (9): F_G; dv/dt = F_G / m_d - w x v (the body-frame derivative of eq. 8)
    out[oo + 7] = ((S[F] - S[T]) + S[T + 3]) / m - S[T + 6]
    out[oo + 8] = ((S[F + 1] - S[T + 1]) + S[T + 4]) / m - S[T + 7]
    out[oo + 9] = ((S[F + 2] - S[T + 2]) + S[T + 5]) / m - S[T + 8]
    # Euler's equation: dw/dt = I^-1 (n_G - w x I w + tau)
    n0, n1, n2 = _mv(P, P_I_INV, (S[F + 3] - S[T + 9]) + S[T + 12],
                     (S[F + 4] - S[T + 10]) + S[T + 13], (S[F + 5] - S[T + 11]) + S[T + 14])
    out[oo + 10], out[oo + 11], out[oo + 12] = n0, n1, n2
    if S[T + 15] < S[S_SIN_LAST]:
        S[S_SIN_LAST] = S[T + 15]


@njit(cache=True, error_model="numpy", inline="always")
def _accelerations(P, S):
    """S_ACC: dv_OG_G, dw_OG_G at the state (C now, the held wrench); S_SIN_LAST kept. The
    rates land in S_K, the first RK4 stage of the next step, which only has to apply its
    wrench to the terms at S_T (the rates are affine in the wrench)."""
    sin_last = S[S_SIN_LAST]
    _deriv(P, S, S, np.int64(S_Y), 0.0, S, np.int64(S_K))  # offsets as in _vim_step's calls
    S[S_SIN_LAST] = sin_last
    for i in range(3):
        S[S_ACC + i] = S[S_K + 7 + i]
        S[S_ACC + 3 + i] = S[S_K + 10 + i]
    S[S_K1_READY] = 1.0


@njit(cache=True, error_model="numpy", inline="always")
def vim_step(P, S, F, fo):
    """One period dt with the wrench F[fo:fo+6] = [f; n] at G in G held (zero-order hold).

    Classical RK4, P[P_SUBSTEPS] steps of h = P[P_H]; after each, q_OG is renormalised (sign
    w >= 0) and the time and C's clock advance by h. Then R_OG, C's pose, the singularity flag
    and counter, and the accelerations at the new state. Those rates are the next step's first
    stage with only the wrench changed (they are affine in it: _rates), so a period of one
    substep evaluates eqs. (2)-(10) four times, not five.

    The offset goes on to the compiled body as a run-time value: numba compiles a kernel
    once more for each constant offset its call sites pass.
    """
    _vim_step(P, S, F, np.int64(fo))


@njit(cache=True, error_model="numpy")
def _vim_step(P, S, F, fo):
    """:func:`vim_step`'s body, compiled once for every call site."""
    for i in range(6):
        S[S_F + i] = F[fo + i]
    h = P[P_H]
    # run-time offsets: _deriv is then compiled once, not once per constant a call passes
    y, k, yt = np.int64(S_Y), np.int64(S_K), np.int64(S_YT)
    S[S_SIN_LAST] = 1.0
    for sub in range(int(P[P_SUBSTEPS])):
        if sub == 0 and S[S_K1_READY] != 0.0:  # the state's terms are those of the last
            _rates(P, S, S, k)  # evaluation (_accelerations): only the wrench is new
        else:
            _deriv(P, S, S, y, 0.0, S, k)
        for i in range(13):
            S[yt + i] = S[k + i] * (0.5 * h) + S[y + i]
        _deriv(P, S, S, yt, 0.5 * h, S, k + 13)
        for i in range(13):
            S[yt + i] = S[k + 13 + i] * (0.5 * h) + S[y + i]
        _deriv(P, S, S, yt, 0.5 * h, S, k + 26)
        for i in range(13):
            S[yt + i] = S[k + 26 + i] * h + S[y + i]
        _deriv(P, S, S, yt, h, S, k + 39)
        for i in range(13):  # y += h/6 (k1 + 2 k2 + 2 k3 + k4)
            S[y + i] += (((S[k + i] + (S[k + 13 + i] + S[k + 26 + i]) * 2.0) + S[k + 39 + i])
                         * (h / 6.0))
        qq = 0.0
        for i in range(4):
            qq += S[y + 3 + i] * S[y + 3 + i]
        nr = 1.0 / math.sqrt(qq)
        if S[y + 3] < 0.0:  # q and -q are the same rotation: keep w >= 0
            nr = -nr
        for i in range(4):
            S[y + 3 + i] *= nr
        S[S_C_T] += h
        S[S_TIME] += h
    if S[S_C_MOVING] != 0.0:
        _centre_at(S, 0.0)
    _R_from_q(S[y + 3], S[y + 4], S[y + 5], S[y + 6], S, S_R)
    singular = P[P_EULER] != 0.0 and S[S_SIN_LAST] < P[P_SIN_MIN]
    S[S_SINGULAR] = 1.0 if singular else 0.0
    if singular:
        S[S_SING_COUNT] += 1.0
    _accelerations(P, S)


@njit(cache=True, error_model="numpy")
def vim_update(P, S):
    """After the state or C was written into S: C's pose at S[S_C_T], R_OG, accelerations."""
    _centre_at(S, 0.0)
    y = S_Y
    _R_from_q(S[y + 3], S[y + 4], S[y + 5], S[y + 6], S, S_R)
    _accelerations(P, S)


# ---------------------------------------------------------------- energy
@njit(cache=True, error_model="numpy", inline="always")
def _kinetic(P, S):
    y = S_Y
    v0, v1, v2 = S[y + 7], S[y + 8], S[y + 9]
    w0, w1, w2 = S[y + 10], S[y + 11], S[y + 12]
    i0, i1, i2 = _mv(P, P_I, w0, w1, w2)
    return 0.5 * P[P_M] * (v0 * v0 + v1 * v1 + v2 * v2) + 0.5 * (w0 * i0 + w1 * i1 + w2 * i2)


@njit(cache=True, error_model="numpy", inline="always")
def _potential(P, S):
    y = S_Y
    pc = S_C_P
    c0, c1, c2 = S[y] - S[pc], S[y + 1] - S[pc + 1], S[y + 2] - S[pc + 2]
    if P[P_AXES_C] != 0.0:
        d0, d1, d2 = _mtv(S, S_C_R, c0, c1, c2)
    else:
        d0, d1, d2 = _mtv(S, S_R, c0, c1, c2)
    k0, k1, k2 = _mv(P, P_K_P, d0, d1, d2)
    g = P_MG_O
    U = 0.5 * (d0 * k0 + d1 * k1 + d2 * k2) - (P[g] * S[y] + P[g + 1] * S[y + 1]
                                                 + P[g + 2] * S[y + 2])
    if P[P_EULER] != 0.0:
        _mtm(S, S_C_R, S, S_R, S, S_W + 9)  # ^C R_G
        e0, e1, e2, _, _, _, _ = _euler_error(S, S_W + 9)
        k0, k1, k2 = _mv(P, P_K_T, e0, e1, e2)
        U += 0.5 * (e0 * k0 + e1 * k1 + e2 * k2)
    else:
        qc = S_C_QCONJ
        _, e1, e2, e3 = _quat_mul(S[qc], S[qc + 1], S[qc + 2], S[qc + 3],
                                  S[y + 3], S[y + 4], S[y + 5], S[y + 6])
        k0, k1, k2 = _mv(P, P_K_T, e1, e2, e3)
        U += 2.0 * (e1 * k0 + e2 * k1 + e3 * k2)
    return U


@njit(cache=True, error_model="numpy")
def vim_kinetic_energy(P, S):
    """0.5 m_d v.v + 0.5 w.(I w) [J]."""
    return _kinetic(P, S)


@njit(cache=True, error_model="numpy")
def vim_potential_energy(P, S):
    """Springs about C plus virtual gravity [J]: 0.5 d^T K_P d (d = p_CG in G's or C's axes)
    - m_d g_v . p_OG, plus 2 q_v^T K_Theta q_v (quaternion law) or 0.5 phi^T K_Theta phi
    (Euler law, phi of eq. 3; a bookkeeping value: that law is not the gradient of it)."""
    return _potential(P, S)


@njit(cache=True, error_model="numpy")
def vim_energy(P, S):
    """Kinetic plus potential energy [J]."""
    return _kinetic(P, S) + _potential(P, S)
