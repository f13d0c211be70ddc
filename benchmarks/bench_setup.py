"""The set-up of a closed-loop run (odv.experiments.runner.prepare: the robot model and the
plant from the MJCF, the blocks, the operator's plan, the log), which a sweep or odv
reproduce pays once per run: the median of a one-period run_scenario and of prepare, warm
(kernels loaded, the model files compiled once in this process), on the SCARA and the
7-joint arm. ``python benchmarks/bench_setup.py``; writes results/bench/setup.json.
"""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path

import numpy as np


def main() -> dict:
    from odv.experiments.runner import prepare, run_scenario
    from odv.experiments.scenario import load_scenario

    out = {}
    print("| scenario | one-period run_scenario [ms] | prepare [ms] |")
    print("|---|---|---|")
    for name in ("E2", "E2_3D"):
        sc = load_scenario(name)
        one = sc.replace(run=dataclasses.replace(sc.run, duration=sc.run.control_dt))
        run_scenario(one)  # kernels loaded, the model files compiled
        t_run, t_prep = [], []
        for _ in range(30):
            t0 = time.perf_counter()
            run_scenario(one)
            t1 = time.perf_counter()
            prepare(one)
            t_run.append(t1 - t0)
            t_prep.append(time.perf_counter() - t1)
        out[name] = {"run_scenario_ms": 1e3 * float(np.median(t_run)),
                     "prepare_ms": 1e3 * float(np.median(t_prep))}
        print(f"| {name} | {out[name]['run_scenario_ms']:.1f} | {out[name]['prepare_ms']:.1f} |")
    path = Path("results/bench/setup.json")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=1) + "\n")
    return out


if __name__ == "__main__":
    main()
