"""A URDF arm loads by path: MuJoCo reads it, odv adds the object, the F/T sensor and motors.

The fixture (tests/fixtures/urdf/arm2.urdf) is a two-link arm: joint 1 about Z at 0.1 m,
joint 2 about Y 0.3 m above it, the flange 0.3 m along link 2's X; effort limits 40, 20 N m."""

from __future__ import annotations

import re
from pathlib import Path

import mujoco
import numpy as np
import pytest

from odv.errors import ParameterError
from odv.robot.model import RobotModel
from odv.sim.plant import Plant
from odv.spatial import rot_y, rot_z

URDF = str(Path(__file__).parent / "fixtures" / "urdf" / "arm2.urdf")
G = 9.81


def test_urdf_loads_with_motors_limits_and_the_flange_at_E():
    r = RobotModel(URDF)
    assert r.n == 2 and r.joint_names == ("j1", "j2")
    np.testing.assert_allclose(r.tau_max, [40.0, 20.0])
    np.testing.assert_allclose([r.q_min, r.q_max], [[-3, -2], [3, 2]])
    for q in ([0.0, 0.0], [0.7, -0.4], [-2.0, 1.1]):
        st = r.evaluate(q)
        R = rot_z(q[0]) @ rot_y(q[1])
        np.testing.assert_allclose(st.p_OE, [0, 0, 0.4] + R @ [0.3, 0, 0], atol=1e-12)
        np.testing.assert_allclose(st.R_OE, R, atol=1e-12)


def test_urdf_gravity_torque_and_the_sensor_by_statics():
    """Held still with an object of 1.5 kg at E, joint 2 carries the link's weight at 0.15 m
    and the object's at 0.3 m (times cos q2); the sensor reads the object's weight."""
    p = Plant(URDF, q0=[0.3, 0.5])
    p.set_object_inertial(1.5, [0.0, 0.0, 0.0], [1e-4, 1e-4, 1e-4], np.eye(3))
    tau = p.hold_still()
    q2 = 0.5
    assert abs(tau[1]) == pytest.approx(G * (1.0 * 0.15 + 1.5 * 0.3) * np.cos(q2), rel=1e-9)
    assert tau[0] == pytest.approx(0.0, abs=1e-12)
    p.step(200)
    np.testing.assert_allclose(p.q, [0.3, 0.5], atol=1e-6)
    R_OE = p.pose_OE()[0]
    np.testing.assert_allclose(p.sensor_wrench_E()[:3], R_OE.T @ [0, 0, 1.5 * G], atol=1e-6)
    assert not p.has_warnings()


def test_a_named_flange_link_and_bad_urdfs(tmp_path):
    r = RobotModel(URDF, site="link2")  # E at link 2's frame (joint 2's axis)
    np.testing.assert_allclose(r.evaluate([0.0, 0.0]).p_OE, [0, 0, 0.4], atol=1e-12)
    with pytest.raises(ParameterError, match="no such link"):
        RobotModel(URDF, site="nope")
    bad = tmp_path / "x.urdf"
    bad.write_text("<robot name='x'><link name='a'/>")
    with pytest.raises(ParameterError, match="not a URDF"):
        RobotModel(str(bad))
    with pytest.raises(ParameterError, match="no such URDF file"):
        RobotModel(str(tmp_path / "missing.urdf"))
    free = tmp_path / "free.urdf"
    free.write_text(Path(URDF).read_text().replace(' effort="20"', ""))
    with pytest.raises(ParameterError, match="effort limit|no joint driven"):
        RobotModel(str(free))
    assert mujoco.mj_versionString()


def test_a_link_without_an_inertial_is_one_line_naming_it(tmp_path):
    """Many published URDFs (example-robot-data's Panda among them) give no <inertial>: MuJoCo
    would compute one from the meshes, which odv drops. The refusal names the link and says
    so, where a traceback of MuJoCo's compiler came out."""
    text = re.sub(r"<inertial>.*?</inertial>", "", Path(URDF).read_text())  # as published
    path = tmp_path / "no_inertial.urdf"
    path.write_text(text)
    with pytest.raises(ParameterError, match=r"mass and inertia .* 'link1'.* needs an "
                                             r"<inertial>") as err:
        RobotModel(str(path))
    assert "\n" not in str(err.value)


def test_a_joint_off_the_flanges_chain_is_fixed_not_controlled(tmp_path):
    """A finger on link 2 (a gripper's jaw, as the SO-101's and the Z1's URDFs have beside
    their flange link): not a joint from the world to the flange, so not controlled; fixed at
    zero, its mass part of link 2 in the controller's model and in the plant alike."""
    from odv.sim.robot_check import check_robot

    finger = ('<link name="finger"><inertial><origin xyz="0.05 0 0"/><mass value="0.5"/>'
              '<inertia ixx="1e-4" iyy="1e-4" izz="1e-4" ixy="0" ixz="0" iyz="0"/></inertial>'
              '</link><joint name="jf" type="revolute"><parent link="link2"/>'
              '<child link="finger"/><origin xyz="0.2 0 0"/><axis xyz="0 1 0"/>'
              '<limit lower="-1" upper="1" effort="5" velocity="2"/></joint></robot>')
    path = tmp_path / "arm2_finger.urdf"
    path.write_text(Path(URDF).read_text().replace("</robot>", finger))
    r = RobotModel(str(path), site="tool")
    assert r.joint_names == ("j1", "j2")
    np.testing.assert_allclose(r.tau_max, [40.0, 20.0])
    p = Plant(str(path), q0=[0.3, 0.5], site="tool")
    p.set_object_inertial(1.5, [0.0, 0.0, 0.0], [1e-4, 1e-4, 1e-4], np.eye(3))
    tau = p.hold_still()  # joint 2 also carries the finger's weight, at 0.25 m
    assert abs(tau[1]) == pytest.approx(G * (1.0 * 0.15 + 0.5 * 0.25 + 1.5 * 0.3) * np.cos(0.5),
                                        rel=1e-9)
    check = check_robot(str(path), "tool", [0.3, 0.5])
    assert check.ok and check.joints and len(check.joints) == 2
    assert any("off the flange's chain" in a and a.endswith(": jf") for a in check.adapted)
