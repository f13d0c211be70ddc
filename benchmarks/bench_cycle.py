"""One control cycle (robot model + observer + virtual model + controller) called from Python
as a robot driver would (odv.cycle.ControlCycle.step: one compiled call that checks the
inputs and writes the torque into a new array), on the SCARA and on the 7-joint arm; the same
cycle in a compiled loop (no Python per cycle); a compiled call that does nothing with the
same arguments (what a call from Python costs at least); the cycle after 30 s at rest with
one constant reading (subnormal states, flushed: odv.fpmode); and the start-up: compiling
everything into an empty cache (odv compile) against loading the cache.

Targets: SCARA median <= 2 us; 7-joint median <= 10 us and p99.9 <= 50 us.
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
WARM = 2_000

_STARTUP = """
import time
t0 = time.perf_counter()
from odv.compiled import warm_up
t1 = time.perf_counter()
w = warm_up()
print(t1 - t0, w)
"""


def _inputs(q0: np.ndarray, n: int, seed: int = 0):
    """Encoder-like q, qd around q0 and an F/T reading (float64 arrays, as a driver hands
    them over)."""
    rng = np.random.default_rng(seed)
    k = np.arange(n)[:, None]
    w = 1.0 + 0.3 * np.arange(q0.size)
    q = q0 + 0.05 * np.sin(2e-3 * k * w)
    qd = 0.1 * rng.standard_normal((n, q0.size))
    F = np.array([0.1, -1.0, 0.2, 0.003, 0.1, 0.002]) + 0.1 * rng.standard_normal((n, 6))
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


def _at_rest_us(cycle, q0: np.ndarray, n: int) -> float:
    """Median cost from Python of a cycle held still with one constant reading after 30 s of
    it (a robot at rest, a stuck sensor stream): the filters' states have decayed to the
    subnormal range by then, which odv flushes to zero (odv.fpmode)."""
    qd0 = np.zeros_like(q0)
    F0 = np.array([0.1, -1.0, 0.2, 0.003, 0.1, 0.002])
    cycle.reset(q0, F0)
    for _ in range(15_000):
        cycle.step(q0, qd0, F0)
    return float(np.median(_time_cycle(cycle, [q0], [qd0], [F0], n)))


def _cache_versions(cache_dir: str) -> dict[str, int]:
    """The number of compiled versions of each kernel numba stored in ``cache_dir`` (its
    index files): more than one means a call site made numba compile the kernel again (a
    constant argument, a read-only array)."""
    import pickle

    out = {}
    for f in Path(cache_dir).rglob("*.nbi"):
        with f.open("rb") as fh:
            pickle.load(fh)  # numba's version stamp
            _, overloads = pickle.loads(fh.read())
        out[f.name.split("-")[0]] = len(overloads)
    return out


def _startup(cache_dir: str) -> tuple[float, float]:
    env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir)
    out = subprocess.run([sys.executable, "-c", _STARTUP], env=env, capture_output=True,
                         text=True, check=True).stdout.split()
    return float(out[0]), float(out[1])


def _kernel_loop_us(cycle, q, qd, F, n: int, chunk: int = 50) -> float:
    """Median cost of one cycle_step inside a compiled loop (no Python per cycle), over
    chunks of ``chunk`` cycles: a median, like the calls from Python, so that a chunk the
    shared machine preempted does not count."""
    from numba import njit

    from odv.cycle import cycle_step

    @njit
    def loop(W, O, RI, Q, QD, FF, k0, n):
        for k in range(k0, k0 + n):
            i = k % Q.shape[0]
            cycle_step(W, O, RI, Q[i], QD[i], FF[i])

    Q, QD, FF = np.array(q), np.array(qd), np.array(F)
    args = (cycle.W, cycle.O, cycle.robot.RI, Q, QD, FF)
    loop(*args, 0, 10)
    pc = time.perf_counter_ns
    ts = np.empty(n // chunk)
    for j in range(ts.size):
        t0 = pc()
        loop(*args, j * chunk, chunk)
        ts[j] = (pc() - t0) / chunk
    return float(np.median(ts)) / 1e3


def _call_cost_us(cycle, q, qd, F, n: int) -> float:
    """Median cost from Python of a compiled call that does nothing with the same five
    arguments as the cycle's entry (the workspace, q, qd, F and the torque's array; numba
    types and unboxes each argument): the floor of any cycle from Python."""
    from numba import njit

    @njit
    def noop(CI, a, b, c, out):
        return 0

    ts = np.empty(n)
    pc = time.perf_counter_ns
    CI = cycle.CI
    out = np.empty(cycle.robot.n)
    for k in range(n):
        i = k % len(q)
        a, b, c = q[i], qd[i], F[i]
        t0 = pc()
        noop(CI, a, b, c, out)
        ts[k] = pc() - t0
    return float(np.median(ts[WARM:])) / 1e3


def stats(t):
    return {"median_us": float(np.median(t)), "p99_us": float(np.percentile(t, 99)),
            "p99.9_us": float(np.percentile(t, 99.9)), "max_us": float(t.max()),
            "n": int(t.size)}


def main() -> dict:
    from odv.experiments.runner import make_cycle
    from odv.experiments.scenario import load_scenario

    out: dict = {"targets": {"scara_median_us": 2.0, "arm_median_us": 10.0,
                             "arm_p99.9_us": 50.0}}
    for label, name in (("scara", "E2"), ("panda (7 joints)", "panda_mass")):
        cycle = make_cycle(load_scenario(name))
        q0 = cycle.robot.model.key("home").qpos[cycle.robot.qadr].copy()
        q, qd, F = _inputs(q0, 10_000)
        cycle.reset(q0, F[0])
        out[label] = stats(_time_cycle(cycle, q, qd, F, N_FAST))
        cycle.reset(q0, F[0])  # the same cycles as from Python
        out[label]["compiled_loop_us"] = _kernel_loop_us(cycle, q, qd, F, N_FAST)
        out[label]["call_floor_us"] = _call_cost_us(cycle, q, qd, F, 50_000)
        out[label]["at_rest_us"] = _at_rest_us(cycle, q0, 20_000)
    with tempfile.TemporaryDirectory() as cache:
        imp_cold, compile_s = _startup(cache)  # empty cache: numba compiles and stores
        imp_warm, load_s = _startup(cache)  # second process: loads the cached machine code
        versions = _cache_versions(cache)
    out.update(startup_compile_s=compile_s, startup_cache_load_s=load_s, import_s=imp_warm,
               compiled_kernels=len(versions), compiled_versions=sum(versions.values()),
               kernels_compiled_more_than_once={k: v for k, v in versions.items() if v > 1})
    sc, arm = out["scara"], out["panda (7 joints)"]
    out["meets_target"] = {"scara": sc["median_us"] <= 2.0,
                           "arm": arm["median_us"] <= 10.0 and arm["p99.9_us"] <= 50.0}
    print("| cycle, from Python | n | median [us] | p99 [us] | p99.9 [us] | max [us] | "
          "in a compiled loop [us] | a no-op compiled call of the same arguments [us] | "
          "at rest, 30 s of one constant reading [us] |")
    print("|---|---|---|---|---|---|---|---|---|")
    for name in ("scara", "panda (7 joints)"):
        s = out[name]
        print(f"| {name} | {s['n']} | {s['median_us']:.2f} | {s['p99_us']:.2f} | "
              f"{s['p99.9_us']:.2f} | {s['max_us']:.1f} | {s['compiled_loop_us']:.2f} | "
              f"{s['call_floor_us']:.2f} | {s['at_rest_us']:.2f} |")
    print(f"targets: SCARA median <= 2 us: {'met' if out['meets_target']['scara'] else 'NOT met'}"
          f"; 7-joint median <= 10 us and p99.9 <= 50 us: "
          f"{'met' if out['meets_target']['arm'] else 'NOT met'}")
    print(f"start-up: compile everything (empty cache) {compile_s:.1f} s, cache load "
          f"{load_s:.2f} s (+ import {imp_warm:.2f} s); {out['compiled_versions']} compiled "
          f"versions of {out['compiled_kernels']} kernels, compiled more than once: "
          f"{out['kernels_compiled_more_than_once'] or 'none'}")
    path = Path("results/bench/cycle.json")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=1) + "\n")
    return out


if __name__ == "__main__":
    main()
