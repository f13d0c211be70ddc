"""The cases docs/passivity.md quotes, each run and its numbers printed with their meaning.

``python -m odv.experiments.passivity_cases [CASE ...]`` (all cases by default; seconds,
progress on stderr). Each case prints the runs it makes as ``odv simulate`` commands (E1 or
E2 with overrides). Where the doc speaks of the observers' energies over time, the run is
stepped one control period at a time (:func:`observe`) and both observers' port energies and
deficits are sampled every period beside the log's true port energy.

*Observing only* (``OBSERVE_ONLY``): the passivity observers on with an energy margin and a
stop energy no deficit reaches, so the controller never acts and the run is the one without
the observer ("left alone"); the true dissipation D = E_port - (H - H_0) is formed from the
log's ``port_energy`` and ``vim_energy`` as the observers form theirs, and its deficit with
the same forgetting reference (``leak``).

Cases: ``energies`` (the default E1 and E2 runs), ``delay`` (m_d = 1 kg, 80 ms of sensor
delay, DOB), ``torque_delay`` (5 periods of computation delay in the torque path),
``cumulative`` (m_d = 3 kg, 80 ms, easy estimate, 10 s), ``co_contraction``
(``operator.co_contraction = 16``), ``stop_damping`` (the stiff-hinge case stopped with
``stop_damping`` 3 and 10 /s), ``hinge_frequency`` (the stiff-hinge limit cycle's frequency:
the peak of the logged torques' spectrum).
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from odv.control import passivity as PO
from odv.cycle import S_PO
from odv.experiments.e1_study import (
    case_label,
    conditions_grid_jobs,
    mass_delay_jobs,
    run_case,
    scaled_virtual_mass,
    sensitivity_jobs,
    study_grid,
)
from odv.experiments.runner import RunResult, prepare, run_loop
from odv.experiments.scenario import load_scenario

#: the observers on, the controller never acting (no deficit reaches 1 kJ)
OBSERVE_ONLY = ("passivity.enabled=true", "passivity.energy_margin=1000",
                "passivity.stop_energy=1000")
#: 80 ms of sensor delay at the 2 ms control period
DELAY_80MS = "sensor.delay_samples=40"
#: the stiff torsional hinge at E of the sensitivity study and docs/stability.md
STIFF_HINGE = ("testbed.flange_stiffness=20000", "testbed.flange_damping=0.5")
#: the deficit (J) at which docs/passivity.md compares when the observers see a generation
SEEN_J = 0.05


@dataclass
class Observed:
    """A run stepped period by period: the result, and every period's time (s), the two
    observers' port energies E_s, E_d (J) and deficits (J), and the true dissipation D and
    its deficit (J) from the log."""

    result: RunResult
    t: np.ndarray
    E_sensor: np.ndarray
    E_drive: np.ndarray
    deficit_sensor: np.ndarray
    deficit_drive: np.ndarray
    E_true: np.ndarray
    D_true: np.ndarray
    deficit_true: np.ndarray

    def at(self, t: float, x: np.ndarray) -> float:
        """x at the period ending nearest to t."""
        return float(x[int(np.argmin(np.abs(self.t - t)))])

    def first_above(self, x: np.ndarray, level: float) -> float | None:
        """When x first exceeds level (s), or None."""
        i = np.flatnonzero(x > level)
        return float(self.t[i[0]]) if i.size else None


def observe(sets: tuple[str, ...], m_d: float | None = None,
            progress: Callable[[float], None] | None = None) -> Observed:
    """E1 with ``sets`` (virtual mass m_d, scaled as in the E1 studies), one period at a time,
    sampling the passivity observers' energies (``sets`` must switch them on). Stops at a
    divergence or at the observer's safe stop."""
    sc = load_scenario("E1", list(sets))
    if m_d is not None:
        sc = scaled_virtual_mass(sc, m_d)
    if sc.run.log_every != 1:
        raise ValueError("observe needs every period logged (run.log_every = 1)")
    run = prepare(sc)
    d, cyc = run.plant.data, run.cycle
    arrays = run.plant_arrays()
    steps = sc.run.n_steps
    S = cyc.S
    E = np.full((steps, 4), np.nan)
    k, code = 0, 0
    while k < steps and code == 0:
        k, code = run_loop(*arrays, d.qpos, d.qvel, d.qfrc_bias, d.ctrl, d.site_xpos,
                           d.site_xmat, d.xipos, d.xfrc_applied, d.sensordata,
                           d.warning.number, run.scratch, cyc.W, cyc.O, cyc.robot.RI, run.CO,
                           cyc.vim.P, cyc.vim.S, run.log.data, run.cols, 1, k, k + 1)
        E[k - 1] = (S[S_PO + PO.PO_S_E], S[S_PO + PO.PO_S_E_DRIVE],
                    S[S_PO + PO.PO_S_DEFICIT], S[S_PO + PO.PO_S_DEFICIT_DRIVE])
        run.log.n = k
        if progress is not None and k % 100 == 0:
            progress(k / steps)
    res = run.finish(code)
    log = res.log
    n = log.n
    E_true = log["port_energy"][:n].copy()
    D_true = E_true - (log["vim_energy"][:n] - S[S_PO + PO.PO_S_H0])
    E = E[:n].T.copy()
    return Observed(res, log["t"][:n].copy(), E[0], E[1], E[2], E[3], E_true, D_true,
                    windowed_deficit(D_true, sc.passivity.leak * sc.run.control_dt))


