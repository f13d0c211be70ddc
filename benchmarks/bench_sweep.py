"""odv sweep on a Dask local cluster: points per second on 1 and 2 workers, the scheduler's
overhead per point, a worker's memory and the dataset's bytes per point.

The points are E1 runs (``--duration`` simulated seconds each, the DOB and the easy estimate
over sensor delay and virtual mass); each worker is warmed up (odv imported, its compiled
kernels loaded) before the clock starts. The overhead per point is measured twice: a sweep
of no-op tasks through the same client (``client.map`` + ``as_completed``), and the wall
time the real sweep spent beyond the points' own run times. ``python
benchmarks/bench_sweep.py [--duration 1.0]``; writes results/bench/sweep.json.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

SPEC = """
name = "bench"
scenario = "E1"
set = ["run.duration={duration}"]
metrics = ["tracking.position_rms_m", "estimate.fz.nrms_raw", "torque.peak_abs_Nm"]

[[parameters]]
key = "sensor.delay_samples"
values = [0, 1, 2, 5, 10, 20]

[[parameters]]
key = "virtual_object.mass"
values = [15.0, 5.0]
scale = ["virtual_object.inertia_G", "virtual_object.K_P", "virtual_object.D_P",
         "virtual_object.K_Theta", "virtual_object.D_Theta"]

[[parameters]]
key = "observer.method"
values = ["dob", "easy"]
"""


def _noop(i: int) -> int:
    return i


def _rss_mb() -> float:
    import psutil

    return psutil.Process().memory_info().rss / 2**20


def _warm() -> None:
    from odv.sweep.point import Job, run_point

    run_point(Job("E1", ("run.duration=0.01",), "warm", -1, (), 0, (), False))


def bench(n_workers: int, spec, tmp: Path) -> dict:
    from distributed import as_completed

    from odv.sweep import read_points, run_sweep
    from odv.sweep.engine import dask_client

    t0 = time.perf_counter()
    with dask_client(None, n_workers) as client:
        t_start = time.perf_counter() - t0
        client.run(_warm)
        t1 = time.perf_counter()
        n_noop = 2000
        for f in as_completed(client.map(_noop, range(n_noop), pure=False), loop=client.loop):
            f.result()
        noop_s = (time.perf_counter() - t1) / n_noop
        out = tmp / f"w{n_workers}"
        s = run_sweep(spec, out, client=client)
        rss = max(client.run(_rss_mb).values())
    table = read_points(out)
    busy = sum(table.column("elapsed_s").to_pylist())
    parts = list((out / "points").glob("part-*.parquet"))
    return {
        "workers": n_workers, "points": s.ran, "wall_s": s.wall_s,
        "points_per_s": s.ran / s.wall_s, "point_s_mean": busy / s.ran,
        "overhead_per_point_ms": 1e3 * (s.wall_s * n_workers - busy) / s.ran,
        "efficiency": busy / (s.wall_s * n_workers),
        "noop_task_ms": 1e3 * noop_s, "cluster_start_s": t_start,
        "worker_rss_mb": rss, "parts": len(parts),
        "bytes_per_point": sum(p.stat().st_size for p in parts) / s.ran,
    }


def main() -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=1.0, help="simulated s per point")
    args = ap.parse_args()
    from odv.sweep.spec import load_spec

    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        (tmp / "bench.toml").write_text(SPEC.format(duration=args.duration))
        spec = load_spec(tmp / "bench.toml")
        rows = [bench(n, spec, tmp) for n in (1, 2)]
        import pyarrow.parquet as pq

        from odv.sweep import read_points

        one = tmp / "one.parquet"
        pq.write_table(read_points(tmp / "w2"), one)
        compact = one.stat().st_size / spec.n_points
    print(f"{spec.n_points} points of E1, {args.duration:g} s simulated each; "
          f"{os.cpu_count()} cores")
    print("| workers | points/s | mean point [s] | efficiency | overhead/point [ms] | "
          "no-op task [ms] | cluster start [s] | worker RSS [MB] | bytes/point (parts) |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['workers']} | {r['points_per_s']:.2f} | {r['point_s_mean']:.3f} | "
              f"{r['efficiency']:.2f} | {r['overhead_per_point_ms']:.1f} | "
              f"{r['noop_task_ms']:.2f} | "
              f"{r['cluster_start_s']:.1f} | {r['worker_rss_mb']:.0f} | "
              f"{r['bytes_per_point']:.0f} |")
    speedup = rows[1]["points_per_s"] / rows[0]["points_per_s"]
    # the shared machine's load changes a point's cost between the two runs: the speed-up
    # at equal cost per point is 2 x the ratio of the parallel efficiencies
    fair = 2 * rows[1]["efficiency"] / rows[0]["efficiency"]
    print(f"speed-up on 2 workers: {speedup:.2f}x measured, {fair:.2f}x at equal cost per "
          f"point; one compacted Parquet file: {compact:.0f} bytes/point")
    out = {"duration_s": args.duration, "points": spec.n_points, "runs": rows,
           "speedup_2": speedup, "speedup_2_equal_cost": fair,
           "compact_bytes_per_point": compact}
    path = Path("results/bench/sweep.json")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=1) + "\n")
    return out


if __name__ == "__main__":
    main()
