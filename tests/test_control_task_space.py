"""The task-space model-following controller (odv.control.task_space) on the planar SCARA,
the 6-joint UR5e-class arm and the redundant 7-joint Panda-class arm, against analytic error
dynamics and MuJoCo as the plant."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from odv.control.task_space import ControllerParams, ModelFollowingController
from odv.errors import ParameterError
from odv.robot.model import RobotModel, model_path

SCARA = RobotModel("scara")
PANDA = RobotModel("panda")
UR5E = RobotModel("ur5e")
ROBOTS = {"scara": SCARA, "panda": PANDA, "ur5e": UR5E}
Q_HOME = {"scara": np.array([0.0, 1.2, 0.9]),
          "panda": PANDA.model.key("home").qpos[PANDA.qadr].copy(),
          "ur5e": UR5E.model.key("home").qpos[UR5E.qadr].copy()}


def _exact_plant(name: str, h: float):
    """MuJoCo's model of the robot with no passive forces: the controller's model is exact."""
    m = mujoco.MjModel.from_xml_path(model_path(name))
    m.opt.timestep = h
    m.opt.integrator = mujoco.mjtIntegrator.mjINT_RK4
    m.dof_damping[:] = 0.0
    m.dof_frictionloss[:] = 0.0
    return m, mujoco.MjData(m)


def _controller(robot, dt, **kw):
    basis = robot.rendered_basis(Q_HOME["scara"]) if robot is SCARA else None
    c = ModelFollowingController(ControllerParams(friction_feedforward=False, **kw), robot, dt,
                                 basis)
    return c


def test_task_error_decays_as_the_designed_second_order_system():
    """A step of E's reference from rest: with an exact model each task coordinate's error
    obeys e'' + 2 zeta w_n e' + w_n^2 e = 0, i.e. e(t) = e0 (1 + w_n t) exp(-w_n t) for
    zeta = 1 (sampled at 1 kHz, w_n dt = 0.06: agreement to a few percent of e0)."""
    dt, sub = 0.001, 10
    m, d = _exact_plant("scara", dt / sub)
    q0 = Q_HOME["scara"]
    d.qpos[:] = q0
    mujoco.mj_forward(m, d)
    c = _controller(SCARA, dt, bandwidth_hz=10.0)
    c.reset(q0)
    s0 = SCARA.evaluate(q0)
    e0 = np.array([0.004, -0.003, 0.0, 0.0, 0.0, 0.02])  # x, y (m), heading (rad)
    ang = e0[5]
    Rz = np.array([[math.cos(ang), -math.sin(ang), 0], [math.sin(ang), math.cos(ang), 0],
                   [0, 0, 1]])
    p_ref, R_ref = s0.p_OE + e0[:3], Rz @ s0.R_OE
    wn = 2 * math.pi * 10.0
    worst = 0.0
    for k in range(300):
        d.ctrl[:] = c.step(d.qpos.copy(), d.qvel.copy(), p_ref, R_ref, np.zeros(6), np.zeros(6))
        for _ in range(sub):
            mujoco.mj_step(m, d)
        t = (k + 1) * dt
        s = SCARA.evaluate(d.qpos.copy())
        ang_err = math.atan2(R_ref[1, 0], R_ref[0, 0]) - math.atan2(s.R_OE[1, 0], s.R_OE[0, 0])
        e = np.array([*(p_ref - s.p_OE)[:2], ang_err])
        expect = np.array([e0[0], e0[1], e0[5]]) * (1 + wn * t) * math.exp(-wn * t)
        worst = max(worst, float(np.max(np.abs(e - expect) / np.abs(e0[[0, 1, 5]]))))
    assert worst < 0.08
    assert d.warning.number.sum() == 0


@pytest.mark.parametrize("name", ["scara", "panda", "ur5e"])
def test_exact_model_tracks_a_fast_circle(name):
    """E on a 5 cm circle at 1 Hz (0.3 m/s, 2 m/s^2) while turning: with an exact model the
    feed-forward (A_ref - J_dot qd) leaves only the sampling error, well under 0.1 mm."""
    robot = ROBOTS[name]
    dt, sub = 0.001, 4
    m, d = _exact_plant(name, dt / sub)
    q0 = Q_HOME[name]
    d.qpos[:] = q0
    mujoco.mj_forward(m, d)
    c = _controller(robot, dt)
    c.reset(q0)
    s0 = robot.evaluate(q0)
    w, A, turn = 2 * math.pi, 0.05, 0.2

    def ref(t):
        s, co = math.sin(w * t), math.cos(w * t)
        p = s0.p_OE + A * np.array([s, 1 - co, 0.0])
        ang = turn * s
        R = np.array([[math.cos(ang), -math.sin(ang), 0], [math.sin(ang), math.cos(ang), 0],
                      [0, 0, 1]]) @ s0.R_OE
        V = np.array([A * w * co, A * w * s, 0, 0, 0, turn * w * co])
        Acc = np.array([-A * w * w * s, A * w * w * co, 0, 0, 0, -turn * w * w * s])
        return p, R, V, Acc

    errs = []
    for k in range(2000):
        t = k * dt
        d.ctrl[:] = c.step(d.qpos.copy(), d.qvel.copy(), *ref(t))
        for _ in range(sub):
            mujoco.mj_step(m, d)
        if t > 1.0:
            errs.append(np.linalg.norm(robot.evaluate(d.qpos.copy()).p_OE - ref(t + dt)[0]))
    assert max(errs) < 1e-4
    assert d.warning.number.sum() == 0


def test_redundant_arm_returns_to_its_posture_without_moving_E():
    """Panda holding E still while its elbow starts away from the posture: the null-space
    impedance brings the joints back, E's pose stays (task and null space decoupled)."""
    dt, sub = 0.001, 4
    m, d = _exact_plant("panda", dt / sub)
    q_post = Q_HOME["panda"]
    c = _controller(PANDA, dt, null_bandwidth_hz=2.0)
    c.reset(q_post)
    s0 = PANDA.evaluate(q_post)
    _, _, Vt = np.linalg.svd(s0.J_OE_O)
    null = Vt[-1]  # the self-motion direction at the posture
    q = q_post + 0.15 * null
    d.qpos[:] = q
    mujoco.mj_forward(m, d)
    s_start = PANDA.evaluate(q)
    drift = []
    for _ in range(3000):
        d.ctrl[:] = c.step(d.qpos.copy(), d.qvel.copy(), s_start.p_OE, s_start.R_OE,
                           np.zeros(6), np.zeros(6))
        for _ in range(sub):
            mujoco.mj_step(m, d)
        drift.append(np.linalg.norm(PANDA.evaluate(d.qpos.copy()).p_OE - s_start.p_OE))
    assert np.linalg.norm(d.qpos - q_post) < 0.1 * np.linalg.norm(q - q_post)
    assert max(drift) < 1e-3  # m, while the elbow swings by 0.15 rad
    assert d.warning.number.sum() == 0


