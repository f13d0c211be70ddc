"""The handling-wrench disturbance observer of Sec. III-B, eqs. (13)-(26), and the easy baseline.

The sensor at E reports ^E F_m, the wrench the robot applies to the object at E, in E. The
observer moves it to the object's centre of gravity B (eq. 14), subtracts it from the wrench
that the object's measured motion needs (Newton-Euler, eqs. 15-17) and filters the result with
Q_i (eqs. 18-23), giving ^B F_hat_Ba (eq. 19), the operator's wrench moved to B, in B. The
estimate can then be moved to H (eq. 25, corrected), to G (eq. 26) or to any frame.

Choices (docs/observer.md gives the reasons):
- Velocities come from the robot's twist of E; B's follows by the rigid offset. The angular
  velocity is taken directly from the twist instead of through ZYZ Euler rates (eqs. 21, 24).
- Eq. (20) differentiates the body-frame components ^B R_O ^O p_dot_B; that derivative is
  exactly the ^B p_ddot_B of eq. (15), next to which -m w x v appears.
- ``filter_nonlinear_terms=True`` (default) passes m w x v - m ^B g and w x (I w) through the
  same Q_i as the acceleration channel, so that every term of eq. (19) carries the same lag
  and the estimate is exactly Q applied to the true operator wrench. ``False`` is eq. (19) as
  printed (unfiltered products, as in eq. 27).
- The paper's ^B R_O ^O g in (15), (19) is a force: we write m ^B R_O ^O g with ^O g in m/s^2.
- ``method="easy"``: F_hat = -Q (F_Bm + [m ^B g; 0]): the sensor wrench moved to B and
  filtered, with the object's static weight removed (otherwise the easy estimate would report
  the weight as an operator force); it ignores the object's inertia, as in Sec. III-A.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, cast

import numpy as np
from numpy.typing import ArrayLike, NDArray

from odv import validation as val
from odv.errors import ParameterError
from odv.estimation.filters import (
    DISCRETISATIONS,
    BiquadBank,
    discretise,
    q_filter,
    sq_filter,
)
from odv.spatial import is_rotation, shift_wrench

Array = NDArray[np.float64]

# The paper's rod (Tables II-III, docs/frames.md); odv.experiments.layout holds the same numbers
# (a test checks they agree) but the core package does not import the experiments layer.
_ROD_MASS = 1.12
_ROD_INERTIA_B = ((1.57e-2, 0.0, 0.0), (0.0, 1.57e-2, 0.0), (0.0, 0.0, 3.4e-4))
_ROD_R_EB = ((0.0, 1.0, 0.0), (0.0, 0.0, -1.0), (-1.0, 0.0, 0.0))
_ROD_P_EB_E = (0.0, -0.342, 0.0)

METHODS = ("dob", "easy")


def _per_channel(key: str, value: object) -> Array:
    """One positive number for all 12 filters, or 12 positive numbers."""
    if np.ndim(cast(ArrayLike, value)) == 0:
        arr = np.full(12, val.positive(key, value))
    else:
        arr = val.finite_array(key, value, (12,)).copy()
        if np.any(arr <= 0.0):
            raise ParameterError(key, "must be > 0 (each of the 12 filters)", value)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True)
class ObserverParams:
    """Parameters of :class:`HandlingWrenchObserver` (defaults: the paper's rod, Table III).

    mass: the real object's mass m (kg). inertia_B: ^B I_B about B in B axes (kg m^2; 3x3 or
    its diagonal). R_EB, p_EB_E: the pose of B in the sensor frame E (m). gravity_O: ^O g
    (m/s^2). q_omega_n, q_zeta: natural frequency (rad/s) and damping of the filters Q_1..Q_12
    of eq. (18), one number for all or 12 (order: 3 translational and 3 rotational acceleration
    channels, then the 6 sensor-wrench channels of eq. 23). method: "dob" (eq. 19) or "easy".
    filter_nonlinear_terms: filter m w x v - m g and w x Iw with Q_1..Q_6 (see module doc).
    discretisation: "foh" (default), "tustin", "zoh" (python-control's sample_system) or "fit"
    (the constrained fit of odv.estimation.filters.fit_pair, which meets 1 dB / 5 deg to fs/4).
    """

    mass: float = _ROD_MASS
    inertia_B: ArrayLike = _ROD_INERTIA_B
    R_EB: ArrayLike = _ROD_R_EB
    p_EB_E: ArrayLike = _ROD_P_EB_E
    gravity_O: ArrayLike = (0.0, 0.0, -9.81)
    q_omega_n: float | ArrayLike = 2.0 * np.pi * 10.0
    q_zeta: float | ArrayLike = 1.2
    method: str = "dob"
    filter_nonlinear_terms: bool = True
    discretisation: str = "foh"

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "mass", val.positive("mass", self.mass, "kg"))
        set_(self, "inertia_B", val.inertia("inertia_B", self.inertia_B))
        R = val.finite_array("R_EB", self.R_EB, (3, 3))
        if not is_rotation(R, tol=1e-6):
            raise ParameterError("R_EB", "must be a rotation matrix (orthonormal, det +1)",
                                 self.R_EB)
        set_(self, "R_EB", R)
        set_(self, "p_EB_E", val.finite_array("p_EB_E", self.p_EB_E, (3,)))
        set_(self, "gravity_O", val.finite_array("gravity_O", self.gravity_O, (3,)))
        set_(self, "q_omega_n", _per_channel("q_omega_n", self.q_omega_n))
        set_(self, "q_zeta", _per_channel("q_zeta", self.q_zeta))
        set_(self, "method", val.one_of("method", self.method, METHODS))
        if not isinstance(self.filter_nonlinear_terms, bool | np.bool_):
            raise ParameterError("filter_nonlinear_terms", "must be true or false",
                                 self.filter_nonlinear_terms)
        set_(self, "filter_nonlinear_terms", bool(self.filter_nonlinear_terms))
        set_(self, "discretisation",
             val.one_of("discretisation", self.discretisation, DISCRETISATIONS))

    @classmethod
    def paper_rod(cls, **overrides: Any) -> ObserverParams:
        """The rod with a weight of Tables II-III held at E as in docs/frames.md."""
        return cls(**overrides)


@dataclass(frozen=True)
class ObserverSnapshot:
    """Read-only copy of the observer's signals after the last step (for logging and tests).

    a_bar_B: sQ_1..3 of v_OB_B (eq. 20), m/s^2. dw_bar_B: sQ_4..6 of w_OB_B (eq. 22), rad/s^2.
    nonlinear_bar_B: the (filtered or not) [m w x v - m g_B; w x I w]. F_Bm_bar_B: eq. (23).
    v_OB_B, w_OB_B: B's body twist; F_Bm_B: eq. (14) before filtering; F_Ba_B_hat: eq. (19).
    """

    v_OB_B: Array
    w_OB_B: Array
    a_bar_B: Array
    dw_bar_B: Array
    nonlinear_bar_B: Array
    F_Bm_B: Array
    F_Bm_bar_B: Array
    F_Ba_B_hat: Array


def _cross(a: Array, b: Array, out: Array) -> Array:
    a0, a1, a2 = a[0], a[1], a[2]
    b0, b1, b2 = b[0], b[1], b[2]
    out[0] = a1 * b2 - a2 * b1
    out[1] = a2 * b0 - a0 * b2
    out[2] = a0 * b1 - a1 * b0
    return out


class HandlingWrenchObserver:
    """^B F_hat_Ba from the sensor wrench ^E F_m and the pose and twist of E in O (eq. 19).

    Filter channels (18 second-order sections, one bank):
    0-2 sQ_1..3 on v_OB_B (eq. 20); 3-5 sQ_4..6 on w_OB_B (eq. 22); 6-8 Q_1..3 on
    m w x v - m ^B g; 9-11 Q_4..6 on w x (I w) (identity when filter_nonlinear_terms is
    False); 12-17 Q_7..12 on ^B F_Bm (eq. 23).
    """

    def __init__(self, params: ObserverParams, dt: float):
        self.params = params
        self.dt = val.positive("dt", dt, "s")
        # __post_init__ made both read-only float arrays of 12 (see _per_channel)
        wn = np.asarray(params.q_omega_n, dtype=float)
        zeta = np.asarray(params.q_zeta, dtype=float)
        nyq = np.pi / self.dt
        if np.any(wn >= nyq):
            raise ParameterError("q_omega_n", f"must be below the Nyquist frequency pi/dt = "
                                 f"{nyq:.4g} rad/s", wn)
        num, den = np.zeros((18, 3)), np.zeros((18, 3))
        method = params.discretisation
        for i in range(6):  # eqs. (20), (22): s Q_i on the body-frame velocities
            num[i], den[i] = discretise(sq_filter(wn[i], zeta[i]), self.dt, method)
            if params.filter_nonlinear_terms:  # same Q_i on that channel's nonlinear terms
                num[6 + i], den[6 + i] = discretise(q_filter(wn[i], zeta[i]), self.dt, method)
            else:
                num[6 + i], den[6 + i] = (1.0, 0.0, 0.0), (1.0, 0.0, 0.0)
        for i in range(6):  # eq. (23): Q_7..Q_12 on the sensor wrench at B
            num[12 + i], den[12 + i] = discretise(q_filter(wn[6 + i], zeta[6 + i]), self.dt,
                                                  method)
        self._bank = BiquadBank(num, den)
        self._easy = params.method == "easy"

        # Constants of the rigid offset E -> B.
        self._m = params.mass
        self._I = np.ascontiguousarray(params.inertia_B)
        self._R_EB = np.ascontiguousarray(params.R_EB)
        self._R_BE = np.ascontiguousarray(self._R_EB.T)
        self._p_EB_E = np.array(params.p_EB_E)
        #: the paper's ^B p_EB ("position of E observed from B") = p_BE_B
        self._p_BE_B = -self._R_BE @ self._p_EB_E
        self._mg_O = self._m * np.array(params.gravity_O)

        # Preallocated work arrays.
        self._R_OB = np.eye(3)
        self._tmp3 = np.zeros(3)
        self._p_EB_O = np.zeros(3)
        self._v_OB_O = np.zeros(3)
        self._u = np.zeros(18)
        self._y = np.zeros(18)
        self._F_hat = np.zeros(6)
        self._F_Bm = np.zeros(6)
        self.reset()

    # ------------------------------------------------------------------ inputs
    def _inputs(self, F_m_E: Array, R_OE: Array, v_OE_O: Array, w_OE_O: Array) -> None:
        """Fill self._u with the 18 filter inputs for this sample."""
        u, t = self._u, self._tmp3
        R_OB = np.matmul(R_OE, self._R_EB, out=self._R_OB)
        R_BO = R_OB.T
        v_B, w_B = u[0:3], u[3:6]
        np.matmul(R_BO, w_OE_O, out=w_B)  # w_OB_B = w_OE_B (rigid attachment)
        # B's velocity from E's: v_OB_O = v_OE_O + w x p_EB_O; then ^B R_O ^O p_dot_B (eq. 20)
        np.matmul(R_OE, self._p_EB_E, out=self._p_EB_O)
        _cross(w_OE_O, self._p_EB_O, self._v_OB_O)
        self._v_OB_O += v_OE_O
        np.matmul(R_BO, self._v_OB_O, out=v_B)
        # eq. (14): ^B F_Bm = [R_BE f; [^B p_EB x] R_BE f + R_BE n]
        F = self._F_Bm
        np.matmul(self._R_BE, F_m_E[:3], out=F[:3])
        np.matmul(self._R_BE, F_m_E[3:], out=F[3:])
        F[3:] += _cross(self._p_BE_B, F[:3], t)
        nl_f, nl_n = u[6:9], u[9:12]
        np.matmul(R_BO, self._mg_O, out=t)  # m ^B R_O ^O g
        if self._easy:
            u[12:15] = F[:3]
            u[12:15] += t  # easy baseline: sensor wrench with the static weight removed
            u[15:18] = F[3:]
            return
        _cross(w_B, v_B, nl_f)
        nl_f *= self._m
        nl_f -= t  # m w x v - m ^B g (eq. 19, first row)
        np.matmul(self._I, w_B, out=t)
        _cross(w_B, t, nl_n)  # w x (I w) (eq. 19, second row)
        u[12:18] = F

    def _output(self) -> Array:
        y, F = self._y, self._F_hat
        if self._easy:
            np.negative(y[12:18], out=F)
            return F
        # eq. (19): m a_bar + [m w x v - m g] - f_bar_m;  I dw_bar + w x I w - n_bar_m
        np.multiply(self._m, y[0:3], out=F[:3])
        F[:3] += y[6:9]
        F[:3] -= y[12:15]
        np.matmul(self._I, y[3:6], out=F[3:])
        F[3:] += y[9:12]
        F[3:] -= y[15:18]
        return F

    # ------------------------------------------------------------------ block API
    def reset(
        self,
        R_OE: ArrayLike | None = None,
        v_OE_O: ArrayLike | None = None,
        w_OE_O: ArrayLike | None = None,
        F_m_E: ArrayLike | None = None,
    ) -> Array:
        """Initialise the filters; returns the initial estimate.

        With no ``F_m_E`` every filter state is zero (cold start: a held object then shows a
        transient of its weight). With the current pose, twist and sensor reading the filters
        start at the steady state of these inputs held constant, so a robot at rest holding
        the object starts with a zero estimate and no transient.
        """
        if F_m_E is None:
            self._bank.reset(None)
            self._y[:] = 0.0
            self._F_hat[:] = 0.0
            self._F_Bm[:] = 0.0
            self._R_OB[:] = np.eye(3) if R_OE is None else np.asarray(R_OE) @ self._R_EB
            return self._F_hat.copy()
        R = np.eye(3) if R_OE is None else np.asarray(R_OE, float)
        v = np.zeros(3) if v_OE_O is None else np.asarray(v_OE_O, float)
        w = np.zeros(3) if w_OE_O is None else np.asarray(w_OE_O, float)
        self._inputs(np.asarray(F_m_E, float), R, v, w)
        self._y[:] = self._bank.reset(self._u)
        return self._output().copy()

    def step(self, F_m_E: ArrayLike, R_OE: ArrayLike, v_OE_O: ArrayLike,
             w_OE_O: ArrayLike) -> Array:
        """One sample: sensor wrench ^E F_m (N, N m; in E), pose R_OE, twist of E in O.

        Returns ^B F_hat_Ba (6,): the operator's wrench moved to B, in B (eq. 19).
        """
        self._inputs(np.asarray(F_m_E, float), np.asarray(R_OE, float),
                     np.asarray(v_OE_O, float), np.asarray(w_OE_O, float))
        self._bank.step(self._u, self._y)
        return self._output().copy()

    # ------------------------------------------------------------------ outputs
    @property
    def F_Ba_B_hat(self) -> Array:
        """The last estimate ^B F_hat_Ba (copy)."""
        return self._F_hat.copy()

    @property
    def R_OB(self) -> Array:
        """The object's orientation at the last step (copy)."""
        return self._R_OB.copy()

    def at(self, R_BX: ArrayLike, p_BX_B: ArrayLike) -> Array:
        """The estimate moved to the origin of X and expressed in X (eqs. 1, 25, 26).

        ``R_BX`` is X's orientation in B, ``p_BX_B`` the vector from B to X's origin, in B.
        The moment about X is n_B + (B - X) x f = n_B + p_XB x f.
        """
        R_XB = np.asarray(R_BX, float).T
        p_XB_X = -R_XB @ np.asarray(p_BX_B, float)
        return shift_wrench(self._F_hat, R_XB, p_XB_X)

    def at_H(self, R_BH: ArrayLike, p_BH_B: ArrayLike) -> Array:
        """^H F_hat_a, eq. (25) corrected: the moment arm is ^H p_BH (B seen from H), i.e.
        p_HB_H = -R_HB p_BH_B, not the printed ^H p_BE."""
        return self.at(R_BH, p_BH_B)

    def at_G(self, R_BG: ArrayLike, p_BG_B: ArrayLike) -> Array:
        """^G F_Ga, eq. (26): the estimate moved to the virtual object's centre G, in G."""
        return self.at(R_BG, p_BG_B)

    def at_E_in_O(self) -> Array:
        """The estimate moved to E (the sensor point) and expressed in O (controller input)."""
        return self.at(self._R_OB.T, self._p_BE_B)

    def snapshot(self) -> ObserverSnapshot:
        y = self._y
        nl = y[6:12].copy()
        return ObserverSnapshot(
            v_OB_B=self._u[0:3].copy(), w_OB_B=self._u[3:6].copy(),
            a_bar_B=y[0:3].copy(), dw_bar_B=y[3:6].copy(), nonlinear_bar_B=nl,
            F_Bm_B=self._F_Bm.copy(), F_Bm_bar_B=y[12:18].copy(),
            F_Ba_B_hat=self._F_hat.copy(),
        )
