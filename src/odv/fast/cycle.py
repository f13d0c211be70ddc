"""``FastControlCycle``: ``odv.cycle.ControlCycle`` as one numba call per period.

Same constructor, same ``reset(q, F_m_E)`` / ``step(q_meas, qd_meas, F_m_E_meas) -> tau`` and
the same readable signals (``F_Ba_B_hat``, ``F_a_E_O_hat``, ``x_ref``, ``xd_ref``,
``xdd_ref``, ``tau``; ``observer.snapshot()``, ``vim.p_OG``, ``vim.energy()``,
``controller.status()``). The reference blocks are built from the same parameter dataclasses
(so validation, filter discretisation with python-control and the robot's dynamic
coefficients are theirs) and their derived numbers and initial state are copied into two
float64 arrays; from then on only :func:`odv.fast.kernels.cycle_step` runs.

Limits: the compliance centre stays where :meth:`reset` puts it (as in ``ControlCycle``);
``vim.set_compliance_centre`` with a twist is not available here.
"""

from __future__ import annotations

import pickle

import numpy as np
from numpy.typing import ArrayLike

from odv.control.model_following import ControllerParams, ControllerStatus
from odv.cycle import ControlCycle, ObjectGeometry
from odv.estimation.observer import ObserverParams, ObserverSnapshot
from odv.fast import kernels as K
from odv.virtual.params import VirtualObjectParams

__all__ = ["FastControlCycle", "pack_params", "pack_state"]


def _put(a: np.ndarray, o: int, x) -> None:
    x = np.asarray(x, dtype=float).ravel()
    a[o : o + x.size] = x


def pack_params(ref: ControlCycle) -> np.ndarray:
    """P: every constant of a reset reference cycle's blocks (see odv.fast.kernels)."""
    if ref.vim is None:
        raise RuntimeError("the reference cycle must be reset first")
    P = np.zeros(K.P_SIZE)
    ob = ref.observer
    bank = ob._bank
    _put(P, K.OB_M, ob._m)
    _put(P, K.OB_I, ob._I)
    _put(P, K.OB_R_EB, ob._R_EB)
    _put(P, K.OB_R_BE, ob._R_BE)
    _put(P, K.OB_P_EB_E, ob._p_EB_E)
    _put(P, K.OB_P_BE_B, ob._p_BE_B)
    _put(P, K.OB_MG_O, ob._mg_O)
    _put(P, K.OB_B0, bank._b0)
    _put(P, K.OB_B1, bank._b1)
    _put(P, K.OB_B2, bank._b2)
    _put(P, K.OB_A1, bank._a1)
    _put(P, K.OB_A2, bank._a2)
    P[K.OB_EASY] = float(ob._easy)
    g = ref.geometry
    _put(P, K.CY_MASK, ref.mask)
    _put(P, K.CY_R_GB, ref._R_GB)
    _put(P, K.CY_R_GE, ref._R_GE)
    _put(P, K.CY_P_GB_G, g.p_GB_G)
    _put(P, K.CY_P_GE_G, g.p_GE_G)
    _put(P, K.CY_R_EB, g.R_EB)
    _put(P, K.CY_P_EB_E, g.p_EB_E)
    vm = ref.vim
    if vm._C_moving:
        raise NotImplementedError("FastControlCycle keeps the compliance centre at rest")
    _put(P, K.VM_M, vm._m)
    _put(P, K.VM_I, vm._I)
    _put(P, K.VM_I_INV, vm._I_inv)
    _put(P, K.VM_K_P, vm._K_P)
    _put(P, K.VM_D_P, vm._D_P)
    _put(P, K.VM_K_T, vm._K_T)
    _put(P, K.VM_D_T, vm._D_T)
    _put(P, K.VM_MG_O, vm._mg_O)
    P[K.VM_AXES_C] = float(vm._axes_C)
    P[K.VM_EULER] = float(vm._euler)
    P[K.VM_SIN_MIN] = vm._sin_min
    P[K.VM_H] = vm._h
    P[K.VM_SUBSTEPS] = vm.substeps
    _put(P, K.VM_P_C, vm._pCt)
    _put(P, K.VM_Q_C, vm._qCt)
    _put(P, K.VM_R_C, vm._RC)
    _put(P, K.VM_QCONJ_C, vm._qconjC)
    c = ref.controller
    m = c.model
    p = c.params
    P[K.CT_DT] = c.dt
    P[K.CT_KP] = c._kp
    P[K.CT_KD] = c._kd
    _put(P, K.CT_TAU_MAX, c._tau_max)
    P[K.CT_DOB_A] = c._dob_a
    P[K.CT_ELBOW] = p.elbow
    P[K.CT_FFW] = float(p.friction_feedforward)
    P[K.CT_FSMOOTH] = p.friction_smoothing
    P[K.CT_HFC] = float(p.handling_force_compensation)
    P[K.CT_DC] = float(p.disturbance_cancellation)
    P[K.CT_STHR] = p.singular_threshold
    P[K.CT_DLS] = p.dls_damping_max
    P[K.CT_HOLD] = float(p.nan_policy == "hold")
    _put(P, K.CT_NAN_D, p.nan_damping)
    _put(P, K.CT_L, (m.l1, m.l2, m.l3))
    _put(P, K.CT_AB, (m._a01, m._b01, m._a02, m._b02, m._a12, m._b12))
    _put(P, K.CT_DIAG, (m._d0, m._d1, m._d2))
    _put(P, K.CT_ARM, m.armature)
    _put(P, K.CT_VISC, m.params.viscous)
    _put(P, K.CT_COUL, m.params.coulomb)
    if (m.l1, m.l2, m.l3) != (ref.kin.l1, ref.kin.l2, ref.kin.l3):
        raise ValueError("cycle kinematics and controller model differ")
    return P