def test_joint_limit_pushes_back_in_the_null_space_only():
    q = Q_HOME["panda"].copy()
    q[0] = PANDA.q_max[0] - 0.05  # inside the 0.1 rad margin
    c = _controller(PANDA, 0.001)
    c.reset(q)  # the posture is q: only the limit acts in the null space
    s = PANDA.evaluate(q)
    c.step(q, np.zeros(7), s.p_OE, s.R_OE, np.zeros(6), np.zeros(6))
    st_ = c.status()
    assert st_.limit_count == 1
    qdd = np.array(st_.qdd_cmd)
    assert qdd[0] < 0.0  # away from the upper limit
    np.testing.assert_allclose(s.J_OE_O @ qdd, 0.0, atol=1e-8 * np.abs(qdd).max())


def test_handling_force_compensation_subtracts_J_transpose_F():
    q = Q_HOME["panda"]
    s = PANDA.evaluate(q)
    F = np.array([3.0, -2.0, 5.0, 0.2, -0.1, 0.3])
    taus = []
    for hfc in (False, True):
        c = _controller(PANDA, 0.001, handling_force_compensation=hfc)
        c.reset(q)
        taus.append(c.step(q, np.zeros(7), s.p_OE, s.R_OE, np.zeros(6), np.zeros(6), F))
    np.testing.assert_allclose(taus[0] - taus[1], s.J_OE_O.T @ F, atol=1e-10)


