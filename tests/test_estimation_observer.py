"""The handling-wrench DOB against synthetic rigid-body motions known in closed form.

The sensor wrench comes from Newton-Euler (odv.estimation.rigid_body, itself checked against
finite differences); the reference "truth passed through Q" comes from scipy's solve_ivp on the
continuous filter (18) driven by the analytic operator wrench, independent of the discrete
filters under test.
"""

from __future__ import annotations

import re

import control as ct
import numpy as np
import pytest
import scipy.signal as sig
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from odv.config import from_mapping
from odv.errors import ParameterError
from odv.estimation import HandlingWrenchObserver, ObserverParams
from odv.estimation import rigid_body as rb
from odv.spatial import R_from_euler_zyz, rot_z, so3_exp, wrench_transform

DT = 0.002
P = ObserverParams.paper_rod()
WN, ZETA = 2 * np.pi * 10.0, 1.2

SLOW_3D = rb.SinusoidalMotion(
    p0=(0.5, 0.2, 0.1), amp=(0.06, 0.04, 0.03), freq=(0.2, 0.2, 0.2), phase=(0.0, 1.0, 2.0),
    axis_a=(0.0, 0.3, 1.0), alpha=(0.3, 0.6, 0.2, 0.0),
    axis_b=(1.0, 0.3, 0.0), beta=(0.1, 0.4, 0.2, 1.0),
)
FAST_3D = rb.SinusoidalMotion(
    p0=(0.5, 0.2, 0.0), amp=(0.05, 0.04, 0.03), freq=(2.0, 1.5, 1.0), phase=(0.0, 1.0, 2.0),
    axis_a=(0.0, 0.3, 1.0), alpha=(0.3, 0.8, 1.5, 0.0),
    axis_b=(1.0, 0.3, 0.0), beta=(0.1, 0.6, 2.0, 1.0),
)


def operator_wave(t: float) -> np.ndarray:
    """A smooth operator wrench at B, in B (N, N m): 0.2-0.3 Hz, well inside Q's 10 Hz."""
    return np.array([3.0 * np.sin(0.4 * np.pi * t), -2.0 + 1.5 * np.cos(0.6 * np.pi * t),
                     4.0 * np.sin(0.6 * np.pi * t + 0.5), 0.3 * np.sin(0.4 * np.pi * t + 1.0),
                     -0.2 * np.cos(0.4 * np.pi * t), 0.1 + 0.05 * np.sin(0.6 * np.pi * t)])


def run(params, motion, F_a, T, states=None, reset=True):
    """Step an observer through ``motion`` with operator wrench F_a(t) at B; returns arrays."""
    obs = HandlingWrenchObserver(params, DT)
    n = int(round(T / DT))
    t = np.arange(n) * DT
    est, truth, inertial, at_E_O = (np.zeros((n, 6)) for _ in range(4))
    for k in range(n):
        s = motion.state(t[k]) if states is None else states(t[k])
        truth[k] = F_a(t[k])
        F_m_E = rb.sensor_wrench_E(s, params.mass, params.inertia_B, params.gravity_O, truth[k],
                                   params.R_EB, params.p_EB_E)
        R_OE, _, v_OE_O, w_OE_O = rb.pose_twist_E(s, params.R_EB, params.p_EB_E)
        if k == 0 and reset:
            est[k] = obs.reset(R_OE, v_OE_O, w_OE_O, F_m_E)
        else:
            est[k] = obs.step(F_m_E, R_OE, v_OE_O, w_OE_O)
        inertial[k] = rb.inertial_wrench_B(s, params.mass, params.inertia_B)
        at_E_O[k] = obs.at_E_in_O()
    return t, est, truth, inertial, at_E_O


def q_of(fun, t, wn=WN, zeta=ZETA):
    """Continuous Q(s) (eq. 18) applied to the 6-vector signal fun(t), by solve_ivp."""
    def rhs(tt, x):
        x1, x2 = x[:6], x[6:]
        return np.concatenate([x2, wn**2 * (fun(tt) - x1) - 2 * zeta * wn * x2])
    x0 = np.concatenate([fun(0.0), np.zeros(6)])
    sol = solve_ivp(rhs, (0.0, t[-1]), x0, t_eval=t, rtol=1e-10, atol=1e-10, max_step=0.01)
    return sol.y[:6].T


