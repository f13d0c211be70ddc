"""``odv analyze``: the 1-DOF stability analysis (paper Sec. III-A). Filled in by issue 2."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("analyze", help="1-DOF stability analysis of the easy and DOB loops")
    p.set_defaults(run=None)
