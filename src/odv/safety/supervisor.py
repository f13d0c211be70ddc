"""Run-time supervisor of the control cycle: detect faults, stop safely, recover without a jump.

The supervisor sits around :class:`odv.cycle.ControlCycle` (``cycle.py`` is not edited):

* before the cycle it checks the inputs: the F/T reading (non-finite, saturated, stale = no new
  sample for ``stale_cycles`` cycles, delay spike = sample older than ``max_sample_age``) and
  the joints (position inside ``joint_range - joint_margin``, speed below ``max_joint_speed``);
* between the virtual model (VIM) and the controller it checks what the VIM produced: the
  estimated operator wrench, the reference speed and acceleration of the object's points E, H,
  B and the far end (ISO 10218 collaborative reduced speed, 250 mm/s by default), E's
  tracking error and the VIM's energy balance (passivity residual, below). It does so by
  standing in for ``cycle.controller`` (a guard that sees ``x_ref, xd_ref, xdd_ref`` before
  the real controller does), so a bad reference never reaches the motors;
* after the controller it counts consecutive saturated torque commands.

Passivity residual of the VIM (a sign of numerical or loop instability): the VIM is a rigid
body with springs and dampers about a fixed C, so its energy E obeys dE/dt = F_Ga . V_G - P_d
with P_d >= 0. The residual r_k = E_k - E_0 - sum_j F_j . (V_j + V_{j+1}) dt / 2 therefore never
grows in exact arithmetic; a growth of r above its running minimum by more than
``energy_margin`` (J) is a fault.

Reaction (any fault): safe stop. The reference of E decelerates at constant rate from its last
good value (or from the measured state when the reference is off by more than
``max_tracking_error``) to rest within ``stop_accel`` / ``stop_angular_accel`` and is then held
(the controller's critically damped error dynamics hold it, handling-force compensation off).
The VIM is frozen. When every condition has been clear for ``recovery_time`` s with the
reference at rest, the VIM is re-synchronised to the real object's pose and twist (and, with
``recentre_on_recovery``, its compliance centre C moved to that pose so that no spring force
appears), and normal operation
resumes with the estimated operator wrench faded in over ``recovery_ramp`` s (the observer
is not reset: it keeps stepping on the clear readings during the stop). More than
``max_recoveries`` recoveries within ``recovery_window`` s latch the stop.
Every transition is logged with time, cause and value in :attr:`Supervisor.events`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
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
)
BIT = {name: 1 << i for i, name in enumerate(FAULTS)}

#: Faults after which the stop is a pure joint damping (the robot cannot follow a reference).
DAMPED_STOP = BIT["joint_torque"] | BIT["tracking"]

#: Supervisor modes.
NORMAL, STOPPING, HOLDING, LATCHED = "normal", "stopping", "holding", "latched"

_MINI45_RANGE = (290.0, 290.0, 580.0, 10.0, 10.0, 10.0)


def _vec(key: str, value: object, n: int) -> tuple[float, ...]:
    arr = val.finite_array(key, value, (n,))
    if np.any(arr <= 0.0):
        raise ParameterError(key, "must be > 0 on every axis", value)
    return tuple(float(x) for x in arr)


@dataclass(frozen=True)
class SupervisorParams:
    """Limits and reactions of :class:`Supervisor` (SI units).

    ft_range: the F/T sensor's range per axis [N, N m] (inf allowed); a reading at or above
        ``saturation_fraction`` of it is "saturated". stale_cycles: cycles without a new sample
        (counter unchanged, or the reading identical bit for bit) before "stale".
        max_sample_age: age of the sample [s] (control time minus its time stamp) above which
        it is a delay spike. max_operator_force / max_operator_torque: |f|, |n| of the
        estimated operator wrench at B. max_point_speed / max_point_accel: reference speed and
        acceleration of E, H, B and the object's far end [m/s, m/s^2]. max_tracking_error:
        E's reference minus measured position [m]. joint_range: symmetric +- limits [rad],
        joint_margin [rad] inside them; max_joint_speed [rad/s]; saturation_cycles: consecutive
        saturated torque commands before "joint_torque"; stop_damping [N m s/rad]: the
        joint damping of the damped stop (used when the robot cannot follow: joint_torque,
        tracking). energy_margin: allowed growth of the
        VIM's passivity residual [J]. stop_accel [m/s^2], stop_angular_accel [rad/s^2]: the
        safe stop's deceleration of E. recovery_time [s]. recovery_ramp [s]: after a recovery the
        estimated operator wrench is faded into the VIM linearly over this time (the operator
        may still be pushing: a step would jolt the restarted VIM). recentre_on_recovery: move
        C to the re-synchronised pose. max_recoveries within recovery_window [s] before latching.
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
    joint_range: Any = (2.9, 2.6, 2.9)
    joint_margin: float = 0.05
    max_joint_speed: Any = (4.0, 4.0, 6.0)
    saturation_cycles: int = 5
    stop_damping: Any = (20.0, 5.0, 0.5)
    energy_margin: float = 1.0
    stop_accel: float = 2.0
    stop_angular_accel: float = 10.0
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
        s(self, "joint_range", _vec("joint_range", self.joint_range, 3))
        s(self, "joint_margin", val.nonnegative("joint_margin", self.joint_margin, "rad"))
        if self.joint_margin >= min(self.joint_range):
            raise ParameterError("joint_margin", "must be smaller than every joint_range",
                                 self.joint_margin)
        s(self, "max_joint_speed", _vec("max_joint_speed", self.max_joint_speed, 3))
        s(self, "saturation_cycles", val.integer("saturation_cycles", self.saturation_cycles, 1))
        arr = val.finite_array("stop_damping", self.stop_damping, (3,))
        if np.any(arr < 0.0):
            raise ParameterError("stop_damping", "every entry must be >= 0", self.stop_damping)
        s(self, "stop_damping", tuple(float(x) for x in arr))
        s(self, "max_recoveries", val.integer("max_recoveries", self.max_recoveries, 0))
        if self.points_E is not None:
            pts = val.finite_array("points_E", self.points_E)
            if pts.ndim != 2 or pts.shape[1] != 2:
                raise ParameterError("points_E", "must be a list of (x, y) offsets from E in E [m]",
                                     self.points_E)
            s(self, "points_E", tuple(tuple(map(float, p)) for p in pts))

    def replace(self, **changes: Any) -> SupervisorParams:
        return dataclasses.replace(self, **changes)


