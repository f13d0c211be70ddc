"""The virtual internal model (VIM): a 6-DOF virtual rigid body with an impedance about C.

Equations (paper Sec. II-B; docs/virtual_model.md has the derivations and the frame reading):

* eq. (1)/(26): the operator wrench moved to G, in G (:func:`wrench_to_G`);
* eq. (2) (``compliance_axes="G"``) or eq. (7) (``"C"``): Newton's equation in G's axes,
  m_d dv/dt = f_Ga - D_P' (v_G - v_C) - K_P' p_CG - m_d w x v + m_d ^G R_O g_v, with v = ^G p_dot_G
  the body-frame velocity (the -m_d w x v term is why the paper writes it in G);
* eq. (4)/(10): Euler's equation with the orientation impedance of :mod:`odv.virtual.orientation`;
* eq. (8)'s kinematics, but the attitude is a unit quaternion q_OG integrated on SO(3)
  (q_dot = q (x) (0, w)/2, classical RK4, renormalised each step), not ZYZ angles.

The wrench is held constant over a step (zero-order hold). The compliance centre moves with the
constant twist last given to :meth:`VirtualModel.set_compliance_centre` (zero by default).
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from odv.errors import ParameterError
from odv.spatial import quat_from_R, shift_wrench
from odv.validation import finite_array, positive
from odv.virtual.orientation import (
    euler_potential,
    euler_torque,
    quaternion_potential,
    quaternion_torque,
)
from odv.virtual.params import VirtualObjectParams

Array = NDArray[np.float64]


class PointState(NamedTuple):
    """Pose, velocity and acceleration in O of a frame X rigidly attached to G."""

    p_OX: Array  #: position of X in O [m]
    R_OX: Array  #: orientation of X in O
    v_OX_O: Array  #: velocity of X's origin in O, expressed in O [m/s]
    w_OX_O: Array  #: angular velocity of X (= of G) in O, expressed in O [rad/s]
    a_OX_O: Array  #: acceleration of X's origin in O, expressed in O [m/s^2]
    dw_OX_O: Array  #: angular acceleration in O, expressed in O [rad/s^2]


def wrench_to_G(F_X_X: ArrayLike, R_GX: ArrayLike, p_GX_G: ArrayLike) -> Array:
    """Eq. (1) / (26): a wrench at X's origin in X's axes, moved to G and expressed in G.

    ``R_GX`` is the orientation of X in G, ``p_GX_G`` the vector from G to X in G (the
    paper's ^G p_XG). For a wrench given in O's axes at a point X, pass R_GX = R_OG^T.
    """
    return shift_wrench(F_X_X, R_GX, p_GX_G)


def sum_wrenches_to_G(items: Iterable[tuple[ArrayLike, ArrayLike, ArrayLike]]) -> Array:
    """Sum of eq. (1) over several handling points: items of (F_X_X, R_GX, p_GX_G)."""
    total = np.zeros(6)
    for F, R, p in items:
        total += shift_wrench(F, R, p)
    return total


def _quat_mul(a: Array, b: Array, out: Array) -> None:
    aw, ax, ay, az = a[0], a[1], a[2], a[3]
    bw, bx, by, bz = b[0], b[1], b[2], b[3]
    out[0] = aw * bw - ax * bx - ay * by - az * bz
    out[1] = aw * bx + ax * bw + ay * bz - az * by
    out[2] = aw * by - ax * bz + ay * bw + az * bx
    out[3] = aw * bz + ax * by - ay * bx + az * bw


def _R_from_q(q: Array, R: Array) -> None:
    w, x, y, z = q[0], q[1], q[2], q[3]
    n = 1.0 / (w * w + x * x + y * y + z * z)
    R[0, 0] = 1 - 2 * n * (y * y + z * z)
    R[0, 1] = 2 * n * (x * y - w * z)
    R[0, 2] = 2 * n * (x * z + w * y)
    R[1, 0] = 2 * n * (x * y + w * z)
    R[1, 1] = 1 - 2 * n * (x * x + z * z)
    R[1, 2] = 2 * n * (y * z - w * x)
    R[2, 0] = 2 * n * (x * z - w * y)
    R[2, 1] = 2 * n * (y * z + w * x)
    R[2, 2] = 1 - 2 * n * (x * x + y * y)


def _cross(a: Array, b: Array) -> Array:
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]])


def _quat_exp(w: Array, t: float, out: Array) -> None:
    """Unit quaternion of the rotation by the rotation vector w t."""
    th = math.sqrt(float(w @ w)) * t
    out[0] = math.cos(0.5 * th)
    s = 0.5 * t * (math.sin(0.5 * th) / (0.5 * th) if th > 1e-8 else 1.0 - th * th / 24.0)
    out[1:] = w * s


class VirtualModel:
    """The virtual internal model as a discrete-time block with sample time ``dt`` [s].

    State: q_OG (unit quaternion, wxyz), p_OG [m], v_OG_G [m/s] (the paper's ^G p_dot_G),
    w_OG_G [rad/s] (^G omega_G). ``step(F_Ga_G)`` advances one ``dt`` by classical RK4 with the
    wrench at G in G held constant; ``substeps`` RK4 steps are taken per ``dt``.

    Example::

        vim = VirtualModel(table3_params("E2"), dt=0.002)
        vim.step(np.array([1.0, 0, 0, 0, 0, 0]))
        vim.p_OG, vim.R_OG, vim.v_OG_G, vim.w_OG_G
    """

    def __init__(self, params: VirtualObjectParams, dt: float, substeps: int = 1):
        if not isinstance(params, VirtualObjectParams):
            raise ParameterError("params", "must be a VirtualObjectParams", type(params).__name__)
        self.params = params
        self.dt = positive("dt", dt, "s")
        if int(substeps) != substeps or substeps < 1:
            raise ParameterError("substeps", "must be an integer >= 1", substeps)
        self.substeps = int(substeps)
        self._h = self.dt / self.substeps
        p = params
        self._m = p.mass
        self._I = np.array(p.inertia_G)
        self._I_inv = np.linalg.inv(self._I)
        self._K_P, self._D_P = np.array(p.K_P), np.array(p.D_P)
        self._K_T, self._D_T = np.array(p.K_Theta), np.array(p.D_Theta)
        self._mg_O = p.mass * np.array(p.gravity_v)
        self._axes_C = p.compliance_axes == "C"
        self._euler = p.orientation_law == "euler_zyz"
        self._sin_min = p.euler_sin_min
        self._pts = np.array(p.handling_points_G)
        # state and work buffers
        self._y = np.zeros(13)
        self._k = np.zeros((4, 13))
        self._ytmp = np.zeros(13)
        self._F = np.zeros(6)
        self._R = np.eye(3)
        self._Rs = np.eye(3)  # R_OG at a stage
        self._RC = np.eye(3)  # R_OC at a stage
        self._qC = np.zeros(4)
        self._qCt = np.zeros(4)
        self._qrel = np.zeros(4)
        self._qconjC = np.zeros(4)
        self._dq = np.zeros(4)
        self._acc = np.zeros(6)
        self._acc_valid = False
        self._last_sin = 1.0
        self.singular_count = 0
        self._singular = False
        self.time = 0.0
        self.reset()

    # ------------------------------------------------------------------ state handling
    def reset(
        self,
        R_OG: ArrayLike | None = None,
        p_OG: ArrayLike | None = None,
        v_OG_G: ArrayLike | None = None,
        w_OG_G: ArrayLike | None = None,
    ) -> None:
        """Set the state (default: at C's initial pose, at rest) and C back to its parameters."""
        self.set_compliance_centre(self.params.R_OC, self.params.p_OC)
        R = np.array(self.params.R_OC if R_OG is None else R_OG, dtype=float)
        if R.shape != (3, 3) or abs(np.linalg.det(R) - 1.0) > 1e-6 or \
                np.abs(R.T @ R - np.eye(3)).max() > 1e-6:
            raise ParameterError("R_OG", "must be a rotation matrix", R_OG)
        self._y[0:3] = finite_array("p_OG", self.params.p_OC if p_OG is None else p_OG, (3,))
        self._y[3:7] = quat_from_R(R)
        self._y[7:10] = 0.0 if v_OG_G is None else finite_array("v_OG_G", v_OG_G, (3,))
        self._y[10:13] = 0.0 if w_OG_G is None else finite_array("w_OG_G", w_OG_G, (3,))
        _R_from_q(self._y[3:7], self._R)
        self._F[:] = 0.0
        self._acc_valid = False
        self.singular_count = 0
        self._singular = False
        self.time = 0.0

    def set_compliance_centre(
        self,
        R_OC: ArrayLike,
        p_OC: ArrayLike,
        v_OC_O: ArrayLike | None = None,
        w_OC_O: ArrayLike | None = None,
    ) -> None:
        """Pose of C in O now, and its twist (velocity of C's origin and ^O w_C, both in O).

        C then moves with that constant twist until the next call (eqs. 2 and 4 use p_dot_C
        and ^O w_C).
        """
        self._pC = np.array(finite_array("p_OC", p_OC, (3,)))
        self._qC[:] = quat_from_R(finite_array("R_OC", R_OC, (3, 3)))
        self._vC = np.zeros(3) if v_OC_O is None else np.array(finite_array("v_OC_O", v_OC_O,
                                                                            (3,)))
        self._wC = np.zeros(3) if w_OC_O is None else np.array(finite_array("w_OC_O", w_OC_O,
                                                                            (3,)))
        self._C_moving = bool(np.any(self._vC) or np.any(self._wC))
        self._C_rotating = bool(np.any(self._wC))
        self._tC = 0.0  # time since the pose above
        self._C_at(0.0)
        self._acc_valid = False

    def _C_at(self, tau: float) -> None:
        """C's pose at time tau after the last set (buffers _pCt, _qCt, _RC, _qconjC)."""
        t = self._tC + tau
        self._pCt = self._pC + self._vC * t if self._C_moving else self._pC
        if self._C_rotating:
            _quat_exp(self._wC, t, self._dq)
            _quat_mul(self._dq, self._qC, self._qCt)
        else:
            self._qCt[:] = self._qC
        _R_from_q(self._qCt, self._RC)
        self._qconjC[0] = self._qCt[0]
        self._qconjC[1:] = -self._qCt[1:]

    # ------------------------------------------------------------------ dynamics
    def _deriv(self, y: Array, tau: float, out: Array) -> None:
        """Right-hand side of eqs. (2)/(7), (4)/(10) and the SO(3) kinematics at stage time."""
        if self._C_moving:
            self._C_at(tau)
        p, q, v, w = y[0:3], y[3:7], y[7:10], y[10:13]
        R = self._Rs
        _R_from_q(q, R)
        RT = R.T
        F = self._F
        # eq. (2) / (7): p_GC of the paper is ^O p_G - ^O p_C (= p_CG_O here)
        p_CG_O = p - self._pCt
        v_rel_O = R @ v - self._vC
        if self._axes_C:  # eq. (7): ^G R_C K_P ^C R_O p_GC
            RC = self._RC
            f_imp = RT @ (RC @ (self._K_P @ (RC.T @ p_CG_O) + self._D_P @ (RC.T @ v_rel_O)))
        else:  # eq. (2): K_P ^G R_O p_GC
            f_imp = self._K_P @ (RT @ p_CG_O) + self._D_P @ (RT @ v_rel_O)
        # eq. (9): F_G ; dv/dt = F_G / m_d  (body-frame derivative, eq. 8)
        out[7:10] = (F[0:3] - f_imp + RT @ self._mg_O) / self._m - _cross(w, v)
        # eq. (4) / (10): N_G
        w_rel_G = w - RT @ self._wC
        if self._euler:
            tau_imp, st = euler_torque(self._RC.T @ R, w_rel_G, self._K_T, self._D_T,
                                       self._sin_min)
            if st < self._last_sin:
                self._last_sin = st
        else:
            _quat_mul(self._qconjC, q, self._qrel)
            self._qrel *= 1.0 / math.sqrt(float(self._qrel @ self._qrel))
            tau_imp = quaternion_torque(self._qrel, RT @ self._RC, w_rel_G, self._K_T,
                                        self._D_T)
        out[10:13] = self._I_inv @ (F[3:6] - _cross(w, self._I @ w) + tau_imp)
        # eq. (8) kinematics: ^O p_dot_G = ^O R_G ^G p_dot_G ; q_dot = q (x) (0, w) / 2
        out[0:3] = R @ v
        out[3] = -0.5 * (q[1] * w[0] + q[2] * w[1] + q[3] * w[2])
        out[4] = 0.5 * (q[0] * w[0] + q[2] * w[2] - q[3] * w[1])
        out[5] = 0.5 * (q[0] * w[1] + q[3] * w[0] - q[1] * w[2])
        out[6] = 0.5 * (q[0] * w[2] + q[1] * w[1] - q[2] * w[0])

    def step(self, F_Ga_G: ArrayLike) -> None:
        """Advance one ``dt`` with the operator wrench at G in G, [f; n] [N; N m], held (ZOH)."""
        self._F[:] = F_Ga_G
        y, k, yt = self._y, self._k, self._ytmp
        h = self._h
        self._last_sin = 1.0
        for _ in range(self.substeps):
            self._deriv(y, 0.0, k[0])
            np.multiply(k[0], 0.5 * h, out=yt)
            yt += y
            self._deriv(yt, 0.5 * h, k[1])
            np.multiply(k[1], 0.5 * h, out=yt)
            yt += y
            self._deriv(yt, 0.5 * h, k[2])
            np.multiply(k[2], h, out=yt)
            yt += y
            self._deriv(yt, h, k[3])
            # y += h/6 (k1 + 2 k2 + 2 k3 + k4)
            k[1] += k[2]
            k[1] *= 2.0
            k[0] += k[1]
            k[0] += k[3]
            k[0] *= h / 6.0
            y += k[0]
            y[3:7] *= 1.0 / math.sqrt(float(y[3:7] @ y[3:7]))
            if y[3] < 0.0:
                y[3:7] *= -1.0
            self._tC += h
            self.time += h
        if self._C_moving:
            self._C_at(0.0)
        _R_from_q(y[3:7], self._R)
        self._singular = self._euler and self._last_sin < self._sin_min
        if self._singular:
            self.singular_count += 1
        self._acc_valid = False

    def step_at_points(self, F_X_G: ArrayLike) -> None:
        """Step with one wrench per ``params.handling_points_G`` (rows [f; n] in G's axes)."""
        F = np.asarray(F_X_G, dtype=float).reshape(-1, 6)
        if F.shape[0] != self._pts.shape[0]:
            raise ParameterError("F_X_G", f"needs {self._pts.shape[0]} wrenches", F.shape)
        total = F.sum(axis=0)
        total[3:] += np.cross(self._pts, F[:, :3]).sum(axis=0)  # eq. (1), R_GX = I
        self.step(total)

    # ------------------------------------------------------------------ outputs
    @property
    def R_OG(self) -> Array:
        """Orientation of G in O (read-only view)."""
        v = self._R.view()
        v.flags.writeable = False
        return v

    @property
    def quat_OG_wxyz(self) -> Array:
        return self._ro(self._y[3:7])

    @property
    def p_OG(self) -> Array:
        return self._ro(self._y[0:3])

    @property
    def v_OG_G(self) -> Array:
        """Body-frame velocity of G (the paper's ^G p_dot_G) [m/s]."""
        return self._ro(self._y[7:10])

    @property
    def w_OG_G(self) -> Array:
        """Angular velocity of G in O, in G (^G omega_G) [rad/s]."""
        return self._ro(self._y[10:13])

    @property
    def v_OG_O(self) -> Array:
        return self._R @ self._y[7:10]

    @property
    def R_OC(self) -> Array:
        return self._ro(self._RC)

    @property
    def p_OC(self) -> Array:
        return self._ro(np.asarray(self._pCt))

    def _accel(self) -> Array:
        if not self._acc_valid:
            out = np.zeros(13)
            self._deriv(self._y, 0.0, out)
            self._acc[0:3] = out[7:10]
            self._acc[3:6] = out[10:13]
            self._acc_valid = True
        return self._acc

    @property
    def dv_OG_G(self) -> Array:
        """d/dt of the body-frame velocity components v_OG_G at the end of the step [m/s^2]."""
        return self._ro(self._accel()[0:3])

    @property
    def dw_OG_G(self) -> Array:
        """Angular acceleration in G at the end of the step [rad/s^2]."""
        return self._ro(self._accel()[3:6])

    @property
    def a_OG_G(self) -> Array:
        """Inertial acceleration of G expressed in G: dv/dt + w x v (= F_G / m_d) [m/s^2]."""
        return self._accel()[0:3] + _cross(self._y[10:13], self._y[7:10])

    @property
    def singular(self) -> bool:
        """True when the last step came within ``euler_sin_min`` of the Euler law's singularity."""
        return self._singular

    @property
    def sin_dtheta_min(self) -> float:
        """Smallest |sin dtheta| seen in the last step's stages (1 for the quaternion law)."""
        return self._last_sin

    def kinetic_energy(self) -> float:
        v, w = self._y[7:10], self._y[10:13]
        return 0.5 * self._m * float(v @ v) + 0.5 * float(w @ self._I @ w)

    def potential_energy(self) -> float:
        """Springs about C plus virtual gravity (-m_d g_v . p_OG); see docs for when it is exact.

        Translational: 0.5 d^T K_P d with d = p_CG in G's (eq. 2) or C's (eq. 7) axes.
        Rotational: 2 q_v^T K_Theta q_v (quaternion law) or 0.5 phi^T K_Theta phi (Euler law).
        """
        p_CG_O = self._y[0:3] - self._pCt
        d = (self._RC.T if self._axes_C else self._R.T) @ p_CG_O
        U = 0.5 * float(d @ self._K_P @ d) - float(self._mg_O @ self._y[0:3])
        if self._euler:
            U += euler_potential(self._RC.T @ self._R, self._K_T)
        else:
            qrel = np.zeros(4)
            _quat_mul(self._qconjC, self._y[3:7], qrel)
            U += quaternion_potential(qrel, self._K_T)
        return U

    def energy(self) -> float:
        """Kinetic plus potential energy [J]."""
        return self.kinetic_energy() + self.potential_energy()

    def angular_momentum_O(self) -> Array:
        """Angular momentum about G in O's axes, ^O R_G ^G I_G w [kg m^2/s]."""
        return self._R @ (self._I @ self._y[10:13])

    def point_state(self, p_GX_G: ArrayLike, R_GX: ArrayLike | None = None) -> PointState:
        """Pose/velocity/acceleration in O of the frame X fixed in G at p_GX_G (in G).

        v_X = R_OG (v + w x r), a_X = R_OG (a_G + dw x r + w x (w x r)) with a_G = dv + w x v.
        """
        r = np.asarray(p_GX_G, dtype=float)
        R = self._R
        v, w = self._y[7:10], self._y[10:13]
        acc = self._accel()
        dw = acc[3:6]
        a_G = acc[0:3] + _cross(w, v)
        wxr = _cross(w, r)
        R_OX = R.copy() if R_GX is None else R @ np.asarray(R_GX, dtype=float)
        return PointState(
            p_OX=self._y[0:3] + R @ r,
            R_OX=R_OX,
            v_OX_O=R @ (v + wxr),
            w_OX_O=R @ w,
            a_OX_O=R @ (a_G + _cross(dw, r) + _cross(w, wxr)),
            dw_OX_O=R @ dw,
        )

    @staticmethod
    def _ro(a: Array) -> Array:
        v = a.view()
        v.flags.writeable = False
        return v
