"""Physics of the virtual internal model (eqs. 1-10): analytic solutions and invariants."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from odv.errors import ParameterError
from odv.spatial import R_from_euler_zyz, rot_x, rot_y, rot_z, so3_exp, so3_log
from odv.virtual import (
    VirtualModel,
    VirtualObjectParams,
    sum_wrenches_to_G,
    table3_params,
    wrench_to_G,
)
from odv.virtual.orientation import euler_error, euler_torque, quaternion_torque

DT = 0.002
LAWS = ["euler_zyz", "quaternion"]
ZERO = np.zeros(3)


def free(**kw) -> VirtualObjectParams:
    base = dict(mass=2.0, inertia_G=[0.3, 0.2, 0.15], K_P=ZERO, D_P=ZERO, K_Theta=ZERO,
                D_Theta=ZERO)
    base.update(kw)
    return VirtualObjectParams(**base)


def run(model: VirtualModel, F, n: int):
    F = np.broadcast_to(np.asarray(F, dtype=float), (n, 6))
    P, R, V, W = [model.p_OG.copy()], [model.R_OG.copy()], [model.v_OG_G.copy()], \
        [model.w_OG_G.copy()]
    for k in range(n):
        model.step(F[k])
        P.append(model.p_OG.copy())
        R.append(model.R_OG.copy())
        V.append(model.v_OG_G.copy())
        W.append(model.w_OG_G.copy())
    return np.array(P), np.array(R), np.array(V), np.array(W)


def random_rotation(rng) -> np.ndarray:
    return so3_exp(rng.uniform(-np.pi, np.pi, 3) * 0.6)


# ---------------------------------------------------------------- translational dynamics
def test_free_body_constant_force_is_a_parabola():
    m = VirtualModel(free(), DT)
    R0 = rot_z(0.7) @ rot_x(0.3)
    m.reset(R0, [1.0, 2.0, 3.0], v_OG_G=[0.5, 0.0, -0.2])
    f_G = np.array([3.0, -1.0, 2.0])
    n = 500
    P, R, _, _ = run(m, np.r_[f_G, ZERO], n)
    t = DT * np.arange(n + 1)
    v0_O = R0 @ np.array([0.5, 0.0, -0.2])
    expected = np.array([1.0, 2.0, 3.0]) + np.outer(t, v0_O) + 0.5 * np.outer(t**2, R0 @ f_G) / 2.0
    np.testing.assert_allclose(P, expected, atol=1e-12)
    np.testing.assert_allclose(R[-1], R0, atol=1e-12)


def test_constant_body_force_on_a_spinning_body_follows_the_rotating_force():
    """Force fixed along X_G while G spins about Z_G at w: the -m_d w x v term of eq. (2)."""
    mass, w, f = 2.0, 3.0, 4.0
    model = VirtualModel(free(mass=mass), DT)
    model.reset(np.eye(3), ZERO, w_OG_G=[0.0, 0.0, w])
    n = 1500
    P, _, _, _ = run(model, [f, 0, 0, 0, 0, 0], n)
    t = DT * np.arange(n + 1)
    a = f / mass
    # in O the force is f (cos wt, sin wt, 0) from rest
    x = a / w * (1.0 - np.cos(w * t)) / w
    y = a / w * (t - np.sin(w * t) / w)
    np.testing.assert_allclose(P[:, 0], x, atol=1e-9)
    np.testing.assert_allclose(P[:, 1], y, atol=1e-9)
    np.testing.assert_allclose(P[:, 2], 0.0, atol=1e-12)


def step_response(mass: float, d: float, k: float, f: float, t: np.ndarray) -> np.ndarray:
    """x(t) of m x'' + d x' + k x = f from rest (distinct roots, real or complex)."""
    s1, s2 = np.roots([mass, d, k]).astype(complex)
    x = f / k * (1.0 + (s2 * np.exp(s1 * t) - s1 * np.exp(s2 * t)) / (s1 - s2))
    return x.real