def rel_err(a, b):
    """max |a - b| over forces and over moments, each relative to that part's max |b|."""
    ef = np.abs(a[:, :3] - b[:, :3]).max() / np.abs(b[:, :3]).max()
    en = np.abs(a[:, 3:] - b[:, 3:]).max() / np.abs(b[:, 3:]).max()
    return max(ef, en)


# ---------------------------------------------------------------------------- parameters
def test_defaults_are_the_paper_rod_of_the_layout():
    from odv.experiments import layout

    assert P.mass == layout.ROD_MASS
    np.testing.assert_array_equal(P.inertia_B, layout.ROD_INERTIA_B)
    np.testing.assert_array_equal(P.R_EB, layout.R_EB)
    np.testing.assert_allclose(P.p_EB_E, layout.p_EB_E)
    np.testing.assert_array_equal(P.q_omega_n, np.full(12, WN))
    np.testing.assert_array_equal(P.q_zeta, np.full(12, ZETA))


@pytest.mark.parametrize("kwargs, key", [
    ({"mass": -1.0}, "mass"),
    ({"inertia_B": (1.0, 1.0, 3.0)}, "inertia_B"),  # violates the triangle inequality
    ({"inertia_B": (1.0, -1.0, 1.0)}, "inertia_B"),
    ({"R_EB": np.diag([1.0, 1.0, -1.0])}, "R_EB"),  # a reflection
    ({"R_EB": 2 * np.eye(3)}, "R_EB"),
    ({"p_EB_E": (0.0, 1.0)}, "p_EB_E"),
    ({"q_omega_n": -3.0}, "q_omega_n"),
    ({"q_omega_n": np.ones(5)}, "q_omega_n"),
    ({"q_zeta": np.r_[np.ones(11), 0.0]}, "q_zeta"),
    ({"method": "kalman"}, "method"),
    ({"discretisation": "matched"}, "discretisation"),
])
def test_bad_parameters_name_the_field(kwargs, key):
    with pytest.raises(ParameterError) as err:
        ObserverParams(**kwargs)
    assert err.value.key == key


def test_filter_above_nyquist_rejected_and_mapping_loads():
    with pytest.raises(ParameterError, match="Nyquist"):
        HandlingWrenchObserver(ObserverParams(q_omega_n=2000.0), DT)
    p = from_mapping(ObserverParams, {"mass": 2.0, "inertia_B": [0.1, 0.1, 0.05],
                                      "q_omega_n": [50.0] * 12, "method": "easy"})
    assert p.mass == 2.0 and p.q_omega_n.shape == (12,)
    with pytest.raises(ParameterError, match="unknown key"):
        from_mapping(ObserverParams, {"mas": 2.0})


# ---------------------------------------------------------------------------- statics
@settings(max_examples=10, deadline=None)
@given(angles=st.tuples(st.floats(-3, 3), st.floats(0.1, 3.0), st.floats(-3, 3)))
def test_at_rest_without_operator_the_estimate_is_zero(angles):
    """The sensor reads the weight (and its moment about E); gravity cancels it exactly."""
    R_OB = R_from_euler_zyz(*angles)
    rest = rb.SinusoidalMotion(R0=R_OB, p0=(0.3, -0.2, 0.1))
    _, est, *_ = run(P, rest, lambda t: np.zeros(6), 0.4)
    assert np.abs(est).max() < 1e-10 * P.mass * 9.81


