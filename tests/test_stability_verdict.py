"""Stability verdicts: bounded and not oscillating (odv.experiments.stability)."""

import numpy as np
import pytest

from odv.errors import ParameterError
from odv.experiments import layout as L
from odv.experiments.log import RunLog
from odv.experiments.runner import run_scenario
from odv.experiments.scenario import load_scenario
from odv.experiments.stability import StabilityCriterion, verdict

LIMIT = np.array([150.0, 50.0, 10.0])  # the SCARA's torque limits (N m)


def _log(tau: np.ndarray, dt: float = 0.002) -> RunLog:
    """A log with the given torques (rows: periods) and everything else at rest."""
    log = RunLog(tau.shape[0], tau.shape[1])
    log.data[:] = 0.0
    log.n = tau.shape[0]
    log.data[:, log.index["t"]] = dt * np.arange(1, tau.shape[0] + 1)
    log.data[:, [log.index[f"tau{i + 1}"] for i in range(tau.shape[1])]] = tau
    return log


def _sine_on_joint3(amplitude: float, t_on: float, duration: float = 8.0) -> RunLog:
    t = 0.002 * np.arange(1, int(duration / 0.002) + 1)
    tau = np.zeros((t.size, 3))
    tau[:, 2] = np.where(t > t_on, amplitude * np.sin(2 * np.pi * 50.0 * t), 0.0)
    return _log(tau)


def test_a_sinusoid_above_the_threshold_is_a_sustained_oscillation_from_its_start():
    # RMS of A sin = A / sqrt(2): 0.2 of the limit gives 0.141 > 0.1 (the default threshold)
    v = verdict(_sine_on_joint3(0.2 * LIMIT[2], t_on=3.0), tau_limit=LIMIT)
    assert v.bounded and v.oscillating and not v.stable
    assert v.torque_band_ratio == pytest.approx(0.2 / np.sqrt(2), rel=0.02)
    c = v.criterion
    assert v.onset_s == pytest.approx(3.0)  # the first flagged window starts at 3.0 s
    assert v.detection_s == pytest.approx(3.0 + c.sustain_s)
    assert "torque band power" in v.reason


def test_a_sinusoid_below_the_threshold_or_too_short_is_not_one():
    v = verdict(_sine_on_joint3(0.1 * LIMIT[2], t_on=1.0), tau_limit=LIMIT)
    assert v.stable and v.torque_band_ratio == pytest.approx(0.1 / np.sqrt(2), rel=0.02)
    # three flagged windows (1.5 s) are not the four (2 s) the criterion asks for
    v = verdict(_sine_on_joint3(0.5 * LIMIT[2], t_on=6.5), tau_limit=LIMIT)
    assert v.stable and v.torque_band_ratio > 0.3 and v.onset_s is None


def test_a_torque_pinned_at_its_limit_is_sustained_saturation():
    tau = np.zeros((4000, 3))
    tau[1000:, 0] = LIMIT[0]  # no band power: a constant torque at the limit
    v = verdict(_log(tau), tau_limit=LIMIT)
    assert not v.stable and "sustained saturation" in v.reason
    assert v.saturation_fraction == pytest.approx(1.0)


def test_a_bare_log_needs_the_torque_limits_and_the_criterion_checks_its_fields():
    with pytest.raises(ParameterError, match="tau_limit"):
        verdict(_sine_on_joint3(1.0, 1.0))
    with pytest.raises(ParameterError, match="saturation_fraction"):
        StabilityCriterion(saturation_fraction=1.5)
    with pytest.raises(ParameterError, match="window_s"):
        StabilityCriterion(window_s=0.0)


def test_the_stiff_hinge_limit_cycle_is_called_unstable_though_the_run_never_stops():
    # the object on a stiff torsional hinge at E (a 217 Hz coupled mode), the operator idle:
    # the torques chatter between their limits while the state stays in range
    sc = load_scenario("E1", ["run.duration=3.0", "operator.waypoints=[]",
                              "testbed.flange_stiffness=20000", "testbed.flange_damping=0.5"])
    res = run_scenario(sc)
    assert not res.diverged and sum(res.warnings.values()) == 0
    v = verdict(res)
    assert v.bounded and v.oscillating and not v.stable
    assert v.saturation_fraction > 0.5 and v.torque_band_ratio > 0.5
    assert v.port_power_W > 1.0  # the robot pushes energy into the person's hand


