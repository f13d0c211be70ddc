"""A safe, informative excitation trajectory for the planar SCARA (docs/identification.md, 4).

Each joint follows a finite Fourier series in its velocity (Swevers et al. 1997), eq. X1:

    qd_i(t) = sum_k a_ik cos(k w_f t) + b_ik sin(k w_f t),
    q_i(t)  = q0_i + sum_k [a_ik sin(k w_f t) - b_ik (cos(k w_f t) - 1)] / (k w_f),

with sum_k a_ik = 0 (qd(0) = 0) and sum_k k b_ik = 0 (qdd(0) = 0). It is periodic, so it ends
where it starts, at rest and with zero acceleration; before t = 0 and after the last period the
robot holds q0 (a C2 junction). The design minimises the condition number of the whitened,
column-scaled identifiable regressor subject to joint ranges and a speed limit on every checked
point (joints, E, the object's envelope).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from odv import validation as v
from odv.errors import ParameterError
from odv.identification.least_squares import SENSOR_SIGMA_DEFAULT, IdentificationParams, _solve
from odv.identification.regressor import THETA_NAMES, regressor_with_bias
from odv.identification.scara_kinematics import (
    GRAVITY_O,
    JOINT_LIMITS,
    LINK_LENGTHS,
    point_speeds,
    scara_kinematics,
)

Array = NDArray[np.float64]

#: ISO 10218-1 reduced speed for collaborative operation (m/s).
ISO_REDUCED_SPEED = 0.25
#: Points (in E) whose speed is limited: E and the corners of a horizontal box around the rod
#: and its weight (the rod runs 0.41 m along -Y_E; the weight is taken 80 mm wide and 40 mm
#: past the rod's end). Vertical offsets do not change a point's speed (w is vertical).
OBJECT_ENVELOPE_E = ((0.0, 0.0, 0.0), (0.04, 0.0, 0.0), (-0.04, 0.0, 0.0),
                     (0.04, -0.45, 0.0), (-0.04, -0.45, 0.0))
Q0 = (0.0, 1.2, 0.9)
#: Magnitudes against which the design weighs the standard errors of m (kg), m c (kg m) and
#: I_xz, I_yz, I_zz (kg m^2): 1 kg, 1 kg x 1 cm, 0.01 kg m^2 (the rod's I_zz about its COM).
PARAMETER_SCALES = (1.0, 0.01, 0.01, 0.01, 0.01, 0.01, 0.01, 0.01, 0.01, 0.01)

# Design found by optimize_excitation(n_harmonics=5, period_s=4.0, n_periods=5, seed=1,
# maxiter=100) (133 s on one core), rounded to 1e-6 rad/s: harmonics 2..5 of a and b per joint
# (rad/s); harmonic 1 follows from the start-at-rest constraints. See docs/identification.md.
_DEFAULT_FREE = (
    ((0.005858, -0.009817, -0.005132, -0.000255), (0.094858, 0.173309, 0.326505, -0.410912)),
    ((-0.134555, -0.1298, -0.093499, 0.571572), (-0.0788, -0.260287, -0.613429, 0.696224)),
    ((0.211285, 0.154703, -0.086221, -0.620458), (-0.032974, 0.059141, 0.295961, -0.279695)),
)
DEFAULT_PERIOD_S = 4.0
DEFAULT_N_PERIODS = 5


@dataclass(frozen=True)
class ExcitationParams:
    """Fourier excitation: ``a``, ``b`` (3, K) in rad/s (eq. X1), base period ``period_s``,
    ``n_periods`` repetitions, start/end configuration ``q0`` (rad)."""

    a: Array
    b: Array
    period_s: float = 10.0
    n_periods: int = 2
    q0: tuple[float, float, float] = Q0

    def __post_init__(self) -> None:
        a = v.finite_array("a", self.a)
        b = v.finite_array("b", self.b, a.shape)
        if a.ndim != 2 or a.shape[0] != 3 or a.shape[1] < 2:
            raise ParameterError("a", "must have shape (3, K) with K >= 2", a.shape)
        object.__setattr__(self, "a", a)
        object.__setattr__(self, "b", b)
        v.positive("period_s", self.period_s, "s")
        v.integer("n_periods", self.n_periods, minimum=1)
        object.__setattr__(self, "q0", tuple(v.finite_array("q0", self.q0, (3,)).tolist()))
        k = np.arange(1, a.shape[1] + 1)
        scale = max(1.0, float(np.abs(a).max()), float(np.abs(b).max()))
        if np.abs(a.sum(axis=1)).max() > 1e-9 * scale:
            raise ParameterError("a", "sum over harmonics must be 0 (start at rest)", a.sum(1))
        if np.abs(b @ k).max() > 1e-9 * scale * k[-1]:
            raise ParameterError("b", "sum of k b_k must be 0 (zero start acceleration)", b @ k)

    @classmethod
    def from_free(cls, free: ArrayLike, n_harmonics: int, **kw: Any) -> ExcitationParams:
        """From the 3 * 2 (K - 1) free coefficients (harmonics 2..K of a and b); harmonic 1
        takes the values that satisfy the start-at-rest constraints."""
        K = int(n_harmonics)
        x = np.asarray(free, dtype=float).reshape(3, 2, K - 1)
        k = np.arange(2, K + 1)
        a = np.concatenate([-x[:, 0].sum(axis=1, keepdims=True), x[:, 0]], axis=1)
        b = np.concatenate([-(x[:, 1] @ k)[:, None], x[:, 1]], axis=1)
        return cls(a, b, **kw)

    @property
    def duration(self) -> float:
        return self.period_s * self.n_periods


@dataclass(frozen=True)
class FourierExcitation:
    """Callable trajectory: ``traj(t) -> (q, qd, qdd)``, each (..., 3), t in s (any shape)."""

    params: ExcitationParams
    _k: Array = field(init=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_k", np.arange(1, self.params.a.shape[1] + 1, dtype=float))

    @property
    def duration(self) -> float:
        return self.params.duration

    def __call__(self, t: ArrayLike) -> tuple[Array, Array, Array]:
        p = self.params
        t = np.asarray(t, dtype=float)
        inside = (t >= 0.0) & (t <= p.duration)
        wk = 2.0 * np.pi / p.period_s * self._k  # (K,)
        ph = np.where(inside, t, 0.0)[..., None] * wk  # (..., K)
        c, s = np.cos(ph), np.sin(ph)
        # eq. X1
        q = np.asarray(p.q0) + (s / wk) @ p.a.T - ((c - 1.0) / wk) @ p.b.T
        qd = c @ p.a.T + s @ p.b.T
        qdd = (-s * wk) @ p.a.T + (c * wk) @ p.b.T
        q = np.where(inside[..., None], q, np.asarray(p.q0))
        qd = np.where(inside[..., None], qd, 0.0)
        qdd = np.where(inside[..., None], qdd, 0.0)
        return q, qd, qdd


@dataclass(frozen=True)
class ExcitationReport:
    """Limits and information content of an excitation (from dense sampling)."""

    duration: float
    sample_rate: float
    condition_number: float
    identifiable_names: tuple[str, ...]
    max_point_speed: float
    speed_limit: float
    speed_margin: float
    max_abs_q: tuple[float, float, float]
    joint_margins: tuple[float, float, float]
    max_abs_qd: tuple[float, float, float]
    max_abs_qdd: tuple[float, float, float]
    max_accel_E: float

    @property
    def within_limits(self) -> bool:
        return self.speed_margin >= 0.0 and min(self.joint_margins) >= 0.0

    def summary(self) -> str:
        return (
            f"excitation: {self.duration:.1f} s at {self.sample_rate:.0f} Hz, condition number "
            f"{self.condition_number:.3g} on {len(self.identifiable_names)} identifiable "
            f"unknowns; max point speed {self.max_point_speed * 1e3:.1f} mm/s (limit "
            f"{self.speed_limit * 1e3:.0f}, margin {self.speed_margin * 1e3:.1f}); joint "
            f"margins {tuple(round(m, 3) for m in self.joint_margins)} rad; max |qdd| "
            f"{tuple(round(x, 2) for x in self.max_abs_qdd)} rad/s^2; max |a_E| "
            f"{self.max_accel_E:.2f} m/s^2"
        )


def default_excitation_params() -> ExcitationParams:
    """The stored optimised design (see :func:`optimize_excitation`)."""
    return ExcitationParams.from_free(np.array(_DEFAULT_FREE), 5, period_s=DEFAULT_PERIOD_S,
                                      n_periods=DEFAULT_N_PERIODS, q0=Q0)


def excitation_trajectory(params: ExcitationParams | None = None) -> FourierExcitation:
    """The SCARA excitation as a function of time: ``q, qd, qdd = traj(t)``."""
    return FourierExcitation(params or default_excitation_params())


def _regressor_samples(traj: FourierExcitation, t: Array) -> Array:
    q, qd, qdd = traj(t)
    kin = scara_kinematics(q, qd, qdd, LINK_LENGTHS)
    phi = kin["phi_E"]
    g_E = np.stack([np.cos(phi) * GRAVITY_O[0] + np.sin(phi) * GRAVITY_O[1],
                    -np.sin(phi) * GRAVITY_O[0] + np.cos(phi) * GRAVITY_O[1],
                    np.full_like(phi, GRAVITY_O[2])], axis=-1)
    return regressor_with_bias(kin["a_OE_E"], kin["w_OE_E"], kin["dw_OE_E"], g_E)


def excitation_condition_number(
    traj: FourierExcitation, sample_rate: float = 500.0,
    sigma_F: tuple[float, ...] = SENSOR_SIGMA_DEFAULT,
) -> tuple[float, tuple[str, ...]]:
    """Condition number of the whitened, column-scaled regressor on its identifiable subspace
    (the one :func:`odv.identification.identify` reports), and the identifiable unknowns."""
    t = np.arange(0.0, traj.duration, 1.0 / sample_rate)
    A = _regressor_samples(traj, t)
    prm = IdentificationParams(sigma_F=sigma_F)
    _, _, null, _, _, cond, _, _ = _solve(A, np.zeros(A.shape[:2]), np.asarray(sigma_F), prm)
    ident = np.linalg.norm(null, axis=1) < prm.identifiable_tol
    return cond, tuple(n for n, ok in zip(THETA_NAMES, ident, strict=True) if ok)


def excitation_report(
    traj: FourierExcitation | None = None,
    sample_rate: float = 500.0,
    speed_limit: float = ISO_REDUCED_SPEED,
    points_E: ArrayLike = OBJECT_ENVELOPE_E,
    joint_limits: tuple[float, ...] = JOINT_LIMITS,
) -> ExcitationReport:
    """Check an excitation densely (``sample_rate`` Hz): speeds of the joints, E and the
    object's envelope against ``speed_limit`` (m/s), joint angles against ``joint_limits``,
    and its condition number."""
    traj = traj or excitation_trajectory()
    t = np.linspace(0.0, traj.duration, int(np.ceil(traj.duration * sample_rate)) + 1)
    q, qd, qdd = traj(t)
    kin = scara_kinematics(q, qd, qdd, LINK_LENGTHS)
    speeds = np.concatenate(
        [point_speeds(kin, points_E), np.linalg.norm(kin["joint_velocities_O"], axis=-1)], axis=-1
    )
    vmax = float(speeds.max())
    max_q = np.abs(q).max(axis=0)
    cond, names = excitation_condition_number(traj, sample_rate)
    return ExcitationReport(
        duration=traj.duration,
        sample_rate=sample_rate,
        condition_number=cond,
        identifiable_names=names,
        max_point_speed=vmax,
        speed_limit=speed_limit,
        speed_margin=speed_limit - vmax,
        max_abs_q=tuple(max_q.tolist()),
        joint_margins=tuple((np.asarray(joint_limits) - max_q).tolist()),
        max_abs_qd=tuple(np.abs(qd).max(axis=0).tolist()),
        max_abs_qdd=tuple(np.abs(qdd).max(axis=0).tolist()),
        max_accel_E=float(np.linalg.norm(kin["a_OE_O"], axis=-1).max()),
    )


def optimize_excitation(
    n_harmonics: int = 5,
    period_s: float = 10.0,
    n_periods: int = 2,
    q0: tuple[float, float, float] = Q0,
    speed_fraction: float = 0.9,
    joint_margin: float = 0.2,
    points_E: ArrayLike = OBJECT_ENVELOPE_E,
    grid_per_period: int = 200,
    maxiter: int = 60,
    seed: int = 0,
    x0: ArrayLike | None = None,
) -> tuple[ExcitationParams, float]:
    """Minimise the (log) condition number over the free Fourier coefficients (SLSQP).

    Constraints on a grid of ``grid_per_period`` points per period: every checked point's
    speed <= ``speed_fraction`` * 0.25 m/s and |q_i| <= limit_i - ``joint_margin``. Returns
    the design and its condition number at 500 Hz. Dense-check the result with
    :func:`excitation_report` (the grid may miss a peak between its points).
    """
    from scipy.optimize import minimize

    K = int(n_harmonics)
    kw = {"period_s": period_s, "n_periods": 1, "q0": q0}
    t = np.linspace(0.0, period_s, grid_per_period, endpoint=False)
    vlim = speed_fraction * ISO_REDUCED_SPEED
    qlim = np.asarray(JOINT_LIMITS) - joint_margin
    sig = np.asarray(SENSOR_SIGMA_DEFAULT)
    prm = IdentificationParams()

    def traj_of(x: Array) -> FourierExcitation:
        return FourierExcitation(ExcitationParams.from_free(x, K, **kw))

    ok = np.array([n not in ("I_xx", "I_xy", "I_yy") for n in THETA_NAMES])
    ref = np.asarray(PARAMETER_SCALES)[ok[:10]]

    def cost(x: Array) -> float:
        # eq. X2: worst relative Cramer-Rao standard error of the 7 inertial unknowns (per
        # sqrt(sample), weighted by PARAMETER_SCALES) plus a little of log(cond)
        A = _regressor_samples(traj_of(x), t)
        Aw = (A / sig[None, :, None]).reshape(-1, 16)[:, ok]
        M = Aw.T @ Aw
        try:
            sd = np.sqrt(np.diag(np.linalg.inv(M)))[:7] * np.sqrt(len(t))
        except np.linalg.LinAlgError:
            return 50.0
        cond = _solve(A, np.zeros(A.shape[:2]), sig, prm)[5]
        return float(np.log(np.max(sd / ref)) + 0.1 * np.log(cond))

    def cons(x: Array) -> Array:
        q, qd, qdd = traj_of(x)(t)
        kin = scara_kinematics(q, qd, qdd)
        sp = np.concatenate([point_speeds(kin, points_E),
                             np.linalg.norm(kin["joint_velocities_O"], axis=-1)], axis=-1)
        return np.concatenate([((vlim**2 - sp**2) / vlim**2).ravel(),
                               (qlim - np.abs(q)).ravel()])

    if x0 is None:
        # random start with an empty first harmonic (energy in the fast, informative ones)
        rng = np.random.default_rng(seed)
        xr = rng.standard_normal((3, 2, K - 1))
        k = np.arange(2, K + 1)
        xr[:, 0] -= xr[:, 0].mean(axis=1, keepdims=True)
        xr[:, 1] -= np.outer(xr[:, 1] @ k, k) / (k @ k)
        x = 0.02 * xr.ravel()
    else:
        x = np.asarray(x0, dtype=float)
    # scale the start onto the constraint boundary (speed ~ linear in the amplitude)
    lo, hi = 0.0, 1.0
    while cons(hi * x).min() >= 0.0:
        lo, hi = hi, 2.0 * hi
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if cons(mid * x).min() >= 0.0 else (lo, mid)
    x = lo * x
    res = minimize(cost, x, method="SLSQP", constraints=[{"type": "ineq", "fun": cons}],
                   options={"maxiter": maxiter, "ftol": 1e-6})
    xbest = res.x if cons(res.x).min() >= -1e-6 and res.fun < cost(x) else x
    design = ExcitationParams.from_free(xbest, K, period_s=period_s, n_periods=n_periods, q0=q0)
    cond, _ = excitation_condition_number(FourierExcitation(design))
    return design, cond
