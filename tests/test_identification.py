"""Tests of odv.identification: regressor, least squares, identifiability, observer output.

Expected values come from an independent path (point masses summed by Newton's law, analytic
motions) and from the noise statistics, never from the code's own output.
"""

from __future__ import annotations

import tomllib

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from _identification_helpers import (
    G_O,
    SineMotion,
    point_mass_parameters,
    point_mass_wrench,
    random_body,
    rod_object,
)
from odv.config import from_mapping
from odv.errors import ParameterError
from odv.identification import (
    PLANAR_IDENTIFIABLE,
    R_EB_FRAMES_MD,
    THETA_NAMES,
    IdentificationParams,
    InertialParameters,
    MotionSamples,
    identify,
    identify_from_pose_log,
    regressor,
    regressor_with_bias,
    samples_from_pose_log,
)

SIGMA = np.array([0.05, 0.05, 0.05, 0.002, 0.002, 0.002])
BIAS = np.array([0.3, -0.2, 0.5, 0.01, -0.015, 0.008])
FS = 500.0

vec3 = st.lists(st.floats(-5, 5), min_size=3, max_size=3)


# ---------------------------------------------------------------- regressor ------------------
@settings(max_examples=60, deadline=None)
@given(a=vec3, w=vec3, dw=vec3, g=vec3, seed=st.integers(0, 2**31 - 1))
def test_regressor_equals_point_mass_newton_euler(a, w, dw, g, seed):
    ms, pts = random_body(np.random.default_rng(seed))
    pi = point_mass_parameters(ms, pts)
    expected = point_mass_wrench(ms, pts, a, w, dw, g)[0]
    got = regressor(a, w, dw, g) @ pi
    assert np.allclose(got, expected, rtol=1e-10, atol=1e-10)


def test_static_object_is_held_up():
    # at rest, upright: f = -m g (up), n = -(c x m g) (cancels the weight's moment about E)
    m, c = 1.12, np.array([0.02, -0.342, -0.01])
    p = InertialParameters(m, c, np.eye(3))
    F = regressor(np.zeros(3), np.zeros(3), np.zeros(3), G_O) @ p.to_vector()
    assert np.allclose(F[:3], [0, 0, m * 9.81])
    assert np.allclose(F[3:], -np.cross(c, m * G_O))


def test_bias_columns_are_identity():
    Yb = regressor_with_bias(np.ones((4, 3)), np.ones((4, 3)), np.ones((4, 3)), np.ones((4, 3)))
    assert Yb.shape == (4, 6, 16)
    assert np.array_equal(Yb[:, :, 10:], np.broadcast_to(np.eye(6), (4, 6, 6)))


# ---------------------------------------------------------------- parameters -----------------
def test_from_body_parallel_axis_matches_point_masses():
    rng = np.random.default_rng(3)
    ms, pts = random_body(rng)
    pi = point_mass_parameters(ms, pts)
    c = ms @ pts / ms.sum()
    I_C = sum(mi * ((r - c) @ (r - c) * np.eye(3) - np.outer(r - c, r - c))
              for mi, r in zip(ms, pts, strict=True))
    R_EB = R_EB_FRAMES_MD
    p = InertialParameters.from_body(ms.sum(), c, R_EB.T @ I_C @ R_EB, R_EB)
    assert np.allclose(p.to_vector(), pi)
    assert np.allclose(p.inertia_B(R_EB), R_EB.T @ I_C @ R_EB)
    assert p.physically_consistent()


def test_physical_consistency_rules():
    good = InertialParameters.from_body(1.0, (0, 0, 0.1), (0.01, 0.01, 0.001))
    assert good.physically_consistent()
    assert not InertialParameters(-1.0, np.zeros(3), 0.01 * np.eye(3)).physically_consistent()
    not_pd = InertialParameters.from_body(1.0, np.zeros(3), (0.01, -0.001, 0.01))
    assert "positive definite" in not_pd.physically_consistent().reasons[0]
    # principal moments 0.001, 0.001, 0.01 violate I1 + I2 >= I3 (no mass distribution has them)
    tri = InertialParameters.from_body(1.0, np.zeros(3), (0.001, 0.001, 0.01))
    assert "triangle" in tri.physically_consistent().reasons[0]


# ---------------------------------------------------------------- 3-D identification ---------
def _motion_samples(seed, duration=20.0, noise=True, bias=BIAS):
    rng = np.random.default_rng(seed)
    ms, pts = random_body(rng)
    mot = SineMotion(rng)
    t = np.arange(0.0, duration, 1.0 / FS)
    p, R, a, w, dw, g = mot.state(t)
    F = point_mass_wrench(ms, pts, a, w, dw, g) + bias
    if noise:
        F = F + rng.normal(size=F.shape) * SIGMA
    return ms, pts, t, p, R, MotionSamples(a, w, dw, g, F)


