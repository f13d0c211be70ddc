"""``odv run``: a scenario through the driver loop, on the simulated plant or a real robot."""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from pathlib import Path

from odv.cli.flags import add_limit_flag, add_set_flag, check_overrides

ROBOTS = ("sim", "franka")
#: the compute budget of one period on the robot (ms): the FR3's 1 kHz loop, with a margin
DEFAULT_DEADLINE_MS = 0.8


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "run",
        help="run a scenario through the driver loop: odv's simulator, or a Franka arm and a "
             "Net F/T sensor",
        description=(
            "Run SCENARIO through the driver loop (the loop a real robot runs): start at the "
            "current pose with the F/T sensor tared, render the virtual object for the "
            "scenario's duration under the supervisor, hold, stop. --robot sim (default) runs "
            "odv's MuJoCo plant in-process; --robot franka drives a Franka arm over the "
            "libfranka protocol (pylibfranka) with a Net F/T sensor. Writes DIR/driver.csv, "
            "DIR/summary.json (and DIR/log.csv for the simulator). docs/franka.md."
        ),
    )
    p.add_argument("scenario", help="scenario TOML file or built-in name (fr3_mass, ...)")
    add_set_flag(p)
    p.add_argument("--robot", choices=ROBOTS, default="sim",
                   help="sim: odv's simulator (default); franka: a Franka arm")
    p.add_argument("--robot-host", metavar="HOST", help="the robot's address (--robot franka)")
    p.add_argument("--ft", metavar="URL",
                   help="the F/T sensor, netft://HOST[:PORT][?cpf=N&cpt=N] (--robot franka)")
    p.add_argument("--ft-mount", metavar="FILE",
                   help="the sensor's mount: a TOML file with p_ES_E (m), rpy_ES (rad) and "
                        "sign, the sensor frame S seen from the model's E (default: S = E, "
                        "the load on the sensor; docs/franka.md) (--robot franka)")
    p.add_argument("--realtime", choices=("enforce", "ignore"), default="enforce",
                   help="libfranka's real-time check (ignore: no real-time kernel, e.g. a "
                        "simulator)")
    p.add_argument("--deadline-ms", type=float, default=None, metavar="MS",
                   help="compute budget of one period (default 0.8 ms; the simulator: none)")
    p.add_argument("--max-tare", type=float, nargs=2, default=None, metavar=("N", "NM"),
                   help="the largest sensor offset the tare takes out, force (N) and moment "
                        "(N m); a larger one refuses the start (default 20 N and 2 N m)")
    p.add_argument("--dry-run", action="store_true",
                   help="check the scenario, the robot, its model and the sensor; move nothing")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="output directory (default results/<scenario>_<robot>)")
    add_limit_flag(p)
    p.set_defaults(run=_run)


def _fail(msg: str) -> int:
    print(f"error: {msg}", file=sys.stderr)
    return 2


def _percentiles(x) -> dict[str, float]:
    import numpy as np

    if len(x) == 0:
        return {}
    return {f"p{q:g}_us": float(np.percentile(x, q) * 1e6) for q in (50, 90, 99, 99.9, 100)}


def _run(args: argparse.Namespace) -> int:
    from odv.errors import ParameterError

    check_overrides(args.overrides)
    if args.robot == "franka":
        if not args.robot_host:
            raise ParameterError("--robot-host", "is needed with --robot franka", None)
        if not args.ft:
            raise ParameterError("--ft", "is needed with --robot franka", None)
        from odv.validation import host

        host("--robot-host", args.robot_host)
    else:
        for flag, value in (("--robot-host", args.robot_host), ("--ft", args.ft),
                            ("--ft-mount", args.ft_mount)):
            if value:
                raise ParameterError(flag, "only with --robot franka", value)
    given_deadline = args.deadline_ms is not None
    if given_deadline and not (math.isfinite(args.deadline_ms) and args.deadline_ms > 0):
        raise ParameterError("--deadline-ms", "must be a finite number > 0", args.deadline_ms)
    if not given_deadline:
        args.deadline_ms = DEFAULT_DEADLINE_MS
    ft_config = None
    if args.ft:
        from odv.driver.netft import NetFTConfig

        ft_config = NetFTConfig.from_url(args.ft)
    from odv.driver.mount import SensorMount, load_mount

    mount = load_mount(args.ft_mount) if args.ft_mount else SensorMount()
    from odv.experiments.scenario import load_scenario
    from odv.outdir import check_out_dir

    scenario = load_scenario(args.scenario, args.overrides)
    try:  # the driver logs every period (run.log_every is the simulator's)
        _params(scenario, 1.0).check_size(scenario.run.control_dt)
    except ParameterError as err:
        raise err.within("run", f"{args.scenario} (with --set)" if args.overrides
                         else args.scenario) from None
    if args.max_tare is not None:  # checked before anything connects
        try:
            _params(scenario, 1.0, args)
        except ParameterError:
            raise ParameterError("--max-tare", "must be two finite normal numbers > 0 (N, "
                                 "N m), at most 1e4", args.max_tare) from None
    # a budget longer than the period would never see an overrun
    if given_deadline and args.deadline_ms > 1e3 * scenario.run.control_dt:
        raise ParameterError("--deadline-ms", "must be at most the control period "
                             f"run.control_dt = {1e3 * scenario.run.control_dt:g} ms (a "
                             "period's compute ends within the period)", args.deadline_ms)
    out = check_out_dir(Path("results") / f"{scenario.name}_{args.robot}" if args.out is None
                        else args.out)
    if args.robot == "franka" and scenario.controller.interface == "position":
        raise ParameterError("--robot franka", "drives the arm in torque mode; "
                             f'{args.scenario} sets controller.interface = "position" '
                             "(--robot sim runs it on odv's simulated joint servo)")
    if args.robot == "sim":
        return _run_sim(args, scenario, out)
    return _run_franka(args, scenario, ft_config, mount, out)


