"""An MJCF arm as MuJoCo users write them loads by naming its flange, a body or a site (MuJoCo
Menagerie's ``attachment_site``): odv adds the torque motors, the held object and the F/T
sensor (odv.robot.mjcf).

The fixture (tests/fixtures/mjcf/arm6_servos.xml) is a six-joint arm driven by position
servos, with a two-finger gripper beyond the flange body ``hand`` and a keyframe of position
targets, and no sensor or object."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

from odv.errors import ParameterError
from odv.robot.model import RobotModel
from odv.sim.plant import Plant

ARM = str(Path(__file__).parent / "fixtures" / "mjcf" / "arm6_servos.xml")
G = 9.81


def _home(r: RobotModel) -> np.ndarray:
    return r.model.key("home").qpos[r.qadr].copy()


def _as_written(path: Path, r: RobotModel) -> tuple[mujoco.MjModel, mujoco.MjData, np.ndarray]:
    """MuJoCo's model of the file as written (no odv), posed at one q of r's joints."""
    m0 = mujoco.MjModel.from_xml_path(str(path))
    d0 = mujoco.MjData(m0)
    q = np.array([0.3, -0.4, 0.9, 0.2, -0.6, 1.1])
    d0.qpos[[m0.joint(j).qposadr[0] for j in r.joint_names]] = q
    mujoco.mj_kinematics(m0, d0)
    return m0, d0, q


def test_the_flange_chain_gets_torque_motors_and_the_gripper_keeps_its_servos():
    r = RobotModel(ARM, site="hand")
    m = r.model
    assert r.n == 6 and r.joint_names == ("j1", "j2", "j3", "j4", "j5", "j6")
    # the actuators' forcerange (j4: the smaller side of -12..15), else the joint's
    np.testing.assert_array_equal(r.tau_max, [60.0, 60.0, 60.0, 12.0, 10.0, 10.0])
    for a in r.actuator_ids:
        assert m.actuator_gaintype[a] == mujoco.mjtGain.mjGAIN_FIXED
        assert m.actuator_biastype[a] == mujoco.mjtBias.mjBIAS_NONE  # no servo left
        assert m.actuator_gear[a, 0] == 1.0
    grip = m.actuator("grip_l").id
    assert m.actuator_biastype[grip] == mujoco.mjtBias.mjBIAS_AFFINE  # still a position servo
    ctrl = RobotModel(ARM, site="hand", geometry=True).model.key("home").ctrl
    np.testing.assert_array_equal(ctrl[r.actuator_ids], 0.0)  # a target is not a torque
    assert ctrl[grip] == pytest.approx(0.02)
    # E is the flange's frame: the hand body's origin and axes
    d = mujoco.MjData(m)
    d.qpos[:] = m.key("home").qpos
    mujoco.mj_kinematics(m, d)
    st = r.evaluate(_home(r))
    np.testing.assert_allclose(st.p_OE, d.xpos[m.body("hand").id], atol=1e-12)
    np.testing.assert_allclose(st.R_OE, d.xmat[m.body("hand").id].reshape(3, 3), atol=1e-12)


def test_the_controllers_model_is_the_plants_and_the_sensor_reads_the_object_by_statics():
    """The nominal model (no geoms) gives the plant's M and bias forces on the chain's joints
    to 1e-9; held still with a 1.5 kg object at E, the arm stays where it is and the sensor
    reads the object's weight in E."""
    p = Plant(ARM, site="hand")
    r = RobotModel(ARM, site="hand")
    q = _home(r)
    np.testing.assert_allclose(p.q, q)  # the keyframe
    rng = np.random.default_rng(3)
    m, d = p.model, p.data
    for _ in range(3):
        qd = rng.normal(0.0, 0.5, 6)
        d.qpos[p.robot.qadr], d.qvel[p.robot.dadr] = q, qd
        mujoco.mj_forward(m, d)
        M = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, d, M)
        st = r.evaluate(q, qd)
        ix = np.ix_(p.robot.dadr, p.robot.dadr)
        np.testing.assert_allclose(st.M, M[ix], rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(st.c, d.qfrc_bias[p.robot.dadr], rtol=1e-9, atol=1e-9)
    p = Plant(ARM, site="hand")
    p.set_object_inertial(1.5, [0.0, 0.0, 0.0], [1e-4, 1e-4, 1e-4], np.eye(3))
    p.hold_still()
    p.step(2000)  # the gripper's fingers sag into their servos' equilibrium
    p.hold_still()
    q = p.q.copy()
    p.step(400)
    np.testing.assert_allclose(p.q, q, atol=5e-4)  # held where it was
    R_OE = p.pose_OE()[0]
    np.testing.assert_allclose(p.sensor_wrench_E()[:3], R_OE.T @ [0, 0, 1.5 * G], atol=1e-4)
    assert not p.has_warnings()


def test_a_scenario_renders_its_virtual_object_on_the_arm_named_by_path():
    from odv.experiments.runner import run_scenario
    from odv.experiments.scenario import load_scenario

    sc = load_scenario("panda_mass", [f"robot.model={ARM!r}".replace("'", '"'),
                                      'robot.site="hand"', "run.duration=0.6"])
    res = run_scenario(sc)
    assert not res.diverged and not any(res.warnings.values())
    assert res.rendered == ("fx", "fy", "fz", "nx", "ny", "nz")
    log = res.log
    err = np.linalg.norm([log[f"{a}_E"] - log[f"{a}_E_ref"] for a in "xyz"], axis=0)
    assert err.max() < 1e-3  # E follows the virtual object's reference (0.15 mm in 4 s)


@pytest.mark.parametrize(("edit", "site", "match"), [
    (lambda t: t, "nope", "no such site, nor a body"),
    (lambda t: t.replace(' actuatorfrcrange="-10 10"', "", 1), "hand", "joint j5 has no torque"),
    (lambda t: t, "world", "the world is not a flange"),
    (lambda t: t.replace('<body name="base" pos="0 0 0.1">',
                         '<body name="base" pos="0 0 0.1"><freejoint/>'), "hand", "a free or ball"),
    (lambda t: t.replace('<position name="a2"', '<position name="a2b" class="arm" joint="j1"/>'
                         '<position name="a2"'), "hand", "one motor only"),
])
def test_a_flange_that_cannot_be_one_is_a_one_line_error(tmp_path, edit, site, match):
    path = tmp_path / "arm.xml"
    path.write_text(edit(Path(ARM).read_text()))
    with pytest.raises(ParameterError, match=match):
        RobotModel(str(path), site=site)


# a flange site as MuJoCo Menagerie's arms have one: offset and turned from the last body's
# frame, inside a <frame>; and one joint driven by a torque motor already (gear 2)
_SITE = ('<frame pos="0 0 0.08" euler="0 0 0.5">'
         '<site name="attachment_site" pos="0.01 0 0.02" euler="0.3 -0.2 0"/></frame>')


def _with_site(tmp_path: Path) -> str:
    text = Path(ARM).read_text().replace(
        '<body name="left_finger"', _SITE + '<body name="left_finger"', 1).replace(
        '<position name="a3" class="arm" joint="j3" ctrlrange="-2.5 2.5"/>',
        '<motor name="a3" joint="j3" gear="2" ctrlrange="-20 20"/>')
    path = tmp_path / "arm_site.xml"
    path.write_text(text)
    return str(path)


def test_a_flange_site_is_e_and_a_torque_motor_keeps_its_limit(tmp_path):
    """E is the site's frame wherever the arm is (against MuJoCo on the file as written), the
    motor's limit is its control range times its gear, and the sensor at the site reads a
    held object's weight by statics."""
    path = _with_site(tmp_path)
    r = RobotModel(path, site="attachment_site")
    assert r.joint_names == ("j1", "j2", "j3", "j4", "j5", "j6")
    np.testing.assert_array_equal(r.tau_max, [60.0, 60.0, 40.0, 12.0, 10.0, 10.0])
    m0 = mujoco.MjModel.from_xml_path(path)  # the file as written: its site
    d0 = mujoco.MjData(m0)
    qadr0 = [m0.joint(j).qposadr[0] for j in r.joint_names]
    site = m0.site("attachment_site").id
    rng = np.random.default_rng(7)
    for _ in range(5):
        q = rng.uniform(-1.5, 1.5, 6)
        d0.qpos[qadr0] = q
        mujoco.mj_kinematics(m0, d0)
        st = r.evaluate(q)
        np.testing.assert_allclose(st.p_OE, d0.site_xpos[site], atol=1e-12)
        np.testing.assert_allclose(st.R_OE, d0.site_xmat[site].reshape(3, 3), atol=1e-12)
    # loaded again from what it keeps (as the Franka driver's model check does)
    again = RobotModel(r.path, r.joint_names, r.site_name)
    np.testing.assert_array_equal(again.evaluate(q).p_OE, st.p_OE)
    p = Plant(path, site="attachment_site")
    p.set_object_inertial(1.5, [0.0, 0.0, 0.0], [1e-4, 1e-4, 1e-4], np.eye(3))
    p.hold_still()
    p.step(2000)  # the gripper's fingers sag into their servos' equilibrium
    p.hold_still()
    p.step(400)
    R_OE = p.pose_OE()[0]
    # to 2e-5 of the weight: the fingers still creep at about 1e-4 rad/s
    np.testing.assert_allclose(p.sensor_wrench_E()[:3], R_OE.T @ [0, 0, 1.5 * G], atol=3e-4)
    assert not p.has_warnings()


def test_a_flange_site_given_by_position_and_quaternion_is_e(tmp_path):
    """MuJoCo Menagerie's UR5e writes its attachment_site as a position and a quaternion that
    is not unit (-1 1 0 0): read from the file without compiling it, E is that site."""
    path = tmp_path / "arm_quat.xml"
    path.write_text(Path(ARM).read_text().replace(
        '<body name="left_finger"',
        '<site name="attachment_site" pos="0.01 0.1 0.02" quat="-1 1 0 0"/>'
        '<body name="left_finger"', 1))
    r = RobotModel(str(path), site="attachment_site")
    m0, d0, q = _as_written(path, r)
    site = m0.site("attachment_site").id
    st = r.evaluate(q)
    np.testing.assert_allclose(st.p_OE, d0.site_xpos[site], atol=1e-12)
    np.testing.assert_allclose(st.R_OE, d0.site_xmat[site].reshape(3, 3), atol=1e-12)


def test_a_gripper_on_a_tendon_with_a_joint_equality_is_left_as_it_is(tmp_path):
    """MuJoCo Menagerie's Panda hand: both fingers on one tendon actuator, coupled by a joint
    equality. The chain's joints get the motors; the gripper keeps its servo, its tendon and
    its equality, and the sensor reads a held object's weight by statics."""
    text = Path(ARM).read_text().replace(
        '<position name="grip_l" class="finger" joint="finger_l"/>\n'
        '    <position name="grip_r" class="finger" joint="finger_r"/>',
        '<general name="grip" tendon="split" ctrlrange="0 255" forcerange="-100 100" '
        'gainprm="0.01568627451 0 0" biastype="affine" biasprm="0 -100 -10"/>')
    assert 'tendon="split"' in text
    text = text.replace("<actuator>", '<tendon><fixed name="split"><joint joint="finger_l" '
                        'coef="0.5"/><joint joint="finger_r" coef="0.5"/></fixed></tendon>'
                        '<equality><joint joint1="finger_l" joint2="finger_r"/></equality>'
                        "<actuator>").replace('ctrl="0.3 0.6 -1.2 0.2 0.02 0.02"',
                                              'ctrl="0.3 0.6 -1.2 0.2 128"')
    path = tmp_path / "arm_tendon.xml"
    path.write_text(text)
    r = RobotModel(str(path), site="hand")
    assert r.joint_names == ("j1", "j2", "j3", "j4", "j5", "j6")
    p = Plant(str(path), site="hand")
    m = p.model
    grip = m.actuator("grip").id
    assert m.actuator_trntype[grip] == mujoco.mjtTrn.mjTRN_TENDON
    assert m.actuator_biastype[grip] == mujoco.mjtBias.mjBIAS_AFFINE and m.neq == 1
    assert m.key("home").ctrl[grip] == 128.0
    p.set_object_inertial(1.5, [0.0, 0.0, 0.0], [1e-4, 1e-4, 1e-4], np.eye(3))
    p.hold_still()
    p.step(2000)
    p.hold_still()
    p.step(400)
    R_OE = p.pose_OE()[0]
    np.testing.assert_allclose(p.sensor_wrench_E()[:3], R_OE.T @ [0, 0, 1.5 * G], atol=3e-4)
    assert not p.has_warnings()


def test_a_body_of_a_file_that_already_has_the_object_is_not_a_flange():
    with pytest.raises(ParameterError, match="name its sensor site"):
        RobotModel("panda", site="link3")


def test_mujocos_gravity_compensation_is_removed_and_the_motors_carry_the_weight(tmp_path):
    """MuJoCo Menagerie gives some arms gravcomp (Flexiv's Rizon 4 on every link): MuJoCo then
    carries a body's weight with a force from nowhere. Kept, the controller's gravity torque
    (MuJoCo's bias forces) would lift the arm. Removed, the file is the same plant as the one
    without it: the same accelerations under the controller's own gravity torque (kept, it
    would add M^-1 g to them; the plant's statics are the test above's)."""
    path = tmp_path / "arm_gravcomp.xml"
    path.write_text(Path(ARM).read_text().replace("<body ", '<body gravcomp="1" '))
    assert (mujoco.MjModel.from_xml_path(str(path)).body_gravcomp[1:] == 1.0).all()
    accelerations = []
    for file in (ARM, str(path)):
        p, r = Plant(file, site="hand"), RobotModel(file, site="hand")
        assert not p.model.body_gravcomp.any() and not r.model.body_gravcomp.any()
        q = _home(r)
        p.data.qpos[p.robot.qadr] = q
        p.data.ctrl[p.robot.actuator_ids] = r.evaluate(q).c  # gravity, at rest
        mujoco.mj_forward(p.model, p.data)
        assert not p.data.qfrc_gravcomp.any()
        accelerations.append(p.data.qacc[p.robot.dadr].copy())
    np.testing.assert_array_equal(accelerations[1], accelerations[0])


def test_odvs_own_kind_of_file_with_gravcomp_is_refused(tmp_path):
    from odv.robot.model import model_path

    text = Path(model_path("panda")).read_text().replace(
        '<body name="link3"', '<body gravcomp="1" name="link3"', 1)
    path = tmp_path / "panda_gravcomp.xml"
    path.write_text(text)
    with pytest.raises(ParameterError, match="body 'link3' has gravcomp"):
        RobotModel(str(path))


@pytest.mark.parametrize("default", [
    # the flange's childclass: every site added to it would take that class
    ('<default class="tool"><site euler="0.4 0.2 0.1" fromto="0 0 0 0.1 0 0" type="capsule" '
     'size="0.01"/></default>', ' childclass="tool"'),
    # the file's main default for sites
    ('<site euler="0.4 0.2 0.1" fromto="0 0 0 0.1 0 0" type="capsule" size="0.01"/>', ""),
])
def test_e_is_the_flange_frame_whatever_the_files_site_defaults(tmp_path, default):
    """A default class's orientation or fromto for sites does not turn or move odv's added
    sites E, B, G, H off the held object's frame: E is the flange body's frame, as MuJoCo
    compiles the file as written."""
    cls, childclass = default
    path = tmp_path / "arm_defaults.xml"
    path.write_text(Path(ARM).read_text().replace(
        '<default class="arm">', cls + '<default class="arm">', 1).replace(
        '<body name="hand" pos', f'<body name="hand"{childclass} pos', 1))
    r = RobotModel(str(path), site="hand")
    m0, d0, q = _as_written(path, r)
    hand = m0.body("hand").id
    st = r.evaluate(q)
    np.testing.assert_allclose(st.p_OE, d0.xpos[hand], atol=1e-12)
    np.testing.assert_allclose(st.R_OE, d0.xmat[hand].reshape(3, 3), atol=1e-12)
    m = Plant(str(path), site="hand").model  # the simulated plant's E and its sensor too
    for s in "EBGH":
        np.testing.assert_array_equal(m.site(s).pos, 0.0)
        np.testing.assert_array_equal(m.site(s).quat, [1.0, 0.0, 0.0, 0.0])


def test_a_flange_site_given_by_fromto_is_e(tmp_path):
    """A capsule site written with fromto (MuJoCo places it at the segment's midpoint, its z
    axis along the segment, whatever pos and quat say): E is that site, as MuJoCo compiles
    the file as written."""
    path = tmp_path / "arm_fromto.xml"
    path.write_text(Path(ARM).read_text().replace(
        '<body name="left_finger"',
        '<site name="attachment_site" type="capsule" size="0.005" fromto="0 0 0.02 0.1 0.1 0.02"'
        '/><body name="left_finger"', 1))
    r = RobotModel(str(path), site="attachment_site")
    m0, d0, q = _as_written(path, r)
    site = m0.site("attachment_site").id
    hand = m0.body("hand").id
    R_OH = d0.xmat[hand].reshape(3, 3)
    # at the segment's midpoint, its z axis along the segment (from the file's numbers)
    np.testing.assert_allclose(d0.site_xpos[site], d0.xpos[hand] + R_OH @ [0.05, 0.05, 0.02],
                               atol=1e-12)
    z = R_OH.T @ d0.site_xmat[site].reshape(3, 3)[:, 2]
    np.testing.assert_allclose(np.cross(z, [1.0, 1.0, 0.0]), 0.0, atol=1e-12)
    st = r.evaluate(q)
    np.testing.assert_allclose(st.p_OE, d0.site_xpos[site], atol=1e-12)
    np.testing.assert_allclose(st.R_OE, d0.site_xmat[site].reshape(3, 3), atol=1e-12)


@pytest.mark.parametrize("gear", [2.0, -2.0])
def test_a_servo_with_a_gear_limits_its_joint_to_gear_times_its_forcerange(tmp_path, gear):
    """A position servo's forcerange bounds its force; the joint gets gear x that force
    (MuJoCo's joint transmission): j4's servo, forcerange -12..15 with gear +-2, drives j4
    with up to 24 N m one way and 30 the other, and odv's motor gets the smaller, 24."""
    path = tmp_path / "arm_gear.xml"
    path.write_text(Path(ARM).read_text().replace(
        '<position name="a4" class="arm" joint="j4" ctrlrange="-3 3" forcerange="-12 15"/>',
        f'<position name="a4" class="arm" joint="j4" ctrlrange="-3 3" gear="{gear:g}" '
        'forcerange="-12 15"/>'))
    m0 = mujoco.MjModel.from_xml_path(str(path))  # the file as written: its servo saturated
    d0 = mujoco.MjData(m0)
    dof = m0.joint("j4").dofadr[0]
    reach = []
    for target in (-3.0, 3.0):
        d0.ctrl[m0.actuator("a4").id] = target
        mujoco.mj_forward(m0, d0)
        reach.append(abs(d0.qfrc_actuator[dof]))
    assert sorted(reach) == pytest.approx([24.0, 30.0])
    r = RobotModel(str(path), site="hand")
    assert r.tau_max[3] == pytest.approx(min(reach))


@pytest.mark.parametrize(("edit", "match"), [
    (('actuatorfrcrange="-10 10"', 'actuatorfrcrange="-inf inf"'), "joint j5's torque limit"),
    (('actuatorfrcrange="-10 10"', 'actuatorfrcrange="-1e-320 1e-320"'), "joint j5's torque"),
    (('ctrlrange="-3 3" forcerange="-12 15"', 'ctrlrange="-3 3" forcerange="-inf inf"'),
     "joint j4's torque limit"),
    # a torque motor's range times its gear overflows
    (('<position name="a4" class="arm" joint="j4" ctrlrange="-3 3" forcerange="-12 15"/>',
      '<motor name="a4" joint="j4" ctrlrange="-1e308 1e308" gear="10"/>'),
     "joint j4's torque limit"),
])
def test_a_torque_limit_that_bounds_nothing_is_refused(tmp_path, edit, match):
    """A joint's torque limit of inf (or one that overflows) would let any torque out; a
    subnormal one is 0 in the control cycle: refused naming the joint."""
    path = tmp_path / "arm.xml"
    path.write_text(Path(ARM).read_text().replace(*edit, 1))
    with pytest.raises(ParameterError, match=match):
        RobotModel(str(path), site="hand")


@pytest.mark.parametrize("rng", ["-inf inf", "-1e-320 1e-320"])
def test_odvs_own_model_with_a_motor_range_that_bounds_nothing_is_refused(tmp_path, rng):
    """odv's own kind of file (the SCARA's): a motor's ctrlrange is its torque limit."""
    from odv.robot.model import model_path

    text = Path(model_path("scara")).read_text()
    assert 'ctrlrange="-50 50"' in text
    path = tmp_path / "scara.xml"
    path.write_text(text.replace('ctrlrange="-50 50"', f'ctrlrange="{rng}"'))
    with pytest.raises(ParameterError, match="m2"):
        RobotModel(str(path))


def test_a_servo_on_a_chain_joint_through_jointinparent_becomes_its_motor(tmp_path):
    """jointinparent on a hinge is the joint's own transmission: that servo is the joint's
    drive, made a torque motor with its forcerange (60 N m, the class's), and no servo is
    left on the joint (it was kept beside an added motor, or the joint refused as having no
    torque limit)."""
    path = tmp_path / "arm_jip.xml"
    path.write_text(Path(ARM).read_text().replace(
        '<position name="a3" class="arm" joint="j3"', '<position name="a3" class="arm" '
        'jointinparent="j3"', 1))
    r = RobotModel(str(path), site="hand")
    m = r.model
    assert r.tau_max[2] == 60.0
    j3 = m.joint("j3").id
    on_j3 = [a for a in range(m.nu) if m.actuator_trnid[a, 0] == j3
             and int(m.actuator_trntype[a]) in (int(mujoco.mjtTrn.mjTRN_JOINT),
                                                int(mujoco.mjtTrn.mjTRN_JOINTINPARENT))]
    assert on_j3 == [m.actuator("a3").id] == [r.actuator_ids[2]]
    assert m.actuator_biastype[on_j3[0]] == mujoco.mjtBias.mjBIAS_NONE


def test_a_chain_joint_driven_twice_is_refused_naming_both(tmp_path):
    path = tmp_path / "arm_twice.xml"
    path.write_text(Path(ARM).read_text().replace(
        '<position name="a2"', '<position name="a3b" class="arm" jointinparent="j3"/>'
        '<position name="a2"', 1))
    with pytest.raises(ParameterError, match=r"joint j3 is driven by two actuators \(a3b, a3\)"):
        RobotModel(str(path), site="hand")


def test_a_gripper_on_a_cable_between_sites_loads_as_the_controllers_model(tmp_path):
    """A spatial tendon between two sites of the fingers (a gripper's cable) keeps the
    controller's model (no geometry) from leaving out the sites: the file is compiled whole,
    adapted at the flange named (the whole file was compiled again without odv's E, and the
    load refused with 'no such site' E)."""
    text = Path(ARM).read_text()
    text = text.replace('<joint name="finger_l"', '<site name="s_left" pos="0 0 0.02"/>'
                        '<joint name="finger_l"', 1)
    text = text.replace('<joint name="finger_r"', '<site name="s_right" pos="0 0 0.02"/>'
                        '<joint name="finger_r"', 1)
    text = text.replace("<actuator>", '<tendon><spatial name="cable"><site site="s_left"/>'
                        '<site site="s_right"/></spatial></tendon><actuator>')
    path = tmp_path / "arm_cable.xml"
    path.write_text(text)
    r = RobotModel(str(path), site="hand")
    assert r.joint_names == ("j1", "j2", "j3", "j4", "j5", "j6")
    full = RobotModel(str(path), site="hand", geometry=True)
    q = np.array([0.3, -0.4, 0.9, 0.2, -0.6, 1.1])
    np.testing.assert_array_equal(r.evaluate(q).p_OE, full.evaluate(q).p_OE)
    np.testing.assert_array_equal(r.evaluate(q).M, full.evaluate(q).M)


_SITES = ('<site name="s_base" pos="0.05 0 0.1"/>', '<site name="s_left" pos="0 0 0.02"/>',
          '<site name="s_right" pos="0 0 0.02"/>')


def _with_actuator(tmp_path: Path, tendon: str, actuator: str) -> str:
    text = Path(ARM).read_text()
    text = text.replace('<joint name="j1"', _SITES[0] + '<joint name="j1"', 1)
    text = text.replace('<joint name="finger_l"', _SITES[1] + '<joint name="finger_l"', 1)
    text = text.replace('<joint name="finger_r"', _SITES[2] + '<joint name="finger_r"', 1)
    text = text.replace("<actuator>", f"<tendon>{tendon}</tendon><actuator>{actuator}")
    path = tmp_path / "arm_extra.xml"
    path.write_text(text)
    return str(path)


@pytest.mark.parametrize(("tendon", "actuator", "joint"), [
    # a coupled wrist: one servo on a fixed tendon over j5 and j6
    ('<fixed name="t"><joint joint="j5" coef="1"/><joint joint="j6" coef="1"/></fixed>',
     '<position name="x" tendon="t" kp="50" forcerange="-5 5"/>', "j5"),
    # a cable from the base to a finger: every joint from j2 to j6 changes its length
    ('<spatial name="t"><site site="s_base"/><site site="s_left"/></spatial>',
     '<position name="x" tendon="t" kp="50" ctrlrange="0 1" forcerange="-5 5"/>', "j2"),
    # a thruster on a finger pushes on the whole arm
    ("", '<motor name="x" site="s_left" gear="0 0 1 0 0 0" ctrlrange="-1 1"/>', "j1"),
])
def test_another_actuator_acting_on_a_chain_joint_is_refused(tmp_path, tendon, actuator, joint):
    """Any actuator other than the joint's motor that applies a force to a controlled joint
    would be a force odv's model does not know (a servo left on the arm): refused, naming
    it and the joint (it was kept as it is and pulled on the arm in the plant)."""
    path = _with_actuator(tmp_path, tendon, actuator)
    mujoco.MjModel.from_xml_path(path)  # a valid MJCF
    with pytest.raises(ParameterError, match=f"actuator x acts on the controlled joint {joint}"):
        RobotModel(path, site="hand")


def test_a_cable_between_the_fingers_is_the_grippers_and_left_as_it_is(tmp_path):
    """A spatial tendon from finger to finger moves with the hand as one: no chain joint
    changes its length, and its servo stays (the gripper's)."""
    path = _with_actuator(tmp_path, '<spatial name="t"><site site="s_left"/>'
                          '<site site="s_right"/></spatial>',
                          '<position name="x" tendon="t" kp="50" ctrlrange="0 1"/>')
    r = RobotModel(path, site="hand")
    assert r.joint_names == ("j1", "j2", "j3", "j4", "j5", "j6")
    assert r.model.actuator("x").trntype == mujoco.mjtTrn.mjTRN_TENDON


def test_a_keyframe_with_more_controls_than_the_file_has_actuators_is_refused(tmp_path):
    """MuJoCo refuses the file as written (8 controls, 6 actuators); with odv's two added
    motors the count matched, and the two extra values were dropped without a word."""
    path = tmp_path / "arm_key.xml"
    path.write_text(Path(ARM).read_text().replace('ctrl="0.3 0.6 -1.2 0.2 0.02 0.02"',
                                                  'ctrl="0.3 0.6 -1.2 0.2 0.02 0.02 5 5"'))
    with pytest.raises(ValueError, match="ctrl size"):
        mujoco.MjModel.from_xml_path(str(path))
    with pytest.raises(ParameterError, match="keyframe home has 8 controls; the file has 6 "
                       "actuators"):
        RobotModel(str(path), site="hand")


def _edited(tmp_path: Path, name: str, old: str, new: str) -> str:
    text = Path(ARM).read_text()
    assert old in text
    path = tmp_path / name
    path.write_text(text.replace(old, new, 1))
    return str(path)


def test_an_actuators_rotor_inertia_and_damping_stay_with_its_joint(tmp_path):
    """MuJoCo 4's actuator armature and damping act on the joint times gear^2 (the rotor's
    inertia and back-EMF through the reduction). Made a gear-1 motor, the servo would have
    lost three quarters of them at gear 2; they are moved to the joint, so the arm is the
    same plant as one written with them on the joint, and the controller's damping
    compensation (RobotModel.viscous) has them."""
    a3 = '<position name="a3" class="arm" joint="j3" ctrlrange="-2.5 2.5"/>'
    on_actuator = _edited(tmp_path, "act.xml", a3, a3.replace(
        "/>", ' gear="2" forcerange="-6 6" armature="0.5" damping="3"/>'))
    j3 = '<joint name="j3" class="arm" axis="0 1 0" range="-2.5 2.5"/>'
    text = Path(on_actuator).read_text().replace(
        ' armature="0.5" damping="3"', "", 1).replace(j3, j3.replace(
            "/>", ' armature="2.05" damping="12.5"/>'), 1)  # the class's 0.05 and 0.5 too
    on_joint = tmp_path / "joint.xml"
    on_joint.write_text(text)
    plants = [Plant(str(f), site="hand") for f in (on_actuator, on_joint)]
    for p in plants:
        p.data.qpos[p.robot.qadr] = _home(p.robot)
        p.data.qvel[p.robot.dadr] = np.linspace(-1.0, 1.0, 6)
        mujoco.mj_forward(p.model, p.data)
    M = [np.zeros((p.model.nv, p.model.nv)) for p in plants]
    for p, Mi in zip(plants, M, strict=True):
        mujoco.mj_fullM(p.model, p.data, Mi)
    np.testing.assert_array_equal(M[0], M[1])
    np.testing.assert_array_equal(plants[0].data.qfrc_passive, plants[1].data.qfrc_passive)
    assert plants[0].robot.viscous[2] == 12.5 and plants[0].robot.tau_max[2] == 12.0


@pytest.mark.parametrize(("attrs", "match"), [
    (' delay="0.01" nsample="20"', "delays its force by 0.01 s"),
    (' damping="3 1"', "has a nonlinear damping"),
])
def test_an_actuator_delay_or_nonlinear_damping_on_a_chain_joint_is_refused(tmp_path, attrs,
                                                                              match):
    a3 = '<position name="a3" class="arm" joint="j3" ctrlrange="-2.5 2.5"/>'
    path = _edited(tmp_path, "arm.xml", a3, a3.replace("/>", attrs + "/>"))
    with pytest.raises(ParameterError, match=f"actuator a3 {match}"):
        RobotModel(path, site="hand")
