"""Writing a run to a directory: log.csv, metrics.json, figures, scenario.toml and
provenance.json (every file atomically, provenance.json last).

A run's outcome (metrics.json's ``outcome``, and ``odv simulate``'s exit status):
``completed`` (exit 0): the run went its whole duration as designed; ``diverged`` (3):
stopped early, the state not finite, a joint too fast, E too far from its reference or a
MuJoCo warning; ``oscillated`` (4): the stability verdict found a sustained oscillation
(``stability.verdict.oscillating``); ``stopped`` (5): the supervisor had stopped the robot
when the run ended, or the passivity observer's safe stop ended it.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path
from typing import TYPE_CHECKING

from odv.config import dumps_toml, to_mapping, write_atomic
from odv.experiments.metrics import compute_metrics, filtered_truths
from odv.experiments.runner import IdealResult, RunResult
from odv.outdir import PROVENANCE, provenance

if TYPE_CHECKING:
    from odv.experiments.stability import Verdict
    from odv.forked import ForkedCall

#: exit status of ``odv simulate`` for each outcome of a run
EXIT_CODES = {"completed": 0, "diverged": 3, "oscillated": 4, "stopped": 5}
_STOPPED_MODES = ("stopping", "holding", "latched")


def outcome(result: RunResult, metrics: dict) -> dict:
    """How the run ended: ``status`` (a key of :data:`EXIT_CODES`), ``reason`` (one line),
    ``exit_code``."""
    st = metrics["stability"]
    if result.diverged:
        status = "diverged"
        reason = f"{result.divergence_reason} at t = {result.divergence_time:.3f} s"
    elif st.get("verdict", {}).get("oscillating"):
        status = "oscillated"
        reason = str(st["verdict"].get("reason") or "sustained oscillation")
    elif result.safe_stop_time is not None:
        status = "stopped"
        reason = (f"the passivity observer stopped the robot at t = {result.safe_stop_time:.3f}"
                  " s (energy generated at the hand port)")
    elif result.final_mode in _STOPPED_MODES:
        status = "stopped"
        last = result.supervisor_events[-1] if result.supervisor_events else None
        reason = (f"the supervisor stopped the robot ({result.final_mode}"
                  + (f", {last.cause} at t = {last.time:.3f} s)" if last else ")"))
    else:
        status, reason = "completed", f"ran {st['simulated_s']:.3f} s as designed"
    return {"status": status, "reason": reason, "exit_code": EXIT_CODES[status]}


def scenario_toml(scenario: object) -> str:
    """The resolved scenario (every key, defaults included) as a file ``odv simulate``
    reruns; an MJCF file named by a relative path is made absolute."""
    data = to_mapping(scenario)
    model = data.get("robot", {}).get("model", "")
    if model.endswith(".xml"):
        data["robot"]["model"] = str(Path(model).resolve())
    head = ("# The scenario of this run, resolved (every key, defaults included):\n"
            "# odv simulate scenario.toml reruns it.\n")
    return head + dumps_toml(data)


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
    started: float | None = None,
    video: bool = False,
    child: ForkedCall | None = None,
    stability: Verdict | None = None,
) -> dict:
    """Write ``log.csv``, ``metrics.json`` (with the ``outcome``), the scenario's figures
    (:func:`write_figures`; ``video``: also ``video.mp4`` from MuJoCo's renderer,
    odv.experiments.video), ``scenario.toml``, and last ``provenance.json`` (``started``:
    when the run began, time.time()); returns the metrics. ``child``: the figures are drawn
    there (odv.forked) while this process writes the rest. ``stability``: the run's verdict,
    when the caller has it (odv.experiments.metrics.compute_metrics)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    truths = filtered_truths(result, result.rendered)  # for the metrics and the figures
    if figures and child is not None:
        child.submit(write_figures, out, result, ideal, animation, truths)
    metrics = compute_metrics(result, ideal, stability, truths)
    metrics["outcome"] = outcome(result, metrics)
    write_atomic(out / "scenario.toml", scenario_toml(result.scenario))
    write_atomic(out / "log.csv", result.log.to_csv())
    write_atomic(out / "metrics.json", to_json(metrics))
    if figures and child is None:
        write_figures(out, result, ideal, animation, truths)
    if video and result.log.n > 1:
        from odv.experiments.video import write_video

        write_video(result, out / "video.mp4")
    if figures and child is not None:
        child.result()
    write_atomic(out / PROVENANCE, provenance(time.time() if started is None else started,
                                              outcome=metrics["outcome"]["status"]))
    return metrics


