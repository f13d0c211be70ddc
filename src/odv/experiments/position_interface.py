"""E5 against E3: the same virtual object (a 4 kg box rendered as a free 1 kg box in gravity)
on the same 6-joint arm, rendered through the position interface (E5_position: joint targets
by differential inverse kinematics, the robot's own joint servo) and by the torque controller
(E3_lift). docs/position_interface.md explains the difference.

:func:`e5_comparison_rows` runs both scenarios with the same operator (for the scenarios' 1 kg
virtual box, or other masses, with the scenarios' observer bandwidth or another) and returns
one row per run (dicts; the keys carry the units); :func:`e5_markdown` the rows as a markdown
table. ``E5_SWEEP_MASSES`` and ``E5_SWEEP`` are the mass sweep of the report: the smallest
virtual box each interface renders stably.
"""

from __future__ import annotations

import math

import numpy as np

from odv.experiments.metrics import compute_metrics
from odv.experiments.runner import run_scenario, simulate_ideal
from odv.experiments.scenario import load_scenario
from odv.experiments.stability import verdict

__all__ = ["E5_SCENARIOS", "E5_MASSES", "E5_SWEEP_MASSES", "E5_SWEEP", "E5_COLUMNS",
           "box_overrides", "e5_comparison_rows", "comparison_jobs", "comparison_row",
           "e5_markdown"]

#: the torque-controlled rendering and the position-controlled one of the same object
E5_SCENARIOS = ("E3_lift", "E5_position")
#: the virtual boxes (kg) of the comparison: the scenarios' own 1 kg box
E5_MASSES = (1.0,)
#: the mass sweep (kg) and its conditions: (Q bandwidth in Hz, position servo's bandwidth in
#: Hz, the scenarios, the control period in s), None: the scenarios' own (the 15 Hz Q of
#: E3_lift's bandwidth study, the 20 Hz servo, 1 ms); 2 ms is a UR's servo interface's
#: period (500 Hz)
E5_SWEEP_MASSES = (1.0, 2.0, 3.0, 4.0, 6.0)
E5_SWEEP = ((None, None, E5_SCENARIOS, None), (25.0, None, E5_SCENARIOS, None),
            (25.0, 40.0, ("E5_position",), None), (25.0, None, ("E5_position",), 0.002))
#: (key, column header) of the rows, in table order
E5_COLUMNS = (
    ("scenario", "scenario"),
    ("interface", "interface"),
    ("virtual_mass_kg", "virtual box (kg)"),
    ("q_hz", "Q (Hz)"),
    ("servo_hz", "joint servo (Hz)"),
    ("period_ms", "control period (ms)"),
    ("estimate_force_nrms_pct", "estimate force nRMS vs Q-filtered truth (%)"),
    ("estimate_moment_nrms_pct", "estimate moment nRMS vs Q-filtered truth (%)"),
    ("hand_position_nrms_pct", "hand position vs ideal object (% of excursion)"),
    ("hand_position_rms_mm", "hand position vs ideal object, RMS (mm)"),
    ("hand_orientation_rms_mrad", "hand orientation vs ideal object, RMS (mrad)"),
    ("tracking_rms_mm", "E vs reference, RMS (mm)"),
    ("peak_torque_ratio", "peak abs(tau) / limit"),
    ("diverged_at_s", "stopped at (s)"),
    ("stable", "stable"),
    ("verdict", "verdict"),
    ("warnings", "MuJoCo warnings"),
)
#: the 0.15 m cube's inertia per kilogram about its centre, m s^2 / 6 (kg m^2 / kg)
_CUBE_INERTIA_PER_KG = 0.15 ** 2 / 6.0


def _pct(x: float) -> float:
    return 100.0 * x if math.isfinite(x) else float("nan")


def box_overrides(mass: float) -> list[str]:
    """``--set`` overrides that make the virtual box of E3_lift/E5_position weigh ``mass``
    kg (same 0.15 m cube, the operator's feedforward carrying its weight)."""
    i = mass * _CUBE_INERTIA_PER_KG
    return [f"virtual_object.mass={mass}", f"virtual_object.inertia_G=[{i}, {i}, {i}]",
            f"operator.feedforward_force=[0.0, 0.0, {mass * 9.81}]"]


