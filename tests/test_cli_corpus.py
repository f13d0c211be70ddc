"""The command line as a hostile user meets it: bad files, values, limits, flags, --out.

Every case goes through ``odv.cli.main.main`` in this process and must give exactly one line
on stderr, ``error: <file or flag>: [<key>: ]<problem>[ (got <value>)]``, exit status 2 and no
traceback; it must fail before any work starts (the functions that simulate, analyse, identify
or stage an output directory raise if called) and leave nothing behind (the working directory
holds the same files after as before). With tests/test_cli_errors.py: more than 150 cases.
"""

from __future__ import annotations

import os
import re
import tomllib
from importlib import resources
from pathlib import Path

import pytest

from odv.cli.main import main
from odv.config import dumps_toml

E2_TEXT = (resources.files("odv.experiments") / "scenarios" / "E2.toml").read_text()
E2 = tomllib.loads(E2_TEXT)
LINE = re.compile(r"^error: \S.*: .+$")


def e2_with(**changes: object) -> str:
    """E2.toml with dotted keys set (None deletes the key)."""
    data = tomllib.loads(E2_TEXT)
    for dotted, value in changes.items():
        *path, last = dotted.split("__")
        node = data
        for part in path:
            node = node.setdefault(part, {})
        if value is None:
            node.pop(last, None)
        else:
            node[last] = value
    return dumps_toml(data)


