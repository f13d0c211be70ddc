"""Model-following control in task space, for any arm: E follows the virtual model's reference.

The paper omits its controller (ref. [17]); docs/controller.md gives this design and its
reasons. Per control period, with the robot's kinematics and dynamics at E already evaluated
at the measured (q, qd) (odv.robot.kernel) and the reference pose, twist and acceleration of
E from the virtual model (all in O):

1. task error e = [p_ref - p_OE; log(R_ref R_OE^T)], its rate V_ref - J qd;
2. commanded acceleration of E, a = A_ref + Kd (V_ref - J qd) + Kp e - J_dot qd,
   Kp = w_n^2, Kd = 2 zeta w_n, w_n = 2 pi bandwidth_hz;
3. only the r twist directions the robot spans at E are rendered (the columns of the basis
   B, 6 x r, in O: the planar SCARA spans v_x, v_y, w_z, which is eq. (27)'s mask); with
   J_S = B^T J, qdd = J_S^+ B^T a + N z, J_S^+ = J_S^T (J_S J_S^T + lambda^2 I)^-1 (damped
   least squares near a singularity, Yoshikawa's manipulability w = sqrt(det J_S J_S^T)),
   N = I - J_S^+ J_S, z the posture, damping and joint-limit accelerations of the null space;
4. computed torque with the nominal model, tau = M qdd + c + f(qd_ref), friction at the
   reference joint rate qd_ref = J_S^+ B^T V_ref + N qd;
5. optional handling-force compensation tau -= J^T F_hat (the operator's wrench at E, in O);
6. optional joint-space disturbance cancellation tau -= d_hat, d_hat the first-order
   filtered residual M (qd_k - qd_k-1) / dt + c - tau_applied (a velocity difference: no
   measured acceleration; the momentum form's M_dot qd term is left out, second order in dt);
7. saturation to the torque limits that lets no NaN through.

Everything runs in one compiled function on the arrays of :class:`ModelFollowingController`
(``P`` parameters, ``S`` state and signals): the same code from Python, from the fused
control cycle (odv.cycle) and from the simulator's loop.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

from odv import validation as v
from odv.arrays import float_array
from odv.errors import ParameterError
from odv.robot import kernel as RK
from odv.spatial.kernel import log_of_quat, quat_of_elements

Array = NDArray[np.float64]

__all__ = ["ControllerParams", "ModelFollowingController", "ControllerStatus", "INTERFACES"]

#: the largest gain or rate a parameter may have: beyond it the discrete loop is meaningless
MAX_BANDWIDTH_HZ = 1.0e4
#: the manipulability scale when the arm starts at (or near) a singularity
MIN_MANIPULABILITY = 1e-3
#: a measured joint position (rad) or rate (rad/s) beyond these is not a reading of a real arm
MAX_ABS_Q = 100.0
MAX_ABS_QD = 100.0
#: what the cycle sends to the robot: joint torques, or joint position and velocity targets
INTERFACES = ("torque", "position")


def _flag(key: str, value: object) -> bool:
    if not isinstance(value, bool | np.bool_):
        raise ParameterError(key, "must be true or false", value)
    return bool(value)


def _bounded(key: str, value: object, lo: float, hi: float, unit: str = "") -> float:
    x = v.finite(key, value)
    if not lo < x <= hi:
        u = f" {unit}" if unit else ""
        raise ParameterError(key, f"must be in ({lo:g}, {hi:g}]{u}", value)
    return x


@dataclass(frozen=True)
class ControllerParams:
    """Parameters of :class:`ModelFollowingController` (SI units).

    ``bandwidth_hz``, ``damping_ratio``: the task error dynamics e'' + 2 zeta w_n e' + w_n^2 e
    = 0 that computed torque gives with an exact model. ``null_bandwidth_hz``,
    ``null_damping_ratio``: the posture impedance (toward the configuration at reset) in the
    null space of a redundant arm. ``joint_limit_margin`` (rad): within it of a limit the null
    space pushes back with ``joint_limit_gain`` (1/s^2). ``friction_feedforward``: nominal
    viscous + Coulomb friction of the model file at qd_ref, sign smoothed by
    tanh(qd / friction_smoothing). ``singular_threshold``: damped least squares when the
    manipulability falls below this fraction of its value at reset, with damping
    lambda = dls_damping_max sqrt(1 - (w / w_0)^2). ``dob_cutoff_hz``: the joint disturbance
    observer's filter (the estimate is always computed; subtracted only with
    ``disturbance_cancellation``). ``nan_policy``: on a non-finite or absurd input, "damp"
    commands gravity compensation at the last good configuration minus ``nan_damping`` (1/s)
    times the mass matrix's diagonal times qd (no damping if qd itself is bad), "hold"
    repeats the last good torque.

    ``interface``: what the cycle sends to the robot. "torque": the law above. "position":
    joint targets for a robot's own position servo (admittance, docs/position_interface.md),
    qd_cmd = J_S^+ B^T (V_ref + K e) + N z_v, K = 2 pi ``ik_bandwidth_hz``, q_cmd integrated;
    |qd_cmd| at most ``target_speed_max`` (rad/s, the whole vector scaled), q_cmd inside the
    joint ranges and at most ``target_lead_max`` (rad) from the measured position.
    """

    bandwidth_hz: float = 15.0
    damping_ratio: float = 1.0
    null_bandwidth_hz: float = 1.0
    null_damping_ratio: float = 1.0
    joint_limit_margin: float = 0.1  # rad
    joint_limit_gain: float = 1000.0  # 1/s^2
    friction_feedforward: bool = True
    friction_smoothing: float = 0.05  # rad/s
    handling_force_compensation: bool = False
    disturbance_cancellation: bool = False
    dob_cutoff_hz: float = 20.0
    singular_threshold: float = 0.05
    dls_damping_max: float = 0.03
    nan_policy: str = "damp"
    nan_damping: float = 10.0  # 1/s
    interface: str = "torque"
    ik_bandwidth_hz: float = 5.0
    target_speed_max: float = 3.14  # rad/s
    target_lead_max: float = 0.1  # rad

    def __post_init__(self) -> None:
        s = object.__setattr__
        hz = MAX_BANDWIDTH_HZ
        s(self, "bandwidth_hz", _bounded("bandwidth_hz", self.bandwidth_hz, 0.0, hz, "Hz"))
        s(self, "damping_ratio", _bounded("damping_ratio", self.damping_ratio, 0.0, 100.0))
        s(self, "null_bandwidth_hz",
          _bounded("null_bandwidth_hz", self.null_bandwidth_hz, 0.0, hz, "Hz"))
        s(self, "null_damping_ratio",
          _bounded("null_damping_ratio", self.null_damping_ratio, 0.0, 100.0))
        s(self, "joint_limit_margin",
          _bounded("joint_limit_margin", self.joint_limit_margin, 0.0, 1.0, "rad"))
        s(self, "joint_limit_gain",
          _bounded("joint_limit_gain", self.joint_limit_gain, 0.0, 1e8, "1/s^2"))
        s(self, "friction_feedforward", _flag("friction_feedforward", self.friction_feedforward))
        s(self, "friction_smoothing",
          _bounded("friction_smoothing", self.friction_smoothing, 0.0, 1e3, "rad/s"))
        s(self, "handling_force_compensation",
          _flag("handling_force_compensation", self.handling_force_compensation))
        s(self, "disturbance_cancellation",
          _flag("disturbance_cancellation", self.disturbance_cancellation))
        s(self, "dob_cutoff_hz", _bounded("dob_cutoff_hz", self.dob_cutoff_hz, 0.0, hz, "Hz"))
        s(self, "singular_threshold",
          _bounded("singular_threshold", self.singular_threshold, 0.0, 1.0 - 1e-12))
        s(self, "dls_damping_max", _bounded("dls_damping_max", self.dls_damping_max, 0.0, 10.0))
        s(self, "nan_policy", v.one_of("nan_policy", self.nan_policy, ("damp", "hold")))
        s(self, "nan_damping", _bounded("nan_damping", self.nan_damping, -1e-300, 1e4, "1/s"))
        s(self, "interface", v.one_of("interface", self.interface, INTERFACES))
        s(self, "ik_bandwidth_hz",
          _bounded("ik_bandwidth_hz", self.ik_bandwidth_hz, 0.0, hz, "Hz"))
        s(self, "target_speed_max",
          _bounded("target_speed_max", self.target_speed_max, 0.0, MAX_ABS_QD, "rad/s"))
        s(self, "target_lead_max",
          _bounded("target_lead_max", self.target_lead_max, 0.0, 1.0, "rad"))

    def check_rate(self, dt: float) -> None:
        """Refuse rates the sampled loop cannot render at period dt: w dt <= 0.63, i.e.
        every bandwidth at most 0.1 / dt (50 Hz at the paper's 2 ms)."""
        for key in ("bandwidth_hz", "dob_cutoff_hz", "null_bandwidth_hz", "ik_bandwidth_hz"):
            hz = getattr(self, key)
            if hz * dt > 0.1:
                raise ParameterError(key, f"must be <= {0.1 / dt:g} Hz at dt = {dt:g} s "
                                     "(0.1 / dt)", hz)

    @property
    def kp(self) -> float:
        """Task position gain w_n^2 (1/s^2)."""
        wn = 2.0 * math.pi * self.bandwidth_hz
        return wn * wn

    @property
    def kd(self) -> float:
        """Task velocity gain 2 zeta w_n (1/s)."""
        return 2.0 * self.damping_ratio * 2.0 * math.pi * self.bandwidth_hz


# ---------------------------------------------------------------- layout of P and S
# Scalars first (fixed offsets), then per-joint and per-direction blocks whose offsets follow
# from n (joints) and r (rendered directions): _p_blocks and _s_blocks, shared by Python and
# the kernels.
(P_N, P_R, P_DT, P_KP, P_KD, P_KN, P_DN, P_DOB_A, P_FFW, P_FSMOOTH, P_HFC, P_DC, P_W0, P_DLS,
 P_HOLD, P_NAN_D, P_LIM_MARGIN, P_LIM_GAIN, P_IFACE, P_IK_K, P_QD_MAX, P_LEAD) = range(22)
P_HEAD = 22
(S_PRIMED, S_STEPS, S_SINGULAR, S_SATURATED, S_MANIP, S_SING_COUNT, S_SAT_COUNT,
 S_NONFINITE_COUNT, S_LIMIT_COUNT, S_HAVE_GOOD) = range(10)
S_HEAD = 10


@njit(cache=True, error_model="numpy", inline="always")
def _p_blocks(n, r):
    """Offsets of TAU_MAX, Q_MIN, Q_MAX, VISC, COUL, Q_POST (n each), BASIS (6 x r); size."""
    o = P_HEAD
    return o, o + n, o + 2 * n, o + 3 * n, o + 4 * n, o + 5 * n, o + 6 * n, o + 6 * n + 6 * r


@njit(cache=True, error_model="numpy", inline="always")
def _s_blocks(n, r):
    """Offsets of TAU, TAU_CMD, TAU_H, D_HAT, QD_PREV, U_PREV, FF, QD_REF, QDD_CMD, Q_GOOD,
    MDIAG (n each), E (6), A6 (6), then scratch: JS (r x n), AM (r x r), Y (r), Z (n), and
    ZERO (n, always zero); size."""
    o = S_HEAD
    t = o, o + n, o + 2 * n, o + 3 * n, o + 4 * n, o + 5 * n, o + 6 * n, o + 7 * n, o + 8 * n
    e = o + 11 * n
    js = e + 12
    am = js + r * n
    y = am + r * r
    z = y + r
    return t + (o + 9 * n, o + 10 * n, e, e + 6, js, am, y, z, z + n, z + 2 * n)


@njit(cache=True, error_model="numpy", inline="always")
def _s_targets(n, r):
    """Offsets of the position interface's targets Q_CMD, QD_CMD (n each, after the blocks
    of _s_blocks); the size of S."""
    o = _s_blocks(n, r)[-1]
    return o, o + n, o + 2 * n


# ---------------------------------------------------------------- small dense algebra
@njit(cache=True, error_model="numpy", inline="always")
def _gram_factor(S, js, am, n, r, lam2):
    """Cholesky factor L (lower triangle, in place at S[am:]) of J_S J_S^T + lam2 I, J_S the
    r x n matrix at S[js:]; returns its determinant."""
    for i in range(r):
        for j in range(i + 1):
            t = 0.0
            for k in range(n):
                t += S[js + i * n + k] * S[js + j * n + k]
            S[am + i * r + j] = t + lam2 if i == j else t
    det = 1.0
    for j in range(r):
        s = S[am + j * r + j]
        for p in range(j):
            s -= S[am + j * r + p] * S[am + j * r + p]
        if s <= 0.0:  # rank-deficient: det 0 (damped least squares takes over)
            s = 1e-300
        det *= s
        d = math.sqrt(s)
        S[am + j * r + j] = d
        for i in range(j + 1, r):
            t = S[am + i * r + j]
            for p in range(j):
                t -= S[am + i * r + p] * S[am + j * r + p]
            S[am + i * r + j] = t / d
    return det


@njit(cache=True, error_model="numpy", inline="always")
def _solve_gram(S, am, r, y):
    """S[y:y+r] <- (L L^T)^-1 S[y:y+r] with the factor L of _gram_factor, in place."""
    for i in range(r):  # L u = y
        t = S[y + i]
        for p in range(i):
            t -= S[am + i * r + p] * S[y + p]
        S[y + i] = t / S[am + i * r + i]
    for i in range(r - 1, -1, -1):  # L^T x = u
        t = S[y + i]
        for p in range(i + 1, r):
            t -= S[am + p * r + i] * S[y + p]
        S[y + i] = t / S[am + i * r + i]


@njit(cache=True, error_model="numpy", inline="always")
def _pinv_apply(S, js, am, y, n, r, out, oo):
    """out[oo:oo+n] = J_S^T (L L^T)^-1 S[y:y+r] with the factor L of _gram_factor (S[y:] is
    overwritten by the solution)."""
    _solve_gram(S, am, r, y)
    for k in range(n):
        t = 0.0
        for i in range(r):
            t += S[js + i * n + k] * S[y + i]
        out[oo + k] = t


@njit(cache=True, error_model="numpy", inline="always")
def _pinv_apply2(S, js, am, y1, y2, n, r, out1, o1, out2, o2):
    """_pinv_apply on two right-hand sides at once, S[y1:y1+r] into out1[o1:o1+n] and
    S[y2:y2+r] into out2[o2:o2+n]: the same operations on each, in the same order, so the
    same numbers; side by side, the two chains of divisions overlap instead of following
    each other."""
    for i in range(r):  # L u = y
        t1, t2 = S[y1 + i], S[y2 + i]
        for p in range(i):
            a = S[am + i * r + p]
            t1 -= a * S[y1 + p]
            t2 -= a * S[y2 + p]
        d = S[am + i * r + i]
        S[y1 + i], S[y2 + i] = t1 / d, t2 / d
    for i in range(r - 1, -1, -1):  # L^T x = u
        t1, t2 = S[y1 + i], S[y2 + i]
        for p in range(i + 1, r):
            a = S[am + p * r + i]
            t1 -= a * S[y1 + p]
            t2 -= a * S[y2 + p]
        d = S[am + i * r + i]
        S[y1 + i], S[y2 + i] = t1 / d, t2 / d
    for k in range(n):
        t1, t2 = 0.0, 0.0
        for i in range(r):
            a = S[js + i * n + k]
            t1 += a * S[y1 + i]
            t2 += a * S[y2 + i]
        out1[o1 + k], out2[o2 + k] = t1, t2


@njit(cache=True, error_model="numpy", inline="always")
def _project_rows(P, basis, r, X, xo, S, y):
    """S[y:y+r] = B^T X[xo:xo+6] (the r rendered components of a 6-vector)."""
    for i in range(r):
        t = 0.0
        for j in range(6):
            t += P[basis + j * r + i] * X[xo + j]
        S[y + i] = t


@njit(cache=True, error_model="numpy")
def rotation_log(A, ao, B, bo):
    """Rotation vector (axis * angle, in the frame of both) of A B^T, A and B row-major 3x3
    at A[ao:], B[bo:]: the orientation error of B to reach A."""
    # R = A B^T
    r00 = A[ao] * B[bo] + A[ao + 1] * B[bo + 1] + A[ao + 2] * B[bo + 2]
    r11 = A[ao + 3] * B[bo + 3] + A[ao + 4] * B[bo + 4] + A[ao + 5] * B[bo + 5]
    r22 = A[ao + 6] * B[bo + 6] + A[ao + 7] * B[bo + 7] + A[ao + 8] * B[bo + 8]
    r01 = A[ao] * B[bo + 3] + A[ao + 1] * B[bo + 4] + A[ao + 2] * B[bo + 5]
    r10 = A[ao + 3] * B[bo] + A[ao + 4] * B[bo + 1] + A[ao + 5] * B[bo + 2]
    r02 = A[ao] * B[bo + 6] + A[ao + 1] * B[bo + 7] + A[ao + 2] * B[bo + 8]
    r20 = A[ao + 6] * B[bo] + A[ao + 7] * B[bo + 1] + A[ao + 8] * B[bo + 2]
    r12 = A[ao + 3] * B[bo + 6] + A[ao + 4] * B[bo + 7] + A[ao + 5] * B[bo + 8]
    r21 = A[ao + 6] * B[bo + 3] + A[ao + 7] * B[bo + 4] + A[ao + 8] * B[bo + 5]
    # through the quaternion (Shepperd): exact to the half turn, where sin(angle) vanishes
    w, x, y, z = quat_of_elements(r00, r01, r02, r10, r11, r12, r20, r21, r22)
    return log_of_quat(w, x, y, z)


# ---------------------------------------------------------------- the control law
@njit(cache=True, error_model="numpy")
def controller_step(P, S, RW, RI, q, qo, qd, qdo, X, po, Ro, Vo, Ao, F, fo, use_F):
    """One period of the law (module doc). The robot was evaluated at (q, qd) into RW; the
    reference of E is p at X[po:po+3], R (row-major) at X[Ro:Ro+9], twist at X[Vo:Vo+6],
    acceleration at X[Ao:Ao+6]; the operator wrench at E in O at F[fo:fo+6] (used when
    ``use_F``). The torque lands in S[TAU:TAU+n]."""
    n, r = int(P[P_N]), int(P[P_R])
    tmax, qmin, qmax, visc, coul, qpost, basis, _ = _p_blocks(n, r)
    (tau, tcmd, tauh, dhat, qdprev, uprev, ff, qdref, qddc, qgood, mdiag, e, a6, js, am, y, z,
     _, _) = _s_blocks(n, r)
    oP, oR, oV, oJ, oD, oM, oC = (RI[RK.I_POS], RI[RK.I_R], RI[RK.I_V], RI[RK.I_J],
                                  RI[RK.I_JDQ], RI[RK.I_M], RI[RK.I_C])
    S[S_STEPS] += 1.0
    # 1. task error and 2. commanded acceleration of E (6-D, in O)
    _task_error(S, e, X, po, Ro, RW, oP, oR)
    kp, kd = P[P_KP], P[P_KD]
    for i in range(6):
        S[a6 + i] = (X[Ao + i] + kd * (X[Vo + i] - RW[oV + i]) + kp * S[e + i]) - RW[oD + i]
    # 3. the rendered directions, damped least squares: qdd_cmd = J_S^+ B^T a and (for 4.)
    # qd_ref = J_S^+ B^T V_ref together (z is scratch until the null space's posture)
    _dls_factor(P, S, RW, oJ, n, r, basis, js, am)
    _project_rows(P, basis, r, S, a6, S, y)
    _project_rows(P, basis, r, X, Vo, S, z)
    _pinv_apply2(S, js, am, y, z, n, r, S, qddc, S, qdref)
    # null space: posture, damping, joint limits; z -= J_S^+ J_S z
    _null_space(P, S, q, qo, qd, qdo, n, r, P[P_KN], P[P_DN], P[P_LIM_GAIN], z, qddc)
    # 4. computed torque, friction at the reference joint rate
    if n > r:  # the measured motion in the null space is the reference's there
        for k in range(n):
            S[z + k] = qd[qdo + k]
        _null_project(S, js, am, y, n, r, z)
        for k in range(n):
            S[qdref + k] += S[z + k]
    for k in range(n):
        t = RW[oC + k]
        for j in range(n):
            t += RW[oM + k * n + j] * S[qddc + j]
        f = 0.0
        if P[P_FFW] != 0.0:
            f = visc_coul(P[visc + k], P[coul + k], S[qdref + k], P[P_FSMOOTH])
        S[ff + k] = f
        S[tcmd + k] = t + f
    # 5. handling-force compensation: the operator acts on the robot through E
    for k in range(n):
        t = 0.0
        if use_F:
            for j in range(6):
                t += RW[oJ + j * n + k] * F[fo + j]
        S[tauh + k] = t
        if P[P_HFC] != 0.0:
            S[tcmd + k] -= t
    # 6. joint disturbance observer: d = M qdd + c - (tau - f + tau_h)
    if S[S_PRIMED] != 0.0:
        a, inv_dt = P[P_DOB_A], 1.0 / P[P_DT]
        for k in range(n):
            t = RW[oC + k] - S[uprev + k]
            for j in range(n):
                t += RW[oM + k * n + j] * (qd[qdo + j] - S[qdprev + j]) * inv_dt
            S[dhat + k] = a * S[dhat + k] + (1.0 - a) * t
    if P[P_DC] != 0.0:
        for k in range(n):
            S[tcmd + k] -= S[dhat + k]
    # 7. a command that is not finite (a reference that is not: the virtual model's state)
    #    holds the arm where it is, as the safe stop does: the bias forces at (q, qd) minus
    #    nan_damping diag(M) qd, counted; then saturation, NaN-safe (a zero where even that
    #    is not finite)
    finite = True
    for k in range(n):
        if not math.isfinite(S[tcmd + k]):
            finite = False
    if not finite:
        S[S_NONFINITE_COUNT] += 1.0
        for k in range(n):
            S[tcmd + k] = RW[oC + k] - P[P_NAN_D] * RW[oM + k * n + k] * qd[qdo + k]
    _saturate(P, S, tmax, tcmd, tau, n)
    for k in range(n):
        u = S[tau + k] - S[ff + k]
        if P[P_HFC] != 0.0:
            u += S[tauh + k]
        S[uprev + k] = u
        S[qdprev + k] = qd[qdo + k]
        S[qgood + k] = q[qo + k]
        S[mdiag + k] = RW[oM + k * n + k]
    S[S_PRIMED] = 1.0
    S[S_HAVE_GOOD] = 1.0


@njit(cache=True, error_model="numpy", inline="always")
def _task_error(S, e, X, po, Ro, RW, oP, oR):
    """S[e:e+6] = [p_ref - p_OE; log(R_ref R_OE^T)] (m, rad; in O)."""
    for i in range(3):
        S[e + i] = X[po + i] - RW[oP + i]
    S[e + 3], S[e + 4], S[e + 5] = rotation_log(X, Ro, RW, oR)


@njit(cache=True, error_model="numpy", inline="always")
def _dls_factor(P, S, RW, oJ, n, r, basis, js, am):
    """J_S = B^T J into S[js:], and the factor of J_S J_S^T + lambda^2 I into S[am:], with
    the damping scheduled on the manipulability (Yoshikawa's w, flagged and counted)."""
    for i in range(r):
        for k in range(n):
            t = 0.0
            for j in range(6):
                t += P[basis + j * r + i] * RW[oJ + j * n + k]
            S[js + i * n + k] = t
    det = _gram_factor(S, js, am, n, r, 0.0)
    w = math.sqrt(max(det, 0.0))
    S[S_MANIP] = w
    S[S_SINGULAR] = 0.0
    if w < P[P_W0]:
        ratio = w / P[P_W0]
        lam2 = P[P_DLS] * P[P_DLS] * (1.0 - ratio * ratio)
        S[S_SINGULAR] = 1.0
        S[S_SING_COUNT] += 1.0
        _gram_factor(S, js, am, n, r, lam2)


@njit(cache=True, error_model="numpy", inline="always")
def command_step(P, S, RW, RI, q, qo, qd, qdo, X, po, Ro, Vo, Ao, F, fo, use_F):
    """The controller stage for the robot's interface: the torque law (controller_step) or
    the joint targets of the position interface (targets_step); same arguments.

    Offsets and flag go on to the compiled body as run-time values: numba compiles a kernel
    once more for each set of constants its call sites pass, and these are odv's largest."""
    i64 = np.int64
    _command_step(P, S, RW, RI, q, i64(qo), qd, i64(qdo), X, i64(po), i64(Ro), i64(Vo),
                  i64(Ao), F, i64(fo), np.bool_(use_F))


@njit(cache=True, error_model="numpy")
def _command_step(P, S, RW, RI, q, qo, qd, qdo, X, po, Ro, Vo, Ao, F, fo, use_F):
    """:func:`command_step`'s body, compiled once for every call site."""
    if P[P_IFACE] != 0.0:
        targets_step(P, S, RW, RI, q, qo, qd, qdo, X, po, Ro, Vo)
    else:
        controller_step(P, S, RW, RI, q, qo, qd, qdo, X, po, Ro, Vo, Ao, F, fo, use_F)


@njit(cache=True, error_model="numpy")
def targets_step(P, S, RW, RI, q, qo, qd, qdo, X, po, Ro, Vo):
    """The position interface (admittance): joint targets from E's reference by damped
    least-squares differential inverse kinematics, with the robot evaluated at (q, qd):

        qd_cmd = J_S^+ B^T (V_ref + K e) + N z_v,   q_cmd <- q_cmd + qd_cmd dt

    z_v: the null space's posture and joint-limit rates. qd_cmd is scaled down to
    target_speed_max (all joints together: the direction of E's motion is kept), q_cmd kept
    inside the joint ranges and within target_lead_max of q (the rate then is the step taken);
    a non-finite rate holds the target. Targets in S[Q_CMD], S[QD_CMD]; the torque is 0."""
    n, r = int(P[P_N]), int(P[P_R])
    tmax, qmin, qmax, _, _, qpost, basis, _ = _p_blocks(n, r)
    (tau, _, _, _, _, _, _, qdref, _, qgood, mdiag, e, a6, js, am, y, z, _, _) = _s_blocks(n, r)
    qc, qdc, _ = _s_targets(n, r)
    oP, oR, oJ, oM = RI[RK.I_POS], RI[RK.I_R], RI[RK.I_J], RI[RK.I_M]
    S[S_STEPS] += 1.0
    _task_error(S, e, X, po, Ro, RW, oP, oR)
    k_ik = P[P_IK_K]
    for i in range(6):
        S[a6 + i] = X[Vo + i] + k_ik * S[e + i]
    _dls_factor(P, S, RW, oJ, n, r, basis, js, am)
    _project_rows(P, basis, r, S, a6, S, y)
    _pinv_apply(S, js, am, y, n, r, S, qdref)
    # null space (redundant arms): posture and joint limits as rates, z_v -= J_S^+ J_S z_v
    _null_space(P, S, q, qo, qd, qdo, n, r, math.sqrt(P[P_KN]), 0.0,
                math.sqrt(P[P_LIM_GAIN]), z, qdref)
    # limits: finite, the speed, the joint ranges, the lead over the measured position
    peak, bad = 0.0, False
    for k in range(n):
        x = S[qdref + k]
        if not math.isfinite(x):
            bad = True
        elif abs(x) > peak:
            peak = abs(x)
    limited = False
    scale = 1.0
    if bad:
        S[S_NONFINITE_COUNT] += 1.0
        scale = 0.0
    elif peak > P[P_QD_MAX]:
        scale = P[P_QD_MAX] / peak
        limited = True
    dt, lead, step = P[P_DT], P[P_LEAD], P[P_QD_MAX] * P[P_DT]
    for k in range(n):
        x = S[qdref + k] * scale if scale != 0.0 else 0.0
        old = S[qc + k]
        t = old + x * dt
        # within the lead of q, approached at the speed limit when further away
        lo, hi = q[qo + k] - lead, q[qo + k] + lead
        if t > hi:
            t, limited = max(hi, old - step), True
        elif t < lo:
            t, limited = min(lo, old + step), True
        if t > P[qmax + k]:  # the joint range, always
            t, limited = P[qmax + k], True
        elif t < P[qmin + k]:
            t, limited = P[qmin + k], True
        S[qc + k] = t
        S[qdc + k] = (t - old) / dt
        S[tau + k] = 0.0
        S[qgood + k] = q[qo + k]
        S[mdiag + k] = RW[oM + k * n + k]
    S[S_SATURATED] = 1.0 if limited else 0.0
    if limited:
        S[S_SAT_COUNT] += 1.0
    S[S_HAVE_GOOD] = 1.0


@njit(cache=True, error_model="numpy", inline="always")
def _null_space(P, S, q, qo, qd, qdo, n, r, kn, dn, kl, z, out):
    """S[out:out+n] += N z, z_k = -kn (q_k - q_post,k) - dn qd_k - kl (excursion of q_k into
    the joint-limit margin) (N z only when n > r); counts the steps near a limit. Needs the
    factor of _gram_factor."""
    _, qmin, qmax, _, _, qpost, _, _ = _p_blocks(n, r)
    js, am, y = _s_blocks(n, r)[13:16]
    margin = P[P_LIM_MARGIN]
    near = False
    for k in range(n):
        qk = q[qo + k]
        t = -kn * (qk - P[qpost + k]) - dn * qd[qdo + k]
        hi, lo = P[qmax + k] - margin, P[qmin + k] + margin
        if qk > hi:
            t -= kl * (qk - hi)
            near = True
        elif qk < lo:
            t -= kl * (qk - lo)
            near = True
        S[z + k] = t
    if near:
        S[S_LIMIT_COUNT] += 1.0
    if n > r:
        _null_project(S, js, am, y, n, r, z)
        for k in range(n):
            S[out + k] += S[z + k]


@njit(cache=True, error_model="numpy", inline="always")
def _null_project(S, js, am, y, n, r, z):
    """z -= J_S^+ (J_S z), in place, with the factor of _gram_factor (S[y:] is scratch)."""
    for i in range(r):
        t = 0.0
        for k in range(n):
            t += S[js + i * n + k] * S[z + k]
        S[y + i] = t
    _solve_gram(S, am, r, y)
    for k in range(n):
        t = 0.0
        for i in range(r):
            t += S[js + i * n + k] * S[y + i]
        S[z + k] -= t


@njit(cache=True, error_model="numpy", inline="always")
def visc_coul(b, fc, qd, smooth):
    """Viscous + Coulomb friction torque at joint rate qd, sign smoothed by tanh."""
    return b * qd + fc * math.tanh(qd / smooth)


@njit(cache=True, error_model="numpy")
def _saturate(P, S, tmax, tcmd, tau, n):
    """tau = clip(tau_cmd, -limit, limit); a non-finite command gives 0 and is counted."""
    sat = False
    bad = False
    for k in range(n):
        t = S[tcmd + k]
        lim = P[tmax + k]
        if not math.isfinite(t):
            t = 0.0
            bad = True
        elif t > lim:
            t, sat = lim, True
        elif t < -lim:
            t, sat = -lim, True
        S[tau + k] = t
    S[S_SATURATED] = 1.0 if sat else 0.0
    if sat:
        S[S_SAT_COUNT] += 1.0
    if bad:
        S[S_NONFINITE_COUNT] += 1.0


@njit(cache=True, error_model="numpy", inline="always")
def controller_fallback(P, S, RW, RI, qd, qdo, qd_ok):
    """The safe output for a cycle whose inputs are unusable (counted): :func:`_fallback`
    with run-time arguments (one compiled body for every call site)."""
    _fallback(P, S, RW, RI, qd, np.int64(qdo), np.bool_(qd_ok))


@njit(cache=True, error_model="numpy")
def _fallback(P, S, RW, RI, qd, qdo, qd_ok):
    """The safe output for a cycle whose inputs are unusable (counted): "hold" repeats the
    last good torque; "damp" gives gravity compensation at the last good configuration (the
    caller evaluated the robot there at rest into RW) minus nan_damping diag(M) qd, or that
    compensation alone when qd is not usable either. Saturated like any torque."""
    n, r = int(P[P_N]), int(P[P_R])
    tmax = _p_blocks(n, r)[0]
    (tau, tcmd, _, _, _, _, _, _, _, _, mdiag, _, _, _, _, _, _, _, _) = _s_blocks(n, r)
    S[S_STEPS] += 1.0
    S[S_NONFINITE_COUNT] += 1.0
    S[S_PRIMED] = 0.0  # the disturbance observer cannot difference across the gap
    if P[P_IFACE] != 0.0:  # the position interface holds its last target, at rest
        qdc = _s_targets(n, r)[1]
        for k in range(n):
            S[qdc + k] = 0.0
            S[tau + k] = 0.0
        return
    if P[P_HOLD] != 0.0 and S[S_HAVE_GOOD] != 0.0:
        return
    oC = RI[RK.I_C]
    for k in range(n):
        t = RW[oC + k] if S[S_HAVE_GOOD] != 0.0 else 0.0
        if qd_ok:
            t -= P[P_NAN_D] * S[mdiag + k] * qd[qdo + k]
        S[tcmd + k] = t
    _saturate(P, S, tmax, tcmd, tau, n)


# ---------------------------------------------------------------- the block
@dataclass(frozen=True)
class ControllerStatus:
    """Read-only snapshot of the controller's last step, for logs and tests."""

    tau: Array  # applied (saturated), N m
    tau_cmd: Array  # before saturation
    tau_handling: Array  # J^T F_hat (subtracted when enabled)
    d_hat: Array  # joint disturbance estimate (subtracted when enabled)
    qd_ref: Array  # reference joint rates
    qdd_cmd: Array  # commanded joint accelerations
    task_error: Array  # [p_ref - p; log(R_ref R^T)] (m, rad), in O
    manipulability: float
    singular: bool  # damped least squares this step
    saturated: bool
    steps: int
    singular_count: int
    saturation_count: int
    nonfinite_count: int
    limit_count: int


class ModelFollowingController:
    """Task-space computed torque for the robot ``robot`` (an :class:`odv.robot.RobotModel`).

    ``reset(q)`` takes the posture of the null space and the manipulability scale from the
    configuration q. ``step(q, qd, p_ref, R_ref, V_ref, A_ref, F_a_E_O_hat=None) -> tau``:
    measured joint positions (rad) and rates (rad/s); the reference pose, twist and
    acceleration of E in O; the estimated operator wrench at E in O (only for handling-force
    compensation). Returns the joint torques (N m), finite and within the robot's limits.
    With ``params.interface = "position"`` the same step computes joint targets instead
    (:meth:`targets`: finite, inside the joint ranges, within the speed limit).
    """

    def __init__(self, params: ControllerParams, robot, dt: float,
                 basis: ArrayLike | None = None) -> None:
        self.params = params
        self.robot = robot
        self.dt = v.positive("dt", dt, "s")
        n = robot.n
        B = np.eye(6) if basis is None else np.asarray(basis, dtype=float)
        if B.ndim != 2 or B.shape[0] != 6 or not 1 <= B.shape[1] <= min(6, n):
            raise ParameterError("basis", f"must be 6 x r with 1 <= r <= {min(6, n)}",
                                 B.shape)
        self.basis = B
        self.n, self.r = n, r = n, B.shape[1]
        blocks = _p_blocks(n, r)
        self.P = P = np.zeros(blocks[-1])
        p = params
        P[P_N], P[P_R], P[P_DT] = n, r, self.dt
        P[P_KP], P[P_KD] = p.kp, p.kd
        wn = 2.0 * math.pi * p.null_bandwidth_hz
        P[P_KN], P[P_DN] = wn * wn, 2.0 * p.null_damping_ratio * wn
        # first-order filter w_c / (s + w_c), zero-order-hold image (1 - a) / (z - a)
        P[P_DOB_A] = math.exp(-2.0 * math.pi * p.dob_cutoff_hz * self.dt)
        P[P_FFW], P[P_FSMOOTH] = float(p.friction_feedforward), p.friction_smoothing
        P[P_HFC], P[P_DC] = float(p.handling_force_compensation), float(
            p.disturbance_cancellation)
        P[P_DLS], P[P_HOLD], P[P_NAN_D] = p.dls_damping_max, float(p.nan_policy == "hold"), \
            p.nan_damping
        P[P_LIM_MARGIN], P[P_LIM_GAIN] = p.joint_limit_margin, p.joint_limit_gain
        P[P_IFACE] = float(p.interface == "position")
        P[P_IK_K] = 2.0 * math.pi * p.ik_bandwidth_hz
        P[P_QD_MAX], P[P_LEAD] = p.target_speed_max, p.target_lead_max
        tmax, qmin, qmax, visc, coul, _, basis_o, _ = blocks
        P[tmax:tmax + n] = robot.tau_max
        P[qmin:qmin + n] = np.where(np.isfinite(robot.q_min), robot.q_min, -1e300)
        P[qmax:qmax + n] = np.where(np.isfinite(robot.q_max), robot.q_max, 1e300)
        P[visc:visc + n] = robot.viscous
        P[coul:coul + n] = robot.coulomb
        P[basis_o:basis_o + 6 * r] = B.ravel()
        self.S = np.zeros(_s_targets(n, r)[-1])
        self._X = np.zeros(24)
        self._F = np.zeros(6)

    def reset(self, q: ArrayLike) -> None:
        """Forget all state; the null-space posture and the manipulability scale from q; the
        robot held at rest at q (gravity compensation) is the last good state."""
        qa = float_array("q", q, (self.n,))
        P, S = self.P, self.S
        S[:] = 0.0
        qpost = _p_blocks(self.n, self.r)[5]
        P[qpost:qpost + self.n] = qa
        st = self.robot.evaluate(qa)
        JS = self.basis.T @ st.J_OE_O
        w0 = math.sqrt(max(float(np.linalg.det(JS @ JS.T)), 0.0))
        # relative to the start, with a floor so that a start at a singularity still damps
        P[P_W0] = self.params.singular_threshold * max(w0, MIN_MANIPULABILITY)
        # the robot at rest at q is the last good state: a bad first sample holds it there
        b = _s_blocks(self.n, self.r)
        n = self.n
        S[b[9]:b[9] + n] = qa
        S[b[10]:b[10] + n] = np.diag(st.M)
        if self.interface == "torque":
            S[b[0]:b[0] + n] = np.clip(st.c, -self.robot.tau_max, self.robot.tau_max)
        qc = _s_targets(n, self.r)[0]  # the position interface starts by holding q
        S[qc:qc + n] = np.clip(qa, self.robot.q_min, self.robot.q_max)
        S[S_HAVE_GOOD] = 1.0

    @property
    def interface(self) -> str:
        """"torque" (the output is ``tau``) or "position" (``q_cmd``, ``qd_cmd``)."""
        return self.params.interface

    def targets(self) -> tuple[Array, Array]:
        """The position interface's last joint targets (q_cmd rad, qd_cmd rad/s), copies."""
        qc, qdc, _ = _s_targets(self.n, self.r)
        return self.S[qc:qc + self.n].copy(), self.S[qdc:qdc + self.n].copy()

    def step(self, q: ArrayLike, qd: ArrayLike, p_ref: ArrayLike, R_ref: ArrayLike,
             V_ref: ArrayLike, A_ref: ArrayLike, F_a_E_O_hat: ArrayLike | None = None,
             ) -> Array:
        """One period; returns tau (N m; zero with the position interface, whose targets
        :meth:`targets` returns)."""
        n = self.n
        qa, qda = float_array("q", q, (n,)), float_array("qd", qd, (n,))
        X = self._X
        X[0:3] = float_array("p_ref", p_ref, (3,))
        R = np.asarray(R_ref, dtype=float)
        if R.shape != (3, 3):
            raise ValueError(f"R_ref: must have shape (3, 3), has shape {R.shape}")
        X[3:12] = R.ravel()
        X[12:18] = float_array("V_ref", V_ref, (6,))
        X[18:24] = float_array("A_ref", A_ref, (6,))
        use_F = F_a_E_O_hat is not None
        if F_a_E_O_hat is not None:
            self._F[:] = float_array("F_a_E_O_hat", F_a_E_O_hat, (6,))
        _step(self.P, self.S, self.robot.RW, self.robot.RI, qa, qda, X, self._F, use_F)
        tau = _s_blocks(n, self.r)[0]
        return self.S[tau:tau + n].copy()

    def status(self) -> ControllerStatus:
        n, S = self.n, self.S
        (tau, tcmd, tauh, dhat, _, _, _, qdref, qddc, _, _, e, _, _, _, _, _, _,
         _) = _s_blocks(n, self.r)

        def ro(o: int, k: int = n) -> Array:
            a = S[o:o + k].copy()
            a.setflags(write=False)
            return a

        return ControllerStatus(
            tau=ro(tau), tau_cmd=ro(tcmd), tau_handling=ro(tauh), d_hat=ro(dhat),
            qd_ref=ro(qdref), qdd_cmd=ro(qddc), task_error=ro(e, 6),
            manipulability=float(S[S_MANIP]), singular=bool(S[S_SINGULAR]),
            saturated=bool(S[S_SATURATED]), steps=int(S[S_STEPS]),
            singular_count=int(S[S_SING_COUNT]), saturation_count=int(S[S_SAT_COUNT]),
            nonfinite_count=int(S[S_NONFINITE_COUNT]), limit_count=int(S[S_LIMIT_COUNT]))


@njit(cache=True, error_model="numpy")
def _step(P, S, RW, RI, q, qd, X, F, use_F):
    """ModelFollowingController.step from Python: a non-finite input takes the fallback,
    otherwise the robot is evaluated at (q, qd) and the law runs."""
    n = int(P[P_N])
    ok = True
    for i in range(n):
        if not (math.isfinite(q[i]) and math.isfinite(qd[i])):
            ok = False
    for i in range(24):
        if not math.isfinite(X[i]):
            ok = False
    for i in range(6):
        if use_F and not math.isfinite(F[i]):
            ok = False
    if not ok:
        fallback_at_last_good(P, S, RW, RI, qd, 0)
        return
    RK.robot_eval(RI, RW, q, 0, qd, 0)
    command_step(P, S, RW, RI, q, 0, qd, 0, X, 0, 3, 12, 18, F, 0, use_F)


@njit(cache=True, error_model="numpy")
def gravity_hold(P, S, RW, RI, qd, qdo, rate):
    """The passivity observer's stop: the gravity torque at the last good configuration (the
    robot evaluated there at rest) minus ``rate`` (1/s) diag(M) qd, saturated; the position
    interface holds its last target at rest."""
    n, r = int(P[P_N]), int(P[P_R])
    blocks = _s_blocks(n, r)
    tau, tcmd, mdiag = blocks[0], blocks[1], blocks[10]
    if P[P_IFACE] != 0.0:
        qdc = _s_targets(n, r)[1]
        for k in range(n):
            S[qdc + k] = 0.0
            S[tau + k] = 0.0
        return
    have = S[S_HAVE_GOOD] != 0.0
    if have:
        RK.robot_eval(RI, RW, S, blocks[9], S, blocks[17])
    oC = RI[RK.I_C]
    for k in range(n):
        S[tcmd + k] = (RW[oC + k] if have else 0.0) - rate * S[mdiag + k] * qd[qdo + k]
    _saturate(P, S, _p_blocks(n, r)[0], tcmd, tau, n)


@njit(cache=True, error_model="numpy")
def fallback_at_last_good(P, S, RW, RI, qd, qdo):
    """controller_fallback, with the robot evaluated at rest at the last good configuration
    (its gravity torque is what "damp" holds)."""
    n, r = int(P[P_N]), int(P[P_R])
    blocks = _s_blocks(n, r)
    qd_ok = True
    for i in range(n):
        if not abs(qd[qdo + i]) <= MAX_ABS_QD:  # False for NaN
            qd_ok = False
    if S[S_HAVE_GOOD] != 0.0:
        RK.robot_eval(RI, RW, S, blocks[9], S, blocks[17])
    controller_fallback(P, S, RW, RI, qd, qdo, qd_ok)