def test_cold_start_converges_to_zero_without_overshoot_beyond_weight():
    rest = rb.SinusoidalMotion(R0=R_from_euler_zyz(0.3, 1.0, -0.4))
    obs = HandlingWrenchObserver(P, DT)
    obs.reset()  # zero filter state: the weight appears as a transient
    s = rest.state(0.0)
    F_m_E = rb.sensor_wrench_E(s, P.mass, P.inertia_B, P.gravity_O, np.zeros(6), P.R_EB, P.p_EB_E)
    R_OE, _, v, w = rb.pose_twist_E(s, P.R_EB, P.p_EB_E)
    norms = [np.linalg.norm(obs.step(F_m_E, R_OE, v, w)) for _ in range(500)]
    assert max(norms) <= P.mass * 9.81 * (1 + 1e-9)  # overdamped Q (zeta 1.2): no overshoot
    assert norms[-1] < 1e-6


def test_step_of_operator_wrench_at_rest_rises_like_Q():
    """A step of the operator's wrench: final value exact, 10-90 % rise time that of Q(s)."""
    F0 = np.array([2.0, -1.0, 3.0, 0.2, 0.1, -0.3])
    rest = rb.SinusoidalMotion(R0=rot_z(0.7) @ P.R_EB)
    t, est, *_ = run(P, rest, lambda t: F0 * (t >= 0.1), 0.8)
    np.testing.assert_allclose(est[-1], F0, rtol=1e-9)
    frac = est[:, 2] / F0[2]
    assert np.all(np.diff(frac) >= -1e-12) and frac.max() <= 1 + 1e-9
    rise = t[np.argmax(frac >= 0.9)] - t[np.argmax(frac >= 0.1)]
    expected = ct.step_info(ct.tf([WN**2], [1, 2 * ZETA * WN, WN**2]))["RiseTime"]
    assert abs(rise - expected) <= 2 * DT


# ---------------------------------------------------------------------------- dynamics
def test_known_operator_wrench_recovered_with_Qs_lag_in_slow_3d_motion():
    t, est, truth, _, _ = run(P, SLOW_3D, operator_wave, 6.0)
    q_truth = q_of(operator_wave, t)
    keep = t > 0.5  # after Q's transient (slowest pole 34 rad/s)
    err = rel_err(est[keep], q_truth[keep])
    assert err < 1e-3  # the 1 % requirement, with room
    # Against the unfiltered truth the error is Q's lag: about 2 zeta w / wn of the amplitude.
    lag = rel_err(est[keep], truth[keep])
    assert 5 * err < lag < 2 * ZETA * (0.6 * np.pi) / WN * 1.5


def test_constant_operator_wrench_during_slow_motion_within_1_percent():
    F0 = np.array([1.0, -2.0, 3.0, 0.1, -0.2, 0.05])
    t, est, *_ = run(P, SLOW_3D, lambda t: F0, 5.0)
    err = np.abs(est[t > 0.5] - F0)
    assert err[:, :3].max() < 0.01 * np.abs(F0[:3]).max()
    assert err[:, 3:].max() < 0.01 * np.abs(F0[3:]).max()


def test_purely_inertial_fast_3d_motion_cancels_when_all_terms_carry_Q():
    """No operator, 1-2 Hz translation and rotation about a moving axis (gyroscopic terms on)."""
    t, est, _, inertial, _ = run(P, FAST_3D, lambda t: np.zeros(6), 3.0)
    keep = t > 0.5
    amp = np.abs(inertial[keep]).max(axis=0)
    assert np.abs(inertial[keep, 3:]).max() > 1.0  # the motion is not trivial
    filtered = np.abs(est[keep]).max(axis=0)
    assert np.all(filtered[:3] < 1e-5 * amp[:3].max())
    assert np.all(filtered[3:] < 1e-5 * amp[3:].max())
    # Eq. (19) as printed (products and weight unfiltered) leaves a large lag residue.
    _, est_paper, *_ = run(ObserverParams(filter_nonlinear_terms=False), FAST_3D,
                           lambda t: np.zeros(6), 3.0)
    assert np.abs(est_paper[keep, :3]).max() > 0.1 * amp[:3].max()


