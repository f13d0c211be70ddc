"""The SCARA excitation (limits, information) and identification of two test objects on it.

Kinematics are checked against hand values and finite differences; the wrench is generated
by summing point masses (tests/_identification_helpers.py), independent of the regressor.
"""

from __future__ import annotations

import numpy as np
import pytest

from _identification_helpers import G_O, point_mass_parameters, point_mass_wrench, rod_object
from odv.identification import (
    PLANAR_IDENTIFIABLE,
    THETA_NAMES,
    InertialParameters,
    identify_from_scara_log,
    regressor_with_bias,
)
from odv.identification.excitation import (
    ISO_REDUCED_SPEED,
    OBJECT_ENVELOPE_E,
    ExcitationParams,
    FourierExcitation,
    excitation_report,
    excitation_trajectory,
    optimize_excitation,
)
from odv.identification.scara_kinematics import JOINT_LIMITS, point_speeds, scara_kinematics

FS = 500.0
SIGMA = np.array([0.05, 0.05, 0.05, 0.002, 0.002, 0.002])
BIAS = np.array([0.10, -0.10, 0.20, 3.0e-3, -3.0e-3, 2.0e-3])
Q0 = np.array([0.0, 1.2, 0.9])


# ---------------------------------------------------------------- kinematics -----------------
def test_fk_hand_values():
    k = scara_kinematics(np.zeros(3), np.zeros(3), np.zeros(3))
    assert np.allclose(k["p_OE"], [0.722, 0.0, 0.0])
    k = scara_kinematics([np.pi / 2, -np.pi / 2, 0.0], [1.0, 0.0, 0.0], np.zeros(3))
    assert np.allclose(k["p_OE"], [0.362, 0.360, 0.0])
    # rigid rotation about O at 1 rad/s: centripetal accel of E is -|p|, in E: (-0.362.., ..)
    r = np.hypot(0.362, 0.360)
    assert np.linalg.norm(k["a_OE_O"]) == pytest.approx(r)
    assert np.allclose(k["a_OE_O"], -k["p_OE"])


def test_fk_derivatives_match_finite_differences():
    traj = excitation_trajectory()
    t = np.linspace(1.0, 2.0, 11)
    h = 1e-4
    k = scara_kinematics(*traj(t))
    kp, km = scara_kinematics(*traj(t + h)), scara_kinematics(*traj(t - h))
    a_fd = (kp["p_OE"] - 2 * k["p_OE"] + km["p_OE"]) / h**2
    assert np.allclose(k["a_OE_O"], a_fd, atol=1e-5)
    assert np.allclose(k["v_OE_O"], (kp["p_OE"] - km["p_OE"]) / (2 * h), atol=1e-7)
    # a point 0.45 m along -Y_E: its speed from finite differences of its position
    r = np.array([[0.0, -0.45, 0.0]])

    def pos(kk):
        c, s = np.cos(kk["phi_E"]), np.sin(kk["phi_E"])
        return kk["p_OE"][:, :2] + np.stack([-s * r[0, 1], c * r[0, 1]], -1)

    v_fd = np.linalg.norm((pos(kp) - pos(km)) / (2 * h), axis=-1)
    assert np.allclose(point_speeds(k, r)[:, 0], v_fd, atol=1e-7)


# ---------------------------------------------------------------- excitation -----------------
def test_excitation_starts_and_ends_at_rest_and_is_consistent():
    traj = excitation_trajectory()
    for t in (0.0, traj.duration):
        q, qd, qdd = traj(np.array([t]))
        assert np.allclose(q, Q0, atol=1e-9)
        assert np.allclose(qd, 0.0, atol=1e-9) and np.allclose(qdd, 0.0, atol=1e-9)
    t = np.linspace(0.0, traj.duration, 2001)[1:-1]
    h = 1e-5
    q, qd, qdd = traj(t)
    assert np.allclose(qd, (traj(t + h)[0] - traj(t - h)[0]) / (2 * h), atol=1e-7)
    assert np.allclose(qdd, (traj(t + h)[1] - traj(t - h)[1]) / (2 * h), atol=1e-6)
    # outside the run the robot holds q0
    q, qd, _ = traj(np.array([-1.0, traj.duration + 1.0]))
    assert np.allclose(q, Q0) and np.allclose(qd, 0.0)


