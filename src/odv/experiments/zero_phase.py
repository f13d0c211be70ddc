"""A zero-phase Butterworth high-pass (the stability verdict's band filter) without importing
``scipy.signal`` at every start.

:func:`highpass` returns what ``scipy.signal.sosfiltfilt(butter(order, band_hz, "highpass",
fs=fs, output="sos"), x, axis=0, padlen=padlen)`` returns, bit for bit: the design (the
second-order sections and their steady-state initial conditions, ``sosfilt_zi``) is scipy's,
computed once on a machine and kept on disk (odv.estimation.designs); the filtering is scipy's
recursion (its ``_sosfilt``: the transposed direct form II of each section, in the same order
of operations) compiled here, on the same odd extension of the signal at both ends. Importing
``scipy.signal`` costs 0.6-0.9 s of CPU (it imports ``scipy.stats`` and rewrites its
functions' docstrings): a third of an ``odv simulate``, for a filter of a few sections.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from odv.estimation import designs


def butter_highpass(order: int, band_hz: float, fs: float) -> tuple[np.ndarray, np.ndarray]:
    """scipy's Butterworth high-pass as second-order sections (n x 6) and ``sosfilt_zi`` of
    them (n x 2), from the stored designs (computed with scipy on a miss)."""

    def design() -> tuple[np.ndarray, np.ndarray]:
        from scipy.signal import butter, sosfilt_zi  # 0.6-0.9 s to import: once a machine

        sos = butter(order, band_hz, btype="highpass", fs=fs, output="sos")
        return sos, sosfilt_zi(sos)

    sos, zi = designs.cached("butter_highpass_sos", (int(order), float(band_hz), float(fs)),
                             design)
    return sos.reshape(-1, 6), zi.reshape(-1, 2)


def highpass(x: np.ndarray, order: int, band_hz: float, fs: float, padlen: int) -> np.ndarray:
    """``x`` (samples along axis 0, one signal per column: n or n x k) through the
    zero-phase high-pass, ``sosfiltfilt``'s odd extension of ``padlen`` samples at each end
    (0 <= padlen < n)."""
    sos, zi = butter_highpass(order, band_hz, fs)
    x = np.asarray(x, dtype=float)
    n = x.shape[0]
    if not 0 <= padlen < n:
        raise ValueError(f"padlen must be in [0, {n - 1}] (got {padlen})")
    X = x.reshape(n, -1).T  # one row per signal
    y = np.empty((X.shape[0], n))
    for i in range(X.shape[0]):
        y[i] = _filtfilt(sos, zi, np.ascontiguousarray(X[i]), padlen)
    return y.T.reshape(x.shape)


@njit(cache=True)
def _filtfilt(sos, zi, x, edge):
    """scipy.signal.sosfiltfilt of one signal, padtype "odd", padlen ``edge``."""
    n = x.shape[0]
    m = n + 2 * edge
    ext = np.empty(m)
    for i in range(edge):  # odd_ext: 2 x[0] - x[edge - i] on the left, mirrored on the right
        ext[i] = 2.0 * x[0] - x[edge - i]
        ext[n + edge + i] = 2.0 * x[n - 1] - x[n - 2 - i]
    ext[edge:edge + n] = x
    _sosfilt(sos, zi, ext, ext[0])
    rev = ext[::-1].copy()
    _sosfilt(sos, zi, rev, rev[0])
    return rev[::-1][edge:edge + n].copy()


@njit(cache=True)
def _sosfilt(sos, zi0, x, x0):
    """scipy's _sosfilt on one signal in place, from the initial conditions zi0 * x0."""
    ns = sos.shape[0]
    z = np.empty((ns, 2))
    for s in range(ns):
        z[s, 0] = zi0[s, 0] * x0
        z[s, 1] = zi0[s, 1] * x0
    for k in range(x.shape[0]):
        x_cur = x[k]
        for s in range(ns):
            x_new = sos[s, 0] * x_cur + z[s, 0]
            z[s, 0] = sos[s, 1] * x_cur - sos[s, 4] * x_new + z[s, 1]
            z[s, 1] = sos[s, 2] * x_cur - sos[s, 5] * x_new
            x_cur = x_new
        x[k] = x_cur
