"""The operator's hand: minimum-jerk intent, impedance dynamics against a fixed object."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp
from scipy.signal import find_peaks

from odv.errors import ParameterError
from odv.sim.operator import Operator, OperatorParams, min_jerk

DT = 0.0005


@settings(max_examples=30, deadline=None)
@given(st.floats(0.0, 1.0))
def test_min_jerk_profile_matches_its_polynomial_derivatives(tau):
    s, ds, dds = min_jerk(tau)
    h = 1e-6
    if h < tau < 1 - h:
        sp, sm = min_jerk(tau + h)[0], min_jerk(tau - h)[0]
        assert ds == pytest.approx((sp - sm) / (2 * h), abs=1e-6)
        dsp, dsm = min_jerk(tau + h)[1], min_jerk(tau - h)[1]
        assert dds == pytest.approx((dsp - dsm) / (2 * h), abs=1e-5)
    assert -1e-12 <= s <= 1.0 + 1e-12 and ds >= 0.0  # the polynomial, up to rounding


def test_min_jerk_boundary_conditions_and_peak_velocity():
    assert min_jerk(0.0) == (0.0, 0.0, 0.0)
    assert min_jerk(1.0) == (1.0, 0.0, 0.0)
    assert min_jerk(0.5)[0] == pytest.approx(0.5)
    # velocity and acceleration vanish at both ends (the polynomial's limits)
    for t in (1e-9, 1 - 1e-9):
        _, ds, dds = min_jerk(t)
        assert abs(ds) < 1e-6 and abs(dds) < 1e-6
    # peak velocity 1.875 D/T through the Operator's intent: D = 0.2 m over T = 0.8 s
    op = Operator(OperatorParams(waypoints=((0.8, 0.2, 0.0, 0.0),)), DT)
    op.reset([0.0, 0.0, 0.0], np.eye(3))
    ts = np.linspace(0, 1.0, 2001)
    v = np.array([op.intent(t)[1][0] for t in ts])
    assert v.max() == pytest.approx(1.875 * 0.2 / 0.8, rel=1e-6)
    assert ts[v.argmax()] == pytest.approx(0.4, abs=1e-3)
    assert op.intent(0.8)[0][0] == pytest.approx(0.2) and op.intent(5.0)[1][0] == 0.0


def _R_H(phi: float) -> np.ndarray:
    """The SCARA object's H axes at heading phi (docs/frames.md): Y_H = (c, s, 0),
    Z_H = (s, -c, 0), X_H = -Z_O."""
    c, s = math.cos(phi), math.sin(phi)
    return np.array([[0.0, c, s], [0.0, s, -c], [-1.0, 0.0, 0.0]])


def test_intent_in_the_initial_H_frame_moves_along_Z_B():
    phi = 0.7
    op = Operator(OperatorParams(waypoints=((1.0, 0.0, 0.1, 0.0),), frame="H0"), DT)
    op.reset([0.4, 0.3, 0.0], _R_H(phi))
    p, *_ = op.intent(2.0)
    np.testing.assert_allclose(p - [0.4, 0.3, 0.0], 0.1 * np.array([np.sin(phi), -np.cos(phi), 0]),
                               atol=1e-15)


def test_intent_about_a_pivot_is_a_rigid_turn():
    phi, r = 0.3, 0.15
    op = Operator(
        OperatorParams(waypoints=((1.0, 0.0, 0.0, 0.8),), frame="H0", pivot=(0.0, -r)), DT
    )
    H0 = np.array([0.5, 0.1, 0.0])
    op.reset(H0, _R_H(phi))
    C = H0 - r * np.array([np.sin(phi), -np.cos(phi), 0.0])  # H = C + l_h Z_B
    for t in np.linspace(0, 1.2, 13):
        p, v, a, R, w, wd = op.intent(t)
        d = p - C
        assert np.linalg.norm(d) == pytest.approx(r)
        assert d[2] == pytest.approx(0.0, abs=1e-15)
        # the grip turns about Z_O by the angle the grip point turned about C
        ang = math.atan2(d[1], d[0]) - math.atan2(H0[1] - C[1], H0[0] - C[0])
        R_rel = R @ _R_H(phi).T
        psi = math.atan2(R_rel[1, 0], R_rel[0, 0])
        assert (ang - psi + math.pi) % (2 * math.pi) - math.pi == pytest.approx(0, abs=1e-12)
        np.testing.assert_allclose(v, np.cross(w, d), atol=1e-12)


def _random_rotation(rng: np.random.Generator) -> np.ndarray:
    from odv.spatial import so3_exp

    return so3_exp(rng.uniform(-2, 2, 3))


@pytest.mark.parametrize("case", ["planar", "pivot", "3d", "3d-pivot"])
def test_intent_rates_are_the_derivatives_of_the_intent(case):
    from odv.spatial import so3_log

    wp = {"planar": ((0.4, 0.05, -0.02, 0.5), (1.0, 0.01, 0.03, -0.3)),
          "pivot": ((0.4, 0.0, 0.0, 0.5), (1.0, 0.0, 0.0, -0.3)),
          "3d": ((0.4, 0.05, -0.02, 0.1, 0.3, -0.4, 0.5), (1.0, 0.0, 0.03, -0.1, -0.6, 0.2, 0.1)),
          "3d-pivot": ((0.4, 0, 0, 0, 0.3, -0.4, 0.5), (1.0, 0, 0, 0, -0.6, 0.2, 0.1))}[case]
    pivot = {"pivot": (0.0, -0.15), "3d-pivot": (0.1, -0.2, 0.05)}.get(case)
    op = Operator(OperatorParams(waypoints=wp, frame="H0", pivot=pivot), DT)
    op.reset([0.5, 0.1, 0.3], _random_rotation(np.random.default_rng(1)))
    h = 1e-6
    for t in np.linspace(0.05, 1.1, 23):
        p, v, a, R, w, wd = op.intent(t)
        pp, vp, _, Rp, wp_, _ = op.intent(t + h)
        pm, vm, _, Rm, wm, _ = op.intent(t - h)
        np.testing.assert_allclose(v, (pp - pm) / (2 * h), atol=1e-7)
        np.testing.assert_allclose(a, (vp - vm) / (2 * h), atol=1e-5)
        # the angular velocity in O: R(t + h) R(t - h)^T = exp(2 h w)
        np.testing.assert_allclose(w, so3_log(Rp @ Rm.T) / (2 * h), atol=1e-7)
        np.testing.assert_allclose(wd, (wp_ - wm) / (2 * h), atol=1e-5)
        assert np.abs(R @ R.T - np.eye(3)).max() < 1e-12


def test_intent_reaches_each_waypoint_pose_in_its_frame():
    from odv.spatial import so3_exp

    R0 = _random_rotation(np.random.default_rng(2))
    p0 = np.array([0.3, -0.2, 0.5])
    rows = ((0.5, 0.1, 0.0, -0.05, 0.0, 0.0, 1.2), (1.2, 0.0, 0.2, 0.0, 1.0, 0.5, 0.0))
    for frame, A in (("O", np.eye(3)), ("H0", R0)):
        op = Operator(OperatorParams(waypoints=rows, frame=frame), DT)
        op.reset(p0, R0)
        for t, *d_r in rows:
            p, v, _, R, w, _ = op.intent(t)
            np.testing.assert_allclose(p, p0 + A @ d_r[:3], atol=1e-14)
            np.testing.assert_allclose(R, so3_exp(A @ d_r[3:]) @ R0, atol=1e-13)
            assert np.linalg.norm(v) < 1e-12 and np.linalg.norm(w) < 1e-12


def _ringdown_params(**kw) -> OperatorParams:
    return OperatorParams(waypoints=((0.01, 0.05, 0.0, 0.2),), **kw)


def _hold(op: Operator, n: int, R: np.ndarray | None = None) -> np.ndarray:
    """The grip wrench over n steps against an object held fixed at the reset pose."""
    pH, RH, z = op.p_h.copy(), op.R_Oh if R is None else R, np.zeros(3)
    return np.array([op.step(pH, RH, z, z).copy() for _ in range(n)])


def test_against_a_fixed_object_the_hand_rings_at_the_impedance_frequency():
    P = _ringdown_params()
    op = Operator(P, DT)
    op.reset(np.zeros(3), np.eye(3))
    n = int(1.0 / DT)
    F = _hold(op, n)
    t = np.arange(n) * DT
    K = P.arm_stiffness + P.grip_stiffness
    wn = math.sqrt(K / P.hand_mass)
    zeta = (P.arm_damping + P.grip_damping) / (2 * math.sqrt(K * P.hand_mass))
    # static: arm and grip springs in series pull the object with K_a K_g/(K_a+K_g) * D
    f_ss = P.arm_stiffness * P.grip_stiffness / K * 0.05
    assert F[-1, 0] == pytest.approx(f_ss, rel=1e-6)
    # ringdown after the 10 ms move: period and logarithmic decrement of f - f_ss
    e = F[t > 0.02, 0] - f_ss
    pk, _ = find_peaks(np.abs(e))
    pk = pk[np.abs(e[pk]) > 1e-3 * np.abs(e).max()][:6]
    half_period = np.diff(pk).mean() * DT
    wd = math.pi / half_period
    delta = math.log(abs(e[pk[0]]) / abs(e[pk[2]]))  # one full period
    zeta_m = delta / math.sqrt(4 * math.pi**2 + delta**2)
    assert wd == pytest.approx(wn * math.sqrt(1 - zeta**2), rel=0.02)
    assert zeta_m == pytest.approx(zeta, rel=0.03)
    # the same for the yaw axis (wrist + grip torsion)
    kt = P.wrist_stiffness + P.grip_torsional_stiffness
    n_ss = P.wrist_stiffness * P.grip_torsional_stiffness / kt * 0.2
    assert F[-1, 5] == pytest.approx(n_ss, rel=1e-6)


def test_static_grip_in_3d_is_the_series_springs_about_any_axis():
    """A turn about a tilted axis: arm and grip torsion springs in series, about that axis."""
    P = OperatorParams(waypoints=((0.05, 0.0, 0.0, 0.0, 0.12, -0.2, 0.1),))
    R0 = _random_rotation(np.random.default_rng(3))
    op = Operator(P, DT)
    op.reset(np.array([0.1, 0.2, 0.3]), R0)
    F = _hold(op, int(3.0 / DT), R0)
    kt = P.wrist_stiffness * P.grip_torsional_stiffness / (
        P.wrist_stiffness + P.grip_torsional_stiffness)
    # the hand settles between the intent and the object, turned about the same axis
    np.testing.assert_allclose(F[-1, 3:], kt * np.array([0.12, -0.2, 0.1]), rtol=2e-3)
    np.testing.assert_allclose(F[-1, :3], 0.0, atol=1e-9)


def test_hand_trajectory_equals_an_independent_ode_solution():
    P = OperatorParams(waypoints=((0.3, 0.04, -0.02, 0.1), (0.6, 0.0, 0.03, -0.1)))
    op = Operator(P, DT)
    op.reset(np.zeros(3), np.eye(3))
    n = int(0.8 / DT)
    F = _hold(op, n)

    def rhs(t, y):
        p_i, v_i, _, R_i, w_i, _ = op.intent(t)
        psi_i = math.atan2(R_i[1, 0], R_i[0, 0])
        x, v, psi, r = y[0:2], y[2:4], y[4], y[5]
        fg = P.grip_stiffness * x + P.grip_damping * v
        a = (P.arm_stiffness * (p_i[:2] - x) + P.arm_damping * (v_i[:2] - v) - fg) / P.hand_mass
        ng = P.grip_torsional_stiffness * psi + P.grip_torsional_damping * r
        al = P.wrist_stiffness * (psi_i - psi) + P.wrist_damping * (w_i[2] - r) - ng
        return [*v, *a, r, al / P.hand_inertia]

    t = np.arange(n) * DT
    sol = solve_ivp(rhs, (0, t[-1]), np.zeros(6), t_eval=t, rtol=1e-9, atol=1e-12, max_step=1e-3)
    f_ref = P.grip_stiffness * sol.y[0] + P.grip_damping * sol.y[2]
    n_ref = P.grip_torsional_stiffness * sol.y[4] + P.grip_torsional_damping * sol.y[5]
    assert np.abs(F[:, 0] - f_ref).max() < 0.02 * np.abs(f_ref).max()
    assert np.abs(F[:, 5] - n_ref).max() < 0.03 * np.abs(n_ref).max()
    np.testing.assert_allclose(F[:, [2, 3, 4]], 0.0, atol=1e-12)  # planar: nothing else


def test_operator_moves_the_object_on_the_robot():
    """Unpowered robot: the hand's pull along Z_B drags H along Z_B (it feels the object)."""
    from odv.sim.plant import Plant

    p = Plant()
    op = Operator(OperatorParams(waypoints=((1.0, 0.0, 0.08, 0.0),), frame="H0"), p.physics_dt)
    p.set_operator(op)
    R0, H0 = p.pose_OH()
    p.set_torque(np.zeros(3))
    p.step(int(2.0 / p.physics_dt))
    _, H1 = p.pose_OH()
    d_H = R0.T @ (H1 - H0)  # in the initial H axes
    assert 0.04 < d_H[2] < 0.09
    assert np.linalg.norm(p.operator_wrench_O()) < 5.0  # little force once it has followed
    assert not p.has_warnings()


