"""``odv view``: the closed loop in MuJoCo's interactive viewer, the mouse as the operator."""

from __future__ import annotations

import argparse

from odv.cli.flags import add_limit_flag, add_set_flag, check_overrides


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "view",
        help="push the object yourself: the closed loop in MuJoCo's viewer, in real time",
        description=(
            "Open MuJoCo's viewer on the scenario's closed loop. Double-click the object and "
            "Ctrl + right-drag to pull it (Ctrl + left-drag turns it): MuJoCo's perturbation "
            "acts on the object as the operator's hand, through the physics, so the F/T "
            "sensor measures it. The virtual object is the purple ghost; the hand's force is "
            "the red arrow, its estimate the orange one. Keys: Insert switches the estimate "
            "(DOB / easy), Delete resets. On closing, writes DIR/log.csv and "
            "DIR/metrics.json when --out is given."
        ),
    )
    p.add_argument("scenario", help="scenario TOML file or built-in name (E1, E2, E1_3D, "
                                     "E3_lift, ...: an unknown name lists them)")
    add_set_flag(p)
    p.add_argument("--seconds", type=float, default=None, metavar="S",
                   help="close after S s of simulated time (default: when the window closes)")
    p.add_argument("--drag", action="store_true",
                   help="a scripted drag instead of the mouse: the object pulled at H, "
                        "6 cm sideways and back every 3 s")
    p.add_argument("--screenshot", default=None, metavar="FILE.png",
                   help="save a screenshot of the display before closing")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="write log.csv and metrics.json of the session (the first "
                        "run.duration s) to DIR")
    add_limit_flag(p)
    p.set_defaults(run=_view)


def _view(args: argparse.Namespace) -> int:
    import math
    import os
    import time

    from odv.errors import ParameterError
    from odv.experiments.scenario import load_scenario
    from odv.outdir import check_out_dir, check_out_file

    if not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY"):
        raise ParameterError("view", "needs a display (DISPLAY is not set); on a machine "
                             "without one run it under xvfb-run", "no display")
    if args.seconds is not None and not (math.isfinite(args.seconds) and args.seconds > 0):
        raise ParameterError("--seconds", "must be a number of seconds > 0", args.seconds)
    check_overrides(args.overrides)
    if args.screenshot is not None:  # taken at the end of the session: checked now
        if not args.screenshot.endswith(".png"):
            raise ParameterError("--screenshot", "must name a .png file", args.screenshot)
        check_out_file(args.screenshot, "--screenshot")
    out = None if args.out is None else check_out_dir(args.out)
    scenario = load_scenario(args.scenario, args.overrides)

    from odv.experiments.interactive import ScriptedDrag, view
    from odv.experiments.outputs import metrics_table, write_run
    from odv.outdir import staged

    started = time.time()
    loop = view(scenario, seconds=args.seconds, script=ScriptedDrag() if args.drag else None,
                screenshot=args.screenshot)
    result = loop.result()
    if out is not None and result.log.n > 1:
        with staged(out) as tmp:
            metrics = write_run(tmp, result, figures=False, started=started)
        print(metrics_table([(f"{scenario.name} view", metrics)]))
        print(f"wrote {out}/")
    return 0
