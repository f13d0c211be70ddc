"""The DOB's filters Q_i(s) (eq. 18) and pseudo-differentiators s*Q_i(s) (eqs. 20, 22).

Continuous filters are written as algebra on ``control.tf('s')`` and discretised with
``control.sample_system`` (python-control is imported on first use: it pulls in matplotlib).
The default method is the first-order hold ("foh", the
triangle-hold equivalent): it is exact at DC, its phase error stays below 0.6 deg up to a
quarter of the sample rate for the paper's numbers (omega_n = 2*pi*10 rad/s, zeta = 1.2,
dt = 2 ms), and its magnitude error stays below 1 dB up to about 90 Hz (1.7 dB for Q, 2.1 dB
for s*Q at 125 Hz). ``docs/observer.md`` compares it with Tustin and ZOH.

A :class:`BiquadBank` runs N independent second-order sections in transposed direct form II,
vectorised over the channels, with preallocated buffers: the observer's whole filtering is
one call per step.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from odv.errors import ParameterError

if TYPE_CHECKING:
    import control as ct

Array = NDArray[np.float64]


def _ct():  # python-control imports matplotlib: keep it out of ``import odv.estimation``
    import control

    return control

#: Discretisation methods accepted by :func:`discretise` (python-control names).
DISCRETISATIONS = ("foh", "tustin", "zoh")


def q_filter(omega_n: float, zeta: float) -> ct.TransferFunction:
    """Q(s) = omega_n^2 / (s^2 + 2 zeta omega_n s + omega_n^2), eq. (18). Unit DC gain."""
    s = _ct().tf("s")
    return omega_n**2 / (s**2 + 2.0 * zeta * omega_n * s + omega_n**2)


def sq_filter(omega_n: float, zeta: float) -> ct.TransferFunction:
    """s Q(s): the pseudo-differentiator of eqs. (20), (22) (Q applied to the derivative)."""
    return _ct().tf("s") * q_filter(omega_n, zeta)


def discretise(G: ct.TransferFunction, dt: float, method: str = "foh") -> tuple[Array, Array]:
    """(num, den) of G sampled at ``dt`` by ``method``, each of length 3, with den[0] == 1.

    ``G`` must be at most second order and proper. The coefficients are in powers of z^-1.
    """
    if method not in DISCRETISATIONS:
        raise ParameterError("discretisation", f"must be one of {', '.join(DISCRETISATIONS)}",
                             method)
    Gd = _ct().sample_system(G, dt, method=method)
    num = np.atleast_1d(np.asarray(Gd.num[0][0], dtype=float))
    den = np.atleast_1d(np.asarray(Gd.den[0][0], dtype=float))
    if den.size > 3 or num.size > den.size:
        raise ValueError("discretise() handles proper filters of order <= 2")
    # Pad to z^2 / z^2 (leading zeros in num are delays in z^-1).
    num = np.concatenate([np.zeros(den.size - num.size), num])
    num, den = num / den[0], den / den[0]
    out_n, out_d = np.zeros(3), np.zeros(3)
    out_n[: num.size], out_d[: den.size] = num, den
    return out_n, out_d


def frequency_response_error(
    G: ct.TransferFunction, dt: float, method: str = "foh", f_max: float | None = None,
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
    ratio = Hd / G(1j * w)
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

    def state(self) -> Array:
        """A copy of the (N, 2) state [s1, s2]."""
        return np.stack([self._s1, self._s2], axis=1)