def test_easy_implementation_error_is_the_filtered_inertial_wrench():
    easy = ObserverParams(method="easy")
    motion = rb.SinusoidalMotion(
        p0=(0.5, 0.2, 0.0), amp=(0.05, 0.04, 0.03), freq=(0.5, 0.4, 0.3), phase=(0, 1, 2),
        axis_a=(0.0, 0.3, 1.0), alpha=(0.3, 0.8, 0.5, 0.0), axis_b=(1, 0.3, 0),
        beta=(0.1, 0.6, 0.4, 1.0))
    t, est, truth, inertial, _ = run(easy, motion, operator_wave, 5.0)
    keep = t > 0.5
    q_truth = q_of(operator_wave, t)
    q_inertial = q_of(lambda tt: rb.inertial_wrench_B(motion.state(tt), P.mass, P.inertia_B), t)
    err = est - q_truth
    # f_hat_easy = Q f_a - Q (inertial wrench): the error is minus the filtered inertial wrench.
    assert rel_err(-err[keep], q_inertial[keep]) < 2e-3
    assert np.abs(q_inertial[keep]).max() > 0.5  # and that error is not small


@settings(max_examples=8, deadline=None)
@given(zyz=st.tuples(st.floats(-3, 3), st.floats(0.0, 3.1), st.floats(-3, 3)))
def test_rotating_the_whole_scene_rotates_the_estimate(zyz):
    """O -> R_W O for motion, gravity and operator: the body estimate is unchanged and the
    estimate expressed in O rotates with the scene."""
    R_W = R_from_euler_zyz(*zyz)
    g_W = R_W @ P.gravity_O
    P_W = ObserverParams(gravity_O=g_W)

    def rotated(t):
        s = FAST_3D.state(t)
        return rb.BodyState(R_W @ s.R_OB, R_W @ s.p_OB_O, R_W @ s.v_OB_O, R_W @ s.a_OB_O,
                            s.w_OB_B, s.dw_OB_B)

    _, est, _, _, eo = run(P, FAST_3D, operator_wave, 0.3)
    _, est_W, _, _, eo_W = run(P_W, None, operator_wave, 0.3, states=rotated)
    scale = np.abs(est).max()
    np.testing.assert_allclose(est_W, est, atol=1e-9 * scale)
    np.testing.assert_allclose(eo_W[:, :3], eo[:, :3] @ R_W.T, atol=1e-9 * scale)
    np.testing.assert_allclose(eo_W[:, 3:], eo[:, 3:] @ R_W.T, atol=1e-9 * scale)


# ---------------------------------------------------------------------------- planar case
L_B = 0.342


def scara_state(t):
    """E moves in the plane: x_E, y_E, phi_E sinusoids; R_OE = Rz(phi_E), R_OB = R_OE R_EB."""
    def sn(a, f, ph, off=0.0):
        w = 2 * np.pi * f
        return (off + a * np.sin(w * t + ph), a * w * np.cos(w * t + ph),
                -a * w * w * np.sin(w * t + ph))
    x, xd, xdd = sn(0.05, 1.2, 0.0, 0.4)
    y, yd, ydd = sn(0.04, 0.9, 1.0, 0.3)
    ph, phd, phdd = sn(0.6, 1.0, 0.3, 0.8)
    R_OE = rot_z(ph)
    r = R_OE @ P.p_EB_E  # horizontal
    z = np.array([0.0, 0.0, 1.0])
    v = np.array([xd, yd, 0.0]) + phd * np.cross(z, r)
    a = np.array([xdd, ydd, 0.0]) + phdd * np.cross(z, r) - phd**2 * r
    ex = np.array([-1.0, 0.0, 0.0])  # Z_O in B = -X_B: w_OB_B = -phi_dot X_B (eq. 29)
    st_ = rb.BodyState(R_OE @ P.R_EB, np.array([x, y, 0.0]) + r, v, a, phd * ex, phdd * ex)
    return st_, (xd, yd, ph, phd)


def planar_operator(t):
    """Operator wrench in the plane of motion: f_y, f_z, n_x in B (the components of eq. 27)."""
    return np.array([0.0, 2.0 * np.sin(1.3 * t), -1.5 + np.cos(2.1 * t), 0.4 * np.sin(1.7 * t),
                     0.0, 0.0])


