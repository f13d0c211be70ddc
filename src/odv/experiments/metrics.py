"""Figures of merit of a run, against the simulator's ground truth (written as metrics.json).

* ``estimate``: normalised RMS error of the operator-wrench estimate in the components the
  loop renders (all six for a 6- or 7-joint arm; ^B f_y, ^B f_z, ^B n_x for the planar SCARA,
  eq. 27) against the true wrench (``nrms_raw``), and
  against the true wrench passed through the same discrete Q filters as the observer
  (``nrms_vs_filtered``: what is left once the filter's lag, a design choice, is removed);
  nrms = rms(estimate - truth) / rms(truth); ``estimate_norm``: the same for the force and the
  moment as vectors (rms of the error's norm over rms of the truth's norm: frame-invariant,
  and not inflated by a component that carries almost nothing).
* ``tracking``: E's position (m), heading about Z_O and orientation (rad, the angle of the
  rotation between E and its reference) error against the virtual reference.
* ``fidelity``: the operator's hand on the robot-rendered object against the same operator
  on the ideal virtual object (no robot, true wrench): RMS of the difference of H's path (m),
  of the heading about Z_O and of H's orientation (rad, the angle between the two), and the
  same normalised by the ideal motion's RMS excursion (distance and angle from the start).
* ``stability``, ``torque``: diverged or not (when, why), the verdict (bounded and not
  oscillating, odv.experiments.stability: its criterion and values), peak |tau| per joint,
  warnings.
* ``supervisor`` (supervised runs only): final mode, periods with each fault, the events.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from odv.estimation.filters import BiquadBank, discretise, q_filter_coeffs
from odv.experiments.runner import IdealResult, RunResult
from odv.experiments.stability import Verdict, verdict

COMPONENTS = ("fy", "fz", "nx")  #: the planar SCARA's rendered components (eq. 27)
_AXIS = {"fx": 0, "fy": 1, "fz": 2, "nx": 3, "ny": 4, "nz": 5}


def quat_angle(q1: np.ndarray, q2: np.ndarray) -> np.ndarray:
    """The angle (rad, in [0, pi]) of the rotation between unit quaternions, row by row."""
    d = np.abs(np.sum(np.asarray(q1) * np.asarray(q2), axis=-1))
    return 2.0 * np.arccos(np.clip(d, 0.0, 1.0))


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x)))) if x.size else float("nan")


def _nrms(err: np.ndarray, ref: np.ndarray) -> float:
    r = _rms(ref)
    return _rms(err) / r if r > 0 else float("nan")


def filtered_truth(result: RunResult, component: str) -> np.ndarray:
    """The true wrench component through the observer's discrete Q (same filter, same dt)."""
    return filtered_truths(result, (component,))[component]


def filtered_truths(result: RunResult, components: Sequence[str]) -> dict[str, np.ndarray]:
    """:func:`filtered_truth` of each component: the observer's sections Q_7..12 (eq. 23)
    run on the truth by odv's own recursion (BiquadBank), from the steady state of the first
    sample, as the observer starts."""
    if not components:
        return {}
    obs = result.scenario.observer
    wn, zeta = np.asarray(obs.q_omega_n, dtype=float), np.asarray(obs.q_zeta, dtype=float)
    sections = [discretise(q_filter_coeffs(float(wn[6 + _AXIS[c]]), float(zeta[6 + _AXIS[c]])),
                           result.scenario.run.control_dt, obs.discretisation)
                for c in components]
    bank = BiquadBank([n for n, _ in sections], [d for _, d in sections])
    y = bank.run(np.column_stack([result.log[f"F_Ba_B_true_{c}"] for c in components]))
    return {c: y[:, k] for k, c in enumerate(components)}