def test_joint_disturbance_observer_finds_a_constant_external_torque():
    dt, sub = 0.001, 4
    m, d = _exact_plant("panda", dt / sub)
    q = Q_HOME["panda"]
    d.qpos[:] = q
    mujoco.mj_forward(m, d)
    tau_ext = np.array([1.0, -2.0, 0.5, 1.5, -0.3, 0.2, 0.1])
    d.qfrc_applied[:] = tau_ext
    c = _controller(PANDA, dt)
    c.reset(q)
    s = PANDA.evaluate(q)
    for _ in range(800):
        d.ctrl[:] = c.step(d.qpos.copy(), d.qvel.copy(), s.p_OE, s.R_OE, np.zeros(6),
                           np.zeros(6))
        for _ in range(sub):
            mujoco.mj_step(m, d)
    np.testing.assert_allclose(c.status().d_hat, tau_ext, rtol=0.02, atol=0.02)


finite_or_not = st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                          st.sampled_from([1e308, -1e308, 1e300, np.nan, np.inf]))


@settings(max_examples=60)
@given(q=st.lists(finite_or_not, min_size=7, max_size=7),
       qd=st.lists(finite_or_not, min_size=7, max_size=7),
       p=st.lists(finite_or_not, min_size=3, max_size=3),
       F=st.lists(finite_or_not, min_size=6, max_size=6))
def test_torque_is_finite_and_within_limits_whatever_comes_in(q, qd, p, F):
    c = ModelFollowingController(ControllerParams(handling_force_compensation=True), PANDA,
                                 0.001)
    c.reset(Q_HOME["panda"])
    s = PANDA.evaluate(Q_HOME["panda"])
    for _ in range(2):
        tau = c.step(q, qd, p, s.R_OE, np.zeros(6), np.zeros(6), F)
        assert np.all(np.isfinite(tau))
        assert np.all(np.abs(tau) <= PANDA.tau_max)


@pytest.mark.parametrize(("key", "value"), [
    ("bandwidth_hz", 1e308), ("bandwidth_hz", 0.0), ("bandwidth_hz", float("nan")),
    ("damping_ratio", -1.0), ("nan_policy", "explode"), ("handling_force_compensation", 1),
    ("singular_threshold", 1.0), ("joint_limit_margin", 5.0), ("dob_cutoff_hz", 1e9),
])
def test_absurd_parameters_are_refused_with_the_field_named(key, value):
    with pytest.raises(ParameterError, match=key):
        ControllerParams(**{key: value})


rotations = st.lists(st.floats(-1.0, 1.0), min_size=4, max_size=4).filter(
    lambda v: np.linalg.norm(v[:3]) > 0.1)  # a quaternion, and an axis for the half turns


@settings(max_examples=80)
@given(a=rotations, b=rotations, half_turn=st.booleans())
@example(a=[0.0, 1.0, 1e-12, 0.0], b=[0.0, 0.0, 0.0, 1.0], half_turn=False)
def test_rotation_log_is_the_rotation_vector_of_A_Bt(a, b, half_turn):
    """Against scipy: exp(log(A B^T)) = A B^T to rounding, including exact half turns and
    rotations a hair short of one (axis sign free)."""
    from scipy.spatial.transform import Rotation

    from odv.control.task_space import rotation_log

    B = Rotation.from_quat(b).as_matrix()
    if half_turn:
        axis = np.asarray(a[:3]) / np.linalg.norm(a[:3])
        A = Rotation.from_rotvec(np.pi * axis).as_matrix() @ B
    else:
        A = Rotation.from_quat(a).as_matrix()
    v = np.array(rotation_log(A.ravel(), 0, B.ravel(), 0))
    assert np.linalg.norm(v) <= np.pi + 1e-9
    np.testing.assert_allclose(Rotation.from_rotvec(v).as_matrix(), A @ B.T, atol=1e-12)


