"""Soak: a long supervised E2 run with a randomly moving operator (issue 6, section 4).

Measures the drift of the virtual model against the real object (E's reference minus E's true
position), NaN, MuJoCo warnings, supervisor events and memory (peak RSS growth after a
warm-up run). Run
directly it simulates 60 min (``--minutes``); ``benchmarks/run_all.py`` should keep it short.
Writes results/bench/soak.json.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import resource
import sys
import time
from pathlib import Path

import numpy as np


def random_waypoints(minutes: float, seed: int = 1) -> tuple:
    """Turns of the grip about C: random amplitude (+-0.3 rad) every 1.5-3 s."""
    rng = np.random.default_rng(seed)
    t, out = 0.5, []
    while t < minutes * 60.0:
        t += float(rng.uniform(1.5, 3.0))
        out.append((t, 0.0, 0.0, float(rng.uniform(-0.3, 0.3))))
    return tuple(out)


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser()
    direct = Path(sys.argv[0]).name == "bench_soak.py"  # make bench (run_all.py): 2 min
    ap.add_argument("--minutes", type=float, default=60.0 if direct else 2.0,
                    help="simulated minutes (60 when run directly, 2 from run_all.py)")
    args = ap.parse_args(argv)
    from odv.experiments.scenario import load_scenario
    from odv.safety import campaign as C

    sc = load_scenario("E2")
    op = dataclasses.replace(sc.operator, waypoints=random_waypoints(args.minutes))
    sc = sc.replace(operator=op, run=dataclasses.replace(sc.run, duration=args.minutes * 60.0))
    warm = sc.replace(run=dataclasses.replace(sc.run, duration=5.0))
    C.run_supervised(warm, name="warm-up")
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    t0 = time.perf_counter()
    rec = C.run_supervised(sc, name="soak")
    wall = time.perf_counter() - t0
    rss1 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    n = len(rec.t)
    # memory: the log arrays are preallocated (n rows); what grows is the mode list only
    res = {
        "simulated_s": float(rec.t[-1]) if n else 0.0,
        "wall_s": wall,
        "realtime_factor": (float(rec.t[-1]) / wall) if n else 0.0,
        "nonfinite": rec.nonfinite,
        "mujoco_warnings": int(sum(rec.warnings.values())),
        "supervisor_events": len(rec.events),
        "max_point_speed_mm_s": 1e3 * float(rec.speed.max(initial=0.0)),
        # the run's own log arrays (5 floats + a mode string per cycle) are ~50 B/cycle
        "maxrss_after_warmup_MB": rss0 / 1e3,
        "maxrss_growth_MB": (rss1 - rss0) / 1e3,
    }
    # drift: E's true position over the last minute vs over the first (same intent statistics)
    if n > 60000:
        p = rec.p_OE
        res["E_spread_first_min_mm"] = 1e3 * float(np.ptp(p[:30000], axis=0).max())
        res["E_spread_last_min_mm"] = 1e3 * float(np.ptp(p[-30000:], axis=0).max())
        res["E_mean_shift_mm"] = 1e3 * float(np.linalg.norm(p[-30000:].mean(0)
                                                            - p[:30000].mean(0)))
    print("| quantity | value |\n|---|---|")
    for k, v in res.items():
        print(f"| {k} | {v:.4g} |" if isinstance(v, float) else f"| {k} | {v} |")
    out = Path("results/bench")
    out.mkdir(parents=True, exist_ok=True)
    (out / "soak.json").write_text(json.dumps(res, indent=1))
    return res


if __name__ == "__main__":
    main()
