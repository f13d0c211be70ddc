"""Entry point of the ``odv`` console script."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from odv import __version__
from odv.errors import ParameterError

# Subcommand modules: each defines register(subparsers) and keeps its imports light.
_COMMANDS = ("odv.cli.analyze", "odv.cli.simulate",)

def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="odv",
        description=(
            "Object dynamics virtualization: a robot makes a jointly carried object feel like a "
            "different, task-friendly one. Analyse the 1-DOF loops, simulate the SCARA "
            "testbed, reproduce the paper's experiments."
        ),
    )
    parser.add_argument("--version", action="version", version=f"odv {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    import importlib

    for name in _COMMANDS:
        importlib.import_module(name).register(sub)
    return parser

def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "run", None):
        parser.print_help()
        return 0
    try:
        return int(args.run(args) or 0)
    except ParameterError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 130

if __name__ == "__main__":
    raise SystemExit(main())