@pytest.mark.parametrize("filter_nl", [False, True])
def test_planar_scara_case_reduces_to_eqs_27_to_29(filter_nl):
    params = ObserverParams(filter_nonlinear_terms=filter_nl)
    n = 1500
    t = np.arange(n) * DT
    obs = HandlingWrenchObserver(params, DT)
    est = np.zeros((n, 6))
    yd_B, zd_B, wx_B = np.zeros(n), np.zeros(n), np.zeros(n)
    F_Bm = np.zeros((n, 6))
    R_BE = P.R_EB.T
    for k in range(n):
        s, (xd, yd, ph, phd) = scara_state(t[k])
        F_m_E = rb.sensor_wrench_E(s, P.mass, P.inertia_B, P.gravity_O, planar_operator(t[k]),
                                   P.R_EB, P.p_EB_E)
        R_OE, _, v_OE_O, w_OE_O = rb.pose_twist_E(s, P.R_EB, P.p_EB_E)
        np.testing.assert_allclose(R_OE, rot_z(ph), atol=1e-12)
        np.testing.assert_allclose(v_OE_O[:2], [xd, yd], atol=1e-12)
        est[k] = (obs.reset(R_OE, v_OE_O, w_OE_O, F_m_E) if k == 0
                  else obs.step(F_m_E, R_OE, v_OE_O, w_OE_O))
        # eq. (28): B's body velocity from x_E, y_E, phi_E; eq. (29): w_Bx = -phi_dot
        yd_B[k] = xd * np.cos(ph) + yd * np.sin(ph) + L_B * phd
        zd_B[k] = xd * np.sin(ph) - yd * np.cos(ph)
        wx_B[k] = -phd
        # eq. (14) with ^B p_EB = (0, 0, -l_b) (E seen from B)
        f = R_BE @ F_m_E[:3]
        F_Bm[k] = np.r_[f, R_BE @ F_m_E[3:] + np.cross([0.0, 0.0, -L_B], f)]

    def filt(G, u):  # the continuous filter sampled by python-control, run by scipy
        Gd = ct.sample_system(G, DT, method="foh")
        b, a = np.ravel(Gd.num[0][0]), np.ravel(Gd.den[0][0])
        b = np.r_[np.zeros(a.size - b.size), b]
        return sig.lfilter(b, a, u, zi=sig.lfilter_zi(b, a) * u[0])[0]

    s = ct.tf("s")
    Q = WN**2 / (s**2 + 2 * ZETA * WN * s + WN**2)
    m, Ixx = P.mass, P.inertia_B[0, 0]
    nl = filt if filter_nl else (lambda G, u: u)
    f_y = m * filt(s * Q, yd_B) - filt(Q, F_Bm[:, 1]) + nl(Q, -m * wx_B * zd_B)  # eq. (27)
    f_z = m * filt(s * Q, zd_B) - filt(Q, F_Bm[:, 2]) + nl(Q, m * wx_B * yd_B)
    n_x = Ixx * filt(s * Q, wx_B) - filt(Q, F_Bm[:, 3])
    for got, want in ((est[:, 1], f_y), (est[:, 2], f_z), (est[:, 3], n_x)):
        np.testing.assert_allclose(got, want, atol=1e-9 * np.abs(want).max())
    assert np.abs(f_y).max() > 0.5 and np.abs(n_x).max() > 0.05
    # The components that (27) sets to zero: the robot carries the weight, nothing else acts.
    keep = t > 0.5
    assert np.abs(est[keep][:, [0, 4, 5]]).max() < (1e-6 if filter_nl else 1e-9) * m * 9.81


