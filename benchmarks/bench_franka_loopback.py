"""The driver loop on loopback: per-period compute and round-trip times against franky-sim's
FR3 (libfranka protocol through pylibfranka, F/T over Net F/T RDT), beside the same loop on
odv's in-process plant. Needs ``pip install 'odv[franka-sim]'`` (prints why and exits 0
without it). Writes results/bench/franka_loopback.json.

compute: state in to torque out (the supervised cycle, the sensor's poll, the write);
round trip: wall time between two states (on franky-sim its Python server's step rate).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np

DURATION = 3.0  # s of the loopback scenario


def _row(name: str, x: np.ndarray) -> str:
    q = np.percentile(x * 1e6, (50, 90, 99, 99.9, 100))
    return f"| {name} | " + " | ".join(f"{v:.0f}" for v in q) + " |"


def main() -> int:
    try:
        import franky_sim  # noqa: F401
        import pylibfranka  # noqa: F401
    except ImportError as err:
        print(f"skipped: {err.name} is not installed (pip install 'odv[franka-sim]')")
        return 0
    from odv.driver.franka import FrankaRobot
    from odv.driver.franky_scene import loopback_args, loopback_scenario
    from odv.driver.loop import DriverParams, run_driver
    from odv.driver.mount import MountedSensor, SensorMount
    from odv.driver.netft import NetFTClient, NetFTConfig
    from odv.driver.sim import SimRobot, SimSensor
    from odv.experiments.runner import make_cycle

    sc = loopback_scenario(DURATION)
    sim = SimRobot(sc)
    ref = run_driver(sim.cycle, sim, SimSensor(sim),
                     DriverParams(duration=DURATION, tare_time=0.0, deadline=1e9),
                     sc.supervisor)
    p = subprocess.Popen([sys.executable, "-m", "odv.driver.franky_scene", *loopback_args()],
                         stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        info = json.loads(p.stdout.readline())
        robot = FrankaRobot(info["robot"], realtime=False)
        client = NetFTClient(NetFTConfig.from_url(info["ft"]))
        client.start()
        try:
            res = run_driver(make_cycle(sc), robot, MountedSensor(client, SensorMount()),
                             DriverParams(duration=DURATION, tare_time=0.1, deadline=0.01),
                             sc.supervisor)
        finally:
            client.close()
            robot.close()
    finally:
        p.terminate()
        p.wait(timeout=20)
    print(f"{sc.name} on the FR3, {DURATION:g} s, microseconds per period:\n")
    print("| loop | p50 | p90 | p99 | p99.9 | max |\n|---|---|---|---|---|---|")
    print(_row("odv's plant in-process: compute", ref.compute))
    print(_row("franky-sim over pylibfranka: compute", res.compute))
    print(_row("franky-sim over pylibfranka: round trip", res.period[1:]))
    print(f"\nF/T datagrams: {client.received} received, {client.lost} lost; deadline "
          f"overruns (10 ms): {res.overruns}")
    out = Path("results/bench")
    out.mkdir(parents=True, exist_ok=True)
    pct = (50, 90, 99, 99.9, 100)
    (out / "franka_loopback.json").write_text(json.dumps({
        "scenario": sc.name, "duration_s": DURATION, "percentiles": pct,
        "sim_compute_us": np.percentile(ref.compute * 1e6, pct).tolist(),
        "franky_compute_us": np.percentile(res.compute * 1e6, pct).tolist(),
        "franky_round_trip_us": np.percentile(res.period[1:] * 1e6, pct).tolist(),
        "ft_received": client.received, "ft_lost": client.lost}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