@pytest.mark.parametrize("experiment", ["E1", "E2"])
@pytest.mark.parametrize("axes", ["G", "C"])
def test_each_translational_axis_is_a_mass_spring_damper(experiment, axes):
    p = table3_params(experiment, compliance_axes=axes)
    n = 2500 if experiment == "E2" else 2000
    t = DT * np.arange(n + 1)
    for i in range(3):
        model = VirtualModel(p, DT)
        F = np.zeros(6)
        F[i] = 50.0
        P, R, _, _ = run(model, F, n)
        k, d = p.K_P[i, i], p.D_P[i, i]
        expected = step_response(p.mass, d, k, 50.0, t)
        scale = np.abs(expected).max()
        assert np.abs(P[:, i] - expected).max() < 1e-6 * scale, (i, experiment)
        others = [j for j in range(3) if j != i]
        assert np.abs(P[:, others]).max() < 1e-12
        np.testing.assert_allclose(R[-1], np.eye(3), atol=1e-12)


def test_underdamped_axis_oscillates_at_the_damped_natural_frequency():
    p = VirtualObjectParams(mass=3.0, K_P=[300.0, 300.0, 300.0], D_P=[6.0, 6.0, 6.0])
    t = DT * np.arange(3001)
    P, _, _, _ = run(VirtualModel(p, DT), [0, 30.0, 0, 0, 0, 0], 3000)
    np.testing.assert_allclose(P[:, 1], step_response(3.0, 6.0, 300.0, 30.0, t), atol=1e-7)


# ---------------------------------------------------------------- rotational dynamics
def test_torque_free_asymmetric_body_conserves_energy_and_angular_momentum():
    model = VirtualModel(free(inertia_G=[0.3, 0.2, 0.12]), DT)
    model.reset(random_rotation(np.random.default_rng(1)), ZERO, w_OG_G=[1.0, -2.0, 3.0])
    E0, L0 = model.kinetic_energy(), model.angular_momentum_O().copy()
    Es, Ls = [], []
    for _ in range(5000):
        model.step(np.zeros(6))
        Es.append(model.kinetic_energy())
        Ls.append(model.angular_momentum_O().copy())
    assert np.abs(np.array(Es) - E0).max() < 1e-6 * E0
    assert np.abs(np.array(Ls) - L0).max() < 1e-6 * np.linalg.norm(L0)
    assert np.isclose(np.linalg.det(model.R_OG), 1.0, atol=1e-12)


@pytest.mark.parametrize(("axis", "flips"), [(0, False), (1, True), (2, False)])
def test_intermediate_axis_instability(axis, flips):
    """Spin about the middle principal axis (I = 0.2) flips over; about 0.3 or 0.12 it does not."""
    model = VirtualModel(free(inertia_G=[0.3, 0.2, 0.12]), DT)
    w0 = np.full(3, 1e-3)
    w0[axis] = 5.0
    model.reset(np.eye(3), ZERO, w_OG_G=w0)
    _, _, _, W = run(model, np.zeros(6), 4000)
    if flips:
        assert W[:, axis].min() < -4.0  # the spin reverses in the body
    else:
        assert W[:, axis].min() > 4.9
        assert np.abs(np.delete(W, axis, axis=1)).max() < 0.05


@pytest.mark.parametrize("law", LAWS)
def test_full_turn_never_hits_a_singularity(law):
    """A full turn about Y_C passes the Euler law's singular set (dtheta = 0, pi) twice."""
    rng = np.random.default_rng(4)
    for axis in [np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0]), rng.normal(size=3)]:
        axis = axis / np.linalg.norm(axis)
        p = VirtualObjectParams(mass=1.0, inertia_G=[0.1, 0.1, 0.1], K_Theta=[0.5, 0.8, 1.0],
                                D_Theta=[0.01, 0.03, 0.02], orientation_law=law)
        model = VirtualModel(p, DT)
        # spin fast enough to make more than a full turn against the weak spring
        model.reset(np.eye(3), ZERO, w_OG_G=12.0 * axis)
        angles = []
        for _ in range(1000):
            model.step(np.zeros(6))
            assert np.all(np.isfinite(model.w_OG_G)) and np.all(np.isfinite(model.R_OG))
            angles.append(np.linalg.norm(so3_log(model.R_OG)))
        assert max(angles) > 3.1  # it went round through pi
        assert np.abs(model.R_OG.T @ model.R_OG - np.eye(3)).max() < 1e-12
        if law == "quaternion":
            assert model.singular_count == 0
        elif abs(axis[1]) == 1.0:
            assert model.singular_count > 0