# ---------------------------------------------------------------------------- moving it
def test_moving_the_estimate_to_H_G_and_E():
    from odv.experiments import layout

    F_a_H = np.array([2.0, -3.0, 1.0, 0.2, -0.1, 0.3])
    R_BH = so3_exp([0.2, -0.1, 0.3])  # H tilted on the object, to exercise the rotation too
    p_BH_B = layout.R_EB.T @ (layout.p_EH_E - layout.p_EB_E)
    # eq. (13): the operator wrench at H moved to B (moment arm ^B p_HB = p_BH_B)
    F_Ba_B = wrench_transform(R_BH, p_BH_B) @ F_a_H
    rest = rb.SinusoidalMotion(R0=rot_z(0.4) @ P.R_EB)
    obs = HandlingWrenchObserver(P, DT)
    s = rest.state(0.0)
    F_m_E = rb.sensor_wrench_E(s, P.mass, P.inertia_B, P.gravity_O, F_Ba_B, P.R_EB, P.p_EB_E)
    R_OE, _, v, w = rb.pose_twist_E(s, P.R_EB, P.p_EB_E)
    obs.reset(R_OE, v, w, F_m_E)
    np.testing.assert_allclose(obs.F_Ba_B_hat, F_Ba_B, atol=1e-12)
    np.testing.assert_allclose(obs.at_H(R_BH, p_BH_B), F_a_H, atol=1e-12)  # eq. (25) corrected
    # Eq. (25) as printed, with ^H p_BE (B seen from E) as the moment arm, is off by p_EH x f.
    R_HB = R_BH.T
    p_BE_B = -P.R_EB.T @ P.p_EB_E  # E seen from B, in B (the paper's ^B p_EB)
    p_EB_H = R_HB @ (-p_BE_B)
    printed = np.r_[R_HB @ F_Ba_B[:3], np.cross(p_EB_H, R_HB @ F_Ba_B[:3]) + R_HB @ F_Ba_B[3:]]
    assert np.abs(printed[3:] - F_a_H[3:]).max() > 0.3
    # eq. (26): to G, moment arm ^G p_BG = p_GB_G
    p_BG_B = layout.R_EB.T @ (layout.p_EG_E - layout.p_EB_E)
    f = F_Ba_B[:3]
    np.testing.assert_allclose(obs.at_G(np.eye(3), p_BG_B),
                               np.r_[f, F_Ba_B[3:] + np.cross(layout.p_GB_G, f)], atol=1e-12)
    # at E, in O: force rotated to O, moment about E (arm from E to B)
    R_OB = s.R_OB
    n_E = F_Ba_B[3:] + np.cross(-p_BE_B, f)
    np.testing.assert_allclose(obs.at_E_in_O(), np.r_[R_OB @ f, R_OB @ n_E], atol=1e-12)


def test_snapshot_and_repeatability():
    _, a, *_ = run(P, SLOW_3D, operator_wave, 0.2)
    _, b, *_ = run(P, SLOW_3D, operator_wave, 0.2)
    np.testing.assert_array_equal(a, b)
    obs = HandlingWrenchObserver(P, DT)
    snap = obs.snapshot()
    assert snap.F_Ba_B_hat.shape == (6,) and np.all(snap.F_Ba_B_hat == 0.0)


def test_core_import_pulls_in_neither_mujoco_nor_matplotlib():
    import subprocess
    import sys

    code = ("import sys, odv.estimation; "
            "print(any(m.split('.')[0] in ('mujoco', 'matplotlib') for m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


# ---------------------------------------------------------------------------- the boundary
GOOD = dict(F_m_E=np.array([1.0, -2.0, -10.0, 0.5, 0.25, -0.125]),
            R_OE=np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]),
            v_OE_O=np.array([0.5, -0.25, 0.0]), w_OE_O=np.array([0.0, 0.0, 0.75]))


@pytest.mark.parametrize("arg, bad", [
    ("F_m_E", np.zeros(5)), ("F_m_E", np.zeros((6, 1))), ("F_m_E", 1.0),
    ("R_OE", np.eye(3).ravel()), ("R_OE", np.eye(4)), ("v_OE_O", np.zeros(2)),
    ("v_OE_O", np.zeros((3, 3))), ("w_OE_O", np.zeros(4)), ("w_OE_O", None)])
def test_step_rejects_a_wrong_shape_naming_the_argument(arg, bad):
    obs = HandlingWrenchObserver(P, DT)
    obs.step(**GOOD)
    before = obs.S.copy()
    with pytest.raises(ValueError, match=arg) as err:
        obs.step(**{**GOOD, arg: bad})
    if bad is not None:
        assert "must have shape" in str(err.value)
    np.testing.assert_array_equal(obs.S, before)


