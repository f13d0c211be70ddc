"""One control cycle (observer + virtual model + controller) called from Python, as a robot
driver would: reference numpy blocks (odv.cycle.ControlCycle) vs the fused numba kernel
(odv.fast.FastControlCycle). Also the start-up cost: compiling vs loading the numba cache.

Target (issue 5): median <= 10 us, 99.9th percentile <= 50 us over 100,000 cycles.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

N_FAST = 100_000
N_REF = 5_000
WARM = 2_000

_STARTUP = """
import time
t0 = time.perf_counter()
from odv.fast.cycle import warm_up
t1 = time.perf_counter()
w = warm_up()
print(t1 - t0, w)
"""


def _inputs(n: int, seed: int = 0):
    """Encoder-like q, qd and an F/T reading (float64 arrays, as a driver hands them over)."""
    rng = np.random.default_rng(seed)
    k = np.arange(n)[:, None]
    q = np.array([0.0, 1.2, 0.9]) + 0.2 * np.sin(2e-3 * k * np.array([1.0, 1.7, 2.3]))
    qd = 0.3 * rng.standard_normal((n, 3))
    F = np.array([0.1, -11.0, 0.2, 0.003, 1.2, 0.002]) + rng.standard_normal((n, 6))
    return [np.ascontiguousarray(a) for a in q], [a.copy() for a in qd], [a.copy() for a in F]


def _time_cycle(cycle, q, qd, F, n: int) -> np.ndarray:
    import gc

    pc = time.perf_counter_ns
    ts = np.empty(n, dtype=np.int64)
    step = cycle.step
    m = len(q)
    for k in range(WARM):
        step(q[k % m], qd[k % m], F[k % m])
    gc.collect()
    gc.disable()
    try:
        for k in range(n):
            i = k % m
            a, b, c = q[i], qd[i], F[i]
            t0 = pc()
            step(a, b, c)
            ts[k] = pc() - t0
    finally:
        gc.enable()
    return ts / 1e3  # us


def _startup(cache_dir: str) -> tuple[float, float]:
    env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir)
    out = subprocess.run([sys.executable, "-c", _STARTUP], env=env, capture_output=True,
                         text=True, check=True).stdout.split()
    return float(out[0]), float(out[1])


def main() -> dict:
    from odv.cycle import ControlCycle
    from odv.experiments.scenario import load_scenario
    from odv.fast.cycle import FastControlCycle

    sc = load_scenario("E2")
    args = (sc.virtual_object, sc.observer, sc.controller, sc.run.control_dt)
    q, qd, F = _inputs(10_000)
    ref, fast = ControlCycle(*args), FastControlCycle(*args)
    ref.reset(sc.run.q0, F[0])
    fast.reset(sc.run.q0, F[0])
    t_ref = _time_cycle(ref, q, qd, F, N_REF)
    t_fast = _time_cycle(fast, q, qd, F, N_FAST)
    with tempfile.TemporaryDirectory() as cache:
        imp_cold, compile_s = _startup(cache)  # empty cache: numba compiles and stores
        imp_warm, load_s = _startup(cache)  # second process: loads the cached machine code

    def stats(t):
        return {"median_us": float(np.median(t)), "p99_us": float(np.percentile(t, 99)),
                "p99.9_us": float(np.percentile(t, 99.9)), "max_us": float(t.max()),
                "n": int(t.size)}

    out = {
        "reference": stats(t_ref),
        "fast": stats(t_fast),
        "speedup_median": float(np.median(t_ref) / np.median(t_fast)),
        "startup_compile_s": compile_s,
        "startup_cache_load_s": load_s,
        "import_s": imp_warm,
        "targets": {"median_us": 10.0, "p99.9_us": 50.0},
    }
    out["meets_target"] = bool(out["fast"]["median_us"] <= 10.0
                               and out["fast"]["p99.9_us"] <= 50.0)
    print("| cycle | n | median [us] | p99 [us] | p99.9 [us] | max [us] |")
    print("|---|---|---|---|---|---|")
    for name in ("reference", "fast"):
        s = out[name]
        print(f"| {name} | {s['n']} | {s['median_us']:.2f} | {s['p99_us']:.2f} | "
              f"{s['p99.9_us']:.2f} | {s['max_us']:.1f} |")
    print(f"speed-up (median): {out['speedup_median']:.0f}x; target median <= 10 us, "
          f"p99.9 <= 50 us: {'met' if out['meets_target'] else 'NOT met'}")
    print(f"start-up: compile (empty cache) {compile_s:.1f} s, cache load {load_s:.2f} s "
          f"(+ import {imp_warm:.2f} s)")
    path = Path("results/bench/cycle.json")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=1) + "\n")
    return out


if __name__ == "__main__":
    main()