# (id, file content (str, bytes) or a special kind, text the message must contain)
FILES = [
    ("ragged_inertia", e2_with(virtual_object__inertia_G=[[1, 2], [3]]),
     "virtual_object.inertia_G: must be a rectangular array"),
    ("waypoints_string", e2_with(operator__waypoints="abc"),
     "operator.waypoints: must be a list (got 'abc')"),
    ("waypoint_row_of_3", E2_TEXT.replace("[1.5, 0.0, 0.0, 0.6]", "[1.5, 0.0, 0.6]"),
     "operator.waypoints: must be a rectangular array"),
    ("waypoint_rows_all_3", e2_with(operator__waypoints=[[1.5, 0.0, 0.6], [3.5, 0.0, 0.6]]),
     "operator.waypoints: rows must all have 4 values"),
    ("waypoint_string_entry", e2_with(operator__waypoints=[[1.5, 0.0, 0.0, "x"]]),
     "operator.waypoints: must be an array of numbers"),
    ("binary", bytes(range(256)) * 8, "must be a TOML text file, is binary"),
    ("invalid_utf8", b'name = "\xff\xfe"\n', "must be UTF-8 text (byte 0xff at offset 8"),
    ("latin1", 'description = "d\xe9j\xe0"\nname = "x"\n'.encode("latin-1"), "must be UTF-8"),
    ("directory", "DIR", "must be a TOML file, is a directory"),
    ("fifo", "FIFO", "must be a TOML file, is not a regular file"),
    ("dangling_symlink", "DANGLING", "no such file"),
    ("too_large", "x = 1\n" + "# padding\n" * 120_000, "must be at most 1000000 bytes"),
    ("deep_5000", "x = " + "[" * 5000 + "]" * 5000 + "\n", "nested deeper than 4 levels"),
    ("deep_5", e2_with(virtual_object__K_P=[[[[[1.0]]]]]), "must be an array at most 4 deep"),
    ("empty", "", "is empty"),
    ("only_comments", "# nothing here\n\n", "is empty"),
    ("toml_duplicate_key", "name = \"again\"\n" + E2_TEXT, "invalid TOML"),
    ("name_parent_path", e2_with(name="../../x"), "name: must be a name"),
    ("name_absolute", e2_with(name="/tmp/x"), "name: must be a name"),
    ("name_hidden", e2_with(name=".hidden"), "name: must be a name"),
    ("name_slash", e2_with(name="a/b"), "name: must be a name"),
    ("name_too_long", e2_with(name="a" * 65), "name: must be a name"),
    ("name_number", e2_with(name=5), "name: must be a string (got 5)"),
    ("description_number", e2_with(description=3), "description: must be a string"),
    ("unknown_top_key", e2_with(nmae="E2"), "nmae: unknown key; did you mean 'name'?"),
    ("section_is_number", e2_with(run=3), "run: must be a table (got 3)"),
    ("key_is_table", e2_with(virtual_object__mass={"value": 1.0}),
     "virtual_object.mass: must be a number"),
    ("mass_true", e2_with(virtual_object__mass=True), "virtual_object.mass: must be a number "
     "(got true)"),
    ("mass_string_number", e2_with(virtual_object__mass="15"),
     "virtual_object.mass: must be a number (got '15')"),
    ("mass_list", e2_with(virtual_object__mass=[15.0]), "virtual_object.mass: must be a number"),
    ("observer_mass_false", e2_with(observer__mass=False), "observer.mass: must be a number"),
    ("delay_true", e2_with(sensor__delay_samples=True), "sensor.delay_samples: must be an integer"),
    ("delay_1e9", e2_with(sensor__delay_samples=1e9),
     "sensor.delay_samples: 1e+09 samples is above the limit of 10000"),
    ("delay_2p5", e2_with(sensor__delay_samples=2.5), "sensor.delay_samples: must be an integer"),
    ("flag_string", e2_with(controller__handling_force_compensation="yes"),
     "controller.handling_force_compensation: must be true or false (got 'yes')"),
    ("flag_zero", e2_with(controller__disturbance_cancellation=0),
     "controller.disturbance_cancellation: must be true or false"),
    ("method_number", e2_with(observer__method=1), "observer.method: must be a string"),
    ("method_space", e2_with(observer__method="dob "), "observer.method: must be one of"),
    ("K_P_short", e2_with(virtual_object__K_P=[1.0, 2.0]), "virtual_object.K_P"),
    ("K_P_2x3", e2_with(virtual_object__K_P=[[1, 2, 3], [4, 5, 6]]), "virtual_object.K_P"),
    ("K_P_strings", e2_with(virtual_object__K_P=["a", "b", "c"]), "virtual_object.K_P"),
    ("K_P_mixed", e2_with(virtual_object__K_P=[1.0, "a", 3.0]),
     "virtual_object.K_P: must be an array of numbers"),
    ("K_P_bool", e2_with(virtual_object__K_P=[1.0, True, 3.0]),
     "virtual_object.K_P: must be an array of numbers"),
    ("K_P_table", e2_with(virtual_object__K_P=[{"a": 1}]),
     "virtual_object.K_P: must be an array of numbers"),
    ("inertia_4x4", e2_with(virtual_object__inertia_G=[[1, 0, 0, 0]] * 4),
     "virtual_object.inertia_G"),
    ("q0_string", e2_with(run__q0="home"), "run.q0"),
    ("q0_nested", e2_with(run__q0=[[0.0, 1.2, 0.9]]), "run.q0"),
    ("q0_four", e2_with(run__q0=[0.0, 1.2, 0.9, 0.0]), "run.q0: must have 3 entries"),
    ("joints_string", e2_with(robot={"joints": "j1"}), "robot.joints"),
    ("joints_numbers", e2_with(robot={"joints": [1, 2]}), "robot.joints"),
    ("model_empty", e2_with(robot={"model": ""}), "robot.model"),
    ("model_missing_file", e2_with(robot={"model": "../nope.xml"}),
     "robot.model: no such MJCF file"),
    ("integrator", e2_with(run__integrator="rk5"), "run.integrator: must be one of"),
    ("log_every_zero", e2_with(run__log_every=0), "run.log_every: must be >= 1"),
    ("log_every_fraction", e2_with(run__log_every=1.5), "run.log_every: must be an integer"),
    ("duration_zero", e2_with(run__duration=0.0), "run.duration: must be > 0 s"),
    ("duration_below_a_period", e2_with(run__duration=0.001),
     "run.duration: must be at least one control period (0.002 s)"),
    ("duration_inf", e2_with(run__duration=float("inf")), "run.duration: must be finite"),
    ("duration_1e308", e2_with(run__duration=1e308), "run.duration: must be <= 86400 s"),
    ("control_dt_text", e2_with(run__control_dt="2ms"), "run.control_dt: must be a number"),
    ("physics_dt_1e-9", e2_with(run__physics_dt=1e-9), "run.physics_dt: must be >= 1e-05 s"),
    ("substeps_limit", e2_with(run__control_dt=0.1, run__physics_dt=2e-5),
     "run.physics_dt: control_dt / physics_dt = 5000 physics steps per control period is "
     "above the limit of 1000"),
    ("physics_steps_limit", e2_with(run__duration=80000.0, run__physics_dt=1e-5,
                                    run__control_dt=0.001),
     "run.duration: duration / physics_dt = 8e+09 physics steps is above the limit of 2e+09"),
    ("log_rows_limit", e2_with(run__duration=86000.0),
     "run.duration: duration / (control_dt x log_every) = 4.3e+07 logged periods is above the "
     "limit of 2e+06"),
    ("sensor_range_negative", e2_with(sensor__range=[-1.0] * 6), "sensor.range"),
    ("sensor_noise_5", e2_with(sensor__noise_std=[0.0] * 5), "sensor.noise_std"),
    ("sensor_period_zero", e2_with(sensor__period_steps=0), "sensor.period_steps: must be >= 1"),
    ("encoder_counts", e2_with(encoders={"counts_per_rev": -1}), "encoders.counts_per_rev"),
    ("encoder_counts_huge", e2_with(encoders={"counts_per_rev": 2**62}),
     "encoders.counts_per_rev: must be <= 2^32"),
    ("encoder_cutoff_nyquist", e2_with(encoders={"filter_cutoff_hz": 400.0}),
     "encoders.filter_cutoff_hz: must be below 250 Hz, the Nyquist frequency"),
    ("encoder_cutoff_huge", e2_with(encoders={"filter_cutoff_hz": 1e308}),
     "encoders.filter_cutoff_hz: must be <= 50000 Hz"),
    ("sensor_period_huge", e2_with(sensor__period_steps=10**9),
     "sensor.period_steps: must be <= 1000 control periods"),
    ("sensor_lowpass_huge", e2_with(sensor__lowpass_hz=1e308), "sensor.lowpass_hz: must be <="),
    ("sensor_lowpass_nyquist", e2_with(sensor__period_steps=3, sensor__lowpass_hz=100.0),
     "sensor.lowpass_hz: must be below 83.3333 Hz"),
    ("operator_frame_number", e2_with(operator__frame=3), "operator.frame: must be a string"),
    ("operator_pivot_string", e2_with(operator__pivot="x"), "operator.pivot: must be a list"),
    ("operator_mass_zero", e2_with(operator__hand_mass=0.0), "operator.hand_mass"),
    ("supervisor_enabled_string", e2_with(supervisor={"enabled": "true"}),
     "supervisor.enabled: must be true or false"),
    ("supervisor_unknown", e2_with(supervisor={"max_speed": 1.0}),
     "supervisor.max_speed: unknown key"),
    ("stop_joint_accel_zero", e2_with(supervisor={"stop_joint_accel": 0.0}),
     "supervisor.stop_joint_accel: must be > 0 rad/s^2"),
    ("stop_joint_accel_per_joint", e2_with(supervisor={"stop_joint_accel": [10.0, 10.0]}),
     "supervisor.stop_joint_accel: must have one value per joint (3 joints)"),
    ("stop_joint_jerk_alone", e2_with(supervisor={"stop_joint_jerk": 5000.0}),
     "supervisor.stop_joint_jerk: needs stop_joint_accel"),
    ("object_mass_alone", e2_with(object={"mass": 2.0}),
     "object.mass: mass, p_EB_E and inertia_B must be given together"),
    ("object_R_not_rotation", e2_with(object={"R_EB": [[2, 0, 0], [0, 1, 0], [0, 0, 1]]}),
     "object.R_EB: must be a rotation matrix"),
    ("object_grip_far", e2_with(object={"p_EH_E": [100.0, 0.0, 0.0]}),
     "object.p_EH_E: must be within 10 m"),
    ("nan_policy", e2_with(controller__nan_policy="ignore"), "controller.nan_policy"),
    ("q_omega_negative", e2_with(observer__q_omega_n=-1.0), "observer.q_omega_n"),
    ("gravity_huge", e2_with(virtual_object__gravity_v=[0.0, 0.0, 1e9]),
     "virtual_object.gravity_v"),
]