@pytest.mark.parametrize("short", [1e-6, 1e-8, 1e-10, 1e-11, 1e-13])
def test_rotation_log_keeps_its_precision_a_hair_short_of_a_half_turn(short):
    """pi - short about random axes from random B: the angle and the axis to rounding (the
    antisymmetric part of A B^T, sin(angle) ~ short, would lose them: 4e-5 at 1e-11)."""
    from scipy.spatial.transform import Rotation

    from odv.control.task_space import rotation_log

    rng = np.random.default_rng(7)
    for i in range(20):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        B = Rotation.random(random_state=i).as_matrix()
        A = Rotation.from_rotvec((np.pi - short) * axis).as_matrix() @ B
        v = np.array(rotation_log(A.ravel(), 0, B.ravel(), 0))
        np.testing.assert_allclose(Rotation.from_rotvec(v).as_matrix(), A @ B.T, atol=1e-12)
        assert abs(np.linalg.norm(v) - (np.pi - short)) < 1e-12


def test_damped_least_squares_near_the_elbow_singularity():
    """q2 = 0.01 rad: the SCARA's J_S is nearly singular; the law damps (flagged, counted)
    and the torque stays finite and within the limits for a reference off the reachable line."""
    q = np.array([0.3, 0.01, 0.2])
    c = _controller(SCARA, 0.001)
    c.reset(Q_HOME["scara"])
    s = SCARA.evaluate(q)
    tau = c.step(q, np.zeros(3), s.p_OE + np.array([0.02, 0.0, 0.0]), s.R_OE, np.zeros(6),
                 np.zeros(6))
    st_ = c.status()
    assert st_.singular and st_.singular_count == 1
    assert np.all(np.isfinite(tau)) and np.all(np.abs(tau) <= SCARA.tau_max)


def test_a_start_at_a_singularity_still_damps():
    q = np.array([0.0, 0.0, 0.0])  # stretched out: det J = l1 l2 sin q2 = 0
    c = _controller(SCARA, 0.001)
    c.reset(q)
    s = SCARA.evaluate(q)
    tau = c.step(q, np.zeros(3), s.p_OE - np.array([0.01, 0.0, 0.0]), s.R_OE, np.zeros(6),
                 np.zeros(6))
    assert c.status().singular
    assert np.all(np.isfinite(tau)) and np.all(np.abs(tau) <= SCARA.tau_max)


def test_hold_policy_repeats_the_last_good_torque():
    q = Q_HOME["panda"]
    s = PANDA.evaluate(q)
    c = _controller(PANDA, 0.001, nan_policy="hold")
    c.reset(q)
    good = c.step(q, np.zeros(7), s.p_OE + 0.01, s.R_OE, np.zeros(6), np.zeros(6))
    held = c.step(np.full(7, np.nan), np.zeros(7), s.p_OE, s.R_OE, np.zeros(6), np.zeros(6))
    np.testing.assert_array_equal(held, good)
    assert c.status().nonfinite_count == 1


def test_friction_feedforward_is_the_model_files_friction_at_the_reference_rate():
    q = Q_HOME["scara"]
    s = SCARA.evaluate(q)
    V = np.array([0.1, -0.05, 0.0, 0.0, 0.0, 0.3])
    taus = []
    for ffw in (False, True):
        c = ModelFollowingController(ControllerParams(friction_feedforward=ffw), SCARA, 0.001,
                                     SCARA.rendered_basis(q))
        c.reset(q)
        taus.append(c.step(q, np.zeros(3), s.p_OE, s.R_OE, V, np.zeros(6)))
    qd_ref = np.linalg.solve(s.J_OE_O[[0, 1, 5]], V[[0, 1, 5]])
    expect = SCARA.viscous * qd_ref + SCARA.coulomb * np.tanh(qd_ref / 0.05)
    np.testing.assert_allclose(taus[1] - taus[0], expect, rtol=1e-9, atol=1e-12)
