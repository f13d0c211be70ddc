"""The method on 6- and 7-joint arms in 3-D: the runs, the figures and the report's section.

For each 3-D scenario (E1_3D, E2_3D, E3_lift, E4_beam) the closed loop runs with the DOB and
with the easy estimate (realistic sensor), and with the DOB and a bias-free sensor (to separate
what the sensor's residual bias contributes to the estimate's error). More cases show what
limits E1_3D's fidelity (Q at 30 Hz) and the design choices of E4: the paper's 15 Hz
controller bandwidth, and the paper's ZYZ orientation law pushed through its singular set.
Every run is written as ``arms_3d/<label>/`` (log.csv, metrics.json), each scenario's figure
as ``arms_3d/<scenario>.png``, the table rows as ``arms_3d.json``; :func:`markdown` is the
report's section.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from odv.config import write_atomic
from odv.experiments.metrics import quat_angle
from odv.experiments.outputs import to_json, write_run
from odv.experiments.runner import run_scenario, simulate_ideal
from odv.experiments.scenario import load_scenario
from odv.experiments.stability import verdict

SCENARIOS = ("E1_3D", "E2_3D", "E3_lift", "E4_beam")
NO_BIAS = ["sensor.bias=[0, 0, 0, 0, 0, 0]"]
#: (label, scenario, estimator, overrides, what the case shows)
CASES = (
    *[(f"{s}_{m}", s, m, [], "") for s in SCENARIOS for m in ("dob", "easy")],
    *[(f"{s}_dob_nobias", s, "dob", NO_BIAS, "bias-free sensor") for s in SCENARIOS],
    ("E1_3D_dob_Q30Hz", "E1_3D", "dob", ["observer.q_omega_n=188.49555921538757"],
     "Q at 30 Hz"),
    ("E4_beam_dob_15Hz", "E4_beam", "dob", ["controller.bandwidth_hz=15"],
     "the paper's 15 Hz bandwidth"),
    ("E4_beam_easy_15Hz", "E4_beam", "easy", ["controller.bandwidth_hz=15"],
     "the paper's 15 Hz bandwidth"),
    ("E4_beam_dob_zyz", "E4_beam", "dob", ['virtual_object.orientation_law="euler_zyz"'],
     "the paper's ZYZ law"),
)
_TRACE_EVERY = 10  #: every 10th logged sample goes back for the figures


def _case(label: str, name: str, method: str, overrides: list[str], duration: float | None,
          out: Path) -> dict:
    """One closed-loop run and its ideal-object run: the row, and traces for the figure."""
    sets = [*overrides, f'observer.method="{method}"']
    if duration is not None:
        sets.append(f"run.duration={duration}")
    sc = load_scenario(name, sets)
    res = run_scenario(sc)
    ideal, ideal_vim = _ideal(sc)
    m = write_run(out / label, res, ideal, figures=False)
    v = verdict(res)
    L, k = res.log, slice(None, None, _TRACE_EVERY)
    n = min(L.n, ideal.t.size)
    p_H = np.column_stack([L["x_H"], L["y_H"], L["z_H"]])[:n]
    trace = {"t": L["t"][:n][k], "p_H": p_H[k], "p_ideal": ideal.p_OH[:n][k],
             "turn": quat_angle(L.group("qw_H", 4)[:n], L.group("qw_H", 4)[0])[k],
             "turn_ideal": quat_angle(ideal.q_OH[:n], ideal.q_OH[0])[k]}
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


def study(out: Path, quick: bool = False) -> dict:
    """Every case (in worker processes), the figures and arms_3d.json: the rows of the cases
    (``cases``) and of E3 against E5 through the position interface (``position_interface``)."""
    from odv.experiments.position_interface import e5_comparison_rows
    from odv.experiments.reproduce import _pool_map

    d = out / "arms_3d"
    d.mkdir(parents=True, exist_ok=True)
    duration = 3.0 if quick else None
    results = _pool_map(_case, [(c[0], c[1], c[2], c[3], duration, d) for c in CASES])
    by_label = {r["row"]["label"]: r for r in results}
    for s in SCENARIOS:
        write_atomic(d / f"{s}.png", figure_png(s, by_label[f"{s}_dob"]["trace"],
                                                by_label[f"{s}_easy"]["trace"]))
    found = {"cases": [r["row"] for r in results],
             "position_interface": e5_comparison_rows(3.0 if quick else None)}
    write_atomic(out / "arms_3d.json", to_json(found))
    return found


def figure_png(name: str, dob: dict, easy: dict) -> bytes:
    """The operator's hand on the rendered object (DOB, easy) against the same operator on
    the ideal virtual object: H's displacement from its start along X_O, Y_O, Z_O (mm), and
    the angle H has turned since the start (deg)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 1, figsize=(8.0, 6.0), sharex=True)
    a1, a2 = axes
    colours = ("tab:blue", "tab:orange", "tab:green")
    t = dob["t"]
    for i, (axis, c) in enumerate(zip("XYZ", colours, strict=True)):
        p0 = dob["p_ideal"][0, i]
        a1.plot(t, 1e3 * (dob["p_ideal"][:, i] - p0), "-", color=c, lw=2.5, alpha=0.35,
                label=f"ideal object, along {axis}_O")
        a1.plot(t, 1e3 * (dob["p_H"][:, i] - p0), "-", color=c, lw=1.0,
                label=f"DOB, along {axis}_O")
        a1.plot(easy["t"], 1e3 * (easy["p_H"][:, i] - p0), ":", color=c, lw=1.0,
                label=f"easy, along {axis}_O")
    a1.set_ylabel("H's displacement [mm]")
    a1.legend(ncol=3, fontsize=7, loc="best")
    a1.grid(alpha=0.3)
    a2.plot(t, np.degrees(dob["turn_ideal"]), "-", color="k", lw=2.5, alpha=0.3,
            label="ideal object")
    a2.plot(t, np.degrees(dob["turn"]), "-", color="tab:red", lw=1.0, label="DOB")
    a2.plot(easy["t"], np.degrees(easy["turn"]), ":", color="tab:purple", lw=1.0,
            label="easy")
    a2.set_ylabel("angle H has turned since the start [deg]")
    a2.set_xlabel("time [s]")
    a2.legend(fontsize=8, loc="best")
    a2.grid(alpha=0.3)
    fig.suptitle(f"{name}: the operator's hand on the rendered object and on the ideal one")
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    return buf.getvalue()


