"""``odv robot``: what odv makes of a model file, against MuJoCo on the file as written and
against the physics (odv.sim.robot_check)."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

from odv.cli.main import main
from odv.robot.model import model_path
from odv.sim.robot_check import MODEL_TOL, STATICS_TOL, check_robot

ARM = str(Path(__file__).parent / "fixtures" / "mjcf" / "arm6_servos.xml")


def test_a_packaged_arm_is_read_as_its_file_says_and_passes_its_checks():
    c = check_robot("panda")
    m = mujoco.MjModel.from_xml_path(model_path("panda"))
    assert [j.name for j in c.joints] == [f"joint{i}" for i in range(1, 8)]
    for j in c.joints:
        jj = m.joint(j.name)
        motor, = (a for a in range(m.nu) if m.actuator_trnid[a, 0] == jj.id)
        assert (j.q_min, j.q_max) == tuple(jj.range)
        assert j.tau_max == m.actuator_ctrlrange[motor, 1] == -m.actuator_ctrlrange[motor, 0]
        assert j.damping == m.dof_damping[jj.dofadr[0]]
        assert j.armature == m.dof_armature[jj.dofadr[0]]
    # E where MuJoCo puts site E at the first keyframe
    d = mujoco.MjData(m)
    d.qpos[:] = m.key_qpos[0]
    mujoco.mj_kinematics(m, d)
    np.testing.assert_allclose(c.p_OE, d.site("E").xpos, atol=1e-12)
    assert c.q_from.startswith("keyframe")
    assert c.rendered == ("fx", "fy", "fz", "nx", "ny", "nz")
    assert c.ok and c.model_error <= MODEL_TOL and c.statics_error <= STATICS_TOL
    assert c.unmodelled == () and c.adapted == ()


def test_the_planar_scara_renders_the_three_components_of_eq_27():
    """...and its vertical joint axes carry none of its weight."""
    c = check_robot("scara")
    assert c.rendered == ("fx", "fy", "nz")
    np.testing.assert_allclose(c.hold_share, 0.0, atol=1e-12)


def test_the_share_of_the_torque_limits_that_holds_the_arm_up_is_its_gravity_torque():
    """Against MuJoCo on the file as written: the bias force at rest over the motor's range."""
    c = check_robot("ur5e")
    m = mujoco.MjModel.from_xml_path(model_path("ur5e"))
    d = mujoco.MjData(m)
    d.qpos[:] = m.key_qpos[0]
    mujoco.mj_forward(m, d)
    dofs = [m.joint(j.name).dofadr[0] for j in c.joints]
    limits = [j.tau_max for j in c.joints]
    np.testing.assert_allclose(c.hold_share, np.abs(d.qfrc_bias[dofs]) / limits, rtol=1e-3)
    assert 0.05 < c.hold_share.max() < 1.0


def test_what_the_controller_does_not_model_is_listed(tmp_path):
    """A joint spring, an equality constraint and a contact at q are forces on the arm that
    the controller's law has no term for; gravcomp is removed and said so."""
    text = Path(ARM).read_text()
    text = text.replace('<joint name="j2"', '<joint name="j2" stiffness="5"', 1)
    text = text.replace('<joint name="j4"', '<joint name="j4" damping="0.5 0.2"', 1)
    text = text.replace("<body ", '<body gravcomp="1" ', 1)
    # two spheres at joint j2's centre, one on the world and one on the link j2 turns
    text = text.replace("</worldbody>", '<geom name="post" type="sphere" size="0.05" '
                        'pos="0 0 0.4"/></worldbody>', 1)
    text = text.replace('<body name="upper" pos="0 0 0.3">', '<body name="upper" pos="0 0 0.3">'
                        '<geom name="knob" type="sphere" size="0.05"/>', 1)
    text = text.replace("</mujoco>", '<equality><joint joint1="j5" joint2="j6"/></equality>'
                        "</mujoco>", 1)
    path = tmp_path / "arm.xml"
    path.write_text(text)
    c = check_robot(str(path), "hand")
    said = "; ".join(c.unmodelled)
    assert "joint j2's spring (5)" in said and "equality constraint" in said
    assert "joint j4's nonlinear damping" in said
    assert "contact between world and upper" in said, said
    assert any("gravcomp removed from 1 bodies" in a for a in c.adapted)
    assert any("6 torque motors" in a for a in c.adapted)


def test_the_statics_check_reads_the_weight_where_it_hangs():
    """The arm's own sensor at q in another pose: the reading rotates with E (the weight is
    fixed in O), so agreement in two poses checks the sensor's frame, not a constant."""
    a = check_robot(ARM, "hand")
    q = a.q + np.array([0.4, -0.3, 0.2, 0.5, -0.6, 0.7])
    b = check_robot(ARM, "hand", q)
    assert a.statics_error <= STATICS_TOL and b.statics_error <= STATICS_TOL
    assert not np.allclose(a.w_OE, b.w_OE)


def test_odv_robot_prints_the_table_and_exits_0(capsys):
    assert main(["robot", "ur5e"]) == 0
    out = capsys.readouterr().out
    assert "| joint1 | -6.283 .. 6.283 | 150 |" in out and "within 1e-09" in out
    assert out.count("\n") > 10


@pytest.mark.parametrize("site", ["hand"])
def test_an_adapted_file_names_its_flange(site):
    c = check_robot(ARM, site)
    assert c.body == "hand" and c.site == "hand"
    assert c.lines()[0].endswith("E is the frame of the flange body 'hand'")
    assert check_robot("panda").body == "link7"


def test_a_sensor_that_is_not_at_e_fails_the_statics_check(tmp_path, capsys):
    """The torque sensor moved 5 cm from E: its moment of the held weight is off by m g 0.05
    (0.49 N m when z_E is horizontal); odv robot says so and exits 1."""
    text = Path(model_path("panda")).read_text()
    text = text.replace('<site name="E" pos="0 0 0"', '<site name="S" pos="0.05 0 0"/>'
                        '<site name="E" pos="0 0 0"', 1)
    text = text.replace('<torque name="ft_torque" site="E"/>', '<torque name="ft_torque" '
                        'site="S"/>', 1)
    path = tmp_path / "panda_offset_sensor.xml"
    path.write_text(text)
    c = check_robot(str(path))
    assert not c.ok and 0.01 < c.statics_error <= 1.0 * 9.81 * 0.05 + 1e-9
    assert main(["robot", str(path)]) == 1
    assert "BEYOND 0.0001" in capsys.readouterr().out


def test_odv_simulate_warns_of_what_the_controller_does_not_model(tmp_path, capsys):
    """Said once before the run (the run still goes: a disturbance is a result to see); a
    packaged scenario says nothing."""
    text = Path(ARM).read_text().replace('<joint name="j2"', '<joint name="j2" stiffness="5"', 1)
    arm = tmp_path / "sprung.xml"
    arm.write_text(text)
    argv = ["simulate", "panda_mass", "--set", f'robot.model="{arm}"', "--set",
            'robot.site="hand"', "--set", "run.duration=0.2", "--no-ideal", "--out"]
    assert main([*argv, str(tmp_path / "out")]) == 0
    err = capsys.readouterr().err
    assert err.count("warning: odv: the plant has forces the controller does not model: "
                     "joint j2's spring (5)") == 1, err
    assert main(["simulate", "panda_mass", "--set", "run.duration=0.2", "--no-ideal", "--out",
                 str(tmp_path / "plain")]) == 0
    assert "warning" not in capsys.readouterr().err
