"""One point of a sweep: one closed-loop run, its verdict and the metrics kept, as one row.

:func:`run_point` is what a Dask worker runs and what a serial sweep calls: the same code,
so a distributed sweep equals a serial one row for row (the noise is seeded per point).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

from odv import __version__
from odv.sweep.metrics import METRICS, outcome, pick


@dataclass(frozen=True)
class Job:
    """What a worker needs for one point (small, pickled to the worker): the base scenario
    (a built-in name or a path the workers can read), the ``--set`` assignments, the point's
    identity and values, and the metrics to keep."""

    scenario: str
    overrides: tuple[str, ...]
    point_id: str
    point_index: int
    values: tuple[tuple[str, Any], ...]
    seed: int
    metrics: tuple[str, ...]
    ideal: bool


def run_point(job: Job) -> dict[str, Any]:
    """Run one point; a point whose scenario or run raises is a row with outcome "failed"."""
    from odv.experiments.metrics import compute_metrics
    from odv.experiments.runner import run_scenario, simulate_ideal
    from odv.experiments.scenario import load_scenario
    from odv.experiments.stability import verdict

    t0 = time.perf_counter()
    row: dict[str, Any] = {"point_id": job.point_id, "point_index": job.point_index,
                           **dict(job.values), "seed": job.seed, "odv_version": __version__,
                           "reason": "", "divergence_time_s": math.nan, "onset_s": math.nan,
                           "conclusive": None, "error": ""}
    try:
        scenario = load_scenario(job.scenario, list(job.overrides))
        result = run_scenario(scenario)
        ideal = simulate_ideal(scenario) if job.ideal else None
        v = verdict(result)
        metrics = compute_metrics(result, ideal, v)
    except Exception as exc:  # a point's failure is a result of the sweep, not a crash
        row.update(outcome="failed", error=f"{type(exc).__name__}: {exc}",
                   **{m: None for m in job.metrics})
    else:
        row.update(outcome(result, v))
        for m in job.metrics:
            row[m] = _typed(pick(metrics, m), METRICS[m][0])
    row["elapsed_s"] = time.perf_counter() - t0
    return row


def _typed(value: Any, kind: str) -> Any:
    if value is None:
        return None
    if kind == "floats":
        return [float(x) for x in value]
    return int(value) if kind == "int" else float(value)