def _write_input(folder: Path, name: str, content: str | bytes) -> str:
    path = folder / f"{name}.toml"
    if content == "DIR":
        path.mkdir()
    elif content == "FIFO":
        os.mkfifo(path)
    elif content == "DANGLING":
        path.symlink_to(folder / "absent.toml")
    elif isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content)
    return os.path.relpath(path)


@pytest.fixture
def workdir(tmp_path, monkeypatch):
    """A fresh working directory with an inputs/ folder; fails the test if any work starts
    or if a file appears or disappears."""
    import odv.analysis
    import odv.driver.loop
    import odv.driver.sim
    import odv.experiments.reproduce
    import odv.experiments.runner
    import odv.identification.experiment
    import odv.outdir

    def no_work(*args, **kwargs):
        raise AssertionError("work started before the input was refused")

    for module, name in [(odv.experiments.runner, "run_scenario"),
                         (odv.experiments.runner, "simulate_ideal"),
                         (odv.experiments.runner, "prepare"),
                         (odv.experiments.reproduce, "reproduce"),
                         (odv.identification.experiment, "identify_in_simulation"),
                         (odv.analysis, "analyze_continuous"),
                         (odv.analysis, "stability_map"),
                         (odv.driver.loop, "run_driver"),
                         (odv.driver.sim, "SimRobot"),
                         (odv.outdir, "staged")]:
        monkeypatch.setattr(module, name, no_work)
    (tmp_path / "inputs").mkdir()
    (tmp_path / "inputs" / "a_file").write_text("not a directory\n")
    other = tmp_path / "inputs" / "notes"
    other.mkdir()
    (other / "thesis.tex").write_text("mine\n")
    monkeypatch.chdir(tmp_path)
    yield tmp_path