def _params(scenario, deadline: float, args: argparse.Namespace | None = None, **kw):
    """The loop's settings for the scenario; ``args``: the command's (its --max-tare)."""
    from odv.driver.loop import DriverParams

    if args is not None and args.max_tare is not None:
        kw["max_tare_force"], kw["max_tare_moment"] = args.max_tare
    return DriverParams(duration=scenario.run.duration, deadline=deadline, **kw)


def _supervisor(scenario):
    """The supervisor odv simulate runs (the object's points checked), or None when off."""
    from odv.experiments.supervised_run import supervisor_params

    return supervisor_params(scenario) if scenario.supervisor.enabled else None


def _run_sim(args, scenario, out: Path) -> int:
    from odv.driver.loop import run_driver
    from odv.driver.sim import SimRobot, SimSensor

    robot = SimRobot(scenario)
    sensor = SimSensor(robot)
    if args.dry_run:
        print(f"dry run: {scenario.name} on odv's simulator: scenario and plant ready "
              f"({robot.n} joints)")
        return 0
    # the plant waits for the controller: no deadline, and one reading is its tare
    params = _params(scenario, 1e9, args, tare_time=0.0)
    try:
        res = run_driver(robot.cycle, robot, sensor, params, _supervisor(scenario))
    except RuntimeError as err:  # at the start: the tare refused
        return _fail(str(err))
    return _write(out, scenario, res, "sim", {}, {"log.csv": robot.run.log.to_csv()})


def _run_franka(args, scenario, ft_config, mount, out: Path) -> int:
    from odv.driver.franka import FrankaRobot, RobotError, check_model
    from odv.driver.loop import run_driver
    from odv.driver.mount import MountedSensor
    from odv.driver.netft import NetFTClient, SensorSilent
    from odv.experiments.runner import make_cycle

    cycle = make_cycle(scenario)
    if cycle.robot.n != 7:
        return _fail(f"{args.scenario}: [robot] model has {cycle.robot.n} joints; a Franka "
                     "arm has 7")
    try:
        robot = FrankaRobot(args.robot_host, realtime=args.realtime == "enforce")
    except RobotError as err:
        return _fail(str(err))
    client = NetFTClient(ft_config)
    try:
        client.start()
    except SensorSilent as err:
        return _fail(str(err))
    except OSError as err:
        return _fail(f"F/T sensor {ft_config.host}:{ft_config.port}: {err.strerror or err}")
    try:
        check = check_model(robot, cycle.robot)
        if check["position_m"] > 2e-3 or check["rotation_rad"] > 0.01:
            return _fail(f"robot {args.robot_host}: its end-effector frame is "
                         f"{check['position_m'] * 1e3:.1f} mm and {check['rotation_rad']:.3f} "
                         f"rad from odv's E in {scenario.robot.model} (set EE to the sensor "
                         "frame, docs/franka.md)")
        sensor = MountedSensor(client, mount)
        if args.dry_run:
            return _dry_run(args, scenario, client, check, mount)
        try:
            res = run_driver(cycle, robot, sensor,
                             _params(scenario, args.deadline_ms * 1e-3, args),
                             _supervisor(scenario))
        except RuntimeError as err:  # at the start: the robot moving, refusing control
            return _fail(str(err))
    finally:
        client.close()
        robot.close()
    extra = {"ft_mount": dataclasses.asdict(mount), "model_check": check,
             "ft_received": client.received, "ft_lost": client.lost,
             "ft_out_of_order": client.out_of_order, "ft_bad_status": client.bad_status,
             "ft_malformed": client.malformed, "ft_resyncs": client.resyncs}
    return _write(out, scenario, res, "franka", extra)


