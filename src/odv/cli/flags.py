"""Flags several commands share, with their checks.

A new command gets odv's boundary the same way as ``simulate`` (``odv/cli/simulate.py``):

1. parse and validate every input first, raising :class:`odv.errors.ParameterError` (files
   with ``odv.config.load_toml``, tables with ``odv.config.from_mapping``, which checks the
   dataclass's type hints; values with ``odv.validation``; costs with ``within_limit``, and
   ``add_limit_flag`` so the user can raise them): ``odv.cli.main`` prints the one line and
   exits 2;
2. ``out = odv.outdir.check_out_dir(args.out)`` before any work;
3. write inside ``with odv.outdir.staged(out) as tmp:`` (complete or absent, provenance.json);
4. return the exit status (``odv.experiments.outputs.EXIT_CODES`` for a run's outcome);
5. add its bad inputs to ``tests/test_cli_corpus.py`` (its ``--out`` to ``OUT_COMMANDS``).

SIGINT/SIGTERM need nothing: they unwind the command like Ctrl-C (``odv.cli.main``); a loop
that stays in compiled code for long returns to Python every few tens of milliseconds.
"""

from __future__ import annotations

import argparse


def add_set_flag(p: argparse.ArgumentParser, example: str = "object.mass=2.5") -> None:
    """``--set KEY=VALUE`` (repeatable): override a scenario key; check the items with
    :func:`check_overrides` before loading the scenario."""
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help=f"override a scenario key (repeatable), e.g. {example}")


def add_limit_flag(p: argparse.ArgumentParser) -> None:
    """``--limit NAME=VALUE`` (repeatable): raise one of odv.validation.LIMITS for this
    command (``odv.cli.main`` applies them around the command)."""
    p.add_argument("--limit", dest="limits", action="append", default=[], metavar="NAME=VALUE",
                   help="raise a resource limit for this command (a refused value's message "
                        "names it), e.g. --limit log_rows=4e6")


def check_overrides(items: list[str]) -> None:
    """``--set`` items look like key=value (parsed later, against the schema)."""
    from odv.errors import ParameterError

    for item in items:
        key = item.partition("=")[0].strip()
        if "=" not in item or not key or not all(key.split(".")):
            raise ParameterError("--set", "must look like key=value", item)
