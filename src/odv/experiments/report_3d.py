"""The method on 6- and 7-joint arms in 3-D: the runs, the figures and the report's section.

For each 3-D scenario (E1_3D, E2_3D, E3_lift, E4_beam) the closed loop runs with the DOB and
with the easy estimate (realistic sensor), and with the DOB and a bias-free sensor (to separate
what the sensor's residual bias contributes to the estimate's error). More cases show what
limits E1_3D's fidelity (Table III's Q against the 25 Hz chosen by the study of
odv.experiments.bandwidth_study, which runs here too) and the design choices of E4: the
paper's 15 Hz controller bandwidth, and the paper's ZYZ law pushed through its singular set.
E3_lift against E5_position sweeps the virtual box's mass through both interfaces.
Every run is written as ``arms_3d/<label>/`` (log.csv, metrics.json), each scenario's figure
as ``arms_3d/<scenario>.png``, the table rows as ``arms_3d.json``; :func:`markdown` is the
report's section.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from odv.config import write_atomic
from odv.experiments.figures import hand_traces
from odv.experiments.outputs import to_json, write_run
from odv.experiments.position_interface import box_overrides, comparison_row
from odv.experiments.runner import run_scenario, simulate_ideal
from odv.experiments.scenario import load_scenario
from odv.experiments.stability import verdict

SCENARIOS = ("E1_3D", "E2_3D", "E3_lift", "E4_beam")
#: the scenarios of the observer-bandwidth study (odv.experiments.bandwidth_study)
BANDWIDTH_SCENARIOS = ("E1_3D", "E2_3D", "E3_lift")
#: the scenarios of which odv reproduce shows a clip (videos/<name>.mp4)
VIDEO_SCENARIOS = ("E1_3D", "E2_3D", "E3_lift", "E4_beam", "E5_position")
DAMPED_WRIST = 0.1  #: N m s/rad: the operator's wrist damping of a case (twice the default)
NO_BIAS = ["sensor.bias=[0, 0, 0, 0, 0, 0]"]
#: Table III's Q bandwidth (10 Hz), for the cases that show what it does on the arms
Q_TABLE_III = ["observer.q_omega_n=62.83185307179586"]
#: (label, scenario, estimator, overrides, what the case shows)
CASES = (
    *[(f"{s}_{m}", s, m, [], "") for s in SCENARIOS for m in ("dob", "easy")],
    *[(f"{s}_dob_nobias", s, "dob", NO_BIAS, "bias-free sensor") for s in SCENARIOS],
    ("E1_3D_dob_Q10Hz", "E1_3D", "dob", Q_TABLE_III, "Table III's Q (10 Hz)"),
    ("E3_lift_dob_Q10Hz", "E3_lift", "dob", Q_TABLE_III, "Table III's Q (10 Hz)"),
    ("E4_beam_dob_15Hz", "E4_beam", "dob", ["controller.bandwidth_hz=15"],
     "the paper's 15 Hz bandwidth"),
    ("E4_beam_easy_15Hz", "E4_beam", "easy", ["controller.bandwidth_hz=15"],
     "the paper's 15 Hz bandwidth"),
    ("E4_beam_dob_zyz", "E4_beam", "dob", ['virtual_object.orientation_law="euler_zyz"'],
     "the paper's ZYZ law"),
    ("E3_lift_dob_4kg", "E3_lift", "dob", [*box_overrides(4.0), *Q_TABLE_III],
     "a 4 kg virtual box, Table III's Q"),
    ("E3_lift_dob_4kg_wrist", "E3_lift", "dob",
     [*box_overrides(4.0), *Q_TABLE_III, f"operator.wrist_damping={DAMPED_WRIST}"],
     f"a 4 kg virtual box, Table III's Q, wrist damping {DAMPED_WRIST} N m s/rad"),
)
_TRACE_EVERY = 10  #: every 10th logged sample goes back for the figures


def _case(label: str, name: str, method: str, overrides: list[str], duration: float | None,
          out: Path, clip: tuple | None = None) -> dict:
    """One closed-loop run and its ideal-object run: the row, and traces for the figure;
    ``clip``: (path, seconds) of a video of the run's start."""
    sets = [*overrides, f'observer.method="{method}"']
    if duration is not None:
        sets.append(f"run.duration={duration}")
    sc = load_scenario(name, sets)
    res = run_scenario(sc)
    if clip is not None:
        from odv.experiments.video import write_video

        write_video(res, clip[0], max_seconds=clip[1])
    ideal, ideal_vim = _ideal(sc)
    v = verdict(res)
    m = write_run(out / label, res, ideal, figures=False, stability=v)
    run, ide = hand_traces(res, ideal, _TRACE_EVERY)
    trace = {"run": run, "ideal": ide}
    fid, est = m.get("fidelity", {}), m["estimate_norm"]
    row = {
        "label": label, "scenario": name, "robot": sc.robot.model, "estimator": method,
        "case": next(c[4] for c in CASES if c[0] == label), "stable": v.stable,
        "verdict": v.reason or "bounded, not oscillating", "run_length_s": v.run_length_s,
        "mujoco_warnings": m["stability"]["mujoco_warnings"],
        "saturated_periods": res.controller_counters["saturation_count"],
        "force_nrms_vs_filtered": est["force"]["nrms_vs_filtered"],
        "force_rms_truth_N": est["force"]["rms_truth"],
        "moment_nrms_vs_filtered": est["torque"]["nrms_vs_filtered"],
        "moment_rms_truth_Nm": est["torque"]["rms_truth"],
        "hand_path_nrms": fid.get("hand_path_nrms"),
        "hand_excursion_rms_m": fid.get("ideal_hand_excursion_rms_m"),
        "orientation_nrms": fid.get("orientation_nrms"),
        "orientation_rms_rad": fid.get("orientation_rms_rad"),
        "orientation_excursion_rms_rad": fid.get("ideal_orientation_excursion_rms_rad"),
        "tracking_rms_mm": m["tracking"]["position_rms_m"] * 1e3,
        "peak_torque_Nm": m["torque"]["peak_abs_Nm"],
        "ideal_vim_singular_steps": ideal_vim,
    }
    return {"row": row, "trace": trace}