def _pct(x) -> str:
    return "n/a" if x is None or not np.isfinite(x) else f"{100 * x:.1f} %"


def markdown(found: dict) -> str:
    """The report's section on the 6- and 7-joint arms (from :func:`study`)."""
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
        "inner loop, the operator's stiffness and the delays (Keemink et al. 2018): E3's "
        "1 kg box is below it here, and the loop through the operator's hand grows until the "
        "run stops. The torque interface renders it.",
        "",
    ]
    return "\n".join(lines) + "\n"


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
        "(target 5 %). E1_3D misses it as E1 does on the SCARA, and the Q filter's lag is "
        "what limits it: with Q at 30 Hz instead of Table III's 10 Hz the hand path is "
        f"{f('E1_3D_dob_Q30Hz', 'hand_path_nrms')} of its excursion.")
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
    z = by["E4_beam_dob_zyz"]
    out.append(
        f"- *E4 with the paper's ZYZ law.* The ideal virtual beam's law met its singular set in "
        f"{z['ideal_vim_singular_steps']} steps (the quaternion law: "
        f"{by['E4_beam_dob']['ideal_vim_singular_steps']}); the operator's hand then ends "
        f"{_pct(z['orientation_nrms'])} of its turn off the ideal object's, against "
        f"{f('E4_beam_dob', 'orientation_nrms')} with the quaternion law.")
    return [*out, ""]
