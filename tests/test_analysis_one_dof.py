"""Continuous 1-DOF loops: acceptance numbers of Sec. III-A and independent checks."""

import math

import control as ct
import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from odv.analysis import OneDofParams, analyze_continuous, design_lead_lag
from odv.analysis.one_dof import continuous_blocks, interconnection, loop_response
from odv.errors import ParameterError


@pytest.fixture(scope="module")
def light():
    return analyze_continuous(OneDofParams(mass=20.0, virtual_mass=1.0))


@pytest.fixture(scope="module")
def heavy():
    return analyze_continuous(OneDofParams(mass=20.0, virtual_mass=15.0))


def test_fig8_acceptance(light):
    # Paper Fig. 8: easy implementation damping 0.159, V_easy unstable; DOB keeps 0.7 @ 0.5 Hz.
    assert round(light["easy"].dominant_zeta, 3) == 0.159
    assert not light["easy"].stable
    assert light["easy"].spectral_abscissa > 0
    assert light["dob"].stable
    assert round(light["dob"].dominant_zeta, 2) == 0.70
    assert round(light["dob"].dominant_wn_hz, 2) == 0.50


def test_fig7_acceptance(heavy):
    assert heavy["easy"].stable and heavy["dob"].stable
    assert round(heavy["dob"].dominant_zeta, 2) == 0.70
    assert round(heavy["dob"].dominant_wn_hz, 2) == 0.50
    # Same static compliance 1/k_d as V: gain within 0.5 dB of V below 0.05 Hz.
    f = np.logspace(-3, math.log10(0.05), 50)
    b = continuous_blocks(OneDofParams(virtual_mass=15.0))
    r = loop_response(b, f)
    assert np.max(np.abs(20 * np.log10(np.abs(r["easy"] / r["V"])))) < 0.5


@pytest.mark.parametrize("md", [1.0, 15.0])
def test_easy_renders_real_plus_virtual_mass(md):
    # f_a_hat = -Q f_m ignores m x'': at low frequency the loop renders
    # 1/((m + m_d) s^2 + d_d s + k_d), so its slowest pair has wn = sqrt(k_d/(m + m_d)).
    p = OneDofParams(mass=20.0, virtual_mass=md)
    r = analyze_continuous(p)["easy"]
    wn = math.sqrt(p.k_d / (p.mass + md))
    assert 2 * math.pi * r.dominant_wn_hz == pytest.approx(wn, rel=0.05)
    assert r.dominant_zeta == pytest.approx(
        p.d_d / (2 * math.sqrt(p.k_d * (p.mass + md))), rel=0.05
    )


def test_table_one_rounded_impedances_give_the_same_numbers():
    r = analyze_continuous(
        OneDofParams(virtual_mass=1.0, virtual_damping=4.40, virtual_stiffness=9.87)
    )
    assert round(r["easy"].dominant_zeta, 3) == 0.159 and not r["easy"].stable
    r = analyze_continuous(
        OneDofParams(virtual_mass=15.0, virtual_damping=66.0, virtual_stiffness=148)
    )
    assert r["easy"].stable and r["dob"].stable


def test_lead_lag_meets_its_specification():
    p = OneDofParams(crossover_hz=15.0, phase_margin_deg=45.0)
    b = continuous_blocks(p)
    gm, pm, wg, wc = ct.margin(b.P * b.C)
    assert wc == pytest.approx(2 * math.pi * 15.0, rel=1e-6)
    assert pm == pytest.approx(45.0, abs=1e-6)
    ll = design_lead_lag(p)
    assert ll.alpha == pytest.approx((1 - math.sin(math.pi / 4)) / (1 + math.sin(math.pi / 4)))


def test_dob_poles_are_V_Q_and_position_loop(light):
    # Nominal DOB: f_a_hat = Q f_a exactly, so the modes are those of V, of Q and of 1 + P C.
    p = OneDofParams(virtual_mass=1.0)
    b = continuous_blocks(p)
    expected = np.concatenate([ct.poles(b.V), ct.poles(b.Q), ct.poles(ct.feedback(b.P * b.C))])
    got = light["dob"].poles
    assert len(got) == len(expected) == 7
    for e in expected:
        assert np.min(np.abs(got - e)) < 1e-6 * max(1, abs(e))


