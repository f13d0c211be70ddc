"""``odv simulate`` (one scenario) and ``odv reproduce`` (the paper's results)."""

from __future__ import annotations

import argparse

from odv.cli.flags import add_limit_flag, add_set_flag, check_overrides


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "simulate",
        help="run one closed-loop scenario (MuJoCo arm, sensors, operator, controller)",
        description=(
            "Run a scenario file (or a built-in name: E1, E2, E1_3D, E2_3D, E3_lift, E4_beam, "
            "E5_position, panda_mass, fr3_mass) and write DIR/log.csv "
            "(columns "
            "and units in docs/experiments.md), DIR/metrics.json and the figures."
        ),
    )
    p.add_argument("scenario", help="scenario TOML file or built-in name (E1, E2, E1_3D, "
                                     "E3_lift, ...: an unknown name lists them)")
    add_set_flag(p, example="sensor.delay_samples=5 or observer.method='\"easy\"'")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="output directory (default results/<scenario name>)")
    p.add_argument("--no-ideal", action="store_true",
                   help="skip the ideal-object run (no rendering-fidelity metric)")
    p.add_argument("--gif", action="store_true", help="also write a top-view animation")
    add_limit_flag(p)
    p.add_argument("--log-viewer", default=None, metavar="FILE.rrd",
                   help="also write the run for the Rerun viewer (3-D scene and every signal "
                        "on one timeline; open with: rerun FILE.rrd); needs odv[viewer]")
    p.add_argument("--video", default=None, metavar="FILE.mp4",
                   help="also write a video from MuJoCo's renderer (the first 10 s, with the "
                        "virtual object as a ghost); needs odv[video]")
    p.set_defaults(run=_simulate)

    r = sub.add_parser(
        "reproduce",
        help="reproduce the paper: 1-DOF analysis, E1 and E2 with both estimators, report.md",
        description=(
            "The main job (make reproduce): the 1-DOF analysis (Figs. 7, 8, the stability "
            "map), E1 and E2 with the DOB and the easy estimate, each with an ideal and a "
            "realistic sensor, the study of when the easy estimate goes unstable, the effect of "
            "disturbance cancellation and handling-force compensation, and DIR/report.md "
            "setting each claim of the paper beside odv's result."
        ),
    )
    r.add_argument("--out", default="results", metavar="DIR", help="output directory")
    r.add_argument("--quick", action="store_true",
                   help="shorter runs and smaller studies (for a smoke test)")
    add_limit_flag(r)
    r.set_defaults(run=_reproduce)


def _simulate(args: argparse.Namespace) -> int:
    import sys
    import time
    from pathlib import Path

    from odv.cli.progress import Progress
    from odv.experiments import figures
    from odv.experiments.outputs import metrics_table, write_run
    from odv.experiments.runner import run_scenario, simulate_ideal, unmodelled_at_start
    from odv.experiments.scenario import load_scenario
    from odv.forked import ForkedCall
    from odv.outdir import check_out_dir, staged

    check_overrides(args.overrides)
    _check_outputs(args)
    scenario = load_scenario(args.scenario, args.overrides)
    out = check_out_dir(Path("results") / scenario.name if args.out is None else args.out)
    unmodelled = unmodelled_at_start(scenario)
    if unmodelled:  # a disturbance the rendering will show: said before the run, not refused
        rb = scenario.robot
        print("warning: odv: the plant has forces the controller does not model: "
              + "; ".join(unmodelled) + f" (odv robot {rb.model} --site {rb.site} lists what "
              "odv reads from the file)", file=sys.stderr)
    started = time.time()
    # the figures are drawn in a child forked now: it imports matplotlib during the runs
    with staged(out) as tmp, ForkedCall(prepare=figures.prepare) as child:
        bar = Progress(f"simulate {scenario.name}")
        result = run_scenario(scenario, progress=bar)
        bar.done("(diverged: " + result.divergence_reason + ")" if result.diverged else "")
        ideal = None if args.no_ideal else simulate_ideal(scenario)
        metrics = write_run(tmp, result, ideal, animation=args.gif, started=started,
                            child=child)
    if args.log_viewer is not None and result.log.n > 0:
        from odv.experiments.viewer_log import write_recording

        print(f"wrote {write_recording(args.log_viewer, result)} (open with: rerun "
              f"{args.log_viewer})")
    if args.video is not None and result.log.n > 1:
        from odv.experiments.video import write_video

        print(f"wrote {write_video(result, args.video)}")
    print(metrics_table([(f"{scenario.name} {scenario.observer.method}", metrics)]))
    print(f"wrote {out}/")
    end = metrics["outcome"]
    if end["exit_code"]:
        print(f"odv: {scenario.name} {end['status']}: {end['reason']}", file=sys.stderr)
    return int(end["exit_code"])


def _check_outputs(args: argparse.Namespace) -> None:
    """The optional outputs' names and packages, before any work starts."""
    import importlib.util

    from odv.errors import ParameterError
    from odv.outdir import check_out_file

    for flag, path, suffix, module, extra in (
            ("--log-viewer", args.log_viewer, ".rrd", "rerun", "viewer"),
            ("--video", args.video, ".mp4", "imageio_ffmpeg", "video")):
        if path is None:
            continue
        if not path.endswith(suffix):
            raise ParameterError(flag, f"must name a {suffix} file", path)
        check_out_file(path, flag)
        if importlib.util.find_spec(module) is None:
            raise ParameterError(flag, f"needs the {module} package: pip install 'odv[{extra}]'",
                                 path)


def _reproduce(args: argparse.Namespace) -> int:
    from odv.experiments.reproduce import reproduce
    from odv.outdir import check_out_dir

    reproduce(check_out_dir(args.out), quick=args.quick)
    return 0
