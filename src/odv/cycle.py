"""One control cycle, for any arm, as a robot driver calls it every period (no simulator here).

    encoders q, qd + F/T reading ^E F_m
      -> robot model: E's pose, twist, J, J_dot qd, M, c at (q, qd)         (odv.robot)
      -> observer: ^B F_hat_Ba (eq. 19)                                      (odv.estimation)
      -> the directions the robot renders (eq. 27's mask, from the robot's J), moved to G
         (eq. 26)
      -> virtual model: one step (eqs. 2-10)                                 (odv.virtual)
      -> E's reference: the point E fixed in the virtual object G
      -> model-following controller: joint torques, or, with the position interface,
         joint position and velocity targets for the robot's own servo       (odv.control)

Each block owns its parameter and state arrays; :func:`cycle_step` runs them all in one
compiled call on those arrays (the same kernels the blocks' own ``step`` methods run), so the
cycle costs a few microseconds from Python.

At the boundary (:meth:`ControlCycle.step`): any array-like of the right shape is taken,
converted once to float64; a wrong shape is a ``ValueError`` naming the argument. Three
float64 vectors of the right lengths go straight into one compiled call (:func:`cycle_entry`,
which checks the lengths before it reads anything); it exists in one version only, for
float64 contiguous vectors, so another dtype or layout is converted first and never compiled
inside ``step()``. The torque is written by that call into a new array, or into the caller's
``out`` (``step(q, qd, F, out=tau)``: a writable float64 vector of n, refused otherwise). A
sample that is not finite or is absurd (|q| > ``MAX_ABS_Q`` rad, |qd| > ``MAX_ABS_QD`` rad/s, a
wrench component above ``MAX_ABS_WRENCH``) is not used: the observer and the virtual model
hold, the controller gives its safe output (odv.control.task_space.controller_fallback) and
the sample is counted in ``bad_samples``. The torque that leaves is always finite and within
the robot's limits. A missing reading is a NaN: a numpy masked array of float64 goes into
the compiled call as its data (the mask is not looked at on that path, which costs nothing
for the plain arrays a driver passes).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np
from numba import njit, typeof
from numpy.typing import ArrayLike, NDArray

from odv import validation as val
from odv.arrays import float_array, require_sample, writable
from odv.control import passivity as PO
from odv.control import task_space as TS
from odv.control.task_space import MAX_ABS_Q, MAX_ABS_QD, ControllerParams, ModelFollowingController
from odv.errors import ParameterError
from odv.estimation import kernel as OK
from odv.estimation.observer import HandlingWrenchObserver, ObserverParams
from odv.fpmode import flush_subnormals, restore_mode
from odv.robot import kernel as RK
from odv.robot.ccall import borrowed, f64_array
from odv.robot.model import RobotModel
from odv.spatial.kernel import cross, mtv, mv
from odv.spatial.rotation import is_rotation
from odv.virtual import kernel as VK
from odv.virtual.model import VirtualModel
from odv.virtual.params import VirtualObjectParams

Array = NDArray[np.float64]

__all__ = ["ControlCycle", "ObjectGeometry", "MAX_ABS_Q", "MAX_ABS_QD", "MAX_ABS_WRENCH"]

#: a measured wrench component (N, N m) beyond this is not a reading of a wrist sensor; with
#: MAX_ABS_Q (rad) and MAX_ABS_QD (rad/s) of the controller, the sample is refused (module doc)
MAX_ABS_WRENCH = 1.0e5

_empty = np.empty


@dataclasses.dataclass(frozen=True)
class ObjectGeometry:
    """Where the virtual object's frame G sits on the held object, seen from the sensor E.

    ``R_EG``: G's axes in E; ``p_EG_E`` (m): G's origin from E, in E. E's reference is the
    point E fixed in G (the robot holds the virtual object where it holds the real one).
    The real object's centre of gravity B is the observer's (``ObserverParams.R_EB``,
    ``p_EB_E``).
    """

    R_EG: ArrayLike = dataclasses.field(default_factory=lambda: np.eye(3))
    p_EG_E: ArrayLike = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        R = val.finite_array("R_EG", self.R_EG, (3, 3))
        if not is_rotation(R, tol=1e-6):
            raise ParameterError("R_EG", "must be a rotation matrix (orthonormal, det +1)",
                                 self.R_EG)
        object.__setattr__(self, "R_EG", R)
        p = val.finite_array("p_EG_E", self.p_EG_E, (3,))
        if np.abs(p).max() > 10.0:
            raise ParameterError("p_EG_E", "must be within 10 m of the sensor", self.p_EG_E)
        object.__setattr__(self, "p_EG_E", p)


# ---------------------------------------------------------------- layout of the cycle's arrays
# P: geometry and the rendered-direction projector; S: the signals of the last cycle.
P_R_EB, P_P_EB_E, P_R_EG, P_P_EG_E, P_PI = 0, 9, 12, 21, 24  # PI: B B^T, 6x6 row-major
P_PO = 60  # the passivity observer's parameters (odv.control.passivity)
P_SIZE = P_PO + PO.PO_P_SIZE
(S_F_BA_B_HAT, S_F_A_E_O_HAT, S_F_GA_G, S_P_REF, S_R_REF, S_V_REF, S_A_REF, S_R_OB, S_R_OG,
 S_TMP) = (0, 6, 12, 18, 21, 30, 36, 42, 51, 60)
S_BAD, S_READY = 66, 67
S_PO = 68  # the passivity observer's state (then its n joint rates, at S_SIZE)
S_SIZE = S_PO + PO.PO_S_SIZE
# CI: cycle_entry's first argument, in place of (W, O, RI): each array argument costs about
# 40 ns of a call from Python. The workspace W's address and size, the torque's offset in W,
# W's offsets O (the nine blocks of ControlCycle._adopt), then the robot's RI.
CI_W, CI_NW, CI_TAU, CI_O = 0, 1, 2, 3
CI_RI = CI_O + 10


@njit(cache=True, error_model="numpy", inline="always")
def _views(W, O):
    return (W[O[0]:O[1]], W[O[1]:O[2]], W[O[2]:O[3]], W[O[3]:O[4]], W[O[4]:O[5]],
            W[O[5]:O[6]], W[O[6]:O[7]], W[O[7]:O[8]], W[O[8]:O[9]])


@njit(cache=True, error_model="numpy")
def _sample_ok(n, q, qd, F):
    return sample_ok(n, q, qd, F)


@njit(cache=True, error_model="numpy", inline="always")
def sample_ok(n, q, qd, F):
    """q, qd, F finite and within MAX_ABS_* (module doc)."""
    ok = True
    for i in range(n):
        if not (abs(q[i]) <= MAX_ABS_Q and abs(qd[i]) <= MAX_ABS_QD):  # False for NaN
            ok = False
    for i in range(6):
        if not abs(F[i]) <= MAX_ABS_WRENCH:
            ok = False
    return ok


@njit(cache=True, error_model="numpy")
def cycle_step(W, O, RI, q, qd, F):
    """One cycle on the blocks' arrays, all views into the workspace W at the offsets O
    (:meth:`ControlCycle.reset`); the torque lands in the controller's state."""
    W, O, RI, q, qd, F = borrowed((W, O, RI, q, qd, F))  # no reference counting below
    if not sample_ok(RI[RK.I_N], q, qd, F):
        stage_hold(W, O, RI, qd)
        return
    _observe(W, O, RI, q, qd, F)
    Pc, Sc, Po, So, Pv, Sv, Pk, Sk, RW = _views(W, O)
    if Sc[S_PO + PO.PO_S_STOP] == 0.0:
        _virtual(W, O)
    if Sc[S_PO + PO.PO_S_STOP] != 0.0:  # the passivity observer's safe stop: the virtual
        TS.gravity_hold(Pk, Sk, RW, RI, qd, 0, Pc[P_PO + PO.PO_P_STOP_DAMPING])  # model
        return  # frozen, gravity compensation and the stop's damping
    TS.command_step(Pk, Sk, RW, RI, q, 0, qd, 0, Sc, S_P_REF, S_R_REF, S_V_REF, S_A_REF, Sc,
                    S_F_A_E_O_HAT, True)


