"""The "fit" discretisation against the spec, and what any second-order discretisation can do.

Expected values come from linear-systems facts, not from the code: the steady-state response of
a discrete LTI filter H to samples of a polynomial p(t) is sum_m p^(m)(t) [s^m] H(e^{s dt}), so
exact Taylor terms of H(e^{s dt}) are exact polynomial tracking; a sinusoid through H comes out
scaled by H(e^{j w dt}).
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal as sig

from odv.estimation import rigid_body as rb
from odv.estimation.filters import (
    discretise,
    fit_pair,
    frequency_response_error,
    q_filter,
    sq_filter,
)
from odv.estimation.observer import HandlingWrenchObserver, ObserverParams

PAPER = (2 * np.pi * 10.0, 1.2, 0.002)  # Table III filters, 2 ms sampling
WN, ZETA, DT = PAPER


def _h(num, den, f, dt=DT):
    zi = np.exp(-2j * np.pi * np.asarray(f) * dt)
    return np.polyval(num[::-1], zi) / np.polyval(den[::-1], zi)


@pytest.mark.parametrize("make", [q_filter, sq_filter])
def test_fit_meets_1_dB_and_5_deg_up_to_a_quarter_of_the_sample_rate(make):
    f, dB, deg = frequency_response_error(make(WN, ZETA), DT, "fit", n=2000)
    assert f[-1] == pytest.approx(125.0)
    assert np.abs(dB).max() < 1.0
    assert np.abs(deg).max() < 5.0


@pytest.mark.parametrize("make", [q_filter, sq_filter])
def test_foh_misses_the_magnitude_spec_at_a_quarter_of_the_sample_rate(make):
    """The shortfall the fit exists for: FOH is > 1.5 dB low at 125 Hz (the hold's droop)."""
    _, dB, deg = frequency_response_error(make(WN, ZETA), DT, "foh")
    assert dB[-1] < -1.5 and np.abs(deg).max() < 1.0


def _steady(num, den, u):
    return sig.lfilter(num, den, u)[-1]


@pytest.mark.parametrize("method", ["fit", "foh"])
def test_exact_dc_gain_ramp_lag_and_differentiation(method):
    """Q: a constant passes, a ramp t lags by 2 zeta/wn (continuous Q's steady state).
    sQ: a constant gives 0, a ramp gives its slope."""
    nq, dq = discretise(q_filter(WN, ZETA), DT, method)
    ns, ds = discretise(sq_filter(WN, ZETA), DT, method)
    t = np.arange(3000) * DT
    lag = 2 * ZETA / WN
    assert nq.sum() / dq.sum() == pytest.approx(1.0, abs=1e-12)
    assert _steady(nq, dq, t) == pytest.approx(t[-1] - lag, abs=1e-9)
    assert abs(_steady(ns, ds, np.full_like(t, 3.0))) < 1e-9
    assert _steady(ns, ds, 3.0 * t) == pytest.approx(3.0, abs=1e-9)


def test_fit_cancels_a_constant_jerk_motion_exactly():
    """v = c t^2: sQ_d[v] must equal Q_d[dv/dt] = Q_d[2 c t] in steady state (the fit's
    s^2 constraint). Continuous: both are 2 c (t - 2 zeta/wn)."""
    nq, dq = discretise(q_filter(WN, ZETA), DT, "fit")
    ns, ds = discretise(sq_filter(WN, ZETA), DT, "fit")
    t = np.arange(3000) * DT
    c = 0.7
    want = 2 * c * (t[-1] - 2 * ZETA / WN)
    assert _steady(ns, ds, c * t**2) == pytest.approx(want, rel=1e-9)
    assert _steady(nq, dq, 2 * c * t) == pytest.approx(want, rel=1e-9)


def _consistency_residual(method, freqs, amps, phases, T=4.0):
    """max |sQ_d[v] - Q_d[dv/dt]| after 1 s for v = sum a sin(2 pi f t + phi), and its bound
    sum a |sQ_d(e^{jwdt}) - j w Q_d(e^{jwdt})| from the frequency responses."""
    nq, dq = discretise(q_filter(WN, ZETA), DT, method)
    ns, ds = discretise(sq_filter(WN, ZETA), DT, method)
    t = np.arange(int(T / DT)) * DT
    w = 2 * np.pi * np.asarray(freqs)
    v = sum(a * np.sin(wi * t + p) for a, wi, p in zip(amps, w, phases, strict=True))
    a_ = sum(a * wi * np.cos(wi * t + p) for a, wi, p in zip(amps, w, phases, strict=True))
    r = sig.lfilter(ns, ds, v) - sig.lfilter(nq, dq, a_)
    keep = t > 1.0  # slow pole 33.7 rad/s: the start-up transient is e^-34 by then
    bound = sum(a * abs(_h(ns, ds, fi) - 1j * wi * _h(nq, dq, fi))
                for a, fi, wi in zip(amps, freqs, w, strict=True))
    return np.abs(r[keep]).max() / np.abs(a_[keep]).max(), bound / np.abs(a_[keep]).max()


def test_consistency_of_sq_and_q_on_a_sampled_smooth_motion():
    """What the observer's cancellation needs: sQ_d on samples of v equals Q_d on samples of
    dv/dt. 0.5-5 Hz multi-sine; the time-domain residual agrees with the frequency-response
    bound; FOH (one hold for both filters, errors that track) is ~50x tighter than the fit."""
    freqs, amps, phases = (0.5, 1.3, 2.7, 5.0), (0.2, 0.1, 0.05, 0.02), (0.0, 1.0, 2.0, 0.5)
    res = {}
    for method in ("foh", "fit"):
        got, bound = _consistency_residual(method, freqs, amps, phases)
        assert got <= bound * (1 + 1e-6) + 1e-12
        assert got > 0.2 * bound  # the bound is attained, not a loose over-estimate
        res[method] = got
    assert res["foh"] < 1e-6
    assert res["fit"] < 1e-4
    assert res["foh"] < res["fit"] / 10


@pytest.mark.parametrize("method, tol", [("foh", 1e-6), ("fit", 1e-4)])
def test_observer_rigid_motion_without_operator_gives_near_zero(method, tol):
    """1-2 Hz 3-D translation and rotation, no operator, all terms through Q (Newton-Euler
    sensor wrench): the estimate relative to the inertial force, for each discretisation."""
    motion = rb.SinusoidalMotion(
        p0=(0.5, 0.2, 0.0), amp=(0.05, 0.04, 0.03), freq=(2.0, 1.5, 1.0), phase=(0.0, 1.0, 2.0),
        axis_a=(0.0, 0.3, 1.0), alpha=(0.3, 0.8, 1.5, 0.0),
        axis_b=(1.0, 0.3, 0.0), beta=(0.1, 0.6, 2.0, 1.0))
    P = ObserverParams(discretisation=method)
    obs = HandlingWrenchObserver(P, DT)
    n = int(2.0 / DT)
    est, inertial = np.zeros((n, 6)), np.zeros((n, 6))
    for k in range(n):
        s = motion.state(k * DT)
        F_m_E = rb.sensor_wrench_E(s, P.mass, P.inertia_B, P.gravity_O, np.zeros(6),
                                   P.R_EB, P.p_EB_E)
        R_OE, _, v, w = rb.pose_twist_E(s, P.R_EB, P.p_EB_E)
        est[k] = obs.reset(R_OE, v, w, F_m_E) if k == 0 else obs.step(F_m_E, R_OE, v, w)
        inertial[k] = rb.inertial_wrench_B(s, P.mass, P.inertia_B)
    keep = np.arange(n) * DT > 0.5
    assert np.abs(inertial[keep, :3]).max() > 1.0
    assert np.abs(est[keep, :3]).max() < tol * np.abs(inertial[keep, :3]).max()


def test_fit_structure_poles_shared_and_stable():
    r = fit_pair(WN, ZETA, DT)
    assert r.den[0] == 1.0 and np.all(np.abs(np.roots(r.den)) < 1.0)
    nq, dq = discretise(q_filter(WN, ZETA), DT, "fit")
    ns, ds = discretise(3.0 * sq_filter(WN, ZETA), DT, "fit")  # gains scale the numerator
    np.testing.assert_array_equal(dq, ds)
    np.testing.assert_allclose(ns, 3.0 * r.num_sq, rtol=1e-12)
    # the poles are those of a continuous (wn_d, zeta_d), mapped exactly: z = exp(p dt)
    p = np.roots([1.0, 2 * r.zeta_d * r.omega_n_d, r.omega_n_d**2])
    np.testing.assert_allclose(np.sort(np.roots(dq)), np.sort(np.exp(p * DT)), rtol=1e-10)


def test_fit_rejects_other_filters():
    import control as ct

    for G in (ct.tf([1.0, 0.0], [1.0, 1.0]), ct.tf([1.0, 2.0], [1.0, 3.0, 4.0])):
        with pytest.raises(ValueError, match="fit"):
            discretise(G, DT, "fit")


def test_no_mapped_pole_sq_numerator_meets_the_spec():
    """With Q's exactly mapped poles (ZOH/FOH/impulse invariance), a 3-tap numerator with a zero
    at z = 1 and unit slope is (1 - z^-1)(c0 + c1 z^-1), c0 + c1 = A(1)/dt: one free number.
    Across that whole family, where the phase stays within 5 deg the magnitude misses 1 dB."""
    _, den = discretise(q_filter(WN, ZETA), DT, "zoh")
    f = np.linspace(125.0 / 400, 125.0, 400)
    G = sq_filter(WN, ZETA)(2j * np.pi * f)
    S = den.sum() / DT
    best_dB = np.inf
    for c1 in np.linspace(-20 * S, 20 * S, 8001):
        num = np.array([S - c1, 2 * c1 - S, -c1])
        r = _h(num, den, f) / G
        if np.abs(np.degrees(np.angle(r))).max() <= 5.0:
            best_dB = min(best_dB, np.abs(20 * np.log10(np.abs(r))).max())
    assert 1.9 < best_dB < 2.2  # FOH (2.09 dB) is a member; nothing in the family gets to 1 dB


def test_integrator_limit_of_the_bound():
    """Far above wn, sQ ~ wn^2/s and (c0 + c1 z^-1)/(1 - z^-1) is the discrete integrator: at
    w dt = pi/2 a phase error <= 5 deg forces |c0 - c1| <= tan 5 deg (c0 + c1), and the magnitude
    is then (pi/4) sqrt(1 + d^2) of the true one: -2.07 dB at best. Checked numerically."""
    theta = np.pi / 2
    d = np.linspace(-np.tan(np.radians(5)), np.tan(np.radians(5)), 201)  # (c0 - c1)/(c0 + c1)
    c0, c1 = (1 + d) / 2, (1 - d) / 2
    zi = np.exp(-1j * theta)
    H = (c0 + c1 * zi) / (1 - zi)  # per unit dt
    ratio = H / (1 / (1j * theta))
    assert np.abs(np.degrees(np.angle(ratio))).max() == pytest.approx(5.0, abs=1e-9)
    assert 20 * np.log10(np.abs(ratio)).max() == pytest.approx(
        20 * np.log10(np.pi / 4 * np.sqrt(1 + np.tan(np.radians(5)) ** 2)), abs=1e-9)
    assert 20 * np.log10(np.abs(ratio)).max() < -2.0