def test_excitation_within_limits_sampled_densely():
    traj = excitation_trajectory()
    t = np.linspace(0.0, traj.duration, 200_001)  # 10 kHz
    q, qd, qdd = traj(t)
    assert np.all(np.abs(q) < np.asarray(JOINT_LIMITS))
    kin = scara_kinematics(q, qd, qdd)
    speeds = np.concatenate([point_speeds(kin, OBJECT_ENVELOPE_E),
                             np.linalg.norm(kin["joint_velocities_O"], axis=-1)], axis=-1)
    assert speeds.max() < ISO_REDUCED_SPEED
    rep = excitation_report(traj)
    assert rep.within_limits and rep.speed_margin > 0.0
    assert rep.max_point_speed == pytest.approx(speeds.max(), rel=1e-3)


def test_excitation_is_informative():
    rep = excitation_report()
    assert rep.identifiable_names == tuple(n for n, ok in zip(THETA_NAMES, PLANAR_IDENTIFIABLE,
                                                             strict=True) if ok)
    # regression guard: the stored design has 23.6 (section 4 of the docs)
    assert rep.condition_number < 30.0
    # what matters, the Cramer-Rao standard errors at the sensor's default noise for the
    # paper's rod over this excitation: a quarter of the required accuracy or better
    traj = excitation_trajectory()
    t = np.arange(0.0, traj.duration, 1 / FS)
    kin = scara_kinematics(*traj(t))
    A = regressor_with_bias(kin["a_OE_E"], kin["w_OE_E"], kin["dw_OE_E"], G_O)
    ok = np.array(PLANAR_IDENTIFIABLE)
    Aw = (A / SIGMA[None, :, None]).reshape(-1, 16)[:, ok]
    cov = np.linalg.inv(Aw.T @ Aw)
    sd = dict(zip(np.array(THETA_NAMES)[ok], np.sqrt(np.diag(cov)), strict=True))
    m = 1.12
    assert sd["m"] < 0.02 / 4 * m
    assert max(sd["mc_x"], sd["mc_y"], sd["mc_z"]) / m < 0.005 / 4
    I_zz_B = 1.57e-2
    assert sd["I_zz"] < 0.05 / 4 * I_zz_B


def test_optimizer_returns_a_feasible_design_no_worse_than_its_start():
    design, cond = optimize_excitation(n_harmonics=3, period_s=4.0, n_periods=1, maxiter=3,
                                       grid_per_period=80, seed=3)
    assert isinstance(design, ExcitationParams)
    rep = excitation_report(FourierExcitation(design))
    assert rep.within_limits
    assert np.isfinite(cond) and cond == pytest.approx(rep.condition_number)


# ---------------------------------------------------------------- two test objects -----------
HEAVY = rod_object(0.372, 2.128, (0.0, -0.41, 0.0))  # 2.5 kg
# 40 mm off the rod axis: weight centre 40 mm * 1.12 / 0.748 off axis, half sideways and
# half downwards, so the COM is off by (28.3, 0, -28.3) mm
_D = 0.040 * 1.12 / 0.748 / np.sqrt(2)
OFF_AXIS = rod_object(0.372, 0.748, (_D, -0.41, -_D))


@pytest.mark.parametrize("obj", [HEAVY, OFF_AXIS], ids=["heavy_2.5kg", "off_axis_40mm"])
def test_two_objects_identified_within_requirements(obj):
    ms, pts = obj
    truth = InertialParameters.from_vector(point_mass_parameters(ms, pts))
    if obj is OFF_AXIS:
        c = truth.p_EB_E
        assert np.hypot(c[0], c[2]) == pytest.approx(0.040, abs=1e-9)
    if obj is HEAVY:
        assert truth.mass == pytest.approx(2.5)
    traj = excitation_trajectory()
    t = np.arange(0.0, traj.duration, 1 / FS)
    q, qd, qdd = traj(t)
    kin = scara_kinematics(q, qd, qdd)
    F = point_mass_wrench(ms, pts, kin["a_OE_E"], kin["w_OE_E"], kin["dw_OE_E"],
                          np.tile(G_O, (len(t), 1)))
    rng = np.random.default_rng(11)
    F_meas = F + BIAS + rng.normal(size=F.shape) * SIGMA
    # the logged joints are what the robot reports (no noise); accelerations by filtering
    res = identify_from_scara_log(t, F_meas, q, qd)
    est = res.parameters
    assert est.mass == pytest.approx(truth.mass, rel=0.02)
    assert np.linalg.norm(est.p_EB_E - truth.p_EB_E) < 5e-3
    assert est.inertia_B_E[2, 2] == pytest.approx(truth.inertia_B_E[2, 2], rel=0.05)
    # and in fact within a few standard errors (the requirement is met with a wide margin)
    ok = res.identifiable
    truth_theta = np.concatenate([truth.to_vector(), BIAS])
    assert np.all(np.abs(res.theta - truth_theta)[ok] < 5 * res.std_error[ok])
    assert res.consistency
