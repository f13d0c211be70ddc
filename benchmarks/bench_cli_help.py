"""``odv --help`` wall time (subprocess, best of N): target < 0.5 s. Also lists which heavy
modules the CLI's import path loads (numba, mujoco, matplotlib, control, scipy)."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

HEAVY = ("numba", "mujoco", "matplotlib", "control", "scipy")
N = 7


def main() -> dict:
    cmd = [sys.executable, "-m", "odv", "--help"]
    times = []
    for _ in range(N):
        t0 = time.perf_counter()
        subprocess.run(cmd, capture_output=True, check=True)
        times.append(time.perf_counter() - t0)
    bare = []
    for _ in range(N):
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-c", "pass"], capture_output=True, check=True)
        bare.append(time.perf_counter() - t0)
    probe = ("import sys; from odv.cli.main import build_parser; build_parser(); "
             f"print(','.join(m for m in {HEAVY!r} if m in sys.modules))")
    loaded = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                            check=True).stdout.strip()
    out = {"best_s": min(times), "median_s": sorted(times)[N // 2],
           "python_startup_best_s": min(bare), "heavy_modules_loaded": loaded.split(",")
           if loaded else [], "target_s": 0.5}
    print("| command | best [s] | median [s] |\n|---|---|---|")
    print(f"| odv --help | {out['best_s']:.3f} | {out['median_s']:.3f} |")
    print(f"| python -c pass | {min(bare):.3f} | {sorted(bare)[N // 2]:.3f} |")
    print(f"heavy modules imported by the CLI: {loaded or 'none'}; target < 0.5 s: "
          f"{'met' if out['best_s'] < 0.5 else 'NOT met'}")
    path = Path("results/bench/cli_help.json")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=1) + "\n")
    return out


if __name__ == "__main__":
    main()
