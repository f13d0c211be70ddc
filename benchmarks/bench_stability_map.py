"""Stability map: vectorised Schur-Cohn path vs the plain python-control loop."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from odv.analysis import OneDofParams, stability_map, stability_map_reference


def _best(fn, repeat: int = 3) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> dict:
    p = OneDofParams()
    ratios = np.logspace(np.log10(0.02), np.log10(2.0), 100)
    delays = np.arange(100)
    t_fast = _best(lambda: stability_map(p, ratios, delays))
    small_r, small_d = ratios[::25], delays[:4]
    t_ref = _best(lambda: stability_map_reference(p, small_r, small_d), repeat=1)
    per_point_ref = t_ref / (small_r.size * small_d.size)
    per_point_fast = t_fast / (ratios.size * delays.size)
    out = {
        "grid": [int(ratios.size), int(delays.size)],
        "loops": 3,
        "fast_s": t_fast,
        "reference_small_grid_s": t_ref,
        "reference_points": int(small_r.size * small_d.size),
        "speedup_per_point": per_point_ref / per_point_fast,
    }
    print("| path | grid | time [s] |\n|---|---|---|")
    print(f"| Schur-Cohn, vectorised | 100 x 100 (delays 0..99), 3 loops | {t_fast:.3f} |")
    print(f"| python-control loop | {small_r.size} x {small_d.size}, 3 loops | {t_ref:.3f} |")
    print(f"speed-up per grid point (reference at small delays): {out['speedup_per_point']:.0f}x")
    path = Path("results/bench/stability_map.json")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=1) + "\n")
    return out


if __name__ == "__main__":
    main()