def windowed_deficit(D: np.ndarray, leak_per_period: float) -> np.ndarray:
    """R - D with R(k) = max(D(k), R(k-1) - leak_per_period), as the observers form theirs
    (leak_per_period 0: the cumulative observer's fall from its running maximum)."""
    R = np.empty_like(D)
    r = -np.inf
    for i, x in enumerate(D):
        r = max(x, r - leak_per_period)
        R[i] = r
    return R - D


def torque_peak_hz(res: RunResult, after: float = 0.5) -> tuple[float, float]:
    """The frequency (Hz) of the largest peak of the logged commanded torques' power
    spectrum (every joint's, each detrended, Hann window, summed) from ``after`` s on, and
    the spectrum's resolution (Hz)."""
    log = res.log
    t = log["t"][:log.n]
    tau = log.joints("tau")[:log.n][t >= after]
    dt = float(np.median(np.diff(t)))
    tau = tau - tau.mean(axis=0)
    w = np.hanning(len(tau))[:, None]
    P = (np.abs(np.fft.rfft(tau * w, axis=0)) ** 2).sum(axis=1)
    f = np.fft.rfftfreq(len(tau), dt)
    return float(f[1 + int(np.argmax(P[1:]))]), float(f[1])


def _fmt(x: float | None, unit: str, digits: int = 2) -> str:
    return "never" if x is None else f"{x:.{digits}f} {unit}"


def _say(label: str, value: str) -> None:
    sys.stdout.write(f"  {label}: {value}\n")
    sys.stdout.flush()


def _progress(name: str) -> Callable[[float], None]:
    def show(frac: float) -> None:
        sys.stderr.write(f"\r  {name}: {100 * frac:3.0f} %")
        sys.stderr.flush()
    return show


def _done() -> None:
    sys.stderr.write("\r" + " " * 40 + "\r")


def _header(title: str, sets: tuple[str, ...], m_d: float | None = None) -> None:
    extra = f" (virtual mass m_d = {m_d:g} kg, impedance scaled)" if m_d else ""
    sys.stdout.write(f"\n{title}\n  odv simulate E1 " + " ".join(f"--set {s}" for s in sets)
                     + extra + "\n")