def pack_state(ref: ControlCycle, S: np.ndarray | None = None) -> np.ndarray:
    """S: the state of a reference cycle (after reset, or after any number of steps)."""
    if ref.vim is None:
        raise RuntimeError("the reference cycle must be reset first")
    S = np.zeros(K.S_SIZE) if S is None else S
    ob = ref.observer
    _put(S, K.SO_S1, ob._bank._s1)
    _put(S, K.SO_S2, ob._bank._s2)
    _put(S, K.SO_Y, ob._y)
    _put(S, K.SO_U, ob._u)
    _put(S, K.SO_FHAT, ob._F_hat)
    _put(S, K.SO_FBM, ob._F_Bm)
    _put(S, K.SO_R_OB, ob._R_OB)
    _put(S, K.SC_F_BA_B_HAT, ref.F_Ba_B_hat)
    _put(S, K.SC_F_A_E_O_HAT, ref.F_a_E_O_hat)
    _put(S, K.SC_X_REF, ref.x_ref)
    _put(S, K.SC_XD_REF, ref.xd_ref)
    _put(S, K.SC_XDD_REF, ref.xdd_ref)
    _put(S, K.SC_TAU, ref.tau)
    S[K.SC_PHI_PREV] = ref._phi_prev
    S[K.SC_READY] = 1.0
    vm = ref.vim
    _put(S, K.SV_Y, vm._y)
    _put(S, K.SV_R, vm._R)
    _put(S, K.SV_ACC, vm._acc)
    S[K.SV_LAST_SIN] = vm._last_sin
    S[K.SV_SING_COUNT] = vm.singular_count
    S[K.SV_SINGULAR] = float(vm._singular)
    S[K.SV_TIME] = vm.time
    c = ref.controller
    for off, arr in ((K.ST_Q_REF, c._q_ref), (K.ST_QD_REF, c._qd_ref),
                     (K.ST_QDD_REF, c._qdd_ref), (K.ST_D_HAT, c._d_hat),
                     (K.ST_TAU_H, c._tau_h), (K.ST_TAU_CMD, c._tau_cmd), (K.ST_TAU, c._tau),
                     (K.ST_P_PREV, c._p_prev), (K.ST_U_PREV, c._u_prev)):
        _put(S, off, arr)
    S[K.ST_HAVE_REF] = float(c._have_ref)
    S[K.ST_DOB_PRIMED] = float(c._dob_primed)
    S[K.ST_MANIP] = c._manip
    S[K.ST_SINGULAR] = float(c._singular)
    S[K.ST_UNREACHABLE] = float(c._unreachable)
    S[K.ST_SATURATED] = float(c._saturated)
    S[K.ST_STEPS] = c.steps
    S[K.ST_SING_COUNT] = c.singular_count
    S[K.ST_UNREACH_COUNT] = c.unreachable_count
    S[K.ST_SAT_COUNT] = c.saturation_count
    S[K.ST_NONFINITE_COUNT] = c.nonfinite_count
    return S


_REF_CACHE: dict[bytes, ControlCycle] = {}
_RESET_CACHE: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}


def _reference_cycle(*args) -> ControlCycle:
    """The reference cycle for these parameters, built once per process (its constructors
    discretise 19 filters with python-control: ~0.1-0.4 s). FastControlCycle only reads it in
    reset() (it is reset there, never stepped), so instances may share it."""
    key = pickle.dumps(args)
    ref = _REF_CACHE.get(key)
    if ref is None:
        if len(_REF_CACHE) > 64:
            _REF_CACHE.clear()
            _RESET_CACHE.clear()
        ref = _REF_CACHE[key] = ControlCycle(*args)
        ref._odv_fast_key = key  # type: ignore[attr-defined]
    return ref