@njit(cache=True, error_model="numpy")
def cycle_entry(CI, q, qd, F, out):
    """:func:`cycle_step` on the workspace CI describes (ControlCycle's), after checking the
    inputs' lengths (n, n, 6, and n for ``out``), then the torque copied into ``out``:
    returns 0, or the position (1 to 4) of the first argument of a wrong length (nothing is
    then run)."""
    CI, q, qd, F, out = borrowed((CI, q, qd, F, out))
    W = f64_array(CI[CI_W], CI[CI_NW])
    O, RI = CI[CI_O:CI_RI], CI[CI_RI:]
    n = RI[RK.I_N]
    if q.shape[0] != n:
        return 1
    if qd.shape[0] != n:
        return 2
    if F.shape[0] != 6:
        return 3
    if out.shape[0] != n:
        return 4
    mode = flush_subnormals()  # a robot at rest must not slow the cycle down (odv.fpmode)
    cycle_step(W, O, RI, q, qd, F)
    restore_mode(mode)
    tau = CI[CI_TAU]
    for i in range(n):
        out[i] = W[tau + i]
    return 0


def _bind_entry() -> Callable[..., int]:
    """:func:`cycle_entry`, whose one version (float64 contiguous vectors) is loaded, or
    compiled, on the first call here; compiling any other is then disabled: a call with
    another type is a TypeError, never a compile."""
    if not cycle_entry.signatures:
        v = np.zeros(1)
        CI = np.zeros(1, dtype=np.int64)
        cycle_entry.compile((typeof(CI), typeof(v), typeof(v), typeof(v), typeof(v)))
        cycle_entry.disable_compile()
    return cycle_entry


