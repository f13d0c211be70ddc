"""Model-following controller: the robot's E follows the virtual internal model's reference.

The paper omits the design (its ref. [17]); docs/controller.md gives this one and its reasons.
Per control period (2 ms in the paper):

1. reference of E from the VIM, x_ref = (x_E, y_E, phi_E) with rates and accelerations;
2. analytic inverse kinematics q_ref (fixed elbow branch, continuous in time),
   qd_ref = J^-1 xd_ref, qdd_ref = J^-1 (xdd_ref - J_dot qd_ref), all at q_ref, with damped
   least squares on the shoulder/elbow sub-problem near det J = l1 l2 sin q2 = 0 (flagged);
3. computed torque with the nominal model (robot + held object):
   tau = M(q) (qdd_ref + Kd (qd_ref - qd) + Kp (q_ref - q)) + c(q, qd) + f(qd_ref),
   Kp = w_n^2, Kd = 2 zeta w_n, w_n = 2 pi bandwidth_hz;
4. optional handling-force compensation, tau -= J_E(q)^T (f_x, f_y, n_z) of the estimated
   operator wrench at E (in O);
5. optional disturbance cancellation, tau -= d_hat with d_hat from a joint-space disturbance
   observer in momentum form (no acceleration): M qdd + c = tau + d, so over one period
   d ~ (p_k - p_{k-1}) / dt - (tau + M_dot qd - c)_{k-1} with p = M(q) qd, and
   d_hat = Q(z) of that, Q the ZOH image of w_c / (s + w_c);
6. saturation to the torque limits and a non-finite-input guard.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import control as ct
import numpy as np

from odv import validation as v
from odv.control.scara import ScaraModel, ScaraParams
from odv.errors import ParameterError

__all__ = ["ControllerParams", "ModelFollowingController", "ControllerStatus"]


def _flag(key: str, value: object) -> bool:
    if not isinstance(value, bool | np.bool_):
        raise ParameterError(key, "must be true or false", value)
    return bool(value)


@dataclass(frozen=True)
class ControllerParams:
    """Parameters of :class:`ModelFollowingController` (SI units).

    ``robot``: the nominal model (default: robot.md's SCARA holding the paper's rod).
    ``bandwidth_hz``, ``damping_ratio``: the joint error dynamics e'' + 2 zeta w_n e' + w_n^2 e
    = 0 that computed torque produces with an exact model. ``elbow``: +1 keeps q2 >= 0 (the
    initial configuration q0 = (0, 1.2, 0.9)), -1 keeps q2 <= 0. ``friction_feedforward``:
    add the nominal friction at qd_ref, Coulomb sign smoothed by tanh(qd / friction_smoothing).
    ``singular_threshold``: |sin q2| below which damped least squares is used, with damping
    lambda = dls_damping_max sqrt(1 - (|sin q2| / threshold)^2) (m). ``dob_cutoff_hz``: cutoff of
    the observer's Q filter (the estimate is always computed and logged; it is subtracted only
    with ``disturbance_cancellation``). ``nan_policy``: on a non-finite q, qd or reference,
    "damp" commands -nan_damping * qd (zero torque if qd itself is not finite), "hold" repeats
    the last finite torque.
    """

    robot: ScaraParams = field(default_factory=ScaraParams.with_paper_rod)
    bandwidth_hz: float = 15.0
    damping_ratio: float = 1.0
    elbow: int = 1
    friction_feedforward: bool = True
    friction_smoothing: float = 0.05  # rad/s
    handling_force_compensation: bool = False
    disturbance_cancellation: bool = False
    dob_cutoff_hz: float = 20.0
    singular_threshold: float = 0.05
    dls_damping_max: float = 0.03  # m
    nan_policy: str = "damp"
    nan_damping: tuple[float, float, float] = (20.0, 5.0, 0.5)  # N m s/rad

    def __post_init__(self) -> None:
        s = object.__setattr__
        if not isinstance(self.robot, ScaraParams):
            raise ParameterError("robot", "must be ScaraParams", self.robot)
        s(self, "bandwidth_hz", v.positive("bandwidth_hz", self.bandwidth_hz, "Hz"))
        s(self, "damping_ratio", v.positive("damping_ratio", self.damping_ratio))
        e = v.integer("elbow", self.elbow)
        if e not in (-1, 1):
            raise ParameterError("elbow", "must be +1 (q2 >= 0) or -1 (q2 <= 0)", self.elbow)
        s(self, "elbow", e)
        s(self, "friction_feedforward", _flag("friction_feedforward", self.friction_feedforward))
        s(
            self,
            "friction_smoothing",
            v.positive("friction_smoothing", self.friction_smoothing, "rad/s"),
        )
        s(
            self,
            "handling_force_compensation",
            _flag("handling_force_compensation", self.handling_force_compensation),
        )
        s(
            self,
            "disturbance_cancellation",
            _flag("disturbance_cancellation", self.disturbance_cancellation),
        )
        s(self, "dob_cutoff_hz", v.positive("dob_cutoff_hz", self.dob_cutoff_hz, "Hz"))
        th = v.positive("singular_threshold", self.singular_threshold)
        if th >= 1.0:
            raise ParameterError("singular_threshold", "must be < 1 (it bounds |sin q2|)", th)
        s(self, "singular_threshold", th)
        s(self, "dls_damping_max", v.positive("dls_damping_max", self.dls_damping_max, "m"))
        s(self, "nan_policy", v.one_of("nan_policy", self.nan_policy, ("damp", "hold")))
        arr = v.finite_array("nan_damping", self.nan_damping, (3,))
        if np.any(arr < 0.0):
            raise ParameterError("nan_damping", "every entry must be >= 0", self.nan_damping)
        s(self, "nan_damping", (float(arr[0]), float(arr[1]), float(arr[2])))

    @property
    def kp(self) -> float:
        """Joint position gain w_n^2 (1/s^2)."""
        wn = 2.0 * math.pi * self.bandwidth_hz
        return wn * wn

    @property
    def kd(self) -> float:
        """Joint velocity gain 2 zeta w_n (1/s)."""
        return 2.0 * self.damping_ratio * 2.0 * math.pi * self.bandwidth_hz

    def error_dynamics(self) -> ct.TransferFunction:
        """E(s)/D(s) of the ideal computed-torque loop, 1 / (s^2 + Kd s + Kp) (per joint,
        for a unit acceleration disturbance); its poles are the designed closed-loop poles."""
        s = ct.tf("s")
        return 1 / (s**2 + self.kd * s + self.kp)


@dataclass(frozen=True)
class ControllerStatus:
    """Read-only snapshot of the controller's last step, for logs and tests."""

    q_ref: np.ndarray
    qd_ref: np.ndarray
    qdd_ref: np.ndarray
    tau_cmd: np.ndarray  # before saturation
    tau: np.ndarray  # applied (saturated)
    tau_handling: np.ndarray  # J_E^T F_hat (subtracted when enabled)
    d_hat: np.ndarray  # DOB estimate of the joint disturbance (subtracted when enabled)
    manipulability: float  # |sin q2_ref|
    singular: bool  # damped least squares was used this step
    unreachable: bool  # the reference was outside the workspace this step
    saturated: bool
    steps: int
    singular_count: int
    unreachable_count: int
    saturation_count: int
    nonfinite_count: int


