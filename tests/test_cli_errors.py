"""A corpus of malformed scenarios and flag values through ``odv.cli.main.main``.

Each must give exactly one line on stderr, ``error: <file or flag>: <key>: <problem> (got
<value>)`` (usage errors: ``error: <flag>: <problem> (got <value>)``), exit code 2, no
traceback, and leave no output file behind.
"""

from __future__ import annotations

import re
from importlib import resources

import pytest

from odv.cli.main import build_parser, main

E2 = (resources.files("odv.experiments") / "scenarios" / "E2.toml").read_text()


def _has(cmd: str) -> bool:
    try:
        build_parser().parse_args([cmd, "--help"])
    except SystemExit:
        pass
    return cmd in build_parser()._subparsers._group_actions[0].choices  # type: ignore[union-attr]


# (id, replace this text of E2.toml, by this, key expected in the message)
SCENARIOS = [
    ("mass_negative", "mass = 15.0", "mass = -15.0", "virtual_object.mass"),
    ("mass_zero", "mass = 15.0", "mass = 0.0", "virtual_object.mass"),
    ("mass_nan", "mass = 15.0", "mass = nan", "virtual_object.mass"),
    ("mass_inf", "mass = 15.0", "mass = inf", "virtual_object.mass"),
    ("mass_string", "mass = 15.0", 'mass = "heavy"', "virtual_object.mass"),
    ("unknown_key", "mass = 15.0", "mas = 15.0", "virtual_object.mas"),
    ("unknown_section", "[sensor]", "[sensors]", "sensors"),
    ("inertia_not_spd", "inertia_G = [16.9e-2, 8.44e-2, 8.44e-2]",
     "inertia_G = [16.9e-2, -8.44e-2, 8.44e-2]", "virtual_object.inertia_G"),
    ("inertia_triangle", "inertia_G = [16.9e-2, 8.44e-2, 8.44e-2]",
     "inertia_G = [0.5, 0.01, 0.01]", "virtual_object.inertia_G"),
    ("inertia_shape", "inertia_G = [16.9e-2, 8.44e-2, 8.44e-2]",
     "inertia_G = [16.9e-2, 8.44e-2]", "virtual_object.inertia_G"),
    ("K_P_negative", "K_P = [8000.0, 8000.0, 8000.0]", "K_P = [8000.0, -1.0, 8000.0]",
     "virtual_object.K_P"),
    ("D_Theta_nan", "D_Theta = [4.31, 4.31, 4.31]", "D_Theta = [4.31, nan, 4.31]",
     "virtual_object.D_Theta"),
    ("axes_enum", 'compliance_axes = "G"', 'compliance_axes = "Q"',
     "virtual_object.compliance_axes"),
    ("law_enum", 'orientation_law = "euler_zyz"', 'orientation_law = "xyz"',
     "virtual_object.orientation_law"),
    ("method_enum", 'method = "dob"', 'method = "magic"', "observer.method"),
    ("q_zeta_zero", "q_zeta = 1.2", "q_zeta = 0.0", "observer.q_zeta"),
    ("q_omega_negative", "q_omega_n = 62.83185307179586", "q_omega_n = -1.0",
     "observer.q_omega_n"),
    ("bandwidth_negative", "bandwidth_hz = 15.0", "bandwidth_hz = -15.0",
     "controller.bandwidth_hz"),
    ("flag_not_bool", "handling_force_compensation = false",
     "handling_force_compensation = 1", "controller.handling_force_compensation"),
    ("delay_negative", "delay_samples = 1", "delay_samples = -1", "sensor.delay_samples"),
    ("delay_float", "delay_samples = 1", "delay_samples = 1.5", "sensor.delay_samples"),
    ("control_dt_zero", "control_dt = 0.002", "control_dt = 0.0", "run.control_dt"),
    ("control_dt_not_multiple", "control_dt = 0.002", "control_dt = 0.0013", "run.control_dt"),
    ("physics_dt_negative", "physics_dt = 0.0005", "physics_dt = -0.0005", "run.physics_dt"),
    ("duration_negative", "duration = 10.0", "duration = -1.0", "run.duration"),
    ("q0_shape", "q0 = [0.0, 1.2, 0.9]", "q0 = [0.0, 1.2]", "run.q0"),
    ("operator_frame", 'frame = "H0"', 'frame = "Z"', "operator.frame"),
    ("waypoints_order", "[3.5, 0.0, 0.0, -0.6]", "[1.0, 0.0, 0.0, -0.6]", "operator.waypoints"),
    ("pivot_shape", "pivot = [0.0, -0.15]", "pivot = [0.0]", "operator.pivot"),
    ("toml_syntax", "mass = 15.0", "mass = = 15.0", "invalid TOML"),
    ("name_empty", 'name = "E2"', 'name = ""', "name"),
]

# (id, argv, text expected in the message)
FLAGS = [
    ("mass_text", ["analyze", "one-dof", "--mass", "abc"], "--mass"),
    ("mass_negative", ["analyze", "one-dof", "--mass", "-1"], "--mass: mass"),
    ("mass_nan", ["analyze", "one-dof", "--mass", "nan"], "--mass: mass"),
    ("virtual_mass_zero", ["analyze", "one-dof", "--virtual-mass", "0"], "--virtual-mass"),
    ("q_zeta_negative", ["analyze", "one-dof", "--q-zeta", "-0.5"], "--q-zeta"),
    ("dt_negative", ["analyze", "one-dof", "--dt-ms", "-2"], "--dt-ms"),
    ("delay_float", ["analyze", "one-dof", "--delay-samples", "1.5"], "--delay-samples"),
    ("delay_negative", ["analyze", "one-dof", "--delay-samples", "-3"], "--delay-samples"),
    ("config_missing", ["analyze", "one-dof", "--config", "/nonexistent/x.toml"], "--config"),
    ("unknown_command", ["frobnicate"], "COMMAND"),
    ("ill_conditioned", ["analyze", "one-dof", "--mass", "10000", "--virtual-mass", "0.001"],
     "one-dof parameters: minreal changed the frequency response of dob"),
]

