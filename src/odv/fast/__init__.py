"""Compiled (numba) versions of the control cycle and of the closed-loop simulation.

``FastControlCycle`` (odv.fast.cycle) mirrors ``odv.cycle.ControlCycle``;
``run_scenario_fast`` (odv.fast.runner) mirrors ``odv.experiments.runner.run_scenario``.
Both are imported lazily: ``import odv.fast`` does not load numba or MuJoCo.
See docs/performance.md and docs/realtime.md.
"""

from __future__ import annotations

__all__ = ["FastControlCycle", "run_scenario_fast", "warm_up"]


def __getattr__(name: str):
    if name in ("FastControlCycle", "warm_up"):
        from odv.fast import cycle

        return getattr(cycle, name)
    if name == "run_scenario_fast":
        from odv.fast.runner import run_scenario_fast

        return run_scenario_fast
    raise AttributeError(f"module 'odv.fast' has no attribute {name!r}")