@pytest.mark.parametrize(
    "kw,key",
    [
        ({"hand_mass": 0.0}, "hand_mass"),
        ({"arm_damping": -1.0}, "arm_damping"),
        ({"frame": "B"}, "frame"),
        ({"waypoints": ((1.0, 0, 0, 0), (0.5, 0, 0, 0))}, "waypoints"),
        ({"waypoints": ((0.0, 0, 0, 0),)}, "waypoints"),
        ({"waypoints": ((1.0, 0.1, 0, 0),), "pivot": (0.0, -0.15)}, "waypoints"),
        ({"pivot": (0.0, 0.0)}, "pivot"),
        ({"pivot": (0.0, 0.1, 0.2, 0.3)}, "pivot"),
        ({"waypoints": ((1.0, 0, 0, 0), (2.0, 0, 0, 0, 0, 0, 0))}, "waypoints"),
        ({"waypoints": ((1.0, 0, 0, 0, 0, 0),)}, "waypoints"),
        ({"waypoints": ((1.0, 0, 0, 0, 0, 0, 3.0),)}, "waypoints"),  # a move of 0.95 pi
    ],
)
def test_bad_operator_params_name_the_field(kw, key):
    with pytest.raises(ParameterError) as err:
        OperatorParams(**kw)
    assert err.value.key == key