def object_points_E() -> tuple[tuple[float, float], ...]:
    """(x, y) of E, H, B and the far end of the paper's rod, from E in E's axes [m].

    The rod is 0.41 m long from E along Z_B (robot.md), Z_B = -Y_E (docs/frames.md).
    """
    from odv.experiments import layout as L

    far = 0.41 * L.R_EB[:, 2]
    return ((0.0, 0.0), (float(L.p_EH_E[0]), float(L.p_EH_E[1])),
            (float(L.p_EB_E[0]), float(L.p_EB_E[1])), (float(far[0]), float(far[1])))


@dataclass
class FaultEvent:
    """One supervisor transition: ``kind`` is "fault", "recovered", "latched" or "rejected"."""

    time: float
    kind: str
    cause: str
    value: float = math.nan
    mode: str = ""


class Supervisor:
    """Fault detection and the safe-stop state machine (see the module docstring).

    ``check_inputs(...)`` and ``check_reference(...)`` return a mask of :data:`BIT` flags;
    :meth:`step` feeds the mask of this cycle to the state machine and returns the mode. The
    stop reference of E is in :attr:`x_stop`, :attr:`xd_stop`, :attr:`xdd_stop`.
    """

    def __init__(self, params: SupervisorParams, dt: float) -> None:
        if not isinstance(params, SupervisorParams):
            raise ParameterError("params", "must be SupervisorParams", type(params).__name__)
        self.params = p = params
        self.dt = val.positive("dt", dt, "s")
        self._sat = np.array(p.ft_range) * p.saturation_fraction
        self._qlim = np.array(p.joint_range) - p.joint_margin
        self._qdlim = np.array(p.max_joint_speed)
        pts = p.points_E if p.points_E is not None else object_points_E()
        self._pts = np.array(pts, dtype=float)  # (n, 2) in E
        self._pts_O = np.zeros_like(self._pts)
        self._last_F = np.zeros(6)
        self.x_stop, self.xd_stop, self.xdd_stop = np.zeros(3), np.zeros(3), np.zeros(3)
        self._xd0 = np.zeros(3)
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

    # ------------------------------------------------------------------ checks
    def check_inputs(self, F_m_E: np.ndarray, q: np.ndarray, qd: np.ndarray,
                     seq: int | None = None, stamp: float | None = None) -> int:
        """Checks on the sensor reading and the joints before the cycle runs."""
        p = self.params
        mask = 0
        finite = bool(np.isfinite(F_m_E).all())
        if not finite:
            mask |= BIT["ft_nonfinite"]
        elif np.any(np.abs(F_m_E) >= self._sat):
            mask |= BIT["ft_saturated"]
        # stale: a sample counter if given, else the reading identical bit for bit
        if seq is not None:
            self._seq_same = self._seq_same + 1 if seq == self._last_seq else 0
            self._last_seq = seq
            same = self._seq_same
        else:
            if self._have_F and np.array_equal(F_m_E, self._last_F):
                self._same += 1
            else:
                self._same = 0
            self._last_F[:] = F_m_E
            self._have_F = True
            same = self._same
        if same >= p.stale_cycles:
            mask |= BIT["ft_stale"]
        if stamp is not None and self.t - stamp > p.max_sample_age:
            mask |= BIT["ft_delay"]
        if not (np.isfinite(q).all() and np.isfinite(qd).all()):
            mask |= BIT["joint_position"]
        else:
            if np.any(np.abs(q) > self._qlim):
                mask |= BIT["joint_position"]
            if np.any(np.abs(qd) > self._qdlim):
                mask |= BIT["joint_velocity"]
        return mask

    def check_reference(self, x_ref: np.ndarray, xd_ref: np.ndarray, xdd_ref: np.ndarray,
                        x_meas: np.ndarray, F_Ba_B_hat: np.ndarray, energy_residual: float) -> int:
        """Checks on what the observer and the VIM produced, before the controller uses it."""
        p = self.params
        mask = 0
        if not (np.isfinite(x_ref).all() and np.isfinite(xd_ref).all()
                and np.isfinite(xdd_ref).all() and np.isfinite(F_Ba_B_hat).all()):
            return BIT["ref_speed"] | BIT["ref_accel"]
        f = F_Ba_B_hat
        if math.sqrt(f[0] * f[0] + f[1] * f[1] + f[2] * f[2]) > p.max_operator_force or \
                math.sqrt(f[3] * f[3] + f[4] * f[4] + f[5] * f[5]) > p.max_operator_torque:
            mask |= BIT["operator_wrench"]
        # points of the object: v_P = v_E + w x r, a_P = a_E + dw x r - w^2 r (planar)
        c, s = math.cos(x_ref[2]), math.sin(x_ref[2])
        r = self._pts_O
        r[:, 0] = c * self._pts[:, 0] - s * self._pts[:, 1]
        r[:, 1] = s * self._pts[:, 0] + c * self._pts[:, 1]
        w, dw = xd_ref[2], xdd_ref[2]
        vx = xd_ref[0] - w * r[:, 1]
        vy = xd_ref[1] + w * r[:, 0]
        ax = xdd_ref[0] - dw * r[:, 1] - w * w * r[:, 0]
        ay = xdd_ref[1] + dw * r[:, 0] - w * w * r[:, 1]
        vmax = math.sqrt(float(np.max(vx * vx + vy * vy)))
        amax = math.sqrt(float(np.max(ax * ax + ay * ay)))
        if self.mode == NORMAL:
            self.max_point_speed = max(self.max_point_speed, vmax)
            self.max_point_accel = max(self.max_point_accel, amax)
        if vmax > p.max_point_speed:
            mask |= BIT["ref_speed"]
        if amax > p.max_point_accel:
            mask |= BIT["ref_accel"]
        if math.hypot(x_ref[0] - x_meas[0], x_ref[1] - x_meas[1]) > p.max_tracking_error:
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
    def begin_stop(self, t: float, mask: int, x0: np.ndarray, xd0: np.ndarray) -> None:
        """Enter the safe stop from E's state (x0, xd0): constant deceleration to rest."""
        p = self.params
        self.x_stop[:] = x0
        xd = np.where(np.isfinite(xd0), xd0, 0.0)
        self.xd_stop[:] = xd
        self._xd0[:] = xd
        T = max(math.hypot(xd[0], xd[1]) / p.stop_accel, abs(xd[2]) / p.stop_angular_accel)
        self._stop_T = T
        self._stop_t = 0.0
        self.xdd_stop[:] = -xd / T if T > 0.0 else 0.0
        self.mode = STOPPING if T > 0.0 else HOLDING
        self.latched_mask = mask
        self._clear_time = 0.0
        for i, name in enumerate(FAULTS):
            if mask & (1 << i):
                self.fault_counts[name] += 1
        self.events.append(FaultEvent(t, "fault", describe(mask), T, self.mode))

    def advance_stop(self) -> None:
        """One cycle of the stop reference (exact constant-deceleration kinematics)."""
        if self.mode != STOPPING:
            self.xd_stop[:] = 0.0
            self.xdd_stop[:] = 0.0
            return
        dt = self.dt
        h = min(dt, self._stop_T - self._stop_t)
        self.x_stop += self.xd_stop * h + 0.5 * self.xdd_stop * h * h
        self.xd_stop += self.xdd_stop * h
        self._stop_t += dt
        if self._stop_t >= self._stop_T - 1e-12:
            self.xd_stop[:] = 0.0
            self.xdd_stop[:] = 0.0
            self.mode = HOLDING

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
            self.mode = LATCHED
            self.events.append(FaultEvent(t, "latched", describe(self.latched_mask),
                                          len(self._recoveries), LATCHED))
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