@pytest.mark.parametrize("name", ["E1", "E2"])
def test_the_default_runs_are_called_stable(name):
    res = run_scenario(load_scenario(name))
    v = verdict(res)
    assert v.stable and v.conclusive and v.reason == "" and not v.growing
    assert v.run_length_s == pytest.approx(10.0)
    assert v.torque_band_ratio < 0.5 * v.criterion.torque_band_ratio
    assert not v.growth_rate_per_s >= 0.5 * v.criterion.growth_rate  # NaN: never above floors


# ---------------------------------------------------------------- growth below the band
DT_G = 0.001


def _hand_log(p_dev, theta_dev, p_ideal, theta_ideal):
    """A log whose hand is the ideal hand (position p_ideal (n, 3) m, turned theta_ideal
    about Z_O) moved by p_dev (n, 3) and turned theta_dev (n,) more about Z_O, and the ideal
    run; everything else at rest. Returns (log, ideal)."""
    from odv.experiments.runner import IdealResult

    n = p_dev.shape[0]
    log = _log(np.zeros((n, 3)), dt=DT_G)
    t = log["t"].copy()

    def quat_z(a):
        return np.column_stack([np.cos(a / 2), 0 * a, 0 * a, np.sin(a / 2)])

    p_H = p_ideal + p_dev
    for i, c in enumerate("xyz"):
        log.data[:n, log.index[f"{c}_H"]] = p_H[:, i]
    q_H = quat_z(theta_ideal + theta_dev)
    for i, c in enumerate("wxyz"):
        log.data[:n, log.index[f"q{c}_H"]] = q_H[:, i]
    return log, IdealResult(t, p_ideal, quat_z(theta_ideal), theta_ideal)


def _growing(sigma, f=3.0, duration=8.0, A=2e-3, what="position"):
    """The hand off an ideal one at rest by A exp(sigma t) sin(2 pi f t) along X_O (m) or
    about Z_O (rad)."""
    t = DT_G * np.arange(1, int(round(duration / DT_G)) + 1)
    x = A * np.exp(sigma * t) * np.sin(2 * np.pi * f * t)
    zero3, zero = np.zeros((t.size, 3)), np.zeros(t.size)
    if what == "position":
        return _hand_log(np.column_stack([x, zero, zero]), zero, zero3, zero)
    return _hand_log(zero3, x, zero3, zero)


@pytest.mark.parametrize("what,A", [("position", 2e-3), ("orientation", 0.02)])
def test_an_oscillation_growing_faster_than_the_threshold_is_flagged_at_its_rate(what, A):
    # windows of 1 s hold whole periods at 3 Hz and start half a period apart, where sin^2
    # is the same: the RMS about the mean grows by exactly exp(sigma) per window
    log, ideal = _growing(0.5, A=A, what=what)
    v = verdict(log, tau_limit=LIMIT, ideal=ideal)
    c = v.criterion
    assert v.bounded and v.growing and v.oscillating and not v.stable
    assert v.growth_rate_per_s == pytest.approx(0.5, rel=1e-3)
    # every window above the floor from the first: growth 0.5-1.5 ... 3.5-4.5 s
    assert v.onset_s == pytest.approx(c.skip_s)
    assert v.detection_s == pytest.approx(c.skip_s + (c.growth_windows + 1) * c.growth_window_s)
    assert f"growing oscillation (hand {what} against the ideal object, 0.50 /s)" in v.reason


def test_slower_growth_decay_and_growth_below_the_floor_are_not_flagged():
    for sigma in (0.2, 0.0, -0.3):  # 2 cm: above the floor to the end
        log, ideal = _growing(sigma, A=0.02)
        v = verdict(log, tau_limit=LIMIT, ideal=ideal)
        assert v.stable and not v.growing, (sigma, v.reason)
        assert v.growth_rate_per_s == pytest.approx(sigma, abs=1e-3)
    # growing at 1 /s but from 1 um: 25 um after 8 s, below the 1 mm floor
    log, ideal = _growing(1.0, A=1e-6)
    v = verdict(log, tau_limit=LIMIT, ideal=ideal)
    assert v.stable and np.isnan(v.growth_rate_per_s)
    # the same growth from 0.1 mm is flagged once four windows in a row are above the floor:
    # the RMS over [a, a + 1] of A e^t sin is A e^a sqrt((e^2 - 1) / 4) = 1.26 A e^a, 0.57 mm
    # for the window from 1.5 s and 1.5 mm for the one from 2.5 s
    log, ideal = _growing(1.0, A=1e-4)
    v = verdict(log, tau_limit=LIMIT, ideal=ideal)
    assert v.growing and v.onset_s == pytest.approx(2.5) and v.detection_s == pytest.approx(6.5)