@pytest.mark.parametrize("method", ["dob", "easy"])
def test_float32_int_list_and_strided_inputs_step_exactly_like_float64(method):
    """Values exact in float32; R_OE also as a transposed (non-contiguous) view."""
    params = ObserverParams(method=method)
    F_int = np.array([1, -2, -10, 1, 0, -1])
    variants = {
        "f64": GOOD,
        "f32": {k: v.astype(np.float32) for k, v in GOOD.items()},
        "list": {k: v.tolist() for k, v in GOOD.items()},
        "strided": {**GOOD, "R_OE": np.ascontiguousarray(GOOD["R_OE"].T).T,
                    "F_m_E": np.repeat(GOOD["F_m_E"], 2)[::2]},
        "int": {**{k: v.astype(int) for k, v in GOOD.items() if k == "R_OE"}, "F_m_E": F_int,
                "v_OE_O": [1, 0, 0], "w_OE_O": [0, 0, 1]},
        "int_as_f64": {"R_OE": GOOD["R_OE"], "F_m_E": F_int * 1.0,
                       "v_OE_O": np.array([1.0, 0.0, 0.0]), "w_OE_O": np.array([0.0, 0.0, 1.0])},
    }
    out = {}
    for name, kw in variants.items():
        obs = HandlingWrenchObserver(params, DT)
        obs.reset(kw["R_OE"], kw["v_OE_O"], kw["w_OE_O"], kw["F_m_E"])
        est = [obs.step(**kw) for _ in range(30)]
        out[name] = (np.array(est), obs.S.copy())
    for name in ("f32", "list", "strided"):
        np.testing.assert_array_equal(out[name][0], out["f64"][0], err_msg=name)
        np.testing.assert_array_equal(out[name][1], out["f64"][1], err_msg=name)
    np.testing.assert_array_equal(out["int"][1], out["int_as_f64"][1])
    assert np.abs(out["f64"][0]).max() > 0.1  # the inputs did act


def test_kernel_called_from_compiled_code_with_offsets_is_the_block():
    """The fused cycle calls kernel.observer_step with its own buffers and offsets."""
    from numba import njit

    from odv.estimation import kernel

    @njit
    def run(P, S, F, fo, A, ao, v, w, n):
        for _ in range(n):
            kernel.observer_step(P, S, F, fo, A, ao, v[0], v[1], v[2], w[0], w[1], w[2])

    a, b = HandlingWrenchObserver(P, DT), HandlingWrenchObserver(P, DT)
    F = np.r_[np.full(2, 9.0), GOOD["F_m_E"]]
    A = np.r_[np.full(5, 9.0), so3_exp([0.2, -0.4, 1.0]).ravel(), 9.0]
    run(a.P, a.S, F, 2, A, 5, GOOD["v_OE_O"], GOOD["w_OE_O"], 40)
    for _ in range(40):
        est = b.step(F[2:8], A[5:14].reshape(3, 3), GOOD["v_OE_O"], GOOD["w_OE_O"])
    np.testing.assert_array_equal(a.S, b.S)
    np.testing.assert_array_equal(a.S[kernel.S_FHAT:kernel.S_FHAT + 6], est)
    np.testing.assert_array_equal(a.S[kernel.S_R_OB:kernel.S_R_OB + 9], b.R_OB.ravel())


@pytest.mark.parametrize("value", [np.nan, 1e308, 1e6])
@pytest.mark.parametrize("arg", range(4))
def test_a_sample_that_is_not_finite_or_absurd_is_refused_and_the_state_kept(arg, value):
    """A NaN in one sample made every later estimate NaN (the filter state held it); a
    finite glitch (w = 1e308 rad/s) overflowed it the same way."""
    obs = HandlingWrenchObserver(ObserverParams(), DT)
    obs.reset(np.eye(3), np.zeros(3), np.zeros(3), np.zeros(6))
    good = [np.zeros(6), np.eye(3), np.zeros(3), np.zeros(3)]
    first = obs.step(*good)
    bad = [a.copy() for a in good]
    bad[arg].flat[1] = value
    with pytest.raises(ParameterError) as err:
        obs.step(*bad)
    assert err.value.key == ("F_m_E", "R_OE", "v_OE_O", "w_OE_O")[arg]
    assert np.isfinite(obs.step(*good)).all() and np.isfinite(first).all()


