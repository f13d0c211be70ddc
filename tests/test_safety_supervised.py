"""The supervised cycle on the robot-agnostic cycle: bad inputs, first samples, any arm."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

pytest.importorskip("mujoco")

from odv.errors import ParameterError  # noqa: E402
from odv.experiments.faults import Fault, StampedStream  # noqa: E402
from odv.experiments.runner import make_cycle, run_scenario  # noqa: E402
from odv.experiments.scenario import load_scenario  # noqa: E402
from odv.safety.supervised import SupervisedControlCycle, set_virtual_params  # noqa: E402
from odv.safety.supervisor import (  # noqa: E402
    BIT,
    HOLDING,
    LATCHED,
    NORMAL,
    Supervisor,
    SupervisorParams,
)

HOME = {
    "scara": (0.0, 1.2, 0.9),
    "panda": (0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785),
    "ur5e": (0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0),
}
DT = 0.002
BAD = (np.nan, np.inf, -np.inf, 1e308, -1e308, 1e200, 101.0)  # 101: above odv.cycle.MAX_ABS_Q
BAD_F = (np.nan, np.inf, -np.inf, 1e308, -1e308, 1e200, 600.0)  # 600 N: beyond f_z's range


def _scenario(model: str, *extra: str):
    q0 = ",".join(str(x) for x in HOME[model])
    return load_scenario("E2", [f"robot.model={model}", f"run.q0=[{q0}]",
                                "supervisor.enabled=true", *extra])


def _holding_wrench(sc, R_OE):
    """The F/T reading of the robot holding the observer's nominal object at rest at E."""
    ob = sc.observer
    f_E = R_OE.T @ (-ob.mass * np.asarray(ob.gravity_O))
    return np.concatenate([f_E, np.cross(np.asarray(ob.p_EB_E), f_E)])


def _supervised(model: str):
    sc = _scenario(model)
    cyc = make_cycle(sc)
    q0 = np.array(HOME[model])
    st = cyc.robot.evaluate(q0)
    F0 = _holding_wrench(sc, st.R_OE)
    sup = SupervisedControlCycle(cyc, sc.supervisor)
    sup.reset(q0, F0)
    assert np.abs(cyc.F_Ba_B_hat).max() < 1e-9  # at rest, holding: no operator
    return sup, q0, F0, st.c  # c: gravity at rest at q0


def _within(tau, sup, strict=False):
    lim = np.asarray(sup.cycle.robot.tau_max)
    assert np.all(np.isfinite(tau))
    assert np.all(np.abs(tau) < lim) if strict else np.all(np.abs(tau) <= lim)


