"""``odv sweep SPEC.toml``: a design-space sweep on Dask, results in Parquet, maps."""

from __future__ import annotations

import argparse
import sys
import time

from odv.cli.flags import add_limit_flag

#: values checked against the scenario (a few ms each) from which the check shows progress
CHECK_PROGRESS_FROM = 250


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "sweep",
        help="run a sweep spec on Dask (local cluster or --scheduler): one row per point in "
             "Parquet, resumable; --plot draws the maps",
        description=(
            "Run every point of a sweep spec (a base scenario, the scenario keys to vary, the "
            "metrics to keep; docs/sweeps.md) on Dask distributed: a local cluster on this "
            "machine's cores, or the running cluster at --scheduler. Each finished point is "
            "appended to DIR/points/*.parquet; rerunning the same spec skips the finished "
            "points. Shipped specs: e1_easy_vs_dob, delay_mass."
        ),
    )
    p.add_argument("spec", help="sweep spec TOML file, or the name of a shipped spec")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="output directory (default results/sweeps/<spec name>)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="a running Dask scheduler (tcp://host:8786); default: a local cluster")
    p.add_argument("--workers", type=_positive_int, default=None, metavar="N",
                   help="local cluster size (default: this machine's cores)")
    p.add_argument("--serial", action="store_true",
                   help="run the points one after another in this process, without Dask")
    p.add_argument("--plot", action="store_true",
                   help="draw the stability and fidelity maps (DIR/map_*.png) when done")
    p.add_argument("--x", default=None, metavar="KEY", help="the map's x axis (a parameter)")
    p.add_argument("--y", default=None, metavar="KEY", help="the map's y axis (a parameter)")
    p.add_argument("--by", default=None, metavar="KEY",
                   help="one row of maps per value of this parameter")
    p.add_argument("--fix", action="append", default=[], metavar="KEY=VALUE",
                   help="keep only the points with this parameter value (repeatable); the "
                        "other parameters are aggregated")
    p.add_argument("--fidelity", default=None, metavar="METRIC",
                   help="the metric of the fidelity map (one of the spec's metrics)")
    add_limit_flag(p)
    p.set_defaults(run=_sweep)


def _positive_int(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError("must be an integer >= 1") from None
    if n < 1 or n > 4096:
        raise argparse.ArgumentTypeError("must be an integer from 1 to 4096")
    return n


class Counts:
    """A progress line: points done, failed and remaining, rate and time to go."""

    def __init__(self, label: str, stream=None) -> None:
        self.label, self.stream = label, stream or sys.stderr
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.t0 = time.perf_counter()
        self.first: tuple[float, int] | None = None
        self._shown = -1.0

    def __call__(self, done: int, failed: int, remaining: int) -> None:
        total = done + failed + remaining
        now = time.perf_counter()
        if self.first is None:
            self.first = (now, done + failed)
        t1, n1 = self.first
        rate = (done + failed - n1) / (now - t1) if now > t1 else 0.0
        eta = f", {remaining / rate:.0f} s to go" if rate > 0 and remaining else ""
        frac = (done + failed) / total if total else 1.0
        n = int(30 * frac)
        line = (f"{self.label} [{'#' * n}{'.' * (30 - n)}] {done} done, {failed} failed, "
                f"{remaining} remaining ({rate:.1f} points/s{eta})")
        if self.tty:
            self.stream.write("\r" + line)
        elif remaining == 0 or now - self._shown >= 5.0:  # a log: a line every 5 s
            self.stream.write(line + "\n")
            self._shown = now
        self.stream.flush()

    def done(self) -> None:
        if self.tty:
            self.stream.write("\n")
            self.stream.flush()


def _sweep(args: argparse.Namespace) -> int:
    from pathlib import Path

    from odv.errors import ParameterError
    from odv.sweep.engine import run_sweep
    from odv.sweep.plot import MapRequest, write_maps
    from odv.sweep.spec import load_spec

    if args.serial and (args.scheduler or args.workers):
        raise ParameterError("--serial", "runs without Dask: give no --scheduler or --workers")
    if args.scheduler is not None and args.workers is not None:
        raise ParameterError("--workers", "sizes a local cluster: not with --scheduler")
    if args.out is not None and not args.out.strip():  # Path("") would be the working dir
        raise ParameterError("--out", "must be a directory path", args.out)
    if not args.spec.strip():  # Path("") is the working directory
        from odv.sweep.spec import builtin_specs

        raise ParameterError("spec", "must be a sweep spec file or a shipped spec's name "
                             f"({', '.join(builtin_specs())})", args.spec)
    spec = load_spec(args.spec, _checking())
    out = Path(args.out) if args.out is not None else Path("results") / "sweeps" / spec.name
    _check_writable(out)
    request = MapRequest.from_args(spec, args.x, args.y, args.by, args.fix, args.fidelity) \
        if args.plot else None
    bar = Counts(f"sweep {spec.name}")
    summary = run_sweep(spec, out, scheduler=args.scheduler, workers=args.workers,
                        serial=args.serial, progress=bar)
    bar.done()
    where = f"on {summary.workers} Dask workers" if summary.workers else "in this process"
    print(f"{spec.name}: {summary.total} points, {summary.skipped} already done, "
          f"{summary.ran} run {where} in {summary.wall_s:.1f} s ({summary.failed} failed"
          f"{f', {summary.lost} lost with their workers' if summary.lost else ''})")
    for err in sorted(set(summary.lost_errors))[:3]:
        print(f"  lost: {err}", file=sys.stderr)
    print(f"wrote {out / 'points'}/")
    if request is not None:
        for path in write_maps(out, spec, request):
            print(f"wrote {path}")
    if summary.lost:
        print(f"error: {summary.lost} points lost their workers repeatedly; rerun to retry them",
              file=sys.stderr)
        return 1
    return 0


def _checking():  # noqa: ANN202
    """The progress of the spec's check against the scenario, shown when it is long."""
    from odv.cli.progress import Progress

    bar: Progress | None = None

    def progress(checked: int, total: int) -> None:
        nonlocal bar
        if total < CHECK_PROGRESS_FROM:
            return
        if bar is None:
            bar = Progress(f"sweep: checking {total} values against the scenario")
        if checked < total:
            bar(checked / total)
        else:
            bar.done()

    return progress


def _check_writable(out) -> None:
    """``--out`` is (or can be made) a writable directory, checked before any run."""
    import os

    from odv.errors import ParameterError

    p = out
    while not p.exists():
        if p.parent == p:
            break
        p = p.parent
    if not p.is_dir():
        raise ParameterError("--out", f"{p} is not a directory", str(out))
    if not os.access(p, os.W_OK | os.X_OK):
        raise ParameterError("--out", f"{p} is not writable", str(out))
