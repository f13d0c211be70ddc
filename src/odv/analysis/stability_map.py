"""Stability map of the sampled 1-DOF loops over (m_d/m, force-measurement delay).

Which virtual masses can be rendered stably with a given sensor delay: the range of stable
rendered impedances, which the haptics literature calls the Z-width.

Fast path. With V re-designed for each m_d at fixed natural frequency and damping ratio,
V(z) = Nv/(m_d Dv) where Nv/Dv is the ZOH-sampled unit-mass model, and every other block is
independent of (m_d, N). Writing each block as N_x/D_x and M = 1 + N (D(z) = z^-M), the
characteristic polynomial of each loop (the numerator of its return difference multiplied by
all block denominators, which has degree 7 + M = the number of states of the interconnection)
is affine in m_d and in the shift z^M:

    chi(z) = m_d (A1 z^M + A0) + (B1 z^M + B0)

    easy:        A1 = Dv Dq (Dc Dp + Nc Np),                    A0 = 0,
                 B1 = 0,                                        B0 = Nc Nv Nq Dp
    dob:         A1 = Dc Dv Dq Dp + Np Dv (m Dc Ns + Nc Dq),    A0 = -Dc Dv Nq Dp,
                 B1 = -m Np Nc Nv Ns,                           B0 = Nc Nv Nq Dp
    dob_nocomp:  A1 = Dv Dq (Dc Dp + Np Nc),                    A0 = 0,
                 B1 = -m Np Nc Nv Ns,                           B0 = Nc Nv Nq Dp

(Q = Nq/Dq, Q m s^2 = m Ns/Dq; derivation in docs/one_dof_analysis.md). The polynomials are
formed once; the grid is then one (n_ratio * n_delay, 8 + M_max) coefficient array, padded
with trailing zeros (extra roots at z = 0, which do not change Schur stability), and tested with
a vectorised Schur-Cohn recursion: O(n^2) per polynomial, no eigenvalues.

Reference path: :func:`stability_map_reference` loops over the grid with python-control
(interconnection, ``ct.poles``); tests compare the two on a small grid.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import control as ct
import numpy as np
from numpy.typing import NDArray

from odv.analysis.one_dof import OneDofParams, interconnection
from odv.analysis.sampled import sampled_blocks
from odv.errors import ParameterError

MAP_LOOPS = ("easy", "dob", "dob_nocomp")


@dataclass(frozen=True)
class StabilityMap:
    """ratios: m_d/m (n_r,); delays: extra measurement delay N in samples (n_d,); stable[loop]:
    bool (n_r, n_d); dt [s]; mass [kg]. The total force-measurement delay is (1 + N) dt."""

    ratios: np.ndarray
    delays: np.ndarray
    stable: dict[str, np.ndarray]
    dt: float
    mass: float

    def min_stable_ratio(self, loop: str) -> np.ndarray:
        """Per delay, the smallest m_d/m on the grid above which every grid ratio is stable
        (NaN if the largest ratio is unstable): the lower edge of the renderable range."""
        st = self.stable[loop]
        out = np.full(self.delays.shape, np.nan)
        for j in range(st.shape[1]):
            col = st[:, j]
            if not col[-1]:
                continue
            bad = np.flatnonzero(~col)
            out[j] = self.ratios[0] if bad.size == 0 else self.ratios[bad[-1] + 1]
        return out

    def to_csv(self) -> str:
        lines = [
            "ratio_md_over_m,virtual_mass_kg,delay_samples,measurement_delay_ms,"
            + ",".join(f"{k}_stable" for k in MAP_LOOPS)
        ]
        for i, r in enumerate(self.ratios):
            for j, n in enumerate(self.delays):
                flags = ",".join(str(int(self.stable[k][i, j])) for k in MAP_LOOPS)
                delay_ms = (1 + int(n)) * self.dt * 1e3
                lines.append(f"{r:.6g},{r * self.mass:.6g},{int(n)},{delay_ms:.6g},{flags}")
        return "\n".join(lines) + "\n"

    def summary(self) -> dict[str, Any]:
        return {
            "dt": self.dt,
            "mass": self.mass,
            "ratios": [float(self.ratios[0]), float(self.ratios[-1]), int(self.ratios.size)],
            "delays": [int(self.delays[0]), int(self.delays[-1]), int(self.delays.size)],
            "stable_fraction": {k: float(np.mean(self.stable[k])) for k in MAP_LOOPS},
            "min_stable_ratio": {
                k: [None if math.isnan(x) else float(x) for x in self.min_stable_ratio(k)]
                for k in MAP_LOOPS
            },
        }


def _check_grid(ratios: Any, delays: Any) -> tuple[np.ndarray, np.ndarray]:
    r = np.atleast_1d(np.asarray(ratios, dtype=float))
    d = np.atleast_1d(np.asarray(delays))
    if r.ndim != 1 or r.size == 0 or not np.all(np.isfinite(r)) or np.any(r <= 0):
        raise ParameterError("ratios", "must be a non-empty list of m_d/m > 0", ratios)
    if d.ndim != 1 or d.size == 0 or not np.all(np.mod(d, 1) == 0) or np.any(d < 0):
        raise ParameterError("delays", "must be a non-empty list of integers >= 0", delays)
    return r, d.astype(int)


def _nd(tf: ct.TransferFunction) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    return np.asarray(tf.num[0][0], dtype=float), np.asarray(tf.den[0][0], dtype=float)


def characteristic_parts(params: OneDofParams) -> dict[str, tuple[np.ndarray, ...]]:
    """(A1, A0, B1, B0) per loop, descending powers of z (see the module docstring)."""
    b = sampled_blocks(map_params(params, 1.0), 0)
    Np, Dp = _nd(b.P)
    Nc, Dc = _nd(b.C)
    Nv, Dv = _nd(b.V)  # unit mass: V = Nv / (m_d Dv)
    Nq, Dq = _nd(b.Q)
    Na, Da = _nd(b.Qa)
    Ns = Na * (Dq[0] / Da[0]) / params.mass  # Q m s^2 = m Ns / Dq
    if not np.allclose(Da * (Dq[0] / Da[0]), Dq, rtol=1e-9, atol=0.0):
        raise RuntimeError("Q and Q m s^2 must share a denominator")
    m = params.mass
    mul, add = np.polymul, np.polyadd
    zero = np.zeros(1)
    B0 = mul(mul(Nc, Nv), mul(Nq, Dp))
    B1_dob = -m * mul(mul(Np, Nc), mul(Nv, Ns))
    pos_cl = add(mul(Dc, Dp), mul(Nc, Np))
    return {
        "easy": (mul(mul(Dv, Dq), pos_cl), zero, zero, B0),
        "dob": (
            add(mul(mul(Dc, Dv), mul(Dq, Dp)), mul(mul(Np, Dv), add(m * mul(Dc, Ns), mul(Nc, Dq)))),
            -mul(mul(Dc, Dv), mul(Nq, Dp)),
            B1_dob,
            B0,
        ),
        "dob_nocomp": (mul(mul(Dv, Dq), pos_cl), zero, B1_dob, B0),
    }


def characteristic_coefficients(
    params: OneDofParams,
    loop: str,
    ratios: np.ndarray,
    delays: np.ndarray,
    parts: dict[str, tuple[np.ndarray, ...]] | None = None,
) -> np.ndarray:
    """Coefficient array (n_r, n_d, L) of chi(z) z^k (padded to a common length L)."""
    parts = characteristic_parts(params) if parts is None else parts
    A1, A0, B1, B0 = parts[loop]
    shifts = delays + 1  # M = 1 + N
    length = len(A1) + int(shifts.max())
    X = np.zeros((delays.size, length))
    Y = np.zeros((delays.size, length))
    for j, M in enumerate(shifts):
        deg = len(A1) - 1 + M  # degree of chi for this delay
        for target, hi, lo in ((X, A1, A0), (Y, B1, B0)):
            row = np.zeros(deg + 1)
            end = deg + 1 - M  # hi(z) z^M: hi's coefficients, then M zeros
            row[end - len(hi) : end] += hi
            row[deg + 1 - len(lo) :] += lo
            target[j, : deg + 1] = row
    m_d = ratios * params.mass
    return m_d[:, None, None] * X[None] + Y[None]


def schur_stable(coeffs: np.ndarray) -> np.ndarray:
    """All roots strictly inside the unit circle, for each row of a real coefficient array
    (descending powers, shape (..., n + 1)); vectorised Schur-Cohn (Levinson) recursion.

    For p(z) = c_0 z^n + ... + c_n the reflection coefficient is k = c_n / c_0; p is Schur
    stable iff |k| < 1 and (p(z) - k z^n p(1/z)) / z (degree n - 1) is Schur stable. The
    leading coefficient shrinks by (1 - k^2) per step and no coefficient grows by more than
    (1 + |k|), so for n ~ 100 no rescaling is needed.
    """
    # Coefficient index first, batch contiguous: every step works on whole rows.
    c = np.array(coeffs, dtype=float).reshape(-1, coeffs.shape[-1]).T.copy()
    ok = c[0] != 0.0
    c[0, ~ok] = 1.0
    c /= np.max(np.abs(c), axis=0, keepdims=True)
    tmp = np.empty_like(c)
    for n in range(c.shape[0] - 1, 0, -1):
        k = c[n] / c[0]
        bad = ~(np.abs(k) < 1.0)
        if bad.any():
            ok &= ~bad
            k[bad] = 0.0  # rows already failed: keep the recursion finite
        t = tmp[:n]
        np.multiply(c[n:0:-1], k, out=t)
        c[:n] -= t
    return ok.reshape(coeffs.shape[:-1])


def stability_map(params: OneDofParams, ratios: Any = None, delays: Any = None) -> StabilityMap:
    """Vectorised map; ``ratios`` m_d/m (default 100 values, log-spaced 0.02..20, which
    reaches E1's m_d/m = 13), ``delays``
    extra measurement delays in samples (default 0..49). V keeps the natural frequency and
    damping ratio of ``params`` at every m_d."""
    if ratios is None:
        ratios = np.logspace(math.log10(0.02), math.log10(20.0), 100)
    if delays is None:
        delays = np.arange(50)
    r, d = _check_grid(ratios, delays)
    parts = characteristic_parts(params)  # formed once, evaluated over the whole grid
    stable = {
        k: schur_stable(characteristic_coefficients(params, k, r, d, parts)) for k in MAP_LOOPS
    }
    return StabilityMap(ratios=r, delays=d, stable=stable, dt=params.dt, mass=params.mass)


def stability_map_reference(params: OneDofParams, ratios: Any, delays: Any) -> StabilityMap:
    """The same map by a plain python-control loop: interconnect each grid point, ``ct.poles``."""
    r, d = _check_grid(ratios, delays)
    stable = {k: np.zeros((r.size, d.size), dtype=bool) for k in MAP_LOOPS}
    for i, ratio in enumerate(r):
        p = map_params(params, ratio * params.mass)
        for j, n in enumerate(d):
            b = sampled_blocks(p, int(n))
            for k in MAP_LOOPS:
                stable[k][i, j] = bool(np.all(np.abs(ct.poles(interconnection(b, k))) < 1.0))
    return StabilityMap(ratios=r, delays=d, stable=stable, dt=params.dt, mass=params.mass)


def map_params(params: OneDofParams, virtual_mass: float) -> OneDofParams:
    """``params`` with m_d replaced and V re-designed for the natural frequency and damping
    ratio that ``params``'s (m_d, d_d, k_d) have."""
    wn = math.sqrt(params.k_d / params.virtual_mass)
    if wn <= 0.0:
        raise ParameterError("virtual_stiffness", "must be > 0 N/m for the stability map", 0.0)
    zeta = params.d_d / (2.0 * math.sqrt(params.k_d * params.virtual_mass))
    return dataclasses.replace(
        params,
        virtual_mass=virtual_mass,
        virtual_damping=None,
        virtual_stiffness=None,
        virtual_wn_hz=wn / (2.0 * math.pi),
        virtual_zeta=zeta,
    )
