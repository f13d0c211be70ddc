"""Sampled loops with force-measurement delay, and the vectorised stability map."""

import math

import numpy as np
import pytest

from odv.analysis import (
    OneDofParams,
    analyze_continuous,
    analyze_sampled,
    stability_map,
    stability_map_reference,
)
from odv.analysis.one_dof import interconnection, loop_response
from odv.analysis.sampled import sampled_blocks
from odv.analysis.stability_map import (
    MAP_LOOPS,
    characteristic_coefficients,
    map_params,
    schur_stable,
)
from odv.errors import ParameterError


def test_fast_sampling_converges_to_continuous():
    for md in (1.0, 15.0):
        cont = analyze_continuous(OneDofParams(virtual_mass=md))
        samp = analyze_sampled(OneDofParams(virtual_mass=md, dt=5e-5))
        for name in ("easy", "dob"):
            assert samp[name].stable == cont[name].stable
            assert samp[name].dominant_zeta == pytest.approx(cont[name].dominant_zeta, abs=2e-3)
            assert samp[name].dominant_wn_hz == pytest.approx(cont[name].dominant_wn_hz, rel=1e-2)


def test_mode_count_is_states_plus_delay():
    for n in (0, 3):
        r = analyze_sampled(OneDofParams(delay_samples=n))
        for name in ("easy", "dob", "dob_nocomp"):
            assert len(r[name].poles) == 7 + 1 + n  # P2 C1 V2 Q2 + z^-(1+N)


def test_loop_algebra_matches_interconnection():
    # The closed-loop formulas evaluated pointwise from the block responses equal the
    # state-space interconnection's frequency response (two independent constructions).
    p = OneDofParams(virtual_mass=8.0, delay_samples=4)
    b = sampled_blocks(p)
    f = np.logspace(-2, 2, 40)
    alg = loop_response(b, f)
    z = np.exp(2j * np.pi * f * p.dt)
    for name in ("easy", "dob", "dob_nocomp"):
        np.testing.assert_allclose(alg[name], np.ravel(interconnection(b, name)(z)), rtol=1e-8)


def test_delay_destabilises_heavy_easy_loop():
    # m_d = 15 kg is stable with the intrinsic sample, unstable with 10 extra samples.
    assert analyze_sampled(OneDofParams(virtual_mass=15.0, delay_samples=0))["easy"].stable
    assert not analyze_sampled(OneDofParams(virtual_mass=15.0, delay_samples=10))["easy"].stable


def test_characteristic_polynomial_roots_are_the_modes():
    p = OneDofParams()
    for loop in MAP_LOOPS:
        for ratio, n in ((0.4, 1), (1.0, 4)):
            c = characteristic_coefficients(p, loop, np.array([ratio]), np.array([n]))[0, 0]
            roots = np.roots(c)
            modes = np.linalg.eigvals(
                interconnection(sampled_blocks(map_params(p, ratio * p.mass), n), loop).A
            )
            assert len(np.trim_zeros(c, "b")) - 1 == len(modes)
            for m in modes:
                assert np.min(np.abs(roots - m)) < 1e-5


def test_schur_against_roots():
    rng = np.random.default_rng(0)
    roots = rng.uniform(0.2, 1.3, (400, 6)) * np.exp(1j * rng.uniform(0, np.pi, (400, 6)))
    polys = np.array([np.real(np.poly(np.concatenate([r, r.conj()]))) for r in roots])
    expected = np.all(np.abs(roots) < 1.0, axis=1)
    margin = np.min(np.abs(np.abs(roots) - 1.0), axis=1) > 1e-6
    np.testing.assert_array_equal(schur_stable(polys)[margin], expected[margin])
    assert expected.any() and not expected.all()


def test_map_fast_equals_python_control_reference():
    p = OneDofParams()
    ratios, delays = np.array([0.05, 0.2, 0.5, 1.0, 1.6]), np.array([0, 2, 8])
    fast = stability_map(p, ratios, delays)
    ref = stability_map_reference(p, ratios, delays)
    for k in MAP_LOOPS:
        np.testing.assert_array_equal(fast.stable[k], ref.stable[k])
        assert fast.stable[k].any() and not fast.stable[k].all()


def test_map_csv_columns():
    smap = stability_map(OneDofParams(), [0.5, 1.0], [0, 1, 2])
    lines = smap.to_csv().splitlines()
    assert lines[0].split(",") == [
        "ratio_md_over_m",
        "virtual_mass_kg",
        "delay_samples",
        "measurement_delay_ms",
        "easy_stable",
        "dob_stable",
        "dob_nocomp_stable",
    ]
    assert len(lines) == 1 + 6
    row = lines[1].split(",")
    assert float(row[1]) == pytest.approx(0.5 * 20.0) and float(row[3]) == pytest.approx(2.0)
    assert math.isfinite(float(row[0]))


def test_a_period_too_long_for_the_dynamics_is_refused_with_the_reason():
    """At dt = 0.273 s a 984 Hz virtual model and 50 samples of delay put every pole of a
    loop at z = 0 (exp(-wn dt) underflows): no mode has a frequency to report."""
    p = OneDofParams(mass=6.08e3, virtual_mass=0.00325, virtual_wn_hz=984.0, virtual_zeta=0.488,
                     crossover_hz=1.24, q_hz=0.165, q_zeta=4.26, dt=0.273, delay_samples=50,
                     phase_margin_deg=4.2)
    with pytest.raises(ParameterError, match="lies at z = 0"):
        analyze_sampled(p)
