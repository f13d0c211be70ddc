"""The columns of a sweep's dataset: the outcome of each point and the metrics it may keep.

A metric is a dotted path into a run's ``metrics.json``
(:func:`odv.experiments.metrics.compute_metrics`); its Parquet type and unit are listed here
so that every part of the dataset has one schema before the first point runs.
"""

from __future__ import annotations

from typing import Any

from odv.experiments.runner import RunResult
from odv.experiments.stability import Verdict, verdict

#: name -> (type, unit): "float", "int", "str" or "floats" (a list, one per joint)
METRICS: dict[str, tuple[str, str]] = {
    # each rendered component of the estimate (the SCARA renders fy, fz, nx; an arm in 3-D
    # all six) and, in 3-D, the force's and the torque's magnitudes
    **{f"estimate.{c}.{k}": ("float", u) for c in ("fx", "fy", "fz", "nx", "ny", "nz")
       for k, u in (("nrms_raw", "1"), ("nrms_vs_filtered", "1"),
                    ("rms_truth", "N m" if c[0] == "n" else "N"))},
    **{f"estimate_norm.{c}.{k}": ("float", u) for c in ("force", "torque")
       for k, u in (("nrms_raw", "1"), ("nrms_vs_filtered", "1"),
                    ("rms_truth", "N m" if c == "torque" else "N"))},
    "tracking.position_rms_m": ("float", "m"),
    "tracking.position_max_m": ("float", "m"),
    "tracking.heading_rms_rad": ("float", "rad"),
    "tracking.heading_max_rad": ("float", "rad"),
    "tracking.orientation_rms_rad": ("float", "rad"),
    "tracking.orientation_max_rad": ("float", "rad"),
    "fidelity.hand_path_rms_m": ("float", "m"),
    "fidelity.hand_path_nrms": ("float", "1"),
    "fidelity.heading_rms_rad": ("float", "rad"),
    "fidelity.heading_nrms": ("float", "1"),
    "fidelity.orientation_rms_rad": ("float", "rad"),
    "fidelity.orientation_nrms": ("float", "1"),
    "fidelity.ideal_hand_excursion_rms_m": ("float", "m"),
    "fidelity.ideal_heading_excursion_rms_rad": ("float", "rad"),
    "fidelity.ideal_orientation_excursion_rms_rad": ("float", "rad"),
    "stability.simulated_s": ("float", "s"),
    "stability.mujoco_warnings": ("int", "1"),
    "stability.vim_singular_steps": ("int", "1"),
    **{f"stability.controller_counters.{k}": ("int", "1") for k in (
        "nonfinite_count", "saturation_count", "singular_count", "limit_count",
        "bad_samples")},
    **{f"stability.verdict.{k}": ("float", u) for k, u in (
        ("torque_band_ratio", "1"), ("tracking_band_m", "m"), ("saturation_fraction", "1"),
        ("port_power_W", "W"), ("growth_rate_per_s", "1/s"))},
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
    "reason": ("str", ""),             # why unstable (the verdict's reason)
    "divergence_time_s": ("float", "s"),  # when the run was stopped as unbounded
    "onset_s": ("float", "s"),         # when a sustained oscillation began
    "conclusive": ("bool", ""),        # long enough for the oscillation criterion
    "error": ("str", ""),              # why a point failed (its run raised)
    "seed": ("int", ""),               # sensor.seed of the run
    "odv_version": ("str", ""),
    "elapsed_s": ("float", "s"),       # wall time of the point on its worker
}
OUTCOMES = ("stable", "unstable", "failed")


def outcome(result: RunResult, v: Verdict | None = None) -> dict[str, Any]:
    """A run's outcome columns from odv's stability verdict (bounded and not oscillating,
    :func:`odv.experiments.stability.verdict`; ``v``: that verdict, when the caller has it)."""
    v = verdict(result) if v is None else v
    nan = float("nan")
    return {"outcome": "stable" if v.stable else "unstable", "reason": v.reason,
            "divergence_time_s": float(result.divergence_time) if result.diverged and
            result.divergence_time is not None else nan,
            "onset_s": nan if v.onset_s is None else float(v.onset_s),
            "conclusive": bool(v.conclusive)}


def pick(metrics: dict, name: str) -> Any:
    """The value of a dotted metric name (None when the run has no such figure)."""
    node: Any = metrics
    for part in name.split("."):
        if not isinstance(node, dict) or part not in node:
            return None
        node = node[part]
    return node