def test_easy_char_poly_is_return_difference(light):
    # Independent of the interconnection: roots of m s^2 (Dc Dv Dq + Nc Nq) + Nc Dv Dq.
    p = OneDofParams(virtual_mass=1.0)
    b = continuous_blocks(p)
    Nc, Dc = b.C.num[0][0], b.C.den[0][0]
    Nq, Dq = b.Q.num[0][0], b.Q.den[0][0]
    Dv = b.V.den[0][0] / b.V.num[0][0][-1]
    mul = np.polymul
    chi = np.polyadd(
        mul([p.mass, 0, 0], np.polyadd(mul(mul(Dc, Dv), Dq), mul(Nc, Nq))), mul(mul(Nc, Dv), Dq)
    )
    roots = np.roots(chi)
    for r in light["easy"].poles:
        assert np.min(np.abs(roots - r)) < 1e-5 * max(1, abs(r))


def test_minreal_tf_matches_interconnection(light):
    p = OneDofParams(virtual_mass=1.0)
    b = continuous_blocks(p)
    w = 2 * np.pi * np.logspace(-2, 2, 50)
    for name in ("easy", "dob", "dob_nocomp"):
        sys = interconnection(b, name)
        np.testing.assert_allclose(
            np.ravel(light[name].tf(1j * w)), np.ravel(sys(1j * w)), rtol=1e-5
        )
        assert len(ct.poles(light[name].tf)) == sys.nstates  # minreal dropped no true mode


def test_eq12_matches_step_response_of_block_diagram():
    # Time domain through an independent path: simulate the interconnection and compare
    # with the step response of eq. (12) at a few instants.
    p = OneDofParams(virtual_mass=1.0)
    b = continuous_blocks(p)
    t = np.linspace(0, 3, 301)
    eq12 = b.P * ((1 - b.Q) + b.C * b.V * b.Q) / (1 + b.P * b.C)
    y1 = ct.step_response(ct.minreal(eq12, verbose=False), t).outputs
    y2 = ct.step_response(interconnection(b, "dob"), t).outputs
    np.testing.assert_allclose(np.ravel(y1), np.ravel(y2), atol=1e-5 * np.max(np.abs(y2)))
    # and the final value is the VIM's compliance 1/k_d
    assert np.ravel(y2)[-1] == pytest.approx(1 / p.k_d, rel=0.02)


@settings(max_examples=15, deadline=None)
@given(md=st.floats(0.5, 40.0), m=st.floats(5.0, 50.0))
@example(md=0.625, m=30.0)  # minreal's default tolerance cancelled a pair that was not exact
@example(md=0.5, m=24.0)
@example(md=0.5, m=27.0)  # no tolerance separates the tf algebra's pairs: the interconnection's tf
@example(md=0.8125, m=44.0)
def test_dob_always_renders_V_damping(md, m):
    r = analyze_continuous(OneDofParams(mass=m, virtual_mass=md))
    assert r["dob"].stable
    assert r["dob"].dominant_zeta == pytest.approx(0.7, abs=1e-6)


@pytest.mark.parametrize(
    "kw,key",
    [
        ({"mass": -1.0}, "mass"),
        ({"virtual_mass": 0.0}, "virtual_mass"),
        ({"q_zeta": 0.0}, "q_zeta"),
        ({"phase_margin_deg": 90.0}, "phase_margin_deg"),
        ({"delay_samples": 1.5}, "delay_samples"),
        ({"delay_samples": -1}, "delay_samples"),
        ({"dt": 0.05}, "crossover_hz"),
        ({"virtual_damping": -2.0}, "virtual_damping"),
    ],
)
def test_bad_params(kw, key):
    with pytest.raises(ParameterError) as exc:
        OneDofParams(**kw)
    assert exc.value.key == key
