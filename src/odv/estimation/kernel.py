"""numba kernels of the handling-wrench observer, eqs. (13)-(23): the code that runs.

:class:`odv.estimation.observer.HandlingWrenchObserver` is a thin wrapper over these
functions: it discretises the filters, validates and converts its inputs, and every number it
reports was computed here.

* ``P`` (:data:`P_SIZE` floats): the real object (m, ^B I_B row-major, R_EB, R_BE, p_EB_E,
  ^B p_EB = p_BE_B, m ^O g), the 18 second-order sections (b0, b1, b2, a1, a2 and the DC gain,
  18 each) and the method flag (1.0: the easy estimate).
* ``S`` (:data:`S_SIZE` floats): the sections' states s1, s2, their outputs :data:`S_Y` and
  inputs :data:`S_U`, the estimate :data:`S_FHAT` (eq. 19), ^B F_Bm (:data:`S_FBM`, eq. 14)
  and R_OB (:data:`S_R_OB`, row-major).

Filter channels (inputs S_U, outputs S_Y): 0-2 sQ_1..3 on v_OB_B (eq. 20); 3-5 sQ_4..6 on
w_OB_B (eq. 22); 6-8 Q_1..3 on m w x v - m ^B g; 9-11 Q_4..6 on w x (I w) (identity sections
when the nonlinear terms are not filtered); 12-17 Q_7..12 on ^B F_Bm (eq. 23). The easy
estimate uses channels 12-17 only, on ^B F_Bm + [m ^B g; 0].

Entry points: :func:`observer_step` (one sample), :func:`observer_reset` (the steady state of
constant inputs), :func:`observer_cold_reset` (zero state). Compiled with ``cache=True``, no
``fastmath``, ``error_model="numpy"`` (no division-by-zero checks); the layout constants live
here because numba freezes them into the cached code.
"""

from __future__ import annotations

from numba import njit

from odv.arrays import Layout
from odv.spatial.kernel import cross as _cross
from odv.spatial.kernel import mm as _mm
from odv.spatial.kernel import mtv as _mtv
from odv.spatial.kernel import mv as _mv

__all__ = [
    "P_SIZE",
    "S_FBM",
    "S_FHAT",
    "S_R_OB",
    "S_SIZE",
    "S_U",
    "S_Y",
    "observer_cold_reset",
    "observer_reset",
    "observer_step",
]

N_CH = 18  #: second-order sections


# ---------------------------------------------------------------- layout of P and S
_p = Layout()
P_M = _p.add(1)  #: m [kg]
P_I = _p.add(9)  #: ^B I_B
P_R_EB = _p.add(9)
P_R_BE = _p.add(9)
P_P_EB_E = _p.add(3)  #: B from E, in E [m]
P_P_BE_B = _p.add(3)  #: the paper's ^B p_EB: E from B, in B [m]
P_MG_O = _p.add(3)  #: m ^O g [N]
P_B0 = _p.add(N_CH)
P_B1 = _p.add(N_CH)
P_B2 = _p.add(N_CH)
P_A1 = _p.add(N_CH)
P_A2 = _p.add(N_CH)
P_DC = _p.add(N_CH)  #: DC gain of each section, (b0 + b1 + b2) / (1 + a1 + a2)
P_EASY = _p.add(1)  #: 1.0: method "easy"
P_SIZE = _p.size

_s = Layout()
S_S1 = _s.add(N_CH)  #: section states (transposed direct form II)
S_S2 = _s.add(N_CH)
S_Y = _s.add(N_CH)  #: section outputs
S_U = _s.add(N_CH)  #: section inputs (S_U + 0..5: v_OB_B, w_OB_B)
S_FHAT = _s.add(6)  #: ^B F_hat_Ba (eq. 19) or the easy estimate
S_FBM = _s.add(6)  #: ^B F_Bm (eq. 14)
S_R_OB = _s.add(9)  #: R_OB = R_OE R_EB, row-major
S_SIZE = _s.size


# ---------------------------------------------------------------- eqs. (14)-(23)
@njit(cache=True, error_model="numpy", inline="always")
def _inputs(P, S, F_m_E, fo, A, ao, vE0, vE1, vE2, wE0, wE1, wE2):
    """The 18 filter inputs S_U, ^B F_Bm and R_OB for one sample."""
    u = S_U
    _mm(A, ao, P, P_R_EB, S, S_R_OB)  # R_OB = R_OE R_EB
    o = S_R_OB
    wB0, wB1, wB2 = _mtv(S, o, wE0, wE1, wE2)  # w_OB_B = R_BO w_OE_O (rigid attachment)
    # B's velocity from E's: v_OB_O = v_OE_O + w x p_EB_O; then ^B R_O ^O p_dot_B (eq. 20)
    p0, p1, p2 = _mv(A, ao, P[P_P_EB_E], P[P_P_EB_E + 1], P[P_P_EB_E + 2])
    c0, c1, c2 = _cross(wE0, wE1, wE2, p0, p1, p2)
    vB0, vB1, vB2 = _mtv(S, o, c0 + vE0, c1 + vE1, c2 + vE2)
    S[u], S[u + 1], S[u + 2] = vB0, vB1, vB2
    S[u + 3], S[u + 4], S[u + 5] = wB0, wB1, wB2
    # eq. (14): ^B F_Bm = [R_BE f; [^B p_EB x] R_BE f + R_BE n]
    f0, f1, f2 = _mv(P, P_R_BE, F_m_E[fo], F_m_E[fo + 1], F_m_E[fo + 2])
    n0, n1, n2 = _mv(P, P_R_BE, F_m_E[fo + 3], F_m_E[fo + 4], F_m_E[fo + 5])
    pb = P_P_BE_B
    x0, x1, x2 = _cross(P[pb], P[pb + 1], P[pb + 2], f0, f1, f2)
    n0 += x0
    n1 += x1
    n2 += x2
    fb = S_FBM
    S[fb], S[fb + 1], S[fb + 2], S[fb + 3], S[fb + 4], S[fb + 5] = f0, f1, f2, n0, n1, n2
    g = P_MG_O
    t0, t1, t2 = _mtv(S, o, P[g], P[g + 1], P[g + 2])  # m ^B R_O ^O g
    if P[P_EASY] != 0.0:  # the sensor wrench with the static weight removed
        S[u + 12], S[u + 13], S[u + 14] = f0 + t0, f1 + t1, f2 + t2
        S[u + 15], S[u + 16], S[u + 17] = n0, n1, n2
        return
    m = P[P_M]
    a0, a1, a2 = _cross(wB0, wB1, wB2, vB0, vB1, vB2)
    S[u + 6] = a0 * m - t0  # m w x v - m ^B g (eq. 19, first row)
    S[u + 7] = a1 * m - t1
    S[u + 8] = a2 * m - t2
    i0, i1, i2 = _mv(P, P_I, wB0, wB1, wB2)
    S[u + 9], S[u + 10], S[u + 11] = _cross(wB0, wB1, wB2, i0, i1, i2)  # w x (I w)
    S[u + 12], S[u + 13], S[u + 14] = f0, f1, f2
    S[u + 15], S[u + 16], S[u + 17] = n0, n1, n2