def _tree(root: Path) -> set[str]:
    return {str(p.relative_to(root)) for p in root.rglob("*")}


def _refused(capsys, workdir: Path, argv: list[str], must: str, source: str | None = None):
    before = _tree(workdir)
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse's own usage errors
        code = int(exc.code or 0)
    out, err = capsys.readouterr()
    lines = err.strip().splitlines()
    assert code == 2, err
    assert len(lines) == 1, err
    assert LINE.match(lines[0]), lines[0]
    assert "Traceback" not in err + out
    assert must in lines[0], lines[0]
    if source is not None:
        assert lines[0].startswith(f"error: {source}"), lines[0]
    assert _tree(workdir) == before
    return lines[0]


@pytest.mark.parametrize("name,content,must", FILES, ids=[f[0] for f in FILES])
def test_bad_scenario_file(capsys, workdir, name, content, must):
    path = _write_input(workdir / "inputs", name, content)
    _refused(capsys, workdir, ["simulate", path, "--out", "out"], must, f"{path}: ")


FRANKA = ["run", "fr3_mass", "--robot", "franka", "--robot-host", "127.0.0.1", "--ft",
          "netft://127.0.0.1", "--ft-mount"]

# (id, argv with {in} for the inputs folder, text the message must contain, source)
ARGV = [
    # odv run --ft-mount
    ("mount_mm", [*FRANKA, "{in}/mount_mm.toml"], "p_ES_E: must be within 1 m of E (metres, "
     "not millimetres)", "inputs/mount_mm.toml: "),
    ("mount_degrees", [*FRANKA, "{in}/mount_deg.toml"], "rpy_ES: must be angles within +-2 pi "
     "rad (radians, not degrees)", "inputs/mount_deg.toml: "),
    ("mount_unknown_key", [*FRANKA, "{in}/mount_key.toml"], "xyz: unknown key",
     "inputs/mount_key.toml: "),
    ("mount_sign", [*FRANKA, "{in}/mount_sign.toml"], "sign: must be +1 or -1",
     "inputs/mount_sign.toml: "),
    ("mount_missing", [*FRANKA, "{in}/nope.toml"], "no such file", "inputs/nope.toml: "),
    ("mount_on_sim", ["run", "fr3_mass", "--ft-mount", "{in}/mount_mm.toml"],
     "only with --robot franka", "--ft-mount: "),
    ("run_deadline_inf", ["run", "fr3_mass", "--deadline-ms", "inf"],
     "must be a finite number > 0", "--deadline-ms: "),
    ("run_deadline_above_period", ["run", "fr3_mass", "--deadline-ms", "5"],
     "must be at most the control period run.control_dt = 1 ms", "--deadline-ms: "),
    ("run_max_tare_zero", ["run", "fr3_mass", "--max-tare", "0", "2"],
     "must be two finite normal numbers > 0 (N, N m), at most 1e4", "--max-tare: "),
    ("run_max_tare_nan", ["run", "fr3_mass", "--max-tare", "20", "nan"],
     "must be two finite normal numbers > 0 (N, N m), at most 1e4", "--max-tare: "),
    ("run_max_tare_subnormal", ["run", "fr3_mass", "--max-tare", "2", "1e-320"],
     "must be two finite normal numbers > 0", "--max-tare: "),
    ("run_driver_log", ["run", "fr3_mass", "--set", "run.duration=86000", "--set",
                        "run.log_every=100"],  # the driver logs every period: 35 GB
     "run.duration: (duration + hold_time + the stop's 1 s) / control_dt = 8.60012e+07 logged "
     "periods is above the limit of 2e+06 (the driver logs every period in memory",
     "fr3_mass (with --set): "),
    ("run_ft_bad_ipv6", ["run", "fr3_mass", "--robot", "franka", "--robot-host", "127.0.0.1",
                         "--ft", "netft://[::1"], "must be netft://HOST", "ft: "),
    # --set
    ("set_seed_beyond_64_bits", ["simulate", "E2", "--set", "sensor.seed=99999999999999999999"],
     "sensor.seed: must be < 2^63", "E2 (with --set)"),
    ("set_no_equals", ["simulate", "E2", "--set", "run.duration"], "must look like key=value",
     "--set"),
    ("set_empty_key", ["simulate", "E2", "--set", "=3"], "must look like key=value", "--set"),
    ("set_empty_part", ["simulate", "E2", "--set", "run..duration=1"],
     "must look like key=value", "--set"),
    ("set_below_number", ["simulate", "E2", "--set", "run.duration.x=1"],
     "'duration' is not a table", "--set run.duration.x"),
    ("set_section_number", ["simulate", "E2", "--set", "run=1"], "run: must be a table",
     "E2 (with --set)"),
    ("set_bad_toml_value", ["simulate", "E2", "--set", "run.duration=[1"],
     "run.duration: must be a number (got '[1')", "E2 (with --set)"),
    ("set_deep", ["simulate", "E2", "--set", "run.q0=" + "[" * 3000 + "]" * 3000],
     "nested deeper than 4 levels", "--set run.q0"),
    ("set_name_path", ["simulate", "E2", "--set", 'name="../x"'], "name: must be a name",
     "E2 (with --set)"),
    ("set_unknown", ["simulate", "E2", "--set", "run.duratoin=1"],
     "run.duratoin: unknown key; did you mean 'duration'?", "E2 (with --set)"),
    ("set_bool_mass", ["simulate", "E2", "--set", "virtual_object.mass=true"],
     "virtual_object.mass: must be a number (got true)", "E2 (with --set)"),
    ("set_delay_huge", ["simulate", "E2", "--set", "sensor.delay_samples=100000000"],
     "above the limit of 10000", "E2 (with --set)"),
    ("set_log_rows", ["simulate", "E2", "--set", "run.duration=7200"],
     "--limit log_rows=N raises it", "E2 (with --set)"),
    # scenario names
    ("scenario_unknown", ["simulate", "E9"], "not a scenario file or a built-in name", "E9: "),
    ("scenario_traversal", ["simulate", "../scenarios/E2"],
     "not a scenario file or a built-in name", "../scenarios/E2: "),
    ("scenario_empty_name", ["simulate", ""], "must be a TOML file or a built-in name",
     "scenario: "),
    ("scenario_missing_file", ["simulate", "nope.toml"], "no such file", "nope.toml: "),
    ("scenario_missing_arg", ["simulate"], "the following arguments are required", None),
    # --limit
    ("limit_unknown", ["simulate", "E2", "--limit", "memory=1"], "must be NAME=VALUE with NAME "
     "one of", "--limit: "),
    ("limit_no_value", ["simulate", "E2", "--limit", "log_rows"], "must be NAME=VALUE",
     "--limit: "),
    ("limit_text", ["simulate", "E2", "--limit", "log_rows=lots"], "must be a number",
     "--limit log_rows: "),
    ("limit_negative", ["simulate", "E2", "--limit", "log_rows=-1"], "must be a finite number > 0",
     "--limit log_rows: "),
    ("limit_nan", ["simulate", "E2", "--limit", "log_rows=nan"], "must be a finite number > 0",
     "--limit log_rows: "),
    ("limit_raised_not_enough", ["simulate", "E2", "--set", "run.duration=7200", "--limit",
                                 "log_rows=3e6"], "above the limit of 3e+06", "E2 (with --set)"),
    # flags and commands
    ("unknown_flag", ["simulate", "E2", "--fast"], "unrecognized arguments", None),
    ("gif_with_value", ["simulate", "E2", "--gif=yes"], "--gif", None),
    ("unknown_command", ["simulat", "E2"], "invalid choice", None),
    ("reproduce_extra", ["reproduce", "now"], "unrecognized arguments", None),
    # odv analyze one-dof
    ("od_mass_huge", ["analyze", "one-dof", "--mass", "1e308"],
     "mass: must be in [0.001, 10000] kg (got 1e+308)", "--mass: "),
    ("od_mass_inf", ["analyze", "one-dof", "--mass", "inf"], "mass: must be finite", "--mass: "),
    ("od_mass_word", ["analyze", "one-dof", "--mass", "true"], "invalid float value", "--mass"),
    ("od_vmass_tiny", ["analyze", "one-dof", "--virtual-mass", "1e-300"],
     "virtual_mass: must be in [0.001, 10000] kg", "--virtual-mass: "),
    ("od_dt_zero", ["analyze", "one-dof", "--dt-ms", "0"], "dt: must be in", "--dt-ms: "),
    ("od_dt_huge", ["analyze", "one-dof", "--dt-ms", "1e9"], "dt: must be in", "--dt-ms: "),
    ("od_delay_huge", ["analyze", "one-dof", "--delay-samples", "100000000"],
     "delay_samples: 1e+08 samples is above the limit of 500", "--delay-samples: "),
    ("od_delay_text", ["analyze", "one-dof", "--delay-samples", "many"], "invalid int value",
     "--delay-samples"),
    ("od_crossover_nyquist", ["analyze", "one-dof", "--crossover-hz", "300"],
     "must be below the Nyquist frequency", "--crossover-hz: "),
    ("od_q_hz_zero", ["analyze", "one-dof", "--q-hz", "0"], "q_hz: must be in", "--q-hz: "),
    ("od_margin_90", ["analyze", "one-dof", "--phase-margin-deg", "90"], "must be in (0, 90)",
     "--phase-margin-deg: "),
    ("od_damping_negative", ["analyze", "one-dof", "--virtual-damping", "-1"],
     "virtual_damping: must be in", "--virtual-damping: "),
    ("od_stiffness_huge", ["analyze", "one-dof", "--virtual-stiffness", "1e300"],
     "virtual_stiffness: must be in", "--virtual-stiffness: "),
    ("od_zeta_zero", ["analyze", "one-dof", "--virtual-zeta", "0"], "virtual_zeta: must be in",
     "--virtual-zeta: "),
    ("od_wn_tiny", ["analyze", "one-dof", "--virtual-wn-hz", "1e-300"],
     "virtual_wn_hz: must be in", "--virtual-wn-hz: "),
    ("od_config_dir", ["analyze", "one-dof", "--config", "inputs/notes"],
     "must be a TOML file, is a directory", "--config: inputs/notes"),
    ("od_config_unknown", ["analyze", "one-dof", "--config", "{in}/cfg_unknown.toml"],
     "masss: unknown key; did you mean 'mass'?", None),
    ("od_config_bool", ["analyze", "one-dof", "--config", "{in}/cfg_bool.toml"],
     "mass: must be a number (got true)", None),
    ("od_config_binary", ["analyze", "one-dof", "--config", "{in}/cfg_binary.toml"],
     "is binary", "--config: "),
    ("od_limit_raised_still_refused", ["analyze", "one-dof", "--delay-samples", "600",
                                       "--limit", "one_dof_delay=550"],
     "above the limit of 550", "--delay-samples: "),
    # odv analyze stability-map
    ("sm_ratios_huge", ["analyze", "stability-map", "--ratios", "100000000"],
     "5e+09 grid points is above the limit of 1e+06", "--ratios: "),
    ("sm_ratios_one", ["analyze", "stability-map", "--ratios", "1"], "must be >= 2", "--ratios: "),
    ("sm_ratios_fraction", ["analyze", "stability-map", "--ratios", "1.5"], "invalid int value",
     "--ratios"),
    ("sm_delay_huge", ["analyze", "stability-map", "--max-delay", "1000000"],
     "above the limit of 500", "--max-delay: "),
    ("sm_delay_negative", ["analyze", "stability-map", "--max-delay", "-1"], "must be >= 0",
     "--max-delay: "),
    ("sm_ratio_min_zero", ["analyze", "stability-map", "--ratio-min", "0"], "must be in",
     "--ratio-min: "),
    ("sm_ratio_order", ["analyze", "stability-map", "--ratio-min", "3"],
     "must satisfy 0 < ratio_min < ratio_max", "--ratio-min: "),
    ("sm_ratio_max_inf", ["analyze", "stability-map", "--ratio-max", "inf"], "must be finite",
     "--ratio-max: "),
    ("sm_ratio_max_nan", ["analyze", "stability-map", "--ratio-max", "nan"], "must be finite",
     "--ratio-max: "),
    # odv identify
    ("id_periods_zero", ["identify", "E2", "--periods", "0"], "must be >= 1", "--periods: "),
    ("id_periods_huge", ["identify", "E2", "--periods", "1000000"], "above the limit of 100",
     "--periods: "),
    ("id_periods_text", ["identify", "E2", "--periods", "abc"], "invalid int value", "--periods"),
    ("id_bad_set", ["identify", "E2", "--set", "object.mass=true"],
     "object.mass: must be a number", "E2 (with --set)"),
    ("id_scenario_dir", ["identify", "inputs/notes"], "not a scenario file", None),
    ("id_log_rows", ["identify", "E2", "--periods", "100", "--set", "run.control_dt=0.0001",
                     "--set", "run.physics_dt=0.0001"],
     "held in memory: fewer --periods or a longer run.control_dt; --limit log_rows=N",
     "--periods: "),
    ("id_log_rows_default_periods", ["identify", "E2", "--set", "run.control_dt=0.00001",
                                     "--set", "run.physics_dt=0.00001"],
     "fewer --periods or a longer run.control_dt", "E2 (with --set): "),
    ("id_no_equals", ["identify", "E2", "--set", "object.mass"], "must look like key=value",
     "--set"),
    ("robot_no_file", ["robot", "inputs/nope.xml"], "no such MJCF file", "model: "),
    ("robot_dir", ["robot", "inputs/notes"], "not an MJCF or URDF file", "model: "),
    ("robot_garbage", ["robot", "inputs/garbage.xml"], "MuJoCo cannot load it", "model: "),
    ("robot_site", ["robot", "scara", "--site", "nope"], "no such site", "site: "),
    ("robot_q_short", ["robot", "scara", "--q", "1,2"], "must have shape (3,)", "q: "),
    ("robot_q_nan", ["robot", "scara", "--q", "1,nan,2"], "must be finite", "q: "),
    ("robot_q_text", ["robot", "scara", "--q", "1,x,2"], "must be numbers separated by commas",
     "--q: "),
    ("robot_q_huge", ["robot", "scara", "--q", "1e308,0,0"], "within 100 rad", "q: "),
    ("robot_q_range", ["robot", "panda", "--q", "0,0,0,0,0,0,0"],
     "must be inside the joints' ranges (joint4: 0 is outside", "q: "),
]


