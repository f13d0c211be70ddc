"""The columns of a sweep's dataset: the outcome of each point and the metrics it may keep.

A metric is a dotted path into a run's ``metrics.json``
(:func:`odv.experiments.metrics.compute_metrics`); its Parquet type and unit are listed here
so that every part of the dataset has one schema before the first point runs.
"""

from __future__ import annotations

from typing import Any

from odv.experiments.runner import RunResult

#: name -> (type, unit): "float", "int", "str" or "floats" (a list, one per joint)
METRICS: dict[str, tuple[str, str]] = {
    **{f"estimate.{c}.{k}": ("float", u) for c in ("fy", "fz", "nx")
       for k, u in (("nrms_raw", "1"), ("nrms_vs_filtered", "1"),
                    ("rms_truth", "N m" if c == "nx" else "N"))},
    "tracking.position_rms_m": ("float", "m"),
    "tracking.position_max_m": ("float", "m"),
    "tracking.heading_rms_rad": ("float", "rad"),
    "tracking.heading_max_rad": ("float", "rad"),
    "fidelity.hand_path_rms_m": ("float", "m"),
    "fidelity.hand_path_nrms": ("float", "1"),
    "fidelity.heading_rms_rad": ("float", "rad"),
    "fidelity.heading_nrms": ("float", "1"),
    "fidelity.ideal_hand_excursion_rms_m": ("float", "m"),
    "fidelity.ideal_heading_excursion_rms_rad": ("float", "rad"),
    "stability.simulated_s": ("float", "s"),
    "stability.mujoco_warnings": ("int", "1"),
    "stability.vim_singular_steps": ("int", "1"),
    **{f"stability.controller_counters.{k}": ("int", "1") for k in (
        "nonfinite_count", "saturation_count", "singular_count", "limit_count",
        "bad_samples")},
    "torque.peak_abs_Nm": ("floats", "N m"),
}

DEFAULT_METRICS = ("tracking.position_rms_m", "tracking.heading_rms_rad",
                   "estimate.fz.nrms_raw", "fidelity.hand_path_nrms", "fidelity.heading_nrms",
                   "torque.peak_abs_Nm")

#: every point's own columns (beside its parameters and metrics): name -> (type, unit)
OUTCOME_COLUMNS: dict[str, tuple[str, str]] = {
    "point_id": ("str", ""),           # a hash of the point's parameter values
    "point_index": ("int", ""),        # its place in the spec's order
    "outcome": ("str", ""),            # "stable", "unstable" or "failed"
    "divergence_time_s": ("float", "s"),
    "divergence_reason": ("str", ""),
    "error": ("str", ""),              # why a point failed (its run raised)
    "seed": ("int", ""),               # sensor.seed of the run
    "odv_version": ("str", ""),
    "elapsed_s": ("float", "s"),       # wall time of the point on its worker
}
OUTCOMES = ("stable", "unstable", "failed")


def verdict(result: RunResult) -> str:
    """A run's stability verdict: "unstable" when the runner stopped it as diverged
    (non-finite state, a joint speed or E's tracking error over the scenario's limits)."""
    return "unstable" if result.diverged else "stable"


def pick(metrics: dict, name: str) -> Any:
    """The value of a dotted metric name (None when the run has no such figure)."""
    node: Any = metrics
    for part in name.split("."):
        if not isinstance(node, dict) or part not in node:
            return None
        node = node[part]
    return node
