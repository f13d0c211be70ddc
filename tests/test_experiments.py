"""Short closed-loop E1/E2 runs in MuJoCo: the physics the paper claims, checked against the
simulator's ground truth."""

import json

import numpy as np
import pytest

from odv.cli.main import main
from odv.experiments import layout as L
from odv.experiments.metrics import compute_metrics, filtered_truth
from odv.experiments.reproduce import IDEAL_SENSOR
from odv.experiments.runner import run_scenario, simulate_ideal
from odv.experiments.scenario import builtin_scenarios, load_scenario


def _run(name, *sets, duration=3.0):
    sc = load_scenario(name, [f"run.duration={duration}", *sets])
    return sc, run_scenario(sc)


@pytest.fixture(scope="module")
def e1_ideal():
    return _run("E1", *IDEAL_SENSOR)


@pytest.fixture(scope="module")
def e2_realistic():
    sc, res = _run("E2")
    return sc, res, simulate_ideal(sc)


def test_builtin_scenarios_ship_e1_and_e2():
    assert {"E1", "E2"} <= set(builtin_scenarios())


def test_runs_are_finite_and_mujoco_stays_silent(e1_ideal, e2_realistic):
    for res in (e1_ideal[1], e2_realistic[1]):
        assert not res.diverged
        assert sum(res.warnings.values()) == 0
        assert np.all(np.isfinite(res.log.data[: res.log.n]))
        assert res.log.n == res.scenario.run.n_steps


def test_dob_estimate_is_the_true_wrench_through_q_with_an_ideal_sensor(e1_ideal):
    # With an ideal sensor the only difference is the Q filter (and the one-period hold):
    # against the Q-filtered truth the error must be a small fraction of the wrench.
    m = compute_metrics(e1_ideal[1])
    assert m["estimate"]["fz"]["rms_truth"] > 2.0  # the operator really pushes along Z_B
    assert m["estimate"]["fz"]["nrms_vs_filtered"] < 0.02
    assert m["estimate"]["nx"]["nrms_vs_filtered"] < 0.05


def test_easy_estimate_misses_the_objects_inertia_along_ZB():
    sc, res = _run("E1", *IDEAL_SENSOR, 'observer.method="easy"')
    m = compute_metrics(res)
    log = res.log
    # the easy estimate's error is the rod's (filtered) inertial force m z_ddot_B
    err = log["F_Ba_B_hat_fz"] - filtered_truth(res, "fz")
    inertial = sc.observer.mass * log["a_bar_B_z"]
    assert np.sqrt(np.mean(inertial**2)) > 0.1
    np.testing.assert_allclose(np.sqrt(np.mean(err**2)), np.sqrt(np.mean(inertial**2)),
                               rtol=0.25)
    assert m["estimate"]["fz"]["nrms_vs_filtered"] > 0.03


def test_the_q_filtered_truth_is_scipys_lfilter_of_the_truth():
    """metrics' reference: the true wrench through the observer's own discrete Q (eq. 23),
    from the steady state of the first sample; scipy's lfilter of the same filter agrees."""
    import scipy.signal as sig

    from odv.estimation.filters import discretise, q_filter_coeffs

    sc, res = _run("E2", duration=0.5)
    obs = sc.observer
    for c, i in (("fy", 7), ("fz", 8), ("nx", 9)):
        num, den = discretise(q_filter_coeffs(obs.q_omega_n[i], obs.q_zeta[i]),
                              sc.run.control_dt, obs.discretisation)
        x = res.log[f"F_Ba_B_true_{c}"]
        ref = sig.lfilter(num, den, x, zi=sig.lfilter_zi(num, den) * x[0])[0]
        assert np.abs(ref).max() > 0.1
        np.testing.assert_allclose(filtered_truth(res, c), ref, rtol=0,
                                   atol=1e-12 * np.abs(ref).max())