@pytest.fixture
def config_inputs(workdir):
    (workdir / "inputs" / "cfg_unknown.toml").write_text("masss = 3.0\n")
    (workdir / "inputs" / "cfg_bool.toml").write_text("mass = true\n")
    (workdir / "inputs" / "cfg_binary.toml").write_bytes(b"\x00\x01\x02")
    (workdir / "inputs" / "mount_mm.toml").write_text("p_ES_E = [0.0, 0.0, 37.5]\n")
    (workdir / "inputs" / "mount_deg.toml").write_text("rpy_ES = [0.0, 0.0, 90.0]\n")
    (workdir / "inputs" / "mount_key.toml").write_text("xyz = [0.0, 0.0, 0.04]\n")
    (workdir / "inputs" / "mount_sign.toml").write_text("sign = 0.5\n")
    (workdir / "inputs" / "garbage.xml").write_bytes(b"\x00\xff<mujoco><worldbody>")
    return workdir


@pytest.mark.parametrize("name,argv,must,source", ARGV, ids=[a[0] for a in ARGV])
def test_bad_argv(capsys, config_inputs, name, argv, must, source):
    argv = [a.replace("{in}", "inputs") for a in argv]
    _refused(capsys, config_inputs, argv, must, source)


def test_a_screenshot_that_cannot_be_written_is_refused_before_the_session(
        capsys, workdir, monkeypatch):
    """odv view took the screenshot at the end of the session, into a directory: an OSError
    after it, and the session's --out was never written."""
    import odv.experiments.interactive

    def no_session(*args, **kwargs):
        raise AssertionError("the session started")

    monkeypatch.setattr(odv.experiments.interactive, "view", no_session)
    monkeypatch.setenv("DISPLAY", ":99")
    (workdir / "shot.png").mkdir()
    _refused(capsys, workdir, ["view", "E2", "--screenshot", "shot.png"],
             "is a directory (it must name a file)", "--screenshot: ")
    _refused(capsys, workdir, ["view", "E2", "--screenshot", "inputs/a_file/shot.png"],
             "which is not a directory", "--screenshot: ")