def test_full_turn_kinematics_closes():
    """Torque-free spin about a principal axis: after 2 pi / w, R returns to the start."""
    w = 2.0 * np.pi  # one turn per second = 500 steps
    model = VirtualModel(free(), DT)
    R0 = rot_x(0.4) @ rot_y(-0.3)
    model.reset(R0, ZERO, w_OG_G=[0.0, w, 0.0])
    for _ in range(500):
        model.step(np.zeros(6))
    assert np.linalg.norm(so3_log(R0.T @ model.R_OG)) < 1e-9


# ---------------------------------------------------------------- energy
@settings(max_examples=12, deadline=None)
@given(seed=st.integers(0, 10_000), axes=st.sampled_from(["C", "G"]))
def test_with_damping_and_no_input_energy_never_increases(seed, axes):
    """Quaternion law, eq. (7) springs (or isotropic eq. 2) and gravity: a dissipative system."""
    rng = np.random.default_rng(seed)
    K_P = rng.uniform(10.0, 500.0, 3) if axes == "C" else np.full(3, rng.uniform(10.0, 500.0))
    p = VirtualObjectParams(
        mass=rng.uniform(0.5, 20.0), inertia_G=rng.uniform(0.05, 0.1, 3), K_P=K_P,
        D_P=rng.uniform(0.5, 20.0, 3), K_Theta=rng.uniform(1.0, 20.0, 3),
        D_Theta=rng.uniform(0.05, 1.0, 3), gravity_v=rng.normal(size=3) * 5.0,
        compliance_axes=axes, orientation_law="quaternion", R_OC=random_rotation(rng),
        p_OC=rng.normal(size=3),
    )
    model = VirtualModel(p, DT)
    model.reset(random_rotation(rng), rng.normal(size=3) * 0.3, rng.normal(size=3),
                rng.normal(size=3) * 3.0)
    E = [model.energy()]
    for _ in range(600):
        model.step(np.zeros(6))
        E.append(model.energy())
    dE = np.diff(E)
    assert dE.max() <= 1e-9 * max(1.0, abs(E[0]))
    assert E[-1] < E[0]


# ---------------------------------------------------------------- eq. (2) vs (7), eq. (3)
@pytest.mark.parametrize("law", LAWS)
def test_eq2_and_eq7_agree_when_G_and_C_are_aligned(law):
    rng = np.random.default_rng(7)
    R_OC = random_rotation(rng)
    kw = dict(mass=5.0, K_P=[[300.0, 20.0, 0.0], [20.0, 100.0, 5.0], [0.0, 5.0, 50.0]],
              D_P=[30.0, 10.0, 5.0], R_OC=R_OC, p_OC=[0.1, 0.2, 0.3], orientation_law=law)
    models = [VirtualModel(VirtualObjectParams(compliance_axes=a, **kw), DT) for a in "GC"]
    for m in models:
        m.reset(R_OC, [0.3, -0.2, 0.5], v_OG_G=[0.1, 0.2, -0.4])
    # no torque and G starts aligned with C at rest: G stays aligned, so (2) and (7) coincide
    F = [1.0, -2.0, 0.5, 0, 0, 0]
    runs = [run(m, F, 500) for m in models]
    np.testing.assert_allclose(runs[0][0], runs[1][0], atol=1e-13)
    np.testing.assert_allclose(runs[0][1], np.broadcast_to(R_OC, runs[0][1].shape), atol=1e-12)
    # and they differ once G is rotated away from C
    for m in models:
        m.reset(rot_z(0.5) @ R_OC, [0.3, -0.2, 0.5])
    runs = [run(m, F, 50) for m in models]
    assert np.abs(runs[0][0] - runs[1][0]).max() > 1e-4