def _theory_cov(samples):
    """sigma^2 (A^T W A)^-1 for white noise of the known sigma (the Cramer-Rao bound)."""
    A = regressor_with_bias(samples.a_OE_E, samples.w_OE_E, samples.dw_OE_E, samples.g_E)
    Aw = (A / SIGMA[None, :, None]).reshape(-1, 16)
    return np.linalg.inv(Aw.T @ Aw)


def test_noise_free_3d_recovers_all_sixteen_exactly():
    ms, pts, *_, s = _motion_samples(0, duration=4.0, noise=False)
    res = identify(s)
    truth = np.concatenate([point_mass_parameters(ms, pts), BIAS])
    assert res.rank == 16 and res.identifiable.all()
    assert np.allclose(res.theta, truth, rtol=1e-8, atol=1e-10)
    assert res.consistency


def test_noisy_3d_within_noise_derived_tolerances():
    ms, pts, *_, s = _motion_samples(1)
    res = identify(s)
    truth = np.concatenate([point_mass_parameters(ms, pts), BIAS])
    sd = np.sqrt(np.diag(_theory_cov(s)))
    z = (res.theta - truth) / sd
    # each error below 5 sigma of the Cramer-Rao bound (false alarm < 1e-5 over 16 unknowns)
    assert np.all(np.abs(z) < 5.0), dict(zip(THETA_NAMES, z.round(2), strict=True))
    # the reported standard errors estimate the bound (noise estimated from the residuals)
    assert np.allclose(res.std_error, sd, rtol=0.1)
    assert np.allclose(res.sigma_F_hat, SIGMA, rtol=0.05)
    # and the bound itself is small: mass to 0.1 %, COM to 0.1 mm on this motion
    assert sd[0] < 1e-3 * truth[0] and np.all(sd[1:4] / truth[0] < 1e-4)