@pytest.mark.parametrize("name, R", [
    ("scaled", 1.01 * np.eye(3)),
    ("sheared", np.array([[1.0, 0.01, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])),
    ("mirrored", np.diag([1.0, 1.0, -1.0])),
    ("a rotation in degrees", so3_exp([0.0, 0.0, 30.0]) * 57.3),
])
def test_a_pose_that_is_not_a_rotation_is_refused_at_reset_and_step(name, R):
    """A mirrored R_OE has entries within [-1, 1] and rotates the weight the wrong way; a
    scaled one scales it. Either gives a wrong estimate with no sign of it, so it is refused."""
    obs = HandlingWrenchObserver(ObserverParams(), DT)
    with pytest.raises(ParameterError) as err:
        obs.reset(R, np.zeros(3), np.zeros(3), np.zeros(6))
    assert err.value.key == "R_OE"
    obs.reset(np.eye(3), np.zeros(3), np.zeros(3), np.zeros(6))
    with pytest.raises(ParameterError, match="must be a rotation"):
        obs.step(np.zeros(6), R, np.zeros(3), np.zeros(3))


def test_a_rotation_rounded_to_single_precision_is_accepted():
    """A driver's pose in float32 is a rotation to about 1e-7: it must pass."""
    R = so3_exp([0.3, -1.2, 2.5]).astype(np.float32)
    obs = HandlingWrenchObserver(ObserverParams(), DT)
    obs.reset(R, np.zeros(3), np.zeros(3), np.zeros(6))
    assert np.isfinite(obs.step(np.zeros(6), R, np.zeros(3), np.zeros(3))).all()


@pytest.mark.parametrize("value", [np.nan, np.inf, 1e308])
@pytest.mark.parametrize("arg", ["F_m_E", "v_OE_O", "w_OE_O"])
def test_a_reset_on_a_sample_that_is_not_finite_or_absurd_is_refused_and_the_state_kept(
        arg, value):
    """reset() starts the filters at the steady state of its inputs: a NaN there was taken
    into every filter state, and every estimate after it was NaN, healthy samples or not
    (step() refuses the same sample)."""
    obs = HandlingWrenchObserver(ObserverParams(), DT)
    good = {"R_OE": np.eye(3), "v_OE_O": np.zeros(3), "w_OE_O": np.zeros(3),
            "F_m_E": np.zeros(6)}
    obs.reset(**good)
    obs.step(good["F_m_E"], good["R_OE"], good["v_OE_O"], good["w_OE_O"])
    before = obs.S.copy()
    bad = {**good, arg: good[arg].copy()}
    bad[arg][1] = value
    with pytest.raises(ParameterError) as err:
        obs.reset(**bad)
    assert err.value.key == arg
    np.testing.assert_array_equal(obs.S, before)
    assert np.isfinite(obs.step(good["F_m_E"], good["R_OE"], good["v_OE_O"],
                                good["w_OE_O"])).all()


@pytest.mark.parametrize(("R", "says"), [(np.full((3, 3), 1e308), "an entry is 1e+308"),
                                         (np.full((3, 3), np.nan), "an entry is not finite"),
                                         (2.0 * np.eye(3), "off by 7")])
def test_a_pose_far_from_a_rotation_is_named_for_what_it_is(R, says):
    """1e308 entries overflow R^T R: the message says how large they are, not "not finite"."""
    obs = HandlingWrenchObserver(ObserverParams(), DT)
    with pytest.raises(ParameterError, match=re.escape(says)):
        obs.reset(R, np.zeros(3), np.zeros(3), np.zeros(6))