@pytest.mark.parametrize("model", sorted(HOME))
@pytest.mark.parametrize("where", ["q", "qd"])
def test_bad_first_encoder_sample_is_held_not_saturated(model, where):
    sup, q0, F0, g = _supervised(model)
    n = q0.size
    assert np.all(np.abs(g) < np.asarray(sup.cycle.robot.tau_max))
    assert model == "scara" or np.abs(g).max() > 1.0  # zero torque would let the arm fall
    for bad in BAD:
        sup, q0, F0, g = _supervised(model)
        q, qd = q0.copy(), np.zeros(n)
        (q if where == "q" else qd)[n // 2] = bad
        tau = sup.step(q, qd, F0, DT)
        _within(tau, sup, strict=True)  # not saturated
        # held where it is: gravity compensation at the reset configuration
        np.testing.assert_allclose(tau, g, atol=1e-9, err_msg=f"{where} = {bad}")
        assert sup.mode == HOLDING
        assert sup.supervisor.events[0].cause in ("joint_position", "joint_velocity")
        # and so on while the encoders stay bad
        for _ in range(5):
            tau = sup.step(q, qd, F0, DT)
            np.testing.assert_allclose(tau, g, atol=1e-9)


@pytest.mark.parametrize("model", ["scara", "panda"])
def test_bad_first_wrench_sample_holds_the_pose(model):
    sup, q0, F0, g = _supervised(model)
    n = q0.size
    for bad in BAD_F:
        sup, q0, F0, g = _supervised(model)
        F = F0.copy()
        F[2] = bad
        tau = sup.step(q0, np.zeros(n), F, DT)
        _within(tau, sup, strict=True)
        # the controller holds E's pose from the measured joints: at rest there, gravity
        np.testing.assert_allclose(tau, g, atol=1e-6)
        np.testing.assert_allclose(sup.cycle.p_ref, sup.cycle.robot.evaluate(q0).p_OE,
                                   atol=1e-12)
        assert sup.mode == HOLDING


@pytest.mark.parametrize("model", sorted(HOME))
def test_any_bad_input_gives_finite_torque_within_limits(model):
    sup, q0, F0, g = _supervised(model)
    n = q0.size
    rng = np.random.default_rng(1)
    bad_seen = 0
    for k in range(400):
        q, qd, F = q0 + 1e-3 * rng.standard_normal(n), 1e-2 * rng.standard_normal(n), F0.copy()
        if k % 3 == 0:
            for _ in range(rng.integers(1, 4)):
                arr = (q, qd, F)[rng.integers(0, 3)]
                arr[rng.integers(0, arr.size)] = BAD[rng.integers(0, len(BAD))]
            bad_seen += 1
        t = (k + 1) * DT
        tau = sup.step(q, qd, F, t, seq=k, stamp=t - DT)  # a driver's counter and stamp
        _within(tau, sup)
    assert bad_seen > 100
    # and after the bad inputs stop, the supervisor recovers at rest
    for k in range(400, 700):
        t = (k + 1) * DT
        tau = sup.step(q0, np.zeros(n), F0, t, seq=k, stamp=t - DT)
        _within(tau, sup)
    assert sup.mode == NORMAL


def test_the_supervisor_refuses_what_the_cycle_refuses():
    import odv.cycle as C
    import odv.safety.supervisor as S

    assert (S.MAX_ABS_Q, S.MAX_ABS_QD, S.MAX_ABS_WRENCH) == (C.MAX_ABS_Q, C.MAX_ABS_QD,
                                                            C.MAX_ABS_WRENCH)


def test_joint_limits_come_from_the_robot_model():
    sup, q0, F0, g = _supervised("panda")
    lo, hi = sup.supervisor._lo, sup.supervisor._hi
    robot = sup.cycle.robot
    margin = sup.params.joint_margin
    np.testing.assert_allclose(lo, robot.q_min + margin)
    np.testing.assert_allclose(hi, robot.q_max - margin)
    # Panda joint 4 lives in [-3.07, -0.07]: -0.1 is inside the range but within the margin
    q = q0.copy()
    q[3] = -0.1
    s = sup.supervisor
    assert s.check_inputs(F0, q, np.zeros(7)) & BIT["joint_position"]
    q[3] = -2.0
    assert not s.check_inputs(F0, q, np.zeros(7)) & BIT["joint_position"]


def test_per_joint_parameters_are_checked_against_the_robot():
    lim = np.full(3, 2.0)
    with pytest.raises(ParameterError, match="max_joint_speed"):
        Supervisor(SupervisorParams(max_joint_speed=[1.0, 2.0]), DT, -lim, lim)
    with pytest.raises(ParameterError, match="stop_damping"):
        Supervisor(SupervisorParams(stop_damping=[1.0] * 7), DT, -lim, lim)
    with pytest.raises(ParameterError, match="joint_range"):
        Supervisor(SupervisorParams(joint_range=[1.0] * 7), DT, -lim, lim)
    with pytest.raises(ParameterError, match="stop_damping"):  # unstable at 2 ms
        Supervisor(SupervisorParams(stop_damping=1500.0), DT, -lim, lim)
    s = Supervisor(SupervisorParams(max_joint_speed=[1.0, 2.0, 3.0]), DT, -lim, lim)
    np.testing.assert_array_equal(s.qd_limit, [1.0, 2.0, 3.0])


def test_supervised_e2_on_the_scara_completes_with_no_events():
    res = run_scenario(load_scenario("E2", ["supervisor.enabled=true"]))
    assert not res.diverged, res.divergence_reason
    assert res.supervisor_events == []
    assert res.final_mode == NORMAL
    assert len(res.modes) == res.log.n and set(res.modes) == {NORMAL}
    assert res.controller_counters["saturation_count"] == 0
    assert sum(res.warnings.values()) == 0


def test_supervised_and_unsupervised_e2_agree_without_faults():
    """The supervised stages are the cycle's arithmetic: with nothing to detect the run is the
    unsupervised one (up to the primed first torque, zero on the SCARA)."""
    sc = load_scenario("E2", ["run.duration=1.0"])
    plain = run_scenario(sc)
    sup = run_scenario(sc.replace(supervisor=dataclasses.replace(sc.supervisor, enabled=True)))
    assert sup.supervisor_events == []
    np.testing.assert_allclose(sup.log.joints("tau"), plain.log.joints("tau"), atol=1e-9)
    np.testing.assert_allclose(sup.log["x_E"], plain.log["x_E"], atol=1e-12)


def test_a_vim_swap_rebuilds_the_workspace_and_the_supervisor_follows():
    sup, q0, F0, g = _supervised("scara")
    cyc = sup.cycle
    for k in range(5):
        sup.step(q0, np.zeros(3), F0, (k + 1) * DT)
    W_old = cyc.W
    new = dataclasses.replace(cyc.virtual_params, mass=20.0)
    vim = set_virtual_params(cyc, new)  # the module function, behind the supervisor's back
    assert cyc.W is not W_old and np.shares_memory(vim.S, cyc.W)
    t0 = vim.time
    sup.step(q0, np.zeros(3), F0, 6 * DT)
    assert vim.time == pytest.approx(t0 + DT)  # the compiled stages stepped the new VIM
    assert sup.set_virtual_params(dataclasses.replace(new, mass=15.0))
    assert not sup.set_virtual_params(dataclasses.replace(new, mass=0.1))  # RK4 unstable
    assert sup.supervisor.fault_counts["params_rejected"] == 1
    assert np.isfinite(sup.step(q0, np.zeros(3), F0, 7 * DT)).all()


def test_stamped_stream_freeze_and_delay():
    s = StampedStream((290.0,) * 3 + (10.0,) * 3, DT, delay=DT,
                      faults=(Fault("freeze", 0.01, 0.01), Fault("delay_spike", 0.03, 0.01, 0.008)))
    seqs, ages = [], []
    for k in range(25):
        t = (k + 1) * DT
        F, seq, stamp = s.step(np.full(6, float(k)), t)
        seqs.append(seq)
        ages.append(t - stamp)
        if 0.01 <= t < 0.02:
            assert F[0] == seqs[3]  # held at the last sample before the freeze
    assert seqs[4:9] == [3] * 5  # frozen: the counter does not move
    assert max(ages[:4]) == pytest.approx(DT)
    assert ages[15] == pytest.approx(DT + 0.008)  # 4 samples late during the spike


def test_damped_stop_compensates_gravity_on_an_arm_that_feels_it():
    """A tracking fault (E measured 3 cm off its reference) gives the damped stop: gravity
    compensation at the measured configuration minus stop_damping M_ii qd_i, not bare
    damping (which would let the Panda fall)."""
    sup, q0, F0, g = _supervised("panda")
    robot = sup.cycle.robot
    J = robot.evaluate(q0).J_OE_O
    dq = np.linalg.pinv(J[:3]) @ np.array([0.03, 0.0, 0.0])  # E 3 cm along X_O
    q1 = q0 + dq
    sup.step(q1, np.zeros(7), F0, DT, seq=0, stamp=0.0)
    assert sup.supervisor.events[0].cause == "tracking"
    qd = np.array([0.1, -0.1, 0.05, 0.0, 0.2, 0.0, -0.1])
    tau = sup.step(q1, qd, F0, 2 * DT, seq=1, stamp=DT)
    st = robot.evaluate(q1)
    expected = st.c - sup.params.stop_damping * np.diag(st.M) * qd
    np.testing.assert_allclose(tau, expected, atol=1e-9)
    assert np.abs(st.c).max() > 1.0
    # the held reference follows the robot (no pull back toward the old reference)
    np.testing.assert_allclose(sup.cycle.p_ref, st.p_OE, atol=1e-12)


def test_energy_injected_into_the_vim_is_a_passivity_fault():
    """A compliance centre dragged at 8 cm/s feeds the VIM energy no operator gave: the
    passivity residual grows by the VIM's kinetic energy (15 kg at 8 cm/s: 0.048 J) and trips
    vim_energy (margin 0.02 J here) before anything else."""
    sc = _scenario("scara")
    cyc = make_cycle(sc)
    q0 = np.array(HOME["scara"])
    F0 = _holding_wrench(sc, cyc.robot.evaluate(q0).R_OE)
    # the encoders say the arm stays at q0 while E's reference moves: the torque saturates
    # on the wrist after 0.2 s, so that check is held off here
    params = dataclasses.replace(sc.supervisor, energy_margin=0.02, saturation_cycles=10**6)
    sup = SupervisedControlCycle(cyc, params)
    sup.reset(q0, F0)
    vim = cyc.vim
    vim.set_compliance_centre(np.array(vim.R_OC), np.array(vim.p_OC), v_OC_O=[0.08, 0.0, 0.0])
    for k in range(100):
        t = (k + 1) * DT
        sup.step(q0, np.zeros(3), F0, t, seq=k, stamp=t - DT)
        if sup.supervisor.events:
            break
    assert sup.supervisor.events, sup.supervisor.max_energy_growth
    ev = sup.supervisor.events[0]
    assert ev.cause == "vim_energy", ev
    assert 0.005 < ev.time < 0.2


def test_supervised_panda_run_stops_and_recovers_from_a_sensor_nan_burst():
    """The supervised closed loop on the 7-joint arm in 3-D (panda_mass): nothing detected
    without faults; a 50 ms NaN burst is detected, held and recovered from."""
    sc = load_scenario("panda_mass", ["supervisor.enabled=true"])
    nominal = run_scenario(sc)
    assert nominal.supervisor_events == [] and not nominal.diverged
    res = run_scenario(sc, faults=(Fault("nan_burst", 1.0, 0.05),))
    assert not res.diverged, res.divergence_reason
    kinds = [(e.kind, e.cause) for e in res.supervisor_events]
    assert kinds[0] == ("fault", "ft_nonfinite") and kinds[-1][0] == "recovered"
    assert res.final_mode == NORMAL and sum(res.warnings.values()) == 0
    tau = res.log.joints("tau")
    lim = np.array([87.0] * 4 + [12.0] * 3)
    assert np.all(np.isfinite(tau)) and np.all(np.abs(tau) <= lim)
    p = np.stack([res.log[c] - nominal.log[c] for c in ("x_E", "y_E", "z_E")], axis=1)
    assert np.linalg.norm(p, axis=1).max() < 0.02  # E held within 2 cm of the fault-free run


@pytest.mark.parametrize("enabled", [True, False])
def test_the_passivity_observers_stop_is_honoured_as_the_plain_cycle_does(enabled):
    """A compliance centre dragged at 8 cm/s feeds the VIM energy the operator never gave:
    the passivity observer's deficit passes its margin, its capped controller cannot remove
    it and it requests the safe stop (odv.control.passivity). The supervised cycle stops at
    once, as the unsupervised cycle does: the VIM frozen and the torque gravity compensation
    minus the observer's stop damping (3 /s) M_ii qd_i; with the supervisor on, the stop is
    the fault "passivity" and latched (no recovery however long the inputs stay clear)."""
    sc = _scenario("panda", "passivity.enabled=true", "passivity.energy_margin=0.005",
                   "passivity.stop_energy=0.005", "passivity.max_damping=1.0")
    q0, qd0 = np.array(HOME["panda"]), np.zeros(7)
    cycles = [make_cycle(sc), make_cycle(sc)]
    F0 = _holding_wrench(sc, cycles[0].robot.evaluate(q0).R_OE)
    plain, cyc = cycles
    plain.reset(q0, F0)
    sup = SupervisedControlCycle(cyc, dataclasses.replace(sc.supervisor, enabled=enabled))
    sup.reset(q0, F0)
    for c in cycles:
        c.vim.set_compliance_centre(np.array(c.vim.R_OC), np.array(c.vim.p_OC),
                                    v_OC_O=[0.08, 0.0, 0.0])
    k = 0
    while not cyc.passivity_stopped and k < 100:
        k += 1
        t = k * DT
        np.testing.assert_allclose(sup.step(q0, qd0, F0, t, seq=k, stamp=t - DT),
                                   plain.step(q0, qd0, F0), atol=1e-9)
    assert cyc.passivity_stopped and plain.passivity_stopped and k < 50
    t_vim = cyc.vim.time
    assert t_vim == pytest.approx(plain.vim.time)
    qd = np.array([0.1, -0.1, 0.05, 0.0, 0.2, 0.0, -0.1])
    st = cyc.robot.evaluate(q0)
    expected = st.c - sc.passivity.stop_damping * np.diag(st.M) * qd
    assert np.abs(st.c).max() > 1.0  # gravity compensation, not bare damping
    for j in range(1, 251):  # 0.5 s more with every input clear
        t = (k + j) * DT
        tau = sup.step(q0, qd, F0, t, seq=k + j, stamp=t - DT)
        np.testing.assert_allclose(tau, expected, atol=1e-9)
        np.testing.assert_allclose(plain.step(q0, qd, F0), expected, atol=1e-9)
    assert cyc.vim.time == t_vim  # frozen
    events = [(e.kind, e.cause) for e in sup.supervisor.events]
    if enabled:
        assert events == [("fault", "passivity"), ("latched", "passivity")]
        assert sup.mode == LATCHED and sup.supervisor.fault_counts["passivity"] == 1
        assert sup.supervisor.events[0].time == pytest.approx(k * DT)
    else:
        assert events == [] and sup.mode == NORMAL


def test_a_supervised_run_latches_the_passivity_stop_and_holds():
    """E1 with a 1 kg virtual object and 80 ms of sensor delay diverges within half a second
    (tests/test_passivity.py). Supervised, with the delay and the reference limits loosened
    so that the supervisor's own checks do not stop it first for good: its torque fault
    stops the robot and it recovers into the same unstable loop, whose energy the passivity
    observer sees at once: the stop is the fault "passivity", latched, and the run goes on
    holding (the arm comes to rest)."""
    from odv.experiments.e1_study import scaled_virtual_mass

    sc = load_scenario("E1", [
        "sensor.delay_samples=40", 'observer.method="dob"', "run.duration=1.2",
        "passivity.enabled=true", "supervisor.enabled=true", "supervisor.max_sample_age=0.2",
        "supervisor.max_point_accel=1000", "supervisor.max_point_speed=10"])
    res = run_scenario(scaled_virtual_mass(sc, 1.0))
    assert not res.diverged, res.divergence_reason
    events = [(e.kind, e.cause) for e in res.supervisor_events]
    assert events[-2:] == [("fault", "passivity"), ("latched", "passivity")], events
    assert res.final_mode == LATCHED and res.safe_stop_time is not None
    assert res.supervisor_events[-1].time == pytest.approx(res.safe_stop_time, abs=0.003)
    t = res.log["t"]
    assert t[-1] > res.safe_stop_time + 0.4  # held on after the stop
    late = t > res.safe_stop_time + 0.25
    assert np.abs(res.log.joints("qd")[late]).max() < 0.2
    assert sum(res.warnings.values()) == 0


@pytest.mark.parametrize(("arg", "value", "problem"), [
    (1, [True, False, True], "true/false is not a number"),  # was 1 rad/s: a saturated torque
    (0, ["0", "1.2", "0.9"], "text is not a number"),
    (2, np.array([0, 0, 11, -3.8, 0, 0]) + 0j, "must be real"),
])
def test_values_that_are_not_numbers_are_refused_by_name_before_the_period(arg, value, problem):
    sup, q0, F0, _ = _supervised("scara")
    args = [q0, np.zeros(3), F0]
    args[arg] = value
    with pytest.raises(ValueError, match=problem) as err:
        sup.step(*args, 0.0, 0)
    assert err.value.key == ("q_meas", "qd_meas", "F_m_E_meas")[arg]
    assert sup.supervisor.mode == NORMAL


def test_a_sample_counter_that_is_not_an_integer_is_refused():
    """seq = NaN never equals the last one: a frozen sensor was never found stale."""
    sup, q0, F0, _ = _supervised("scara")
    for seq in (float("nan"), 1.5, "3"):
        with pytest.raises(ValueError, match="seq: must be an integer"):
            sup.step(q0, np.zeros(3), F0, 0.0, seq)
    sup.step(q0, np.zeros(3), F0, 0.0, np.int64(4))
