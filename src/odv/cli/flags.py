"""Flags several commands share, with their checks (a new command adds them the same way)."""

from __future__ import annotations

import argparse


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