def _not_ready(CI, q, qd, F, out) -> int:  # noqa: ANN001 - ControlCycle.step before reset()
    raise RuntimeError("ControlCycle.reset() must be called before step()")


@njit(cache=True, error_model="numpy")
def stage_hold(W, O, RI, qd):
    """A refused sample: counted; the controller's safe output (observer and VIM hold)."""
    W, O, RI, qd = borrowed((W, O, RI, qd))
    Pc, Sc, Po, So, Pv, Sv, Pk, Sk, RW = _views(W, O)
    Sc[S_BAD] += 1.0
    TS.fallback_at_last_good(Pk, Sk, RW, RI, qd, 0)


@njit(cache=True, error_model="numpy")
def stage_observe(W, O, RI, q, qd, F):
    """The robot at (q, qd), the observer, the estimate at E, B and G (no VIM step)."""
    _observe(*borrowed((W, O, RI, q, qd, F)))


@njit(cache=True, error_model="numpy")
def stage_virtual(W, O):
    """One VIM step with the estimate at G, then E's reference."""
    _virtual(*borrowed((W, O)))


@njit(cache=True, error_model="numpy")
def stage_control(W, O, RI, q, qd, X, use_F):
    """The controller on the reference at X (p 0:3, R 3:12, V 12:18, A 18:24) with the robot
    as the last stage_observe evaluated it; with ``use_F`` the estimate is compensated."""
    W, O, RI, q, qd, X = borrowed((W, O, RI, q, qd, X))
    Pc, Sc, Po, So, Pv, Sv, Pk, Sk, RW = _views(W, O)
    TS.command_step(Pk, Sk, RW, RI, q, 0, qd, 0, X, 0, 3, 12, 18, Sc, S_F_A_E_O_HAT, use_F)


