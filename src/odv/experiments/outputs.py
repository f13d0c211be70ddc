"""Writing a run to a directory: log.csv, metrics.json, figures (every file atomically)."""

from __future__ import annotations

import json
import math
from pathlib import Path

from odv.config import write_atomic
from odv.experiments.metrics import compute_metrics
from odv.experiments.runner import IdealResult, RunResult


def to_json(data: object) -> str:
    """Strict JSON: a value that is not finite (e.g. a normalised error whose reference is
    zero) is written as null."""
    return json.dumps(_finite_or_null(data), indent=2, allow_nan=False) + "\n"


def _finite_or_null(x: object) -> object:
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {k: _finite_or_null(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_finite_or_null(v) for v in x]
    return x


def write_run(
    out_dir: str | Path,
    result: RunResult,
    ideal: IdealResult | None = None,
    figures: bool = True,
    animation: bool = False,
) -> dict:
    """Write ``log.csv``, ``metrics.json`` and the scenario's figures; returns the metrics."""
    from odv.experiments import figures as F

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    metrics = compute_metrics(result, ideal)
    write_atomic(out / "log.csv", result.log.to_csv())
    write_atomic(out / "metrics.json", to_json(metrics))
    if figures and result.log.n > 1:
        write_atomic(out / "fig12_estimate_along_ZB.png", F.fig12_png(result))
        write_atomic(out / "fig13_estimate_at_H.png", F.fig13_png(result))
        write_atomic(out / "fig14_path_and_heading.png", F.fig14_png(result, ideal))
        if animation:
            write_atomic(out / "top_view.gif", F.animation_gif(result))
    return metrics


def metrics_table(rows: list[tuple[str, dict]]) -> str:
    """A markdown table of the main figures of merit, one row per labelled run."""
    head = ("| run | diverged | est. nRMS f_z raw | f_z vs Q-filtered truth | f_y raw | n_x raw "
            "| E track RMS [mm] | heading RMS [mrad] | hand-path nRMS vs ideal | peak tau [N m] |")
    lines = [head, "|" + "---|" * 10]
    for label, m in rows:
        e, tr, st = m["estimate"], m["tracking"], m["stability"]
        fid = m.get("fidelity", {})
        div = f"yes ({st['divergence_time_s']:.2f} s)" if st["diverged"] else "no"
        lines.append(
            f"| {label} | {div} | {e['fz']['nrms_raw']:.3f} | {e['fz']['nrms_vs_filtered']:.3f} "
            f"| {e['fy']['nrms_raw']:.3f} | {e['nx']['nrms_raw']:.3f} "
            f"| {tr['position_rms_m'] * 1e3:.3f} | {tr['heading_rms_rad'] * 1e3:.2f} "
            f"| {fid.get('hand_path_nrms', float('nan')):.3f} "
            f"| {', '.join(f'{x:.1f}' for x in m['torque']['peak_abs_Nm'])} |"
        )
    return "\n".join(lines)
