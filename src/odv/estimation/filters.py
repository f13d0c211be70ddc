"""The DOB's filters Q_i(s) (eq. 18) and pseudo-differentiators s*Q_i(s) (eqs. 20, 22).

A continuous filter is given either as polynomial coefficients in s, ``(num, den)`` with the
highest power first (:func:`q_filter_coeffs`, :func:`sq_filter_coeffs`: what the observer
uses), or as a python-control transfer function written as algebra on ``control.tf('s')``
(:func:`q_filter`, :func:`sq_filter`: for analysis; python-control is imported on first use,
it pulls in matplotlib). :func:`discretise` takes either and samples it with
``scipy.signal.cont2discrete`` (the function python-control's ``sample_system`` calls),
once per filter on a machine: scipy's result is kept on disk (:mod:`odv.estimation.designs`)
and scipy.signal is imported only to compute a new one. The default method is the
first-order hold ("foh", the triangle-hold equivalent): it is exact at DC, its phase error
stays below 0.6 deg up to a quarter of the sample rate for the paper's numbers
(omega_n = 2*pi*10 rad/s, zeta = 1.2, dt = 2 ms), and its magnitude error stays below 1 dB
up to about 90 Hz (1.7 dB for Q, 2.1 dB for s*Q at 125 Hz). ``"fit"`` (:func:`fit_pair`)
meets 1 dB and 5 deg to f_s/4 at the paper's numbers by moving the shared poles, at the cost
of larger errors below 40 Hz and a looser sQ/Q cancellation; ``docs/observer.md`` compares
all four and says why FOH stays the default.

A :class:`BiquadBank` runs N independent second-order sections in transposed direct form II,
vectorised over the channels, with preallocated buffers (the observer itself runs the same
recursion in its compiled kernel, :mod:`odv.estimation.kernel`); :meth:`BiquadBank.run` runs
a whole series from the steady state, as the metrics' Q-filtered truth does.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from math import factorial
from typing import TYPE_CHECKING, TypeAlias

import numpy as np
from numpy.typing import ArrayLike, NDArray

from odv.errors import ParameterError
from odv.estimation import designs

if TYPE_CHECKING:
    import control as ct

    #: A continuous SISO filter: a python-control transfer function, or (num, den) in powers
    #: of s (highest first).
    Filter: TypeAlias = ct.TransferFunction | tuple[ArrayLike, ArrayLike]

Array = NDArray[np.float64]


def _ct():  # python-control imports matplotlib: keep it out of ``import odv.estimation``
    import control

    return control

#: Discretisation methods accepted by :func:`discretise`: scipy's cont2discrete names used by
#: python-control's sample_system, and "fit" (:func:`fit_pair`, a constrained minimax fit of
#: the frequency response).
DISCRETISATIONS = ("foh", "tustin", "zoh", "fit")


def q_filter_coeffs(omega_n: float, zeta: float) -> tuple[Array, Array]:
    """(num, den) in s of Q(s) = omega_n^2 / (s^2 + 2 zeta omega_n s + omega_n^2), eq. (18)."""
    wn2 = float(omega_n) ** 2
    return np.array([wn2]), np.array([1.0, 2.0 * float(zeta) * float(omega_n), wn2])


def sq_filter_coeffs(omega_n: float, zeta: float) -> tuple[Array, Array]:
    """(num, den) in s of s Q(s), the pseudo-differentiator of eqs. (20), (22)."""
    num, den = q_filter_coeffs(omega_n, zeta)
    return np.array([num[0], 0.0]), den


def _coeffs(G: Filter) -> tuple[Array, Array]:
    """(num, den) in s, highest power first, of a (num, den) pair or a SISO transfer function."""
    if isinstance(G, tuple):
        num, den = G
    else:
        num, den = G.num[0][0], G.den[0][0]
    return (np.atleast_1d(np.asarray(num, dtype=float)),
            np.atleast_1d(np.asarray(den, dtype=float)))


def q_filter(omega_n: float, zeta: float) -> ct.TransferFunction:
    """Q(s) = omega_n^2 / (s^2 + 2 zeta omega_n s + omega_n^2), eq. (18). Unit DC gain."""
    s = _ct().tf("s")
    return omega_n**2 / (s**2 + 2.0 * zeta * omega_n * s + omega_n**2)


def sq_filter(omega_n: float, zeta: float) -> ct.TransferFunction:
    """s Q(s): the pseudo-differentiator of eqs. (20), (22) (Q applied to the derivative)."""
    return _ct().tf("s") * q_filter(omega_n, zeta)


def discretise(G: Filter, dt: float, method: str = "foh") -> tuple[Array, Array]:
    """(num, den) of G sampled at ``dt`` by ``method``, each of length 3, with den[0] == 1.

    ``G`` is a python-control transfer function or a pair (num, den) of coefficients in s
    (highest power first); it must be at most second order and proper. The result is in
    powers of z^-1. ``method="fit"`` accepts only k Q(s) and k s Q(s) (eq. 18), the members
    of :func:`fit_pair`. Neither python-control nor matplotlib is imported here.
    """
    if method not in DISCRETISATIONS:
        raise ParameterError("discretisation", f"must be one of {', '.join(DISCRETISATIONS)}",
                             method)
    num_s, den_s = _coeffs(G)
    if method == "fit":
        return _discretise_fit(num_s, den_s, dt)
    num, den = _sampled(tuple(num_s.tolist()), tuple(den_s.tolist()), float(dt), method)
    return num.copy(), den.copy()


@lru_cache(maxsize=256)
def _sampled(num_s: tuple[float, ...], den_s: tuple[float, ...], dt: float, method: str
             ) -> tuple[Array, Array]:
    """:func:`discretise` by scipy, once per filter in a process (an observer samples the
    same few filters on its twelve channels), and once on this machine: scipy's result is
    kept on disk (:mod:`odv.estimation.designs`), so a start does not import scipy.signal."""

    def sample() -> tuple[Array, Array]:
        from scipy.signal import cont2discrete  # 0.5-1 s to import

        numd, dend, _ = cont2discrete((np.array(num_s), np.array(den_s)), dt, method=method)
        return numd, dend

    numd, dend = designs.cached("cont2discrete", (num_s, den_s, dt, method), sample)
    num = np.trim_zeros(numd, "f")
    den = np.trim_zeros(dend, "f")
    if den.size > 3 or num.size > den.size:
        raise ValueError("discretise() handles proper filters of order <= 2")
    # Pad to z^2 / z^2 (leading zeros in num are delays in z^-1).
    num = np.concatenate([np.zeros(den.size - num.size), num])
    num, den = num / den[0], den / den[0]
    out_n, out_d = np.zeros(3), np.zeros(3)
    out_n[: num.size], out_d[: den.size] = num, den
    out_n.setflags(write=False)
    out_d.setflags(write=False)
    return out_n, out_d


def _discretise_fit(num: Array, den: Array, dt: float) -> tuple[Array, Array]:
    """num/den = k Q(s) or k s Q(s) with Q of eq. (18): the matching member of fit_pair."""
    num = np.trim_zeros(num, "f")
    den = np.trim_zeros(den, "f")
    if den.size != 3 or den[0] == 0.0 or num.size > 2 or (num.size == 2 and num[1] != 0.0):
        raise ValueError("method 'fit' handles k wn^2/(s^2 + 2 zeta wn s + wn^2) and "
                         "k wn^2 s/(...) only")
    den = den / den[0]
    if den[2] <= 0.0 or den[1] <= 0.0:
        raise ValueError("method 'fit' needs a stable second-order denominator")
    omega_n = float(np.sqrt(den[2]))
    zeta = float(den[1] / (2.0 * omega_n))
    fit = fit_pair(omega_n, zeta, float(dt))
    if num.size == 1:  # k wn^2 / D(s) = k Q(s)
        return fit.num_q * (num[0] / den[2]), fit.den.copy()
    return fit.num_sq * (num[0] / den[2]), fit.den.copy()  # k wn^2 s / D(s) = k s Q(s)


@dataclass(frozen=True)
class FitResult:
    """A jointly fitted discrete pair (Q_d, sQ_d) sharing ``den`` (see :func:`fit_pair`).

    num_q, num_sq, den: coefficients in powers of z^-1 (den[0] == 1). omega_n_d, zeta_d: the
    continuous natural frequency and damping whose exactly mapped poles z = exp(p dt) are the
    roots of ``den``. worst_dB_q, worst_deg_q, worst_dB_sq, worst_deg_sq: the largest errors of
    G_d(e^{j w dt}) / G(j w) on the fitted band (0, f_max].
    """

    num_q: Array
    num_sq: Array
    den: Array
    omega_n_d: float
    zeta_d: float
    worst_dB_q: float
    worst_deg_q: float
    worst_dB_sq: float
    worst_deg_sq: float


# Low-frequency terms held exactly by "fit" (orders of s in the Taylor series about s = 0):
# Q: 1 and s (unit DC gain and Q's low-frequency lag 2 zeta/wn, i.e. exact on ramps);
# sQ: 1, s, s^2 (zero at DC, unit slope, and the s^2 term equal to Q's s term, so that
# sQ_d - s Q_d = O(s^3): a velocity quadratic in time cancels exactly in the observer).
_FIT_ORDERS_Q = 2
_FIT_ORDERS_SQ = 3


def _q_series(omega_n: float, zeta: float, n: int) -> Array:
    """Taylor coefficients of Q(s) about s = 0: Q = sum c_k s^k (eq. 18)."""
    d = (1.0, 2.0 * zeta / omega_n, 1.0 / omega_n**2)
    c = np.zeros(n)
    for k in range(n):
        acc = 1.0 if k == 0 else 0.0
        for j in range(max(0, k - 2), k):
            acc -= d[k - j] * c[j]
        c[k] = acc
    return c


def _numerators(den: Array, omega_n: float, zeta: float, dt: float, f: Array
                ) -> tuple[Array, Array, Array, Array]:
    """Constrained least squares (KKT) numerators of Q_d and sQ_d for the poles ``den``.

    Minimises sum |N(z)/(G(jw) A(z)) - 1|^2 over ``f`` (the relative error, linear in N)
    subject to the Taylor terms of N(e^{s dt}) = G(s) A(e^{s dt}) listed above.
    Returns num_q, num_sq and the complex ratios G_d/G on ``f`` for both.
    """
    s = 2j * np.pi * f
    zi = np.exp(-s * dt)
    powers = np.stack([np.ones_like(zi), zi, zi * zi], axis=1)
    A = powers @ den
    Q = omega_n**2 / (s * s + 2.0 * zeta * omega_n * s + omega_n**2)
    n_terms = max(_FIT_ORDERS_Q, _FIT_ORDERS_SQ)
    # Taylor rows: coefficient of s^k in sum_i b_i e^{-i s dt} is sum_i b_i (-i dt)^k / k!
    M = np.array([[(-i * dt) ** k / factorial(k) for i in range(3)] for k in range(n_terms)])
    a_ser = M @ den
    q_ser = _q_series(omega_n, zeta, n_terms)
    sq_ser = np.concatenate([[0.0], q_ser[:-1]])
    out = []
    for G, ser, k in ((Q, q_ser, _FIT_ORDERS_Q), (s * Q, sq_ser, _FIT_ORDERS_SQ)):
        rhs = np.convolve(ser, a_ser)[:k]  # Taylor terms of G(s) A(e^{s dt})
        X = powers / (G * A)[:, None]
        Xr = np.vstack([X.real, X.imag])
        yr = np.concatenate([np.ones(f.size), np.zeros(f.size)])
        kkt = np.block([[2.0 * Xr.T @ Xr, M[:k].T], [M[:k], np.zeros((k, k))]])
        b = np.linalg.solve(kkt, np.concatenate([2.0 * Xr.T @ yr, rhs]))[:3]
        out += [b, X @ b]
    return out[0], out[2], out[1], out[3]


def _mapped_den(omega_n: float, zeta: float, dt: float) -> Array:
    """Denominator with the exactly mapped poles z = exp(p dt) of s^2 + 2 zeta wn s + wn^2."""
    p = np.roots([1.0, 2.0 * zeta * omega_n, omega_n**2])
    return np.real(np.poly(np.exp(p * dt)))


@lru_cache(maxsize=256)
def fit_pair(omega_n: float, zeta: float, dt: float, f_max: float | None = None,
             n: int = 400) -> FitResult:
    """Q_d and sQ_d fitted jointly to Q(j w), j w Q(j w) on (0, f_max] (default f_s/4).

    Structure: one shared second-order denominator with poles exp(p_d dt), p_d the poles of
    s^2 + 2 zeta_d omega_n_d s + omega_n_d^2, and a 3-tap numerator each. For given poles
    the numerators are the constrained least-squares fit of the relative error (exact DC
    gain and ramp lag for Q; exact zero at DC, unit slope and O(s^3) consistency with Q for
    sQ, see ``_FIT_ORDERS_*``); (omega_n_d, zeta_d) then minimise (Nelder-Mead, started from
    the best of a grid around the exact mapping) the worst of |dB error| / 1 dB and
    |phase error| / 5 deg over both filters. See docs/observer.md for what this trades.
    """
    from scipy.optimize import minimize

    f_max = 0.25 / dt if f_max is None else f_max
    f = np.linspace(f_max / n, f_max, n)

    def unpack(x):
        return omega_n * np.exp(x[0]), zeta * np.exp(x[1])

    def score(x):
        den = _mapped_den(*unpack(x), dt)
        _, _, rq, rs = _numerators(den, omega_n, zeta, dt, f)
        r = np.concatenate([rq, rs])
        return max(np.abs(20.0 * np.log10(np.abs(r))).max(),
                   np.abs(np.degrees(np.angle(r))).max() / 5.0)

    grid = [(score((a, b)), a, b) for a in np.linspace(-0.3, 0.3, 13)
            for b in np.linspace(-0.5, 0.5, 21)]
    x0 = min(grid)[1:]
    res = minimize(score, x0, method="Nelder-Mead", options={"xatol": 1e-7, "fatol": 1e-8})
    wn_d, zeta_d = unpack(res.x)
    den = _mapped_den(wn_d, zeta_d, dt)
    num_q, num_sq, rq, rs = _numerators(den, omega_n, zeta, dt, f)
    for a in (num_q, num_sq, den):
        a.setflags(write=False)
    return FitResult(
        num_q, num_sq, den, float(wn_d), float(zeta_d),
        float(np.abs(20.0 * np.log10(np.abs(rq))).max()),
        float(np.abs(np.degrees(np.angle(rq))).max()),
        float(np.abs(20.0 * np.log10(np.abs(rs))).max()),
        float(np.abs(np.degrees(np.angle(rs))).max()))


def frequency_response_error(
    G: Filter, dt: float, method: str = "foh", f_max: float | None = None,
    n: int = 400,
) -> tuple[Array, Array, Array]:
    """(f, dB error, phase error in deg) of the discretised G against G(j w), 0 < f <= f_max.

    ``f_max`` defaults to a quarter of the sample rate. Errors are of the ratio
    G_d(e^{j w dt}) / G(j w), so they are relative (a 1 dB error at -40 dB counts as 1 dB).
    """
    f_max = 0.25 / dt if f_max is None else f_max
    f = np.linspace(f_max / n, f_max, n)
    w = 2.0 * np.pi * f
    num, den = discretise(G, dt, method)
    zi = np.exp(-1j * w * dt)
    Hd = (num[0] + num[1] * zi + num[2] * zi**2) / (den[0] + den[1] * zi + den[2] * zi**2)
    num_s, den_s = _coeffs(G)
    ratio = Hd / (np.polyval(num_s, 1j * w) / np.polyval(den_s, 1j * w))
    return f, 20.0 * np.log10(np.abs(ratio)), np.degrees(np.angle(ratio))


class BiquadBank:
    """N second-order sections y_i = (b0 + b1 z^-1 + b2 z^-2)/(1 + a1 z^-1 + a2 z^-2) u_i.

    Transposed direct form II (a minimal state-space realisation with states s1, s2)::

        y = b0 u + s1;   s1 <- b1 u - a1 y + s2;   s2 <- b2 u - a2 y

    ``num`` and ``den`` are (N, 3) arrays with den[:, 0] == 1. :meth:`step` writes into a
    preallocated output and allocates nothing.
    """

    def __init__(self, num: ArrayLike, den: ArrayLike):
        num = np.array(num, dtype=float)
        den = np.array(den, dtype=float)
        if num.ndim != 2 or num.shape[1] != 3 or den.shape != num.shape:
            raise ValueError("num and den must be (N, 3) arrays of the same shape")
        if not np.allclose(den[:, 0], 1.0):
            raise ValueError("den[:, 0] must be 1")
        self.n = num.shape[0]
        self._b0, self._b1, self._b2 = (num[:, k].copy() for k in range(3))
        self._a1, self._a2 = den[:, 1].copy(), den[:, 2].copy()
        #: DC gain of each section, G(z = 1).
        self.dc_gain = num.sum(axis=1) / den.sum(axis=1)
        self._s1 = np.zeros(self.n)
        self._s2 = np.zeros(self.n)
        self._y = np.zeros(self.n)
        self._tmp = np.zeros(self.n)

    def reset(self, u: ArrayLike | None = None) -> Array:
        """Zero state (``u`` None), or the steady state for a constant input ``u``.

        Returns the output that the next :meth:`step` with the same ``u`` produces.
        """
        if u is None:
            self._s1[:] = 0.0
            self._s2[:] = 0.0
            self._y[:] = 0.0
            return self._y.copy()
        u = np.asarray(u, dtype=float)
        y = self.dc_gain * u
        self._s1[:] = y - self._b0 * u
        self._s2[:] = self._b2 * u - self._a2 * y
        self._y[:] = y
        return y

    def step(self, u: Array, out: Array | None = None) -> Array:
        """Advance one sample with input ``u`` (N,); returns y (``out`` if given)."""
        y = self._y if out is None else out
        t = self._tmp
        s1, s2 = self._s1, self._s2
        np.multiply(self._b0, u, out=y)
        y += s1  # y = b0 u + s1
        np.multiply(self._b1, u, out=s1)
        np.multiply(self._a1, y, out=t)
        s1 -= t
        s1 += s2  # s1 = b1 u - a1 y + s2
        np.multiply(self._b2, u, out=s2)
        np.multiply(self._a2, y, out=t)
        s2 -= t  # s2 = b2 u - a2 y
        return y

    def run(self, u: ArrayLike) -> Array:
        """The outputs (T, N) for the inputs ``u`` (T, N), from the steady state of ``u[0]``
        (as the observer starts): :meth:`reset` then :meth:`step` on each row."""
        from odv.estimation.kernel import biquad_run  # numba: imported on first use

        u = np.asarray(u, dtype=float)
        y = np.empty((u.shape[0], self.n))
        if u.shape[0]:
            self.reset(u[0])
            rows = np.broadcast_to(u[:, None] if u.ndim == 1 else u, y.shape)  # as step's
            biquad_run(self._b0, self._b1, self._b2, self._a1, self._a2, self._s1, self._s2,
                       np.ascontiguousarray(rows), y)
            self._y[:] = y[-1]
        return y

    def state(self) -> Array:
        """A copy of the (N, 2) state [s1, s2]."""
        return np.stack([self._s1, self._s2], axis=1)