def test_e2_object_turns_about_C_like_the_virtual_disc(e2_realistic):
    sc, res, ideal = e2_realistic
    log = res.log
    turn = np.ptp(log["phi_E"])
    assert turn > 0.2  # the operator turns it by more than 10 degrees
    # the real object's G (a point on it) stays on the spindle C while it turns
    phi = log["phi_E"]
    c, s = np.cos(phi), np.sin(phi)
    x_G = log["x_E"] + c * L.p_EG_E[0] - s * L.p_EG_E[1]
    y_G = log["y_E"] + s * L.p_EG_E[0] + c * L.p_EG_E[1]
    drift = np.hypot(x_G - x_G[0], y_G - y_G[0]).max()
    hand_travel = np.hypot(log["x_H"] - log["x_H"][0], log["y_H"] - log["y_H"][0]).max()
    assert drift < 0.1 * hand_travel
    # and the operator's motion matches what the ideal disc would give within 10 %
    m = compute_metrics(res, ideal)
    assert m["fidelity"]["heading_nrms"] < 0.1
    assert m["fidelity"]["hand_path_nrms"] < 0.1


def test_simulate_command_writes_log_metrics_and_figures(tmp_path, capsys):
    out = tmp_path / "run"
    code = main(["simulate", "E2", "--set", "run.duration=0.5", "--out", str(out),
                 "--no-ideal"])
    assert code == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["stability"]["diverged"] is False
    header = (out / "log.csv").read_text().splitlines()[0]
    assert header.startswith("t [s],q1 [rad]")
    assert (out / "fig13_estimate_at_H.png").stat().st_size > 1000


@pytest.mark.parametrize(
    "args, message",
    [
        (["simulate", "E3"], "error: E3: not a scenario file or a built-in name"),
        (["simulate", "E1", "--set", "run.duraton=1"],
         "run.duraton: unknown key; did you mean 'duration'?"),
        (["simulate", "E1", "--set", "virtual_object.mass=-1"],
         "virtual_object.mass: must be > 0 kg (got -1)"),
        (["simulate", "E1", "--set", "run.control_dt=0.0013"],
         "run.control_dt: must be a whole multiple of physics_dt"),
    ],
)
def test_simulate_rejects_bad_input_with_one_line_and_exit_2(args, message, capsys, tmp_path):
    code = main([*args, "--out", str(tmp_path / "x")])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert message in err and err.startswith("error: ") and "\n" not in err
    assert not (tmp_path / "x").exists()


def test_supervised_run_reports_an_injected_fault_in_the_metrics():
    from odv.experiments.faults import Fault

    sc = load_scenario("E2", ["run.duration=3.0", "supervisor.enabled=true"])
    res = run_scenario(sc, faults=(Fault("nan_burst", 0.5, 0.04),))
    m = compute_metrics(res)
    assert m["supervisor"]["fault_counts"]["ft_nonfinite"] >= 1
    assert m["supervisor"]["events"][0]["cause"].startswith("ft_nonfinite")
    assert m["supervisor"]["final_mode"] == "normal"  # recovered after the burst
    assert np.all(np.isfinite(res.log.group("tau1", 3)))
    assert sum(res.warnings.values()) == 0


def test_the_layout_figure_command_draws_and_its_help_writes_nothing(tmp_path, monkeypatch):
    from odv.experiments.layout_figure import main

    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as exit_:
        main(["--help"])
    assert exit_.value.code == 0 and not list(tmp_path.iterdir())  # no '--help.png'
    for bad in (str(tmp_path), str(tmp_path / "layout"), str(tmp_path / "d.png")):
        (tmp_path / "d.png").mkdir(exist_ok=True)
        with pytest.raises(SystemExit) as exit_:
            main([bad])  # a directory, no image suffix (matplotlib would write layout.png)
        assert exit_.value.code == 2
    (tmp_path / "d.png").rmdir()
    assert not list(tmp_path.iterdir())
    assert main([str(tmp_path / "layout.png")]) == 0
    assert (tmp_path / "layout.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