@given(st.floats(-np.pi, np.pi), st.floats(-1.4, 1.4), st.floats(-np.pi, np.pi))
def test_orientation_error_is_zero_when_G_equals_C(a, b, c):
    R_OC = R_from_euler_zyz(a, b, c)
    phi, s = euler_error(R_OC.T @ R_OC)
    np.testing.assert_allclose(phi, 0.0, atol=1e-12)
    assert s == pytest.approx(1.0)  # S makes G = C maximally far from the ZYZ singularity
    for law in LAWS:
        model = VirtualModel(table3_params("E1", orientation_law=law, R_OC=R_OC,
                                           p_OC=[a, b, c]), DT)
        model.step(np.zeros(6))
        assert np.abs(model.dw_OG_G).max() < 1e-9 and np.abs(model.dv_OG_G).max() < 1e-9
        np.testing.assert_allclose(model.R_OG, R_OC, atol=1e-12)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 10_000))
def test_euler_and_quaternion_laws_agree_to_first_order_near_G_eq_C(seed):
    rng = np.random.default_rng(seed)
    K = np.diag(rng.uniform(1.0, 500.0, 3))
    D = np.diag(rng.uniform(0.1, 30.0, 3))
    eps = 1e-4
    delta = rng.normal(size=3) * eps  # rotation vector of G relative to C, in C
    w_rel = rng.normal(size=3) * eps
    R_CG = so3_exp(delta)
    q = np.r_[np.cos(np.linalg.norm(delta) / 2), np.sinc(np.linalg.norm(delta) / 2 / np.pi)
              * delta / 2]
    tau_e, _ = euler_torque(R_CG, w_rel, K, D, 0.05)
    tau_q = quaternion_torque(q, R_CG.T, w_rel, K, D)
    linear = -K @ delta - D @ w_rel  # the common first-order law about C's axes
    scale = np.linalg.norm(linear)
    assert np.linalg.norm(tau_e - linear) < 1e-3 * scale
    assert np.linalg.norm(tau_q - linear) < 1e-3 * scale


def test_euler_law_is_selective_about_C_axes():
    """K_Theta's entries (dphi, dtheta, dpsi) act about X_C, Y_C, Z_C at small errors."""
    K = np.diag([1.0, 10.0, 100.0])
    for i in range(3):
        delta = np.zeros(3)
        delta[i] = 1e-5
        tau, _ = euler_torque(so3_exp(delta), ZERO, K, np.zeros((3, 3)), 0.05)
        np.testing.assert_allclose(tau, -K[i, i] * delta, rtol=1e-4, atol=1e-12)


def test_euler_law_near_singularity_stays_finite_and_is_flagged():
    """G tilted by 90 deg about Y_C: dtheta = 0, where eq. (6) divides by zero."""
    p = VirtualObjectParams(mass=1.0, inertia_G=[0.1, 0.1, 0.1], K_Theta=[5.0, 5.0, 5.0],
                            D_Theta=[0.1, 0.5, 1.0])
    model = VirtualModel(p, DT)
    model.reset(rot_y(np.pi / 2), ZERO, w_OG_G=[0.3, 0.0, 0.2])
    _, s = euler_error(model.R_OG)
    assert s < 1e-12
    model.step(np.zeros(6))
    assert model.singular and model.singular_count == 1
    for _ in range(200):
        model.step(np.zeros(6))
    assert np.all(np.isfinite(model.w_OG_G))
    assert np.abs(model.w_OG_G).max() < 10.0


