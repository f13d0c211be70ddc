"""The DOB's filters: discretisation against the continuous response, and the biquad bank."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal as sig
from hypothesis import given, settings
from hypothesis import strategies as st

from odv.errors import ParameterError
from odv.estimation.filters import (
    BiquadBank,
    discretise,
    frequency_response_error,
    q_filter,
    sq_filter,
)

PAPER = (2 * np.pi * 10.0, 1.2, 0.002)  # Table III filters at the paper's 2 ms sampling


@pytest.mark.parametrize("wn, zeta, dt", [PAPER, (2 * np.pi * 5.0, 0.7, 0.001)])
@pytest.mark.parametrize("make", [q_filter, sq_filter])
def test_foh_phase_within_5_deg_up_to_quarter_sample_rate(make, wn, zeta, dt):
    f, dB, deg = frequency_response_error(make(wn, zeta), dt, "foh")
    assert f[-1] == pytest.approx(0.25 / dt)
    assert np.abs(deg).max() < 5.0


@pytest.mark.parametrize("wn, zeta, dt", [PAPER, (2 * np.pi * 5.0, 0.7, 0.001)])
@pytest.mark.parametrize("make", [q_filter, sq_filter])
def test_foh_magnitude_within_1_dB_up_to_0p17_fs_and_2p5_dB_to_fs_over_4(make, wn, zeta, dt):
    # The 1 dB criterion holds to ~0.18 f_s (90 Hz at 2 ms); at f_s/4 the FOH loses 1.7 dB (Q)
    # and 2.1 dB (sQ). No method with Q's exactly mapped poles can do better for sQ; "fit"
    # (moved poles) meets 1 dB / 5 deg at the paper numbers but is not the default
    # (docs/observer.md; tests/test_estimation_filters_fit.py).
    f, dB, _ = frequency_response_error(make(wn, zeta), dt, "foh", f_max=0.17 / dt)
    assert np.abs(dB).max() < 1.0
    _, dB, _ = frequency_response_error(make(wn, zeta), dt, "foh")
    assert np.abs(dB).max() < 2.5


def test_tustin_and_zoh_fail_where_documented():
    """The comparison in docs/observer.md: Tustin loses magnitude, ZOH a half sample of phase."""
    wn, zeta, dt = PAPER
    _, dB, deg = frequency_response_error(q_filter(wn, zeta), dt, "tustin")
    assert np.abs(deg).max() < 5.0 and np.abs(dB).max() > 3.0
    f, dB, deg = frequency_response_error(q_filter(wn, zeta), dt, "zoh")
    assert np.abs(deg).max() > 40.0
    # ZOH's phase error is a half-sample delay: removing -w dt/2 leaves < 1 deg.
    assert np.abs(deg + np.degrees(np.pi * f * dt)).max() < 1.0


def test_dc_gains_are_exact():
    wn, zeta, dt = PAPER
    for method in ("foh", "tustin", "zoh"):
        num, den = discretise(q_filter(wn, zeta), dt, method)
        assert num.sum() / den.sum() == pytest.approx(1.0, abs=1e-12)
        num, den = discretise(sq_filter(wn, zeta), dt, method)
        assert abs(num.sum()) < 1e-9 * np.abs(num).max()


def test_sq_of_a_ramp_is_its_slope():
    """s Q differentiates: a ramp of slope 3 gives 3 once the transient has died."""
    wn, zeta, dt = PAPER
    bank = BiquadBank(*[np.array([c]) for c in discretise(sq_filter(wn, zeta), dt)])
    y = [bank.step(np.array([3.0 * k * dt])).copy() for k in range(1000)]
    assert y[-1][0] == pytest.approx(3.0, rel=1e-9)


def test_unknown_method_rejected():
    with pytest.raises(ParameterError, match="discretisation"):
        discretise(q_filter(1.0, 1.0), 0.01, "bilinear")


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_bank_equals_scipy_lfilter(seed):
    rng = np.random.default_rng(seed)
    wn, zeta, dt = PAPER
    coeffs = [discretise(q_filter(wn * s, zeta), dt) for s in (0.5, 1.0)]
    coeffs += [discretise(sq_filter(wn, zeta * s), dt) for s in (0.8, 1.5)]
    num = np.array([c[0] for c in coeffs])
    den = np.array([c[1] for c in coeffs])
    bank = BiquadBank(num, den)
    u = rng.normal(size=(200, 4))
    out = np.array([bank.step(u[k]).copy() for k in range(200)])
    for i in range(4):
        np.testing.assert_allclose(out[:, i], sig.lfilter(num[i], den[i], u[:, i]),
                                   rtol=1e-10, atol=1e-10)


def test_bank_run_equals_scipy_lfilter_from_the_steady_state():
    """A series through the bank from the steady state of its first sample: scipy's lfilter
    with lfilter_zi scaled by that sample (the same filter, an independent implementation)."""
    wn, zeta, dt = PAPER
    cq, cs = discretise(q_filter(wn, zeta), dt), discretise(sq_filter(wn, zeta), dt)
    t = np.arange(3000) * dt
    u = np.column_stack([3.0 + np.sin(2 * np.pi * 2.0 * t) + np.random.default_rng(1).normal(
        scale=0.3, size=t.size), -1.5 + 0.2 * t])
    y = BiquadBank([cq[0], cs[0]], [cq[1], cs[1]]).run(u)
    for i, (num, den) in enumerate((cq, cs)):
        ref = sig.lfilter(num, den, u[:, i], zi=sig.lfilter_zi(num, den) * u[0, i])[0]
        np.testing.assert_allclose(y[:, i], ref, rtol=0, atol=1e-12 * np.abs(ref).max())
    assert BiquadBank([cq[0]], [cq[1]]).run(np.zeros((0, 1))).shape == (0, 1)


def test_bank_run_is_its_steps_bit_for_bit():
    """run() (compiled) gives exactly what reset() and step() on each row give, and leaves
    the bank in the same state; a series of one column per sample drives every section."""
    wn, zeta, dt = PAPER
    cq, cs = discretise(q_filter(wn, zeta), dt), discretise(sq_filter(wn, zeta), dt)
    u = np.random.default_rng(3).normal(size=(500, 2)) * [10.0, 1e-3]
    a, b = (BiquadBank([cq[0], cs[0]], [cq[1], cs[1]]) for _ in range(2))
    y = a.run(u)
    b.reset(u[0])
    ref = np.array([b.step(row).copy() for row in u])
    assert np.array_equal(y, ref)
    assert np.array_equal(a.state(), b.state())
    assert np.array_equal(a.step(u[0]), b.step(u[0]))
    one = BiquadBank([cq[0], cs[0]], [cq[1], cs[1]])
    assert np.array_equal(one.run(u[:, 0]), a.run(np.column_stack([u[:, 0], u[:, 0]])))


def test_bank_reset_to_steady_state_stays_put():
    wn, zeta, dt = PAPER
    cq, cs = discretise(q_filter(wn, zeta), dt), discretise(sq_filter(wn, zeta), dt)
    bank = BiquadBank([cq[0], cs[0]], [cq[1], cs[1]])
    u = np.array([2.5, -4.0])
    y0 = bank.reset(u)
    np.testing.assert_allclose(y0, [2.5, 0.0], atol=1e-12)
    for _ in range(100):
        y = bank.step(u)
    np.testing.assert_allclose(y, [2.5, 0.0], atol=1e-10)
