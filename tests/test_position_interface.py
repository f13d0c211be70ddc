"""The position interface (admittance): joint targets by damped least-squares differential
inverse kinematics, the simulated robot's own joint position servo, and E5 against E3."""

from __future__ import annotations

import math

import numpy as np
import pytest

from odv.control.task_space import ControllerParams, ModelFollowingController
from odv.errors import ParameterError
from odv.experiments.position_interface import E5_COLUMNS, e5_comparison_rows
from odv.experiments.runner import prepare, run_scenario
from odv.experiments.scenario import load_scenario
from odv.robot.model import RobotModel
from odv.sim.servo import JointServoParams

Q0 = np.array([0.0, -1.485, 2.131, -2.217, -1.5708, 0.0])  # E5's start, away from singularities
DT = 0.001


def _controller(**kw) -> tuple[ModelFollowingController, RobotModel]:
    robot = RobotModel("ur5e")
    k = ModelFollowingController(ControllerParams(interface="position", **kw), robot, DT)
    k.reset(Q0)
    return k, robot


def _ref(robot: RobotModel, q: np.ndarray, dp=(0.0, 0.0, 0.0), rot=(0.0, 0.0, 0.0)):
    """The pose of E at q, displaced by dp (m) and turned by the rotation vector rot (rad)."""
    from scipy.spatial.transform import Rotation

    st = robot.evaluate(q)
    return st.p_OE + np.asarray(dp), Rotation.from_rotvec(rot).as_matrix() @ st.R_OE