def _reset_arrays(ref: ControlCycle, q: ArrayLike, F_m_E: ArrayLike) -> tuple:
    """(P, S) of ``ref`` reset at (q, F_m_E): computed once per process per parameter set
    and inputs (ControlCycle.reset costs ~1 ms: validation, eigen-decompositions,
    quaternions), then copied. A reset is a function of these inputs only."""
    qa, Fa = np.asarray(q, dtype=float), np.asarray(F_m_E, dtype=float)
    key = (ref._odv_fast_key, qa.shape, qa.tobytes(), Fa.shape,  # type: ignore[attr-defined]
           Fa.tobytes())
    hit = _RESET_CACHE.get(key)
    if hit is None:
        ref.reset(q, F_m_E)
        if len(_RESET_CACHE) > 256:
            _RESET_CACHE.clear()
        hit = _RESET_CACHE[key] = (pack_params(ref), pack_state(ref))
    return hit


def _ro(a: np.ndarray) -> np.ndarray:
    v = a.view()
    v.flags.writeable = False
    return v


class _ObserverView:
    """Read-only window on the observer's part of the state (HandlingWrenchObserver API)."""

    def __init__(self, S: np.ndarray) -> None:
        self._S = S

    @property
    def F_Ba_B_hat(self) -> np.ndarray:
        return self._S[K.SO_FHAT : K.SO_FHAT + 6].copy()

    @property
    def R_OB(self) -> np.ndarray:
        return self._S[K.SO_R_OB : K.SO_R_OB + 9].reshape(3, 3).copy()

    def snapshot(self) -> ObserverSnapshot:
        S = self._S
        u, y = S[K.SO_U : K.SO_U + 18], S[K.SO_Y : K.SO_Y + 18]
        return ObserverSnapshot(
            v_OB_B=u[0:3].copy(), w_OB_B=u[3:6].copy(), a_bar_B=y[0:3].copy(),
            dw_bar_B=y[3:6].copy(), nonlinear_bar_B=y[6:12].copy(),
            F_Bm_B=S[K.SO_FBM : K.SO_FBM + 6].copy(), F_Bm_bar_B=y[12:18].copy(),
            F_Ba_B_hat=S[K.SO_FHAT : K.SO_FHAT + 6].copy(),
        )


class _VirtualModelView:
    """Read-only window on the virtual model's state (VirtualModel's output API)."""

    def __init__(self, P: np.ndarray, S: np.ndarray, dt: float) -> None:
        self._P, self._S = P, S
        self.dt = dt

    @property
    def p_OG(self) -> np.ndarray:
        return _ro(self._S[K.SV_Y : K.SV_Y + 3])

    @property
    def quat_OG_wxyz(self) -> np.ndarray:
        return _ro(self._S[K.SV_Y + 3 : K.SV_Y + 7])

    @property
    def v_OG_G(self) -> np.ndarray:
        return _ro(self._S[K.SV_Y + 7 : K.SV_Y + 10])

    @property
    def w_OG_G(self) -> np.ndarray:
        return _ro(self._S[K.SV_Y + 10 : K.SV_Y + 13])

    @property
    def R_OG(self) -> np.ndarray:
        return _ro(self._S[K.SV_R : K.SV_R + 9].reshape(3, 3))

    @property
    def dv_OG_G(self) -> np.ndarray:
        return _ro(self._S[K.SV_ACC : K.SV_ACC + 3])

    @property
    def dw_OG_G(self) -> np.ndarray:
        return _ro(self._S[K.SV_ACC + 3 : K.SV_ACC + 6])

    @property
    def p_OC(self) -> np.ndarray:
        return _ro(self._P[K.VM_P_C : K.VM_P_C + 3])

    @property
    def R_OC(self) -> np.ndarray:
        return _ro(self._P[K.VM_R_C : K.VM_R_C + 9].reshape(3, 3))

    @property
    def time(self) -> float:
        return float(self._S[K.SV_TIME])

    @property
    def singular_count(self) -> int:
        return int(self._S[K.SV_SING_COUNT])

    @property
    def singular(self) -> bool:
        return bool(self._S[K.SV_SINGULAR])

    @property
    def sin_dtheta_min(self) -> float:
        return float(self._S[K.SV_LAST_SIN])

    def energy(self) -> float:
        return float(K.vim_energy(self._P, self._S))