@njit(cache=True, error_model="numpy")
def _observe(W, O, RI, q, qd, F):
    Pc, Sc, Po, So, Pv, Sv, Pk, Sk, RW = _views(W, O)
    RK.robot_eval(RI, RW, q, 0, qd, 0)
    oR, oV = RI[RK.I_R], RI[RK.I_V]
    # observer (eq. 19)
    OK.observer_step(Po, So, F, 0, RW, oR, RW[oV], RW[oV + 1], RW[oV + 2], RW[oV + 3],
                     RW[oV + 4], RW[oV + 5])
    # the passivity observer's energies at the hand port, through the sensor and the drives
    if Pc[P_PO + PO.PO_P_ON] != 0.0:  # (the call of ten arrays costs even when it is off)
        PO.po_observe(Pc, P_PO, Sc, S_PO, Po, So, Pk, Sk, RW, RI, qd, 0)
    # the estimate at B moved to E in O: f_O = R_OB f_B, n_E = R_OB n_B + p_EB_O x f_O
    Fh = OK.S_FHAT
    rb = S_R_OB
    for i in range(3):
        for j in range(3):
            Sc[rb + 3 * i + j] = (RW[oR + 3 * i] * Pc[P_R_EB + j]
                                  + RW[oR + 3 * i + 1] * Pc[P_R_EB + 3 + j]
                                  + RW[oR + 3 * i + 2] * Pc[P_R_EB + 6 + j])
    f0, f1, f2 = mv(Sc, rb, So[Fh], So[Fh + 1], So[Fh + 2])
    n0, n1, n2 = mv(Sc, rb, So[Fh + 3], So[Fh + 4], So[Fh + 5])
    pe = P_P_EB_E
    b0, b1, b2 = mv(RW, oR, Pc[pe], Pc[pe + 1], Pc[pe + 2])  # p_EB_O
    c0, c1, c2 = cross(b0, b1, b2, f0, f1, f2)
    t = S_TMP
    Sc[t], Sc[t + 1], Sc[t + 2], Sc[t + 3], Sc[t + 4], Sc[t + 5] = (f0, f1, f2, n0 + c0,
                                                                     n1 + c1, n2 + c2)
    # only what the robot can render (eq. 27 for a planar robot): F_E <- B B^T F_E
    Fa = S_F_A_E_O_HAT
    for i in range(6):
        s = 0.0
        for j in range(6):
            s += Pc[P_PI + 6 * i + j] * Sc[t + j]
        Sc[Fa + i] = s
    fa0, fa1, fa2 = Sc[Fa], Sc[Fa + 1], Sc[Fa + 2]
    c0, c1, c2 = cross(b0, b1, b2, fa0, fa1, fa2)
    na0, na1, na2 = Sc[Fa + 3] - c0, Sc[Fa + 4] - c1, Sc[Fa + 5] - c2
    Fb = S_F_BA_B_HAT  # the same (masked) estimate back at B, in B, for the logs
    Sc[Fb], Sc[Fb + 1], Sc[Fb + 2] = mtv(Sc, rb, fa0, fa1, fa2)
    Sc[Fb + 3], Sc[Fb + 4], Sc[Fb + 5] = mtv(Sc, rb, na0, na1, na2)
    # moved to G (eq. 26), in G: R_OG = R_OE R_EG, n_G = R_GO (n_E - p_EG_O x f)
    rg = S_R_OG
    for i in range(3):
        for j in range(3):
            Sc[rg + 3 * i + j] = (RW[oR + 3 * i] * Pc[P_R_EG + j]
                                  + RW[oR + 3 * i + 1] * Pc[P_R_EG + 3 + j]
                                  + RW[oR + 3 * i + 2] * Pc[P_R_EG + 6 + j])
    pg = P_P_EG_E
    g0, g1, g2 = mv(RW, oR, Pc[pg], Pc[pg + 1], Pc[pg + 2])  # p_EG_O
    c0, c1, c2 = cross(g0, g1, g2, fa0, fa1, fa2)
    Fg = S_F_GA_G
    Sc[Fg], Sc[Fg + 1], Sc[Fg + 2] = mtv(Sc, rg, fa0, fa1, fa2)
    Sc[Fg + 3], Sc[Fg + 4], Sc[Fg + 5] = mtv(Sc, rg, Sc[Fa + 3] - c0, Sc[Fa + 4] - c1,
                                             Sc[Fa + 5] - c2)