def test_the_targets_are_the_damped_least_squares_rates():
    """Away from a singularity (no damping) qd_cmd = J^-1 (V_ref + K e), q_cmd = q + qd dt."""
    k, robot = _controller()
    p, R = _ref(robot, Q0, dp=(0.002, -0.001, 0.003), rot=(0.0, 0.01, 0.0))
    V = np.array([0.05, 0.0, -0.02, 0.0, 0.1, 0.0])
    tau = k.step(Q0, np.zeros(6), p, R, V, np.zeros(6))
    q_cmd, qd_cmd = k.targets()
    e = k.status().task_error
    J = robot.evaluate(Q0).J_OE_O
    expected = np.linalg.solve(J, V + 2.0 * math.pi * 5.0 * e)
    np.testing.assert_allclose(qd_cmd, expected, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(q_cmd, Q0 + expected * DT, rtol=0, atol=1e-15)
    assert np.all(tau == 0.0)  # nothing is commanded as torque


def test_the_targets_track_a_fixed_reference_at_the_ik_rate():
    """With a robot that follows its targets exactly, E's error to a fixed reference decays
    as (1 - K dt)^k, K = 2 pi ik_bandwidth_hz: the first-order closed-loop inverse
    kinematics, to first order in the error."""
    k, robot = _controller()
    p, R = _ref(robot, Q0, dp=(0.004, 0.0, -0.003), rot=(0.0, 0.0, 0.01))
    q = Q0.copy()
    e0 = None
    steps = 100
    for _ in range(steps):
        k.step(q, np.zeros(6), p, R, np.zeros(6), np.zeros(6))
        if e0 is None:
            e0 = k.status().task_error.copy()
        q = k.targets()[0]
    st = robot.evaluate(q)
    from scipy.spatial.transform import Rotation

    e = np.concatenate([p - st.p_OE, Rotation.from_matrix(R @ st.R_OE.T).as_rotvec()])
    decay = (1.0 - 2.0 * math.pi * 5.0 * DT) ** steps
    np.testing.assert_allclose(e, e0 * decay, rtol=0, atol=0.02 * np.abs(e0).max())


def test_the_targets_stay_safe_under_nan_and_huge_inputs():
    k, robot = _controller(target_speed_max=2.0, target_lead_max=0.05)
    p, R = _ref(robot, Q0)
    k.step(Q0, np.zeros(6), p, R, np.zeros(6), np.zeros(6))
    held = k.targets()[0]
    # a non-finite sample: the target is held, at rest
    k.step(np.full(6, np.nan), np.zeros(6), p, R, np.zeros(6), np.zeros(6))
    q_cmd, qd_cmd = k.targets()
    np.testing.assert_array_equal(q_cmd, held)
    np.testing.assert_array_equal(qd_cmd, 0.0)
    # an absurd reference twist: the rate is scaled to the limit, the target stays near q
    for _ in range(200):
        k.step(Q0, np.zeros(6), p, R, np.array([1e6, -1e6, 1e6, 1e3, 0, 0]), np.zeros(6))
        q_cmd, qd_cmd = k.targets()
        assert np.all(np.isfinite(q_cmd)) and np.all(np.isfinite(qd_cmd))
        assert np.abs(qd_cmd).max() <= 2.0 + 1e-9
        assert np.abs(q_cmd - Q0).max() <= 0.05 + 1e-12
        assert np.all(q_cmd >= robot.q_min) and np.all(q_cmd <= robot.q_max)
    assert k.status().saturation_count > 0
    # a reference beyond a joint's range: the target stops at the limit
    q = Q0.copy()
    q[5] = robot.q_max[5] - 0.01
    k.reset(q)
    p, R = _ref(robot, q, rot=tuple(0.5 * robot.evaluate(q).R_OE[:, 2]))  # turn joint 6 on
    for _ in range(300):
        k.step(q, np.zeros(6), p, R, np.zeros(6), np.zeros(6))
        q = k.targets()[0]
    assert q[5] <= robot.q_max[5]


def test_the_servo_holds_its_targets_under_gravity():
    """The robot's own servo compensates gravity with the plant's model (and the payload):
    with the targets at the start and no operator, the arm does not move."""
    from odv.sim import loop as SL

    sc = load_scenario("E5_position", ["run.duration=0.5"])
    run = prepare(sc)
    run.IP[SL.I_OPERATOR] = 0
    q0 = run.plant.q.copy()
    for _ in range(300):
        run.plant_period()
    np.testing.assert_allclose(run.se("qt"), q0, rtol=0, atol=1e-6)
    assert sum(run.plant.warnings().values()) == 0


def test_with_the_operator_idle_the_arm_holds_still():
    """E5 with the virtual box equal to the real one (4 kg, its inertia, no virtual gravity,
    the hand holding it idle, no sensor bias): E stays within 1 mm of its start."""
    sc = load_scenario("E5_position", [
        "run.duration=1.0", "operator.waypoints=[]", "sensor.bias=[0, 0, 0, 0, 0, 0]",
        "virtual_object.gravity_v=[0, 0, 0]", "operator.feedforward_force=[0, 0, 0]",
        "virtual_object.mass=4.0", "virtual_object.inertia_G=[0.015, 0.015, 0.015]"])
    res = run_scenario(sc)
    assert not res.diverged, res.divergence_reason
    L = res.log
    p = np.column_stack([L["x_E"], L["y_E"], L["z_E"]])
    assert np.abs(p - p[0]).max() < 1e-3
    assert sum(res.warnings.values()) == 0


def test_the_scenario_refuses_what_the_position_interface_cannot_do():
    for extra, key in ((["testbed.torque_delay_steps=2"], "testbed.torque_delay_steps"),
                       (["servo.bandwidth_hz=500"], "servo.bandwidth_hz"),
                       (['controller.interface="velocity"'], "controller.interface")):
        with pytest.raises(ParameterError, match=key.replace(".", r"\.")):
            load_scenario("E5_position", extra)
    with pytest.raises(ParameterError, match="damping_ratio"):
        JointServoParams(damping_ratio=0.0)


def test_the_comparison_has_a_row_per_interface():
    """Short runs: the torque-controlled rendering is stable; every number of a run that went
    to the end is finite, and a stopped run is not called stable."""
    rows = e5_comparison_rows(duration=1.0)
    assert [r["interface"] for r in rows] == ["torque", "position"]
    for r in rows:
        assert set(r) == {k for k, _ in E5_COLUMNS}
        assert r["warnings"] == 0
        assert math.isfinite(r["estimate_force_nrms_pct"])
        if math.isnan(r["diverged_at_s"]):
            assert all(math.isfinite(v) for v in r.values() if isinstance(v, float)
                       and v is not r["diverged_at_s"])
        else:
            assert not r["stable"]
    assert rows[0]["stable"] and rows[0]["estimate_force_nrms_pct"] < 10.0


def test_a_heavy_virtual_box_renders_through_the_position_interface_and_a_light_one_not():
    """Admittance control's lower limit on the renderable mass (docs/position_interface.md):
    with Q at 25 Hz, a 6 kg virtual box is rendered stably through the joint-position
    interface, E3's 1 kg box is not (the loop through the operator's hand grows until the
    run stops); the torque interface renders the 1 kg box."""
    rows = {(r["scenario"], r["virtual_mass_kg"]): r
            for m in (1.0, 6.0) for r in e5_comparison_rows(2.5, (m,), q_hz=25.0)}
    assert rows[("E5_position", 6.0)]["stable"], rows[("E5_position", 6.0)]
    assert rows[("E5_position", 6.0)]["hand_position_nrms_pct"] < 5.0
    assert not rows[("E5_position", 1.0)]["stable"]
    assert rows[("E5_position", 1.0)]["diverged_at_s"] < 1.0
    assert rows[("E3_lift", 1.0)]["stable"]
    assert all(r["warnings"] == 0 for r in rows.values())
