"""The control cycle with the supervisor around it, and bumpless parameter changes.

:class:`SupervisedControlCycle` runs an :class:`odv.cycle.ControlCycle` (any arm) in its
stages, with the checks of :class:`odv.safety.supervisor.Supervisor` between them:

    inputs checked  ->  observe (robot model, observer, estimate at E/B/G)
                    ->  advance (one VIM step, E's 6-D reference)
                    ->  reference checked  ->  control (tau)  ->  torque saturation counted

so a bad reference never reaches the motors; when the passivity observer (run in the VIM's
stage, odv.control.passivity) requests its safe stop, the supervisor stops (fault
"passivity": damped at the observer's stop damping, latched), and without the supervisor the
cycle holds as the unsupervised one does (VIM frozen, gravity compensation and that damping).
In a stop the VIM is frozen, the observer keeps
stepping on usable samples and the controller follows the supervisor's stop reference (a 6-D
pose and twist of E, written into the cycle's reference so that the logs show it). A sample
the cycle cannot use (not finite, or absurd: odv.cycle.MAX_ABS_*) never reaches the robot
model: with bad joint readings the torque is the cycle's hold (gravity compensation at the
last good configuration minus damping), with a bad F/T reading alone the controller holds the
stop reference from the measured joints. From the first cycle on the last good configuration
is the one of the reset (the controller's reset makes it so), so a bad first sample is held
where the robot is. Every torque that leaves is finite and within the robot's limits.

The observer is re-synchronised (:meth:`~odv.estimation.observer.HandlingWrenchObserver.reset`
to the steady state of the measured pose, twist and reading) when a usable sample follows
samples it could not take, so a gap leaves no filter transient. At a recovery it is current
(it stepped during the stop) and is not reset; the VIM restarts at the measured pose and twist
with its compliance centre re-centred, and the estimate is faded in over ``recovery_ramp``.

:func:`set_virtual_params` swaps the VIM's parameters while running: a new
:class:`odv.virtual.model.VirtualModel` is built with the new parameters and the old one's
state (pose, twist, compliance centre) copied into it, so the reference (position, velocity)
is continuous and the commanded torque only changes as much as the new impedance's force on
the *same* state differs from the old one's (zero when the object is at rest at C).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from numba import njit
from numpy.typing import ArrayLike

from odv.arrays import float_array
from odv.control import task_space as TS
from odv.cycle import (
    MAX_ABS_Q,
    MAX_ABS_QD,
    MAX_ABS_WRENCH,
    S_A_REF,
    S_F_A_E_O_HAT,
    S_F_BA_B_HAT,
    S_F_GA_G,
    S_P_REF,
    ControlCycle,
)
from odv.fpmode import flushed
from odv.robot import kernel as RK
from odv.safety.supervisor import (
    BIT,
    DAMPED_STOP,
    LATCHED,
    NORMAL,
    X_SIZE,
    Supervisor,
    SupervisorParams,
    rk4_stable,
)
from odv.virtual import kernel as VK
from odv.virtual.model import VirtualModel
from odv.virtual.params import VirtualObjectParams

__all__ = ["SupervisedControlCycle", "set_virtual_params"]


def set_virtual_params(cycle: ControlCycle, new: VirtualObjectParams,
                       bumpless: bool = True) -> VirtualModel:
    """Replace ``cycle.vim`` by a VIM with parameters ``new`` and the same state.

    Only mass, inertia, impedance, gravity and the laws change; the compliance centre keeps
    its orientation (``new.R_OC``/``p_OC`` are ignored). With ``bumpless`` the centre's
    position is moved so that the new translational spring pushes exactly as the old one did
    at the switching instant (bumpless transfer, ``compliance_axes = "G"``):
    K_P' p_CG' = K_P p_CG in G's axes, i.e. p_OC' = p_OG - R_OG K_P'^+ K_P R_OG^T (p_OG - p_OC)
    (the pseudo-inverse for a singular K_P'). Otherwise C keeps its position. The cycle's
    workspace is rebuilt around the new VIM (``cycle._adopt()``). Returns the VIM.
    """
    old = cycle.vim
    if old is None:
        raise RuntimeError("ControlCycle.reset() must be called first")
    R_OG, p_OG = np.array(old.R_OG), np.array(old.p_OG)
    p_OC = np.array(old.p_OC)
    if bumpless and new.compliance_axes == "G":
        d_G = R_OG.T @ (p_OG - p_OC)
        p_OC = p_OG - R_OG @ (np.linalg.pinv(np.array(new.K_P)) @ (np.array(old.params.K_P)
                                                                   @ d_G))
    params = dataclasses.replace(new, R_OC=np.array(old.R_OC), p_OC=p_OC)
    vim = VirtualModel(params, old.dt, old.substeps)
    vim.reset(R_OG, p_OG, np.array(old.v_OG_G), np.array(old.w_OG_G))
    vim.time = old.time
    vim.singular_count = old.singular_count
    cycle.vim = vim
    cycle.virtual_params = dataclasses.replace(new, R_OC=cycle.virtual_params.R_OC,
                                               p_OC=cycle.virtual_params.p_OC)
    cycle._adopt()  # the compiled stages must see the new VIM's arrays
    return vim


# ---------------------------------------------------------------- compiled helpers
@njit(cache=True)
def _usable(q, qd, F):
    """(joints usable, F/T reading usable): finite and within odv.cycle's MAX_ABS_*."""
    jok = True
    for i in range(q.shape[0]):
        if not (abs(q[i]) <= MAX_ABS_Q and abs(qd[i]) <= MAX_ABS_QD):
            jok = False
    fok = True
    for i in range(6):
        if not abs(F[i]) <= MAX_ABS_WRENCH:
            fok = False
    return jok, fok


@njit(cache=True)
def _evaluate(RI, RW, q, qd, meas):
    """The robot at (q, qd) into RW (as observe() would); E's p, R, twist into meas."""
    RK.robot_eval(RI, RW, q, 0, qd, 0)
    _read_E(RI, RW, meas)


@njit(cache=True, inline="always")
def _read_E(RI, RW, meas):
    oP, oR, oV = RI[RK.I_POS], RI[RK.I_R], RI[RK.I_V]
    for i in range(3):
        meas[i] = RW[oP + i]
    for i in range(9):
        meas[3 + i] = RW[oR + i]
    for i in range(6):
        meas[12 + i] = RW[oV + i]


@njit(cache=True)
def _read_E_only(RI, RW, meas):
    _read_E(RI, RW, meas)


@njit(cache=True, inline="always")
def _clip(t, lim):
    """(t within +-lim, whether it was outside); a non-finite t is 0."""
    if not math.isfinite(t):
        return 0.0, False
    if t > lim:
        return lim, True
    if t < -lim:
        return -lim, True
    return t, False


@njit(cache=True)
def _damped(Sk, RI, RW, q, qd, zeros, rate, tau_max, out):
    """The damped stop: gravity compensation at q minus rate_i M_ii(q) qd_i, saturated to
    tau_max; returns whether it saturated. The controller's disturbance observer restarts
    (its state Sk: it cannot difference across torques it did not command)."""
    n = q.shape[0]
    RK.robot_eval(RI, RW, q, 0, zeros, 0)
    oM, oC = RI[RK.I_M], RI[RK.I_C]
    sat = False
    for k in range(n):
        out[k], s = _clip(RW[oC + k] - rate[k] * RW[oM + k * n + k] * qd[k], tau_max[k])
        sat = sat or s
    Sk[TS.S_PRIMED] = 0.0
    return sat


@njit(cache=True)
def _joint_hold(Sk, RI, RW, q, qd, q_ref, qd_ref, qdd_ref, kp, kd, tau_max, out, meas_ref):
    """The joint stop and hold: E at the reference (q_ref, qd_ref) into meas_ref (for the
    logs), then the computed torque c(q, qd) + M(q) (qdd_ref + kd (qd_ref - qd) + kp (q_ref -
    q)) saturated to tau_max; returns whether it saturated. The controller's disturbance
    observer restarts (as in _damped)."""
    n = q.shape[0]
    RK.robot_eval(RI, RW, q_ref, 0, qd_ref, 0)
    _read_E(RI, RW, meas_ref)
    RK.robot_eval(RI, RW, q, 0, qd, 0)
    oM, oC = RI[RK.I_M], RI[RK.I_C]
    sat = False
    for k in range(n):
        t = RW[oC + k]
        for j in range(n):
            t += RW[oM + k * n + j] * (qdd_ref[j] + kd * (qd_ref[j] - qd[j])
                                       + kp * (q_ref[j] - q[j]))
        out[k], s = _clip(t, tau_max[k])
        sat = sat or s
    Sk[TS.S_PRIMED] = 0.0
    return sat


@njit(cache=True)
def _residual_step(Fg, V0, vS, dt):
    """The work of the wrench at G over the VIM step: F . (V0 + V1) dt / 2, V1 the VIM's
    twist in G now (at vS[S_Y + 7: S_Y + 13])."""
    y = VK.S_Y + 7
    s = 0.0
    for i in range(6):
        s += Fg[i] * (V0[i] + vS[y + i])
    return 0.5 * dt * s


@njit(cache=True)
def _safe_qd(qd, lim, out):
    """qd where every |qd_i| <= lim_i, else zeros (no damping on a reading that is bad)."""
    ok = True
    for i in range(qd.shape[0]):
        if not abs(qd[i]) <= lim[i]:
            ok = False
    for i in range(qd.shape[0]):
        out[i] = qd[i] if ok else 0.0


@njit(cache=True)
def _guard(tau, lim, out):
    """out = tau, finite and within +-lim (the last line of defence; normally a copy)."""
    for i in range(tau.shape[0]):
        t = tau[i]
        if not math.isfinite(t):
            t = 0.0
        out[i] = min(max(t, -lim[i]), lim[i])


class SupervisedControlCycle:
    """``step(q_meas, qd_meas, F_m_E_meas, t, seq=None, stamp=None) -> tau`` (N m).

    ``seq`` is the sensor's sample counter and ``stamp`` the time the sample was taken (s,
    same clock as ``t``); without them staleness is detected from a bit-identical reading and
    delay spikes are not detected. ``mode`` is "normal", "stopping", "holding" or "latched";
    ``supervisor.events`` the log. ``reset(q, F_m_E)`` resets the cycle and the supervisor;
    :meth:`start` takes over a cycle that was reset already. With ``params.enabled`` false
    only the input protection runs (a refused sample is held; no stop, no events).
    :meth:`stop` ends the motion as planned: the stop of a fault and the hold, for good
    (with ``params.enabled`` false too).
    """

    def __init__(self, cycle: ControlCycle, params: SupervisorParams | None = None) -> None:
        self.cycle = cycle
        self.params = p = params or SupervisorParams()
        robot = cycle.robot
        self.n = n = robot.n
        self.supervisor = Supervisor(p, cycle.dt, robot.q_min, robot.q_max,
                                     robot.stop_joint_accel, robot.stop_joint_jerk,
                                     robot.qd_max)
        self._tau_max = np.array(robot.tau_max, dtype=float)
        g = cycle.geometry
        self._R_EG = np.array(g.R_EG)
        self._p_EG_E = np.array(g.p_EG_E)
        self._q, self._qd, self._F = np.zeros(n), np.zeros(n), np.zeros(6)
        self._qd_safe = np.zeros(n)
        self._zeros = np.zeros(n)
        self._meas = np.zeros(18)  # E measured: p (0:3), R (3:12), twist (12:18), in O
        self._V0 = np.zeros(6)
        self._tau_d = np.zeros(n)
        #: the passivity observer's stop damping (1/s), one per joint
        self._po_damping = np.full(n, cycle.passivity.stop_damping)
        # the joint stop: the joints at its start, its reference, E there (odv.safety.supervisor)
        self._q0s, self._qd0s = np.zeros(n), np.zeros(n)
        self._q_ref, self._qd_ref, self._qdd_ref = np.zeros(n), np.zeros(n), np.zeros(n)
        self._meas_ref = np.zeros(18)
        self._q0_known = False
        self.tau = np.zeros(n)
        self._pending = 0
        self._fade = 1.0
        self._gap = False
        self._planned = False
        self._t = 0.0
        self.work = 0.0
        self.E0 = 0.0
        self._W: np.ndarray | None = None
        if cycle.ready:
            self._bind()

    # ------------------------------------------------------------------ block API
    def reset(self, q: ArrayLike, F_m_E: ArrayLike) -> None:
        """Reset the cycle at rest at q holding the object (reading F_m_E), then :meth:`start`."""
        self.cycle.reset(q, F_m_E)
        self.start(q)

    def start(self, q: ArrayLike) -> None:
        """Take over the cycle, reset at the joint positions q: the supervisor cleared, the
        controller's last good configuration primed at q, the energy baseline taken."""
        cyc = self.cycle
        if not cyc.ready:
            raise RuntimeError("ControlCycle.reset() must be called before start()")
        qa = np.ascontiguousarray(q, dtype=float)
        if qa.shape != (self.n,) or not np.isfinite(qa).all():
            raise ValueError(f"q: must be {self.n} finite joint positions")
        self._bind()
        k = cyc.controller
        assert k is not None
        # the controller's reset made the robot at rest at q its last good state (a refused
        # first sample is held there: gravity compensation, not zero torque)
        _evaluate(cyc.robot.RI, cyc.robot.RW, qa, self._zeros, self._meas)
        self.supervisor.reset()
        self._baseline()
        self._fade = 1.0
        self._gap = False
        self._planned = False
        self.tau[:] = cyc.tau

    def _bind(self) -> None:
        """Views into the cycle's workspace (again after it was rebuilt, cycle._adopt())."""
        cyc = self.cycle
        assert cyc.vim is not None and cyc.controller is not None
        self._W = cyc.W
        self._X = cyc.S[S_P_REF:S_A_REF + 6]  # E's reference: p, R, V, A (odv.cycle layout)
        assert self._X.size == X_SIZE
        self._Fg = cyc.S[S_F_GA_G:S_F_GA_G + 6]
        self._Fe = cyc.S[S_F_A_E_O_HAT:S_F_A_E_O_HAT + 6]
        self._Fb = cyc.S[S_F_BA_B_HAT:S_F_BA_B_HAT + 6]
        self._kS = cyc.controller.S
        self._vimV = cyc.vim.S[VK.S_Y + 7:VK.S_Y + 13]

    def _baseline(self) -> None:
        vim = self.cycle.vim
        assert vim is not None
        self.E0 = vim.energy()
        self.work = 0.0
        self.supervisor.reset_energy()

    @property
    def mode(self) -> str:
        return self.supervisor.mode

    @property
    def joint_reference(self) -> tuple[np.ndarray, np.ndarray]:
        """The joint stop's reference of the last period: q_ref (rad), qd_ref (rad/s) (what
        a position interface is sent during the joint stop and its hold)."""
        return self._q_ref, self._qd_ref

    def stop(self, q_meas: ArrayLike, qd_meas: ArrayLike, t: float,
             cause: str = "end of run") -> None:
        """A planned stop (the motion is over): the stop a fault makes (the joint stop where
        the robot model has joint limits, else E's), from the measured joints (q_meas,
        qd_meas) at time t, then the hold, for good: no recovery. Logged as a "stop" event
        with ``cause``; a stop under way (a fault's) goes on instead. The following
        :meth:`step` calls run it, whatever ``params.enabled``. When the cycle's last torque
        did not follow E's reference (a refused sample, the passivity observer's stop: the
        unsupervised cycle's holds) the stop starts from the measured joints: the reference
        is then the frozen virtual object's, and a stop towards it pulled the arm back."""
        if self._W is None:
            raise RuntimeError("reset() or start() must be called before stop()")
        self._planned = True
        if self.supervisor.mode != NORMAL:
            return
        q = self._arg("q_meas", q_meas, self._q)
        qd = self._arg("qd_meas", qd_meas, self._qd)
        self._t = t
        jok, _ = _usable(q, qd, self._F)  # the joints alone matter here
        if jok:
            _evaluate(self.cycle.robot.RI, self.cycle.robot.RW, q, qd, self._meas)
        self._enter_stop(0, jok, use_measured=not self._followed(), cause=cause)

    def _followed(self) -> bool:
        """Whether the robot followed the cycle's last command of E's reference: with the
        position interface yes (its servo follows the targets, which a refused sample and
        the passivity observer's stop hold at rest); with torques unless the last one was
        the controller's safe output (which clears its S_PRIMED) or the passivity
        observer's stop."""
        cyc = self.cycle
        if cyc.interface == "position":
            return True
        return self._kS[TS.S_PRIMED] != 0.0 and not cyc.passivity_stopped

    def _arg(self, key: str, x: ArrayLike, out: np.ndarray) -> np.ndarray:
        if not (isinstance(x, np.ndarray) and x.dtype.kind == "f"):  # a list, ints, ...:
            x = float_array(key, x, out.shape)  # booleans, text, complex refused, by name
        a = np.asarray(x, dtype=np.float64)
        if a.shape != out.shape:
            raise ValueError(f"{key}: must have shape {out.shape}, has shape {a.shape}")
        out[:] = a
        return out

    # ------------------------------------------------------------------ hot path
    def step(self, q_meas: ArrayLike, qd_meas: ArrayLike, F_m_E_meas: ArrayLike, t: float,
             seq: int | None = None, stamp: float | None = None) -> np.ndarray:
        """One period; returns the joint torques (N m; the same array every call)."""
        if self._W is None:
            raise RuntimeError("reset() or start() must be called before step()")
        with flushed():  # subnormals flushed, as in odv.cycle's compiled cycle (odv.fpmode)
            return self._step(q_meas, qd_meas, F_m_E_meas, t, seq, stamp)

    def _step(self, q_meas: ArrayLike, qd_meas: ArrayLike, F_m_E_meas: ArrayLike, t: float,
              seq: int | None, stamp: float | None) -> np.ndarray:
        sup, cyc, p = self.supervisor, self.cycle, self.params
        if cyc.W is not self._W:  # the workspace was rebuilt (a VIM swap)
            self._bind()
        q = self._arg("q_meas", q_meas, self._q)
        qd = self._arg("qd_meas", qd_meas, self._qd)
        F = self._arg("F_m_E_meas", F_m_E_meas, self._F)
        self._t = t
        sup.step(t, 0)
        jok, fok = _usable(q, qd, F)
        mask = sup.check_inputs(F, q, qd, seq, stamp) if p.enabled else 0
        self._pending = mask
        RI, RW = cyc.robot.RI, cyc.robot.RW
        observed = False
        if jok:
            if fok:
                if self._gap:  # the observer missed samples: restart it on this one
                    _evaluate(RI, RW, q, qd, self._meas)
                    m = self._meas
                    cyc.observer.reset(m[3:12].reshape(3, 3), m[12:15], m[15:18], F)
                cyc.observe(q, qd, F)
                _read_E_only(RI, RW, self._meas)
                observed = True
            else:
                _evaluate(RI, RW, q, qd, self._meas)
        self._gap = not observed
        kS = self._kS
        sat0 = kS[TS.S_SAT_COUNT]
        damped_sat = False
        if self._planned:  # the planned stop and hold (stop())
            tau, damped_sat = self._stopped_cycle(q, qd, mask, jok, fok, observed)
        elif not p.enabled:
            if observed:  # as odv.cycle.cycle_step, the passivity observer's stop included
                if not cyc.passivity_stopped:
                    cyc.advance()
                if cyc.passivity_stopped:  # VIM frozen: gravity compensation and damping
                    damped_sat = self._damped_hold(q, qd, self._po_damping)
                    tau = self._tau_d
                else:
                    tau = cyc.control(q, qd)
            else:
                _safe_qd(qd, sup.qd_limit, self._qd_safe)
                tau = cyc.hold(self._qd_safe)
        elif sup.mode == NORMAL and not mask:  # mask == 0: the sample is usable
            np.copyto(self._V0, self._vimV)
            if self._fade < 1.0:  # after a recovery: fade the estimate in (no jolt)
                self._fade = min(1.0, self._fade + cyc.dt / p.recovery_ramp)
                self._Fg *= self._fade
                self._Fe *= self._fade
            cyc.advance()
            vim = cyc.vim
            assert vim is not None
            if cyc.passivity_stopped:  # its request is final: a damped stop, latched
                self._pending |= BIT["passivity"]
                self._enter_stop(BIT["passivity"], jok, use_measured=True)
                sup.latch(self._t)
                tau, damped_sat = self._stopped_cycle(q, qd, 0, jok, fok, observed)
            else:
                self.work += _residual_step(self._Fg, self._V0, vim.S, cyc.dt)
                residual = VK.vim_energy(vim.P, vim.S) - self.E0 - self.work
                rmask = sup.check_reference(self._X, self._meas, self._Fb, residual)
                if not rmask:
                    tau = cyc.control(q, qd)
                else:
                    # a bad reference never reaches the motors: stop from the measured state
                    self._pending |= rmask
                    self._enter_stop(rmask, jok, use_measured=True)
                    sup.advance_stop()
                    if sup.joint_stop:
                        tau, _ = self._joint_stopped(q, qd)
                    else:
                        self._X[:] = sup.X_stop
                        tau = cyc.control(q, qd, use_estimate=False)
        else:
            if sup.mode == NORMAL:
                self._enter_stop(mask, jok)
            tau, damped_sat = self._stopped_cycle(q, qd, mask, jok, fok, observed)
        return self._finish(tau, damped_sat, sat0, jok)

    # ------------------------------------------------------------------ internals
    def _finish(self, tau: np.ndarray, damped_sat: bool, sat0: float, jok: bool
                ) -> np.ndarray:
        """The torque check (saturation in normal operation is a fault), then tau guarded
        into self.tau."""
        sup = self.supervisor
        if self.params.enabled:
            sat = damped_sat or self._kS[TS.S_SAT_COUNT] > sat0
            if sup.check_torque(sat) and sup.mode == NORMAL:
                self._pending |= BIT["joint_torque"]
                self._enter_stop(BIT["joint_torque"], jok)
            sup.active |= self._pending
        _guard(tau, self._tau_max, self.tau)
        return self.tau

    def _damped_hold(self, q: np.ndarray, qd: np.ndarray, rate: np.ndarray) -> bool:
        """Gravity compensation at q minus rate_i M_ii(q) qd_i into self._tau_d (the damped
        stop; odv.control.task_space.gravity_hold's law); whether it saturated."""
        cyc = self.cycle
        k = cyc.controller
        assert k is not None
        return bool(_damped(k.S, cyc.robot.RI, cyc.robot.RW, q, qd, self._zeros, rate,
                            self._tau_max, self._tau_d))

    def _enter_stop(self, mask: int, jok: bool, use_measured: bool = False,
                    cause: str = "") -> None:
        """Begin the stop from the last reference, or from the measured state of E when the
        reference is suspect, not finite or off by more than max_tracking_error (``cause``:
        a planned stop, Supervisor.begin_stop)."""
        sup, X, m = self.supervisor, self._X, self._meas
        ref_ok = bool(np.isfinite(X[:18]).all())
        if jok and ref_ok and not use_measured:
            d = X[:3] - m[:3]
            ref_ok = math.sqrt(float(d @ d)) <= sup.params.max_tracking_error
        # the joint stop starts from the joints as measured (at rest if they are not usable);
        # a planned one from the reference's joints (bumpless: the controller's effort on the
        # tracking error, which carries the operator's pull, is kept)
        self._q0_known = jok
        if jok:
            self._q0s[:], self._qd0s[:] = self._q, self._qd
            if cause and ref_ok and not use_measured and sup.joint_stop:
                self._reference_joints()
        else:
            self._qd0s[:] = 0.0
        qd0 = self._qd0s
        if ref_ok and not use_measured:
            sup.begin_stop(self._t, mask, X[0:3], X[3:12], X[12:18], qd0, cause)
        else:  # the measured state (of this cycle, or the last usable one)
            sup.begin_stop(self._t, mask, m[0:3], m[3:12], m[12:18], qd0, cause)

    def _reference_joints(self) -> None:
        """The joints' reference into the joint stop's start: with the position interface its
        last targets (the robot's servo follows them); else the joints at E's reference (pose
        and twist, self._X) near the measured joints, q + J^+ e, qd + J^+ (V_ref - J qd), e
        the task error (odv.control.task_space: [p_ref - p_OE; log(R_ref R_OE^T)]), the
        minimum-norm joint step (none in the null space). Outside the 1 kHz path (a stop's
        start)."""
        from odv.spatial.rotation import so3_log

        if self.cycle.interface == "position":
            self._q0s[:], self._qd0s[:] = self.cycle.q_cmd, self.cycle.qd_cmd
            return
        st = self.cycle.robot.evaluate(self._q, self._qd)
        X = self._X
        e = np.concatenate([X[0:3] - st.p_OE, so3_log(X[3:12].reshape(3, 3) @ st.R_OE.T)])
        J = st.J_OE_O
        self._q0s += np.linalg.lstsq(J, e, rcond=None)[0]
        self._qd0s += np.linalg.lstsq(J, X[12:18] - J @ self._qd, rcond=None)[0]

    def _stopped_cycle(self, q: np.ndarray, qd: np.ndarray, mask: int, jok: bool, fok: bool,
                       observed: bool) -> tuple[np.ndarray, bool]:
        """A cycle in the safe stop: VIM frozen, observer kept current, stop reference."""
        sup, cyc = self.supervisor, self.cycle
        if observed:
            mask |= sup.check_operator(self._Fb)
        self._pending |= mask
        sup.advance_stop()
        damped_sat = False
        if jok and sup.latched_mask & DAMPED_STOP:
            # the robot cannot follow a reference, or the loop generated energy: gravity
            # compensation and joint damping, the held pose following the robot
            damped_sat = self._damped_hold(q, qd, self._po_damping if sup.latched_mask
                                           & BIT["passivity"] else sup.stop_damping)
            m = self._meas
            sup.hold_at(m[0:3], m[3:12])
            self._X[:] = sup.X_stop
            tau = self._tau_d
        elif jok and sup.joint_stop:
            tau, damped_sat = self._joint_stopped(q, qd)
        elif jok:
            self._X[:] = sup.X_stop
            tau = cyc.control(q, qd, use_estimate=False)
        else:
            self._X[:] = sup.X_stop
            _safe_qd(qd, sup.qd_limit, self._qd_safe)
            tau = cyc.hold(self._qd_safe)
        if sup.mode == LATCHED:
            return tau, damped_sat
        if sup.update_clear(self._t, mask) and not self._planned and fok and jok \
                and sup.recovered(self._t):
            self._resync()
        return tau, damped_sat

    def _joint_stopped(self, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, bool]:
        """A period of the joint stop (or its hold): the joints' reference on the profile,
        the computed torque on it, E's reference (for the logs) where it puts E."""
        if not self._q0_known:  # the stop began without usable joints: hold them here
            self._q0s[:], self._qd0s[:] = q, 0.0
            self._q0_known = True
        g, k, kd = self.supervisor.stop_scale()
        qd0 = self._qd0s
        np.multiply(qd0, g, out=self._q_ref)
        self._q_ref += self._q0s
        np.multiply(qd0, k, out=self._qd_ref)
        np.multiply(qd0, kd, out=self._qdd_ref)
        kP = self.cycle.controller.P  # type: ignore[union-attr]
        sat = bool(_joint_hold(self._kS, self.cycle.robot.RI, self.cycle.robot.RW, q, qd,
                               self._q_ref, self._qd_ref, self._qdd_ref, kP[TS.P_KP],
                               kP[TS.P_KD], self._tau_max, self._tau_d, self._meas_ref))
        X, m = self._X, self._meas_ref
        X[0:18] = m
        X[18:24] = 0.0
        return self._tau_d, sat

    def _resync(self) -> None:
        """The VIM re-synchronised to the real object's measured pose and twist (no jump)."""
        vim = self.cycle.vim
        assert vim is not None
        m = self._meas
        p_OE, R_OE = m[0:3].copy(), m[3:12].reshape(3, 3).copy()
        v_OE_O, w_O = m[12:15].copy(), m[15:18].copy()
        R_OG = R_OE @ self._R_EG
        p_OG = p_OE + R_OE @ self._p_EG_E
        v_OG_O = v_OE_O + np.cross(w_O, p_OG - p_OE)
        R_OC, p_OC = np.array(vim.R_OC), np.array(vim.p_OC)
        t_vim, singular = vim.time, vim.singular_count
        vim.reset(R_OG, p_OG, R_OG.T @ v_OG_O, R_OG.T @ w_O)
        vim.time, vim.singular_count = t_vim, singular
        if self.params.recentre_on_recovery:
            vim.set_compliance_centre(R_OG, p_OG)
        else:
            vim.set_compliance_centre(R_OC, p_OC)
        # the observer is not reset: it has kept stepping on the (clear) readings during the
        # stop, so its filters are current; the estimate is faded in instead (see step)
        self._fade = 0.0
        self._baseline()

    # ------------------------------------------------------------------ parameters
    def set_virtual_params(self, new: VirtualObjectParams, bumpless: bool = True) -> bool:
        """Swap the VIM's parameters (bumpless); refused, logged, when one RK4 step of the
        new impedance would be unstable at this ``dt`` (e.g. a 0.1 kg virtual mass)."""
        ok, gain = rk4_stable(new, self.cycle.dt)
        if not ok:
            self.supervisor.reject(self._t, f"virtual params: RK4 growth {gain:.3g} per step "
                                            f"(mass {new.mass:g} kg)")
            return False
        set_virtual_params(self.cycle, new, bumpless)
        self._bind()
        self._baseline()
        return True
