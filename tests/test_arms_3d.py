"""The method on 6- and 7-joint arms in 3-D: the testbeds' models, and short runs of the 3-D
scenarios (E1_3D, E2_3D on the 7-joint arm, E3_lift on the 6-joint arm, E4_beam)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from odv.experiments.metrics import compute_metrics
from odv.experiments.runner import make_cycle, make_plant, run_scenario, simulate_ideal
from odv.experiments.scenario import load_scenario
from odv.experiments.stability import verdict


@pytest.mark.parametrize("name", ["E1_3D", "E3_lift"])
def test_the_controllers_model_is_the_plants(name):
    """The nominal model the controller evaluates (with the object the observer assumes)
    against the simulated plant (with the real object): M(q) and c(q, qd) to 1e-9 at random
    states within the joint ranges."""
    sc = load_scenario(name)
    plant, robot = make_plant(sc), make_cycle(sc).robot
    m, d = plant.model, plant.data
    rng = np.random.default_rng(7)
    for _ in range(5):
        q = rng.uniform(robot.q_min, robot.q_max)
        qd = rng.uniform(-1.0, 1.0, robot.n)
        plant.reset(q, qd)
        mujoco.mj_forward(m, d)
        M = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, d, M)
        dof = plant._dadr
        ev = robot.evaluate(q, qd)
        np.testing.assert_allclose(ev.M, M[np.ix_(dof, dof)], rtol=0, atol=1e-9)
        np.testing.assert_allclose(ev.c, d.qfrc_bias[dof], rtol=0, atol=1e-9)


RUNS = {"E1_3D": 3.0, "E2_3D": 3.0, "E3_lift": 3.5, "E4_beam": 3.0}


@pytest.fixture(scope="module", params=sorted(RUNS))
def run(request):
    name = request.param
    sc = load_scenario(name, [f"run.duration={RUNS[name]}"])
    res = run_scenario(sc)
    return name, res, compute_metrics(res, simulate_ideal(sc))


def test_runs_clean_and_stable(run):
    name, res, _ = run
    assert not res.diverged, res.divergence_reason
    assert sum(res.warnings.values()) == 0
    assert np.all(np.isfinite(res.log.data[: res.log.n]))
    assert res.controller_counters["saturation_count"] == 0
    v = verdict(res)
    assert v.stable, v


def test_all_six_components_are_rendered(run):
    assert run[1].rendered == ("fx", "fy", "fz", "nx", "ny", "nz")


def test_the_estimate_follows_the_filtered_true_wrench(run):
    """The operator's force, estimated with the realistic sensor (noise, quantisation, a
    residual bias of 0.25 N after taring), within 10 % RMS of the true force through the
    observer's Q; most of what is left is that bias (docs/arms_3d.md)."""
    f = run[2]["estimate_norm"]["force"]
    assert f["rms_truth"] > 1.0
    assert f["nrms_vs_filtered"] < 0.10, f


def test_without_sensor_bias_the_estimate_is_within_3_percent():
    sc = load_scenario("E1_3D", ["run.duration=3.0", "sensor.bias=[0, 0, 0, 0, 0, 0]"])
    m = compute_metrics(run_scenario(sc))
    assert m["estimate_norm"]["force"]["nrms_vs_filtered"] < 0.03


def test_the_operator_moves_it_and_feels_the_virtual_object(run):
    name, _, m = run
    f = m["fidelity"]
    assert f["ideal_hand_excursion_rms_m"] > 0.01
    assert f["hand_path_nrms"] < 0.12


def test_the_lifted_box_weighs_what_the_virtual_box_weighs():
    """E3: the operator holds the 4 kg box still (no motion, no feedforward): their hand
    carries the 1 kg virtual box's weight, 9.81 N, not the real 39 N (a bias-free sensor: its
    residual bias, 0.2 N along Z_E, would be felt as weight too)."""
    sc = load_scenario("E3_lift", ["run.duration=2.5", "operator.waypoints=[]",
                                   "operator.feedforward_force=[0.0, 0.0, 0.0]",
                                   "sensor.bias=[0, 0, 0, 0, 0, 0]"])
    res = run_scenario(sc)
    L = res.log
    late = L["t"] > 2.0
    f_up = L["F_a_H_true_fz"][late]  # H has the box's axes, Z_E = Z_H down: up is -f_z
    assert -f_up.mean() == pytest.approx(9.81, rel=0.005)
    assert np.abs(L["F_m_E_meas_fz"]).max() > 30.0  # the sensor carries the real box


def test_inertia_ratio_of_a_body_against_itself_is_one_and_E4s_is_below_one():
    """The least generalised eigenvalue of the virtual and real spatial inertias about G:
    E3's free 1 kg box against the 4 kg box (same centre, scaled inertia) is exactly 1/4;
    E4's virtual beam, its mass at the pivot, is lighter than the real beam (centre 0.4 m
    out) in the direction coupling the pivot's translation with the turn. There, with the
    virtual (1 kg, I = 0.2133 kg m^2 about the pivot) against the real (1 kg at c = 0.4 m,
    the same I about the pivot): det(diag(m, I) - l [[m, m c], [m c, I]]) = 0 gives
    l = sqrt(I) / (sqrt(I) + c sqrt(m))."""
    from odv.experiments.report_3d import inertia_ratio

    assert inertia_ratio("E3_lift") == pytest.approx(0.25, rel=1e-12)
    s = np.sqrt(0.2133)
    assert inertia_ratio("E4_beam") == pytest.approx(s / (s + 0.4), rel=1e-9)


def test_a_3d_run_gets_figures_of_all_six_components(tmp_path, capsys):
    """`odv simulate` on a 3-D scenario: the estimate in all six components and the hand
    against the ideal object in 3-D (not the SCARA's planar Figs. 12-14), and a summary of
    the force and moment as vectors."""
    from odv.cli.main import main

    out = tmp_path / "e1"
    assert main(["simulate", "E1_3D", "--set", "run.duration=0.3", "--out", str(out)]) == 0
    assert (out / "estimate_at_B.png").stat().st_size > 1000
    assert (out / "hand_vs_ideal.png").stat().st_size > 1000
    assert not list(out.glob("fig1*.png"))
    assert "moment est. nRMS" in capsys.readouterr().out
