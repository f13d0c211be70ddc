"""The fast control cycle inside a paced 1 kHz loop, as a real-time user would run it:
gc.freeze() + gc.disable() around the loop, absolute deadlines, sleep for most of the period
then spin on time.perf_counter_ns. Reports missed deadlines and latency percentiles
(docs/realtime.md). This is an ordinary Linux process on a shared 2-core machine, not a
real-time kernel: the numbers show what the Python side costs, not a guarantee.
"""

from __future__ import annotations

import gc
import json
import time
from pathlib import Path

import numpy as np

PERIOD_NS = 1_000_000  # 1 kHz
N = 5_000  # 5 s
SPIN_NS = 200_000  # sleep until 0.2 ms before the deadline, then busy-wait


def main() -> dict:
    from odv.experiments.scenario import load_scenario
    from odv.fast.cycle import FastControlCycle

    sc = load_scenario("E2")
    cyc = FastControlCycle(sc.virtual_object, sc.observer, sc.controller, 0.001)
    q = np.array(sc.run.q0)
    qd = np.zeros(3)
    F = np.array([0.1, -11.0, 0.2, 0.003, 1.2, 0.002])
    cyc.reset(q, F)
    for _ in range(1000):  # warm-up: kernels loaded, caches hot
        cyc.step(q, qd, F)
    wake = np.empty(N, dtype=np.int64)  # start of the cycle - deadline (release latency)
    compute = np.empty(N, dtype=np.int64)  # duration of step()
    missed = 0
    pc = time.perf_counter_ns
    step = cyc.step
    gc.collect()
    gc.freeze()
    gc.disable()
    try:
        t_next = pc() + PERIOD_NS
        for k in range(N):
            while True:  # pacing: coarse sleep, then spin to the deadline
                rem = t_next - pc()
                if rem <= 0:
                    break
                if rem > SPIN_NS:
                    time.sleep((rem - SPIN_NS) * 1e-9)
            t0 = pc()
            step(q, qd, F)  # a driver would read q, qd, F here and write tau after
            t1 = pc()
            wake[k] = t0 - t_next
            compute[k] = t1 - t0
            if t1 - t_next > PERIOD_NS:  # the torque was not out before the next period
                missed += 1
            t_next += PERIOD_NS
            if t1 > t_next:  # overran: skip the lost periods instead of bursting
                t_next += ((t1 - t_next) // PERIOD_NS + 1) * PERIOD_NS
    finally:
        gc.enable()
        gc.unfreeze()

    def pct(a):
        a = a / 1e3
        return {p: float(np.percentile(a, float(p[1:]))) for p in ("p50", "p99", "p99.9")} | {
            "max": float(a.max())}

    out = {"rate_hz": 1e9 / PERIOD_NS, "cycles": N, "missed_deadlines": missed,
           "release_latency_us": pct(wake), "compute_us": pct(compute),
           "total_latency_us": pct(wake + compute)}
    print("| 1 kHz loop, gc frozen+disabled | p50 [us] | p99 [us] | p99.9 [us] | max [us] |")
    print("|---|---|---|---|---|")
    for name, key in (("release latency (wake - deadline)", "release_latency_us"),
                      ("cycle compute", "compute_us"), ("deadline -> torque ready",
                                                         "total_latency_us")):
        s = out[key]
        print(f"| {name} | {s['p50']:.1f} | {s['p99']:.1f} | {s['p99.9']:.1f} | "
              f"{s['max']:.1f} |")
    print(f"missed deadlines: {missed} of {N}")
    path = Path("results/bench/jitter.json")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=1) + "\n")
    return out


if __name__ == "__main__":
    main()
