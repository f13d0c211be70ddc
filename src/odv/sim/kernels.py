"""numba kernels of the testbed's blocks: the operator's hand, the F/T sensor, the encoders.

These functions are the only implementation of the three models. The Python classes
:class:`odv.sim.operator.Operator`, :class:`odv.sim.sensors.ForceTorqueSensor` and
:class:`odv.sim.sensors.Encoders` are thin wrappers: each validates its parameters, owns two
float64 arrays, ``P`` (constants) and ``S`` (state), laid out by the offsets below, and its
``step`` calls the kernel here; the compiled plant period (odv.sim.loop.plant_period) calls
the same kernels on the same arrays.

* Operator (odv.sim.operator): ``P`` holds the hand's impedance, the grip, ``dt``, the grip
  pose at the reset (H's position and orientation, the pivot) and the waypoints (:data:`OP_WP`
  on, :data:`OP_WP_SIZE` floats each, resolved in O at the reset); ``S`` the time, the hand's
  pose and twist in 3-D, the grip wrench [f; n] at H in O (:data:`OS_F`), the intent last
  evaluated and scratch. :func:`operator_intent`, :func:`operator_wrench`, :func:`operator_step`.
* F/T sensor (odv.sim.sensors): ``P`` holds the sampling period, the per-axis bias, noise,
  resolution and range; ``S`` the sample clock, the delay line's head, the reading
  (:data:`FTS_OUT`) and the delay line itself (:data:`FTS_BUF` on, 6 floats a sample). The
  noise is drawn beforehand from the sensor's seeded generator into a (samples, 6) array;
  ``S[FTS_NOISE]`` is the row the next sample adds. :func:`ft_step`.
* Encoders (odv.sim.sensors): ``P`` holds the number of joints, ``dt``, the resolution, the
  velocity method and its gains; ``S`` the readings and the velocity estimator's state, in
  blocks of n (:func:`es_blocks`). :func:`encoders_quantise`, :func:`encoders_step`.

Compiled with ``cache=True`` and no ``fastmath``; the layout constants live here because numba
freezes them into the cached machine code (see odv.virtual.kernel).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from odv.arrays import Layout
from odv.spatial.kernel import cross, mm, mmt, mv, so3_exp, so3_log

__all__ = [
    "FTP_SIZE",
    "FTS_BUF",
    "FTS_NOISE",
    "FTS_OUT",
    "EP_SIZE",
    "OP_WP",
    "OS_F",
    "OS_SIZE",
    "encoders_quantise",
    "encoders_step",
    "es_blocks",
    "ft_step",
    "min_jerk",
    "operator_intent",
    "operator_step",
    "operator_wrench",
]

# ---------------------------------------------------------------- operator: P and S
_p = Layout()
OP_MH = _p.add(1)  #: hand mass m_h [kg]
OP_KA = _p.add(1)  #: arm stiffness K_a [N/m]
OP_DA = _p.add(1)  #: arm damping D_a [N s/m]
OP_IH = _p.add(1)  #: hand rotational inertia I_h (isotropic) [kg m^2]
OP_KW = _p.add(1)  #: wrist stiffness k_w [N m/rad]
OP_DW = _p.add(1)  #: wrist damping d_w [N m s/rad]
OP_KG = _p.add(1)  #: grip stiffness K_g [N/m]
OP_DG = _p.add(1)  #: grip damping D_g [N s/m]
OP_KGT = _p.add(1)  #: grip torsional stiffness k_g [N m/rad]
OP_DGT = _p.add(1)  #: grip torsional damping d_g [N m s/rad]
OP_DT = _p.add(1)  #: physics timestep [s]
OP_PIVOT = _p.add(1)  #: 1.0: the intent is a rigid turn about OP_PIV
OP_PIV = _p.add(3)  #: the pivot in O [m]
OP_ORIGIN = _p.add(3)  #: the grip point H at the reset, in O [m]
OP_R0 = _p.add(9)  #: R_OH at the reset, row-major
OP_FF = _p.add(3)  #: the arm's feedforward force in O [N]
OP_WP = _p.size  #: the waypoints, OP_WP_SIZE floats each (see below)
#: a waypoint: its time [s], the intended displacement of H (in O, m) and rotation of the
#: grip (R_rel, in O, row-major) since the reset, and the rotation vector of the move that
#: ends there, log(R_rel,k R_rel,k-1^T) in O [rad]
WP_T, WP_D, WP_R, WP_A = 0, 1, 4, 13
OP_WP_SIZE = 16

_s = Layout()
OS_T = _s.add(1)  #: time since the reset [s]
OS_PH = _s.add(3)  #: hand position p_h in O [m]
OS_VH = _s.add(3)  #: hand velocity v_h in O [m/s]
OS_RH = _s.add(9)  #: hand orientation R_Oh, row-major
OS_WH = _s.add(3)  #: hand angular velocity w_h in O [rad/s]
OS_F = _s.add(6)  #: the grip wrench on the object at H, [f; n] in O [N, N m]
OS_I = _s.add(24)  #: the intent at the last evaluation: p, v, a (3 each), R (9), w, dw (3 each)
OS_TMP = _s.add(18)  #: scratch
OS_SIZE = _s.size
#: offsets inside the intent block OS_I
I_P, I_V, I_A, I_R, I_W, I_DW = 0, 3, 6, 9, 18, 21

# ---------------------------------------------------------------- F/T sensor: P and S
_p = Layout()
FTP_PERIOD = _p.add(1)  #: sampling period in calls (an integer as a float)
FTP_NOISY = _p.add(1)  #: 1.0 if any axis has noise (then each sample uses a row of noise)
FTP_BIAS = _p.add(6)
FTP_STD = _p.add(6)  #: noise standard deviation per axis
FTP_RES = _p.add(6)  #: quantisation step per axis (0: none)
FTP_RANGE = _p.add(6)  #: saturation |value| per axis (inf: none)
FTP_LP = _p.add(1)  #: the sensor's own low-pass gain per sample, 1 - exp(-2 pi f_c T) (0: none)
FTP_SIZE = _p.size

_s = Layout()
FTS_K = _s.add(1)  #: calls since the reset
FTS_HEAD = _s.add(1)  #: the delay line's next slot
FTS_PRIMED = _s.add(1)  #: 1.0 once the first sample filled the delay line
FTS_NOISE = _s.add(1)  #: the row of the noise array the next sample adds
FTS_OUT = _s.add(6)  #: the reading [f; n] in the sensor frame
FTS_LP = _s.add(6)  #: the low-pass filter's state
FTS_BUF = _s.size  #: the delay line, delay_samples + 1 samples of 6 floats

# ---------------------------------------------------------------- encoders: P and S
_p = Layout()
EP_N = _p.add(1)  #: number of joints (an integer as a float)
EP_DT = _p.add(1)  #: control period [s]
EP_RES = _p.add(1)  #: angle per count [rad] (0: ideal)
EP_ALPHA_BETA = _p.add(1)  #: 1.0: alpha-beta observer; 0.0: backward difference
EP_LP = _p.add(1)  #: 1.0: the difference through the first-order low-pass
EP_LP_B0 = _p.add(1)  #: low-pass (b0 + b1 z^-1) / (1 + a1 z^-1)
EP_LP_B1 = _p.add(1)
EP_LP_A1 = _p.add(1)
EP_ALPHA = _p.add(1)
EP_BETA = _p.add(1)
EP_SIZE = _p.size

ES_FIRST = 0  #: 1.0: the next reading starts the estimator (reset without a position)
ES_HEAD_SIZE = 1


@njit(cache=True, inline="always")
def es_blocks(n):
    """Offsets in an encoders' S of Q (the readings), V (the velocity estimate), QPREV,
    VRAWP (the last raw difference), XHAT, VHAT (the alpha-beta state), n each; its size."""
    o = ES_HEAD_SIZE
    return o, o + n, o + 2 * n, o + 3 * n, o + 4 * n, o + 5 * n, o + 6 * n


# ---------------------------------------------------------------- the operator
@njit(cache=True, inline="always")
def min_jerk(tau):
    """s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5 and its first two derivatives in tau, clamped
    outside [0, 1]."""
    if tau <= 0.0:
        return 0.0, 0.0, 0.0
    if tau >= 1.0:
        return 1.0, 0.0, 0.0
    t2 = tau * tau
    s = t2 * tau * (10.0 + tau * (-15.0 + 6.0 * tau))
    ds = 30.0 * t2 * (1.0 - tau) ** 2
    dds = 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau)
    return s, ds, dds


@njit(cache=True)
def operator_intent(P, S, t):
    """The intent at t into S[OS_I:]: the grip point's position, velocity and acceleration in
    O, the hand's orientation R_Oi and its angular velocity and acceleration in O.

    Each move runs from the previous waypoint (the first from the reset pose) on a
    minimum-jerk profile s(t): the displacement d = d0 + s (d1 - d0) and the rotation
    R_rel = exp(s a) R_rel,0 (a: the move's rotation vector, so the angular velocity is
    ds/dt a); R_Oi = R_rel R_OH(0). With a pivot, the grip point turns with R_rel about it."""
    o, size = OP_WP, OP_WP_SIZE
    n = (P.shape[0] - o) // size
    lo, hi = 0, n  # the first waypoint still ahead, by bisection
    while lo < hi:
        mid = (lo + hi) // 2
        if t >= P[o + size * mid]:
            lo = mid + 1
        else:
            hi = mid
    k = lo
    I, T_ = OS_I, OS_TMP
    if k == n:  # after the last waypoint (or with none) the intent holds
        s = ds = dds = 0.0
    else:
        t0 = P[o + size * (k - 1)] if k > 0 else 0.0
        T = P[o + size * k] - t0
        s, ds, dds = min_jerk((t - t0) / T)
        ds, dds = ds / T, dds / (T * T)
    # the previous waypoint (the reset pose before the first) and the move to the next
    d00 = d01 = d02 = 0.0
    if k > 0:
        w = o + size * (k - 1)
        d00, d01, d02 = P[w + WP_D], P[w + WP_D + 1], P[w + WP_D + 2]
        for i in range(9):
            S[T_ + i] = P[w + WP_R + i]
    else:
        for i in range(9):
            S[T_ + i] = 1.0 if i % 4 == 0 else 0.0
    a0 = a1 = a2 = D0 = D1 = D2 = 0.0
    if k < n:
        w = o + size * k
        a0, a1, a2 = P[w + WP_A], P[w + WP_A + 1], P[w + WP_A + 2]
        D0, D1, D2 = P[w + WP_D] - d00, P[w + WP_D + 1] - d01, P[w + WP_D + 2] - d02
    so3_exp(s * a0, s * a1, s * a2, S, T_ + 9)
    mm(S, T_ + 9, S, T_, S, I + I_R)  # R_rel = exp(s a) R_rel,0
    for i in range(9):
        S[T_ + i] = S[I + I_R + i]
    mm(S, T_, P, OP_R0, S, I + I_R)  # R_Oi = R_rel R_OH(0)
    w0, w1, w2 = ds * a0, ds * a1, ds * a2
    e0, e1, e2 = dds * a0, dds * a1, dds * a2
    S[I + I_W], S[I + I_W + 1], S[I + I_W + 2] = w0, w1, w2
    S[I + I_DW], S[I + I_DW + 1], S[I + I_DW + 2] = e0, e1, e2
    if P[OP_PIVOT] != 0.0:  # a rigid turn of the grip about the pivot (E2: about C)
        c0, c1, c2 = P[OP_PIV], P[OP_PIV + 1], P[OP_PIV + 2]
        r0, r1, r2 = mv(S, T_, P[OP_ORIGIN] - c0, P[OP_ORIGIN + 1] - c1, P[OP_ORIGIN + 2] - c2)
        v0, v1, v2 = cross(w0, w1, w2, r0, r1, r2)
        u0, u1, u2 = cross(e0, e1, e2, r0, r1, r2)
        x0, x1, x2 = cross(w0, w1, w2, v0, v1, v2)
        S[I + I_P], S[I + I_P + 1], S[I + I_P + 2] = c0 + r0, c1 + r1, c2 + r2
        S[I + I_V], S[I + I_V + 1], S[I + I_V + 2] = v0, v1, v2
        S[I + I_A], S[I + I_A + 1], S[I + I_A + 2] = u0 + x0, u1 + x1, u2 + x2
    else:
        S[I + I_P] = P[OP_ORIGIN] + d00 + s * D0
        S[I + I_P + 1] = P[OP_ORIGIN + 1] + d01 + s * D1
        S[I + I_P + 2] = P[OP_ORIGIN + 2] + d02 + s * D2
        S[I + I_V], S[I + I_V + 1], S[I + I_V + 2] = ds * D0, ds * D1, ds * D2
        S[I + I_A], S[I + I_A + 1], S[I + I_A + 2] = dds * D0, dds * D1, dds * D2


@njit(cache=True, inline="always")
def operator_wrench(P, S, p_OH, R_OH, ro, vel6):
    """The grip wrench on the object at H, [f; n] in O, into S[OS_F:], from H's position
    ``p_OH`` (3), orientation ``R_OH[ro:ro+9]`` (row-major) and twist ``vel6`` ([w; v] in O,
    MuJoCo's order); the hand holds still. The grip is a spring-damper in translation and in
    rotation: f = K_g (p_h - p_H) + D_g (v_h - v_H), n = k_g log(R_Oh R_OH^T) + d_g (w_h - w_H).

    The offset goes on to the compiled body as a run-time value (numba compiles a kernel
    once more for each constant offset its call sites pass)."""
    _operator_wrench(P, S, p_OH, R_OH, np.int64(ro), vel6)


@njit(cache=True)
def _operator_wrench(P, S, p_OH, R_OH, ro, vel6):
    """:func:`operator_wrench`'s body, compiled once for every call site."""
    F, T_ = OS_F, OS_TMP
    for i in range(3):
        S[F + i] = P[OP_KG] * (S[OS_PH + i] - p_OH[i]) + P[OP_DG] * (S[OS_VH + i] - vel6[3 + i])
    mmt(S, OS_RH, R_OH, ro, S, T_)
    t0, t1, t2 = so3_log(S, T_)
    S[F + 3] = P[OP_KGT] * t0 + P[OP_DGT] * (S[OS_WH] - vel6[0])
    S[F + 4] = P[OP_KGT] * t1 + P[OP_DGT] * (S[OS_WH + 1] - vel6[1])
    S[F + 5] = P[OP_KGT] * t2 + P[OP_DGT] * (S[OS_WH + 2] - vel6[2])


@njit(cache=True, inline="always")
def operator_step(P, S, p_OH, R_OH, ro, vel6):
    """:func:`operator_wrench` at the current hand state, then the hand advanced by dt: the
    arm's impedance toward the minimum-jerk intent minus the grip's reaction,
        m_h dv_h/dt = K_a (p_i - p_h) + D_a (v_i - v_h) + f_ff - f,
        I_h dw_h/dt = k_w log(R_Oi R_Oh^T) + d_w (w_i - w_h) - n,
    semi-implicit Euler (R_Oh <- exp(w_h dt) R_Oh). The hand carries no weight of its own.

    The offset goes on as a run-time value, as in :func:`operator_wrench`.
    """
    _operator_step(P, S, p_OH, R_OH, np.int64(ro), vel6)


@njit(cache=True)
def _operator_step(P, S, p_OH, R_OH, ro, vel6):
    """:func:`operator_step`'s body, compiled once for every call site."""
    _operator_wrench(P, S, p_OH, R_OH, ro, vel6)
    operator_intent(P, S, S[OS_T])
    I, F, T_, dt = OS_I, OS_F, OS_TMP, P[OP_DT]
    for i in range(3):
        acc = (P[OP_KA] * (S[I + I_P + i] - S[OS_PH + i])
               + P[OP_DA] * (S[I + I_V + i] - S[OS_VH + i]) + P[OP_FF + i] - S[F + i]) / P[OP_MH]
        S[OS_VH + i] += acc * dt
        S[OS_PH + i] += S[OS_VH + i] * dt
    mmt(S, I + I_R, S, OS_RH, S, T_)
    e0, e1, e2 = so3_log(S, T_)
    e = (e0, e1, e2)
    for i in range(3):
        al = (P[OP_KW] * e[i] + P[OP_DW] * (S[I + I_W + i] - S[OS_WH + i])
              - S[F + 3 + i]) / P[OP_IH]
        S[OS_WH + i] += al * dt
    so3_exp(S[OS_WH] * dt, S[OS_WH + 1] * dt, S[OS_WH + 2] * dt, S, T_)
    for i in range(9):
        S[T_ + 9 + i] = S[OS_RH + i]
    mm(S, T_, S, T_ + 9, S, OS_RH)
    S[OS_T] += dt


# ---------------------------------------------------------------- the F/T sensor
@njit(cache=True)
def ft_step(P, S, noise, F, fo, no):
    """One call (control period) of the sensor on the true wrench: the force at F[fo:fo+3],
    the moment at F[no:no+3]. Every FTP_PERIOD calls (the first call included) a sample
    clip(quantise(F + bias + noise), +-range) enters the delay line and the reading
    S[FTS_OUT:] becomes the oldest sample in it; the first sample fills the whole line. With
    a low-pass (P[FTP_LP] > 0) the sum F + bias + noise passes through it before quantisation,
    as in a sensor's own digital filter."""
    if int(S[FTS_K]) % int(P[FTP_PERIOD]) == 0:
        hd = int(S[FTS_HEAD])
        noisy = P[FTP_NOISY] != 0.0
        row = int(S[FTS_NOISE])
        b = FTS_BUF + 6 * hd
        for i in range(6):
            x = F[fo + i] if i < 3 else F[no + i - 3]
            x += P[FTP_BIAS + i]
            if noisy:
                x += P[FTP_STD + i] * noise[row, i]
            if P[FTP_LP] > 0.0:  # first order, started at the first sample
                lp = FTS_LP + i
                S[lp] = x if S[FTS_PRIMED] == 0.0 else S[lp] + P[FTP_LP] * (x - S[lp])
                x = S[lp]
            rs = P[FTP_RES + i]
            if rs != 0.0:
                x = np.rint(x / rs) * rs
            S[b + i] = min(max(x, -P[FTP_RANGE + i]), P[FTP_RANGE + i])
        if noisy:
            S[FTS_NOISE] += 1.0
        nbuf = (S.shape[0] - FTS_BUF) // 6
        if S[FTS_PRIMED] == 0.0:
            for r in range(nbuf):
                for i in range(6):
                    S[FTS_BUF + 6 * r + i] = S[b + i]
            S[FTS_PRIMED] = 1.0
        hd = (hd + 1) % nbuf
        S[FTS_HEAD] = hd
        for i in range(6):
            S[FTS_OUT + i] = S[FTS_BUF + 6 * hd + i]
    S[FTS_K] += 1.0


# ---------------------------------------------------------------- the encoders
@njit(cache=True, inline="always")
def _quantise(res, x):
    """An incremental encoder's reading of x: floored to whole counts."""
    return x if res == 0.0 else np.floor(x / res + 1e-9) * res


@njit(cache=True)
def encoders_quantise(P, q, out):
    """out = the readings of the angles q (rad), 1-D arrays of one length."""
    for i in range(q.shape[0]):
        out[i] = _quantise(P[EP_RES], q[i])


@njit(cache=True)
def encoders_step(P, S, q, qo):
    """One control period on the true angles q[qo:qo+n]: the readings into S[Q] and the
    velocity estimate into S[V] (backward difference, optionally low-passed, or alpha-beta)."""
    n = int(P[EP_N])
    qm, v, qprev, vrawp, xhat, vhat, _ = es_blocks(n)
    for i in range(n):
        S[qm + i] = _quantise(P[EP_RES], q[qo + i])
    if S[ES_FIRST] != 0.0:  # started without a position: no velocity transient
        for i in range(n):
            S[qprev + i] = S[qm + i]
            S[xhat + i] = S[qm + i]
        S[ES_FIRST] = 0.0
    dt = P[EP_DT]
    if P[EP_ALPHA_BETA] == 0.0:
        for i in range(n):
            vraw = (S[qm + i] - S[qprev + i]) / dt
            if P[EP_LP] != 0.0:
                S[v + i] = (P[EP_LP_B0] * vraw + P[EP_LP_B1] * S[vrawp + i]
                            - P[EP_LP_A1] * S[v + i])
            else:
                S[v + i] = vraw
            S[vrawp + i] = vraw
    else:  # predict with constant velocity, correct with the residual
        for i in range(n):
            xpred = S[xhat + i] + dt * S[vhat + i]
            r = S[qm + i] - xpred
            S[xhat + i] = xpred + P[EP_ALPHA] * r
            S[vhat + i] += (P[EP_BETA] / dt) * r
            S[v + i] = S[vhat + i]
    for i in range(n):
        S[qprev + i] = S[qm + i]