def _q_hz(name: str) -> float:
    """The scenario's Q bandwidth (Hz)."""
    return float(np.ravel(load_scenario(name).observer.q_omega_n)[-1]) / (2.0 * np.pi)


def inertia_ratio(name: str) -> float:
    """The smallest ratio of the virtual object's to the real object's inertia over all
    directions of motion about G: the least generalised eigenvalue of the two 6x6 spatial
    inertias (about G, in G's axes). Below 1 the virtual object is lighter than the real one
    in some direction (a translation of G coupled with a turn, for a real object whose centre
    of gravity is off G)."""
    import scipy.linalg

    def tensor(x) -> np.ndarray:  # validated by the scenario: 3 moments or a 3x3 tensor
        a = np.asarray(x, dtype=float)
        return np.diag(a) if a.ndim == 1 else a

    sc = load_scenario(name)
    ob, vo = sc.object, sc.virtual_object
    R_GE = np.asarray(ob.R_EG).T
    R_GB = R_GE @ np.asarray(ob.R_EB)
    c = R_GE @ (np.asarray(ob.p_EB_E) - np.asarray(ob.p_EG_E))  # B from G, in G
    C = np.array([[0.0, -c[2], c[1]], [c[2], 0.0, -c[0]], [-c[1], c[0], 0.0]])
    if ob.mass is None:
        raise ValueError(f"{name}: its [object] gives no mass (the model file's object)")
    m = float(ob.mass)
    I_G = R_GB @ tensor(ob.inertia_B) @ R_GB.T - m * C @ C
    real = np.block([[m * np.eye(3), -m * C], [m * C, I_G]])
    virtual = np.block([[vo.mass * np.eye(3), np.zeros((3, 3))],
                        [np.zeros((3, 3)), tensor(vo.inertia_G)]])
    return float(scipy.linalg.eigh(virtual, real, eigvals_only=True)[0])


