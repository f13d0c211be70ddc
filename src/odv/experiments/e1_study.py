"""The E1 stability studies: when does the easy implementation go unstable, and what stops it?

Every run is judged by :func:`odv.experiments.stability.verdict` (bounded and not
oscillating) over ``DURATION`` s. The studies, each a list of rows (dicts) for report.md:

* :func:`mass_delay_study`: the virtual mass (impedance scaled with it) over sensor delay;
* :func:`conditions_study`: Table III's E1 with other Q and controller bandwidths, at several
  sensor delays;
* :func:`sensitivity_study`: one testbed fidelity option at a time (odv.sim.testbed, the
  sensor's low-pass, the operator's co-contraction): which mechanism, if any, makes the easy
  implementation unstable while the DOB stays stable, as the paper saw;
* :func:`passivity_study`: every unstable case of the others again with the passivity
  observer/controller on, and the stable E1/E2 runs with it on and off (rendering fidelity);
* :func:`fidelity_study`: what limits E1's rendering fidelity (Q, controller, sensor), and
  the stability margin of a variant that meets the 5 % target;
* :func:`inertia_ratios`: the rod's inertia over the virtual object's about G in the
  directions the robot renders (a generalised eigenvalue problem), alone and with the hand.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import numpy as np

from odv.experiments.pool import Pending, submit
from odv.experiments.runner import HOLD_AFTER_STOP as HOLD_S
from odv.experiments.runner import run_scenario, simulate_ideal
from odv.experiments.scenario import Scenario, load_scenario
from odv.experiments.stability import verdict

DURATION = 10.0  #: s, every study run
ESTIMATORS = ("dob", "easy")
PASSIVITY = ("passivity.enabled=true",)
#: the testbed mechanisms of the sensitivity study: label -> (parameter, levels, overrides)
MECHANISMS: dict[str, tuple[str, tuple[float, ...], str]] = {
    # stiffer than about 4e4 N m/rad, link 3 against the object outruns the 0.5 ms step
    "flange compliance": ("k [N m/rad]", (2e4, 5e3, 2e3),
                          "testbed.flange_stiffness={};testbed.flange_damping=0.5"),
    "drive bandwidth": ("f_c [Hz]", (500.0, 100.0, 30.0), "testbed.actuator_bandwidth_hz={}"),
    "computation delay": ("periods", (1, 2, 5), "testbed.torque_delay_steps={}"),
    "F/T low-pass": ("f_c [Hz]", (100.0, 30.0, 10.0), "sensor.lowpass_hz={}"),
    "operator co-contraction": ("c", (4.0, 16.0), "operator.co_contraction={}"),
}


def scaled_virtual_mass(scenario: Scenario, mass: float) -> Scenario:
    """The scenario with virtual mass ``mass``: inertia, stiffness and damping scaled by the
    same factor, so every natural frequency and damping ratio of the impedance is kept."""
    vo = scenario.virtual_object
    r = mass / vo.mass
    vo2 = dataclasses.replace(
        vo, mass=mass, inertia_G=r * np.asarray(vo.inertia_G), K_P=r * np.asarray(vo.K_P),
        D_P=r * np.asarray(vo.D_P), K_Theta=r * np.asarray(vo.K_Theta),
        D_Theta=r * np.asarray(vo.D_Theta),
    )
    return scenario.replace(virtual_object=vo2)


def run_case(sets: tuple[str, ...], m_d: float | None = None, duration: float = DURATION,
             name: str = "E1") -> dict[str, Any]:
    """One run of ``name`` with ``sets`` (and virtual mass m_d): its verdict and the
    passivity observer's times."""
    sc = load_scenario(name, [*sets, f"run.duration={duration}"])
    if m_d is not None:
        sc = scaled_virtual_mass(sc, m_d)
    res = run_scenario(sc)
    v = verdict(res)
    return {"stable": v.stable, "bounded": v.bounded, "oscillating": v.oscillating,
            "reason": v.reason, "onset_s": v.onset_s, "detection_s": v.detection_s,
            "divergence_time_s": res.divergence_time, "safe_stop_s": res.safe_stop_time,
            "po_detection_s": res.passivity_detection_time,
            "po_episode_s": res.passivity_episode_time,
            "po_max_deficit_J": res.passivity_max_deficit,
            "hold_max_joint_speed": _hold_speed(res),
            "torque_band_ratio": v.torque_band_ratio, "saturation_fraction":
            v.saturation_fraction, "port_power_W": v.port_power_W,
            "growth_rate_per_s": v.growth_rate_per_s, "growing": v.growing,
            "run_length_s": v.run_length_s}