class _ControllerView:
    """Read-only window on the controller's state (ModelFollowingController.status())."""

    def __init__(self, S: np.ndarray, params: ControllerParams, dt: float) -> None:
        self._S = S
        self.params = params
        self.dt = dt

    @property
    def d_hat(self) -> np.ndarray:
        return self._S[K.ST_D_HAT : K.ST_D_HAT + 3].copy()

    @property
    def steps(self) -> int:
        return int(self._S[K.ST_STEPS])

    def status(self) -> ControllerStatus:
        S = self._S

        def ro(o: int) -> np.ndarray:
            b = S[o : o + 3].copy()
            b.setflags(write=False)
            return b

        return ControllerStatus(
            q_ref=ro(K.ST_Q_REF), qd_ref=ro(K.ST_QD_REF), qdd_ref=ro(K.ST_QDD_REF),
            tau_cmd=ro(K.ST_TAU_CMD), tau=ro(K.ST_TAU), tau_handling=ro(K.ST_TAU_H),
            d_hat=ro(K.ST_D_HAT), manipulability=float(S[K.ST_MANIP]),
            singular=bool(S[K.ST_SINGULAR]), unreachable=bool(S[K.ST_UNREACHABLE]),
            saturated=bool(S[K.ST_SATURATED]), steps=int(S[K.ST_STEPS]),
            singular_count=int(S[K.ST_SING_COUNT]),
            unreachable_count=int(S[K.ST_UNREACH_COUNT]),
            saturation_count=int(S[K.ST_SAT_COUNT]),
            nonfinite_count=int(S[K.ST_NONFINITE_COUNT]),
        )


class FastControlCycle:
    """Observer -> virtual model -> controller in one compiled call (see module doc).

    ``step`` takes float64 arrays (anything else is converted first) and returns ``tau``,
    a read-only view that the next step overwrites (copy it to keep it).
    """

    def __init__(
        self,
        virtual: VirtualObjectParams,
        observer: ObserverParams,
        controller: ControllerParams,
        dt: float,
        geometry: ObjectGeometry | None = None,
        planar_mask: bool = True,
    ) -> None:
        self._ref = ref = _reference_cycle(virtual, observer, controller, dt, geometry,
                                           planar_mask)
        self.dt = ref.dt
        self.geometry = ref.geometry
        self.virtual_params = ref.virtual_params
        self.kin = ref.kin
        self.mask = ref.mask
        self._P = np.zeros(K.P_SIZE)
        self._S = np.zeros(K.S_SIZE)
        S = self._S
        self.F_Ba_B_hat = _ro(S[K.SC_F_BA_B_HAT : K.SC_F_BA_B_HAT + 6])
        self.F_a_E_O_hat = _ro(S[K.SC_F_A_E_O_HAT : K.SC_F_A_E_O_HAT + 6])
        self.x_ref = _ro(S[K.SC_X_REF : K.SC_X_REF + 3])
        self.xd_ref = _ro(S[K.SC_XD_REF : K.SC_XD_REF + 3])
        self.xdd_ref = _ro(S[K.SC_XDD_REF : K.SC_XDD_REF + 3])
        self.tau = _ro(S[K.SC_TAU : K.SC_TAU + 3])
        self.observer = _ObserverView(S)
        self.controller = _ControllerView(S, controller, dt)
        self.vim: _VirtualModelView | None = None

    @property
    def params_array(self) -> np.ndarray:
        """The packed parameters P (read-only view)."""
        return _ro(self._P)

    @property
    def state_array(self) -> np.ndarray:
        """The packed state S (read-only view)."""
        return _ro(self._S)

    def reset(self, q: ArrayLike, F_m_E: ArrayLike) -> None:
        """As ControlCycle.reset: at rest at ``q`` holding the object (reading ``F_m_E``)."""
        P, S = _reset_arrays(self._ref, q, F_m_E)
        self._P[:] = P
        self._S[:] = S
        self.vim = _VirtualModelView(self._P, self._S, self.dt)

    def step(self, q_meas: ArrayLike, qd_meas: ArrayLike, F_m_E_meas: ArrayLike) -> np.ndarray:
        if self.vim is None:
            raise RuntimeError("FastControlCycle.reset() must be called before step()")
        if type(q_meas) is not np.ndarray:
            q_meas = np.asarray(q_meas, dtype=np.float64)
        if type(qd_meas) is not np.ndarray:
            qd_meas = np.asarray(qd_meas, dtype=np.float64)
        if type(F_m_E_meas) is not np.ndarray:
            F_m_E_meas = np.asarray(F_m_E_meas, dtype=np.float64)
        K.cycle_step(self._P, self._S, q_meas, qd_meas, F_m_E_meas)
        return self.tau


def warm_up() -> float:
    """Compile (or load from the cache) every cycle kernel; returns the seconds it took."""
    import time

    t0 = time.perf_counter()
    c = FastControlCycle(VirtualObjectParams(), ObserverParams(), ControllerParams(), 0.002)
    c.reset((0.0, 1.2, 0.9), np.zeros(6))
    c.step(np.array([0.0, 1.2, 0.9]), np.zeros(3), np.zeros(6))
    c.vim.energy()  # type: ignore[union-attr]
    return time.perf_counter() - t0