def yaw_lag_damping(name: str, overrides: list[str] | None = None
                    ) -> tuple[float, float, float]:
    """The damping (N m s/rad) the Q filter's lag takes from the virtual object's yaw about
    Z_O on the operator's wrist, against the damping the wrist has. A free virtual inertia
    I_v driven by the lagged estimate Q(s) n renders I_v s / Q(s) = I_v s (1 + 2 zeta s /
    omega_n + ...): at the mode's frequency Omega (the wrist and the grip's torsion in
    series on the hand's and the virtual inertia) a damping of -2 zeta I_v Omega^2 /
    omega_n. Returns (that damping's size, the wrist's damping, the mode's frequency in
    Hz)."""
    sc = load_scenario(name, overrides or [])
    op, ob, vo = sc.operator, sc.observer, sc.virtual_object
    c = op.co_contraction
    k = c * op.wrist_stiffness * op.grip_torsional_stiffness / (
        c * op.wrist_stiffness + op.grip_torsional_stiffness)
    i_v = float(np.asarray(vo.inertia_G, dtype=float).reshape(-1)[-1])  # about Z_G = Z_O
    omega2 = k / (op.hand_inertia + i_v)
    wn, zeta = float(np.ravel(ob.q_omega_n)[-1]), float(np.ravel(ob.q_zeta)[-1])
    return (2.0 * zeta * i_v * omega2 / wn, float(np.sqrt(c) * op.wrist_damping),
            float(np.sqrt(omega2) / (2.0 * np.pi)))


def _ideal(sc):
    """The ideal-object run, and how many of its virtual model's steps met the ZYZ law's
    singular set."""
    from odv.virtual import model as vm

    made: list = []
    init = vm.VirtualModel.__init__

    def spy(self, *a, **k):  # the ideal run builds one VirtualModel: count its steps
        init(self, *a, **k)
        made.append(self)

    vm.VirtualModel.__init__ = spy  # type: ignore[method-assign]
    try:
        ideal = simulate_ideal(sc)
    finally:
        vm.VirtualModel.__init__ = init  # type: ignore[method-assign]
    return ideal, int(made[-1].singular_count) if made else 0


def clip_paths(out: Path) -> list[Path]:
    """Where :func:`start` writes the scenarios' clips (``clip_seconds`` given)."""
    return [out / "videos" / f"{n}.mp4" for n in VIDEO_SCENARIOS]


def start(out: Path, quick: bool = False, clip_seconds: float | None = None
          ) -> Callable[[], dict]:
    """Queue every run of :func:`study` on the worker pool (odv.experiments.pool), the
    longest first; the function returned waits for them, writes the figures and
    arms_3d.json and returns what :func:`study` does. ``clip_seconds``: also a clip of
    that many seconds of each of ``VIDEO_SCENARIOS`` (:func:`clip_paths`), from the run of
    the table (the scenario as it is: DOB, realistic sensor)."""
    from odv.experiments import bandwidth_study
    from odv.experiments.pool import submit
    from odv.experiments.position_interface import E5_SWEEP, E5_SWEEP_MASSES, comparison_jobs

    d = out / "arms_3d"
    d.mkdir(parents=True, exist_ok=True)
    duration = 3.0 if quick else None
    clips = dict(zip(VIDEO_SCENARIOS, clip_paths(out), strict=True)) if clip_seconds else {}

    def clip(name: str) -> tuple | None:
        return (clips[name], clip_seconds) if name in clips else None

    cases = submit(_case, [(c[0], c[1], c[2], c[3], duration, d,
                            clip(c[1]) if c[0] == f"{c[1]}_dob" else None) for c in CASES])
    e5 = submit(comparison_row, [(*j, clip(j[0])) for j in comparison_jobs(duration)])
    q_study = {n: submit(bandwidth_study.run_point, bandwidth_study.points(
        n, (10.0, 25.0) if quick else bandwidth_study.Q_HZ, duration=duration))
        for n in (BANDWIDTH_SCENARIOS[:1] if quick else BANDWIDTH_SCENARIOS)}
    masses = (1.0, 4.0) if quick else E5_SWEEP_MASSES
    sweep = [submit(comparison_row, comparison_jobs(duration, masses, q, servo, names, dt))
             for q, servo, names, dt in E5_SWEEP]

    def finish() -> dict:
        results = cases.get()
        by_label = {r["row"]["label"]: r for r in results}
        for s in SCENARIOS:
            write_atomic(d / f"{s}.png", figure_png(s, by_label[f"{s}_dob"]["trace"],
                                                    by_label[f"{s}_easy"]["trace"]))
        found = {"cases": [r["row"] for r in results], "position_interface": e5.get(),
                 "q_study": {n: p.get() for n, p in q_study.items()},
                 "mass_sweep": [r for p in sweep for r in p.get()]}
        write_atomic(out / "arms_3d.json", to_json(found))
        return found

    return finish


