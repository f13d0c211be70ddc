"""Today's E1 and E2 metrics against the regression fixture, printed.

``python -m odv.experiments.regression_compare [--fixture DIR]``: the paper reproduction's E1
and E2 runs (DOB, realistic sensor, 10 s) and their metrics (metrics.json's numbers) against
those recorded in ``tests/fixtures/regression`` (a source checkout's) before the robot-agnostic
cycle: with the planar operator's hand and the SCARA's joint-space control law. For each
scenario it prints the largest relative difference of the closed-loop metrics (the torque
peaks apart), the key it is on, the same without E1's noise-dominated ^B f_y estimate, the
peak torques' and the ideal-object runs' (no controller, no robot). tests/test_regression.py
asserts the bounds.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from odv.experiments.metrics import compute_metrics
from odv.experiments.runner import run_scenario, simulate_ideal
from odv.experiments.scenario import load_scenario

#: the fixture of a source checkout (src/odv/experiments/ -> the repository's tests/)
FIXTURE = Path(__file__).resolve().parents[3] / "tests" / "fixtures" / "regression"


def numbers(tree: dict, path: str = "") -> dict[str, float]:
    """Every number of a metrics tree by its dotted key, a list's by index (booleans left
    out)."""
    out: dict[str, float] = {}
    for key, value in tree.items():
        p = f"{path}.{key}" if path else key
        if isinstance(value, dict):
            out.update(numbers(value, p))
        elif isinstance(value, list):
            out.update({f"{p}[{i}]": float(x) for i, x in enumerate(value)
                        if isinstance(x, int | float) and not isinstance(x, bool)})
        elif isinstance(value, int | float) and not isinstance(value, bool):
            out[p] = float(value)
    return out


def relative_differences(new: dict, old: dict) -> dict[str, float]:
    """|new - old| / |old| for every number of ``old`` that ``new`` has (absolute where old
    is zero)."""
    a, b = numbers(new), numbers(old)
    return {k: abs(a[k] - v) / abs(v) if v != 0.0 else abs(a[k]) for k, v in b.items()
            if k in a}


def _largest(diffs: dict[str, float], keep) -> str:
    sel = {k: v for k, v in diffs.items() if keep(k)}
    if not sel:
        return "none"
    k = max(sel, key=sel.__getitem__)
    return f"{sel[k]:.3g} relative, {100 * sel[k]:.3g} % ({k})"


def main(argv: list[str] | None = None) -> int:
    import argparse

    ap = argparse.ArgumentParser(prog="python -m odv.experiments.regression_compare",
                                 description="E1 and E2 metrics against the regression "
                                 "fixture")
    ap.add_argument("--fixture", default=str(FIXTURE), metavar="DIR",
                    help="the fixture directory (default: this checkout's)")
    args = ap.parse_args(argv)
    for name in ("E1", "E2"):
        old = json.loads((Path(args.fixture) / f"{name}_metrics.json").read_text())
        sc = load_scenario(name)
        new = compute_metrics(run_scenario(sc), simulate_ideal(sc))
        d = relative_differences(new, old)
        sys.stdout.write(f"\n{name} (odv simulate {name}) against the fixture\n")

        def closed(k: str) -> bool:
            return not k.startswith("torque") and not k.startswith("fidelity.ideal")

        tests = [("largest relative difference, closed-loop metrics", closed)]
        if name == "E1":
            tests.append(("the same without the ^B f_y estimate (0.04 N RMS, mostly noise)",
                          lambda k: closed(k) and not k.startswith("estimate.fy")))
        tests += [("peak torques", lambda k: k.startswith("torque")),
                  ("the ideal-object run (its hand's excursion)",
                   lambda k: k.startswith("fidelity.ideal"))]
        for label, keep in tests:
            sys.stdout.write(f"  {label}: {_largest(d, keep)}\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
