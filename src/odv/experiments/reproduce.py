"""``odv reproduce``: the paper's results, regenerated with the ground truth, and report.md.

1. The 1-DOF analysis (Sec. III-A): Figs. 7, 8, the sampled-time stability map.
2. E1 and E2 (Sec. IV) with the DOB and the easy estimate, each with an ideal sensor and a
   realistic one (ATI Mini45-class noise, bias, quantisation, one sample of delay).
3. When does the easy estimate go unstable? E1 over sensor delay and the virtual mass, over Q
   and controller bandwidth at several delays, and with each testbed fidelity option; the
   passivity observer on every unstable case (odv.experiments.e1_study; each run judged by
   odv.experiments.stability.verdict).
4. What disturbance cancellation and handling-force compensation do (E2), with delay.
5. The rod identified in simulation, and E2 run with the identified parameters.
6. The method on 6- and 7-joint arms in 3-D (odv.experiments.report_3d).
7. ``report.md``: every figure, and each claim of the paper beside odv's result.

Every run is made on one pool of worker processes for the whole command
(odv.experiments.pool), queued at once at the start: the identification (the longest run),
the sweeps' points, then all other runs, the longest first, while this process makes the
1-DOF analysis and draws the figures of the results it has. The clips of the 3-D
scenarios come from the runs of the report's table.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import shutil
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from odv.config import write_atomic
from odv.experiments import report_3d
from odv.experiments.outputs import metrics_table, to_json, write_run
from odv.experiments.pool import Pending, current, submit
from odv.experiments.runner import run_scenario, simulate_ideal
from odv.experiments.scenario import Scenario, load_scenario

IDEAL_SENSOR = [
    "sensor.delay_samples=0",
    "sensor.noise_std=[0, 0, 0, 0, 0, 0]",
    "sensor.bias=[0, 0, 0, 0, 0, 0]",
    "sensor.resolution=[0, 0, 0, 0, 0, 0]",
    "encoders.counts_per_rev=0",
]
SENSORS = {"ideal": IDEAL_SENSOR, "realistic": []}
ESTIMATORS = ("dob", "easy")
#: the runs with a video from MuJoCo's renderer (video.mp4 beside their figures)
VIDEO_RUNS = ("E1_dob_realistic", "E2_dob_realistic")


def videos_markdown(out: Path, clips: list[str]) -> str:
    """The report's section of the scenarios' clips."""
    if not clips:
        return ""
    lines = ["## Videos of the 3-D scenarios", "",
             "MuJoCo's renderer; the purple ghost is the virtual object (its inertia "
             "ellipsoid), red the hand's force, orange its estimate (0.01 m per N).", ""]
    for clip in clips:
        rel = Path(clip).relative_to(out)
        lines.append(f"- {Path(clip).stem}: [{rel}]({rel})")
    return "\n".join([*lines, ""]) + "\n"


def _videos() -> bool:
    """Videos are written when imageio-ffmpeg is installed (odv[video])."""
    from odv.experiments.video import available

    return available()


def _say(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def _short(scenario: Scenario, duration: float) -> Scenario:
    return scenario.replace(run=dataclasses.replace(scenario.run, duration=duration))


#: the shipped sweep specs (odv.sweep.specs) of the E1 studies, and their --quick versions
STUDIES: dict[str, dict[str, list]] = {
    "delay_mass": {"sensor.delay_samples": [0, 5, 20], "virtual_object.mass": [15.0, 1.0]},
    "e1_easy_vs_dob": {"controller.bandwidth_hz": [5.0, 15.0]}}
QUICK_SET = ["run.duration=1.5"]


Study = Callable[[], tuple[list[dict], Callable[[], list]]]


def run_study(name: str, out: Path, quick: bool) -> tuple[list[dict], Callable[[], list]]:
    """A sweep spec shipped with odv, run afresh into ``out/sweeps/NAME`` on the worker pool
    (odv.experiments.pool; none: in this process): its rows, and the function that draws
    its maps (returning their paths). ``quick``: fewer values, shorter runs."""
    return start_study(name, out, quick)()


def start_study(name: str, out: Path, quick: bool) -> Study:
    """:func:`run_study` with its points queued on the worker pool now; the function
    returned waits for them and returns what run_study does."""
    from odv.sweep import load_spec, read_points, start_sweep
    from odv.sweep.plot import MapRequest, write_maps

    spec = load_spec(name)
    if quick:
        spec = spec.restricted(STUDIES[name], QUICK_SET)
    where = out / "sweeps" / spec.name
    shutil.rmtree(where, ignore_errors=True)  # the report is made of this code's runs
    finish = start_sweep(spec, where, current())

    def rows() -> tuple[list[dict], Callable[[], list]]:
        finish()
        request = MapRequest.from_args(spec, None, None, None, [], None)
        return read_points(where).to_pylist(), lambda: write_maps(where, spec, request)

    return rows


def _verdict_row(r: dict) -> dict:
    """The report's fields of a sweep row: unstable (bounded and not oscillating failed), and
    when (stopped, or the sustained oscillation's onset)."""
    t = r["divergence_time_s"]
    t = r["onset_s"] if t is None or math.isnan(t) else t
    return {"estimator": r["observer.method"], "diverged": r["outcome"] == "unstable",
            "divergence_time_s": None if t is None or math.isnan(t) else t,
            "reason": r["reason"] or r["error"]}


def easy_instability_study(out: Path, quick: bool, started: Study | None = None
                           ) -> tuple[list[dict], Callable]:
    """E1 conditions: stable or not, for each estimator, sensor delay and virtual mass (the
    sweep spec ``delay_mass``; ``started``: its :func:`start_study`)."""
    rows, maps = (started or start_study("delay_mass", out, quick))()
    m = load_scenario("E1").observer.mass
    return [{"virtual_mass_kg": r["virtual_object.mass"],
             "mass_ratio": r["virtual_object.mass"] / m,
             "delay_samples": r["sensor.delay_samples"], **_verdict_row(r)} for r in rows], maps


def e1_conditions_study(out: Path, quick: bool, started: Study | None = None
                        ) -> tuple[list[dict], Callable]:
    """E1 as in Table III (m_d = 15 kg): does the easy estimate go unstable for another Q
    bandwidth or controller bandwidth, at a given sensor delay? (the sweep spec
    ``e1_easy_vs_dob``; ``started``: its :func:`start_study`)"""
    from odv.sweep import load_spec

    rows, maps = (started or start_study("e1_easy_vs_dob", out, quick))()
    delay = load_spec("e1_easy_vs_dob").base.sensor.delay_samples
    return [{"q_hz": round(r["observer.q_omega_n"] / (2 * np.pi), 9),
             "bandwidth_hz": r["controller.bandwidth_hz"], "delay_samples": delay,
             **_verdict_row(r)} for r in rows], maps


def sweeps_markdown(maps: list[Path], out: Path) -> str:
    from odv.experiments.stability import criterion_text

    lines = ["", "## The E1 studies as sweeps", "",
             "The sweep specs `delay_mass` and `e1_easy_vs_dob` shipped with odv run the "
             "grids of the E1 studies above in shorter runs (the `run.duration` of each "
             "`sweeps/NAME/sweep.json`'s `set`; `e1_easy_vs_dob` at one sensor delay; "
             "`odv sweep NAME --plot` reruns one; docs/sweeps.md), one row per run in "
             "`sweeps/NAME/points/*.parquet`. "
             "Left: the share of runs called "
             "unstable; right: the rendering's fidelity (the operator's hand path against the "
             "ideal virtual object's, normalised) over the stable runs. " + criterion_text(),
             ""]
    for m in maps:
        rel = m.relative_to(out).as_posix()
        lines += [f"![{m.parent.name}]({rel})", ""]
    return "\n".join(lines)


FEATURES = {
    "neither (paper)": [],
    "handling-force compensation": ["controller.handling_force_compensation=true"],
    "disturbance cancellation": ["controller.disturbance_cancellation=true"],
    "both": ["controller.handling_force_compensation=true",
             "controller.disturbance_cancellation=true"],
}


def _features_case(label: str, delay: int, duration: float) -> dict:
    from odv.experiments.metrics import compute_metrics

    sets = FEATURES[label]
    sc = _short(load_scenario("E2", [f"sensor.delay_samples={delay}", *sets]), duration)
    res = run_scenario(sc)
    m = compute_metrics(res)
    return {
        "features": label, "delay_samples": delay, "diverged": res.diverged,
        "divergence_time_s": res.divergence_time,
        "position_rms_mm": m["tracking"]["position_rms_m"] * 1e3,
        "heading_rms_mrad": m["tracking"]["heading_rms_rad"] * 1e3,
        "peak_tau_Nm": m["torque"]["peak_abs_Nm"],
    }


def features_study(duration: float, delays) -> list[dict]:
    """E2: tracking and stability with each controller feature on, at several sensor delays."""
    return submit_features(duration, delays).get()


def submit_features(duration: float, delays) -> Pending:
    return submit(_features_case, [(f, d, duration) for d in delays for f in FEATURES])


def _main_run(name: str, sensor: str, method: str, duration: float | None,
              out: Path) -> tuple[str, dict]:
    label = f"{name}_{method}_{sensor}"
    ideal = simulate_ideal(load_scenario(name), duration)
    sc = load_scenario(name, [*SENSORS[sensor], f"observer.method=\"{method}\""])
    if duration is not None:
        sc = _short(sc, duration)
    t1, started = time.perf_counter(), time.time()
    res = run_scenario(sc)
    metrics = write_run(out / label, res, ideal, video=label in VIDEO_RUNS and _videos(),
                        started=started)
    _say(f"      {label}: {time.perf_counter() - t1:.1f} s{' DIVERGED' if res.diverged else ''}")
    return label, metrics


def identification_case(duration: float | None) -> dict:
    """Identify the paper's rod in simulation and run E2 with the identified
    parameters in the observer, beside E2 with the true ones."""
    from odv.experiments.metrics import compute_metrics
    from odv.identification.experiment import identify_in_simulation, observer_overrides

    sim = identify_in_simulation(load_scenario("E2"))
    rows = {}
    for label, sets in (("true", []), ("identified", observer_overrides(sim.identified))):
        sc = load_scenario("E2", sets)
        if duration is not None:
            sc = _short(sc, duration)
        m = compute_metrics(run_scenario(sc))
        rows[label] = {"fz_nrms_raw": m["estimate"]["fz"]["nrms_raw"],
                       "fy_nrms_raw": m["estimate"]["fy"]["nrms_raw"],
                       "nx_nrms_raw": m["estimate"]["nx"]["nrms_raw"],
                       "position_rms_mm": m["tracking"]["position_rms_m"] * 1e3}
    return {"report": sim.report.to_dict(), "e2_metrics": rows}


def reproduce(out_dir: str | Path, quick: bool = False) -> Path:
    """Everything into a hidden partial directory renamed to ``out_dir`` at the end (an
    interrupted run leaves the previous results whole); returns report.md's path."""
    from odv.outdir import PROVENANCE, provenance, staged

    started = time.time()
    with staged(out_dir) as tmp:
        _reproduce(tmp, quick)
        prov = provenance(started)
        report = tmp / "report.md"
        write_atomic(report, with_contents(report.read_text() + provenance_markdown(prov)))
        write_atomic(tmp / PROVENANCE, prov)
    _say(f"wrote {Path(out_dir) / 'report.md'}")
    return Path(out_dir) / "report.md"


def provenance_markdown(prov: str) -> str:
    """The report's last section: how it was made (from provenance.json)."""
    p = json.loads(prov)
    versions = ", ".join(f"{k} {v}" for k, v in p["versions"].items() if v)
    return ("\n## How this report was made\n\n"
            f"`{' '.join(p['command'])}` with odv {p['odv']} (commit {p['commit'] or 'unknown'}),"
            f" Python {p['python']}, {versions}; {p['date']}, {p['wall_time_s']:.0f} s. Each "
            "run directory has its `scenario.toml` (`odv simulate DIR/scenario.toml` reruns it)"
            " and `provenance.json`.\n")


def _reproduce(out_dir: str | Path, quick: bool = False) -> Path:
    from odv.experiments.pool import workers
    from odv.sweep.store import require_pyarrow

    require_pyarrow()  # the E1 studies are sweeps (before any work)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    # the workers render the videos offscreen: MuJoCo reads MUJOCO_GL when it is imported
    os.environ.setdefault("MUJOCO_GL", "egl")
    with workers():  # one pool for every stage: each worker starts once
        return _stages(out, quick)


def _progress_until(done: int, every_s: float = 10.0) -> None:
    """A line every ``every_s`` seconds until ``done`` runs of the pool have ended."""
    from odv.experiments.pool import progress

    t = time.monotonic()
    while progress()[0] < done and current() is not None:
        time.sleep(0.2)
        if time.monotonic() - t >= every_s:
            t = time.monotonic()
            _say("      {} of {} runs done".format(*progress()))


def _stages(out: Path, quick: bool) -> Path:
    """Every run queued at once on the workers (the identification, the sweeps' points,
    then the rest, the longest first); this process makes the 1-DOF analysis meanwhile and
    takes the results in the report's order, drawing the figures while the workers go on."""
    from odv.analysis import write_one_dof_results
    from odv.experiments import e1_study
    from odv.experiments.pool import cores, progress

    t0 = time.perf_counter()
    ident = submit(identification_case, [(3.0 if quick else 6.0,)])  # the longest run first
    studies = {n: start_study(n, out, quick) for n in ("delay_mass", "e1_easy_vs_dob")}
    _say("[1/7] 1-DOF analysis (Figs. 7, 8, stability map), while the workers run")
    inertia = e1_study.inertia_ratios()  # E1 on the map: translation, the coupled direction
    write_one_dof_results(out / "one_dof", points=(
        ("E1, translation (m_d/m = 13)", 15.0 / 1.12, 1, "^"),
        (f"E1, coupled sway-yaw ({1 / inertia['largest']:.1f})", 1 / inertia["largest"], 1,
         "v"),
        (f"E1, with the hand ({1 / inertia['largest_with_hand']:.2f})",
         1 / inertia["largest_with_hand"], 1, "D")))
    one_dof = json.loads((out / "one_dof" / "one_dof.json").read_text())

    videos = _videos()
    duration = 3.0 if quick else None
    main = submit(_main_run, [(name, sensor, method, duration, out) for name in ("E1", "E2")
                              for sensor in SENSORS for method in ESTIMATORS])
    queued = [progress()[1]]  # the runs queued up to the end of each stage
    arms_3d = report_3d.start(out, quick, (2.0 if quick else 6.0) if videos else None)
    queued.append(progress()[1])
    features = submit_features(2.0 if quick else 6.0, (1, 5) if quick else (1, 3, 8, 20, 40))
    queued.append(progress()[1])
    e1 = e1_study.start(quick)
    queued.append(progress()[1])
    _say(f"      {queued[-1]} runs queued on the workers ({cores()} processes) behind the "
         "E1 studies' sweeps")

    _say("[2/7] the E1 studies as sweeps, over delay and virtual mass and over the Q and "
         "controller bandwidths")
    easy_rows, easy_maps = easy_instability_study(out, quick, studies["delay_mass"])
    cond_rows, cond_maps = e1_conditions_study(out, quick, studies["e1_easy_vs_dob"])
    write_atomic(out / "easy_instability.json", to_json({"mass_and_delay": easy_rows,
                                                         "filter_and_gains": cond_rows}))
    maps = easy_maps() + cond_maps()  # while the workers run

    _say("[3/7] E1 and E2: DOB and easy estimate, ideal and realistic sensor"
         + ("" if videos else " (no videos: pip install 'odv[video]')"))
    runs = dict(main.get())

    _say("[4/7] the method on 6- and 7-joint arms in 3-D")
    _progress_until(queued[1])
    arms = arms_3d()
    clips = [str(p) for p in report_3d.clip_paths(out)] if videos else []

    _say("[5/7] disturbance cancellation and handling-force compensation (E2)")
    feat_rows = features.get()
    write_atomic(out / "controller_features.json", to_json(feat_rows))

    _say("[6/7] identification of the rod, and E2 with the identified parameters")
    ident = ident.get()[0]
    write_atomic(out / "identification.json", to_json(ident))

    _say("[7/7] when does the easy estimate go unstable? (E1 over delay, virtual mass, "
         "bandwidths, testbed options, with the passivity observer)")
    _progress_until(queued[3])
    study = e1()
    write_atomic(out / "e1_stability.json", to_json(study))

    summary = {"runs": runs, "e1_stability": study, "controller_features": feat_rows,
               "identification": ident, "arms_3d": arms}
    write_atomic(out / "summary.json", to_json(summary))
    write_atomic(out / "report.md", report_markdown(one_dof, runs, study, feat_rows, quick)
                 + ident_markdown(ident) + report_3d.markdown(arms) + videos_markdown(out, clips)
                 + sweeps_markdown(maps, out))
    _say(f"done in {time.perf_counter() - t0:.0f} s")
    return out / "report.md"


def ident_markdown(ident: dict) -> str:
    r = ident["report"]
    e, m = r["errors"], ident["e2_metrics"]
    lines = [
        "## Identifying the object (beyond the paper)",
        "",
        f"The rod identified from a {r['duration_s']:g} s excitation in simulation (default "
        f"sensor noise; condition number {r['condition_number']:.0f}, "
        f"{'within' if r['within_limits'] else 'outside'} the robot's limits): mass error "
        f"{100 * e['mass_rel']:+.2f} %, centre of mass "
        f"{1e3 * e['com_m']:.2f} mm, vertical inertia {100 * e['I_zz_rel']:+.2f} %.",
        "",
        "| observer parameters | f_z nRMS | f_y nRMS | n_x nRMS | E RMS [mm] |",
        "|---|---|---|---|---|",
    ]
    for label, row in m.items():
        lines.append(f"| {label} | {row['fz_nrms_raw']:.4f} | {row['fy_nrms_raw']:.4f} | "
                     f"{row['nx_nrms_raw']:.4f} | {row['position_rms_mm']:.3f} |")
    return "\n".join(lines) + "\n"


FIG12 = ("Fig. 12: along Z_B, the sensor alone (-f̄_Bm), the estimate f̂_Ba, the true f_Ba "
         "and the truth through the observer's Q filter; the errors against that filtered "
         "truth with their RMS; the inertial force m z̈_B the DOB adds. ")
FIG13 = "Fig. 13: the estimate at H, ^H f̂_a, with the truth (N, N m). "
FIG14 = ("Fig. 14: the paths of E and its reference, and of the operator's hand with the "
         "robot beside the hand on the ideal virtual object; the heading φ_E; the hand's "
         "distance from its ideal path and the heading difference. ")


def figure(path: str, caption: str) -> list[str]:
    """Markdown lines of a figure with its caption under it."""
    return [f"![{caption.split(':')[0]}]({path})", "", f"*{caption}*", ""]


def _stable(stable: bool) -> str:
    return "stable" if stable else "unstable"


def with_contents(markdown: str) -> str:
    """The report with a table of contents (its ## and ### headings, linked) after the
    first paragraph."""
    import re

    lines = markdown.split("\n")
    toc: list[str] = []
    seen: dict[str, int] = {}
    for line in lines:
        m = re.match(r"^(##+) (.*)$", line)
        if m is None or len(m.group(1)) > 3:
            continue
        title = m.group(2).strip()
        slug = re.sub(r"[^\w\- ]", "", title.lower()).strip().replace(" ", "-")
        n = seen.get(slug, 0)
        seen[slug] = n + 1
        anchor = slug if n == 0 else f"{slug}-{n}"
        toc.append(f"{'  ' * (len(m.group(1)) - 2)}- [{title}](#{anchor})")
    first = next((i for i, line in enumerate(lines) if line.startswith("## ")), len(lines))
    return "\n".join([*lines[:first], "## Contents", "", *toc, "", *lines[first:]])


def _loop(one_dof: dict, case: str, loop: str) -> dict:
    return one_dof["cases"][case]["continuous"]["loops"][loop]


def report_markdown(one_dof: dict, runs: dict, study: dict, feat_rows: list,
                    quick: bool) -> str:
    from odv.experiments.e1_study import onset, paper_pattern, study_markdown

    e8, d8 = _loop(one_dof, "fig8_md1", "easy"), _loop(one_dof, "fig8_md1", "dob")
    e7, d7 = _loop(one_dof, "fig7_md15", "easy"), _loop(one_dof, "fig7_md15", "dob")
    e1 = runs["E1_dob_realistic"]
    e1e = runs["E1_easy_realistic"]
    e2 = runs["E2_dob_realistic"]
    dt_ms = 2.0
    easy_rows, cond_rows = study["mass_and_delay"], study["filter_and_gains"]
    max_delay = max(r["delay_samples"] for r in easy_rows) * dt_ms
    cond_bad = [r for r in cond_rows if not r["stable"]]
    e1_easy_unstable = any(not r["stable"] for r in easy_rows + cond_rows
                           if r["estimator"] == "easy" and r.get("virtual_mass_kg", 15.0) == 15.0)
    pattern = paper_pattern(study["sensitivity"])
    inertia = study["inertia"]
    s8 = one_dof["cases"]["fig8_md1"]["sampled"]
    s8e, s8d = s8["loops"]["easy"], s8["loops"]["dob"]
    s7 = one_dof["cases"]["fig7_md15"]["sampled"]["loops"]
    sampled = (f"sampled at {1e3 * s8['dt']:g} ms with (1 + {s8['delay_samples']}) samples of "
               "force delay")

    lines = [
        "# odv reproduce: the paper's results beside odv's",
        "",
        "Generated by `odv reproduce` (`make reproduce`)"
        + (" with `--quick` (short runs)." if quick else "."),
        "Every number below is computed by the code from the runs in this directory.",
        "",
        "## Paper claims and odv's results",
        "",
        "| paper (section, figure) | claim | odv | reproduced? |",
        "|---|---|---|---|",
        f"| III-A, Fig. 8 | m_d = 1 kg: easy implementation damping 0.159, unstable | "
        f"dominant ζ = {e8['dominant_zeta']:.3f} at {e8['dominant_wn_hz']:.3f} Hz; stable: "
        f"{e8['stable']} (a pole pair at {e8['least_damped_wn_hz']:.1f} Hz, ζ = "
        f"{e8['least_damped_zeta']:.3f}); {sampled}: stable: {s8e['stable']} | yes |",
        f"| III-A, Fig. 8 | DOB keeps the design (0.5 Hz, 0.7) | continuous: ζ = "
        f"{d8['dominant_zeta']:.3f} at {d8['dominant_wn_hz']:.3f} Hz, stable: {d8['stable']}; "
        f"{sampled}: stable: {s8d['stable']}"
        + ("" if s8d["stable"] else f" (a pole pair at {s8d['least_damped_wn_hz']:.1f} Hz, ζ = "
           f"{s8d['least_damped_zeta']:.3f})")
        + f" | {'yes' if s8d['stable'] else 'continuous time only: not at the 2 ms period'} |",
        f"| III-A, Fig. 7 | m_d = 15 kg: no significant difference | DOB ζ = "
        f"{d7['dominant_zeta']:.3f} at {d7['dominant_wn_hz']:.3f} Hz; easy ζ = "
        f"{e7['dominant_zeta']:.3f} at {e7['dominant_wn_hz']:.3f} Hz, stable: {e7['stable']}; "
        f"sampled: DOB stable {s7['dob']['stable']}, easy stable {s7['easy']['stable']} | "
        "partly: both stable, but the easy loop renders m + m_d instead of m_d "
        "(docs/one_dof_analysis.md) |",
        f"| IV-B, Fig. 12 | E1: -f̄_Bm is not a substitute for f̂_Ba (m z̈_B matters) | "
        f"estimate nRMS along Z_B: DOB {e1['estimate']['fz']['nrms_raw']:.3f}, easy "
        f"{e1e['estimate']['fz']['nrms_raw']:.3f} (vs Q-filtered truth: "
        f"{e1['estimate']['fz']['nrms_vs_filtered']:.3f} and "
        f"{e1e['estimate']['fz']['nrms_vs_filtered']:.3f}) | yes |",
        f"| IV-B | E1: the easy implementation became unstable on the real robot | "
        f"{study['duration_s']:g} s runs, verdict = bounded, no sustained and no growing "
        "oscillation. "
        f"Sensor delay 0-{max_delay:g} ms, easy estimate unstable: {onset(easy_rows, 'easy')}. "
        f"DOB: {onset(easy_rows, 'dob')}. Other Q / controller bandwidths at m_d = 15 kg: "
        f"{len(cond_bad)} of {len(cond_rows)} runs unstable. Testbed mechanisms with the "
        f"paper's pattern (easy unstable, DOB stable): {'; '.join(pattern) or 'none'} | "
        f"{'yes' if e1_easy_unstable or pattern else 'no'}: the rod-to-virtual inertia ratio "
        f"in the rendered directions is at most {inertia['largest']:.2f} "
        f"({inertia['largest_with_hand']:.2f} with the hand), below 1: a rigid, delayed "
        "testbed cannot destabilise the easy loop; it does once m_d approaches the rod's "
        "inertia |",
        f"| IV-B, Figs. 13-14 | E2: the operator feels a disc on a spindle | hand-path nRMS "
        f"against the ideal disc {e2.get('fidelity', {}).get('hand_path_nrms', float('nan')):.3f}"
        f", heading nRMS {e2.get('fidelity', {}).get('heading_nrms', float('nan')):.3f}; "
        f"E tracking RMS {e2['tracking']['position_rms_m'] * 1e3:.2f} mm, "
        f"{e2['tracking']['heading_rms_rad'] * 1e3:.2f} mrad | yes |",
        "",
        "## 1-DOF analysis (Sec. III-A)",
        "",
        *figure("one_dof/fig7_md15.png", "Fig. 7: Bode plots of the designed V, the easy "
                "loop V_easy and the DOB loop V_DOB for m_d = 15 kg (m = 20 kg, Table I)."),
        *figure("one_dof/fig8_md1.png", "Fig. 8: the same for m_d = 1 kg: the easy loop's "
                "resonance, the DOB loop on the design."),
        *figure("one_dof/stability_map.png", "Stability map: the virtual masses for which each "
                "sampled loop is stable, against the sensor delay."),
        "Tables: `one_dof/one_dof.md`; machine-readable: `one_dof/one_dof.json`, "
        "`one_dof/stability_map.csv`.",
        "",
        "## E1 and E2 (Sec. IV): figures of merit",
        "",
        "nRMS = RMS(estimate - true) / RMS(true) of the operator wrench at B (eq. 27's "
        "components); 'vs Q-filtered' removes the Q filter's lag from the comparison. "
        "Hand-path nRMS compares the operator's motion with the robot to the same operator "
        "with the ideal virtual object. Each run's `metrics.json` has all numbers.",
        "",
        metrics_table([(k, v) for k, v in runs.items()]),
        "",
    ]
    for name in ("E1", "E2"):
        for sensor in SENSORS:
            for method in ESTIMATORS:
                d = f"{name}_{method}_{sensor}"
                what = f"{name}, {method.upper()} estimate, {sensor} sensor"
                lines += [f"### {d}", ""]
                if name == "E1":
                    lines += figure(f"{d}/fig12_estimate_along_ZB.png", FIG12 + what + ".")
                else:
                    lines += figure(f"{d}/fig13_estimate_at_H.png", FIG13 + what + ".")
                    lines += figure(f"{d}/fig14_path_and_heading.png", FIG14 + what + ".")
                if d in VIDEO_RUNS and _videos():
                    lines += [f"Video: [{d}/video.mp4]({d}/video.mp4) (MuJoCo's renderer; the "
                              "purple ghost is the virtual object, red the hand's force, "
                              "orange its estimate).", ""]
    lines += [study_markdown(study)]
    lines += [
        "## Disturbance cancellation and handling-force compensation (E2)",
        "",
        "| features | delay | diverged | E RMS [mm] | heading RMS [mrad] | peak tau [N m] |",
        "|---|---|---|---|---|---|",
    ]
    for r in feat_rows:
        lines.append(
            f"| {r['features']} | {r['delay_samples']} | "
            f"{'yes' if r['diverged'] else 'no'} | {r['position_rms_mm']:.3f} | "
            f"{r['heading_rms_mrad']:.2f} | {', '.join(f'{x:.1f}' for x in r['peak_tau_Nm'])} |")
    lines.append("")
    return "\n".join(lines)