# ---------------------------------------------------------------- gravity, C motion, frames
@pytest.mark.parametrize("law", LAWS)
def test_virtual_gravity_pulls_along_g_v_and_nothing_else(law):
    g_v = np.array([1.0, -2.0, 0.5])
    model = VirtualModel(free(gravity_v=g_v, orientation_law=law), DT)
    R0 = rot_x(0.3) @ rot_z(1.0)
    model.reset(R0, ZERO)
    model.step(np.zeros(6))
    a_O = model.R_OG @ model.a_OG_G
    np.testing.assert_allclose(a_O, g_v, atol=1e-12)
    np.testing.assert_allclose(model.dw_OG_G, 0.0, atol=1e-12)
    t = DT * 400
    for _ in range(399):
        model.step(np.zeros(6))
    np.testing.assert_allclose(model.p_OG, 0.5 * g_v * t**2, rtol=1e-10)
    np.testing.assert_allclose(model.R_OG, R0, atol=1e-12)
    # with springs about C the equilibrium is shifted by m g_v / k along g_v
    p = table3_params("E2", gravity_v=g_v, orientation_law=law)
    model = VirtualModel(p, DT)
    for _ in range(3000):
        model.step(np.zeros(6))
    np.testing.assert_allclose(model.p_OG, p.mass * g_v / 8000.0, rtol=1e-6)
    np.testing.assert_allclose(model.R_OG, np.eye(3), atol=1e-12)


@pytest.mark.parametrize("law", LAWS)
def test_object_moving_with_the_compliance_centre_stays_with_it(law):
    """C translating and rotating at a constant twist; G starts on C with C's twist.

    The inertia is isotropic: an asymmetric body needs a torque w x I w to keep spinning about
    a fixed non-principal axis, which the spring would supply only after a deflection."""
    v_C = np.array([0.2, -0.1, 0.05])
    w_C = np.array([0.3, 0.5, -0.8])
    R_OC0 = rot_z(0.2)
    p = table3_params("E1", orientation_law=law, R_OC=R_OC0, inertia_G=[0.1, 0.1, 0.1])
    model = VirtualModel(p, DT)
    model.reset(R_OC0, ZERO, v_OG_G=R_OC0.T @ v_C, w_OG_G=R_OC0.T @ w_C)
    model.set_compliance_centre(R_OC0, ZERO, v_C, w_C)
    for _ in range(1000):
        model.step(np.zeros(6))
    t = 1000 * DT
    np.testing.assert_allclose(model.p_OG, v_C * t, atol=1e-10)
    np.testing.assert_allclose(model.R_OG, so3_exp(w_C * t) @ R_OC0, atol=1e-9)
    np.testing.assert_allclose(model.p_OC, v_C * t, atol=1e-12)
    np.testing.assert_allclose(model.R_OC, model.R_OG, atol=1e-9)


@pytest.mark.parametrize("law", LAWS)
def test_rotating_the_whole_scene_rotates_the_motion(law):
    rng = np.random.default_rng(11)
    Q = random_rotation(rng)
    R_OC, p_OC = random_rotation(rng), rng.normal(size=3)
    R0, p0 = random_rotation(rng) @ R_OC, rng.normal(size=3) * 0.05
    g = rng.normal(size=3)
    kw = dict(K_P=[800.0, 300.0, 20.0], D_P=[80.0, 40.0, 10.0], K_Theta=[5.0, 9.0, 3.0],
              D_Theta=[0.5, 1.0, 0.2], orientation_law=law)
    a = VirtualModel(table3_params("E1", R_OC=R_OC, p_OC=p_OC, gravity_v=g, **kw), DT)
    b = VirtualModel(table3_params("E1", R_OC=Q @ R_OC, p_OC=Q @ p_OC, gravity_v=Q @ g, **kw),
                     DT)
    v0, w0 = rng.normal(size=3), rng.normal(size=3)
    a.reset(R0, p0, v0, w0)
    b.reset(Q @ R0, Q @ p0, v0, w0)
    F = np.array([2.0, -1.0, 3.0, 0.1, 0.3, -0.2])  # body-frame wrench: same in both scenes
    for _ in range(500):
        a.step(F)
        b.step(F)
    np.testing.assert_allclose(b.p_OG, Q @ a.p_OG, atol=1e-10)
    np.testing.assert_allclose(b.R_OG, Q @ a.R_OG, atol=1e-10)
    np.testing.assert_allclose(b.w_OG_G, a.w_OG_G, atol=1e-9)


