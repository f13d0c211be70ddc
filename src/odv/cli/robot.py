"""``odv robot``: what odv makes of a robot's model file, checked (odv.sim.robot_check)."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "robot",
        help="what odv makes of a robot's model file (joints, limits, E), checked",
        description=(
            "Load a robot as a scenario's [robot] model and site would, and print what odv "
            "reads from it: the joints from the world to the flange with their ranges, torque "
            "limits, damping, friction and armature; what odv changed in the file; where E is "
            "at a configuration and which components of the wrench the arm renders there. "
            "Then check the controller's model against the simulated plant (M and c, to "
            "1e-9), the F/T sensor by statics (a 1 kg mass held at rest, to 1e-4 N), and list "
            "what the plant has that the controller does not model (springs, equality "
            "constraints, contacts at q, ...). Exit 1 when a check fails."
        ),
    )
    p.add_argument("model", help="a packaged model (scara, panda, fr3, ur5e) or an MJCF or "
                                 "URDF file")
    p.add_argument("--site", default="E", metavar="NAME",
                   help="the sensor's site, or the flange (a site or a body) of a file without "
                        "odv's object (default E)")
    p.add_argument("--q", default=None, metavar="Q1,Q2,...",
                   help="the joint positions to check at, comma-separated (rad or m; default: "
                        "the file's first keyframe, else its reference pose)")
    p.set_defaults(run=_robot)


def _robot(args: argparse.Namespace) -> int:
    from odv.errors import ParameterError

    q = None
    if args.q is not None:
        try:
            q = [float(x) for x in args.q.split(",")]
        except ValueError:
            raise ParameterError("--q", "must be numbers separated by commas", args.q) from None
    from odv.robot.model import model_path
    from odv.sim.robot_check import check_robot

    model_path(args.model)  # an unknown name or a missing file: one line, before any work
    check = check_robot(args.model, args.site, q)
    print("\n".join(check.lines()))
    return 0 if check.ok else 1
