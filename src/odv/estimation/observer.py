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

The arithmetic of a sample is in :mod:`odv.estimation.kernel` (numba);
:class:`HandlingWrenchObserver` discretises the filters (scipy), validates and converts its
inputs, keeps the kernel's parameter and state arrays (``P``, ``S``) and reads its outputs
from ``S``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, cast

import numpy as np
from numpy.typing import ArrayLike, NDArray

from odv import validation as val
from odv.arrays import float_array, require_sample
from odv.errors import ParameterError
from odv.estimation import kernel as K
from odv.estimation.filters import (
    DISCRETISATIONS,
    discretise,
    q_filter_coeffs,
    sq_filter_coeffs,
)
from odv.spatial import is_rotation, shift_wrench
from odv.spatial.kernel import rotation_error

Array = NDArray[np.float64]

# The paper's rod (Tables II-III, docs/frames.md); odv.experiments.layout holds the same numbers
# (a test checks they agree) but the core package does not import the experiments layer.
_ROD_MASS = 1.12
_ROD_INERTIA_B = ((1.57e-2, 0.0, 0.0), (0.0, 1.57e-2, 0.0), (0.0, 0.0, 3.4e-4))
_ROD_R_EB = ((0.0, 1.0, 0.0), (0.0, 0.0, -1.0), (-1.0, 0.0, 0.0))
_ROD_P_EB_E = (0.0, -0.342, 0.0)

METHODS = ("dob", "easy")
#: the bounds of a sample :meth:`HandlingWrenchObserver.step` takes: a wrist sensor's wrench
#: (N, N m; as odv.cycle's), the speed of E (m/s) and its angular rate (rad/s). Beyond them a
#: reading is a glitch, not a measurement: refused, it would overflow the filters' states
MAX_ABS_WRENCH = 1.0e5
MAX_ABS_SPEED = 1.0e3
MAX_ABS_RATE = 1.0e3


#: how far a sample's R_OE may be from a rotation (entries of R^T R - I, det R - 1)
ROTATION_TOL = 1e-6


def _require_rotation(R9: Array, R: Array) -> None:
    """Refuse a pose that is not a rotation, naming it (a scaled, sheared or mirrored R_OE
    would give a wrong estimate without any sign of it)."""
    err = rotation_error(R9)
    if not err <= ROTATION_TOL:
        off = (f"off by {err:.3g}" if err < np.inf else "an entry is not finite"
               if not np.isfinite(R9).all() else f"an entry is {np.abs(R9).max():.3g}")
        raise ParameterError("R_OE", f"must be a rotation (R^T R = I and det R = 1 to "
                             f"{ROTATION_TOL:g}; {off})", R)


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
    discretisation: "foh" (default), "tustin", "zoh" (scipy.signal.cont2discrete) or "fit"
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
        set_(self, "mass", val.body_mass("mass", self.mass))
        set_(self, "inertia_B", val.inertia("inertia_B", self.inertia_B))
        val.moments_at_least("inertia_B", np.asarray(self.inertia_B), self.inertia_B)
        R = val.finite_array("R_EB", self.R_EB, (3, 3))
        if not is_rotation(R, tol=1e-6):
            raise ParameterError("R_EB", "must be a rotation matrix (orthonormal, det +1)",
                                 self.R_EB)
        set_(self, "R_EB", R)
        set_(self, "p_EB_E", val.finite_array("p_EB_E", self.p_EB_E, (3,)))
        set_(self, "gravity_O", val.finite_array("gravity_O", self.gravity_O, (3,)))
        set_(self, "q_omega_n", _per_channel("q_omega_n", self.q_omega_n))
        set_(self, "q_zeta", _per_channel("q_zeta", self.q_zeta))
        for key, limit, unit in (("mass", 1e4, "kg"), ("inertia_B", 1e4, "kg m^2"),
                                 ("p_EB_E", 10.0, "m"), ("gravity_O", 1e3, "m/s^2"),
                                 ("q_omega_n", 1e6, "rad/s"), ("q_zeta", 1e3, "")):
            val.at_most(key, getattr(self, key), limit, unit)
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


