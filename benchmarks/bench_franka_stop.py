"""The F/T stream killed at several moments of E2_3D's first turn on the FR3, against what
physics allows: on odv's in-process plant and, with ``pip install 'odv[franka-sim]'``, on
franky-sim over pylibfranka and Net F/T RDT. Prints one row per kill and the distributions;
writes results/bench/franka_stop.json.

Per kill, all in the robot's time (the log's clock, never wall-clock compute times):

* ``command_ms``: from the detection (the period whose check found the stream stale) to the
  first period whose torque is the stop's; 0 = the stop's torque goes out in the detection's
  own period, i.e. it reaches the robot with the next state, within one 1 ms cycle;
* ``bound_ms``: the shortest stop the FR3's datasheet joint limits (its model file's,
  10 rad/s^2 and 5000 rad/s^3 on every joint) allow from the joint speeds at the detection,
  each joint's time-optimal jerk-limited stop (odv.driver.loop.stop_time_bound);
* ``held_ms``: from the detection to held (the supervisor holding, every joint below
  odv.driver.loop.HELD_QD for HELD_DWELL), and ``over_ms`` = held - bound;
* ``compute_us``: the wall time of the detection's period, its state in to the stop's torque
  out (printed as a distribution, a noisy machine's figure; the rest is the robot's time).
"""

from __future__ import annotations

import json
import os
import signal
import sys
from pathlib import Path

import numpy as np

KILLS = (300, 375, 450, 525, 600, 675, 750, 825, 900)  # periods after the start
#: a fresh franky-sim scene each (~10 s); the fastest turn three times (a repeat: a kill
#: lands on the same period of the robot's clock, which steps with the loop)
LOOPBACK_KILLS = (300, 450, 600, 750, 750, 750, 900)
DURATION = 1.1  # s


def stop_row(res, robot, where: str, k_kill: int) -> dict:
    """One kill's figures (module doc) from a run of the driver loop."""
    from odv.driver.loop import MODES, stop_time_bound

    fault = next(e for e in res.events if e.kind == "fault")
    k = int(np.searchsorted(res.t, fault.time - 1e-9))
    k_cmd = k + int(np.argmax(res.mode[k:] != MODES.index("normal")))
    bound = stop_time_bound(res.qd[k], robot.stop_joint_accel, robot.stop_joint_jerk)
    held = res.held_after(fault.time)
    return {"robot": where, "kill_period": k_kill, "cause": fault.cause,
            "fastest_joint_rad_s": float(np.abs(res.qd[k]).max()),
            "command_ms": float(res.t[k_cmd] - res.t[k]) * 1e3,
            "compute_us": float(res.compute[k]) * 1e6,
            "bound_ms": bound * 1e3, "profile_ms": fault.value * 1e3,
            "held_ms": None if held is None else held * 1e3,
            "over_ms": None if held is None else (held - bound) * 1e3}


def _in_process(sc, k_kill: int) -> dict:
    from odv.driver.loop import DriverParams, run_driver
    from odv.driver.sim import SimRobot, SimSensor

    robot = SimRobot(sc)
    sensor = SimSensor(robot)

    def kill(k, t):
        if k == k_kill:
            sensor.silence()

    res = run_driver(robot.cycle, robot, sensor,
                     DriverParams(duration=DURATION, tare_time=0.0, hold_time=0.0,
                                  deadline=1e9), sc.supervisor, on_period=kill)
    return stop_row(res, robot.cycle.robot, "odv's plant", k_kill)


def _loopback(sc, k_kill: int, info: dict) -> dict:
    from odv.driver.franka import FrankaRobot
    from odv.driver.loop import DriverParams, run_driver
    from odv.driver.mount import MountedSensor, SensorMount
    from odv.driver.netft import NetFTClient, NetFTConfig
    from odv.experiments.runner import make_cycle

    robot = FrankaRobot(info["robot"], realtime=False)
    client = NetFTClient(NetFTConfig.from_url(info["ft"]))
    client.start()
    pid = info["process"].pid
    cycle = make_cycle(sc)

    def kill(k, t):
        if k == k_kill:
            os.kill(pid, signal.SIGUSR1)
    try:
        res = run_driver(cycle, robot, MountedSensor(client, SensorMount()),
                         DriverParams(duration=DURATION, tare_time=0.05, hold_time=0.0,
                                      deadline=0.01), sc.supervisor, on_period=kill)
    finally:
        client.close()
        robot.close()
    return stop_row(res, cycle.robot, "franky-sim", k_kill)


def _spread(x) -> str:
    x = np.asarray(x, dtype=float)
    return f"min {x.min():.1f}, median {np.median(x):.1f}, max {x.max():.1f}"


def main() -> int:
    from odv.driver.franky_scene import loopback_scenario, served
    from odv.driver.loop import HELD_DWELL, HELD_QD

    sc = loopback_scenario(DURATION)
    rows = [_in_process(sc, k) for k in KILLS]
    try:
        import franky_sim  # noqa: F401
        import pylibfranka  # noqa: F401
        have_franky = True
    except ImportError as err:
        print(f"franky-sim rows skipped: {err.name} is not installed")
        have_franky = False
    for k in LOOPBACK_KILLS if have_franky else ():  # a fresh scene: the arm at rest at first
        with served() as info:
            rows.append(_loopback(sc, k, info))
    print(f"{sc.name} on the FR3, F/T stream killed; bound: the shortest stop the FR3's "
          f"joint limits allow from the speeds at the detection; held: supervisor holding, "
          f"every joint below {HELD_QD} rad/s for {HELD_DWELL * 1e3:.0f} ms (robot's time)\n")
    print("| robot | killed at period | fastest joint (rad/s) | detection to stop command "
          "(ms) | bound (ms) | held after detection (ms) | held - bound (ms) |\n"
          "|---|---|---|---|---|---|---|")
    for r in rows:
        held = "never" if r["held_ms"] is None else f"{r['held_ms']:.0f}"
        over = "" if r["over_ms"] is None else f"{r['over_ms']:.1f}"
        print(f"| {r['robot']} | {r['kill_period']} | {r['fastest_joint_rad_s']:.3f} | "
              f"{r['command_ms']:.0f} | {r['bound_ms']:.1f} | {held} | {over} |")
    print()
    for where in dict.fromkeys(r["robot"] for r in rows):
        sel = [r for r in rows if r["robot"] == where and r["over_ms"] is not None]
        if sel:
            print(f"{where} ({len(sel)} runs): detection to stop command (ms) "
                  f"{_spread([r['command_ms'] for r in sel])}; that period's compute (us, "
                  f"wall) {_spread([r['compute_us'] for r in sel])}; held - bound (ms) "
                  f"{_spread([r['over_ms'] for r in sel])}")
    out = Path("results/bench")
    out.mkdir(parents=True, exist_ok=True)
    (out / "franka_stop.json").write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