def write_figures(out: Path, result: RunResult, ideal: IdealResult | None = None,
                  animation: bool = False, truths: dict | None = None) -> None:
    """The run's figures into ``out``: Figs. 12-14 of the paper for the planar SCARA (and
    ``animation``: a top view, ``top_view.gif``), the estimate at B and the hand's path
    against the ideal object's for a 6- or 7-joint arm; none for a run of one sample.
    ``truths``: the run's filtered_truths (odv.experiments.metrics), when the caller has
    them (a child process that draws then loads no compiled filter)."""
    from odv.experiments import figures as F

    if result.log.n <= 1:
        return
    if not F.is_planar(result):  # a 6- or 7-joint arm
        write_atomic(out / "estimate_at_B.png", F.estimate_3d_png(result, truths))
        if ideal is not None:
            run, ide = F.hand_traces(result, ideal)
            write_atomic(out / "hand_vs_ideal.png", F.hand_paths_png(
                f"{result.scenario.name}: the operator's hand on the rendered object and on "
                "the ideal one", [(result.scenario.observer.method.upper(), "-", run)], ide))
        return
    write_atomic(out / "fig12_estimate_along_ZB.png", F.fig12_png(result, truths))
    write_atomic(out / "fig13_estimate_at_H.png", F.fig13_png(result))
    write_atomic(out / "fig14_path_and_heading.png", F.fig14_png(result, ideal))
    if animation:
        write_atomic(out / "top_view.gif", F.animation_gif(result))


def metrics_table(rows: list[tuple[str, dict]]) -> str:
    """A markdown table of the main figures of merit, one row per labelled run: for the
    planar SCARA the paper's components, for any other robot (all six components on a 6- or
    7-joint arm, those its joints span on another) the estimate's force and moment as
    vectors and the hand's orientation against the ideal object's."""
    nan = float("nan")
    planar = bool(rows) and all(set(m["estimate"]) == {"fy", "fz", "nx"} for _, m in rows)
    no_norm = {"nrms_vs_filtered": nan}

    def cells(m: dict) -> list[str]:
        e, tr = m["estimate"], m["tracking"]
        en = m.get("estimate_norm", {"force": no_norm, "torque": no_norm})
        fid = m.get("fidelity", {})
        if planar:
            return [f"{e['fz']['nrms_raw']:.3f}", f"{e['fz']['nrms_vs_filtered']:.3f}",
                    f"{e['fy']['nrms_raw']:.3f}", f"{e['nx']['nrms_raw']:.3f}",
                    f"{tr['position_rms_m'] * 1e3:.3f}", f"{tr['heading_rms_rad'] * 1e3:.2f}",
                    f"{fid.get('hand_path_nrms', nan):.3f}"]
        return [f"{en['force']['nrms_vs_filtered']:.3f}",
                f"{en['torque']['nrms_vs_filtered']:.3f}", f"{tr['position_rms_m'] * 1e3:.3f}",
                f"{tr.get('orientation_rms_rad', nan) * 1e3:.2f}",
                f"{fid.get('hand_path_nrms', nan):.3f}",
                f"{fid.get('orientation_rms_rad', nan) * 1e3:.2f}"]

    heads = (["est. nRMS f_z raw", "f_z vs Q-filtered truth", "f_y raw", "n_x raw",
              "E track RMS [mm]", "heading RMS [mrad]", "hand-path nRMS vs ideal"] if planar
             else ["force est. nRMS vs Q-filtered truth", "moment est. nRMS",
                   "E track RMS [mm]", "E orientation RMS [mrad]", "hand-path nRMS vs ideal",
                   "hand orientation RMS vs ideal [mrad]"])
    heads = ["run", "diverged", *heads, "peak tau [N m]"]
    lines = ["| " + " | ".join(heads) + " |", "|" + "---|" * len(heads)]
    for label, m in rows:
        st = m["stability"]
        div = f"yes ({st['divergence_time_s']:.2f} s)" if st["diverged"] else "no"
        peak = ", ".join(f"{x:.1f}" for x in m["torque"]["peak_abs_Nm"])
        lines.append("| " + " | ".join([label, div, *cells(m), peak]) + " |")
    return "\n".join(lines)
