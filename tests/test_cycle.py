"""The control cycle at its boundary, as a robot driver calls it: shapes, dtypes, NaN, absurd
values, and the torque that leaves (finite, within the robot's limits, holding the robot)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from odv.cycle import ControlCycle, ObjectGeometry, cycle_entry, cycle_step
from odv.errors import ParameterError
from odv.experiments.runner import make_cycle
from odv.experiments.scenario import load_scenario

E2 = load_scenario("E2")
PANDA = load_scenario("panda_mass")
Q_SCARA = np.array([0.0, 1.2, 0.9])
F_SCARA = np.array([0.0, 0.0, 10.9872, -3.7576, 0.0, 0.0])


def _scara() -> ControlCycle:
    c = make_cycle(E2)
    c.reset(Q_SCARA, F_SCARA)
    return c


def _panda() -> tuple[ControlCycle, np.ndarray, np.ndarray]:
    c = make_cycle(PANDA)
    q = c.robot.model.key("home").qpos[c.robot.qadr].copy()
    s = c.robot.evaluate(q)
    F = np.concatenate([s.R_OE.T @ np.array([0.0, 0.0, 9.81]),
                        np.cross([0.0, 0.0, 0.06], s.R_OE.T @ np.array([0.0, 0.0, 9.81]))])
    c.reset(q, F)
    return c, q, F


def test_at_rest_holding_the_object_the_torque_is_gravity_compensation():
    c, q, F = _panda()
    tau = c.step(q, np.zeros(7), F)
    np.testing.assert_allclose(tau, c.robot.evaluate(q).c, atol=1e-6)
    tau = _scara().step(Q_SCARA, np.zeros(3), F_SCARA)
    np.testing.assert_allclose(tau, 0.0, atol=1e-9)  # gravity along the SCARA's joint axes


def test_a_reference_gone_bad_inside_the_cycle_holds_the_arm_against_gravity():
    """The inputs usable, the virtual model's state not (its mass zeroed in the workspace,
    which validation refuses: a division by zero, NaN): the torque is the safe stop's hold at
    the measured state, c(q, qd) - nan_damping diag(M) qd, counted; not zero (the arm would
    fall)."""
    from odv.virtual import kernel as VK

    c, q, F = _panda()
    qd = np.linspace(-0.05, 0.05, 7)
    c.vim.P[VK.P_M] = 0.0
    before = c.controller.status().nonfinite_count
    for _ in range(3):
        tau = c.step(q, qd, F)
    assert not np.all(np.isfinite(c.vim.S))  # the reference is NaN
    s = c.robot.evaluate(q, qd)
    hold = s.c - c.controller.params.nan_damping * np.diag(s.M) * qd
    np.testing.assert_allclose(tau, hold, rtol=1e-9, atol=1e-9)
    assert np.abs(s.c).max() > 1.0  # zero torque would let the arm fall
    assert c.controller.status().nonfinite_count == before + 3


@pytest.mark.parametrize(("q", "qd", "F", "name"), [
    (np.zeros(2), np.zeros(3), F_SCARA, "q_meas"),
    (Q_SCARA, np.zeros(4), F_SCARA, "qd_meas"),
    (Q_SCARA, np.zeros(3), F_SCARA[:5], "F_m_E_meas"),
    (Q_SCARA[None, :], np.zeros(3), F_SCARA, "q_meas"),
    (Q_SCARA, np.zeros(3), np.zeros((6, 1)), "F_m_E_meas"),
])
def test_wrong_shapes_are_a_value_error_naming_the_argument(q, qd, F, name):
    c = _scara()
    with pytest.raises(ValueError, match=name):
        c.step(q, qd, F)


def test_any_dtype_is_converted_once_never_compiled_in_step():
    ref = _scara().step(Q_SCARA, np.zeros(3), F_SCARA)
    n_sig = len(cycle_step.signatures)
    readonly = Q_SCARA.copy()
    readonly.setflags(write=False)
    for q, qd, F in [
        (list(Q_SCARA), [0, 0, 0], tuple(F_SCARA)),
        (np.repeat(Q_SCARA, 2)[::2], np.zeros(6)[::2], np.repeat(F_SCARA, 2)[::2]),
        (Q_SCARA, np.zeros(3, dtype=np.int8), F_SCARA),
        (readonly, np.zeros(3, dtype=">f8"), np.asfortranarray(F_SCARA)),
    ]:
        np.testing.assert_array_equal(_scara().step(q, qd, F), ref)
    q32 = Q_SCARA.astype(np.float32)
    np.testing.assert_array_equal(_scara().step(q32, np.zeros(3), F_SCARA),
                                  _scara().step(q32.astype(np.float64), np.zeros(3), F_SCARA))
    assert len(cycle_step.signatures) == n_sig  # nothing new was compiled
    assert len(cycle_entry.signatures) == 1  # the one version step() calls


@pytest.mark.parametrize(("arg", "value", "problem"), [
    (1, np.array([True, False, True]), "true/false is not a number"),  # was 1 rad/s: saturated
    (1, [True, 0.0, 0.0], "must be numeric"),
    (0, ["0", "1.2", "0.9"], "text is not a number"),  # was parsed as numbers
    (0, np.array(["0", "1.2", "0.9"]), "text is not a number"),
    (0, Q_SCARA + 1j, "must be real"),  # was its real part, with a warning
    (2, F_SCARA.astype(complex), "must be real"),
    (1, np.array([1, 2, 3], dtype="timedelta64[s]"), "a time span"),
    (0, np.zeros(3, dtype=[("q", float)]), "a record"),
    (0, np.array([0.0, "x", 0.9], dtype=object), "must be numeric"),
])
def test_values_that_are_not_numbers_are_a_value_error_naming_the_argument(arg, value, problem):
    c = _scara()
    args = [Q_SCARA, np.zeros(3), F_SCARA]
    args[arg] = value
    steps = c.controller.status().steps
    with pytest.raises(ValueError, match=problem) as err:
        c.step(*args)
    assert err.value.key == ("q_meas", "qd_meas", "F_m_E_meas")[arg]
    assert c.controller.status().steps == steps  # nothing was run
    with pytest.raises(ValueError, match=problem):
        c.reset(*(args[0], args[2]) if arg != 1 else (value, F_SCARA))


def test_a_missing_reading_none_is_a_refused_sample_not_an_error():
    c = _scara()
    tau = c.step(np.array([0.0, None, 0.9], dtype=object), np.zeros(3), F_SCARA)
    np.testing.assert_array_equal(tau, 0.0)
    assert c.bad_samples == 1


def test_the_torque_is_a_new_array_each_period_or_written_into_out():
    a, b = _scara(), _scara()
    F = F_SCARA + np.array([1.0, 0.5, 0.0, 0.0, 0.0, 0.2])
    tau1 = a.step(Q_SCARA, np.zeros(3), F)
    tau2 = a.step(Q_SCARA, np.zeros(3), F)
    assert tau1 is not tau2 and not np.shares_memory(tau1, tau2)
    assert not np.array_equal(tau1, tau2)  # the first one kept its value
    out = np.full(3, np.nan)
    assert b.step(Q_SCARA, np.zeros(3), F, out=out) is out
    np.testing.assert_array_equal(out, tau1)
    assert b.step(list(Q_SCARA), [0, 0, 0], F, out=out) is out  # converted inputs
    np.testing.assert_array_equal(out, tau2)


@pytest.mark.parametrize("out", [np.zeros(2), np.zeros(4), np.zeros(3, dtype=np.float32),
                                 np.zeros((3, 1)), np.zeros(6)[::2], [0.0, 0.0, 0.0]])
def test_an_out_that_cannot_take_the_torque_is_a_value_error_naming_it(out):
    c = _scara()
    steps = c.controller.status().steps
    with pytest.raises(ValueError, match="out"):
        c.step(Q_SCARA, np.zeros(3), F_SCARA, out=out)
    assert c.controller.status().steps == steps  # nothing was run


bad = st.sampled_from([np.nan, np.inf, -np.inf, 1e308, -1e300, 2e5])


@settings(max_examples=40)
@given(i=st.integers(0, 15), value=bad, first=st.booleans())
def test_a_bad_sample_gives_a_safe_finite_torque_and_is_counted(i, value, first):
    c, q, F = _panda()
    if not first:
        c.step(q, np.zeros(7), F)
    x = np.concatenate([q, np.zeros(7), F]).astype(float)
    x[i if i < 14 else 14 + (i - 14) * 3] = value
    tau = c.step(x[:7], x[7:14], x[14:])
    assert np.all(np.isfinite(tau)) and np.all(np.abs(tau) <= c.robot.tau_max)
    assert c.bad_samples == 1
    # the arm is held where it was: gravity compensation at the last good configuration
    # (the robot was at rest), never a saturated torque
    np.testing.assert_allclose(tau, c.robot.evaluate(q).c, atol=1e-6)


def test_a_bad_sample_right_after_reset_on_the_scara_commands_no_torque():
    c = _scara()
    tau = c.step([np.nan, 1.2, 0.9], np.zeros(3), F_SCARA)
    np.testing.assert_array_equal(tau, 0.0)
    tau = c.step([1e300, 1.2, 0.9], [0.5, 0.0, 0.0], F_SCARA)
    # damping only: -nan_damping * M_11 * qd_1, within the limit
    assert tau[0] < 0.0 and np.all(np.abs(tau) <= c.robot.tau_max)
    assert c.bad_samples == 2


def test_after_bad_samples_the_cycle_carries_on():
    c = _scara()
    for _ in range(5):
        c.step(Q_SCARA, np.zeros(3), np.full(6, np.nan))
    tau = c.step(Q_SCARA, np.zeros(3), F_SCARA)
    np.testing.assert_allclose(tau, 0.0, atol=1e-6)


def test_step_before_reset_is_refused():
    c = make_cycle(E2)
    for signal in (c.tau, c.q_cmd, c.qd_cmd, c.p_ref, c.F_a_E_O_hat):  # read zero till then
        assert not signal.any()
    assert c.tau.shape == c.q_cmd.shape == (3,)
    with pytest.raises(RuntimeError, match="reset"):
        c.step(Q_SCARA, np.zeros(3), F_SCARA)


@pytest.mark.parametrize(("kw", "key"), [
    ({"dt": 1e308}, "dt"), ({"dt": -0.001}, "dt"), ({"dt": float("nan")}, "dt"),
    ({"geometry": "far"}, "p_EG_E"), ({"rendered": "some"}, "rendered"),
])
def test_absurd_cycle_parameters_are_refused(kw, key):
    base = dict(robot=make_cycle(E2).robot, virtual=E2.virtual_object, observer=E2.observer,
                controller=E2.controller, dt=0.002, geometry=ObjectGeometry())
    if kw.get("geometry") == "far":
        with pytest.raises(ParameterError, match=key):
            ObjectGeometry(p_EG_E=(1e308, 0.0, 0.0))
        return
    base.update(kw)
    with pytest.raises(ParameterError, match=key):
        ControlCycle(**base)


def test_controller_bandwidth_beyond_the_sampling_rate_is_refused():
    import dataclasses

    ctl = dataclasses.replace(E2.controller, bandwidth_hz=200.0)
    with pytest.raises(ParameterError, match="bandwidth_hz"):
        ControlCycle(make_cycle(E2).robot, E2.virtual_object, E2.observer, ctl, 0.002,
                     ObjectGeometry())


def test_all_six_components_on_a_planar_robot():
    """rendered = "all" feeds every component of the estimate to the VIM; the SCARA's
    controller still renders its three directions."""
    import dataclasses

    push = F_SCARA + np.array([0.0, 0.0, 2.0, 0.0, 0.0, 0.0])  # 2 N more along Z_E = Z_O
    vertical = {}
    for rendered in ("all", "robot"):
        c = make_cycle(E2.replace(run=dataclasses.replace(E2.run, rendered=rendered)))
        c.reset(Q_SCARA, F_SCARA)
        for _ in range(200):
            tau = c.step(Q_SCARA, np.zeros(3), push)
        assert np.all(np.isfinite(tau)) and c.controller.r == 3
        vertical[rendered] = c.F_a_E_O_hat[2]
    assert abs(vertical["all"]) > 1.5  # the vertical force reaches the VIM ...
    assert vertical["robot"] == 0.0  # ... only when asked: a planar robot cannot render it


@pytest.mark.parametrize(("arg", "value"), [(0, np.nan), (0, 1e300), (1, np.inf), (1, 1e308)])
def test_a_reset_on_a_sample_step_would_refuse_is_refused_and_changes_nothing(arg, value):
    """reset(q, F) with |q| beyond MAX_ABS_Q (1e300 rad: no pose) put the virtual object at
    a pose of no meaning and the arm was driven at its torque limits from then on; a sensor
    reading of 1e308 overflowed the observer. Refused, naming it, and the cycle runs on as
    it was reset before."""
    c = _scara()
    tau0 = c.step(Q_SCARA, np.zeros(3), F_SCARA)
    vim, W = c.vim, c.W.copy()
    bad = [Q_SCARA.copy(), F_SCARA.copy()]
    bad[arg][0] = value
    with pytest.raises(ParameterError) as err:
        c.reset(*bad)
    assert err.value.key == ("q", "F_m_E")[arg]
    assert c.vim is vim
    np.testing.assert_array_equal(c.W, W)
    np.testing.assert_array_equal(c.step(Q_SCARA, np.zeros(3), F_SCARA), tau0)