@pytest.mark.parametrize(("args", "name"), [
    ((np.zeros(2), np.eye(3), np.zeros(3), np.zeros(3)), "p_OH"),
    ((np.zeros(3), np.eye(2), np.zeros(3), np.zeros(3)), "R_OH"),
    ((np.zeros(3), np.zeros(8), np.zeros(3), np.zeros(3)), "R_OH"),
    ((np.zeros(3), np.eye(3), np.zeros(2), np.zeros(3)), "v_OH_O"),
    ((np.zeros(3), np.eye(3), np.zeros(3), np.zeros(4)), "w_OH_O"),
    (("a", np.eye(3), np.zeros(3), np.zeros(3)), "p_OH"),
])
def test_a_pose_or_twist_of_the_wrong_shape_is_refused_before_the_kernels_read_it(args, name):
    op = Operator(OperatorParams(waypoints=((0.8, 0.2, 0.0, 0.0),)), DT)
    op.reset(np.zeros(3), np.eye(3))
    for call in (op.wrench, op.step):
        with pytest.raises(ValueError, match=name):
            call(*args)


def test_the_pose_may_be_a_row_major_9_vector_and_read_only():
    a = Operator(OperatorParams(waypoints=((0.8, 0.2, 0.0, 0.0),)), DT)
    b = Operator(OperatorParams(waypoints=((0.8, 0.2, 0.0, 0.0),)), DT)
    for op in (a, b):
        op.reset(np.zeros(3), np.eye(3))
    p, R = np.array([0.01, -0.02, 0.03]), _R_H(0.1)
    p.setflags(write=False)
    np.testing.assert_array_equal(a.step(p, R.ravel(), np.zeros(3), np.zeros(3)),
                                  b.step(p.copy(), R, np.zeros(3), np.zeros(3)))