def test_pose_log_differentiation_and_identification():
    ms, pts, t, p, R, s = _motion_samples(2)
    samp = samples_from_pose_log(t, s.F_m_E, p, R)
    k = len(t) - samp.a_OE_E.shape[0]
    sl = slice(k // 2, len(t) - k // 2)
    # zero-phase filtered derivatives match the analytic ones on the smooth motion
    for got, exact in ((samp.a_OE_E, s.a_OE_E), (samp.w_OE_E, s.w_OE_E),
                       (samp.dw_OE_E, s.dw_OE_E), (samp.g_E, s.g_E)):
        assert np.abs(got - exact[sl]).max() < 1e-3 * max(1.0, np.abs(exact).max())
    res = identify_from_pose_log(t, s.F_m_E, p, R)
    truth = np.concatenate([point_mass_parameters(ms, pts), BIAS])
    assert np.all(np.abs(res.theta - truth) < 5.0 * res.std_error)


def test_standard_errors_are_calibrated_over_repetitions():
    # 30 independent noise draws on one motion: the z-scores of the 16 unknowns have unit
    # variance if the reported standard errors are right (chi^2_480 / 480 within 0.8-1.25)
    rng = np.random.default_rng(7)
    ms, pts = random_body(rng)
    t = np.arange(0.0, 2.0, 1.0 / FS)
    _, _, a, w, dw, g = SineMotion(rng).state(t)
    F0 = point_mass_wrench(ms, pts, a, w, dw, g) + BIAS
    truth = np.concatenate([point_mass_parameters(ms, pts), BIAS])
    zs = []
    for _ in range(30):
        res = identify(MotionSamples(a, w, dw, g, F0 + rng.normal(size=F0.shape) * SIGMA))
        zs.append((res.theta - truth) / res.std_error)
    assert 0.8 < np.mean(np.square(zs)) < 1.25


# ---------------------------------------------------------------- planar identifiability -----
@settings(max_examples=40, deadline=None)
@given(ax=st.floats(-3, 3), ay=st.floats(-3, 3), wz=st.floats(-3, 3), dwz=st.floats(-9, 9),
       phi=st.floats(-np.pi, np.pi))
def test_planar_motion_never_excites_horizontal_inertia(ax, ay, wz, dwz, phi):
    Y = regressor((ax, ay, 0.0), (0, 0, wz), (0, 0, dwz), (0, 0, -9.81))
    assert np.array_equal(Y[:, [4, 5, 7]], np.zeros((6, 3)))  # I_xx, I_xy, I_yy
    # I_xz, I_yz act through horizontal torques: n_x = dwz Ixz - wz^2 Iyz, n_y = dwz Iyz + wz^2 Ixz
    assert np.allclose(Y[3:, 6], [dwz, wz**2, 0.0]) and np.allclose(Y[3:, 8], [-wz**2, dwz, 0.0])
    # m c_z acts through horizontal torques under horizontal acceleration: n = -(a - g) x h
    assert np.allclose(Y[3:, 3], [-ay, ax, 0.0])


def _planar_samples(seed, n=8000, noise=True):
    rng = np.random.default_rng(seed)
    ms, pts = random_body(rng)
    t = np.arange(n) / FS
    k = np.arange(1, 5)
    fr = 2 * np.pi * 0.2 * k
    A = rng.normal(size=(3, 4)) / k
    xs = (A[:, :, None] * np.sin(fr[None, :, None] * t + 1.0)).sum(1)
    xdd = -(A[:, :, None] * fr[None, :, None] ** 2 * np.sin(fr[None, :, None] * t + 1.0)).sum(1)
    phi, zeros = xs[2], np.zeros_like(t)
    wz = (A[2, :, None] * fr[:, None] * np.cos(fr[:, None] * t + 1.0)).sum(0)
    a_O = np.stack([xdd[0], xdd[1], zeros], -1)
    a_E = np.stack([np.cos(phi) * a_O[:, 0] + np.sin(phi) * a_O[:, 1],
                    -np.sin(phi) * a_O[:, 0] + np.cos(phi) * a_O[:, 1], zeros], -1)
    w = np.stack([zeros, zeros, wz], -1)
    dw = np.stack([zeros, zeros, xdd[2]], -1)
    g = np.tile(G_O, (len(t), 1))
    F = point_mass_wrench(ms, pts, a_E, w, dw, g) + BIAS
    if noise:
        F += rng.normal(size=F.shape) * SIGMA
    return ms, pts, MotionSamples(a_E, w, dw, g, F)


def test_planar_identifiable_subset_as_documented():
    ms, pts, s = _planar_samples(4, noise=False)
    res = identify(s)
    assert res.rank == 13
    assert tuple(res.identifiable) == PLANAR_IDENTIFIABLE
    assert set(THETA_NAMES) - set(res.identifiable_names) == {"I_xx", "I_xy", "I_yy"}
    truth = np.concatenate([point_mass_parameters(ms, pts), BIAS])
    ok = np.array(PLANAR_IDENTIFIABLE)
    assert np.allclose(res.theta[ok], truth[ok], rtol=1e-8, atol=1e-10)
    assert np.all(np.isinf(res.std_error[~ok]))
    # the fill of the unidentifiable directions gives a physically consistent object
    assert res.consistency


def test_planar_fill_uses_the_prior():
    ms, pts, s = _planar_samples(5, noise=False)
    prior = InertialParameters.from_vector(point_mass_parameters(ms, pts))
    res = identify(s, prior=prior)
    assert np.allclose(res.parameters.to_vector(), prior.to_vector(), rtol=1e-8, atol=1e-10)


def test_unexcited_data_is_rejected_not_silently_wrong():
    # no motion at all: mass and bias_fz are not separable; the fit must not return m > 0
    # as if it knew: either it raises or it reports the mass as unidentifiable.
    n = 200
    z = np.zeros((n, 3))
    g = np.tile(G_O, (n, 1))
    F = np.tile([0, 0, 11.0, 0.1, -0.2, 0], (n, 1))
    try:
        res = identify(MotionSamples(z, z, z, g, F))
    except ParameterError:
        return
    assert not res.identifiable[0]


def test_params_validation():
    with pytest.raises(ParameterError, match="sigma_F"):
        IdentificationParams(sigma_F=(0.05, 0.05, 0.0, 0.002, 0.002, 0.002))


# ---------------------------------------------------------------- output for the observer ----
def test_toml_loads_into_the_observer(tmp_path):
    from odv.estimation.observer import ObserverParams

    ms, pts = rod_object(0.372, 0.748, (0.0, -0.41, 0.0))
    rng = np.random.default_rng(9)
    t = np.arange(0.0, 10.0, 1 / FS)
    _, _, a, w, dw, g = SineMotion(rng).state(t)
    F = point_mass_wrench(ms, pts, a, w, dw, g) + BIAS + rng.normal(size=(len(t), 6)) * SIGMA
    res = identify(MotionSamples(a, w, dw, g, F))
    path = tmp_path / "object.toml"
    res.write_toml(path)
    data = tomllib.loads(path.read_text())
    assert set(data) == {"observer"}
    obs = from_mapping(ObserverParams, data["observer"])
    truth = InertialParameters.from_vector(point_mass_parameters(ms, pts))
    assert obs.mass == pytest.approx(truth.mass, rel=0.01)
    assert np.allclose(obs.p_EB_E, truth.p_EB_E, atol=1e-3)
    assert np.allclose(obs.R_EB, R_EB_FRAMES_MD)
    assert np.allclose(obs.inertia_B, truth.inertia_B(), atol=5e-4)
    back = InertialParameters.from_body(obs.mass, obs.p_EB_E, obs.inertia_B, obs.R_EB)
    assert np.allclose(back.to_vector(), res.parameters.to_vector(), rtol=1e-12, atol=1e-15)