@njit(cache=True, error_model="numpy", inline="always")
def _output(P, S):
    """Eq. (19) from the filter outputs (or the easy estimate) into S_FHAT."""
    y, F = S_Y, S_FHAT
    if P[P_EASY] != 0.0:
        for i in range(6):
            S[F + i] = -S[y + 12 + i]
        return
    # m a_bar + [m w x v - m g] - f_bar_m;  I dw_bar + w x I w - n_bar_m
    m = P[P_M]
    for i in range(3):
        S[F + i] = (m * S[y + i] + S[y + 6 + i]) - S[y + 12 + i]
    d0, d1, d2 = _mv(P, P_I, S[y + 3], S[y + 4], S[y + 5])
    S[F + 3] = (d0 + S[y + 9]) - S[y + 15]
    S[F + 4] = (d1 + S[y + 10]) - S[y + 16]
    S[F + 5] = (d2 + S[y + 11]) - S[y + 17]


@njit(cache=True, error_model="numpy")
def observer_step(P, S, F_m_E, fo, A, ao, v0, v1, v2, w0, w1, w2):
    """One sample: ^E F_m at F_m_E[fo:fo+6] (N, N m, in E), R_OE row-major at A[ao:ao+9],
    the twist of E in O (v_OE_O, w_OE_O) as six scalars; ^B F_hat_Ba to S[S_FHAT:+6].

    The 18 sections run in transposed direct form II (eqs. 18, 20, 22, 23):
    y = b0 u + s1; s1 <- b1 u - a1 y + s2; s2 <- b2 u - a2 y.
    """
    _inputs(P, S, F_m_E, fo, A, ao, v0, v1, v2, w0, w1, w2)
    for i in range(N_CH):
        ui = S[S_U + i]
        y = P[P_B0 + i] * ui + S[S_S1 + i]
        S[S_S1 + i] = (P[P_B1 + i] * ui - P[P_A1 + i] * y) + S[S_S2 + i]
        S[S_S2 + i] = P[P_B2 + i] * ui - P[P_A2 + i] * y
        S[S_Y + i] = y
    _output(P, S)


@njit(cache=True, error_model="numpy")
def observer_reset(P, S, F_m_E, fo, A, ao, v0, v1, v2, w0, w1, w2):
    """The sections at the steady state of these inputs held constant (arguments as in
    :func:`observer_step`): y = G(1) u, s1 = y - b0 u, s2 = b2 u - a2 y; then eq. (19)."""
    for i in range(N_CH):
        S[S_U + i] = 0.0
    _inputs(P, S, F_m_E, fo, A, ao, v0, v1, v2, w0, w1, w2)
    for i in range(N_CH):
        ui = S[S_U + i]
        y = P[P_DC + i] * ui
        S[S_S1 + i] = y - P[P_B0 + i] * ui
        S[S_S2 + i] = P[P_B2 + i] * ui - P[P_A2 + i] * y
        S[S_Y + i] = y
    _output(P, S)


@njit(cache=True, error_model="numpy")
def observer_cold_reset(P, S, A, ao):
    """Every section state, input and output zero; R_OB from R_OE at A[ao:ao+9]."""
    for i in range(S_R_OB):
        S[i] = 0.0
    _mm(A, ao, P, P_R_EB, S, S_R_OB)


@njit(cache=True)
def biquad_run(b0, b1, b2, a1, a2, s1, s2, u, y):
    """odv.estimation.filters.BiquadBank.run's steps compiled: the sections (b0 .. a2: (N,))
    from the states s1, s2 (N,: updated), one transposed direct form II step per row of u
    (T, N) into y (T, N), with the operations of BiquadBank.step in the same order."""
    n = b0.shape[0]
    for k in range(u.shape[0]):
        for i in range(n):
            yi = b0[i] * u[k, i] + s1[i]
            s1[i] = b1[i] * u[k, i] - a1[i] * yi + s2[i]
            s2[i] = b2[i] * u[k, i] - a2[i] * yi
            y[k, i] = yi