# every command with --out, and what its output directory may not be
OUT_COMMANDS = {
    "simulate": ["simulate", "E2"],
    "reproduce": ["reproduce", "--quick"],
    "identify": ["identify", "E2"],
    "one-dof": ["analyze", "one-dof"],
    "stability-map": ["analyze", "stability-map"],
    "run": ["run", "fr3_mass"],
}
OUT_CASES = [
    ("empty", "", "--out: must be a directory path (got '')"),
    ("blank", "  ", "--out: must be a directory path"),
    ("existing_file", "inputs/a_file", "--out: exists and is not a directory"),
    ("below_a_file", "inputs/a_file/run", "--out: is below"),
    ("deep_below_a_file", "inputs/a_file/x/y/z", "which is not a directory"),
    ("foreign_directory", "inputs/notes", "--out: is a directory with other content than odv's"),
    ("working_directory", ".", "--out: contains the working directory"),
    ("parent_of_working_directory", "..", "--out: contains the working directory"),
    ("unwritable", "/proc/odv-out", "--out: cannot be written"),
]


@pytest.mark.parametrize("command", OUT_COMMANDS)
@pytest.mark.parametrize("name,out,must", OUT_CASES, ids=[c[0] for c in OUT_CASES])
def test_bad_out(capsys, workdir, command, name, out, must):
    _refused(capsys, workdir, [*OUT_COMMANDS[command], "--out", out], must, "--out")
    assert (workdir / "inputs" / "notes" / "thesis.tex").read_text() == "mine\n"


def test_the_corpus_has_more_than_150_cases():
    import test_cli_errors as old

    n_old = (len(old.SCENARIOS) + len(old.FLAGS) + 1
             + len(old.test_robot_and_magnitude_errors_are_one_line_before_any_work
                   .pytestmark[0].args[1]))
    n_new = len(FILES) + len(ARGV) + len(OUT_COMMANDS) * len(OUT_CASES)
    assert n_old + n_new >= 150, (n_old, n_new)
