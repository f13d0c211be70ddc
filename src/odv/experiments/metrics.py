"""Figures of merit of a run, against the simulator's ground truth (written as metrics.json).

* ``estimate``: normalised RMS error of the operator-wrench estimate (^B f_y, ^B f_z, ^B n_x:
  the components a planar robot renders, eq. 27) against the true wrench (``nrms_raw``), and
  against the true wrench passed through the same discrete Q filters as the observer
  (``nrms_vs_filtered``: what is left once the filter's lag, a design choice, is removed);
  nrms = rms(estimate - truth) / rms(truth).
* ``tracking``: E's position (m) and heading (rad) error against the virtual reference.
* ``fidelity``: the operator's hand on the robot-rendered object against the same operator
  on the ideal virtual object (no robot, true wrench): RMS of the difference of H's path (m)
  and heading (rad), and the same normalised by the ideal motion's RMS excursion.
* ``stability``, ``torque``: diverged or not (when, why), the verdict (bounded and not
  oscillating, odv.experiments.stability: its criterion and values), peak |tau| per joint,
  warnings.
* ``supervisor`` (supervised runs only): final mode, periods with each fault, the events.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from odv.estimation.filters import discretise, q_filter_coeffs
from odv.experiments.runner import IdealResult, RunResult
from odv.experiments.stability import verdict

COMPONENTS = ("fy", "fz", "nx")


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x)))) if x.size else float("nan")


def _nrms(err: np.ndarray, ref: np.ndarray) -> float:
    r = _rms(ref)
    return _rms(err) / r if r > 0 else float("nan")


def filtered_truth(result: RunResult, component: str) -> np.ndarray:
    """The true wrench component through the observer's discrete Q (same filter, same dt)."""
    from scipy.signal import lfilter, lfilter_zi

    obs = result.scenario.observer
    i = {"fx": 6, "fy": 7, "fz": 8, "nx": 9, "ny": 10, "nz": 11}[component]
    wn, zeta = np.asarray(obs.q_omega_n, dtype=float), np.asarray(obs.q_zeta, dtype=float)
    num, den = discretise(q_filter_coeffs(float(wn[i]), float(zeta[i])),
                          result.scenario.run.control_dt, obs.discretisation)
    truth = result.log[f"F_Ba_B_true_{component}"]
    # start at steady state on the first sample, as the observer does
    zi = lfilter_zi(num, den) * (truth[0] if truth.size else 0.0)
    return lfilter(num, den, truth, zi=zi)[0]


def compute_metrics(result: RunResult, ideal: IdealResult | None = None) -> dict:
    log = result.log
    out: dict = {"scenario": result.scenario.name, "estimator": result.scenario.observer.method}
    est = {}
    for c in COMPONENTS:
        truth = log[f"F_Ba_B_true_{c}"]
        hat = log[f"F_Ba_B_hat_{c}"]
        est[c] = {
            "rms_truth": _rms(truth),
            "nrms_raw": _nrms(hat - truth, truth),
            "nrms_vs_filtered": _nrms(hat - filtered_truth(result, c), truth),
        }
    out["estimate"] = est
    dx = log["x_E"] - log["x_E_ref"]
    dy = log["y_E"] - log["y_E_ref"]
    dz = log["z_E"] - log["z_E_ref"]
    dphi = log["phi_E"] - log["phi_E_ref"]
    epos = np.sqrt(dx * dx + dy * dy + dz * dz)
    out["tracking"] = {
        "position_rms_m": _rms(epos),
        "position_max_m": float(epos.max()) if epos.size else float("nan"),
        "heading_rms_rad": _rms(dphi),
        "heading_max_rad": float(np.abs(dphi).max()) if dphi.size else float("nan"),
    }
    if ideal is not None:
        n = min(log.n, ideal.t.size)
        dpH = np.hypot(log["x_H"][:n] - ideal.p_OH[:n, 0], log["y_H"][:n] - ideal.p_OH[:n, 1])
        dphiH = log["phi_E"][:n] - ideal.phi[:n]
        exc = np.hypot(*(ideal.p_OH[:n] - ideal.p_OH[0]).T)
        exc_phi = ideal.phi[:n] - ideal.phi[0]
        out["fidelity"] = {
            "hand_path_rms_m": _rms(dpH),
            "hand_path_nrms": _nrms(dpH, exc),
            "heading_rms_rad": _rms(dphiH),
            "heading_nrms": _nrms(dphiH, exc_phi),
            "ideal_hand_excursion_rms_m": _rms(exc),
            "ideal_heading_excursion_rms_rad": _rms(exc_phi),
        }
    tau = log.joints("tau")
    out["stability"] = {
        "diverged": result.diverged,
        "divergence_time_s": result.divergence_time,
        "divergence_reason": result.divergence_reason,
        "simulated_s": float(log["t"][-1]) if log.n else 0.0,
        "mujoco_warnings": int(sum(result.warnings.values())),
        "controller_counters": result.controller_counters,
        "vim_singular_steps": result.vim_singular_steps,
        "verdict": verdict(result).to_dict(),
    }
    if result.final_mode != "unsupervised":
        out["supervisor"] = {
            "final_mode": result.final_mode,
            "fault_counts": dict(result.supervisor_counts),
            "events": [dataclasses.asdict(e) for e in result.supervisor_events],
        }
    out["torque"] = {
        "peak_abs_Nm": [float(x) for x in np.abs(tau).max(axis=0)] if log.n else [],
    }
    return out