# ---------------------------------------------------------------- wrench input, points
def test_wrench_to_G_and_handling_points():
    rng = np.random.default_rng(3)
    R_GX, r = random_rotation(rng), rng.normal(size=3)
    F_X = rng.normal(size=6)
    F_G = wrench_to_G(F_X, R_GX, r)
    f_G = R_GX @ F_X[:3]
    np.testing.assert_allclose(F_G[:3], f_G)
    np.testing.assert_allclose(F_G[3:], R_GX @ F_X[3:] + np.cross(r, f_G))  # eq. (1)
    # a pure couple: equal and opposite forces at +-r
    couple = sum_wrenches_to_G([([1.0, 0, 0, 0, 0, 0], np.eye(3), [0, 0.5, 0]),
                                ([-1.0, 0, 0, 0, 0, 0], np.eye(3), [0, -0.5, 0])])
    np.testing.assert_allclose(couple, [0, 0, 0, 0, 0, -1.0])
    pts = [[0.0, 0.15, 0.0], [0.1, 0.0, -0.05]]
    p = table3_params("E2", handling_points_G=pts)
    a, b = VirtualModel(p, DT), VirtualModel(p, DT)
    W = rng.normal(size=(2, 6))
    a.step_at_points(W)
    b.step(sum_wrenches_to_G([(W[i], np.eye(3), pts[i]) for i in range(2)]))
    np.testing.assert_allclose(a.w_OG_G, b.w_OG_G, atol=1e-15)
    with pytest.raises(ParameterError):
        a.step_at_points(W[:1])


def test_point_state_matches_finite_differences():
    h = 1e-4  # a short sample time so that central differences are accurate to ~1e-6
    model = VirtualModel(table3_params("E2"), h)
    model.reset(rot_x(0.2), ZERO, [0.1, 0.2, 0.0], [0.5, -1.0, 2.0])
    r = np.array([0.0, 0.15, 0.05])
    F = np.array([5.0, 0.0, -3.0, 0.2, 0.0, 0.1])
    states = []
    for _ in range(3):
        model.step(F)
        states.append(model.point_state(r, R_GX=rot_z(0.3)))
    s0, s1, s2 = states
    v_fd = (s2.p_OX - s0.p_OX) / (2 * h)
    a_fd = (s2.v_OX_O - s0.v_OX_O) / (2 * h)
    dw_fd = (s2.w_OX_O - s0.w_OX_O) / (2 * h)
    np.testing.assert_allclose(s1.v_OX_O, v_fd, atol=1e-5 * np.abs(v_fd).max())
    np.testing.assert_allclose(s1.a_OX_O, a_fd, atol=1e-5 * np.abs(a_fd).max())
    np.testing.assert_allclose(s1.dw_OX_O, dw_fd, atol=1e-5 * np.abs(dw_fd).max())
    np.testing.assert_allclose(s2.R_OX, model.R_OG @ rot_z(0.3))


def test_block_rejects_bad_construction():
    with pytest.raises(ParameterError, match="dt"):
        VirtualModel(table3_params(), 0.0)
    with pytest.raises(ParameterError, match="R_OG"):
        VirtualModel(table3_params(), DT).reset(np.diag([1.0, 1.0, -1.0]))


# ---------------------------------------------------------------- the block boundary
@pytest.mark.parametrize("bad", [np.zeros(5), np.zeros(7), np.zeros((6, 1)), np.zeros((1, 6)),
                                 3.0, [[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]], "wrench"])
