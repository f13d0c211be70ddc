"""The control cycle with the supervisor around it, and bumpless parameter changes.

:class:`SupervisedControlCycle` composes an :class:`odv.cycle.ControlCycle` (not edited): it
puts a guard in place of ``cycle.controller`` so that the reference the VIM produced is
checked before the controller turns it into torques, and it runs the safe stop and the
recovery of :mod:`odv.safety.supervisor`.

:func:`set_virtual_params` swaps the VIM's parameters while running: a new
:class:`odv.virtual.model.VirtualModel` is built with the new parameters and the old one's
state (pose, twist, compliance centre) copied into it, so the reference (position, velocity)
is continuous and the commanded torque only changes as much as the new impedance's force on
the *same* state differs from the old one's (zero when the object is at rest at C).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, cast

import numpy as np
from numpy.typing import ArrayLike

from odv.control.model_following import ModelFollowingController
from odv.cycle import ControlCycle, unwrap
from odv.safety.supervisor import (
    BIT,
    DAMPED_STOP,
    LATCHED,
    NORMAL,
    Supervisor,
    SupervisorParams,
    rk4_stable,
)
from odv.spatial import rot_z, shift_wrench
from odv.virtual.model import VirtualModel
from odv.virtual.params import VirtualObjectParams


def set_virtual_params(cycle: ControlCycle, new: VirtualObjectParams,
                       bumpless: bool = True) -> VirtualModel:
    """Replace ``cycle.vim`` by a VIM with parameters ``new`` and the same state.

    Only mass, inertia, impedance, gravity and the laws change; the compliance centre keeps
    its orientation (``new.R_OC``/``p_OC`` are ignored). With ``bumpless`` the centre's
    position is moved so that the new translational spring pushes exactly as the old one did
    at the switching instant (bumpless transfer, ``compliance_axes = "G"``):
    K_P' p_CG' = K_P p_CG in G's axes, i.e. p_OC' = p_OG - R_OG K_P'^+ K_P R_OG^T (p_OG - p_OC)
    (the pseudo-inverse for a singular K_P'). Otherwise C keeps its position. Returns the VIM.
    """
    old = cycle.vim
    if old is None:
        raise RuntimeError("ControlCycle.reset() must be called first")
    p_OC = np.array(old.p_OC)
    if bumpless and new.compliance_axes == "G":
        R = np.array(old.R_OG)
        d_G = R.T @ (np.array(old.p_OG) - p_OC)
        p_OC = np.array(old.p_OG) - R @ (np.linalg.pinv(np.array(new.K_P)) @
                                         (np.array(old.params.K_P) @ d_G))
    params = dataclasses.replace(new, R_OC=np.array(old.R_OC), p_OC=p_OC)
    vim = VirtualModel(params, old.dt, old.substeps)
    vim.reset(np.array(old.R_OG), np.array(old.p_OG), np.array(old.v_OG_G),
              np.array(old.w_OG_G))
    vim.time = old.time
    cycle.vim = vim
    cycle.virtual_params = dataclasses.replace(new, R_OC=cycle.virtual_params.R_OC,
                                               p_OC=cycle.virtual_params.p_OC)
    return vim


class _GuardedController:
    """Stands in for ``cycle.controller``: checks the reference, substitutes the stop."""

    def __init__(self, inner: Any, owner: SupervisedControlCycle) -> None:
        self._inner = inner
        self._owner = owner

    def __getattr__(self, name: str) -> Any:
        return getattr(self._inner, name)

    def step(self, q, qd, x_ref, xd_ref, xdd_ref, F_a_E_O_hat=None, out=None):
        return self._owner._control(q, qd, x_ref, xd_ref, xdd_ref, F_a_E_O_hat, out)


class SupervisedControlCycle:
    """``step(q_meas, qd_meas, F_m_E_meas, t, seq=None, stamp=None) -> tau`` (N m).

    ``seq`` is the sensor's sample counter and ``stamp`` the time the sample was taken (s,
    same clock as ``t``); without them staleness is detected from a bit-identical reading and
    delay spikes are not detected. ``supervisor.mode`` is "normal", "stopping", "holding" or
    "latched"; ``supervisor.events`` the log.
    """

    def __init__(self, cycle: ControlCycle, params: SupervisorParams | None = None) -> None:
        self.cycle = cycle
        self.supervisor = Supervisor(params or SupervisorParams(), cycle.dt)
        self.controller = cycle.controller
        if isinstance(self.controller, _GuardedController):
            self.controller = self.controller._inner
        # a duck-typed proxy: every attribute but step() is the wrapped controller's
        cycle.controller = cast(ModelFollowingController,
                                _GuardedController(self.controller, self))
        g = cycle.geometry
        self._R_GB = g.R_EG.T @ g.R_EB
        self._xE = np.zeros(3)
        self._xdE = np.zeros(3)
        self._V0 = np.zeros(6)
        self._V1 = np.zeros(6)
        self._pending = 0
        self._mask0 = np.array(cycle.mask)  # the cycle's planar mask (eq. 27), faded on recovery
        self._fade = 1.0
        self._t = 0.0
        self.work = 0.0
        self.E0 = 0.0
        self.tau = np.zeros(3)
        self._sat_count = 0

    # ------------------------------------------------------------------ block API
    def reset(self, q: ArrayLike, F_m_E: ArrayLike) -> None:
        self.cycle.reset(q, F_m_E)
        self.supervisor.reset()
        self._baseline()
        self.tau[:] = 0.0
        self._sat_count = self.controller.saturation_count

    def _baseline(self) -> None:
        vim = self.cycle.vim
        assert vim is not None
        self.E0 = vim.energy()
        self.work = 0.0
        self.supervisor.reset_energy()

    @property
    def mode(self) -> str:
        return self.supervisor.mode

    def step(self, q_meas: ArrayLike, qd_meas: ArrayLike, F_m_E_meas: ArrayLike, t: float,
             seq: int | None = None, stamp: float | None = None) -> np.ndarray:
        sup, cyc = self.supervisor, self.cycle
        q = np.asarray(q_meas, dtype=float)
        qd = np.asarray(qd_meas, dtype=float)
        F = np.asarray(F_m_E_meas, dtype=float)
        self._t = t
        sup.step(t, 0)
        mask = sup.check_inputs(F, q, qd, seq, stamp) if sup.params.enabled else 0
        self._pending = mask
        if np.isfinite(q).all() and np.isfinite(qd).all():
            self._xE[:] = cyc.kin.fk_E(q)
            self._xdE[:] = cyc.kin.jacobian_E(q) @ qd
        if sup.mode == NORMAL and not mask:
            vim = cyc.vim
            assert vim is not None
            self._V0[:3] = vim.v_OG_G
            self._V0[3:] = vim.w_OG_G
            if self._fade < 1.0:  # after a recovery: fade the estimate in (no jolt)
                self._fade = min(1.0, self._fade + cyc.dt / sup.params.recovery_ramp)
                np.multiply(self._mask0, self._fade, out=cyc.mask)
            cyc.step(q, qd, F)  # -> _control() between the VIM and the controller
        else:
            if sup.mode == NORMAL:
                self._enter_stop(mask, q)
            self._stopped_cycle(q, qd, F, mask)
        if sup.params.enabled and sup.check_torque(self._saturated_now()):
            if sup.mode == NORMAL:
                self._enter_stop(BIT["joint_torque"], q)
        sup.active |= self._pending
        self.tau[:] = cyc.tau
        return self.tau

    # ------------------------------------------------------------------ internals
    def _saturated_now(self) -> bool:
        n = self.controller.saturation_count
        sat = n > self._sat_count
        self._sat_count = n
        return sat

    def _control(self, q, qd, x_ref, xd_ref, xdd_ref, F_a_E_O_hat, out):
        """Called by cycle.step after the VIM stepped: check, then control or stop."""
        sup, cyc = self.supervisor, self.cycle
        vim = cyc.vim
        assert vim is not None
        # passivity residual (module doc of odv.safety.supervisor)
        self._V1[:3] = vim.v_OG_G
        self._V1[3:] = vim.w_OG_G
        F_Ga_G = shift_wrench(cyc.F_Ba_B_hat, self._R_GB, cyc.geometry.p_GB_G)
        self.work += float(F_Ga_G @ (self._V0 + self._V1)) * 0.5 * cyc.dt
        residual = vim.energy() - self.E0 - self.work
        mask = 0
        if sup.params.enabled:
            mask = sup.check_reference(x_ref, xd_ref, xdd_ref, self._xE, cyc.F_Ba_B_hat,
                                       residual)
        if not mask:
            return self.controller.step(q, qd, x_ref, xd_ref, xdd_ref, F_a_E_O_hat, out=out)
        self._pending |= mask
        # a bad reference never reaches the motors: stop from the last good state
        self._enter_stop(mask, q, use_measured=True)
        sup.advance_stop()
        return self.controller.step(q, qd, sup.x_stop, sup.xd_stop, sup.xdd_stop, None,
                                    out=out)

    def _enter_stop(self, mask: int, q: np.ndarray, use_measured: bool = False) -> None:
        sup, cyc = self.supervisor, self.cycle
        x0, xd0 = cyc.x_ref, cyc.xd_ref
        off = math.hypot(x0[0] - self._xE[0], x0[1] - self._xE[1])
        if use_measured or not (np.isfinite(x0).all() and np.isfinite(xd0).all()) or \
                off > sup.params.max_tracking_error:
            x0, xd0 = self._xE.copy(), self._xdE.copy()
            if math.isfinite(cyc.x_ref[2]):
                x0[2] = unwrap(x0[2], cyc.x_ref[2])
        sup.begin_stop(self._t, mask, x0, xd0)

    def _stopped_cycle(self, q, qd, F, mask: int) -> None:
        """A cycle in the safe stop: VIM frozen, observer kept current, stop reference."""
        sup, cyc = self.supervisor, self.cycle
        finite_F = bool(np.isfinite(F).all())
        joints_ok = bool(np.isfinite(q).all() and np.isfinite(qd).all())
        if finite_F and joints_ok and sup.params.enabled:
            R_OE = rot_z(self._xE[2])
            v = np.array([self._xdE[0], self._xdE[1], 0.0])
            w = np.array([0.0, 0.0, self._xdE[2]])
            F_hat = cyc.observer.step(F, R_OE, v, w)
            f = F_hat * self._mask0
            if math.sqrt(float(f[:3] @ f[:3])) > sup.params.max_operator_force or \
                    math.sqrt(float(f[3:] @ f[3:])) > sup.params.max_operator_torque:
                mask |= BIT["operator_wrench"]
        self._pending |= mask
        sup.advance_stop()
        cyc.x_ref[:] = sup.x_stop
        cyc.xd_ref[:] = sup.xd_stop
        cyc.xdd_ref[:] = sup.xdd_stop
        self.controller.step(q, qd, sup.x_stop, sup.xd_stop, sup.xdd_stop, None, out=cyc.tau)
        if sup.latched_mask & DAMPED_STOP and joints_ok:
            # the robot cannot follow a reference: hold with joint damping only
            D, lim = sup.params.stop_damping, self.controller.params.robot.torque_limit
            for i in range(3):
                cyc.tau[i] = min(lim[i], max(-lim[i], -D[i] * qd[i]))
            sup.x_stop[:] = self._xE
            sup.x_stop[2] = unwrap(self._xE[2], cyc.x_ref[2])
        if sup.mode == LATCHED:
            return
        if sup.update_clear(self._t, mask) and finite_F and joints_ok and sup.recovered(self._t):
            self._resync(F)

    def _resync(self, F: np.ndarray) -> None:
        """The VIM and the observer re-synchronised to the real object (no jump)."""
        cyc = self.cycle
        g = cyc.geometry
        vim = cyc.vim
        assert vim is not None
        xE, xdE = self._xE, self._xdE
        R_OE = rot_z(xE[2])
        p_OE = np.array([xE[0], xE[1], 0.0])
        v_OE_O = np.array([xdE[0], xdE[1], 0.0])
        w_O = np.array([0.0, 0.0, xdE[2]])
        R_OG = R_OE @ g.R_EG
        p_OG = p_OE - R_OG @ g.p_GE_G
        v_OG_O = v_OE_O + np.cross(w_O, p_OG - p_OE)
        R_OC, p_OC = np.array(vim.R_OC), np.array(vim.p_OC)
        vim.reset(R_OG, p_OG, R_OG.T @ v_OG_O, R_OG.T @ w_O)
        if self.supervisor.params.recentre_on_recovery:
            vim.set_compliance_centre(R_OG, p_OG)
        else:
            vim.set_compliance_centre(R_OC, p_OC)
        # the observer is not reset: it has kept stepping on the (clear) readings during the
        # stop, so its filters are current; the estimate is faded in instead (see step)
        cyc._phi_prev = xE[2]
        self._fade = 0.0
        cyc.mask = np.zeros_like(self._mask0)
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
        self._baseline()
        return True


__all__ = ["SupervisedControlCycle", "set_virtual_params"]
