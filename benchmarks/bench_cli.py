"""Wall time of what a user types, each command in a fresh process (median of a few runs):

* ``python -c "import odv.cycle"`` (the control cycle's import: numba, the kernels' cache
  loaded on first call only), beside ``python -c pass``; target <= 0.5 s;
* ``odv simulate E2 --out DIR`` (the closed loop, its ideal-object run, metrics, log.csv and
  figures, drawn in a child process) with the numba cache warm (one untimed run first);
  target <= 2 s;
* ``odv reproduce --out DIR`` (the main job; about a minute): only when ODV_BENCH_SUITE is not
  1 (``make bench`` sets it) or with ``--reproduce``; target <= 60 s on 2 cores.

Installed as ``make`` installs (``odv compile``: the kernels compiled into numba's cache and
the modules' bytecode written); the benchmark writes the bytecode again first, in case a
source changed since.

``python benchmarks/bench_cli.py [--runs 5] [--reproduce] [--reproduce-runs 3]``; writes
results/bench/cli.json.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

TARGETS = {"import_odv_cycle_s": 0.5, "simulate_E2_s": 2.0, "reproduce_s": 60.0}


def _wall(cmd: list[str], cpu: list[float] | None = None) -> float:
    """Wall time of cmd; its CPU time (user + system) appended to ``cpu``."""
    r0 = os.times()
    t0 = time.perf_counter()
    p = subprocess.run(cmd, capture_output=True, text=True)
    dt = time.perf_counter() - t0
    r1 = os.times()
    if p.returncode:
        raise RuntimeError(f"{' '.join(cmd)} failed ({p.returncode}):\n{p.stderr[-2000:]}")
    if cpu is not None:
        cpu.append(r1.children_user - r0.children_user + r1.children_system
                   - r0.children_system)
    return dt


def _runs(make_cmd, n: int) -> dict:
    """n runs of make_cmd(out_dir), each into a new empty directory."""
    times: list[float] = []
    cpu: list[float] = []
    for _ in range(n):
        with tempfile.TemporaryDirectory() as out:
            times.append(_wall(make_cmd(out), cpu))
    return {"median_s": statistics.median(times), "min_s": min(times), "max_s": max(times),
            "runs_s": times, "cpu_median_s": statistics.median(cpu)}


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5, help="timed runs of the short commands")
    ap.add_argument("--reproduce", action="store_true", help="also time odv reproduce")
    ap.add_argument("--reproduce-runs", type=int, default=3)
    args = ap.parse_args(argv)
    do_reproduce = args.reproduce or os.environ.get("ODV_BENCH_SUITE") != "1"
    py = sys.executable
    odv = [py, "-m", "odv"]
    subprocess.run([py, "-c", "from odv.compiled import byte_compile; byte_compile()"],
                   check=True)

    out: dict = {"cpus": os.cpu_count(), "targets_s": TARGETS}
    out["python_pass"] = (_runs(lambda _: [py, "-c", "pass"], args.runs))
    out["import_odv_cycle"] = (_runs(lambda _: [py, "-c", "import odv.cycle"],
                                             args.runs))
    with tempfile.TemporaryDirectory() as warm:  # the numba cache loaded (or compiled) once
        out["simulate_E2_first_run_s"] = _wall(odv + ["simulate", "E2", "--out", warm])
    out["simulate_E2"] = (_runs(lambda d: odv + ["simulate", "E2", "--out", d],
                                        args.runs))
    if do_reproduce:
        out["reproduce"] = (_runs(lambda d: odv + ["reproduce", "--out", d],
                                          args.reproduce_runs))
    met = {"import_odv_cycle_s": out["import_odv_cycle"]["median_s"]
           <= TARGETS["import_odv_cycle_s"],
           "simulate_E2_s": out["simulate_E2"]["median_s"] <= TARGETS["simulate_E2_s"]}
    if do_reproduce:
        met["reproduce_s"] = out["reproduce"]["median_s"] <= TARGETS["reproduce_s"]
    out["target_met"] = met

    print("| command (fresh process) | runs | median [s] | min [s] | max [s] | CPU, median [s] "
          "| target |")
    print("|---|---|---|---|---|---|---|")
    rows = [("python -c pass", "python_pass", None),
            ('python -c "import odv.cycle"', "import_odv_cycle", "import_odv_cycle_s"),
            ("odv simulate E2 --out DIR (cache warm)", "simulate_E2", "simulate_E2_s")]
    if do_reproduce:
        rows.append(("odv reproduce --out DIR", "reproduce", "reproduce_s"))
    for label, key, tkey in rows:
        s = out[key]
        target = "" if tkey is None else \
            f"<= {TARGETS[tkey]:g} s: {'met' if met[tkey] else 'NOT met'}"
        print(f"| {label} | {len(s['runs_s'])} | {s['median_s']:.2f} | {s['min_s']:.2f} | "
              f"{s['max_s']:.2f} | {s['cpu_median_s']:.2f} | {target} |")
    print(f"odv simulate E2, first run of this benchmark (untimed warm-up): "
          f"{out['simulate_E2_first_run_s']:.2f} s; {out['cpus']} CPUs")
    if not do_reproduce:
        print("odv reproduce not timed (ODV_BENCH_SUITE=1; run with --reproduce)")
    print(f"load average {os.getloadavg()[0]:.1f} on {out['cpus']} CPUs (the targets are wall "
          "times; the CPU time, user + system of the command and its child processes, is "
          "less sensitive to other jobs than its wall time)")
    path = Path("results/bench/cli.json")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=1) + "\n")
    return out


if __name__ == "__main__":
    main()