def test_a_large_bounded_motion_is_not_growth():
    """The ideal hand lifts 0.3 m and turns 1 rad, minimum-jerk in 2 s, and back; the hand
    lags it by 50 ms, sits 5 mm and 0.05 rad off it and rings at 2 Hz with 5 mm and 0.05 rad
    that never grow: a large deviation that rises and falls with the motion, not growth."""
    t = DT_G * np.arange(1, 10001)

    def min_jerk(t, t0, T):
        s = np.clip((t - t0) / T, 0.0, 1.0)
        return 10 * s**3 - 15 * s**4 + 6 * s**5

    def intent(t):
        return min_jerk(t, 0.5, 2.0) - min_jerk(t, 5.0, 2.0)

    zero = np.zeros(t.size)
    p_ideal = np.column_stack([zero, zero, 0.3 * intent(t)])
    ring = np.sin(2 * np.pi * 2.0 * t)
    p_dev = np.column_stack([0.005 + 0.005 * ring, zero, 0.3 * (intent(t - 0.05) - intent(t))])
    th_dev = 0.05 + 0.05 * ring + (intent(t - 0.05) - intent(t))
    log, ideal = _hand_log(p_dev, th_dev, p_ideal, intent(t))
    assert np.abs(p_dev[:, 2]).max() > 0.01  # a deviation of centimetres during the lift
    v = verdict(log, tau_limit=LIMIT, ideal=ideal)
    assert v.stable and not v.growing, v.reason
    assert v.growth_rate_per_s < 0.5 * v.criterion.growth_rate


def test_e3_lifts_growing_turn_is_called_unstable():
    """E3_lift (the 1 kg box on the 6-joint arm, DOB) with Table III's Q at 10 Hz: the
    hand's tilt about X_O, a 3.2 Hz mode, grows by about 1.6 per second from the start; left
    to run on, the arm diverges (joint speed) at 10.8 s. At the scenario's own 15 Hz it does
    not grow."""
    res = run_scenario(load_scenario("E3_lift", ["run.duration=5.5",
                                                 f"observer.q_omega_n={2 * np.pi * 10}"]))
    assert not res.diverged
    v = verdict(res)
    assert v.bounded and v.growing and not v.stable
    assert "hand orientation" in v.reason
    assert 0.35 < v.growth_rate_per_s < 0.6
    assert v.detection_s == pytest.approx(5.5)
    own = verdict(run_scenario(load_scenario("E3_lift", ["run.duration=5.5"])))
    assert own.stable and not own.growing, own.reason


def test_port_energy_is_the_integral_of_the_hands_power():
    # independent of the loop's sum: F_a at H (logged in H axes) rotated to O with
    # R_OH = Rz(phi_E) R_EB, on H's velocity and the heading rate, by the trapezoid rule
    res = run_scenario(load_scenario("E2", ["run.duration=3.0"]))
    log = res.log
    t, phi = log["t"], log["phi_E"]
    F_H = log.group("F_a_H_true_fx")
    P = np.zeros(t.size)
    vx, vy, wz = np.gradient(log["x_H"], t), np.gradient(log["y_H"], t), np.gradient(phi, t)
    for k in range(t.size):
        c, s = np.cos(phi[k]), np.sin(phi[k])
        R_OH = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ L.R_EB
        f, n = R_OH @ F_H[k, :3], R_OH @ F_H[k, 3:]
        P[k] = f[0] * vx[k] + f[1] * vy[k] + n[2] * wz[k]
    E = log["port_energy"]
    expected = E[0] + np.concatenate([[0.0], np.cumsum(0.5 * (P[1:] + P[:-1]) * np.diff(t))])
    assert np.max(np.abs(E)) > 0.05  # the operator really does work on the object
    assert np.max(np.abs(E - expected)) < 0.02 * np.max(np.abs(E))


def _prepared(*sets):
    from odv.experiments.runner import prepare

    return prepare(load_scenario("E1", ["run.duration=1.0", "operator.waypoints=[]", *sets]))


