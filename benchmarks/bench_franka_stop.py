"""The F/T stream killed at several moments of E2_3D's first turn on the FR3: detection, the
supervisor's joint stop (the FR3's datasheet joint limits, 10 rad/s^2 and 5000 rad/s^3) and
the time to held (the supervisor holding, every joint below odv.driver.loop.HELD_QD), on odv's
in-process plant and, with ``pip install 'odv[franka-sim]'``, on franky-sim over pylibfranka
and Net F/T RDT. Prints one row per kill; writes results/bench/franka_stop.json.

The shortest stop the limits allow is T = max_i |qd0_i| / 10 rad/s^2 + 2 ms (the jerk ramps):
from the fastest joint's speed at the detection, not a choice of odv's.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np

KILLS = (300, 450, 600, 750, 900)  # periods after the start (the turn is fastest near 750)
DURATION = 1.1  # s


def _row(res, where: str, k_kill: int) -> dict:
    fault = next(e for e in res.events if e.kind == "fault")
    k = int(np.searchsorted(res.t, fault.time))
    held = res.held_after(fault.time)
    return {"robot": where, "kill_period": k_kill, "fastest_joint_rad_s":
            float(np.abs(res.qd[k]).max()), "stop_profile_ms": fault.value * 1e3,
            "held_after_detection_ms": None if held is None else held * 1e3}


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
    return _row(res, "odv's plant", k_kill)


def _loopback(sc, k_kill: int, info: dict, pid: int) -> dict:
    from odv.driver.franka import FrankaRobot
    from odv.driver.loop import DriverParams, run_driver
    from odv.driver.mount import MountedSensor, SensorMount
    from odv.driver.netft import NetFTClient, NetFTConfig
    from odv.experiments.runner import make_cycle

    robot = FrankaRobot(info["robot"], realtime=False)
    client = NetFTClient(NetFTConfig.from_url(info["ft"]))
    client.start()

    def kill(k, t):
        if k == k_kill:
            os.kill(pid, signal.SIGUSR1)
    try:
        res = run_driver(make_cycle(sc), robot, MountedSensor(client, SensorMount()),
                         DriverParams(duration=DURATION, tare_time=0.05, hold_time=0.0,
                                      deadline=0.01), sc.supervisor, on_period=kill)
    finally:
        client.close()
        robot.close()
    return _row(res, "franky-sim", k_kill)


def main() -> int:
    from odv.driver.franky_scene import loopback_args, loopback_scenario
    from odv.driver.loop import HELD_QD

    sc = loopback_scenario(DURATION)
    rows = [_in_process(sc, k) for k in KILLS]
    try:
        import franky_sim  # noqa: F401
        import pylibfranka  # noqa: F401
        have_franky = True
    except ImportError as err:
        print(f"franky-sim rows skipped: {err.name} is not installed")
        have_franky = False
    for k in KILLS if have_franky else ():  # a fresh scene each: the arm at rest at the start
        p = subprocess.Popen([sys.executable, "-m", "odv.driver.franky_scene",
                              *loopback_args()], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                             text=True)
        try:
            rows.append(_loopback(sc, k, json.loads(p.stdout.readline()), p.pid))
        finally:
            p.terminate()
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
    print(f"{sc.name} on the FR3, F/T stream killed; held: supervisor holding, every joint "
          f"below {HELD_QD} rad/s\n")
    print("| robot | killed at period | fastest joint (rad/s) | stop profile (ms) | "
          "held after detection (ms) |\n|---|---|---|---|---|")
    for r in rows:
        held = r["held_after_detection_ms"]
        print(f"| {r['robot']} | {r['kill_period']} | {r['fastest_joint_rad_s']:.3f} | "
              f"{r['stop_profile_ms']:.1f} | {'never' if held is None else f'{held:.0f}'} |")
    out = Path("results/bench")
    out.mkdir(parents=True, exist_ok=True)
    (out / "franka_stop.json").write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