def _hold_speed(res) -> float | None:
    """After a safe stop, the largest joint speed over the last half of the hold (rad/s)."""
    if res.safe_stop_time is None or res.diverged:
        return None
    t = res.log["t"]
    late = t >= 0.5 * (res.safe_stop_time + t[-1])
    return float(np.abs(res.log.joints("qd")[late]).max()) if late.any() else None


def _run_job(job: dict[str, Any]) -> dict[str, Any]:
    row = dict(job)
    return row | run_case(tuple(job["sets"]), job.get("virtual_mass_kg"), job["duration"])


def run_jobs(jobs: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Each job's row with its run's verdict, on every core."""
    return submit_jobs(jobs).get()


def submit_jobs(jobs: list[dict[str, Any]]) -> Pending:
    """:func:`run_jobs`, queued on the worker pool (odv.experiments.pool)."""
    return submit(_run_job, [(j,) for j in jobs])


def _method(m: str) -> str:
    return f'observer.method="{m}"'


def mass_delay_jobs(delays, masses, duration: float = DURATION) -> list[dict[str, Any]]:
    return [{"study": "mass_delay", "virtual_mass_kg": m_d, "mass_ratio": m_d / 1.12,
             "delay_samples": d, "estimator": e, "duration": duration,
             "sets": [f"sensor.delay_samples={d}", _method(e)]}
            for m_d in masses for d in delays for e in ESTIMATORS]


def mass_delay_study(delays, masses, duration: float = DURATION) -> list[dict[str, Any]]:
    return run_jobs(mass_delay_jobs(delays, masses, duration))


def conditions_jobs(q_hz, bandwidths, delays, duration: float = DURATION) -> list[dict]:
    return [{"study": "conditions", "q_hz": q, "bandwidth_hz": b, "delay_samples": d,
             "estimator": e, "duration": duration,
             "sets": [f"sensor.delay_samples={d}", _method(e),
                      f"observer.q_omega_n={2 * np.pi * q}", f"controller.bandwidth_hz={b}"]}
            for d in delays for q in q_hz for b in bandwidths for e in ESTIMATORS]


def conditions_study(q_hz, bandwidths, delays, duration: float = DURATION) -> list[dict]:
    return run_jobs(conditions_jobs(q_hz, bandwidths, delays, duration))


def sensitivity_jobs(duration: float = DURATION, mechanisms=MECHANISMS) -> list[dict]:
    jobs = []
    for label, (unit, levels, template) in mechanisms.items():
        for level in levels:
            for e in ESTIMATORS:
                jobs.append({"study": "sensitivity", "mechanism": label, "unit": unit,
                             "level": level, "estimator": e, "duration": duration,
                             "sets": [*template.format(level).split(";"), _method(e)]})
    return jobs


def sensitivity_study(duration: float = DURATION, mechanisms=MECHANISMS) -> list[dict]:
    return run_jobs(sensitivity_jobs(duration, mechanisms))


def passivity_jobs(jobs: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The jobs (or their rows) again with the passivity observer/controller on; ``without``
    (the verdict without it) is filled in by :func:`without_reasons`."""
    keep = ("study", "virtual_mass_kg", "delay_samples", "estimator", "q_hz",
            "bandwidth_hz", "mechanism", "level", "unit", "duration")
    return [{k: j[k] for k in keep if k in j} | {"sets": [*j["sets"], *PASSIVITY],
                                                  "without": None} for j in jobs]


def without_reasons(po_rows: list[dict[str, Any]], rows: list[dict[str, Any]]
                    ) -> list[dict[str, Any]]:
    """The passivity rows with ``without``: the reason of the same run without it (empty:
    stable)."""
    for po, r in zip(po_rows, rows, strict=True):
        po["without"] = r["reason"]
    return po_rows


def passivity_study(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Every row again with the passivity observer/controller on: the unstable ones (is each
    stopped or settled?) and the stable ones (``without`` empty: does it stop any?)."""
    return without_reasons(run_jobs(passivity_jobs(rows)), rows)


def passivity_only(quick: bool = False) -> dict[str, Any]:
    """The studies whose cases the passivity study repeats, the passivity study and the E1/E2
    fidelity with it off and on (what ``python -m odv.experiments.e1_study`` runs)."""
    duration, delays, masses = study_grid(quick)
    jobs = (mass_delay_jobs(delays, masses, duration) + conditions_grid_jobs(quick, duration)
            + sensitivity_jobs(duration, _mechanisms(quick)))
    fid = submit_passivity_fidelity()
    rows, po = submit_jobs(jobs), submit_jobs(passivity_jobs(jobs))
    return {"passivity": without_reasons(po.get(), rows.get()), "passivity_fidelity": fid.get()}


def study_grid(quick: bool) -> tuple[float, tuple[int, ...], tuple[float, ...]]:
    """The studies' grid: (run length [s], sensor delays [samples], virtual masses [kg]);
    ``quick``: the short grid of ``--quick`` (3 s, 3 delays, 2 masses)."""
    if quick:
        return 3.0, (0, 5, 20), (15.0, 1.0)
    return DURATION, (0, 2, 5, 10, 20, 40), (15.0, 3.0, 1.0, 0.5)


def conditions_grid_jobs(quick: bool, duration: float) -> list[dict[str, Any]]:
    """The jobs of :func:`conditions_study`'s grid (Q [Hz], controller bandwidth [Hz],
    sensor delay [samples]; ``quick``: its corners), each run for ``duration`` s."""
    return conditions_jobs((5.0, 40.0) if quick else (5.0, 10.0, 40.0),
                           (15.0,) if quick else (5.0, 15.0, 30.0),
                           (1, 20) if quick else (1, 5, 20), duration)


def _mechanisms(quick: bool) -> dict[str, tuple[str, tuple[float, ...], str]]:
    return MECHANISMS if not quick else {k: (u, lv[-1:], t) for k, (u, lv, t) in
                                         MECHANISMS.items()}


def passivity_accepted(row: dict[str, Any]) -> bool:
    """With the passivity observer on: bounded (through the hold after a safe stop) and not
    oscillating, or a safe stop within 100 ms of the observer's first detection."""
    if not row["bounded"]:
        return False
    if row["safe_stop_s"] is not None and row["po_detection_s"] is not None \
            and row["safe_stop_s"] - row["po_detection_s"] <= 0.1 + 1e-9:
        return True
    return not row["oscillating"]


def _fidelity_case(name: str, sets: tuple[str, ...]) -> dict[str, Any]:
    from odv.experiments.metrics import compute_metrics

    sc = load_scenario(name, list(sets))
    ideal = simulate_ideal(sc)
    res = run_scenario(sc)
    v = verdict(res)
    m = compute_metrics(res, ideal, v)
    return {"scenario": name, "passivity": bool(sets), "stable": v.stable,
            "hand_path_nrms": m["fidelity"]["hand_path_nrms"],
            "heading_nrms": m["fidelity"]["heading_nrms"],
            "po_detection_s": res.passivity_detection_time}


def passivity_fidelity() -> list[dict[str, Any]]:
    """E1 and E2 (default, realistic sensor) with the passivity observer off and on."""
    return submit_passivity_fidelity().get()


def submit_passivity_fidelity() -> Pending:
    return submit(_fidelity_case, [(n, s) for n in ("E1", "E2") for s in ((), PASSIVITY)])


def _spatial_inertia(m: float, p: np.ndarray, I_c: np.ndarray) -> np.ndarray:
    """The 6x6 inertia [v; w] about a point, of a body with mass m, centre of mass at p from
    the point and inertia I_c about its centre of mass (all in one frame's axes)."""
    S = np.array([[0.0, -p[2], p[1]], [p[2], 0.0, -p[0]], [-p[1], p[0], 0.0]])
    M = np.zeros((6, 6))
    M[:3, :3] = m * np.eye(3)
    M[:3, 3:], M[3:, :3] = -m * S, m * S
    M[3:, 3:] = I_c - m * S @ S
    return M


def inertia_ratios(scenario: Scenario | None = None) -> dict[str, Any]:
    """The generalised eigenvalues of (rod, virtual object) inertia about G, in the directions
    the planar robot renders (v along Y_G and Z_G, w about X_G), alone and with the operator's
    hand (its mass at H, its yaw inertia): each is the rod-to-virtual inertia ratio along one
    direction; the largest is what the easy implementation's loop gain is bounded by."""
    import scipy.linalg

    sc = scenario or load_scenario("E1")
    ob, vo, op = sc.observer, sc.virtual_object, sc.operator
    R_GE = np.asarray(sc.object.R_EG).T
    R_GB = R_GE @ np.asarray(ob.R_EB)
    p_GB = R_GE @ (np.asarray(ob.p_EB_E) - np.asarray(sc.object.p_EG_E))
    p_GH = R_GE @ (np.asarray(sc.object.p_EH_E) - np.asarray(sc.object.p_EG_E))
    rod = _spatial_inertia(ob.mass, p_GB, R_GB @ np.asarray(ob.inertia_B) @ R_GB.T)
    I_v = np.asarray(vo.inertia_G, dtype=float)
    virtual = _spatial_inertia(vo.mass, np.zeros(3), I_v if I_v.ndim == 2 else np.diag(I_v))
    hand = _spatial_inertia(op.hand_mass, p_GH, np.diag([op.hand_inertia, 0.0, 0.0]))
    idx = [1, 2, 3]  # v_y, v_z, w_x in G (= B): the SCARA's plane
    sub = np.ix_(idx, idx)
    lam, vec = scipy.linalg.eigh(rod[sub], virtual[sub])
    lam_h = scipy.linalg.eigh((rod + hand)[sub], virtual[sub], eigvals_only=True)
    top = vec[:, -1] / np.max(np.abs(vec[:, -1]))
    return {"ratios": [float(x) for x in lam], "ratios_with_hand": [float(x) for x in lam_h],
            "largest": float(lam[-1]), "largest_with_hand": float(lam_h[-1]),
            "translation_ratio": float(ob.mass / vo.mass),
            "largest_direction_vy_vz_wx": [float(x) for x in top]}


def start(quick: bool = False) -> Callable[[], dict[str, Any]]:
    """Queue every run of :func:`run_all` on the worker pool (odv.experiments.pool), the
    longest first; the function returned waits for them and returns what :func:`run_all`
    does."""
    from odv.experiments.stability import DEFAULT_CRITERION

    duration, delays, masses = study_grid(quick)
    light = tuple(m for m in masses if m < 15.0)
    fid_rows = submit_passivity_fidelity()
    fidelity = submit_fidelity(delays, light, duration)
    jobs = {"mass_and_delay": mass_delay_jobs(delays, masses, duration),
            "filter_and_gains": conditions_grid_jobs(quick, duration),
            "sensitivity": sensitivity_jobs(duration, _mechanisms(quick))}
    every = [j for js in jobs.values() for j in js]
    runs = {k: submit_jobs(js) for k, js in jobs.items()}
    po = submit_jobs(passivity_jobs(every))

    def finish() -> dict[str, Any]:
        rows = {k: p.get() for k, p in runs.items()}
        po_rows = without_reasons(po.get(), [r for rs in rows.values() for r in rs])
        return {"fidelity": fidelity(), "criterion": dataclasses.asdict(DEFAULT_CRITERION),
                "duration_s": duration, **rows, "passivity": po_rows,
                "passivity_fidelity": fid_rows.get(), "inertia": inertia_ratios()}

    return finish


def run_all(quick: bool = False) -> dict[str, Any]:
    """Every study of this module (``quick``: short runs, small grids), with the criterion."""
    return start(quick)()


def _cell(r: dict[str, Any]) -> str:
    if r["stable"]:
        return "stable" + (f" (safe stop at {r['safe_stop_s']:.2f} s)" if r["safe_stop_s"]
                           else "")
    if not r["bounded"]:
        t = r["divergence_time_s"]
        return f"diverged at {t:.2f} s" if t is not None else "diverged"
    return f"{'growing' if r.get('growing') else 'limit cycle'} from {r['onset_s']:.1f} s"


def _pair(rows: list[dict[str, Any]], **key: Any) -> tuple[str, str]:
    """(easy, DOB) cells of the rows matching ``key``."""
    cells = {}
    for r in rows:
        if all(r.get(k) == v for k, v in key.items()):
            cells[r["estimator"]] = _cell(r)
    return cells.get("easy", "-"), cells.get("dob", "-")


def onset(rows: list[dict[str, Any]], method: str, dt_ms: float = 2.0) -> str:
    """Per virtual mass, the smallest sensor delay at which ``method`` was unstable."""
    parts = []
    for m_d in sorted({r["virtual_mass_kg"] for r in rows}, reverse=True):
        ds = sorted(r["delay_samples"] for r in rows if r["estimator"] == method
                    and r["virtual_mass_kg"] == m_d and not r["stable"])
        parts.append(f"m_d = {m_d:g} kg: " + (f"from {ds[0] * dt_ms:g} ms" if ds else "never"))
    return "; ".join(parts)


def paper_pattern(rows: list[dict[str, Any]]) -> list[str]:
    """The sensitivity cases where the easy implementation is unstable and the DOB stable."""
    out = []
    for r in rows:
        if r["estimator"] != "easy" or r["stable"]:
            continue
        dob = [d for d in rows if d["estimator"] == "dob" and d["mechanism"] == r["mechanism"]
               and d["level"] == r["level"]]
        if dob and dob[0]["stable"]:
            out.append(f"{r['mechanism']} {r['unit']} = {r['level']:g}")
    return out


def _growth_margin(study: dict[str, Any], crit: Any) -> str:
    """The stable runs' largest growth of the hand's deviation from the ideal object, against
    the criterion's threshold (a sentence)."""
    rows = [r for k in ("mass_and_delay", "filter_and_gains", "sensitivity")
            for r in study[k] if r["stable"]]
    rates = [r["growth_rate_per_s"] for r in rows
             if np.isfinite(r.get("growth_rate_per_s", np.nan))]
    if study["duration_s"] < crit.min_length_s:
        return (f"These runs are too short for the growth test (it needs "
                f"{crit.min_length_s:g} s).")
    top = f"{max(rates):.2f} /s" if rates else "none above the floors"
    return (f"Of the {len(rows)} stable runs, the fastest sustained growth of the hand's "
            f"deviation from the ideal object is {top}; the threshold is "
            f"{crit.growth_rate:g} /s.")


def study_markdown(study: dict[str, Any]) -> str:
    """The report's section on the E1 stability studies."""
    from odv.experiments.stability import StabilityCriterion, criterion_text

    crit = StabilityCriterion(**study["criterion"])
    inertia = study["inertia"]
    dur = study["duration_s"]
    lines = [
        "## When does the easy estimate go unstable? (E1 conditions)",
        "",
        f"**Verdict criterion.** {criterion_text(crit)} Every run below lasts {dur:g} s "
        f"(window {crit.window_s:g} s, {crit.sustain_windows} windows = {crit.sustain_s:g} s "
        "for a sustained oscillation; `odv.experiments.stability.verdict`). "
        + _growth_margin(study, crit),
        "",
        "**Inertia ratio in the rendered directions.** Table III's m_d/m = 15/1.12 = 13 holds "
        "for translation only. The generalised eigenvalues of the rod's and the virtual "
        "object's inertia about G in the directions the planar robot renders (v along Y_G and "
        "Z_G, w about X_G) are " + ", ".join(f"{x:.3f}" for x in inertia["ratios"])
        + " (rod over virtual); with the operator's hand (its mass at H) "
        + ", ".join(f"{x:.3f}" for x in inertia["ratios_with_hand"])
        + f". The largest, {inertia['largest']:.2f} ({inertia['largest_with_hand']:.2f} with "
        "the hand), is the direction that couples sway along Y_G with yaw about X_G (the rod's "
        "centre of mass lies 0.23 m from G along Z_G, the disc's at G). In the easy "
        "implementation the rendered loop closes through the real object's inertia over the "
        "virtual one: with Q T the loop's gain, |Q T| <= that ratio < 1 in every direction, "
        "and a pure delay changes only the phase, not the gain, so on a rigid testbed no "
        "sensor delay can destabilise it. Instability needs the ratio above 1 (a lighter "
        "virtual object) or a mechanism outside the rigid, delayed model.",
        "",
        "Virtual mass scaled with its inertia, stiffness and damping (every natural frequency "
        "and damping ratio as in Table III); the real rod is 1.12 kg. Sensor delay in control "
        "periods (2 ms) on top of the model's own sampling.",
        "",
        "| m_d [kg] | m_d/m (translation) | delay | easy | DOB |",
        "|---|---|---|---|---|",
    ]
    rows = study["mass_and_delay"]
    for m_d in sorted({r["virtual_mass_kg"] for r in rows}, reverse=True):
        for d in sorted({r["delay_samples"] for r in rows}):
            easy, dob = _pair(rows, virtual_mass_kg=m_d, delay_samples=d)
            lines.append(f"| {m_d:g} | {m_d / 1.12:.2f} | {d} | {easy} | {dob} |")
    rows = study["filter_and_gains"]
    lines += ["", "E1 as in Table III (m_d = 15 kg), other Q and controller bandwidths, at "
              "several sensor delays:", "",
              "| delay | Q natural frequency [Hz] | controller bandwidth [Hz] | easy | DOB |",
              "|---|---|---|---|---|"]
    for d in sorted({r["delay_samples"] for r in rows}):
        for q in sorted({r["q_hz"] for r in rows}):
            for b in sorted({r["bandwidth_hz"] for r in rows}):
                easy, dob = _pair(rows, delay_samples=d, q_hz=q, bandwidth_hz=b)
                lines.append(f"| {d} | {q:g} | {b:g} | {easy} | {dob} |")
    rows = study["sensitivity"]
    pattern = paper_pattern(rows)
    lines += [
        "", "### Testbed fidelity: which mechanism makes the easy implementation unstable?", "",
        "E1 as in Table III (realistic sensor, one sample of delay), one testbed option at a "
        "time (`[testbed]`, `sensor.lowpass_hz`, `operator.co_contraction`; all off by "
        "default, docs/testbed_model.md):", "",
        "| mechanism | parameter | easy | DOB |", "|---|---|---|---|"]
    for mech in dict.fromkeys(r["mechanism"] for r in rows):
        for level in dict.fromkeys(r["level"] for r in rows if r["mechanism"] == mech):
            easy, dob = _pair(rows, mechanism=mech, level=level)
            unit = next(r["unit"] for r in rows if r["mechanism"] == mech)
            lines.append(f"| {mech} | {unit} = {level:g} | {easy} | {dob} |")
    lines += ["", "**Verdict:** " + (
        "the paper's pattern (easy unstable, DOB stable) appears with: " + "; ".join(pattern)
        + "." if pattern else
        "no mechanism tried makes the easy implementation unstable while the DOB stays "
        "stable: the paper's instability is not reproduced by any of them. Where a "
        "mechanism destabilises the loop, it destabilises both estimators (the table above)."),
        ""]
    lines += _passivity_markdown(study)
    return "\n".join(lines) + "\n" + fidelity_markdown(study["fidelity"], study["mass_and_delay"])


def _passivity_markdown(study: dict[str, Any]) -> list[str]:
    everything = study["passivity"]
    po = [r for r in everything if r["without"]]
    calm = [r for r in everything if not r["without"]]
    ok = [passivity_accepted(r) for r in po]
    stopped = [r for r in calm if r["safe_stop_s"] is not None]
    acted = [r for r in calm if r["po_detection_s"] is not None]
    lines = [
        "### The passivity observer and controller at the hand port", "",
        "Every case above again with `passivity.enabled = true` (docs/passivity.md; one "
        "configuration for all). Of the unstable ones, "
        f"{sum(ok)} of {len(po)} are accepted: bounded (through the "
        f"{HOLD_S:g} s the run goes on holding after a safe stop) and not oscillating, or a "
        "safe stop within 100 ms of the observer's first detection. Of the "
        f"{len(calm)} stable ones, the observer acted in {len(acted)} and stopped "
        f"{len(stopped)}" + (": " + "; ".join(case_label(r) + f" {r['estimator']}"
                                              for r in stopped) if stopped else "") + ".",
        "",
        "| study | case | estimator | without | with the passivity observer | first detection "
        "| stop - detection [ms] | joint speed late in the hold [rad/s] |",
        "|---|---|---|---|---|---|---|---|"]
    for r, good in zip(po, ok, strict=True):
        det = f"{r['po_detection_s']:.3f} s" if r["po_detection_s"] is not None else "none"
        gap = (f"{1e3 * (r['safe_stop_s'] - r['po_detection_s']):.0f}"
               if r["safe_stop_s"] is not None and r["po_detection_s"] is not None else "-")
        hold = (f"{r['hold_max_joint_speed']:.2f}" if r.get("hold_max_joint_speed") is not None
                else "-")
        lines.append(f"| {r['study']} | {case_label(r)} | {r['estimator']} | {r['without']} | "
                     f"{_cell(r)}{'' if good else ' (not accepted)'} | {det} | {gap} | "
                     f"{hold} |")
    fid = study["passivity_fidelity"]
    lines += ["", "Rendering fidelity of the stable runs (hand-path nRMS against the ideal "
              "object), passivity observer off and on:", "",
              "| scenario | off | on | change | observer acted |", "|---|---|---|---|---|"]
    for name in dict.fromkeys(r["scenario"] for r in fid):
        off = next(r for r in fid if r["scenario"] == name and not r["passivity"])
        on = next(r for r in fid if r["scenario"] == name and r["passivity"])
        change = on["hand_path_nrms"] / off["hand_path_nrms"] - 1.0
        lines.append(f"| {name} | {off['hand_path_nrms']:.4f} | {on['hand_path_nrms']:.4f} | "
                     f"{100 * change:+.2f} % | "
                     f"{'no' if on['po_detection_s'] is None else 'yes'} |")
    return lines + [""]


def case_label(r: dict[str, Any]) -> str:
    """A study row's (or job's) case in words, as report.md names it: "m_d = 1 kg, delay
    20", "delay 5, Q 10 Hz, bandwidth 15 Hz" or "<mechanism>, <unit> = <level>"."""
    if r["study"] == "mass_delay":
        return f"m_d = {r['virtual_mass_kg']:g} kg, delay {r['delay_samples']}"
    if r["study"] == "conditions":
        return (f"delay {r['delay_samples']}, Q {r['q_hz']:g} Hz, bandwidth "
                f"{r['bandwidth_hz']:g} Hz")
    return f"{r['mechanism']}, {r['unit']} = {r['level']:g}"


#: E1's fidelity: what limits it (label -> overrides); the realistic sensor unless "ideal"
FIDELITY_VARIANTS: dict[str, tuple[str, ...]] = {
    "Table III (Q 10 Hz, ζ 1.2; controller 15 Hz)": (),
    "ideal sensor": ("sensor.delay_samples=0", "sensor.noise_std=[0, 0, 0, 0, 0, 0]",
                     "sensor.bias=[0, 0, 0, 0, 0, 0]", "sensor.resolution=[0, 0, 0, 0, 0, 0]",
                     "encoders.counts_per_rev=0"),
    "controller 30 Hz": ("controller.bandwidth_hz=30",),
    "Q 20 Hz": (f"observer.q_omega_n={2 * np.pi * 20}",),
    "Q 40 Hz": (f"observer.q_omega_n={2 * np.pi * 40}",),
    "Q 10 Hz, ζ 0.7": ("observer.q_zeta=0.7",),
}
#: the variant proposed for E1's fidelity, whose stability margin the study checks
FIDELITY_CANDIDATE = "Q 10 Hz, ζ 0.7"


def _fidelity_variant(label: str, sets: tuple[str, ...], duration: float) -> dict[str, Any]:
    from odv.experiments.metrics import compute_metrics

    sc = load_scenario("E1", [*sets, f"run.duration={duration}"])
    res = run_scenario(sc)
    v = verdict(res)
    m = compute_metrics(res, simulate_ideal(sc), v)
    return {"variant": label, "sets": list(sets), "stable": v.stable,
            "hand_path_nrms": m["fidelity"]["hand_path_nrms"],
            "hand_path_rms_mm": 1e3 * m["fidelity"]["hand_path_rms_m"],
            "tracking_rms_mm": 1e3 * m["tracking"]["position_rms_m"],
            "fz_nrms_raw": m["estimate"]["fz"]["nrms_raw"]}


def fidelity_study(delays, masses, duration: float = DURATION) -> dict[str, Any]:
    """E1's hand-path fidelity for each of FIDELITY_VARIANTS, and the mass-and-delay study
    again with FIDELITY_CANDIDATE (its stability margin against Table III's)."""
    return submit_fidelity(delays, masses, duration)()


def submit_fidelity(delays, masses, duration: float = DURATION
                    ) -> Callable[[], dict[str, Any]]:
    """:func:`fidelity_study` queued on the worker pool: the function returned waits."""
    rows = submit(_fidelity_variant, [(k, v, duration) for k, v in FIDELITY_VARIANTS.items()])
    extra = list(FIDELITY_VARIANTS[FIDELITY_CANDIDATE])
    jobs = [{"study": "fidelity_margin", "virtual_mass_kg": m_d, "delay_samples": d,
             "estimator": e, "duration": duration,
             "sets": [f"sensor.delay_samples={d}", _method(e), *extra]}
            for m_d in masses for d in delays for e in ESTIMATORS]
    margin = submit_jobs(jobs)
    return lambda: {"variants": rows.get(), "candidate": FIDELITY_CANDIDATE,
                    "margin": margin.get()}


def fidelity_markdown(fid: dict[str, Any], baseline: list[dict[str, Any]]) -> str:
    """The report's section on E1's fidelity: what limits it, and the candidate's margin."""
    rows = fid["variants"]
    lines = [
        "## E1's rendering fidelity: what limits it", "",
        "The operator's hand path on the robot against the same operator on the ideal "
        "virtual object (hand-path nRMS; target 5 %: a person notices about 10 % in mass), "
        "E1 with one change at a time:", "",
        "| variant | hand-path nRMS | hand-path RMS [mm] | E tracking RMS [mm] | f_z nRMS | "
        "stable |", "|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['variant']} | {100 * r['hand_path_nrms']:.1f} % | "
                     f"{r['hand_path_rms_mm']:.2f} | {r['tracking_rms_mm']:.3f} | "
                     f"{r['fz_nrms_raw']:.3f} | {r['stable']} |")
    base = rows[0]
    best = min(rows, key=lambda r: r["hand_path_nrms"])
    lines += ["", f"What limits E1 is the Q filter's lag, not the controller or the sensor: "
              f"the controller's bandwidth moves E's tracking error but not the fidelity, an "
              f"ideal sensor gains little, and a faster or less damped Q gains most (down "
              f"to {100 * best['hand_path_nrms']:.1f} % with {best['variant']}). The metric "
              "compares motions of about "
              f"{base['hand_path_rms_mm'] / base['hand_path_nrms']:.0f} mm RMS excursion, so "
              "1 % is a fraction of a millimetre.", ""]
    cand = fid["candidate"]
    margin = fid["margin"]
    lines += [f"Stability margin of **{cand}** (same Q bandwidth, less lag) against Table "
              "III's, the mass-and-delay study again: the smallest unstable delay (periods)",
              "", "| m_d [kg] | estimator | Table III | " + cand + " |", "|---|---|---|---|"]
    worse = False
    for m_d in sorted({r["virtual_mass_kg"] for r in margin}, reverse=True):
        for e in ESTIMATORS:
            def first(rs: list[dict[str, Any]], m_d: float = m_d, e: str = e) -> float:
                ds = [r["delay_samples"] for r in rs if r["virtual_mass_kg"] == m_d
                      and r["estimator"] == e and not r["stable"]]
                return min(ds) if ds else float("inf")
            a, b = first(baseline), first(margin)
            worse |= b < a
            lines.append(f"| {m_d:g} | {e} | {'never' if a == float('inf') else a} | "
                         f"{'never' if b == float('inf') else b} |")
    c = next(r for r in rows if r["variant"] == cand)
    lines += ["", f"**Verdict:** {cand} renders E1 at {100 * c['hand_path_nrms']:.1f} % "
              f"(Table III: {100 * base['hand_path_nrms']:.1f} %), "
              + ("and loses no stability margin in the study." if not worse else
                 "but it loses stability margin in the study (above): the 5 % target and "
                 "the margin cannot both be met by the filter alone.") + " odv keeps Table "
              "III's Q in E1 (the paper's parameters); set `observer.q_zeta` to use it.", ""]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    """``python -m odv.experiments.e1_study [--quick] [--out FILE.json]``: the passivity
    study alone (its section of report.md on stdout, the rows in FILE.json)."""
    import argparse
    import json
    import sys

    ap = argparse.ArgumentParser(prog="python -m odv.experiments.e1_study",
                                 description="the passivity study of odv reproduce, alone")
    ap.add_argument("--quick", action="store_true", help="short runs, small grids")
    ap.add_argument("--out", default=None, metavar="FILE.json", help="also write the rows")
    args = ap.parse_args(argv)
    study = passivity_only(args.quick)
    if args.out:
        from odv.config import write_atomic

        write_atomic(args.out, json.dumps(study, indent=1, default=str))
    sys.stdout.write("\n".join(_passivity_markdown(study)) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
