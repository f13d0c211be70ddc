"""Sensor models: delay, sampling, noise statistics, quantisation, saturation, encoders."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from odv.errors import ParameterError
from odv.sim.sensors import (
    EncoderParams,
    Encoders,
    ForceTorqueSensor,
    ForceTorqueSensorParams,
)

DT = 0.002


def ideal(**kw) -> ForceTorqueSensorParams:
    base: dict[str, Any] = dict(
        period_steps=1,
        delay_samples=0,
        noise_std=(0.0,) * 6,
        bias=(0.0,) * 6,
        resolution=(0.0,) * 6,
        range=(math.inf,) * 6,
    )
    base.update(kw)
    return ForceTorqueSensorParams(**base)


def test_ideal_sensor_is_the_identity():
    s = ForceTorqueSensor(ForceTorqueSensorParams.ideal(), DT)
    rng = np.random.default_rng(1)
    for _ in range(20):
        F = rng.normal(size=6) * 10
        np.testing.assert_array_equal(s.step(F), F)


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 12))
def test_delay_of_n_samples_is_exactly_n(n):
    s = ForceTorqueSensor(ideal(delay_samples=n), DT)
    assert s.delay == pytest.approx(n * DT)
    ks = np.arange(60, dtype=float)
    out = np.array([s.step(np.full(6, k + 1.0))[0] for k in ks])
    # before the line is full it repeats the first sample; then y_k = u_{k-n}
    expect = np.where(ks >= n, ks - n + 1.0, 1.0)
    np.testing.assert_array_equal(out, expect)


@settings(max_examples=20, deadline=None)
@given(st.integers(1, 6), st.integers(0, 4))
def test_sampling_period_holds_and_delays_in_sensor_samples(period, n):
    s = ForceTorqueSensor(ideal(period_steps=period, delay_samples=n), DT)
    assert s.delay == pytest.approx(n * period * DT)
    out = np.array([s.step(np.full(6, float(k)))[0] for k in range(80)])
    for k in range(80):
        j = k // period - n  # index of the sample shown, taken at control step j * period
        assert out[k] == (max(j, 0) * period)


def test_noise_and_bias_statistics_per_axis():
    std = np.array([0.5, 0.2, 1.0, 0.01, 0.02, 0.005])
    bias = np.array([1.0, -2.0, 0.5, 0.1, -0.05, 0.0])
    s = ForceTorqueSensor(ideal(noise_std=tuple(std), bias=tuple(bias), seed=7), DT)
    F = np.array([3.0, 4.0, -5.0, 0.2, 0.3, -0.1])
    N = 20000
    Y = np.array([s.step(F) for _ in range(N)])
    # mean within 5 standard errors, std within 5 % (chi-square: sd of s/sigma ~ 1/sqrt(2N))
    assert np.all(np.abs(Y.mean(axis=0) - (F + bias)) <= 5 * std / np.sqrt(N))
    np.testing.assert_allclose(Y.std(axis=0, ddof=1), std, rtol=0.05)
    # independent axes and samples
    C = np.corrcoef(Y.T)
    assert np.abs(C - np.eye(6)).max() < 5 / np.sqrt(N)
    lag1 = np.corrcoef(Y[:-1, 0], Y[1:, 0])[0, 1]
    assert abs(lag1) < 5 / np.sqrt(N)


def test_same_seed_same_noise_and_reset_restarts_it():
    p = ideal(noise_std=(1.0,) * 6, seed=3)
    a, b = ForceTorqueSensor(p, DT), ForceTorqueSensor(p, DT)
    ya = [a.step(np.zeros(6)) for _ in range(5)]
    yb = [b.step(np.zeros(6)) for _ in range(5)]
    np.testing.assert_array_equal(ya, yb)
    a.reset()
    np.testing.assert_array_equal([a.step(np.zeros(6)) for _ in range(5)], ya)


@pytest.mark.parametrize("period", [1, 3])
def test_noise_is_six_normals_of_the_seeded_generator_per_sample_whenever_drawn(period):
    """Sample j adds noise_std * row j of default_rng(seed).standard_normal((., 6)), whether
    the noise is drawn as the sensor goes (stepped from Python) or all beforehand (a run)."""
    std = np.array([0.5, 0.2, 1.0, 0.01, 0.02, 0.005])
    p = ideal(period_steps=period, noise_std=tuple(std), seed=11)
    F = np.random.default_rng(2).normal(size=(700, 6))
    a, b = ForceTorqueSensor(p, DT), ForceTorqueSensor(p, DT)
    b.draw_noise(700 // period + 1)
    ya = np.array([a.step(f) for f in F])
    yb = np.array([b.step(f) for f in F])
    np.testing.assert_array_equal(ya, yb)
    k = np.arange(700) // period * period  # the control step of the sample shown
    rows = np.random.default_rng(11).standard_normal((700 // period + 1, 6))
    np.testing.assert_array_equal(ya, F[k] + std * rows[np.arange(700) // period])


def test_a_noiseless_sensor_draws_no_noise():
    s = ForceTorqueSensor(ideal(), DT)
    s.draw_noise(100)
    s.step(np.ones(6))
    assert s.noise.shape == (0, 6)


@settings(max_examples=50, deadline=None)
@given(st.floats(-50, 50, allow_nan=False))
def test_quantisation_step_and_error(x):
    res = (0.125, 0.125, 0.125, 1 / 376, 1 / 376, 1 / 752)
    s = ForceTorqueSensor(ideal(resolution=res), DT)
    y = s.step(np.full(6, x))
    r = np.array(res)
    np.testing.assert_allclose(y / r, np.round(y / r), atol=1e-9)  # on the grid
    assert np.all(np.abs(y - x) <= r / 2 + 1e-12)  # nearest level


def test_quantisation_levels_of_a_slow_ramp_are_one_step_apart():
    s = ForceTorqueSensor(ideal(resolution=(0.125,) * 6), DT)
    y = np.array([s.step(np.full(6, v))[0] for v in np.linspace(0, 2, 1001)])
    steps = np.unique(np.round(np.diff(y), 12))
    np.testing.assert_allclose(steps, [0.0, 0.125])


def test_saturation_range_per_axis():
    rng = (290.0, 290.0, 580.0, 10.0, 10.0, 10.0)
    s = ForceTorqueSensor(ideal(range=rng), DT)
    np.testing.assert_array_equal(s.step(np.full(6, 1e4)), rng)
    np.testing.assert_array_equal(s.step(np.full(6, -1e4)), -np.array(rng))


def test_default_sensor_is_a_realistic_one():
    p = ForceTorqueSensorParams()
    assert p.delay_samples >= 1 and min(p.noise_std) > 0 and min(p.resolution) > 0
    # the object's weight (11 N) and its moment about E (3.76 N m) are within range
    assert p.range[2] > 1.12 * 9.81 and p.range[3] > 1.12 * 9.81 * 0.342


@pytest.mark.parametrize(
    "kw",
    [
        {"period_steps": 0},
        {"delay_samples": -1},
        {"noise_std": (1.0,) * 5},
        {"noise_std": (-1.0,) * 6},
        {"resolution": (0.1, 0.1, 0.1, 0.1, 0.1, -0.1)},
        {"range": (0.0,) * 6},
        {"period_steps": 1.5},
        {"noise_std": (1e308,) + (0.0,) * 5},
        {"bias": (0.0,) * 5 + (-1e7,)},
        {"resolution": (1e308,) * 6},
        {"period_steps": 10**9},
        {"resolution": (1e-320,) * 6},  # 1 N read 290 N: the range
        {"resolution": (0.0,) * 5 + (1e-12,)},
        {"lowpass_hz": 1e308},
        {"lowpass_hz": math.inf},
    ],
)
def test_bad_sensor_params_name_the_field(kw):
    with pytest.raises(ParameterError) as err:
        ForceTorqueSensorParams(**kw)
    assert err.value.key == next(iter(kw))


def test_a_low_pass_at_or_above_the_samples_nyquist_frequency_is_refused():
    """Sampled every 3 periods of 2 ms, the samples' Nyquist frequency is 83.3 Hz."""
    p = ForceTorqueSensorParams(period_steps=3, lowpass_hz=90.0)
    with pytest.raises(ParameterError, match="below 83.3333 Hz") as err:
        ForceTorqueSensor(p, DT)
    assert err.value.key == "lowpass_hz"
    ForceTorqueSensor(ForceTorqueSensorParams(period_steps=3, lowpass_hz=80.0), DT)
    ForceTorqueSensor(ForceTorqueSensorParams(period_steps=1000, lowpass_hz=0.0), DT)