def case_energies() -> None:
    """The default E1 and E2 runs with the observer on: both observers' port energies at the
    end against the true one."""
    from odv.experiments.runner import run_scenario

    for name in ("E1", "E2"):
        sets = ("passivity.enabled=true",)
        sys.stdout.write(f"\nThe observers' accuracy: {name}\n  odv simulate {name} --set "
                         f"{sets[0]}\n")
        res = run_scenario(load_scenario(name, list(sets)), _progress(name))
        _done()
        true = float(res.log["port_energy"][res.log.n - 1])
        _say("true port energy at the end (log.csv's last port_energy)", _fmt(true, "J", 3))
        for label, e in (("sensor", res.passivity_energy),
                         ("drives", res.passivity_energy_drive)):
            _say(f"through the {label} (metrics.json's passivity)",
                 f"{e:.3f} J, {100 * abs(e - true) / abs(true):.2f} % off")
        _say("the observers' largest deficit (metrics.json's passivity.max_deficit_J)",
             _fmt(res.passivity_max_deficit, "J", 3))


def case_delay() -> None:
    """m_d = 1 kg, 80 ms of sensor delay, DOB, observing only (1 s)."""
    sets = (DELAY_80MS, 'observer.method="dob"', "run.duration=1.0", *OBSERVE_ONLY)
    _header("Sensor delay: m_d = 1 kg, 80 ms, DOB, the observers only observing", sets, 1.0)
    o = observe(sets, 1.0, _progress("delay"))
    _done()
    _say("true port energy at 0.30 s (log's port_energy)", _fmt(o.at(0.3, o.E_true), "J", 3))
    _say("sensor's observer's port energy at 0.30 s", _fmt(o.at(0.3, o.E_sensor), "J", 3))
    _say("drives' observer's port energy at 0.30 s", _fmt(o.at(0.3, o.E_drive), "J", 3))
    for name, x in (("true", o.deficit_true), ("drives' observer's", o.deficit_drive),
                    ("sensor's observer's", o.deficit_sensor)):
        _say(f"{name} deficit first above {SEEN_J} J at", _fmt(o.first_above(x, SEEN_J), "s"))
    _say("the run, left alone, diverges at", _fmt(o.result.divergence_time, "s")
         + f" ({o.result.divergence_reason})" if o.result.diverged else "does not diverge")


def case_torque_delay() -> None:
    """5 periods of computation delay in the torque path, DOB, observing only (10 s)."""
    sets = ("testbed.torque_delay_steps=5", 'observer.method="dob"', *OBSERVE_ONLY)
    _header("Computation delay: 5 periods in the torque path, DOB, the observers only "
            "observing", sets)
    o = observe(sets, None, _progress("torque delay"))
    _done()
    for name, x in (("true", o.deficit_true), ("sensor's observer's", o.deficit_sensor),
                    ("drives' observer's", o.deficit_drive)):
        _say(f"{name} deficit first above {SEEN_J} J at", _fmt(o.first_above(x, SEEN_J), "s"))
    _say("sensor's observer's deficit first above the 0.2 J margin at",
         _fmt(o.first_above(o.deficit_sensor, 0.2), "s"))
    _say("drives' observer's largest deficit", _fmt(float(o.deficit_drive.max()), "J", 3))
    for t in (0.45, 1.0):
        _say(f"at {t:.2f} s: port energy, true / sensor's observer / drives' observer",
             f"{o.at(t, o.E_true):.1f} J / {o.at(t, o.E_sensor):.1f} J / "
             f"{o.at(t, o.E_drive):.1f} J")