def test_step_rejects_a_wrong_shape_naming_the_argument(bad):
    model = VirtualModel(table3_params("E2"), DT)
    before = model.S.copy()
    with pytest.raises(ValueError, match="F_Ga_G") as err:
        model.step(bad)
    if not isinstance(bad, str):
        assert "(6,)" in str(err.value)
    np.testing.assert_array_equal(model.S, before)  # nothing was read or stepped


def test_float32_int_list_and_strided_inputs_step_exactly_like_float64():
    """Values exact in float32: the conversion at the boundary is the only difference."""
    F = np.array([3.0, -2.0, 1.0, 0.5, -0.25, 0.125])
    F_int = np.array([3, -2, 1, 1, 0, -1])
    strided = np.zeros(12)
    strided[::2] = F
    p = table3_params("E1", orientation_law="euler_zyz", gravity_v=[0.0, 0.0, -9.81])
    runs = {}
    for name, value in [("f64", F), ("f32", F.astype(np.float32)), ("list", F.tolist()),
                        ("strided", strided[::2]), ("int", F_int), ("int_as_f64", F_int * 1.0)]:
        model = VirtualModel(p, DT)
        model.reset(rot_x(0.3), [0.1, 0.0, 0.0], [0.2, 0.0, 0.1], [0.0, 1.0, 0.5])
        for _ in range(50):
            model.step(value)
        runs[name] = model.S.copy()
    for name in ("f32", "list", "strided"):
        np.testing.assert_array_equal(runs[name], runs["f64"], err_msg=name)
    np.testing.assert_array_equal(runs["int"], runs["int_as_f64"])
    assert not np.array_equal(runs["int"], runs["f64"])  # the inputs did act


def test_kernel_called_from_compiled_code_with_an_offset_is_the_block():
    """The fused cycle calls kernel.vim_step(P, S, F, fo) from its own numba code."""
    from numba import njit

    from odv.virtual import kernel

    @njit
    def run(P, S, buf, fo, n):
        for _ in range(n):
            kernel.vim_step(P, S, buf, fo)
        return kernel.vim_energy(P, S)

    p = table3_params("E2", orientation_law="quaternion", compliance_axes="C",
                      R_OC=rot_z(0.3), gravity_v=[0.0, -1.0, 0.0])
    a, b = VirtualModel(p, DT, substeps=2), VirtualModel(p, DT, substeps=2)
    for m in (a, b):
        m.reset(rot_z(0.5), [0.01, 0.02, 0.0], [0.1, 0.0, 0.0], [0.0, 0.0, 1.0])
        m.set_compliance_centre(rot_z(0.3), ZERO, [0.05, 0.0, 0.0], [0.0, 0.1, 0.2])
    buf = np.array([9.0, 9.0, 9.0, 2.0, -1.0, 0.5, 0.1, 0.0, -0.2, 9.0])
    E = run(a.P, a.S, buf, 3, 100)
    for _ in range(100):
        b.step(buf[3:9])
    np.testing.assert_array_equal(a.S, b.S)
    assert E == b.energy()
    assert a.S[kernel.S_TIME] == pytest.approx(100 * DT)
    np.testing.assert_array_equal(a.S[kernel.S_R:kernel.S_R + 9], b.R_OG.ravel())
    np.testing.assert_array_equal(a.S[kernel.S_Y:kernel.S_Y + 3], b.p_OG)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf, 1e308, -1e6])
def test_a_wrench_that_is_not_finite_or_absurd_is_refused_and_the_state_kept(bad):
    """A NaN wrench made the state NaN for good (an absurd one overflowed it)."""
    m = VirtualModel(free(), DT)
    m.reset(np.eye(3), np.zeros(3))
    F = np.zeros(6)
    F[2] = bad
    with pytest.raises(ParameterError, match="F_Ga_G: must be finite"):
        m.step(F)
    m.step(np.zeros(6))
    assert np.isfinite(m.S).all()
