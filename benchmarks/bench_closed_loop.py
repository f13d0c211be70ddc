"""Closed-loop E2, 10 s of simulated time, all sensors + operator + controller, against bare
MuJoCo stepping the same model for the same number of physics steps (same run).

Target (issue 5): run_scenario_fast <= 1.5 x bare MuJoCo. Baselines: ``mj_step(m, d,
nstep=N)`` (one C call: the cheapest possible) and a Python loop of ``mj_step``.
"""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path

import mujoco
import numpy as np


def _best(fn, repeat: int = 3) -> float:
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def main() -> dict:
    from odv.experiments.runner import run_scenario
    from odv.experiments.scenario import load_scenario
    from odv.fast.runner import LAST_TIMING, run_scenario_fast
    from odv.sim.plant import ScaraPlant

    sc = load_scenario("E2")
    rp = sc.run
    n_phys = rp.n_steps * rp.substeps
    plant = ScaraPlant(physics_dt=rp.physics_dt, integrator=rp.integrator)
    m, d = plant.model, plant.data

    def bare_c():
        plant.reset(rp.q0)
        mujoco.mj_step(m, d, nstep=n_phys)

    def bare_py():
        plant.reset(rp.q0)
        step = mujoco.mj_step
        for _ in range(n_phys):
            step(m, d)

    one = sc.replace(run=dataclasses.replace(rp, duration=rp.control_dt))
    t0 = time.perf_counter()
    run_scenario_fast(one)  # compile or load the numba cache; builds the blocks once
    t_first = time.perf_counter() - t0
    first_setup = LAST_TIMING["setup_s"]
    loops, setups = [], []

    def fast():
        run_scenario_fast(sc)
        loops.append(LAST_TIMING["loop_s"])
        setups.append(LAST_TIMING["setup_s"])

    # interleaved, best of 5 each: the 2-core machine is shared, so single runs are noisy
    tc, tp, tf = [], [], []
    for _ in range(5):
        tc.append(_best(bare_c, 1))
        tp.append(_best(bare_py, 1))
        tf.append(_best(fast, 1))
    t_bare_c, t_bare_py, t_fast = min(tc), min(tp), min(tf)
    t_loop, t_setup = min(loops), min(setups)
    res = run_scenario_fast(sc)
    t0 = time.perf_counter()
    ref = run_scenario(sc)
    t_ref = time.perf_counter() - t0
    out = {
        "scenario": "E2", "duration_s": rp.duration, "physics_steps": n_phys,
        "control_steps": rp.n_steps,
        "bare_mujoco_nstep_s": t_bare_c, "bare_mujoco_python_loop_s": t_bare_py,
        "fast_total_s": t_fast, "fast_setup_s": t_setup, "fast_loop_s": t_loop,
        "fast_first_call_s": t_first, "fast_first_setup_s": first_setup,
        "reference_s": t_ref,
        "ratio_total_vs_bare_nstep": t_fast / t_bare_c,
        "ratio_loop_vs_bare_nstep": t_loop / t_bare_c,
        "ratio_total_vs_bare_python_loop": t_fast / t_bare_py,
        "real_time_factor_fast": rp.duration / t_fast,
        "real_time_factor_reference": rp.duration / t_ref,
        "speedup_vs_reference": t_ref / t_fast,
        "fast_diverged": res.diverged, "reference_diverged": ref.diverged,
        "paired_ratios_total_vs_nstep": [f / c for f, c in zip(tf, tc, strict=True)],
        "median_paired_ratio_total_vs_nstep": float(np.median(np.array(tf) / np.array(tc))),
        "target_ratio": 1.5,
    }
    print("| run (E2, 10 s simulated) | time [s] | x bare mj_step(nstep) | real-time factor |")
    print("|---|---|---|---|")
    rows = [("bare MuJoCo, mj_step(nstep=N)", t_bare_c),
            ("bare MuJoCo, Python loop of mj_step", t_bare_py),
            ("run_scenario_fast (total)", t_fast),
            ("  of which the compiled loop", t_loop),
            ("  of which set-up (plant, sensors, packing)", t_setup),
            ("first call in a process (cache load + blocks)", t_first),
            ("run_scenario (reference)", t_ref)]
    for name, t in rows:
        print(f"| {name} | {t:.3f} | {t / t_bare_c:.2f} | {rp.duration / t:.0f} |")
    print(f"median of 5 interleaved pairs (fast total / bare nstep): "
          f"{out['median_paired_ratio_total_vs_nstep']:.2f}")
    print(f"fast loop alone: {out['ratio_loop_vs_bare_nstep']:.2f} x bare; target 1.5 x: "
          f"{'met' if out['ratio_total_vs_bare_nstep'] <= 1.5 else 'NOT met'} (total), "
          f"speed-up vs reference {out['speedup_vs_reference']:.0f}x")
    path = Path("results/bench/closed_loop.json")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=1) + "\n")
    return out


if __name__ == "__main__":
    main()