def study(out: Path, quick: bool = False) -> dict:
    """Every case (in worker processes), the figures and arms_3d.json: the rows of the cases
    (``cases``), of E3 against E5 through the position interface (``position_interface``),
    of the observer-bandwidth study (``q_study``: rows by scenario) and of the virtual box's mass
    through both interfaces (``mass_sweep``). ``quick``: 3 s runs, smaller grids."""
    return start(out, quick)()


def figure_png(name: str, dob: dict, easy: dict) -> bytes:
    """The operator's hand on the rendered object (DOB, easy) against the same operator on
    the ideal virtual object (odv.experiments.figures.hand_paths_png)."""
    from odv.experiments.figures import hand_paths_png

    return hand_paths_png(f"{name}: the operator's hand on the rendered object and on the "
                          "ideal one", [("DOB", "-", dob["run"]), ("easy", ":", easy["run"])],
                          dob["ideal"])


def _pct(x) -> str:
    return "n/a" if x is None or not np.isfinite(x) else f"{100 * x:.1f} %"


def markdown(found: dict) -> str:
    """The report's section on the 6- and 7-joint arms (from :func:`study`)."""
    from odv.experiments import bandwidth_study
    from odv.experiments.position_interface import e5_markdown

    rows = found["cases"]
    by = {r["label"]: r for r in rows}
    lines = [
        "## The method on 6- and 7-joint arms in 3-D",
        "",
        "The 7-joint arm is odv's Panda/FR3-class model, the 6-joint arm its UR5e-class model "
        "(odv/robot/models/README.md: sources of every number); both torque-controlled at "
        "1 kHz, with the wrist F/T sensor at the flange and the object beyond it. The operator "
        "is a 6-DOF hand impedance in 3-D, and gravity acts on the real object. All six "
        "components are rendered. Realistic sensor (ATI Mini45 class: noise, quantisation, a "
        "residual bias of (0.1, -0.1, 0.2) N after taring, one sample of delay) unless stated. "
        "docs/arms_3d.md describes the scenarios.",
        "",
        "| scenario | robot | estimator | case | stable | force estimate nRMS vs Q-filtered "
        "truth | moment estimate nRMS | hand path vs ideal (of excursion) | orientation vs "
        "ideal | E tracking RMS [mm] | saturated periods | MuJoCo warnings |",
        "|" + "---|" * 12,
    ]
    for r in rows:
        ori = _pct(r["orientation_nrms"]) if (r["orientation_excursion_rms_rad"] or 0) > 0.01 \
            else f"{np.degrees(r['orientation_rms_rad'] or np.nan):.2f} deg (no turn)"
        lines.append(
            f"| {r['scenario']} | {r['robot']} | {r['estimator']} | {r['case'] or '-'} "
            f"| {'yes' if r['stable'] else 'no: ' + r['verdict']} "
            f"| {_pct(r['force_nrms_vs_filtered'])} (of {r['force_rms_truth_N']:.1f} N) "
            f"| {_pct(r['moment_nrms_vs_filtered'])} (of {r['moment_rms_truth_Nm']:.2f} N m) "
            f"| {_pct(r['hand_path_nrms'])} (of {1e3 * (r['hand_excursion_rms_m'] or 0):.0f} mm)"
            f" | {ori} | {r['tracking_rms_mm']:.2f} | {r['saturated_periods']} "
            f"| {r['mujoco_warnings']} |")
    lines += ["", *[f"![{s}](arms_3d/{s}.png)" for s in SCENARIOS], "",
              "*Each figure: H's path on the rendered object with the DOB (solid) and the easy "
              "estimate (dotted) against the same operator on the ideal virtual object (thick, "
              "pale).*", ""]
    lines += _findings(by)
    e5 = found["position_interface"]
    lines += [
        "### Through a joint-position interface (E5)",
        "",
        "E5_position drives the 6-joint arm as robots without torque control are driven: the "
        "virtual model's reference goes to the robot as joint targets through damped-least-"
        "squares differential inverse kinematics, and the robot's own stiff joint servo "
        "(simulated) follows them (docs/position_interface.md). Against E3_lift, the same "
        "box and virtual box through the torque interface:",
        "",
        e5_markdown(e5),
        "",
        "Admittance control renders a virtual mass only above a lower limit set by the stiff "
        "inner loop, the operator's hand and the loop's lags (Keemink et al. 2018): E3's "
        "1 kg box is below it here, and the loop through the operator's hand grows until the "
        f"run stops. The torque interface renders it at the scenarios' Q ({_q_hz('E3_lift'):g} "
        "Hz; at Table III's 10 Hz the box's tilt on the operator's wrist grows: "
        "docs/stability.md). The virtual box's mass (its inertia "
        "scaled with it, the operator's feedforward carrying its weight) through both "
        f"interfaces, at the scenarios' Q ({_q_hz('E3_lift'):g} Hz) and at 25 Hz, and through the "
        "position interface also with a 40 Hz joint servo and with a 2 ms control period "
        "(a UR's 500 Hz servo interface):",
        "",
        e5_markdown(found["mass_sweep"]),
        "",
        *_sweep_findings(found["mass_sweep"]),
        "### The observer's bandwidth on the arms",
        "",
        "Table III's Q is the paper's choice for its SCARA; on another robot the observer's "
        "bandwidth is a design choice, made by the criterion below each table. Each scenario "
        "(DOB, realistic sensor) for each Q bandwidth, nominal and in the margin cases "
        "(stable, with the hand path against the ideal object's in brackets); the estimate's "
        "nRMS is the nominal run's. E1_3D runs at the bandwidth its study chooses; E2_3D's "
        "study keeps Table III's; E3_lift (and E5_position, its box) run at the bandwidth "
        "their study chooses once the case no Q meets is left out: with 5 samples of sensor "
        "delay the DOB loop of a virtual box a quarter of the real one diverges at every Q, "
        "a limit of so light a virtual box that no choice of Q moves.",
        "",
        *[f"**{n}**\n\n" + bandwidth_study.markdown(rows, n)
          for n, rows in found["q_study"].items()],
    ]
    return "\n".join(lines) + "\n"