class HandlingWrenchObserver:
    """^B F_hat_Ba from the sensor wrench ^E F_m and the pose and twist of E in O (eq. 19).

    Filter channels (18 second-order sections, one bank):
    0-2 sQ_1..3 on v_OB_B (eq. 20); 3-5 sQ_4..6 on w_OB_B (eq. 22); 6-8 Q_1..3 on
    m w x v - m ^B g; 9-11 Q_4..6 on w x (I w) (identity when filter_nonlinear_terms is
    False); 12-17 Q_7..12 on ^B F_Bm (eq. 23).

    ``P`` and ``S`` are the float64 arrays of :mod:`odv.estimation.kernel` (constants;
    state and outputs): compiled code may call ``kernel.observer_step(obs.P, obs.S, ...)``
    directly and read the estimate at ``kernel.S_FHAT``.
    """

    def __init__(self, params: ObserverParams, dt: float):
        if not isinstance(params, ObserverParams):
            raise ParameterError("params", "must be an ObserverParams", type(params).__name__)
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
            num[i], den[i] = discretise(sq_filter_coeffs(wn[i], zeta[i]), self.dt, method)
            if params.filter_nonlinear_terms:  # same Q_i on that channel's nonlinear terms
                num[6 + i], den[6 + i] = discretise(q_filter_coeffs(wn[i], zeta[i]), self.dt,
                                                    method)
            else:
                num[6 + i], den[6 + i] = (1.0, 0.0, 0.0), (1.0, 0.0, 0.0)
        for i in range(6):  # eq. (23): Q_7..Q_12 on the sensor wrench at B
            num[12 + i], den[12 + i] = discretise(q_filter_coeffs(wn[6 + i], zeta[6 + i]),
                                                  self.dt, method)
        if not np.allclose(den[:, 0], 1.0):
            raise ValueError("den[:, 0] must be 1")

        R_EB = np.asarray(params.R_EB, dtype=float)
        p_EB_E = np.asarray(params.p_EB_E, dtype=float)
        P = np.zeros(K.P_SIZE)
        P[K.P_M] = params.mass
        P[K.P_I:K.P_I + 9] = np.ravel(params.inertia_B)
        P[K.P_R_EB:K.P_R_EB + 9] = R_EB.ravel()
        P[K.P_R_BE:K.P_R_BE + 9] = R_EB.T.ravel()
        P[K.P_P_EB_E:K.P_P_EB_E + 3] = p_EB_E
        #: the paper's ^B p_EB ("position of E observed from B") = p_BE_B
        P[K.P_P_BE_B:K.P_P_BE_B + 3] = -R_EB.T @ p_EB_E
        P[K.P_MG_O:K.P_MG_O + 3] = params.mass * np.asarray(params.gravity_O, dtype=float)
        for off, col in ((K.P_B0, num[:, 0]), (K.P_B1, num[:, 1]), (K.P_B2, num[:, 2]),
                         (K.P_A1, den[:, 1]), (K.P_A2, den[:, 2]),
                         (K.P_DC, num.sum(axis=1) / den.sum(axis=1))):
            P[off:off + 18] = col
        P[K.P_EASY] = float(params.method == "easy")
        #: the kernel's constants (see odv.estimation.kernel)
        self.P = P
        #: the kernel's state and outputs (see odv.estimation.kernel)
        self.S = np.zeros(K.S_SIZE)
        self.reset()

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
        the object starts with a zero estimate and no transient. The inputs are refused as
        :meth:`step` refuses them (a NaN or absurd one would stay in the filters' state),
        and the state is then left as it was.
        """
        R = np.eye(3) if R_OE is None else float_array("R_OE", R_OE, (3, 3))
        _require_rotation(R.reshape(9), R)
        if F_m_E is None:
            K.observer_cold_reset(self.P, self.S, R.reshape(9), 0)
        else:
            F = float_array("F_m_E", F_m_E, (6,))
            v = np.zeros(3) if v_OE_O is None else float_array("v_OE_O", v_OE_O, (3,))
            w = np.zeros(3) if w_OE_O is None else float_array("w_OE_O", w_OE_O, (3,))
            require_sample(("F_m_E", F, MAX_ABS_WRENCH), ("v_OE_O", v, MAX_ABS_SPEED),
                           ("w_OE_O", w, MAX_ABS_RATE))
            v0, v1, v2 = v.tolist()
            w0, w1, w2 = w.tolist()
            K.observer_reset(self.P, self.S, F, 0, R.reshape(9), 0, v0, v1, v2, w0, w1, w2)
        return self.S[K.S_FHAT:K.S_FHAT + 6].copy()

    def step(self, F_m_E: ArrayLike, R_OE: ArrayLike, v_OE_O: ArrayLike,
             w_OE_O: ArrayLike) -> Array:
        """One sample: sensor wrench ^E F_m (N, N m; in E), pose R_OE, twist of E in O.

        Returns ^B F_hat_Ba (6,): the operator's wrench moved to B, in B (eq. 19). Inputs are
        any array-likes of shapes (6,), (3, 3), (3,), (3,); a wrong shape, or a value that is
        not finite or beyond MAX_ABS_WRENCH, a rotation's entries, MAX_ABS_SPEED or
        MAX_ABS_RATE (the estimate would be NaN or overflow from then on:
        odv.cycle.ControlCycle holds on such a sample instead), raises ParameterError (a
        ValueError) naming the argument.
        """
        F = float_array("F_m_E", F_m_E, (6,))
        R = float_array("R_OE", R_OE, (3, 3))
        v = float_array("v_OE_O", v_OE_O, (3,))
        w = float_array("w_OE_O", w_OE_O, (3,))
        require_sample(("F_m_E", F, MAX_ABS_WRENCH), ("v_OE_O", v, MAX_ABS_SPEED),
                       ("w_OE_O", w, MAX_ABS_RATE))
        R9 = R.reshape(9)
        _require_rotation(R9, R)
        v0, v1, v2 = v.tolist()
        w0, w1, w2 = w.tolist()
        S = self.S
        K.observer_step(self.P, S, F, 0, R9, 0, v0, v1, v2, w0, w1, w2)
        return S[K.S_FHAT:K.S_FHAT + 6].copy()

    # ------------------------------------------------------------------ outputs
    @property
    def F_Ba_B_hat(self) -> Array:
        """The last estimate ^B F_hat_Ba (copy)."""
        return self.S[K.S_FHAT:K.S_FHAT + 6].copy()

    @property
    def R_OB(self) -> Array:
        """The object's orientation at the last step (copy)."""
        return self.S[K.S_R_OB:K.S_R_OB + 9].reshape(3, 3).copy()

    def at(self, R_BX: ArrayLike, p_BX_B: ArrayLike) -> Array:
        """The estimate moved to the origin of X and expressed in X (eqs. 1, 25, 26).

        ``R_BX`` is X's orientation in B, ``p_BX_B`` the vector from B to X's origin, in B.
        The moment about X is n_B + (B - X) x f = n_B + p_XB x f.
        """
        R_XB = np.asarray(R_BX, float).T
        p_XB_X = -R_XB @ np.asarray(p_BX_B, float)
        return shift_wrench(self.S[K.S_FHAT:K.S_FHAT + 6], R_XB, p_XB_X)

    def at_H(self, R_BH: ArrayLike, p_BH_B: ArrayLike) -> Array:
        """^H F_hat_a, eq. (25) corrected: the moment arm is ^H p_BH (B seen from H), i.e.
        p_HB_H = -R_HB p_BH_B, not the printed ^H p_BE."""
        return self.at(R_BH, p_BH_B)

    def at_G(self, R_BG: ArrayLike, p_BG_B: ArrayLike) -> Array:
        """^G F_Ga, eq. (26): the estimate moved to the virtual object's centre G, in G."""
        return self.at(R_BG, p_BG_B)

    def at_E_in_O(self) -> Array:
        """The estimate moved to E (the sensor point) and expressed in O (controller input)."""
        return self.at(self.R_OB.T, self.P[K.P_P_BE_B:K.P_P_BE_B + 3])

    def snapshot(self) -> ObserverSnapshot:
        S = self.S
        u, y = K.S_U, K.S_Y
        return ObserverSnapshot(
            v_OB_B=S[u:u + 3].copy(), w_OB_B=S[u + 3:u + 6].copy(),
            a_bar_B=S[y:y + 3].copy(), dw_bar_B=S[y + 3:y + 6].copy(),
            nonlinear_bar_B=S[y + 6:y + 12].copy(),
            F_Bm_B=S[K.S_FBM:K.S_FBM + 6].copy(), F_Bm_bar_B=S[y + 12:y + 18].copy(),
            F_Ba_B_hat=S[K.S_FHAT:K.S_FHAT + 6].copy(),
        )

