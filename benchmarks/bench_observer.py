"""Time one HandlingWrenchObserver.step() (DOB and easy baseline) at the paper's 2 ms.

Prints a table and writes results/bench/observer.json. The inputs are fixed arrays (the
cost of generating a motion is not measured).
"""

from __future__ import annotations

import json
import platform
import time
from pathlib import Path

import numpy as np

from odv.estimation import HandlingWrenchObserver, ObserverParams
from odv.estimation import rigid_body as rb

N_STEPS = 20000
REPEATS = 5


def time_step(params: ObserverParams) -> dict[str, float]:
    obs = HandlingWrenchObserver(params, 0.002)
    motion = rb.SinusoidalMotion(amp=(0.05, 0.04, 0.0), freq=(0.5, 0.5, 0.0),
                                 R0=params.R_EB, axis_a=(1.0, 0.0, 0.0), alpha=(0, 0.5, 0.5, 0))
    s = motion.state(0.3)
    F_m_E = rb.sensor_wrench_E(s, params.mass, params.inertia_B, params.gravity_O, np.zeros(6),
                               params.R_EB, params.p_EB_E)
    R_OE, _, v, w = rb.pose_twist_E(s, params.R_EB, params.p_EB_E)
    obs.reset(R_OE, v, w, F_m_E)
    per_step = []
    for _ in range(REPEATS):
        t0 = time.perf_counter()
        for _ in range(N_STEPS):
            obs.step(F_m_E, R_OE, v, w)
        per_step.append((time.perf_counter() - t0) / N_STEPS)
    return {"median_us": 1e6 * float(np.median(per_step)), "min_us": 1e6 * float(min(per_step))}


def main() -> None:
    rows = {
        "dob": time_step(ObserverParams()),
        "dob_paper_nonlinear": time_step(ObserverParams(filter_nonlinear_terms=False)),
        "easy": time_step(ObserverParams(method="easy")),
    }
    print(f"{'observer step()':24s} {'median us':>10s} {'min us':>10s}  (budget 1000 us)")
    for name, r in rows.items():
        print(f"{name:24s} {r['median_us']:10.1f} {r['min_us']:10.1f}")
    out = Path("results/bench/observer.json")
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"n_steps": N_STEPS, "repeats": REPEATS,
                               "python": platform.python_version(), "results": rows}, indent=2))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