def _sweep_findings(rows: list[dict]) -> list[str]:
    """The virtual boxes each interface renders stably, at each condition of the sweep."""
    def condition(r: dict) -> tuple:
        return r["q_hz"], r["interface"], r["servo_hz"], r["period_ms"]

    out = []
    for c in dict.fromkeys(condition(r) for r in rows):
        q, iface, servo, period = c
        at = sorted((r for r in rows if condition(r) == c), key=lambda r: r["virtual_mass_kg"])
        ok = ", ".join(f"{r['virtual_mass_kg']:g}" for r in at if r["stable"]) or "none"
        tried = ", ".join(f"{r['virtual_mass_kg']:g}" for r in at)
        how = "torque interface" if iface == "torque" else \
            f"position interface with a {servo:g} Hz joint servo"
        out.append(f"- Q at {q:.0f} Hz, {how}, {period:g} ms period: stable with {ok} of "
                   f"{tried} kg.")
    return [*out, ""]


def _findings(by: dict) -> list[str]:
    """What the table says, with its numbers."""
    def f(label: str, key: str) -> str:
        return _pct(by[label][key])

    out = ["**What the table shows.**", ""]
    out.append(
        f"- *Estimate.* With the realistic sensor the force estimate is within "
        f"{f('E2_3D_dob', 'force_nrms_vs_filtered')} (E2_3D), "
        f"{f('E1_3D_dob', 'force_nrms_vs_filtered')} (E1_3D), "
        f"{f('E3_lift_dob', 'force_nrms_vs_filtered')} (E3_lift) and "
        f"{f('E4_beam_dob', 'force_nrms_vs_filtered')} (E4_beam) of the Q-filtered truth; "
        f"with a bias-free sensor {f('E2_3D_dob_nobias', 'force_nrms_vs_filtered')}, "
        f"{f('E1_3D_dob_nobias', 'force_nrms_vs_filtered')}, "
        f"{f('E3_lift_dob_nobias', 'force_nrms_vs_filtered')} and "
        f"{f('E4_beam_dob_nobias', 'force_nrms_vs_filtered')}. The 3 % target is met where "
        "the operator's force is large against the sensor's residual bias (0.25 N); "
        "elsewhere that bias, not the observer, is what is left: no observer removes a "
        "constant offset it cannot tell from the operator's push.")
    out.append(
        f"- *Fidelity.* The operator's hand path is "
        f"{f('E2_3D_dob', 'hand_path_nrms')} (E2_3D), {f('E3_lift_dob', 'hand_path_nrms')} "
        f"(E3_lift), {f('E4_beam_dob', 'hand_path_nrms')} (E4_beam) and "
        f"{f('E1_3D_dob', 'hand_path_nrms')} (E1_3D) of its excursion off the ideal object's "
        "(target 5 %). E1_3D's Q runs at 25 Hz, chosen by the study below; with Table III's "
        f"10 Hz (the paper's choice for its SCARA) it is {f('E1_3D_dob_Q10Hz', 'hand_path_nrms')}"
        f": the Q filter's lag is what limits it. E3_lift's Q runs at {_q_hz('E3_lift'):g} Hz, "
        "chosen by the same study; with Table III's 10 Hz: "
        + ("stable" if by["E3_lift_dob_Q10Hz"]["stable"] else by["E3_lift_dob_Q10Hz"]["verdict"])
        + ".")
    out.append(
        f"- *DOB and easy.* The easy estimate ignores the object's inertia: its force error is "
        f"{f('E1_3D_easy', 'force_nrms_vs_filtered')} in E1_3D, "
        f"{f('E2_3D_easy', 'force_nrms_vs_filtered')} in E2_3D, "
        f"{f('E3_lift_easy', 'force_nrms_vs_filtered')} in E3_lift (the 4 kg box's inertia "
        f"in the lift) and {f('E4_beam_easy', 'force_nrms_vs_filtered')} in E4_beam.")
    d15, e15 = by["E4_beam_dob_15Hz"], by["E4_beam_easy_15Hz"]
    out.append(
        f"- *E4 at the paper's 15 Hz.* DOB: {'stable' if d15['stable'] else d15['verdict']}, "
        f"{d15['saturated_periods']} periods with a wrist torque at its 12 N m limit; easy: "
        f"{'stable' if e15['stable'] else e15['verdict']}, {e15['saturated_periods']} "
        "saturated periods. The beam's 1 kg sits 0.4 m from the pivot the virtual object turns "
        "about, so in the direction that couples the pivot's translation with the beam's turn "
        f"the virtual object has {inertia_ratio('E4_beam'):.2f} times the real one's inertia "
        "(the least generalised eigenvalue of the two spatial inertias about G), where the "
        "sampled DOB loop has little margin. E4 runs at 10 Hz.")
    b1, d, _ = yaw_lag_damping("E3_lift", Q_TABLE_III)
    b4, _, f4 = yaw_lag_damping("E3_lift", [*box_overrides(4.0), *Q_TABLE_III])
    b4q, _, _ = yaw_lag_damping("E3_lift", [*box_overrides(4.0), "observer.q_omega_n=157.08"])
    w4, w4d = by["E3_lift_dob_4kg"], by["E3_lift_dob_4kg_wrist"]
    out.append(
        "- *E3 with a 4 kg virtual box* (the real box's own mass and inertia) and Table "
        "III's Q: "
        f"{'stable' if w4['stable'] else w4['verdict']}. The box turns about the vertical on "
        f"the operator's wrist (3 N m/rad through the grip), a mode at {f4:.1f} Hz damped by "
        f"the wrist alone ({d:.2f} N m s/rad). The Q filter's lag takes about "
        f"{b4:.3f} N m s/rad of damping from a free virtual inertia of 0.015 kg m^2 there "
        f"(2 zeta I_v Omega^2 / omega_n; {b1:.3f} for the 1 kg box, {b4q:.3f} with Q at "
        "25 Hz): more than the wrist has, so the turn grows. With the wrist's damping at "
        f"{DAMPED_WRIST} N m s/rad: {'stable' if w4d['stable'] else w4d['verdict']}; with Q "
        "at 25 Hz see the sweep below. Nothing in the code is wrong: a virtual object equal "
        "to the real one removes the model's error, not the filter's lag.")
    z = by["E4_beam_dob_zyz"]
    out.append(
        f"- *E4 with the paper's ZYZ law.* The ideal virtual beam's law met its singular set in "
        f"{z['ideal_vim_singular_steps']} steps (the quaternion law: "
        f"{by['E4_beam_dob']['ideal_vim_singular_steps']}); the operator's hand then ends "
        f"{_pct(z['orientation_nrms'])} of its turn off the ideal object's, against "
        f"{f('E4_beam_dob', 'orientation_nrms')} with the quaternion law.")
    return [*out, ""]
