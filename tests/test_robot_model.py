"""odv.robot: a robot is an MJCF file; its kinematics and dynamics at E come from MuJoCo.

Oracles: the SCARA's closed-form model (tests/oracles/scara.py, derived by hand in
docs/controller.md), finite differences of MuJoCo's own forward kinematics for J and J_dot qd,
and M qdd + c against MuJoCo's full inverse dynamics.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from odv.errors import ParameterError
from odv.robot.model import RobotModel, model_path
from oracles.scara import ScaraModel, ScaraParams

SCARA = RobotModel("scara")
ORACLE = ScaraModel(ScaraParams.with_paper_rod())

angles = st.floats(-2.5, 2.5)
rates = st.floats(-3.0, 3.0)


@settings(max_examples=40)
@given(q=st.tuples(angles, angles, angles), qd=st.tuples(rates, rates, rates))
def test_scara_matches_the_closed_form_model(q, qd):
    q, qd = np.array(q), np.array(qd)
    s = SCARA.evaluate(q, qd)
    planar = [0, 1, 5]  # v_x, v_y, w_z: the rows a planar robot has
    np.testing.assert_allclose(s.M, ORACLE.mass_matrix(q), atol=1e-12)
    np.testing.assert_allclose(s.c, ORACLE.coriolis(q, qd), atol=1e-12)  # gravity does no work
    np.testing.assert_allclose(s.J_OE_O[planar], ORACLE.jacobian_E(q), atol=1e-12)
    np.testing.assert_allclose(s.J_OE_O[[2, 3, 4]], 0.0, atol=1e-12)
    np.testing.assert_allclose(s.Jdot_qd[planar], ORACLE.jdot_qd(q, qd), atol=1e-12)
    xE = ORACLE.fk_E(q)
    np.testing.assert_allclose(s.p_OE[:2], xE[:2], atol=1e-12)
    c, sn = np.cos(xE[2]), np.sin(xE[2])
    np.testing.assert_allclose(s.R_OE, [[c, -sn, 0], [sn, c, 0], [0, 0, 1]], atol=1e-12)
    np.testing.assert_allclose(s.V_OE_O, s.J_OE_O @ qd, atol=1e-12)


def test_jacobian_derivative_by_finite_differences():
    rng = np.random.default_rng(3)
    for _ in range(5):
        q, qd = rng.uniform(-2, 2, 3), rng.uniform(-2, 2, 3)
        h = 1e-6
        J1 = SCARA.evaluate(q + h * qd).J_OE_O
        J0 = SCARA.evaluate(q - h * qd).J_OE_O
        np.testing.assert_allclose(SCARA.evaluate(q, qd).Jdot_qd, (J1 - J0) / (2 * h) @ qd,
                                   atol=1e-7)


def test_inverse_dynamics_agrees_with_mujoco():
    """M qdd + c equals MuJoCo's mj_inverse without passive forces, friction or constraints
    (an independent path)."""
    m = mujoco.MjModel.from_xml_path(model_path("scara"))
    off = mujoco.mjtDisableBit
    m.opt.disableflags |= (off.mjDSBL_DAMPER | off.mjDSBL_SPRING | off.mjDSBL_FRICTIONLOSS
                           | off.mjDSBL_CONSTRAINT)
    d = mujoco.MjData(m)
    rng = np.random.default_rng(5)
    for _ in range(5):
        q, qd, qdd = rng.uniform(-2, 2, 3), rng.uniform(-2, 2, 3), rng.uniform(-5, 5, 3)
        d.qpos[:], d.qvel[:], d.qacc[:] = q, qd, qdd
        mujoco.mj_inverse(m, d)
        s = SCARA.evaluate(q, qd)
        np.testing.assert_allclose(s.M @ qdd + s.c, d.qfrc_inverse, atol=1e-10)


@pytest.mark.parametrize("name", ["scara", "panda"])
def test_the_controllers_model_leaves_out_only_what_the_dynamics_do_not_use(name):
    """Without geometry: no geoms, no sites but E, no mocap body (the SCARA's wall), and E's
    pose, twist, J, J_dot qd, M and c the same to the bit as with the whole file."""
    lean, full = RobotModel(name), RobotModel(name, geometry=True)
    assert lean.model.ngeom == 0 and lean.model.nsite == 1 and lean.model.nmocap == 0
    assert full.model.nsite > 1
    rng = np.random.default_rng(3)
    for _ in range(20):
        q, qd = rng.uniform(-2.0, 2.0, lean.n), rng.uniform(-3.0, 3.0, lean.n)
        for a, b in zip(lean.evaluate(q, qd), full.evaluate(q, qd), strict=True):
            np.testing.assert_array_equal(a, b)


def test_limits_come_from_the_file():
    np.testing.assert_array_equal(SCARA.tau_max, [150.0, 50.0, 10.0])
    np.testing.assert_array_equal(SCARA.q_min, [-2.9, -2.6, -2.9])
    np.testing.assert_array_equal(SCARA.viscous, [0.2, 0.1, 0.02])
    np.testing.assert_array_equal(SCARA.coulomb, [1.0, 0.5, 0.1])
    assert SCARA.joint_names == ("j1", "j2", "j3")


def test_rendered_basis_of_a_planar_robot_is_eq_27():
    B = SCARA.rendered_basis([0.0, 1.2, 0.9])
    np.testing.assert_array_equal(B, np.eye(6)[:, [0, 1, 5]])


def test_object_inertial_moves_the_dynamics():
    r = RobotModel("scara")
    q = np.array([0.0, 1.2, 0.9])
    m0 = r.evaluate(q).M
    r.set_object_inertial("object", 2.5, [0.0, -0.342, 0.0], np.diag([1e-2, 1e-3, 1e-2]))
    m1 = r.evaluate(q).M
    p = ScaraParams(payload_mass=2.5, payload_p_EP_E=(0.0, -0.342), payload_izz=1e-2)
    np.testing.assert_allclose(m1, ScaraModel(p).mass_matrix(q), atol=1e-12)
    assert not np.allclose(m0, m1)


@pytest.mark.parametrize("q", [[0.0, 1.2], [[0.0, 1.2, 0.9]], [0, 1, 2, 3]])
def test_wrong_shapes_are_refused(q):
    with pytest.raises(ValueError, match="q: must have shape"):
        SCARA.evaluate(q)


def test_bad_files_and_names_are_one_line_errors(tmp_path):
    with pytest.raises(ParameterError, match="not an MJCF or URDF file or a packaged model"):
        RobotModel("no_such_robot")
    with pytest.raises(ParameterError, match="no such MJCF file"):
        RobotModel(str(tmp_path / "x.xml"))
    bad = tmp_path / "bad.xml"
    bad.write_text("<mujoco><worldbody><body></mujoco>")
    with pytest.raises(ParameterError, match="MuJoCo cannot load it"):
        RobotModel(str(bad))
    with pytest.raises(ParameterError, match="no such site"):
        RobotModel("scara", site="nowhere")
    with pytest.raises(ParameterError, match="no such joint"):
        RobotModel("scara", joints=("j1", "j9"))


def test_a_joint_with_two_motors_is_refused(tmp_path):
    xml = open(model_path("scara")).read().replace(
        '<motor name="m3" joint="j3" ctrlrange="-10 10"/>',
        '<motor name="m3" joint="j3" ctrlrange="-10 10"/>\n    '
        '<motor name="m4" joint="j3" ctrlrange="-10 10"/>')
    path = tmp_path / "two.xml"
    path.write_text(xml)
    with pytest.raises(ParameterError, match="one motor only"):
        RobotModel(str(path))


def test_models_of_one_file_are_independent_and_follow_the_file(tmp_path):
    """A process compiles a file once and hands out copies: each model is its own (setting
    one's object leaves the other's dynamics alone), and an edited file is compiled again."""
    q = np.array([0.1, 1.2, 0.9])
    a, b = RobotModel("scara"), RobotModel("scara")
    M_b = b.evaluate(q).M
    a.set_object_inertial("object", 5.0, [0.0, 0.0, 0.3], 0.02 * np.eye(3))
    assert not np.allclose(a.evaluate(q).M, M_b)
    np.testing.assert_array_equal(RobotModel("scara").evaluate(q).M, M_b)
    path = tmp_path / "scara.xml"
    text = open(model_path("scara")).read()
    path.write_text(text)
    mass = RobotModel(str(path)).model.body_mass.sum()
    path.write_text(text.replace('mass="', 'mass="1', 1))  # the first body 10x+ heavier
    assert RobotModel(str(path)).model.body_mass.sum() > mass + 1.0