def _dry_run(args, scenario, client, check, mount) -> int:
    import time

    # the samples that waited in the socket while the checks ran, and the gap of those the
    # full socket dropped meanwhile, are the checks' pause, not the stream's: counted from the
    # first sample after them
    client.poll()
    client.wait(0.05)
    n0, lost0, bad0 = client.received, client.lost, client.bad_status
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < 0.2:
        client.wait(0.05)
    rate = (client.received - n0) / (time.perf_counter() - t0)
    print(f"dry run: {scenario.name} on the Franka at {args.robot_host} with the F/T sensor "
          f"at {client.config.host}:{client.config.port}: nothing moved")
    print(f"  robot model vs odv's {scenario.robot.model}: E {check['position_m'] * 1e3:.2f} mm"
          f", {check['rotation_rad']:.2g} rad; Jacobian {check['jacobian_rel']:.2%}, mass "
          f"matrix {check['mass_rel']:.1%}, gravity {check['gravity_Nm']:.2f} N m of "
          f"{check['gravity_max_Nm']:.1f}")
    print(f"  F/T: {rate:.0f} samples/s, {client.lost - lost0} lost, "
          f"{client.bad_status - bad0} flagged faulty by the sensor, status "
          f"{client.status:#x}, reading {' '.join(f'{x:.2f}' for x in client.wrench)}")
    print(f"  mount: S at {' '.join(f'{x:g}' for x in mount.p_ES_E)} m from E, rpy "
          f"{' '.join(f'{x:g}' for x in mount.rpy_ES)} rad, sign {mount.sign:+g}")
    return 0


def _write(out: Path, scenario, res, robot: str, extra: dict,
           files: dict[str, str] | None = None) -> int:
    """driver.csv, summary.json, scenario.toml and ``files`` into ``out``, whole (staged)."""
    from odv.outdir import staged

    with staged(out) as tmp:
        summary = _write_into(tmp, scenario, res, robot, extra, files or {})
    f = summary["figures"]
    print(f"{scenario.name} on {robot}: {res.n} periods, E moved {f['excursion_peak_m'] * 1e3:.1f}"
          f" mm (peak), tracking {f['tracking_rms_m'] * 1e3:.3f} mm RMS; compute "
          f"{summary['compute'].get('p50_us', 0):.0f} us median, "
          f"{summary['compute'].get('p99_us', 0):.0f} us p99")
    print(f"wrote {out}/")
    if res.interrupted:  # the robot stopped and held first (odv.driver.loop)
        print(f"odv: {res.stop_reason}", file=sys.stderr)
        return 128 + res.interrupted
    if res.failed:
        return _fail(res.stop_reason)
    if res.stop_reason:
        print(f"stopped early: {res.stop_reason}")
    return 0


def _write_into(out: Path, scenario, res, robot: str, extra: dict, files: dict) -> dict:
    import numpy as np

    from odv.config import write_atomic
    from odv.driver.loop import MODES
    from odv.experiments.outputs import scenario_toml

    for name, text in files.items():
        write_atomic(out / name, text)
    write_atomic(out / "scenario.toml", scenario_toml(scenario))
    n = res.q.shape[1]
    position = scenario.controller.interface == "position"
    cols = (["t [s]"] + [f"q{i} [rad]" for i in range(1, n + 1)]
            + [f"qd{i} [rad/s]" for i in range(1, n + 1)]
            + [f"tau{i} [N m]" for i in range(1, n + 1)]
            + ([f"q_cmd{i} [rad]" for i in range(1, n + 1)] if position else [])
            + [f"F_m_E_{c} [{u}]" for c, u in zip(("fx", "fy", "fz", "nx", "ny", "nz"),
                                                 ("N",) * 3 + ("N m",) * 3, strict=True)]
            + [f"F_Ba_B_hat_{c} [{u}]" for c, u in zip(("fx", "fy", "fz", "nx", "ny", "nz"),
                                                      ("N",) * 3 + ("N m",) * 3, strict=True)]
            + ["x_E [m]", "y_E [m]", "z_E [m]", "x_E_ref [m]", "y_E_ref [m]", "z_E_ref [m]",
               "mode [-]", "ft_seq [-]", "compute [s]", "period [s]"])
    data = np.column_stack([res.t, res.q, res.qd, res.tau] + ([res.q_cmd] if position else [])
                           + [res.F_m_E, res.F_Ba_B_hat, res.p_E, res.p_E_ref, res.mode,
                              res.ft_seq, res.compute, res.period])
    np.savetxt(out / "driver.csv", data, delimiter=",", header=",".join(cols), comments="",
               fmt="%.9g")
    summary = {
        "scenario": scenario.name, "robot": robot, "periods": res.n,
        "stop_reason": res.stop_reason, "failed": res.failed, "overruns": res.overruns,
        "tare_N_Nm": res.bias.tolist(), "figures": res.figures(),
        "compute": _percentiles(res.compute), "period": _percentiles(res.period[1:]),
        "modes": {m: int((res.mode == i).sum()) for i, m in enumerate(MODES)},
        "supervisor_events": [str(e) for e in res.events],
        # held (odv.driver.loop.HELD_QD) after the first fault's detection, s
        "held_after_fault_s": next((res.held_after(e.time) for e in res.events
                                    if e.kind == "fault"), None),
        # the loop's planned stop at the end (none when a fault's stop was under way)
        "end_of_run_stop": next(({"time_s": e.time, "duration_s": e.value, "cause": e.cause}
                                 for e in res.events if e.kind == "stop"), None), **extra,
    }
    write_atomic(out / "summary.json", json.dumps(summary, indent=1))
    return summary