# ---------------------------------------------------------------- encoders
def test_encoder_resolution_and_floor_quantisation():
    p = EncoderParams(counts_per_rev=4096)
    enc = Encoders(p, DT)
    res = 2 * math.pi / 4096
    assert p.resolution == pytest.approx(res)
    q = np.array([0.3 * res, 1.7 * res, -0.2 * res])
    np.testing.assert_allclose(enc.quantise(q), [0.0, res, -res])


def test_finite_difference_velocity_of_a_ramp():
    """q = q0 + w t: the backward difference of the quantised ramp averages to w exactly and
    each sample is within one count per period of it."""
    cpr = 100_000
    res = 2 * math.pi / cpr
    w = np.array([0.5, -1.3, 2.0])
    enc = Encoders(EncoderParams(counts_per_rev=cpr), DT)
    q0 = np.array([0.1, 0.2, -0.3])
    enc.reset(q0)
    K = 500
    V = np.array([enc.step(q0 + w * DT * (k + 1))[1] for k in range(K)])
    assert np.all(np.abs(V - w) <= res / DT + 1e-9)
    # telescoping sum: mean = (Q_K - Q_0) / (K dt), within one count of w
    assert np.all(np.abs(V.mean(axis=0) - w) <= res / (K * DT) + 1e-12)


