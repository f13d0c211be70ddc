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

The arithmetic is in :mod:`odv.virtual.kernel` (numba); :class:`VirtualModel` validates and
converts its inputs, keeps the kernel's parameter and state arrays (``P``, ``S``) and reads
its outputs from ``S``.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from odv.arrays import float_array, require_sample
from odv.errors import ParameterError
from odv.spatial import quat_from_R, shift_wrench
from odv.validation import finite_array, positive
from odv.virtual import kernel as K
from odv.virtual.params import VirtualObjectParams

Array = NDArray[np.float64]

#: the largest input wrench component (N, N m) :meth:`VirtualModel.step` takes: far beyond any
#: operator's, a glitch that would overflow the state (odv.cycle refuses such samples too)
MAX_ABS_INPUT = 1.0e5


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


def _ro(a: Array) -> Array:
    v = a.view()
    v.flags.writeable = False
    return v


def _cross(a: Array, b: Array) -> Array:
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]])


class VirtualModel:
    """The virtual internal model as a discrete-time block with sample time ``dt`` [s].

    State: q_OG (unit quaternion, wxyz), p_OG [m], v_OG_G [m/s] (the paper's ^G p_dot_G),
    w_OG_G [rad/s] (^G omega_G). ``step(F_Ga_G)`` advances one ``dt`` by classical RK4 with the
    wrench at G in G held constant; ``substeps`` RK4 steps are taken per ``dt``.

    ``P`` and ``S`` are the float64 arrays of :mod:`odv.virtual.kernel` (constants; state,
    outputs and scratch): compiled code may call ``kernel.vim_step(vim.P, vim.S, F, fo)``
    directly and read the outputs at the offsets ``kernel.S_Y``, ``S_R``, ``S_ACC``, ...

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
        p = params
        P = np.zeros(K.P_SIZE)
        I_G = np.array(p.inertia_G, dtype=float)
        P[K.P_M] = p.mass
        P[K.P_I:K.P_I + 9] = I_G.ravel()
        P[K.P_I_INV:K.P_I_INV + 9] = np.linalg.inv(I_G).ravel()
        P[K.P_K_P:K.P_K_P + 9] = np.ravel(p.K_P)
        P[K.P_D_P:K.P_D_P + 9] = np.ravel(p.D_P)
        P[K.P_K_T:K.P_K_T + 9] = np.ravel(p.K_Theta)
        P[K.P_D_T:K.P_D_T + 9] = np.ravel(p.D_Theta)
        P[K.P_MG_O:K.P_MG_O + 3] = p.mass * np.asarray(p.gravity_v, dtype=float)
        P[K.P_AXES_C] = float(p.compliance_axes == "C")
        P[K.P_EULER] = float(p.orientation_law == "euler_zyz")
        P[K.P_SIN_MIN] = p.euler_sin_min
        P[K.P_H] = self.dt / self.substeps
        P[K.P_SUBSTEPS] = self.substeps
        #: the kernel's constants (see odv.virtual.kernel)
        self.P = P
        #: the kernel's state, outputs and scratch (see odv.virtual.kernel)
        self.S = np.zeros(K.S_SIZE)
        self._pts = np.array(p.handling_points_G, dtype=float).reshape(-1, 3)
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
        R = np.array(self.params.R_OC if R_OG is None else R_OG, dtype=float)
        if R.shape != (3, 3) or not np.all(np.isfinite(R)) or \
                abs(np.linalg.det(R) - 1.0) > 1e-6 or np.abs(R.T @ R - np.eye(3)).max() > 1e-6:
            raise ParameterError("R_OG", "must be a rotation matrix", R_OG)
        p = finite_array("p_OG", self.params.p_OC if p_OG is None else p_OG, (3,))
        v = np.zeros(3) if v_OG_G is None else finite_array("v_OG_G", v_OG_G, (3,))
        w = np.zeros(3) if w_OG_G is None else finite_array("w_OG_G", w_OG_G, (3,))
        S = self.S
        S[:] = 0.0
        y = K.S_Y
        S[y:y + 3] = p
        S[y + 3:y + 7] = quat_from_R(R)
        S[y + 7:y + 10] = v
        S[y + 10:y + 13] = w
        S[K.S_SIN_LAST] = 1.0
        self._write_centre(self.params.R_OC, self.params.p_OC, None, None)
        K.vim_update(self.P, S)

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
        self._write_centre(R_OC, p_OC, v_OC_O, w_OC_O)
        K.vim_update(self.P, self.S)

    def _write_centre(self, R_OC: ArrayLike, p_OC: ArrayLike, v_OC_O: ArrayLike | None,
                      w_OC_O: ArrayLike | None) -> None:
        p = finite_array("p_OC", p_OC, (3,))
        q = quat_from_R(finite_array("R_OC", R_OC, (3, 3)))
        v = np.zeros(3) if v_OC_O is None else finite_array("v_OC_O", v_OC_O, (3,))
        w = np.zeros(3) if w_OC_O is None else finite_array("w_OC_O", w_OC_O, (3,))
        S = self.S
        S[K.S_C_P0:K.S_C_P0 + 3] = p
        S[K.S_C_Q0:K.S_C_Q0 + 4] = q
        S[K.S_C_V:K.S_C_V + 3] = v
        S[K.S_C_W:K.S_C_W + 3] = w
        S[K.S_C_T] = 0.0  # C's clock: time since this pose
        S[K.S_C_MOVING] = float(bool(np.any(v) or np.any(w)))
        S[K.S_C_ROTATING] = float(bool(np.any(w)))

    # ------------------------------------------------------------------ dynamics
    def step(self, F_Ga_G: ArrayLike) -> None:
        """Advance one ``dt`` with the operator wrench at G in G, [f; n] [N; N m], held (ZOH).

        ``F_Ga_G``: any array-like of shape (6,); a wrong shape, or a value that is not
        finite (the state would be NaN from then on), raises ParameterError (a ValueError)
        naming the argument.
        """
        F = float_array("F_Ga_G", F_Ga_G, (6,))
        require_sample(("F_Ga_G", F, MAX_ABS_INPUT))
        K.vim_step(self.P, self.S, F, 0)

    def step_at_points(self, F_X_G: ArrayLike) -> None:
        """Step with one wrench per ``params.handling_points_G`` (rows [f; n] in G's axes)."""
        n = self._pts.shape[0]
        F = np.asarray(F_X_G, dtype=float)
        if F.size != 6 * n:
            raise ParameterError("F_X_G", f"needs {n} wrenches (shape ({n}, 6))", F.shape)
        F = F.reshape(n, 6)
        total = F.sum(axis=0)
        total[3:] += np.cross(self._pts, F[:, :3]).sum(axis=0)  # eq. (1), R_GX = I
        self.step(total)

    # ------------------------------------------------------------------ outputs
    @property
    def R_OG(self) -> Array:
        """Orientation of G in O (read-only view)."""
        return _ro(self.S[K.S_R:K.S_R + 9].reshape(3, 3))

    @property
    def quat_OG_wxyz(self) -> Array:
        return _ro(self.S[K.S_Y + 3:K.S_Y + 7])

    @property
    def p_OG(self) -> Array:
        return _ro(self.S[K.S_Y:K.S_Y + 3])

    @property
    def v_OG_G(self) -> Array:
        """Body-frame velocity of G (the paper's ^G p_dot_G) [m/s]."""
        return _ro(self.S[K.S_Y + 7:K.S_Y + 10])

    @property
    def w_OG_G(self) -> Array:
        """Angular velocity of G in O, in G (^G omega_G) [rad/s]."""
        return _ro(self.S[K.S_Y + 10:K.S_Y + 13])

    @property
    def v_OG_O(self) -> Array:
        return self.R_OG @ self.v_OG_G

    @property
    def R_OC(self) -> Array:
        """Orientation of C in O now (read-only view)."""
        return _ro(self.S[K.S_C_R:K.S_C_R + 9].reshape(3, 3))

    @property
    def p_OC(self) -> Array:
        """Position of C in O now (read-only view)."""
        return _ro(self.S[K.S_C_P:K.S_C_P + 3])

    @property
    def dv_OG_G(self) -> Array:
        """d/dt of the body-frame velocity components v_OG_G at the end of the step [m/s^2]."""
        return _ro(self.S[K.S_ACC:K.S_ACC + 3])

    @property
    def dw_OG_G(self) -> Array:
        """Angular acceleration in G at the end of the step [rad/s^2]."""
        return _ro(self.S[K.S_ACC + 3:K.S_ACC + 6])

    @property
    def a_OG_G(self) -> Array:
        """Inertial acceleration of G expressed in G: dv/dt + w x v (= F_G / m_d) [m/s^2]."""
        return self.dv_OG_G + _cross(self.w_OG_G, self.v_OG_G)

    @property
    def singular(self) -> bool:
        """True when the last step came within ``euler_sin_min`` of the Euler law's singularity."""
        return bool(self.S[K.S_SINGULAR] != 0.0)

    @property
    def singular_count(self) -> int:
        """Number of singular steps since the reset."""
        return int(self.S[K.S_SING_COUNT])

    @singular_count.setter
    def singular_count(self, n: int) -> None:
        self.S[K.S_SING_COUNT] = n

    @property
    def time(self) -> float:
        """Time since the reset [s] (settable: a replacement block continues the clock)."""
        return float(self.S[K.S_TIME])

    @time.setter
    def time(self, t: float) -> None:
        self.S[K.S_TIME] = t

    @property
    def sin_dtheta_min(self) -> float:
        """Smallest |sin dtheta| seen in the last step's stages (1 for the quaternion law)."""
        return float(self.S[K.S_SIN_LAST])

    def kinetic_energy(self) -> float:
        return float(K.vim_kinetic_energy(self.P, self.S))

    def potential_energy(self) -> float:
        """Springs about C plus virtual gravity (-m_d g_v . p_OG); see docs for when it is exact.

        Translational: 0.5 d^T K_P d with d = p_CG in G's (eq. 2) or C's (eq. 7) axes.
        Rotational: 2 q_v^T K_Theta q_v (quaternion law) or 0.5 phi^T K_Theta phi (Euler law).
        """
        return float(K.vim_potential_energy(self.P, self.S))

    def energy(self) -> float:
        """Kinetic plus potential energy [J]."""
        return float(K.vim_energy(self.P, self.S))

    def angular_momentum_O(self) -> Array:
        """Angular momentum about G in O's axes, ^O R_G ^G I_G w [kg m^2/s]."""
        I_G = self.P[K.P_I:K.P_I + 9].reshape(3, 3)
        return self.R_OG @ (I_G @ self.w_OG_G)

    def point_state(self, p_GX_G: ArrayLike, R_GX: ArrayLike | None = None) -> PointState:
        """Pose/velocity/acceleration in O of the frame X fixed in G at p_GX_G (in G).

        v_X = R_OG (v + w x r), a_X = R_OG (a_G + dw x r + w x (w x r)) with a_G = dv + w x v.
        """
        r = np.asarray(p_GX_G, dtype=float)
        R = self.R_OG
        v, w = self.v_OG_G, self.w_OG_G
        dw = self.dw_OG_G
        a_G = self.dv_OG_G + _cross(w, v)
        wxr = _cross(w, r)
        R_OX = R.copy() if R_GX is None else R @ np.asarray(R_GX, dtype=float)
        return PointState(
            p_OX=self.p_OG + R @ r,
            R_OX=R_OX,
            v_OX_O=R @ (v + wxr),
            w_OX_O=R @ w,
            a_OX_O=R @ (a_G + _cross(dw, r) + _cross(w, wxr)),
            dw_OX_O=R @ dw,
        )