def test_torque_delay_applies_the_torque_of_whole_periods_earlier():
    run = _prepared("testbed.torque_delay_steps=3")
    ctrl, act = run.plant.data.ctrl, run.plant._act
    tau0 = run.se("tau").copy()
    applied = []
    for k in range(6):
        run.se("tau")[:] = tau0 + k + 1.0
        run.plant_period()
        applied.append(ctrl[act].copy())
    # periods 0-2 still apply the start torque; period k >= 3 applies the command of k - 3
    for k in range(6):
        expected = tau0 if k < 3 else tau0 + (k - 3) + 1.0
        assert np.allclose(applied[k], np.clip(expected, -LIMIT, LIMIT))


def test_the_drive_is_a_first_order_lag_at_the_physics_rate():
    f_c, h = 50.0, 0.0005
    run = _prepared(f"testbed.actuator_bandwidth_hz={f_c}")
    ctrl, act = run.plant.data.ctrl, run.plant._act
    tau0 = run.se("tau").copy()
    run.se("tau")[:] = tau0 + 1.0  # a step of 1 N m on every joint
    run.plant_period()
    # 4 substeps of y += a (u - y), a = 1 - exp(-2 pi f_c h): y = 1 - exp(-2 pi f_c 4 h)
    assert np.allclose(ctrl[act] - tau0, 1.0 - np.exp(-2 * np.pi * f_c * 4 * h), rtol=1e-12)


def test_the_sensors_own_low_pass_is_first_order_at_the_sampling_period():
    from odv.sim.sensors import ForceTorqueSensor, ForceTorqueSensorParams

    ideal = ForceTorqueSensorParams.ideal()
    f_c, dt = 20.0, 0.002
    sensor = ForceTorqueSensor(ForceTorqueSensorParams(**{
        **{k: getattr(ideal, k) for k in ("delay_samples", "noise_std", "bias", "resolution",
                                          "range")}, "lowpass_hz": f_c}), dt)
    sensor.step(np.zeros(6))  # starts the filter at rest
    out = [sensor.step(np.ones(6))[2] for _ in range(10)]
    a = 1.0 - np.exp(-2 * np.pi * f_c * dt)
    assert np.allclose(out, 1.0 - (1.0 - a) ** np.arange(1, 11), rtol=1e-12)


def test_co_contraction_stiffens_the_arm_and_keeps_its_damping_ratio():
    from odv.sim.operator import OperatorParams

    relaxed, tense = OperatorParams(), OperatorParams(co_contraction=4.0)
    assert tense.arm_natural_frequency == pytest.approx(2.0 * relaxed.arm_natural_frequency)
    from odv.sim import kernels as K
    from odv.sim.operator import Operator

    P0, P1 = Operator(relaxed, 0.0005).P, Operator(tense, 0.0005).P
    # damping ratio D / (2 sqrt(K m)) unchanged: D doubles when K quadruples
    assert P1[K.OP_KA] == pytest.approx(4.0 * P0[K.OP_KA])
    assert P1[K.OP_DA] == pytest.approx(2.0 * P0[K.OP_DA])
    assert P1[K.OP_KW] == pytest.approx(4.0 * P0[K.OP_KW])
    with pytest.raises(ParameterError, match="co_contraction"):
        OperatorParams(co_contraction=0.0)


@pytest.mark.parametrize("n, order, band_hz, fs", [(5000, 4, 8.0, 500.0), (4, 4, 8.0, 500.0),
                                                  (300, 3, 40.0, 1000.0), (57, 1, 2.0, 250.0)])
def test_zero_phase_highpass_is_scipys_bit_for_bit(n, order, band_hz, fs):
    """The verdict's high-pass without scipy.signal: sosfiltfilt of butter's sections, the
    same doubles, on one signal and on columns."""
    import scipy.signal as sig

    from odv.experiments.zero_phase import highpass

    rng = np.random.default_rng(n)
    x = np.cumsum(rng.normal(size=(n, 3)), axis=0) + 50.0 * np.sin(np.arange(n) / 3.0)[:, None]
    sos = sig.butter(order, band_hz, btype="highpass", fs=fs, output="sos")
    pad = min(n - 1, 3 * 2 * sos.shape[0] + 1)
    assert np.array_equal(highpass(x, order, band_hz, fs, pad),
                          sig.sosfiltfilt(sos, x, axis=0, padlen=pad))
    assert np.array_equal(highpass(x[:, 1], order, band_hz, fs, pad),
                          sig.sosfiltfilt(sos, x[:, 1], padlen=pad))
    assert np.array_equal(highpass(x, order, band_hz, fs, 0),
                          sig.sosfiltfilt(sos, x, axis=0, padlen=0))