def case_cumulative() -> None:
    """m_d = 3 kg, 80 ms of sensor delay, easy estimate, observing only (10 s)."""
    sets = (DELAY_80MS, 'observer.method="easy"', *OBSERVE_ONLY)
    _header("The slow limit cycle: m_d = 3 kg, 80 ms, easy, the observers only observing",
            sets, 3.0)
    o = observe(sets, 3.0, _progress("cumulative"))
    _done()
    res = o.result
    _say("the run", f"{o.t[-1]:.2f} s" + (f", diverged ({res.divergence_reason})"
                                           if res.diverged else ", not diverged"))
    i = int(np.argmin(o.E_sensor))
    _say("cumulative port energy through the sensor (E_s, the plain observer): smallest",
         f"{o.E_sensor[i]:.1e} J at {o.t[i]:.2f} s; at the end {o.E_sensor[-1]:.2f} J")
    i = int(np.argmin(o.E_drive))
    _say("cumulative port energy through the drives (E_d): smallest",
         f"{o.E_drive[i]:.2f} J at {o.t[i]:.2f} s; at the end {o.E_drive[-1]:.2f} J")
    i = int(np.argmin(o.E_true))
    _say("true port energy (the log's port_energy): smallest",
         f"{o.E_true[i]:.2f} J at {o.t[i]:.2f} s; at the end {o.E_true[-1]:.2f} J")
    _say("largest fall of the true D from its running maximum (no forgetting)",
         _fmt(float(windowed_deficit(o.D_true, 0.0).max()), "J"))
    _say("true deficit (leak 0.2 W) first above the 0.2 J margin at",
         _fmt(o.first_above(o.deficit_true, 0.2), "s"))
    _say("the windowed observers' deficit (the larger) first above the 0.2 J margin at",
         _fmt(o.first_above(np.maximum(o.deficit_sensor, o.deficit_drive), 0.2), "s"))


def case_co_contraction(window_s: float = 3.0) -> None:
    """``operator.co_contraction = 16`` with the observer on (10 s)."""
    from odv.experiments.stability import verdict

    sets = ("operator.co_contraction=16", "passivity.enabled=true")
    _header("Co-contraction 16, the observer on", sets)
    o = observe(sets, None, _progress("co-contraction"))
    _done()
    v = verdict(o.result)
    _say("verdict", "stable" if v.stable else f"not stable ({v.reason})")
    n = int(round(window_s / float(np.median(np.diff(o.t)))))
    fall = o.D_true[:-n] - o.D_true[n:]
    i = int(np.argmax(fall))
    _say(f"largest fall of the true D over {window_s:g} s",
         f"{fall[i]:.2f} J from {o.t[i]:.2f} s ({fall[i] / window_s:.2f} W)")
    _say("the observer's largest deficit (metrics.json's passivity.max_deficit_J)",
         _fmt(o.result.passivity_max_deficit, "J", 3))
    _say("the controller acted", "yes" if o.result.passivity_detection_time else "never")


def case_stop_damping() -> None:
    """The stiff-hinge case of the sensitivity study, its safe stop with 3 and 10 /s."""
    base = (*STIFF_HINGE, 'observer.method="dob"', "passivity.enabled=true")
    for rate in (3.0, 10.0):
        sets = (*base, f"passivity.stop_damping={rate:g}")
        _header(f"The stiff hinge stopped, stop_damping {rate:g} /s", sets)
        row = run_case(sets)
        _say("safe stop at", _fmt(row["safe_stop_s"], "s", 3))
        _say("largest joint speed over the last 0.25 s of the 0.5 s hold",
             _fmt(row["hold_max_joint_speed"], "rad/s"))
        _say("diverged", "no" if row["divergence_time_s"] is None else
             f"at {row['divergence_time_s']:.3f} s")


def case_hinge_frequency() -> None:
    """The stiff-hinge limit cycle (10 s, the observer off): with the operator idle (the
    case of docs/stability.md and its test) and with E1's operator (the sensitivity study's
    case), the frequency of the logged torques' spectral peak."""
    from odv.experiments.runner import run_scenario

    for label, sets in (("the operator idle", ("operator.waypoints=[]", *STIFF_HINGE)),
                        ("E1's operator, DOB", (*STIFF_HINGE, 'observer.method="dob"')),
                        ("E1's operator, easy", (*STIFF_HINGE, 'observer.method="easy"'))):
        _header(f"The stiff-hinge limit cycle, {label}", sets)
        res = run_scenario(load_scenario("E1", list(sets)), _progress("hinge"))
        _done()
        f, df = torque_peak_hz(res)
        _say("peak of the logged torques' power spectrum from 0.5 s (each joint's commanded "
             "torque detrended, Hann window, summed over the joints)",
             f"{f:.1f} Hz (resolution {df:.2f} Hz; the 2 ms log's Nyquist frequency 250 Hz)")
        _say("diverged", "no" if not res.diverged else f"at {res.divergence_time:.3f} s")