@njit(cache=True, error_model="numpy")
def _virtual(W, O):
    Pc, Sc, Po, So, Pv, Sv, Pk, Sk, RW = _views(W, O)
    pg = P_P_EG_E
    Fg = S_F_GA_G
    # the passivity observer at the hand port; its controller damps the VIM's input
    if Pc[P_PO + PO.PO_P_ON] != 0.0:
        PO.po_control(Pc, P_PO, Sc, S_PO, Pv, Sv, Sc, Fg)
    # virtual model (eqs. 2-10)
    VK.vim_step(Pv, Sv, Sc, Fg)
    # E's reference: the point E fixed in G, r = p_GE_G = -R_EG^T p_EG_E
    r0, r1, r2 = mtv(Pc, P_R_EG, -Pc[pg], -Pc[pg + 1], -Pc[pg + 2])
    y, R = VK.S_Y, VK.S_R
    v0, v1, v2 = Sv[y + 7], Sv[y + 8], Sv[y + 9]
    w0, w1, w2 = Sv[y + 10], Sv[y + 11], Sv[y + 12]
    dw0, dw1, dw2 = Sv[VK.S_ACC + 3], Sv[VK.S_ACC + 4], Sv[VK.S_ACC + 5]
    cw0, cw1, cw2 = cross(w0, w1, w2, v0, v1, v2)
    aG0, aG1, aG2 = Sv[VK.S_ACC] + cw0, Sv[VK.S_ACC + 1] + cw1, Sv[VK.S_ACC + 2] + cw2
    wr0, wr1, wr2 = cross(w0, w1, w2, r0, r1, r2)
    Rr0, Rr1, Rr2 = mv(Sv, R, r0, r1, r2)
    Sc[S_P_REF], Sc[S_P_REF + 1], Sc[S_P_REF + 2] = Sv[y] + Rr0, Sv[y + 1] + Rr1, Sv[y + 2] + Rr2
    for i in range(3):  # R_ref = R_OG R_GE = R_OG R_EG^T
        for j in range(3):
            Sc[S_R_REF + 3 * i + j] = (Sv[R + 3 * i] * Pc[P_R_EG + 3 * j]
                                       + Sv[R + 3 * i + 1] * Pc[P_R_EG + 3 * j + 1]
                                       + Sv[R + 3 * i + 2] * Pc[P_R_EG + 3 * j + 2])
    V = S_V_REF
    Sc[V], Sc[V + 1], Sc[V + 2] = mv(Sv, R, v0 + wr0, v1 + wr1, v2 + wr2)
    Sc[V + 3], Sc[V + 4], Sc[V + 5] = mv(Sv, R, w0, w1, w2)
    e0, e1, e2 = cross(dw0, dw1, dw2, r0, r1, r2)
    h0, h1, h2 = cross(w0, w1, w2, wr0, wr1, wr2)
    A = S_A_REF
    Sc[A], Sc[A + 1], Sc[A + 2] = mv(Sv, R, aG0 + e0 + h0, aG1 + e1 + h1, aG2 + e2 + h2)
    Sc[A + 3], Sc[A + 4], Sc[A + 5] = mv(Sv, R, dw0, dw1, dw2)