class ModelFollowingController:
    """Joint-space computed-torque tracking of the VIM's reference for E.

    ``step(q, qd, x_ref, xd_ref, xdd_ref, F_a_E_O_hat) -> tau``: q, qd measured joint angles
    (rad) and rates (rad/s); x_ref = (x_E, y_E, phi_E) (m, m, rad) and its first and second
    time derivatives; F_a_E_O_hat the estimated operator wrench on the object moved to E,
    expressed in O, [f; n] (N, N m), used only by handling-force compensation (may be None
    then). Returns the joint torques (N m), saturated to the robot's limits.
    """

    def __init__(self, params: ControllerParams | None = None, dt: float = 0.002):
        self.params = params = params if params is not None else ControllerParams()
        self.dt = v.positive("dt", dt, "s")
        self.model = ScaraModel(params.robot)
        self._kp = params.kp
        self._kd = params.kd
        self._tau_max = params.robot.torque_limit
        # DOB filter Q(s) = w_c / (s + w_c), zero-order-hold image (1 - a) / (z - a).
        wc = 2.0 * math.pi * params.dob_cutoff_hz
        Qd = ct.c2d(ct.tf([wc], [1.0, wc]), self.dt, method="zoh")
        self._dob_a = float(-Qd.den[0][0][1] / Qd.den[0][0][0])
        # preallocated work arrays
        self._q_ref = np.zeros(3)
        self._qd_ref = np.zeros(3)
        self._qdd_ref = np.zeros(3)
        self._acc = np.zeros(3)
        self._M = np.zeros((3, 3))
        self._J = np.zeros((3, 3))
        self._c = np.zeros(3)
        self._f = np.zeros(3)
        self._mdq = np.zeros(3)
        self._p = np.zeros(3)
        self._p_prev = np.zeros(3)
        self._u_prev = np.zeros(3)
        self._d_hat = np.zeros(3)
        self._tau_h = np.zeros(3)
        self._tau_cmd = np.zeros(3)
        self._tau = np.zeros(3)
        self.reset()

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        """Forget all state: references, observer, counters, last torque."""
        for a in (self._q_ref, self._qd_ref, self._qdd_ref, self._d_hat, self._tau_h):
            a.fill(0.0)
        self._tau_cmd.fill(0.0)
        self._tau.fill(0.0)
        self._p_prev.fill(0.0)
        self._u_prev.fill(0.0)
        self._have_ref = False
        self._dob_primed = False
        self._manip = 1.0
        self._singular = False
        self._unreachable = False
        self._saturated = False
        self.steps = 0
        self.singular_count = 0
        self.unreachable_count = 0
        self.saturation_count = 0
        self.nonfinite_count = 0

    @property
    def d_hat(self) -> np.ndarray:
        return self._d_hat.copy()

    def status(self) -> ControllerStatus:
        def ro(a: np.ndarray) -> np.ndarray:
            b = a.copy()
            b.setflags(write=False)
            return b

        return ControllerStatus(
            q_ref=ro(self._q_ref),
            qd_ref=ro(self._qd_ref),
            qdd_ref=ro(self._qdd_ref),
            tau_cmd=ro(self._tau_cmd),
            tau=ro(self._tau),
            tau_handling=ro(self._tau_h),
            d_hat=ro(self._d_hat),
            manipulability=self._manip,
            singular=self._singular,
            unreachable=self._unreachable,
            saturated=self._saturated,
            steps=self.steps,
            singular_count=self.singular_count,
            unreachable_count=self.unreachable_count,
            saturation_count=self.saturation_count,
            nonfinite_count=self.nonfinite_count,
        )

    # ------------------------------------------------------------------ hot path
    def step(self, q, qd, x_ref, xd_ref, xdd_ref, F_a_E_O_hat=None, out=None) -> np.ndarray:
        """One control period; returns tau (N m) as a new array, or written into ``out``."""
        p = self.params
        m = self.model
        self.steps += 1
        tau = self._tau
        if not (
            _finite3(q)
            and _finite3(qd)
            and _finite3(x_ref)
            and _finite3(xd_ref)
            and _finite3(xdd_ref)
        ):
            self.nonfinite_count += 1
            self._fallback(qd)
            return _emit(tau, out)

        # 2. inverse kinematics, continuous in time (nearest 2 pi branch of q1, q3)
        q_ref = self._q_ref
        ok = m.ik_into(q_ref, x_ref[0], x_ref[1], x_ref[2], p.elbow, q_ref if self._have_ref else q)
        self._have_ref = True
        self._unreachable = not ok
        if not ok:
            self.unreachable_count += 1
        s2 = abs(math.sin(q_ref[1]))
        self._manip = s2
        lam = 0.0
        th = p.singular_threshold
        self._singular = s2 < th
        if self._singular:
            r = s2 / th
            lam = p.dls_damping_max * math.sqrt(1.0 - r * r)
            self.singular_count += 1
        qd_ref = self._qd_ref
        m.solve_rates(q_ref, xd_ref, qd_ref, lam)  # qd_ref = J^-1 xd_ref
        acc = m.jdot_qd(q_ref, qd_ref, self._acc)
        acc[0] = xdd_ref[0] - acc[0]
        acc[1] = xdd_ref[1] - acc[1]
        acc[2] = xdd_ref[2] - acc[2]
        qdd_ref = self._qdd_ref
        m.solve_rates(q_ref, acc, qdd_ref, lam)  # qdd_ref = J^-1 (xdd_ref - J_dot qd_ref)

        # 3. computed torque with the nominal model
        M = m.mass_matrix(q, self._M)
        c = m.coriolis(q, qd, self._c)
        kp, kd = self._kp, self._kd
        a0 = qdd_ref[0] + kd * (qd_ref[0] - qd[0]) + kp * (q_ref[0] - q[0])
        a1 = qdd_ref[1] + kd * (qd_ref[1] - qd[1]) + kp * (q_ref[1] - q[1])
        a2 = qdd_ref[2] + kd * (qd_ref[2] - qd[2]) + kp * (q_ref[2] - q[2])
        tc = self._tau_cmd
        tc[0] = M[0, 0] * a0 + M[0, 1] * a1 + M[0, 2] * a2 + c[0]
        tc[1] = M[1, 0] * a0 + M[1, 1] * a1 + M[1, 2] * a2 + c[1]
        tc[2] = M[2, 0] * a0 + M[2, 1] * a1 + M[2, 2] * a2 + c[2]
        f = self._f
        if p.friction_feedforward:
            m.friction(qd_ref, f, p.friction_smoothing)
            tc[0] += f[0]
            tc[1] += f[1]
            tc[2] += f[2]
        else:
            f.fill(0.0)

        # 4. handling-force compensation: the operator's wrench acts on the robot through E
        th_ = self._tau_h
        if F_a_E_O_hat is not None and _finite6(F_a_E_O_hat):
            J = m.jacobian_E(q, self._J)
            fx, fy, nz = F_a_E_O_hat[0], F_a_E_O_hat[1], F_a_E_O_hat[5]
            th_[0] = J[0, 0] * fx + J[1, 0] * fy + nz
            th_[1] = J[0, 1] * fx + J[1, 1] * fy + nz
            th_[2] = J[0, 2] * fx + J[1, 2] * fy + nz
        else:
            if p.handling_force_compensation and F_a_E_O_hat is not None:
                self.nonfinite_count += 1  # estimate unusable: compensation skipped
            th_.fill(0.0)
        if p.handling_force_compensation:
            tc -= th_

        # 5. disturbance observer (momentum form): M qdd + c = tau + d
        mom = self._p
        mom[0] = M[0, 0] * qd[0] + M[0, 1] * qd[1] + M[0, 2] * qd[2]
        mom[1] = M[1, 0] * qd[0] + M[1, 1] * qd[1] + M[1, 2] * qd[2]
        mom[2] = M[2, 0] * qd[0] + M[2, 1] * qd[1] + M[2, 2] * qd[2]
        dh = self._d_hat
        if self._dob_primed:
            a = self._dob_a
            b = 1.0 - a
            inv_dt = 1.0 / self.dt
            for i in range(3):
                d_raw = (mom[i] - self._p_prev[i]) * inv_dt - self._u_prev[i]
                dh[i] = a * dh[i] + b * d_raw
        if p.disturbance_cancellation:
            tc -= dh

        # 6. saturation
        sat = False
        for i in range(3):
            lim = self._tau_max[i]
            t = tc[i]
            if t > lim:
                t, sat = lim, True
            elif t < -lim:
                t, sat = -lim, True
            tau[i] = t
        self._saturated = sat
        if sat:
            self.saturation_count += 1

        # observer memory: what the nominal model says drives the momentum over the coming
        # period. The compensations (friction feed-forward, -J^T F_hat) are taken out of the
        # applied torque so that d_hat is what they leave unexplained, not counted twice.
        mdq = m.mdot_qd(q, qd, self._mdq)
        hfc = p.handling_force_compensation
        for i in range(3):
            self._p_prev[i] = mom[i]
            u = tau[i] - f[i] + mdq[i] - c[i]
            if hfc:
                u += th_[i]
            self._u_prev[i] = u
        self._dob_primed = True
        return _emit(tau, out)

    def _fallback(self, qd) -> None:
        tau = self._tau
        self._dob_primed = False  # the observer cannot difference across a gap
        if self.params.nan_policy == "hold":
            return  # tau still holds the last finite torque
        if _finite3(qd):
            for i in range(3):
                lim = self._tau_max[i]
                t = -self.params.nan_damping[i] * qd[i]
                tau[i] = min(lim, max(-lim, t))
        else:
            tau.fill(0.0)
        self._tau_cmd[:] = tau


def _finite3(x) -> bool:
    try:
        return math.isfinite(x[0]) and math.isfinite(x[1]) and math.isfinite(x[2])
    except (TypeError, IndexError):
        return False


def _finite6(x) -> bool:
    try:
        return _finite3(x) and math.isfinite(x[3]) and math.isfinite(x[4]) and math.isfinite(x[5])
    except (TypeError, IndexError):
        return False


def _emit(tau: np.ndarray, out) -> np.ndarray:
    if out is None:
        return tau.copy()
    out[0], out[1], out[2] = tau[0], tau[1], tau[2]
    return out