LINE = re.compile(r"^error: \S.*: .+$")


def _check(capsys, code: int, must: str) -> str:
    out, err = capsys.readouterr()
    lines = err.strip().splitlines()
    assert code == 2
    assert len(lines) == 1, err
    assert LINE.match(lines[0]), lines[0]
    assert "Traceback" not in err and "Traceback" not in out
    assert must in lines[0], lines[0]
    return lines[0]


@pytest.mark.parametrize("name,argv,must", FLAGS, ids=[f[0] for f in FLAGS])
def test_bad_flag(capsys, tmp_path, name, argv, must):
    try:
        code = main([*argv, "--out", str(tmp_path / "out")] if argv[0] == "analyze" else argv)
    except SystemExit as exc:  # argparse usage errors
        code = int(exc.code or 0)
    line = _check(capsys, code, must)
    if "must" in line or "invalid" in line:
        assert "(got " in line
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("name,old,new,key", SCENARIOS, ids=[s[0] for s in SCENARIOS])
def test_bad_scenario(capsys, tmp_path, name, old, new, key):
    if not _has("simulate"):
        pytest.skip("odv simulate not available")
    assert old in E2
    path = tmp_path / f"{name}.toml"
    path.write_text(E2.replace(old, new, 1))
    out = tmp_path / "out"
    try:
        code = main(["simulate", str(path), "--out", str(out)])
    except SystemExit as exc:
        code = int(exc.code or 0)
    line = _check(capsys, code, key)
    assert line.startswith(f"error: {path}: ")
    if name != "toml_syntax":
        assert "(got " in line or "unknown key" in line
    if name == "unknown_key":
        assert "did you mean 'mass'" in line
    assert not out.exists() or not any(out.iterdir())


def test_bad_override(capsys, tmp_path):
    if not _has("simulate"):
        pytest.skip("odv simulate not available")
    code = main(["simulate", "E2", "--set", "observer.q_zeta=-1", "--out", str(tmp_path / "o")])
    _check(capsys, code, "observer.q_zeta")
    assert not (tmp_path / "o").exists()


def test_corpus_size():
    assert len({s[0] for s in SCENARIOS}) + len({f[0] for f in FLAGS}) >= 30


@pytest.mark.parametrize(("setting", "key"), [
    ('robot.model="nope"', "robot.model"),
    ('robot.model="/tmp"', "robot.model"),
    ('robot.site="X"', "robot.site"),
    ('robot.joints=["j1", "j9"]', "robot.joints"),
    ("run.q0=[1, 2]", "run.q0"),
    ("run.q0=[0, 9, 0]", "run.q0"),
    ('run.rendered="x"', "run.rendered"),
    ("object.p_EG_E=[1e308, 0, 0]", "object.p_EG_E"),
    ("run.duration=1e308", "run.duration"),
    ("run.physics_dt=1e-9", "run.physics_dt"),
    ("controller.bandwidth_hz=1e308", "controller.bandwidth_hz"),
    ("controller.bandwidth_hz=100", "controller.bandwidth_hz"),
    ("virtual_object.mass=1e308", "virtual_object.mass"),
    ("observer.mass=true", "observer.mass"),
    ("virtual_object.K_P=[true, 1, 1]", "virtual_object.K_P"),
    ("supervisor.max_joint_speed=[1, 2]", "supervisor.max_joint_speed"),
    ("sensor.bias=[1e308, 0, 0, 0, 0, 0]", "sensor.bias"),
    ("operator.arm_stiffness=1e308", "operator.arm_stiffness"),
    ("operator.feedforward_force=[1e308, 0, 0]", "operator.feedforward_force"),
    ("operator.pivot=[0, 1e308]", "operator.pivot"),
    ("operator.hand_mass=1e-300", "operator.hand_mass"),
    ("operator.co_contraction=1e308", "operator.co_contraction"),
    ("object={mass = 1e308, p_EB_E = [0, 0, 0], inertia_B = [0.1, 0.1, 0.1]}",
     "object.mass: must be within +-10000 kg"),
    ("object={mass = 1.0, p_EB_E = [1e308, 0, 0], inertia_B = [0.1, 0.1, 0.1]}",
     "object.p_EB_E: must be within +-10 m"),
])
def test_robot_and_magnitude_errors_are_one_line_before_any_work(tmp_path, capsys, setting, key):
    out = tmp_path / "out"
    code = main(["simulate", "E2", "--set", setting, "--out", str(out)])
    line = _check(capsys, code, key)
    assert "(with --set)" in line
    assert not out.exists()


@pytest.mark.parametrize(("flag", "name", "expect"), [
    ("--log-viewer", "run.rrd", "is a directory (it must name a file)"),
    ("--video", "run.mp4", "is a directory (it must name a file)"),
    ("--log-viewer", "file/run.rrd", "which is not a directory"),
])
def test_an_extra_output_that_cannot_be_a_file_is_refused_before_the_run(tmp_path, capsys,
                                                                         flag, name, expect):
    (tmp_path / "run.rrd").mkdir()
    (tmp_path / "run.mp4").mkdir()
    (tmp_path / "file").write_text("")
    out = tmp_path / "out"
    code = main(["simulate", "E2", "--set", "run.duration=0.1", "--no-ideal", "--out", str(out),
                 flag, str(tmp_path / name)])
    assert expect in _check(capsys, code, f"{flag}: ")
    assert not out.exists()