class ControlCycle:
    """Observer -> virtual model -> controller for the robot ``robot``, once per ``dt``.

    ``rendered``: "robot" passes to the virtual model only the components of the estimate in
    the twist directions the robot spans at E at reset (the planar SCARA: v_x, v_y, w_z, eq.
    27); "all" passes all six (the controller renders the robot's directions either way).
    ``reset(q, F_m_E)`` starts at rest holding the object (sensor reading F_m_E): the virtual
    object where the real one is, C at G, zero estimate (a q or F_m_E that ``step`` would
    refuse as a sample is a ParameterError, and nothing is changed). ``step(q, qd, F_m_E) ->
    tau`` (N m).
    The signals of the last cycle stay readable (``F_Ba_B_hat``, ``F_a_E_O_hat``, ``p_ref``,
    ``R_ref``, ``V_ref``, ``A_ref``, ``tau``, ``bad_samples``) and the blocks are
    ``observer``, ``vim``, ``controller``. What a driver sends to the robot is ``interface``:
    "torque" sends ``tau``, "position" sends ``q_cmd`` and ``qd_cmd`` (``tau`` is then 0).
    """

    def __init__(self, robot: RobotModel, virtual: VirtualObjectParams,
                 observer: ObserverParams, controller: ControllerParams, dt: float,
                 geometry: ObjectGeometry, rendered: str = "robot",
                 passivity: PO.PassivityParams | None = None) -> None:
        self.dt = val.positive("dt", dt, "s")
        if self.dt > 1.0:
            raise ParameterError("dt", "must be <= 1 s (a control period)", dt)
        try:
            controller.check_rate(self.dt)
        except ParameterError as err:
            raise err.within("controller") from None
        self.robot = robot
        self.geometry = geometry
        self.virtual_params = virtual
        self.rendered = val.one_of("rendered", rendered, ("robot", "all"))
        self.observer = HandlingWrenchObserver(observer, self.dt)
        self.controller_params = controller
        self._controller: ModelFollowingController | None = None
        self._vim: VirtualModel | None = None
        self.P = np.zeros(P_SIZE)
        self.P[P_R_EB:P_R_EB + 9] = np.asarray(observer.R_EB).ravel()
        self.P[P_P_EB_E:P_P_EB_E + 3] = observer.p_EB_E
        self.P[P_R_EG:P_R_EG + 9] = np.asarray(geometry.R_EG).ravel()
        self.P[P_P_EG_E:P_P_EG_E + 3] = geometry.p_EG_E
        self.passivity = passivity or PO.PassivityParams()
        rho2 = PO.radius_of_gyration_sq(virtual.mass, np.asarray(virtual.inertia_G))
        self.P[P_PO:P_PO + PO.PO_P_SIZE] = self.passivity.pack(rho2, self.dt)
        self.S = np.zeros(S_SIZE + robot.n)
        self._n = robot.n
        self.CI: NDArray[np.int64] | None = None  # cycle_entry's workspace (reset())
        # the last cycle's outputs read zero before the first reset, as the other signals do
        self._tau = self._q_cmd = self._qd_cmd = np.zeros(robot.n)
        self._entry = _not_ready  # the compiled cycle, bound by reset()

    # ------------------------------------------------------------------ set-up
    def reset(self, q: ArrayLike, F_m_E: ArrayLike) -> None:
        qa = float_array("q", q, (self._n,))
        Fa = float_array("F_m_E", F_m_E, (6,))
        # as step() refuses a sample, before any block changes (a q of 1e300 put the
        # virtual object at a pose of no meaning, driven at full torque from then on)
        require_sample(("q", qa, MAX_ABS_Q), ("F_m_E", Fa, MAX_ABS_WRENCH))
        st = self.robot.evaluate(qa)
        B = self.robot.rendered_basis(qa)  # the directions the controller renders
        # what of the estimate drives the VIM: those directions (eq. 27), or all six
        self.P[P_PI:P_PI + 36] = (B @ B.T if self.rendered == "robot" else np.eye(6)).ravel()
        k = self._controller
        if k is None or k.r != B.shape[1] or not np.array_equal(k.basis, B):
            k = self._controller = ModelFollowingController(self.controller_params, self.robot,
                                                            self.dt, B)
        k.reset(qa)
        g = self.geometry
        R_OG = st.R_OE @ np.asarray(g.R_EG)
        p_OG = st.p_OE + st.R_OE @ np.asarray(g.p_EG_E)
        params = dataclasses.replace(self.virtual_params, R_OC=R_OG, p_OC=p_OG)
        self._vim = VirtualModel(params, self.dt)
        self._vim.reset(R_OG, p_OG)
        self.observer.reset(st.R_OE, np.zeros(3), np.zeros(3), Fa)
        self.S[:] = 0.0
        self.S[S_P_REF:S_P_REF + 3] = st.p_OE
        self.S[S_R_REF:S_R_REF + 9] = st.R_OE.ravel()
        self.S[S_READY] = 1.0
        self._adopt()

    def _adopt(self) -> None:
        """Move every block's arrays into one workspace and leave views in the blocks: one
        compiled call then takes six arguments (each costs about 70 ns to pass)."""
        k, ob, vm, rb = self.controller, self.observer, self.vim, self.robot
        parts = [(self, "P"), (self, "S"), (ob, "P"), (ob, "S"), (vm, "P"), (vm, "S"),
                 (k, "P"), (k, "S"), (rb, "RW")]
        sizes = [getattr(o, a).size for o, a in parts]
        O = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
        W = np.empty(int(O[-1]))
        for (o, a), lo, hi in zip(parts, O[:-1], O[1:], strict=True):
            W[lo:hi] = getattr(o, a)
            setattr(o, a, W[lo:hi])
        self.W, self.O = W, O  # O writable as RobotModel.RI (its comment), not to be written
        self._tau = k.S[TS._s_blocks(k.n, k.r)[0]:][: k.n]
        tau = (self._tau.ctypes.data - W.ctypes.data) // W.itemsize
        # cycle_entry's first argument (W stays alive with the cycle); writable, because
        # numba types a read-only array argument on a slower path (about 40 ns a call)
        self.CI = np.concatenate([[W.ctypes.data, W.size, tau], O, self.robot.RI]).astype(
            np.int64)
        self._entry = _bind_entry()
        qc, qdc, _ = TS._s_targets(k.n, k.r)
        self._q_cmd, self._qd_cmd = k.S[qc:qc + k.n], k.S[qdc:qdc + k.n]

    # ------------------------------------------------------------------ hot path
    def step(self, q_meas: ArrayLike, qd_meas: ArrayLike, F_m_E_meas: ArrayLike,
             out: Array | None = None) -> Array:
        """One period; returns the joint torques (N m) as a new array, or in ``out`` (a
        writable float64 vector of n, for a driver that allocates nothing per period)."""
        tau = _empty(self._n) if out is None else out
        try:  # float64 contiguous vectors: one compiled call, which checks their lengths
            bad = self._entry(self.CI, q_meas, qd_meas, F_m_E_meas, tau)
        except TypeError:  # anything else: converted once (or refused), then that call
            bad = self._entry(self.CI, *self._converted(q_meas, qd_meas, F_m_E_meas),
                              self._out(tau))
        if bad:
            self._converted(q_meas, qd_meas, F_m_E_meas)  # raises, naming the argument
            self._out(tau)
        return tau

    def _converted(self, q_meas: ArrayLike, qd_meas: ArrayLike,
                   F_m_E_meas: ArrayLike) -> tuple[Array, Array, Array]:
        """The inputs as writable float64 contiguous vectors; a ValueError naming the first
        one of a wrong shape or not numeric."""
        n = self._n
        return (writable(float_array("q_meas", q_meas, (n,))),
                writable(float_array("qd_meas", qd_meas, (n,))),
                writable(float_array("F_m_E_meas", F_m_E_meas, (6,))))

    def _out(self, out: object) -> Array:
        """``out`` if it is a writable float64 contiguous vector of n, else a ValueError."""
        n = self._n
        if not (isinstance(out, np.ndarray) and out.dtype == np.float64 and out.shape == (n,)
                and out.flags.c_contiguous and out.flags.writeable):
            what = (f"{out.dtype} array of shape {out.shape}" if isinstance(out, np.ndarray)
                    else type(out).__name__)
            raise ValueError(f"out: must be a writable contiguous float64 vector of {n}, is a "
                             f"{what}")
        return out

    # ------------------------------------------------------------------ blocks
    @property
    def ready(self) -> bool:
        """Whether :meth:`reset` has been called (the blocks exist)."""
        return self._vim is not None

    @property
    def controller(self) -> ModelFollowingController:
        """The model-following controller (built at the first reset: its rendered
        directions come from the robot's Jacobian there)."""
        if self._controller is None:
            raise RuntimeError("ControlCycle.reset() must be called first")
        return self._controller

    @property
    def vim(self) -> VirtualModel:
        """The virtual model (rebuilt at each reset with C at G's pose; a new one may be put
        in place, then :meth:`_adopt` moves its arrays into the workspace)."""
        if self._vim is None:
            raise RuntimeError("ControlCycle.reset() must be called first")
        return self._vim

    @vim.setter
    def vim(self, vim: VirtualModel) -> None:
        self._vim = vim

    # ------------------------------------------------------------------ signals
    def _get(self, o: int, k: int) -> Array:
        a = self.S[o:o + k].copy()
        a.setflags(write=False)
        return a

    @property
    def F_Ba_B_hat(self) -> Array:
        """The estimate at B in B, restricted to the rendered directions (N, N m)."""
        return self._get(S_F_BA_B_HAT, 6)

    @property
    def F_a_E_O_hat(self) -> Array:
        """The same at E, in O (what handling-force compensation uses)."""
        return self._get(S_F_A_E_O_HAT, 6)

    @property
    def p_ref(self) -> Array:
        return self._get(S_P_REF, 3)

    @property
    def R_ref(self) -> Array:
        return self._get(S_R_REF, 9).reshape(3, 3)

    @property
    def V_ref(self) -> Array:
        return self._get(S_V_REF, 6)

    @property
    def A_ref(self) -> Array:
        return self._get(S_A_REF, 6)

    @property
    def tau(self) -> Array:
        """The joint torques of the last cycle (N m; zero with the position interface)."""
        return self._tau.copy()

    @property
    def interface(self) -> str:
        """What the cycle sends to the robot: "torque" (``tau``) or "position" (``q_cmd``,
        ``qd_cmd``: targets for the robot's own joint position servo)."""
        return self.controller_params.interface

    @property
    def q_cmd(self) -> Array:
        """The joint position targets of the last cycle (rad; position interface)."""
        return self._q_cmd.copy()

    @property
    def qd_cmd(self) -> Array:
        """The joint velocity targets of the last cycle (rad/s; position interface)."""
        return self._qd_cmd.copy()

    @property
    def port_energy(self) -> float:
        """The passivity observer's energy at the hand port since the reset, through the
        wrist sensor (J; 0 when it is off)."""
        return float(self.S[S_PO + PO.PO_S_E])

    @property
    def drive_port_energy(self) -> float:
        """The same through the drives (the arm's energy balance; J; 0 when it is off or
        with the position interface)."""
        return float(self.S[S_PO + PO.PO_S_E_DRIVE])

    @property
    def passivity_stopped(self) -> bool:
        """Whether the passivity observer latched its safe stop (the cycle then holds)."""
        return bool(self.S[S_PO + PO.PO_S_STOP])

    @property
    def bad_samples(self) -> int:
        """Samples refused at the boundary (not finite, or absurd) since the reset."""
        return int(self.S[S_BAD])

    # ------------------------------------------------------------------ stages
    # A supervisor (odv.safety) runs the cycle in its stages, checking between them; the
    # arithmetic is the same compiled code cycle_step runs in one call.
    def sample_ok(self, q: Array, qd: Array, F: Array) -> bool:
        """Whether (q, qd, F) is a usable sample (finite, not absurd), float64 arrays."""
        return bool(_sample_ok(self._n, q, qd, F))

    def observe(self, q: Array, qd: Array, F: Array) -> None:
        """The robot at (q, qd), the observer on F, the estimate at B, E and G (no VIM step).
        Arguments are float64 arrays of the right shapes from a usable sample."""
        stage_observe(self.W, self.O, self.robot.RI, q, qd, F)

    def advance(self) -> None:
        """One VIM step with the estimate at G of the last :meth:`observe`, then E's
        reference (``p_ref``, ``R_ref``, ``V_ref``, ``A_ref``)."""
        stage_virtual(self.W, self.O)

    def control(self, q: Array, qd: Array, X: Array | None = None,
                use_estimate: bool = True) -> Array:
        """The controller with the robot as the last :meth:`observe` evaluated it, on E's
        reference (X: p 0:3, R row-major 3:12, V 12:18, A 18:24, in O; default the VIM's);
        ``use_estimate``: handling-force compensation may use the estimate. Returns tau."""
        if X is None:
            X = self.S[S_P_REF:S_A_REF + 6]
        stage_control(self.W, self.O, self.robot.RI, q, qd, X, use_estimate)
        return self._tau.copy()

    def hold(self, qd: Array) -> Array:
        """The controller's safe output for a refused sample (counted). Returns tau."""
        stage_hold(self.W, self.O, self.robot.RI, qd)
        return self._tau.copy()