def e5_comparison_rows(duration: float | None = None, masses: tuple[float, ...] = E5_MASSES,
                       q_hz: float | None = None, servo_hz: float | None = None,
                       scenarios: tuple[str, ...] = E5_SCENARIOS,
                       control_dt: float | None = None) -> list[dict]:
    """Run E3_lift and E5_position (``scenarios``; ``duration`` s, default the scenarios'
    own) for each virtual box of ``masses`` (kg; 1 is the scenarios' own), with the
    observer's Q at ``q_hz`` and the position servo's bandwidth at ``servo_hz`` (Hz; only
    E5_position has one) and the control period ``control_dt`` (s; default the scenarios'
    own), on every core, and return one row each: the
    estimate's error against the Q-filtered true wrench (force and moment as vectors, %),
    the rendering fidelity (the operator's hand against the same operator on the ideal
    virtual object: position in % of its excursion and in mm, orientation in mrad), E's
    tracking error (mm), the peak torque over its limit, when the run was stopped (nan: it
    ran to the end), the stability verdict and the MuJoCo warnings."""
    from odv.experiments.pool import pool_map

    return pool_map(comparison_row, comparison_jobs(duration, masses, q_hz, servo_hz,
                                                    scenarios, control_dt))


def comparison_jobs(duration: float | None = None, masses: tuple[float, ...] = E5_MASSES,
                    q_hz: float | None = None, servo_hz: float | None = None,
                    scenarios: tuple[str, ...] = E5_SCENARIOS,
                    control_dt: float | None = None) -> list[tuple]:
    """The arguments of the runs of :func:`e5_comparison_rows` (the same parameters)."""
    jobs = []
    for mass in masses:
        for name in scenarios:
            ov = box_overrides(mass) + ([f"run.duration={duration}"] if duration else [])
            if q_hz is not None:
                ov.append(f"observer.q_omega_n={2.0 * math.pi * q_hz}")
            if servo_hz is not None:
                ov.append(f"servo.bandwidth_hz={servo_hz}")
            if control_dt is not None:
                ov.append(f"run.control_dt={control_dt}")
            jobs.append((name, ov, mass))
    return jobs


def comparison_row(name: str, overrides: list[str], mass: float,
                   clip: tuple | None = None) -> dict:
    """One run's row; ``clip``: (path, seconds) of a video of the run's start."""
    sc = load_scenario(name, overrides)
    res = run_scenario(sc)
    if clip is not None:
        from odv.experiments.video import write_video

        write_video(res, clip[0], max_seconds=clip[1])
    v = verdict(res)
    m = compute_metrics(res, simulate_ideal(sc), v)
    est, fid = m["estimate_norm"], m["fidelity"]
    tau = res.log.joints("tau")
    peak = float((abs(tau).max(axis=0) / _tau_limits(res)).max()) if res.log.n \
        else float("nan")
    return {
        "scenario": sc.name,
        "interface": sc.controller.interface,
        "virtual_mass_kg": mass,
        "q_hz": float(np.ravel(sc.observer.q_omega_n)[0]) / (2.0 * math.pi),
        "servo_hz": sc.servo.bandwidth_hz if sc.controller.interface == "position" else None,
        "period_ms": 1e3 * sc.run.control_dt,
        "estimate_force_nrms_pct": _pct(est["force"]["nrms_vs_filtered"]),
        "estimate_moment_nrms_pct": _pct(est["torque"]["nrms_vs_filtered"]),
        "hand_position_nrms_pct": _pct(fid["hand_path_nrms"]),
        "hand_position_rms_mm": 1e3 * fid["hand_path_rms_m"],
        "hand_orientation_rms_mrad": 1e3 * fid["orientation_rms_rad"],
        "tracking_rms_mm": 1e3 * m["tracking"]["position_rms_m"],
        "peak_torque_ratio": peak,
        "diverged_at_s": res.divergence_time if res.diverged else float("nan"),
        "stable": bool(v.stable) and not res.diverged,
        "verdict": _verdict_text(res, v),
        "warnings": int(sum(res.warnings.values())),
    }


def _tau_limits(res):
    from odv.robot.model import RobotModel

    rb = res.scenario.robot
    return RobotModel(rb.model, rb.joints, rb.site).tau_max


def _verdict_text(res, v) -> str:
    if res.diverged:
        return f"diverged: {res.divergence_reason}"
    return "stable" if v.stable else "oscillating"


def e5_markdown(rows: list[dict]) -> str:
    """The rows as a markdown table (numbers to 3 significant figures)."""
    def cell(x: object) -> str:
        if x is None:
            return "-"
        if isinstance(x, bool):
            return "yes" if x else "no"
        if isinstance(x, float):
            return "-" if math.isnan(x) else f"{x:.3g}"
        return str(x)

    head = "| " + " | ".join(h for _, h in E5_COLUMNS) + " |"
    rule = "|" + "---|" * len(E5_COLUMNS)
    body = ["| " + " | ".join(cell(r[k]) for k, _ in E5_COLUMNS) + " |" for r in rows]
    return "\n".join([head, rule, *body])
