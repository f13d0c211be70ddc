"""Run-time supervisor of the control cycle: detect faults, stop safely, recover without a jump.

The supervisor works for any arm (n joints) on the 6-D reference of E that the control cycle
(:class:`odv.cycle.ControlCycle`) produces; :class:`odv.safety.SupervisedControlCycle` runs
the cycle's stages with these checks between them:

* before the cycle, the inputs: the F/T reading (non-finite, saturated = at
  ``saturation_fraction`` of ``ft_range``, stale = no new sample for ``stale_cycles`` cycles,
  delay spike = sample older than ``max_sample_age``) and the joints (finite, position inside
  the robot model's limits less ``joint_margin``, speed below ``max_joint_speed`` and the
  robot model's joint speed limits where it has them); a value the
  cycle itself would refuse (odv.cycle.MAX_ABS_*) is always a fault;
* between the virtual model (VIM) and the controller, what they produced: the estimated
  operator wrench, the reference speed and acceleration of the object's points (E, H, B and
  the rod's far end in the simulated runs; ISO 10218 collaborative reduced speed, 250 mm/s), E's
  tracking error and the VIM's energy balance (passivity residual, below), so a bad reference
  never reaches the motors, and the passivity observer's stop request (odv.control.passivity,
  fault "passivity": the loop generated energy at the operator's hand port);
* after the controller, consecutive saturated torque commands.

Points of the object (offsets r from E, in E): with E's reference pose (p, R), twist [v; w]
and acceleration [a; dw] in O, r_O = R r, v_P = v + w x r_O, a_P = a + dw x r_O + w x (w x r_O).

Passivity residual of the VIM (a sign of numerical or loop instability): the VIM is a rigid
body with springs and dampers about a fixed C, so its energy E obeys dE/dt = F_Ga . V_G - P_d
with P_d >= 0. The residual r_k = E_k - E_0 - sum_j F_j . (V_j + V_{j+1}) dt / 2 therefore never
grows in exact arithmetic; a growth of r above its running minimum by more than
``energy_margin`` (J) is a fault.

Reaction (any fault): safe stop, a 6-D reference of E. From E's pose and twist (the last good
reference, or the measured state when the reference is suspect or off by more than
``max_tracking_error``) the twist decelerates at constant rate to rest, the linear velocity
at no more than ``stop_accel`` and the angular velocity (about its fixed axis) at no more than
``stop_angular_accel``, both reaching zero together; the pose is then held (the controller's
critically damped error dynamics hold it, handling-force compensation off). A robot with joint
deceleration limits (``stop_joint_accel``, ``stop_joint_jerk``, by default its model file's
datasheet limits: odv.robot.model.RobotModel.stop_joint_accel) stops in joint space instead:
every joint's speed qd0 at the fault is scaled by one profile k(s) from 1 to 0 (the arm stops
along its path, the null space of a redundant arm included), |qd0_i k'| within the
deceleration limit and |qd0_i k''| within the jerk limit of every joint, the shortest such
profile (k'' = -J, then k' = -A, then k'' = +J; A = min_i a_i / |qd0_i|, J = min_i j_i /
|qd0_i|; T = 1/A + A/J, or 2/sqrt(J) when A^2 > J); the joints are then held at where the
profile ends (computed torque on the joint error with the controller's gains). The VIM is
frozen. When the robot cannot follow a reference (torque saturation, tracking error) the stop
is damped instead: gravity compensation minus ``stop_damping`` M_ii(q) qd_i. The passivity
observer's stop is damped too, at its own ``stop_damping`` (what the unsupervised cycle does;
following a reference with the controller's gains could feed the mode that generated the
energy), and it latches: the observer's request is final, as in the unsupervised cycle. When every
condition has been clear for ``recovery_time`` s with the reference at rest, the VIM is
re-synchronised to the real object's pose and twist (and, with ``recentre_on_recovery``, its
compliance centre C moved to that pose so that no spring force appears), and normal operation
resumes with the estimated operator wrench faded in over ``recovery_ramp`` s. More than
``max_recoveries`` recoveries within ``recovery_window`` s latch the stop. Every transition is
logged with time, cause and value in :attr:`Supervisor.events`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numba import njit
from numpy.typing import ArrayLike

from odv import validation as val
from odv.errors import ParameterError

#: Fault codes, one bit each in the mask returned by the checks.
FAULTS = (
    "ft_nonfinite",
    "ft_saturated",
    "ft_stale",
    "ft_delay",
    "operator_wrench",
    "ref_speed",
    "ref_accel",
    "tracking",
    "joint_position",
    "joint_velocity",
    "joint_torque",
    "vim_energy",
    "params_rejected",
    "passivity",
)
BIT = {name: 1 << i for i, name in enumerate(FAULTS)}

#: Faults after which the stop is damped: the robot cannot follow a reference, or the loop
#: generates energy at the hand port (gravity compensation and damping are passive).
DAMPED_STOP = BIT["joint_torque"] | BIT["tracking"] | BIT["passivity"]

#: Supervisor modes.
NORMAL, STOPPING, HOLDING, LATCHED = "normal", "stopping", "holding", "latched"

_MINI45_RANGE = (290.0, 290.0, 580.0, 10.0, 10.0, 10.0)

#: the values the control cycle refuses (odv.cycle.MAX_ABS_Q, MAX_ABS_QD, MAX_ABS_WRENCH);
#: repeated here so that this module imports without the compiled cycle (a test checks them)
MAX_ABS_Q, MAX_ABS_QD, MAX_ABS_WRENCH = 100.0, 100.0, 1.0e5

#: the layout of a reference of E (as odv.cycle.ControlCycle.control takes it): p 0:3,
#: R row-major 3:12, twist [v; w] 12:18, acceleration [a; dw] 18:24, all in O
X_P, X_R, X_V, X_A, X_SIZE = 0, 3, 12, 18, 24


def _scalar_or_list(key: str, value: Any, unit: str, allow_zero: bool) -> float | tuple:
    """A number, or a non-empty list of numbers (one per joint), each > 0 (or >= 0)."""
    rule = ">= 0" if allow_zero else "> 0"
    if np.ndim(value) == 0:
        x = val.finite(key, value)
        if x < 0.0 or (x == 0.0 and not allow_zero):
            raise ParameterError(key, f"must be {rule} {unit}".rstrip(), value)
        return x
    arr = val.finite_array(key, value)
    if arr.ndim != 1 or arr.size == 0:
        raise ParameterError(key, f"must be a number or a list of one per joint {unit}"
                             .rstrip(), value)
    if np.any(arr < 0.0) or (not allow_zero and np.any(arr == 0.0)):
        raise ParameterError(key, f"every entry must be {rule} {unit}".rstrip(), value)
    return tuple(float(x) for x in arr)


def per_joint(key: str, value: float | tuple, n: int) -> np.ndarray:
    """``value`` (a number or one per joint) as n values; a list of another length is a
    ParameterError naming ``key``."""
    if isinstance(value, tuple):
        if len(value) != n:
            raise ParameterError(key, f"must have one value per joint ({n} joints)", list(value))
        return np.array(value, dtype=float)
    return np.full(n, float(value))


@dataclass(frozen=True)
class SupervisorParams:
    """Limits and reactions of :class:`Supervisor` (SI units), for any arm.

    ft_range: the F/T sensor's range per axis [N, N m] (inf allowed); a reading at or above
        ``saturation_fraction`` of it is "saturated". stale_cycles: cycles without a new sample
        (counter unchanged, or the reading identical bit for bit) before "stale".
        max_sample_age: age of the sample [s] (control time minus its time stamp) above which
        it is a delay spike. max_operator_force / max_operator_torque: |f|, |n| of the
        estimated operator wrench at B. max_point_speed / max_point_accel: reference speed and
        acceleration of the object's points [m/s, m/s^2]. max_tracking_error: |E's reference
        minus measured position| [m]. joint_range: ``None`` (default) takes the joint limits
        of the robot model; else one symmetric +- limit per joint [rad]. joint_margin [rad]
        inside the limits. max_joint_speed [rad/s]: a number for every joint or one per joint
        (the robot model's own limits, where it has them, apply too: the lower of the two).
        saturation_cycles: consecutive saturated torque commands before "joint_torque".
        stop_damping [1/s]: the damped stop's rate, tau_i = g_i(q) - stop_damping_i M_ii(q)
        qd_i (scale-free: the same number suits any arm; a number or one per joint).
        energy_margin: allowed growth of the VIM's passivity residual [J]. stop_accel [m/s^2],
        stop_angular_accel [rad/s^2]: the safe stop's deceleration of E (the Cartesian stop).
        stop_joint_accel [rad/s^2], stop_joint_jerk [rad/s^3]: a number or one per joint; the
        joint-space stop's limits (module doc); None: the robot model's (its file's datasheet
        limits), and the Cartesian stop for a model without them. recovery_time [s].
        recovery_ramp [s]: after a recovery the estimated operator wrench is faded into the
        VIM linearly over this time (the operator may still be pushing: a step would jolt the
        restarted VIM). recentre_on_recovery: move C to the re-synchronised pose.
        max_recoveries within recovery_window [s] before latching. points_E: the object's
        points whose reference speed is limited, offsets from E in E [m], (x, y) or
        (x, y, z) each (default: E alone; the simulated runs give the scenario's object's
        points, odv.experiments.supervised_run: the paper's rod E, H, B and its far end).
    """

    enabled: bool = True
    ft_range: Any = _MINI45_RANGE
    saturation_fraction: float = 0.98
    stale_cycles: int = 10
    max_sample_age: float = 0.010
    max_operator_force: float = 100.0
    max_operator_torque: float = 15.0
    max_point_speed: float = 0.25
    max_point_accel: float = 5.0
    max_tracking_error: float = 0.02
    joint_range: Any = None
    joint_margin: float = 0.05
    max_joint_speed: Any = 4.0
    saturation_cycles: int = 5
    stop_damping: Any = 10.0
    energy_margin: float = 1.0
    stop_accel: float = 2.0
    stop_angular_accel: float = 10.0
    stop_joint_accel: Any = None
    stop_joint_jerk: Any = None
    recovery_time: float = 0.2
    recovery_ramp: float = 0.5
    recentre_on_recovery: bool = True
    max_recoveries: int = 5
    recovery_window: float = 10.0
    points_E: Any = field(default=None)

    def __post_init__(self) -> None:
        s = object.__setattr__
        for name in ("enabled", "recentre_on_recovery"):
            if not isinstance(getattr(self, name), bool):
                raise ParameterError(name, "must be true or false", getattr(self, name))
        rng = np.array(self.ft_range, dtype=float) if np.ndim(self.ft_range) else None
        if rng is None or rng.shape != (6,) or np.any(np.isnan(rng)) or np.any(rng <= 0.0):
            raise ParameterError("ft_range", "must be 6 values > 0 (inf = none)", self.ft_range)
        s(self, "ft_range", tuple(float(x) for x in rng))
        f = val.positive("saturation_fraction", self.saturation_fraction)
        if f > 1.0:
            raise ParameterError("saturation_fraction", "must be <= 1", self.saturation_fraction)
        s(self, "saturation_fraction", f)
        s(self, "stale_cycles", val.integer("stale_cycles", self.stale_cycles, 2))
        for name, unit in (
            ("max_sample_age", "s"), ("max_operator_force", "N"), ("max_operator_torque", "N m"),
            ("max_point_speed", "m/s"), ("max_point_accel", "m/s^2"),
            ("max_tracking_error", "m"), ("energy_margin", "J"), ("stop_accel", "m/s^2"),
            ("stop_angular_accel", "rad/s^2"), ("recovery_time", "s"), ("recovery_ramp", "s"),
            ("recovery_window", "s"),
        ):
            s(self, name, val.positive(name, getattr(self, name), unit))
        s(self, "joint_margin", val.nonnegative("joint_margin", self.joint_margin, "rad"))
        if self.joint_range is not None:
            jr = _scalar_or_list("joint_range", self.joint_range, "rad", allow_zero=False)
            if not isinstance(jr, tuple):
                raise ParameterError("joint_range", "must be a list of one +- limit per joint "
                                     "[rad] (or absent: the robot model's limits)",
                                     self.joint_range)
            if self.joint_margin >= min(jr):
                raise ParameterError("joint_margin", "must be smaller than every joint_range",
                                     self.joint_margin)
            s(self, "joint_range", jr)
        s(self, "max_joint_speed",
          _scalar_or_list("max_joint_speed", self.max_joint_speed, "rad/s", allow_zero=False))
        s(self, "saturation_cycles", val.integer("saturation_cycles", self.saturation_cycles, 1))
        s(self, "stop_damping",
          _scalar_or_list("stop_damping", self.stop_damping, "1/s", allow_zero=True))
        for name, unit in (("stop_joint_accel", "rad/s^2"), ("stop_joint_jerk", "rad/s^3")):
            if getattr(self, name) is not None:
                s(self, name, _scalar_or_list(name, getattr(self, name), unit, allow_zero=False))
        if self.stop_joint_jerk is not None and self.stop_joint_accel is None:
            raise ParameterError("stop_joint_jerk", "needs stop_joint_accel", self.stop_joint_jerk)
        s(self, "max_recoveries", val.integer("max_recoveries", self.max_recoveries, 0))
        if self.points_E is not None:
            pts = val.finite_array("points_E", self.points_E)
            if pts.ndim != 2 or pts.shape[1] not in (2, 3) or pts.shape[0] == 0:
                raise ParameterError("points_E", "must be a list of (x, y) or (x, y, z) offsets "
                                     "from E in E [m]", self.points_E)
            if pts.shape[1] == 2:
                pts = np.hstack([pts, np.zeros((pts.shape[0], 1))])
            s(self, "points_E", tuple(tuple(map(float, p)) for p in pts))

    def replace(self, **changes: Any) -> SupervisorParams:
        return dataclasses.replace(self, **changes)

    def check_joints(self, n: int) -> None:
        """The per-joint fields (``joint_range``, ``max_joint_speed``, ``stop_damping``) fit
        an arm of n joints (ParameterError naming the field otherwise); a scenario can check
        this when it loads, the :class:`Supervisor` does when it is built."""
        for key in ("joint_range", "max_joint_speed", "stop_damping", "stop_joint_accel",
                    "stop_joint_jerk"):
            value = getattr(self, key)
            if value is not None:
                per_joint(key, value, n)


@dataclass
class FaultEvent:
    """One supervisor transition: ``kind`` is "fault", "stop" (a planned stop: ``cause`` says
    why), "recovered", "latched" or "rejected"; ``value``: a stop's duration (s)."""

    time: float
    kind: str
    cause: str
    value: float = math.nan
    mode: str = ""


# ---------------------------------------------------------------- compiled checks
@njit(cache=True)
def _input_mask(F, q, qd, sat, lo, hi, qdlim, b_nonfinite, b_sat, b_pos, b_vel):
    """The F/T and joint checks of one sample (bits given by the caller)."""
    mask = 0
    finite = True
    for i in range(6):
        if not math.isfinite(F[i]):
            finite = False
    if not finite:
        mask |= b_nonfinite
    else:
        for i in range(6):
            if abs(F[i]) >= sat[i]:
                mask |= b_sat
    for i in range(q.shape[0]):
        if not (q[i] >= lo[i] and q[i] <= hi[i]):  # False for NaN
            mask |= b_pos
        if not abs(qd[i]) <= qdlim[i]:
            if math.isfinite(qd[i]):
                mask |= b_vel
            else:
                mask |= b_pos
    return mask


@njit(cache=True)
def _same_and_copy(F, last):
    """Whether F equals ``last`` bit for bit (NaN never does); then last <- F."""
    same = True
    for i in range(6):
        if not F[i] == last[i]:
            same = False
        last[i] = F[i]
    return same


@njit(cache=True)
def reference_numbers(X, pts, p_meas, F, out):
    """For the reference X of E (module layout): out = [finite (1/0), largest point speed,
    largest point acceleration, |p_ref - p_meas|, |f|, |n|] with F the operator wrench."""
    ok = True
    for i in range(24):
        if not math.isfinite(X[i]):
            ok = False
    for i in range(6):
        if not math.isfinite(F[i]):
            ok = False
    out[0] = 1.0 if ok else 0.0
    v0, v1, v2, w0, w1, w2 = X[12], X[13], X[14], X[15], X[16], X[17]
    a0, a1, a2, d0, d1, d2 = X[18], X[19], X[20], X[21], X[22], X[23]
    vmax, amax = 0.0, 0.0
    for k in range(pts.shape[0]):
        x, y, z = pts[k, 0], pts[k, 1], pts[k, 2]
        r0 = X[3] * x + X[4] * y + X[5] * z
        r1 = X[6] * x + X[7] * y + X[8] * z
        r2 = X[9] * x + X[10] * y + X[11] * z
        c0, c1, c2 = w1 * r2 - w2 * r1, w2 * r0 - w0 * r2, w0 * r1 - w1 * r0  # w x r
        s0, s1, s2 = v0 + c0, v1 + c1, v2 + c2
        vmax = max(vmax, s0 * s0 + s1 * s1 + s2 * s2)
        e0 = a0 + (d1 * r2 - d2 * r1) + (w1 * c2 - w2 * c1)
        e1 = a1 + (d2 * r0 - d0 * r2) + (w2 * c0 - w0 * c2)
        e2 = a2 + (d0 * r1 - d1 * r0) + (w0 * c1 - w1 * c0)
        amax = max(amax, e0 * e0 + e1 * e1 + e2 * e2)
    out[1], out[2] = math.sqrt(vmax), math.sqrt(amax)
    t0, t1, t2 = X[0] - p_meas[0], X[1] - p_meas[1], X[2] - p_meas[2]
    out[3] = math.sqrt(t0 * t0 + t1 * t1 + t2 * t2)
    out[4] = math.sqrt(F[0] * F[0] + F[1] * F[1] + F[2] * F[2])
    out[5] = math.sqrt(F[3] * F[3] + F[4] * F[4] + F[5] * F[5])


@njit(cache=True)
def stop_reference(X, S0, T, s):
    """The safe stop's reference at time s after its start into X (module layout).

    S0: p0 (0:3), R0 row-major (3:12), twist [v0; w0] (12:18) at the start; T: the time to
    rest. v(s) = v0 (1 - s/T), w(s) = w0 (1 - s/T) about the fixed axis w0/|w0|, so
    p = p0 + v0 (s - s^2 / 2T) and R = exp(|w0| (s - s^2 / 2T) u) R0; held from s = T on.
    """
    moving = T > 0.0 and s < T
    if T > 0.0:
        se = min(s, T)
        g = se - se * se / (2.0 * T)  # integral of (1 - s/T)
        k = 1.0 - se / T
    else:
        g, k = 0.0, 0.0
    for i in range(3):
        X[i] = S0[i] + S0[12 + i] * g
    w0, w1, w2 = S0[15], S0[16], S0[17]
    wn = math.sqrt(w0 * w0 + w1 * w1 + w2 * w2)
    th = wn * g
    if th > 0.0:
        u0, u1, u2 = w0 / wn, w1 / wn, w2 / wn
        sn, c1 = math.sin(th), 1.0 - math.cos(th)
        # Rodrigues: E = I + sin K + (1 - cos) K^2, K = [u]x
        E00 = 1.0 - c1 * (u1 * u1 + u2 * u2)
        E11 = 1.0 - c1 * (u0 * u0 + u2 * u2)
        E22 = 1.0 - c1 * (u0 * u0 + u1 * u1)
        E01, E10 = c1 * u0 * u1 - sn * u2, c1 * u0 * u1 + sn * u2
        E02, E20 = c1 * u0 * u2 + sn * u1, c1 * u0 * u2 - sn * u1
        E12, E21 = c1 * u1 * u2 - sn * u0, c1 * u1 * u2 + sn * u0
        for j in range(3):
            a, b, c = S0[3 + j], S0[6 + j], S0[9 + j]
            X[3 + j] = E00 * a + E01 * b + E02 * c
            X[6 + j] = E10 * a + E11 * b + E12 * c
            X[9 + j] = E20 * a + E21 * b + E22 * c
    else:
        for i in range(9):
            X[3 + i] = S0[3 + i]
    for i in range(6):
        X[12 + i] = S0[12 + i] * k if moving else 0.0
        X[18 + i] = -S0[12 + i] / T if moving else 0.0


class Supervisor:
    """Fault detection and the safe-stop state machine (see the module docstring).

    ``q_min``, ``q_max``: the robot's joint limits (rad; +-inf where unlimited), n entries;
    the per-joint parameters are checked against n (ParameterError naming the field).
    ``joint_accel``, ``joint_jerk``: the robot's own stop limits (its model's, n each, or
    None), used unless the parameters give them; with either, the stop is in joint space
    (:attr:`joint_stop`, :meth:`stop_scale`).
    ``check_inputs(...)`` and ``check_reference(...)`` return a mask of :data:`BIT` flags;
    :meth:`step` records the cycle's time. The stop reference of E is :attr:`X_stop` (the
    layout of :data:`X_SIZE`: p, R, twist, acceleration in O).
    """

    def __init__(self, params: SupervisorParams, dt: float, q_min: ArrayLike,
                 q_max: ArrayLike, joint_accel: ArrayLike | None = None,
                 joint_jerk: ArrayLike | None = None,
                 qd_max: ArrayLike | None = None) -> None:
        if not isinstance(params, SupervisorParams):
            raise ParameterError("params", "must be SupervisorParams", type(params).__name__)
        self.params = p = params
        self.dt = val.positive("dt", dt, "s")
        lo = np.array(q_min, dtype=float).ravel()
        hi = np.array(q_max, dtype=float).ravel()
        if lo.shape != hi.shape or lo.size == 0 or np.any(np.isnan(lo)) or \
                np.any(np.isnan(hi)) or np.any(lo >= hi):
            raise ParameterError("q_min, q_max", "must be the joint limits, q_min < q_max",
                                 (list(lo), list(hi)))
        self.n = n = lo.size
        p.check_joints(n)
        if p.joint_range is not None:
            jr = per_joint("joint_range", p.joint_range, n)
            lo, hi = -jr, jr
        span = hi - lo
        bad = np.flatnonzero(np.isfinite(span) & (2.0 * p.joint_margin >= span))
        if bad.size:
            raise ParameterError("joint_margin", f"must be smaller than half of every joint's "
                                 f"range (joint {int(bad[0])}: {span[bad[0]]:g} rad)",
                                 p.joint_margin)
        self._lo = np.maximum(lo + p.joint_margin, -MAX_ABS_Q)
        self._hi = np.minimum(hi - p.joint_margin, MAX_ABS_Q)
        #: the joint speed limits (rad/s), n values: max_joint_speed, and the robot's own
        #: (``qd_max``, its model file's) where they are lower
        self.qd_limit = np.minimum(per_joint("max_joint_speed", p.max_joint_speed, n),
                                   MAX_ABS_QD)
        if qd_max is not None:
            self.qd_limit = np.minimum(self.qd_limit,
                                       np.array(qd_max, dtype=float).reshape(n))
        self.stop_damping = per_joint("stop_damping", p.stop_damping, n)
        #: the joint stop's limits (n each; None: the Cartesian stop)
        self.joint_accel: np.ndarray | None = None
        self.joint_jerk = np.full(n, math.inf)
        if p.stop_joint_accel is not None:
            self.joint_accel = per_joint("stop_joint_accel", p.stop_joint_accel, n)
            if p.stop_joint_jerk is not None:
                self.joint_jerk = per_joint("stop_joint_jerk", p.stop_joint_jerk, n)
        elif joint_accel is not None:
            self.joint_accel = np.array(joint_accel, dtype=float).reshape(n)
            if joint_jerk is not None:
                self.joint_jerk = np.array(joint_jerk, dtype=float).reshape(n)
        self._profile = (0.0, 0.0, 0.0, 0.0)  # the joint stop's A, J, ramp and cruise times
        if np.any(self.stop_damping * self.dt >= 2.0):
            raise ParameterError("stop_damping", f"must be below 2/dt = {2.0 / self.dt:g} 1/s "
                                 "(a stable discrete damping)", p.stop_damping)
        self._sat = np.minimum(np.array(p.ft_range) * p.saturation_fraction, MAX_ABS_WRENCH)
        pts = p.points_E if p.points_E is not None else ((0.0, 0.0, 0.0),)  # E alone
        self._pts = np.ascontiguousarray(pts, dtype=float).reshape(-1, 3)  # (m, 3) in E
        self._ref = np.zeros(6)
        self._last_F = np.zeros(6)
        self.X_stop = np.zeros(X_SIZE)
        self._S0 = np.zeros(18)
        self.events: list[FaultEvent] = []
        self.reset()

    def reset(self) -> None:
        self.mode = NORMAL
        self.active = 0  # mask of this cycle
        self.latched_mask = 0  # what caused the current stop (or-ed over it)
        self.fault_counts = {name: 0 for name in FAULTS}
        self.events.clear()
        self.t = 0.0
        self._same = 0
        self._last_seq: int | None = None
        self._seq_same = 0
        self._have_F = False
        self._sat_run = 0
        self._clear_time = 0.0
        self._stop_t = 0.0
        self._stop_T = 0.0
        self._recoveries: list[float] = []
        self._r_min = 0.0
        self.max_point_speed = 0.0  # seen in normal operation, for reports
        self.max_point_accel = 0.0
        self.max_energy_growth = 0.0

    # ------------------------------------------------------------------ views of the stop
    @property
    def p_stop(self) -> np.ndarray:
        return self.X_stop[X_P:X_R]

    @property
    def R_stop(self) -> np.ndarray:
        return self.X_stop[X_R:X_V].reshape(3, 3)

    @property
    def V_stop(self) -> np.ndarray:
        return self.X_stop[X_V:X_A]

    @property
    def A_stop(self) -> np.ndarray:
        return self.X_stop[X_A:X_SIZE]

    # ------------------------------------------------------------------ checks
    def check_inputs(self, F_m_E: np.ndarray, q: np.ndarray, qd: np.ndarray,
                     seq: int | None = None, stamp: float | None = None) -> int:
        """Checks on the sensor reading and the joints (float64 arrays of 6, n, n)."""
        p = self.params
        mask = int(_input_mask(F_m_E, q, qd, self._sat, self._lo, self._hi, self.qd_limit,
                               BIT["ft_nonfinite"], BIT["ft_saturated"], BIT["joint_position"],
                               BIT["joint_velocity"]))
        # stale: a sample counter if given, else the reading identical bit for bit
        if seq is not None:
            if not isinstance(seq, int | np.integer):  # NaN never equals itself: never stale
                raise ValueError(f"seq: must be an integer sample counter or None, is {seq!r}")
            self._seq_same = self._seq_same + 1 if seq == self._last_seq else 0
            self._last_seq = seq
            same = self._seq_same
        else:
            if _same_and_copy(F_m_E, self._last_F) and self._have_F:
                self._same += 1
            else:
                self._same = 0
            self._have_F = True
            same = self._same
        if same >= p.stale_cycles:
            mask |= BIT["ft_stale"]
        if stamp is not None and not self.t - stamp <= p.max_sample_age:
            mask |= BIT["ft_delay"]
        return mask

    def check_operator(self, F_Ba_B_hat: np.ndarray) -> int:
        """The operator-wrench check alone (while stopped)."""
        p = self.params
        f, n = F_Ba_B_hat[:3], F_Ba_B_hat[3:]
        fn = math.sqrt(float(f[0] * f[0] + f[1] * f[1] + f[2] * f[2]))
        nn = math.sqrt(float(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]))
        return BIT["operator_wrench"] if not (fn <= p.max_operator_force
                                              and nn <= p.max_operator_torque) else 0

    def check_reference(self, X: np.ndarray, p_OE_meas: np.ndarray, F_Ba_B_hat: np.ndarray,
                        energy_residual: float) -> int:
        """Checks on what the observer and the VIM produced (X: E's reference, module
        layout), before the controller uses it."""
        p = self.params
        r = self._ref
        reference_numbers(X, self._pts, p_OE_meas, F_Ba_B_hat, r)
        if r[0] == 0.0:
            return BIT["ref_speed"] | BIT["ref_accel"]
        mask = 0
        if r[4] > p.max_operator_force or r[5] > p.max_operator_torque:
            mask |= BIT["operator_wrench"]
        vmax, amax = float(r[1]), float(r[2])
        if self.mode == NORMAL:
            self.max_point_speed = max(self.max_point_speed, vmax)
            self.max_point_accel = max(self.max_point_accel, amax)
        if vmax > p.max_point_speed:
            mask |= BIT["ref_speed"]
        if amax > p.max_point_accel:
            mask |= BIT["ref_accel"]
        if not r[3] <= p.max_tracking_error:
            mask |= BIT["tracking"]
        # passivity residual of the VIM: growth above its running minimum
        if not math.isfinite(energy_residual):
            mask |= BIT["vim_energy"]
        else:
            self._r_min = min(self._r_min, energy_residual)
            growth = energy_residual - self._r_min
            self.max_energy_growth = max(self.max_energy_growth, growth)
            if growth > p.energy_margin:
                mask |= BIT["vim_energy"]
        return mask

    def check_torque(self, saturated: bool) -> int:
        self._sat_run = self._sat_run + 1 if saturated else 0
        return BIT["joint_torque"] if self._sat_run >= self.params.saturation_cycles else 0

    def reset_energy(self) -> None:
        """A new baseline for the passivity residual (after the VIM is re-synchronised)."""
        self._r_min = 0.0

    # ------------------------------------------------------------------ state machine
    @property
    def joint_stop(self) -> bool:
        """Whether the stop is in joint space (the robot's joint limits are known)."""
        return self.joint_accel is not None

    def _joint_profile(self, qd0: np.ndarray) -> float:
        """The joint stop's profile from the joint speeds qd0 (module doc); its duration."""
        assert self.joint_accel is not None
        s = np.abs(qd0)
        moving = np.isfinite(s) & (s > 0.0)
        if not moving.any():
            self._profile = (0.0, 0.0, 0.0, 0.0)
            return 0.0
        A = float(np.min(self.joint_accel[moving] / s[moving]))
        J = float(np.min(self.joint_jerk[moving] / s[moving]))
        if A * A > J:  # no constant-deceleration phase: a triangle of k'
            A = math.sqrt(J)
        ramp = A / J  # 0 without a jerk limit
        cruise = 1.0 / A - ramp
        self._profile = (A, J, ramp, cruise)
        return 2.0 * ramp + cruise

    def stop_scale(self) -> tuple[float, float, float]:
        """The joint stop's (g, k, k') now: the joints are at q0 + qd0 g, moving at qd0 k,
        accelerating at qd0 k' (g = the integral of k from the stop's start)."""
        A, J, ramp, cruise = self._profile
        s = min(self._stop_t, self._stop_T)
        if self._stop_T <= 0.0:
            return 0.0, 0.0, 0.0
        g, k, kd = 0.0, 1.0, 0.0
        if ramp > 0.0:  # jerk phase: k' = -J s
            r = min(s, ramp)
            g, k, kd = r - J * r ** 3 / 6.0, 1.0 - 0.5 * J * r * r, -J * r
        if s > ramp:  # constant deceleration
            u = min(s - ramp, cruise)
            g, k, kd = g + k * u - 0.5 * A * u * u, k - A * u, -A
            if ramp > 0.0 and s > ramp + cruise:  # the jerk phase to rest: k' = -A + J u
                u = s - ramp - cruise
                g += k * u - 0.5 * A * u * u + J * u ** 3 / 6.0
                k, kd = k - A * u + 0.5 * J * u * u, -A + J * u
        if s >= self._stop_T:
            k, kd = 0.0, 0.0
        return g, k, kd

    def begin_stop(self, t: float, mask: int, p0: ArrayLike, R0: ArrayLike,
                   V0: ArrayLike, qd0: np.ndarray | None = None, cause: str = "") -> None:
        """Enter the safe stop from E's pose (p0, R0) and twist V0 = [v; w] (in O): constant
        deceleration to rest, then hold (module doc). A non-finite twist counts as rest. With
        the joint stop (:attr:`joint_stop`) the joint speeds ``qd0`` set its duration (zero
        without them: the joints held where they are). ``cause`` (a planned stop, no fault):
        logged as a "stop" event with that cause instead of a "fault"."""
        p = self.params
        S0 = self._S0
        S0[0:3] = p0
        S0[3:12] = np.asarray(R0, dtype=float).reshape(9)
        S0[12:18] = V0
        np.copyto(S0[12:18], 0.0, where=~np.isfinite(S0[12:18]))
        v, w = S0[12:15], S0[15:18]
        if self.joint_stop:
            T = self._joint_profile(np.zeros(self.n) if qd0 is None else qd0)
        else:
            T = max(math.sqrt(float(v @ v)) / p.stop_accel, math.sqrt(float(w @ w))
                    / p.stop_angular_accel)
        self._stop_T = T
        self._stop_t = 0.0
        stop_reference(self.X_stop, S0, T, 0.0)
        self.mode = STOPPING if T > 0.0 else HOLDING
        self.latched_mask = mask
        self._clear_time = 0.0
        for i, name in enumerate(FAULTS):
            if mask & (1 << i):
                self.fault_counts[name] += 1
        self.events.append(FaultEvent(t, "stop", cause, T, self.mode) if cause else
                           FaultEvent(t, "fault", describe(mask), T, self.mode))

    def advance_stop(self) -> None:
        """One cycle of the stop reference (exact constant-deceleration kinematics)."""
        if self.mode == STOPPING:
            self._stop_t += self.dt
            if self._stop_t >= self._stop_T - 1e-12:
                self._stop_t = self._stop_T
                self.mode = HOLDING
        stop_reference(self.X_stop, self._S0, self._stop_T, self._stop_t)

    def hold_at(self, p: ArrayLike, R: ArrayLike) -> None:
        """Hold the pose (p, R) at rest from now on (the damped stop follows the robot)."""
        S0 = self._S0
        S0[0:3] = p
        S0[3:12] = np.asarray(R, dtype=float).reshape(9)
        S0[12:18] = 0.0
        self._stop_T = self._stop_t = 0.0
        if self.mode == STOPPING:
            self.mode = HOLDING
        stop_reference(self.X_stop, S0, 0.0, 0.0)

    def update_clear(self, t: float, mask: int) -> bool:
        """While stopped: True when the conditions have been clear long enough to recover."""
        new = mask & ~self.latched_mask
        for i, name in enumerate(FAULTS):
            if new & (1 << i):
                self.fault_counts[name] += 1
        self.latched_mask |= mask
        if mask:
            self._clear_time = 0.0
            return False
        self._clear_time += self.dt
        return self.mode == HOLDING and self._clear_time >= self.params.recovery_time - 1e-12

    def recovered(self, t: float) -> bool:
        """Record a recovery; False (and latch) when there were too many recently."""
        p = self.params
        self._recoveries = [s for s in self._recoveries if t - s <= p.recovery_window]
        if len(self._recoveries) >= p.max_recoveries:
            self.latch(t, len(self._recoveries))
            return False
        self._recoveries.append(t)
        self.events.append(FaultEvent(t, "recovered", describe(self.latched_mask),
                                      mode=NORMAL))
        self.mode = NORMAL
        self.latched_mask = 0
        self._sat_run = 0
        self._seq_same = 0
        self._same = 0
        return True

    def latch(self, t: float, value: float = math.nan) -> None:
        """The stop becomes final: no recovery until :meth:`reset` (logged)."""
        self.mode = LATCHED
        self.events.append(FaultEvent(t, "latched", describe(self.latched_mask), value,
                                      LATCHED))

    def reject(self, t: float, cause: str) -> None:
        self.fault_counts["params_rejected"] += 1
        self.events.append(FaultEvent(t, "rejected", cause, mode=self.mode))

    def step(self, t: float, mask: int) -> str:
        """Record this cycle's time and mask; the mode after it."""
        self.t = t
        self.active = mask
        return self.mode


def describe(mask: int) -> str:
    """The fault names set in ``mask``, joined by '+'."""
    return "+".join(name for i, name in enumerate(FAULTS) if mask & (1 << i)) or "none"


def rk4_stable(params: Any, dt: float) -> tuple[bool, float]:
    """Is one RK4 step of the VIM's linearised impedance stable? (ok, largest |R(z)|).

    Per axis the VIM is m x'' + d x' + k x = f (translation: m_d, D_P, K_P; rotation: the
    principal inertia, D_Theta, K_Theta). RK4 multiplies each mode by
    R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24, z = lambda dt; |R| > 1 is unstable (a tiny virtual
    mass with the paper's dampers gives lambda dt ~ -17).
    """
    m = params.mass
    Ii = np.diag(np.asarray(params.inertia_G))
    worst = 0.0
    axes = [(m, params.D_P[i, i], params.K_P[i, i]) for i in range(3)]
    axes += [(Ii[i], params.D_Theta[i, i], params.K_Theta[i, i]) for i in range(3)]
    for mass, d, k in axes:
        for lam in np.roots([mass, d, k]) if k or d else [0.0]:
            z = complex(lam) * dt
            R = 1 + z + z * z / 2 + z ** 3 / 6 + z ** 4 / 24
            worst = max(worst, abs(R))
    return worst <= 1.0 + 1e-9, worst


def as_array(x: ArrayLike) -> np.ndarray:
    return np.asarray(x, dtype=float)
