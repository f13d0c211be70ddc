"""The observer's Q bandwidth on a robot other than the paper's: a study on E1_3D.

Table III's Q (10 Hz, zeta 1.2) is the paper's choice for its SCARA. On another robot the
observer's bandwidth is a design choice, made here by a stated criterion. For each Q
bandwidth of ``Q_HZ`` the scenario runs with the DOB (realistic sensor) at its nominal
conditions and at each margin case of ``MARGINS``: more sensor delay (5 samples; 20 samples,
for stability only), and the operator's arm and wrist stiffness 30 % lower and higher
(``operator.co_contraction``). Each run gets the stability verdict
(odv.experiments.stability), the rendering fidelity (the hand path against the same
operator on the ideal object, % of its excursion) and the estimate's error against the
Q-filtered truth.

:func:`choose` applies the criterion: the lowest Q bandwidth (the least sensor noise let
through) at which every case is stable and the hand path is within the 5 % target in the
nominal run and in every margin case that counts for fidelity. A margin case that no
bandwidth of the grid meets is a limit of the scenario on its robot, not something Q can
trade: it is reported and left out of the choice (the nominal run never is).
"""

from __future__ import annotations

import math
from typing import Any

from odv.experiments.metrics import compute_metrics
from odv.experiments.runner import run_scenario, simulate_ideal
from odv.experiments.scenario import load_scenario
from odv.experiments.stability import verdict

__all__ = ["Q_HZ", "MARGINS", "FIDELITY_TARGET", "run_point", "points", "study", "choose",
           "beyond_reach", "markdown"]

#: the Q bandwidths of the study (Hz)
Q_HZ = (10.0, 15.0, 20.0, 25.0, 30.0, 40.0)
#: (label, overrides, whether the 5 % fidelity target must hold) of the nominal run and
#: the margin cases; every case must be stable
MARGINS = (
    ("nominal", (), True),
    ("sensor delay 5 samples", ("sensor.delay_samples=5",), True),
    ("operator stiffness -30 %", ("operator.co_contraction=0.7",), True),
    ("operator stiffness +30 %", ("operator.co_contraction=1.3",), True),
    ("sensor delay 20 samples", ("sensor.delay_samples=20",), False),
)
FIDELITY_TARGET = 0.05  #: the hand path's nRMS against the ideal object's


def run_point(name: str, q_hz: float, case: str, sets: tuple[str, ...], fidelity: bool,
              duration: float | None) -> dict[str, Any]:
    """One run: ``name`` with Q at ``q_hz`` and the case's overrides."""
    ov = [*sets, f"observer.q_omega_n={2.0 * math.pi * q_hz}", 'observer.method="dob"']
    if duration is not None:
        ov.append(f"run.duration={duration}")
    sc = load_scenario(name, ov)
    res = run_scenario(sc)
    v = verdict(res)
    m = compute_metrics(res, simulate_ideal(sc), v)
    est = m["estimate_norm"]
    return {"q_hz": q_hz, "case": case, "fidelity_case": fidelity,
            "stable": bool(v.stable) and not res.diverged,
            "verdict": v.reason or "bounded, not oscillating",
            "hand_path_nrms": m["fidelity"]["hand_path_nrms"],
            "hand_path_rms_mm": 1e3 * m["fidelity"]["hand_path_rms_m"],
            "force_nrms_vs_filtered": est["force"]["nrms_vs_filtered"],
            "moment_nrms_vs_filtered": est["torque"]["nrms_vs_filtered"],
            "force_rms_truth_N": est["force"]["rms_truth"],
            "moment_rms_truth_Nm": est["torque"]["rms_truth"],
            "torque_band_ratio": v.torque_band_ratio,
            "tracking_band_m": v.tracking_band_m}