def case_missed() -> None:
    """Every case of the E1 studies (odv.experiments.e1_study, full grids), the observers only
    observing: of those the verdict calls unstable, when the windowed observers' deficit
    passes ``energy_margin`` (the study's first detection), and when the cumulative observer
    of Hannaford and Ryu would: a port energy (E_s through the sensor, E_d through the drives)
    below -``energy_margin``, before the run diverges or ends."""
    from odv.experiments.stability import verdict

    duration, delays, masses = study_grid(False)
    jobs = (mass_delay_jobs(delays, masses, duration) + conditions_grid_jobs(False, duration)
            + sensitivity_jobs(duration))
    sys.stdout.write("\nThe cumulative observer (E_port >= 0) against the windowed one: every "
                     "case of the E1 studies, the observers only observing\n  (margin 0.2 J; "
                     "times in s; never: not before the run diverged or ended)\n")
    margin = PO.PassivityParams().energy_margin  # the default (the runs' is out of reach)
    missed: list[str] = []
    late: list[str] = []
    unstable = 0
    show = _progress("E1 studies")
    for i, job in enumerate(jobs):
        show(i / len(jobs))
        o = observe((*job["sets"], f"run.duration={duration}", *OBSERVE_ONLY),
                    job.get("virtual_mass_kg"))
        if verdict(o.result).stable:
            continue
        unstable += 1
        windowed = o.first_above(np.maximum(o.deficit_sensor, o.deficit_drive), margin)
        cum_s = o.first_above(-o.E_sensor, margin)
        cum_d = o.first_above(-o.E_drive, margin)
        name = f"{case_label(job)}, {job['estimator']}"
        if cum_s is None:
            missed.append(name)
        elif windowed is not None and cum_s > windowed + 0.04:
            late.append(f"{name} ({cum_s:.3f} s)")
        end = o.result.divergence_time if o.result.diverged else float(o.t[-1])
        _done()
        _say(name, f"windowed {_fmt(windowed, 's', 3)}; cumulative: through the sensor "
             f"{_fmt(cum_s, 's', 3)}, through the drives {_fmt(cum_d, 's', 3)}; run ends "
             f"{end:.3f} s")
    _done()
    _say("unstable cases", str(unstable))
    _say("the cumulative observer through the sensor never detects",
         f"{len(missed)}: " + "; ".join(missed))
    _say("it detects later than the windowed detection plus stop_after (40 ms)",
         f"{len(late)}: " + "; ".join(late))


CASES: dict[str, Callable[[], None]] = {
    "energies": case_energies, "delay": case_delay, "torque_delay": case_torque_delay,
    "cumulative": case_cumulative,
    "co_contraction": case_co_contraction, "stop_damping": case_stop_damping,
    "hinge_frequency": case_hinge_frequency, "missed": case_missed}


def main(argv: list[str] | None = None) -> int:
    """``python -m odv.experiments.passivity_cases [CASE ...]``."""
    import argparse

    ap = argparse.ArgumentParser(prog="python -m odv.experiments.passivity_cases",
                                 description="the cases docs/passivity.md quotes")
    ap.add_argument("cases", nargs="*", metavar="CASE",
                    help="of " + ", ".join(CASES) + " (default: all)")
    args = ap.parse_args(argv)
    for name in args.cases:
        if name not in CASES:
            ap.error(f"unknown case {name!r} (of {', '.join(CASES)})")
    for name in args.cases or CASES:
        CASES[name]()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