def _vector_nrms(result: RunResult, filtered: dict[str, np.ndarray]) -> dict:
    """The estimate's error as vectors, frame-invariant: rms |f_hat - Q f| / rms |f| for the
    rendered force components and the same for the moments (nan when none is rendered)."""
    log, out = result.log, {}
    for kind, comps in (("force", ("fx", "fy", "fz")), ("torque", ("nx", "ny", "nz"))):
        cs = [c for c in comps if c in result.rendered]
        if not cs or not log.n:
            out[kind] = {"rms_truth": float("nan"), "nrms_raw": float("nan"),
                         "nrms_vs_filtered": float("nan")}
            continue
        truth = np.column_stack([log[f"F_Ba_B_true_{c}"] for c in cs])
        hat = np.column_stack([log[f"F_Ba_B_hat_{c}"] for c in cs])
        filt = np.column_stack([filtered[c] for c in cs])
        ref = np.linalg.norm(truth, axis=1)
        out[kind] = {"rms_truth": _rms(ref),
                     "nrms_raw": _nrms(np.linalg.norm(hat - truth, axis=1), ref),
                     "nrms_vs_filtered": _nrms(np.linalg.norm(hat - filt, axis=1), ref)}
    return out


def compute_metrics(result: RunResult, ideal: IdealResult | None = None,
                    stability: Verdict | None = None,
                    filtered: dict[str, np.ndarray] | None = None) -> dict:
    """The figures of merit (module doc); ``ideal``: the same operator on the ideal object
    (the fidelity figures); ``stability``: the run's verdict and ``filtered``: its
    :func:`filtered_truths` of the rendered components, when the caller has them (else
    computed here)."""
    log = result.log
    out: dict = {"scenario": result.scenario.name, "estimator": result.scenario.observer.method}
    est = {}
    if filtered is None:
        filtered = filtered_truths(result, result.rendered)
    for c in result.rendered:
        truth = log[f"F_Ba_B_true_{c}"]
        hat = log[f"F_Ba_B_hat_{c}"]
        est[c] = {
            "rms_truth": _rms(truth),
            "nrms_raw": _nrms(hat - truth, truth),
            "nrms_vs_filtered": _nrms(hat - filtered[c], truth),
        }
    out["estimate"] = est
    out["estimate_norm"] = _vector_nrms(result, filtered)
    dx = log["x_E"] - log["x_E_ref"]
    dy = log["y_E"] - log["y_E_ref"]
    dz = log["z_E"] - log["z_E_ref"]
    dphi = log["phi_E"] - log["phi_E_ref"]
    epos = np.sqrt(dx * dx + dy * dy + dz * dz)
    erot = quat_angle(log.group("qw_E", 4), log.group("qw_E_ref", 4))
    out["tracking"] = {
        "position_rms_m": _rms(epos),
        "position_max_m": float(epos.max()) if epos.size else float("nan"),
        "heading_rms_rad": _rms(dphi),
        "heading_max_rad": float(np.abs(dphi).max()) if dphi.size else float("nan"),
        "orientation_rms_rad": _rms(erot),
        "orientation_max_rad": float(erot.max()) if erot.size else float("nan"),
    }
    if ideal is not None:
        n = min(log.n, ideal.t.size)
        p_H = np.column_stack([log["x_H"], log["y_H"], log["z_H"]])[:n]
        dpH = np.linalg.norm(p_H - ideal.p_OH[:n], axis=1)
        dphiH = log["phi_E"][:n] - ideal.phi[:n]
        drH = quat_angle(log.group("qw_H", 4)[:n], ideal.q_OH[:n])
        exc = np.linalg.norm(ideal.p_OH[:n] - ideal.p_OH[0], axis=1)
        exc_phi = ideal.phi[:n] - ideal.phi[0]
        exc_rot = quat_angle(ideal.q_OH[:n], ideal.q_OH[0])
        out["fidelity"] = {
            "hand_path_rms_m": _rms(dpH),
            "hand_path_nrms": _nrms(dpH, exc),
            "heading_rms_rad": _rms(dphiH),
            "heading_nrms": _nrms(dphiH, exc_phi),
            "orientation_rms_rad": _rms(drH),
            "orientation_nrms": _nrms(drH, exc_rot),
            "ideal_hand_excursion_rms_m": _rms(exc),
            "ideal_heading_excursion_rms_rad": _rms(exc_phi),
            "ideal_orientation_excursion_rms_rad": _rms(exc_rot),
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
        "verdict": (verdict(result) if stability is None else stability).to_dict(),
    }
    if result.scenario.passivity.enabled:
        out["passivity"] = {
            "port_energy_J": result.passivity_energy,
            "port_energy_drives_J": result.passivity_energy_drive,
            "max_deficit_J": result.passivity_max_deficit,
            "detection_time_s": result.passivity_detection_time,
            "safe_stop_time_s": result.safe_stop_time,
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