def test_ideal_encoder_difference_is_exact_for_a_ramp():
    enc = Encoders(EncoderParams.ideal(), DT)
    w = np.array([0.5, -1.3, 2.0])
    enc.reset(np.zeros(3))
    for k in range(10):
        q, v = enc.step(w * DT * (k + 1))
        np.testing.assert_allclose(v, w, rtol=1e-9)
        np.testing.assert_allclose(q, w * DT * (k + 1))


def test_low_pass_filtered_velocity_is_a_first_order_lag():
    """Ramp from rest: the first-order (Tustin) filtered difference approaches w with time
    constant 1/wc; after 5 time constants it is within 1 %."""
    fc = 20.0
    enc = Encoders(EncoderParams(counts_per_rev=0, filter_cutoff_hz=fc), DT)
    w = np.array([1.0, 1.0, 1.0])
    enc.reset(np.zeros(3))
    V = np.array([enc.step(w * DT * (k + 1))[1][0] for k in range(200)])
    tau = 1 / (2 * math.pi * fc)
    k63 = int(np.argmax(V >= 1 - math.exp(-1)))
    assert abs(k63 * DT - tau) <= 1.5 * DT
    assert abs(V[int(5 * tau / DT) + 2] - 1.0) < 0.01


@pytest.mark.parametrize("velocity", ["difference", "alpha_beta"])
def test_reset_without_a_position_starts_at_rest_at_the_first_reading(velocity):
    p = EncoderParams(counts_per_rev=4096, velocity=velocity, filter_cutoff_hz=0.0)
    a, b = Encoders(p, DT), Encoders(p, DT)
    q0 = np.array([0.3, -1.2, 2.0])
    a.reset()
    b.reset(q0)
    qa, va = a.step(q0)
    np.testing.assert_array_equal(qa, b.quantise(q0))
    np.testing.assert_array_equal(va, 0.0)
    q1 = q0 + 0.01
    np.testing.assert_array_equal(a.step(q1)[1], b.step(q1)[1])


def test_alpha_beta_observer_tracks_a_ramp_without_steady_error():
    enc = Encoders(EncoderParams(counts_per_rev=0, velocity="alpha_beta"), DT)
    w = np.array([0.5, -1.0, 2.0])
    enc.reset(np.zeros(3))
    for k in range(400):
        _, v = enc.step(w * DT * (k + 1))
    np.testing.assert_allclose(v, w, rtol=1e-6)


@pytest.mark.parametrize(
    "kw,key",
    [
        ({"counts_per_rev": -1}, "counts_per_rev"),
        ({"velocity": "kalman"}, "velocity"),
        ({"alpha": 2.5}, "alpha"),
        ({"alpha": 1.5, "beta": 1.5}, "beta"),
        ({"filter_cutoff_hz": -1.0}, "filter_cutoff_hz"),
        ({"filter_cutoff_hz": 1e308}, "filter_cutoff_hz"),
        ({"counts_per_rev": 2**32 + 1}, "counts_per_rev"),
        ({"counts_per_rev": 10**400}, "counts_per_rev"),  # overflowed 2 pi / counts
    ],
)
def test_bad_encoder_params_name_the_field(kw, key):
    with pytest.raises(ParameterError) as err:
        EncoderParams(**kw)
    assert err.value.key == key


def test_a_velocity_filter_at_or_above_the_nyquist_frequency_is_refused():
    """Tustin maps an analogue cut-off above 1 / (2 dt) = 250 Hz to one below it: the filter
    would not be the one named; 1e308 Hz made its coefficients NaN."""
    with pytest.raises(ParameterError, match="below 250 Hz") as err:
        Encoders(EncoderParams(filter_cutoff_hz=250.0), DT)
    assert err.value.key == "filter_cutoff_hz"
    Encoders(EncoderParams(filter_cutoff_hz=249.0), DT)
    Encoders(EncoderParams(filter_cutoff_hz=400.0, velocity="alpha_beta"), DT)  # not used
    Encoders(EncoderParams(counts_per_rev=2**32), DT)