def points(name: str = "E1_3D", q_hz: tuple[float, ...] = Q_HZ, margins: tuple = MARGINS,
           duration: float | None = None) -> list[tuple]:
    """The arguments of :func:`run_point` for every (Q bandwidth, case) run of ``name``."""
    return [(name, q, label, sets, fid, duration) for q in q_hz for label, sets, fid in margins]


def study(name: str = "E1_3D", q_hz: tuple[float, ...] = Q_HZ,
          margins: tuple = MARGINS, duration: float | None = None) -> list[dict[str, Any]]:
    """Every (Q bandwidth, case) run of ``name``, on every core: one row each."""
    from odv.experiments.pool import pool_map

    return pool_map(run_point, points(name, q_hz, margins, duration))


def _meets(r: dict[str, Any]) -> bool:
    return bool(r["stable"]) and (r["hand_path_nrms"] <= FIDELITY_TARGET
                                  or not r["fidelity_case"])


def beyond_reach(rows: list[dict[str, Any]]) -> list[str]:
    """The margin cases no bandwidth of the grid meets (never the nominal run): a limit of
    the scenario on this robot, which no choice of Q can move."""
    cases = dict.fromkeys(r["case"] for r in rows if r["case"] != "nominal")
    return [c for c in cases if not any(_meets(r) for r in rows if r["case"] == c)]


def choose(rows: list[dict[str, Any]]) -> float | None:
    """The criterion of the module doc applied to the rows: the lowest Q bandwidth meeting
    it in the nominal run and every margin case, leaving out the margin cases beyond reach
    (:func:`beyond_reach`: the choice cannot depend on them); None when no bandwidth meets
    it even so (the nominal run always counts)."""
    skip = set(beyond_reach(rows))
    for q in sorted({r["q_hz"] for r in rows}):
        if all(_meets(r) for r in rows if r["q_hz"] == q and r["case"] not in skip):
            return q
    return None


def markdown(rows: list[dict[str, Any]], name: str = "E1_3D") -> str:
    """The rows as the report's table (one line per Q bandwidth) and the choice."""
    cases = list(dict.fromkeys(r["case"] for r in rows))
    by = {(r["q_hz"], r["case"]): r for r in rows}
    head = ("| Q [Hz] | hand path vs ideal (nominal) | force estimate nRMS | moment estimate "
            "nRMS | " + " | ".join(f"stable: {c}" for c in cases) + " |")
    lines = [head, "|" + "---|" * (4 + len(cases))]
    for q in sorted({r["q_hz"] for r in rows}):
        n = by[(q, "nominal")]
        cells = []
        for c in cases:
            r = by[(q, c)]
            cells.append(f"yes ({100 * r['hand_path_nrms']:.1f} %)" if r["stable"]
                         else f"no: {r['verdict']}")
        lines.append(f"| {q:g} | {100 * n['hand_path_nrms']:.1f} % | "
                     f"{100 * n['force_nrms_vs_filtered']:.1f} % (of "
                     f"{n['force_rms_truth_N']:.1f} N) | "
                     f"{100 * n['moment_nrms_vs_filtered']:.1f} % (of "
                     f"{n['moment_rms_truth_Nm']:.2f} N m) | " + " | ".join(cells) + " |")
    q = choose(rows)
    held = ", ".join(c for c in cases if c != "nominal"
                     and any(r["fidelity_case"] for r in rows if r["case"] == c))
    lost = beyond_reach(rows)
    lines += ["", f"Criterion: the lowest Q bandwidth at which every {name} case is stable and "
              f"the hand path is within {100 * FIDELITY_TARGET:.0f} % of its excursion in the "
              f"nominal run and the margin cases ({held}). "
              + (f"No bandwidth of the grid meets the case{'s' * (len(lost) > 1)} "
                 f"{', '.join(lost)}: a limit no Q moves, left out of the choice. "
                 if lost else "")
              + (f"Chosen: **{q:g} Hz**." if q is not None else
                 "No bandwidth of the grid meets it.")]
    return "\n".join(lines) + "\n"
