"""Issue 7 in MuJoCo: identify the held object from the simulated excitation, then use it.

Objects are built from geometry (a rod and a spherical weight, parallel-axis theorem here, not
in odv); the truth is also read back from the plant. Requirements (issue 7): mass 2 %, COM
5 mm, vertical inertia 5 %; E1/E2 figures of merit with the identified parameters within 10 %
of those with the true ones.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from odv.cli.main import main
from odv.errors import ParameterError
from odv.estimation.observer import HandlingWrenchObserver
from odv.experiments.metrics import compute_metrics
from odv.experiments.runner import make_plant, run_scenario, simulate_ideal
from odv.experiments.scenario import load_scenario
from odv.identification.experiment import (
    IdentificationRunParams,
    identify_in_simulation,
    observer_overrides,
    observer_overrides_from_toml,
    run_excitation,
    static_payload_guess,
)

R_EB = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, -1.0], [-1.0, 0.0, 0.0]])


def rod_with_weight(weight_mass, weight_centre_E, rod_mass=0.372, length=0.41,
                    rod_radius=0.006, weight_radius=0.03):
    """Mass, COM (in E) and inertia about the COM in B axes of a rod from E along -Y_E
    (solid cylinder) with a solid spherical weight."""
    c_r = np.array([0.0, -length / 2, 0.0])
    c_w = np.asarray(weight_centre_E, float)
    m = rod_mass + weight_mass
    c = (rod_mass * c_r + weight_mass * c_w) / m
    It = rod_mass * (length**2 / 12 + rod_radius**2 / 4)
    I_r = np.diag([It, rod_mass * rod_radius**2 / 2, It])
    I_w = 0.4 * weight_mass * weight_radius**2 * np.eye(3)

    def pa(mi, d):
        return mi * (d @ d * np.eye(3) - np.outer(d, d))

    I_E = I_r + pa(rod_mass, c_r - c) + I_w + pa(weight_mass, c_w - c)
    return m, c, R_EB.T @ I_E @ R_EB


def _arr(a):
    return "[" + ", ".join(repr(float(x)) for x in np.ravel(a)) + "]"


def _section(name, obj):
    m, c, I = obj
    return [f"{name}.mass={m}", f"{name}.p_EB_E={_arr(c)}",
            f"{name}.inertia_B=[" + ", ".join(_arr(r) for r in I) + "]"]


OBJECTS = {
    "rod": None,  # the packaged model's rod (Table III)
    "heavy": rod_with_weight(2.128, (0.0, -0.41, 0.0)),  # 2.5 kg
    # weight moved sideways (X_E) so that the COM is 40 mm off the rod's axis
    "off_axis": rod_with_weight(0.748, (0.040 * 1.12 / 0.748, -0.41, 0.0)),
}


def _object_overrides(name):
    obj = OBJECTS[name]
    return [] if obj is None else _section("object", obj)


def _true_observer_overrides(name):
    obj = OBJECTS[name]
    return [] if obj is None else _section("observer", obj)


_CACHE: dict = {}


def identified(name):
    if name not in _CACHE:
        _CACHE[name] = identify_in_simulation(load_scenario("E1", _object_overrides(name)))
    return _CACHE[name]


# ------------------------------------------------------------------ pieces ---------------
def test_objects_differ_from_the_rod_and_reach_the_plant():
    m, c, I = OBJECTS["heavy"]
    assert m == pytest.approx(2.5)
    m2, c2, _ = OBJECTS["off_axis"]
    assert m2 == pytest.approx(1.12) and math.hypot(c2[0], c2[2]) == pytest.approx(0.040)
    # the plant simulates what the [object] section says (truth read back from MuJoCo)
    res = identified("off_axis")
    assert res.truth.mass == pytest.approx(m2)
    assert np.allclose(res.truth.p_EB_E, c2)
    assert res.truth.inertia_B(R_EB) == pytest.approx(OBJECTS["off_axis"][2], abs=1e-12)


def test_static_payload_guess_from_statics():
    # R1-R2 at rest: f = -m g_E, n = c x f; only c across gravity is seen
    m, c = 1.7, np.array([0.03, -0.25, 0.01])
    f = np.array([0.0, 0.0, m * 9.81])
    mass, p, inertia = static_payload_guess(np.concatenate([f, np.cross(c, f)]))
    assert mass == pytest.approx(m) and p == pytest.approx((c[0], c[1], 0.0))
    assert inertia == (0.0, 0.0, 0.0)
    assert static_payload_guess(np.zeros(6)).mass == 0.0
    # a tilted sensor (gravity along -Z_O seen in E axes rotated 0.7 rad about X_E)
    a = 0.7
    g_E = 9.81 * np.array([0.0, -np.sin(a), -np.cos(a)])
    f = -m * g_E
    mass, p, _ = static_payload_guess(np.concatenate([f, np.cross(c, f)]), g_E)
    u = -g_E / 9.81
    assert mass == pytest.approx(m)
    assert np.allclose(p, c - u * (u @ c))


def test_run_params_are_validated():
    with pytest.raises(ParameterError, match="payload"):
        IdentificationRunParams(payload="guess")
    with pytest.raises(ParameterError, match="n_periods"):
        IdentificationRunParams(n_periods=0)
    with pytest.raises(ParameterError, match="payload_p_EP_E"):
        IdentificationRunParams(payload_p_EP_E=(0.0, 0.1))
    with pytest.raises(ParameterError, match="envelope_E"):
        IdentificationRunParams(envelope_E=((0.0, 0.1),))


# ------------------------------------------------------------------ acceptance -----------
@pytest.mark.parametrize("name", list(OBJECTS))
def test_identified_within_requirements(name):
    res = identified(name)
    e = res.report.errors
    assert abs(e["mass_rel"]) < 0.02
    assert e["com_m"] < 0.005
    assert abs(e["I_zz_rel"]) < 0.05
    # informative and safe on the true simulated motion
    rep = res.report
    assert rep.rank == 13 and np.isfinite(rep.condition_number)
    assert rep.within_limits, rep.limits
    assert rep.limits["speed"]["max_point_speed_m_s"] <= 0.25
    assert rep.mujoco_warnings == 0
    # the sensor bias (not known to the fit) is found on the force axes
    assert np.allclose(rep.estimate["bias_E"][:2], rep.truth["bias_E"][:2], atol=0.02)


def test_payload_on_the_7_joint_arm_identified():
    """The same code on the Panda of panda_mass (its MJCF file's kinematics, dynamics and
    limits; 1 kHz; its sensor and encoders) with an off-axis 1.5 kg payload: the arm's default
    excitation (no stored design) rotates E in 3-D, so all 16 unknowns are identifiable."""
    obj = ["object.mass=1.5", "object.p_EB_E=[0.03, -0.02, 0.08]",
           "object.inertia_B=[4.0e-3, 3.0e-3, 2.0e-3]"]
    res = identify_in_simulation(load_scenario("panda_mass", obj))
    assert res.truth.mass == pytest.approx(1.5)
    assert np.allclose(res.truth.p_EB_E, [0.03, -0.02, 0.08])
    rep = res.report
    assert rep.rank == 16 and len(rep.identifiable_names) == 16
    e = rep.errors
    assert abs(e["mass_rel"]) < 0.02
    assert e["com_m"] < 0.002
    assert rep.within_limits, rep.limits
    assert rep.limits["speed"]["max_point_speed_m_s"] <= 0.25
    assert rep.limits["joints"]["limit_min_rad"][3] == pytest.approx(-3.0718)  # from the file
    assert rep.mujoco_warnings == 0
    assert len(rep.tracking["max_abs_joint_error_rad"]) == 7
    # the whole sensor bias is found (gravity turns in E)
    assert np.allclose(rep.estimate["bias_E"][:3], rep.truth["bias_E"][:3], atol=0.03)
    assert np.allclose(rep.estimate["bias_E"][3:], rep.truth["bias_E"][3:], atol=0.002)
    # the observer's parameters are written in the scenario's B axes (identity here)
    assert np.array_equal(res.R_EB, np.eye(3))
    assert res.identified.observer_params(res.R_EB)["mass"] == pytest.approx(1.5, rel=0.02)


def test_tracking_without_payload_model_still_works():
    """The tracking model knows nothing of the object (payload none): stiffer feedback keeps
    the joints within 10 mrad and the identification within requirements."""
    sc = load_scenario("E1", _object_overrides("heavy"))
    res = identify_in_simulation(sc, IdentificationRunParams(payload="none", bandwidth_hz=30.0))
    assert max(res.report.tracking["max_abs_joint_error_rad"]) < 0.03
    assert abs(res.report.errors["mass_rel"]) < 0.02 and res.report.errors["com_m"] < 0.005
    assert abs(res.report.errors["I_zz_rel"]) < 0.05


def test_identified_toml_loads_and_observer_is_zero_at_rest(tmp_path):
    res = identified("heavy")
    path = tmp_path / "identified_object.toml"
    res.identified.write_toml(path)
    ov = observer_overrides_from_toml(str(path))
    assert ov == observer_overrides(res.identified)
    sc = load_scenario("E1", _object_overrides("heavy") + ov)
    assert sc.observer.mass == pytest.approx(res.identified.parameters.mass)
    assert sc.observer.method == "dob"  # the rest of [observer] is kept

    plant = make_plant(sc)
    R_OE, _ = plant.pose_OE()
    F = plant.sensor_wrench_E()  # true wrench at rest (no sensor bias)

    def at_rest(params):
        obs = HandlingWrenchObserver(params, sc.run.control_dt)
        obs.reset(R_OE)
        for _ in range(500):
            est = obs.step(F, R_OE, np.zeros(3), np.zeros(3))
        return est

    est = at_rest(sc.observer)
    # bound from the requirements: 2 % of the weight, 5 mm x weight
    W = 2.5 * 9.81
    assert np.abs(est[:3]).max() < 0.02 * W
    assert np.abs(est[3:]).max() < 0.005 * W
    # and it can fail: the paper's rod parameters on this object report a phantom force
    wrong = at_rest(load_scenario("E1").observer)
    assert np.abs(wrong[:3]).max() > 10 * np.abs(est[:3]).max()


FOM = (("tracking", "position_rms_m"), ("tracking", "heading_rms_rad"),
       ("fidelity", "hand_path_nrms"), ("fidelity", "heading_nrms"))


@pytest.mark.parametrize("name", list(OBJECTS))
def test_e1_e2_figures_of_merit_with_identified_parameters(name):
    ident_ov = observer_overrides(identified(name).identified)
    for exp in ("E1", "E2"):
        base = ["run.duration=4.0"] + _object_overrides(name)
        sc_true = load_scenario(exp, base + _true_observer_overrides(name))
        sc_id = load_scenario(exp, base + ident_ov)
        ideal = simulate_ideal(sc_true)
        m_true = compute_metrics(run_scenario(sc_true), ideal)
        m_id = compute_metrics(run_scenario(sc_id), ideal)
        assert not m_id["stability"]["diverged"]
        pairs = [(m_true[s][k], m_id[s][k], f"{s}.{k}") for s, k in FOM]
        pairs += [(m_true["estimate"][c]["nrms_raw"], m_id["estimate"][c]["nrms_raw"],
                   f"estimate.{c}") for c in ("fy", "fz", "nx")]
        checked = 0
        for a, b, label in pairs:
            if not np.isfinite(a):  # e.g. heading nrms in E1: the ideal object does not turn
                continue
            assert abs(b - a) <= 0.10 * abs(a), (exp, label, a, b)
            checked += 1
        assert checked >= 6


# ------------------------------------------------------------------ command --------------
def test_cli_identify_writes_files(tmp_path, capsys):
    out = tmp_path / "out"
    rc = main(["identify", "E1", "--periods", "2", "--out", str(out)])
    assert rc == 0
    doc = json.loads((out / "identification.json").read_text())
    assert doc["parameters"]["m"]["identifiable"] is True
    assert doc["parameters"]["I_xx"]["std_error"] is None
    assert doc["report"]["within_limits"] is True
    assert abs(doc["parameters"]["m"]["value"] - 1.12) < 0.02 * 1.12
    sc = load_scenario("E2", observer_overrides_from_toml(str(out / "identified_object.toml")))
    assert sc.observer.mass == pytest.approx(doc["observer"]["mass"])
    printed = capsys.readouterr()
    assert "| mass [kg] |" in printed.out and "condition number" in printed.out
    assert "identify:" in printed.err


def test_cli_identify_bad_input(tmp_path, capsys):
    assert main(["identify", str(tmp_path / "missing.toml")]) == 2
    assert main(["identify", "E1", "--set", "object.mass=2.0", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert all(line.startswith("error:") for line in err) and len(err) == 2


def test_an_excitation_too_long_for_the_limits_is_refused_before_any_run(tmp_path, capsys):
    # --limit identify_periods raised: the log of 1e6 periods (2e9 rows, 1.4 TiB) is still
    # bounded by log_rows, on one line before the excitation starts
    out = tmp_path / "out"
    assert main(["identify", "E1", "--limit", "identify_periods=1e9", "--periods", "1000000",
                 "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: --periods: n_periods: ") and "\n" not in err, err
    assert "--limit log_rows=N" in err and not out.exists()
    run = load_scenario("E1").run
    with pytest.raises(ParameterError, match="hold_s: .* physics steps"):
        IdentificationRunParams(hold_s=1e308).check_size(run)
    with pytest.raises(ParameterError, match="n_periods: .* logged periods"):
        run_excitation(load_scenario("E1"), IdentificationRunParams(settle_s=1e9))
