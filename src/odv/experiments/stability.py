"""Stability verdicts of a closed-loop run: bounded *and* not oscillating.

A run the loop did not stop (no non-finite state, joint speed and tracking error within the
run's limits, no MuJoCo warning) can still sit in a limit cycle: torques chattering between
their limits while the state stays in range. :func:`verdict` therefore also looks for
sustained oscillation in the log, window by window (``window_s`` long, after the first
``skip_s``, the start-up transient). A window is *flagged* when any of

* **torque band power**: the RMS of a joint torque's content above ``band_hz`` (a 4th-order
  Butterworth high-pass, zero phase), divided by that joint's torque limit, exceeds
  ``torque_band_ratio``. The operator's motion lies below a few Hz, so a loop that renders it
  has next to nothing up there; a limit cycle puts its power there;
* **tracking-error band power**: the RMS of E's position error (against the virtual
  model's reference) above ``band_hz`` exceeds ``tracking_band_m``: the object vibrates;
* **sustained saturation**: a joint torque is at ``saturation_level`` of its limit or above
  in more than ``saturation_fraction`` of the window's periods;
* **energy generated at the operator's hand port**: the energy the hand received beyond what
  the virtual object gave back, ((E_vim(end) - E_vim(start)) - (E_port(end) - E_port(start)))
  / window_s, exceeds ``port_power_W``. A passive rendering of the virtual object can only
  return energy it stored (E_vim) and dissipates the rest; a positive balance is energy the
  robot generated and pushed into the person's hand;

and a run *oscillates* when ``sustain_windows`` consecutive windows are flagged.

These tests look above ``band_hz`` or at the port's energy; a loop mode below it that slowly
un-damps (the Q filter's lag taking damping from the object on the operator's wrist, at 1-4
Hz) grows for seconds before any of them sees it. The run also oscillates when it shows

* **growth**: the operator's hand against the same operator handling the ideal virtual
  object (odv.experiments.runner.simulate_ideal: the same intent, no robot, no sensor), in
  position and in orientation (the rotation vector of R_OH R_OH,ideal^T): in windows of
  ``growth_window_s`` after ``skip_s``, the deviation's RMS about its window mean (its
  envelope: an offset, such as a sensor bias holds, is no oscillation) grows by at least
  exp(``growth_rate`` * ``growth_window_s``) from each window to the next, ``growth_windows``
  times in a row, every one of those windows above ``growth_floor_m`` (position) or
  ``growth_floor_rad`` (orientation). The ideal run carries the operator's intended motion,
  so the deviation holds only what the robot renders wrongly; a rendering error that follows
  the intent rises and falls with each motion, an unstable mode grows by the same factor in
  every window (exponentially); the floors keep out growth too small for the hand to feel.
  Runs with a supervisor stop or a passivity safe stop are judged up to the stop.

The verdict reports which test fired first, when (``onset_s``: the first flagged window's
start; ``detection_s``: the end of the window that completed the run of flagged windows), the
largest value of each test and the run length. A run shorter than ``skip_s +
max(sustain_windows * window_s, (growth_windows + 1) * growth_window_s)`` cannot show both:
``conclusive`` is then false.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from odv import validation as val
from odv.errors import ParameterError
from odv.experiments.log import RunLog

if TYPE_CHECKING:
    from odv.experiments.runner import IdealResult, RunResult

__all__ = ["StabilityCriterion", "Verdict", "verdict", "criterion_text", "hand_deviation",
           "DEFAULT_CRITERION"]

TESTS = ("torque band power", "tracking-error band power", "sustained saturation",
         "port energy generation")


@dataclass(frozen=True)
class StabilityCriterion:
    """The limit-cycle criterion of :func:`verdict` (module doc). SI units."""

    window_s: float = 0.5
    sustain_windows: int = 4
    skip_s: float = 0.5
    band_hz: float = 8.0
    torque_band_ratio: float = 0.1
    tracking_band_m: float = 1e-4
    saturation_level: float = 0.98
    saturation_fraction: float = 0.2
    port_power_W: float = 0.2
    growth_window_s: float = 1.0
    growth_windows: int = 3
    growth_rate: float = 0.3
    growth_floor_m: float = 1e-3
    growth_floor_rad: float = 0.01

    def __post_init__(self) -> None:
        s = object.__setattr__
        for key in ("window_s", "band_hz", "torque_band_ratio", "tracking_band_m",
                    "port_power_W", "growth_window_s", "growth_rate", "growth_floor_m",
                    "growth_floor_rad"):
            s(self, key, val.positive(key, getattr(self, key)))
        s(self, "skip_s", val.nonnegative("skip_s", self.skip_s))
        s(self, "sustain_windows", val.integer("sustain_windows", self.sustain_windows, 1))
        s(self, "growth_windows", val.integer("growth_windows", self.growth_windows, 1))
        for key in ("saturation_level", "saturation_fraction"):
            x = val.finite(key, getattr(self, key))
            if not 0.0 < x <= 1.0:
                raise ParameterError(key, "must be in (0, 1]", getattr(self, key))
            s(self, key, x)

    @property
    def sustain_s(self) -> float:
        """How long an oscillation must last to be called one (s)."""
        return self.sustain_windows * self.window_s

    @property
    def min_length_s(self) -> float:
        """The shortest run in which both the limit cycle and the growth can be seen (s)."""
        return self.skip_s + max(self.sustain_s,
                                 (self.growth_windows + 1) * self.growth_window_s)


DEFAULT_CRITERION = StabilityCriterion()


@dataclass(frozen=True)
class Verdict:
    """A run's stability: ``stable`` = ``bounded`` and not ``oscillating``.

    ``reason``: empty when stable, else what failed and when. ``oscillating``: a sustained
    oscillation or a growing one (``growing``). ``onset_s``/``detection_s``: the first
    flagged window (start) of whichever criterion was met first, and when it was met (None if
    neither was). ``torque_band_ratio``, ``tracking_band_m``, ``saturation_fraction``,
    ``port_power_W``: the largest window value of each test; ``growth_rate_per_s``: the
    largest rate (1/s) at which the hand's deviation from the ideal object grew over
    ``growth_windows`` windows in a row above the floors (NaN: never above them, or no ideal
    run); the criterion's thresholds are beside them in ``criterion``. ``run_length_s``:
    simulated time; ``conclusive``: long enough for the criterion. ``safe_stop_s``: when the
    passivity observer's safe stop ended the run (a controlled end; the tests cover the run
    up to it)."""

    stable: bool
    reason: str
    bounded: bool
    oscillating: bool
    onset_s: float | None
    detection_s: float | None
    torque_band_ratio: float
    tracking_band_m: float
    saturation_fraction: float
    port_power_W: float
    run_length_s: float
    conclusive: bool
    safe_stop_s: float | None = None
    growing: bool = False
    growth_rate_per_s: float = float("nan")
    criterion: StabilityCriterion = field(default=DEFAULT_CRITERION)

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["criterion"] = dataclasses.asdict(self.criterion)
        return d


def criterion_text(c: StabilityCriterion = DEFAULT_CRITERION) -> str:
    """The criterion in one paragraph, for reports."""
    return (
        "A run is stable when it is bounded (finite state, joint speeds and E's tracking error "
        "within the run's limits, no MuJoCo warning) and does not oscillate: after the first "
        f"{c.skip_s:g} s, in windows of {c.window_s:g} s, a window is flagged when a joint "
        f"torque's RMS above {c.band_hz:g} Hz exceeds {100 * c.torque_band_ratio:g} % of its "
        f"limit, or the RMS of E's tracking error above {c.band_hz:g} Hz exceeds "
        f"{1e3 * c.tracking_band_m:g} mm, or a torque is at {100 * c.saturation_level:g} % "
        "of its limit for more than "
        f"{100 * c.saturation_fraction:g} % of the window, or the operator's hand port "
        f"receives energy beyond what the virtual object returned at more than "
        f"{c.port_power_W:g} W; {c.sustain_windows} consecutive flagged windows "
        f"({c.sustain_s:g} s) are a sustained oscillation (a limit cycle). Nor may it grow: "
        "the operator's hand against the same operator handling the ideal virtual object "
        f"(position, orientation), its RMS about the mean in windows of {c.growth_window_s:g} "
        f"s, must not grow at {c.growth_rate:g} /s or faster (a factor "
        f"{np.exp(c.growth_rate * c.growth_window_s):.3g} per window) {c.growth_windows} "
        f"windows in a row above {1e3 * c.growth_floor_m:g} mm or "
        f"{np.degrees(c.growth_floor_rad):.2g} deg (a growing oscillation: an unstable mode "
        "below the band)."
    )


def _highpass(x: np.ndarray, fs: float, band_hz: float) -> np.ndarray:
    """scipy.signal's zero-phase 4th-order Butterworth high-pass (sosfiltfilt), bit for bit,
    without importing scipy.signal (odv.experiments.zero_phase)."""
    from odv.experiments.zero_phase import butter_highpass, highpass

    if band_hz >= 0.45 * fs:
        return np.zeros_like(x)
    sos, _ = butter_highpass(4, band_hz, fs)
    pad = min(x.shape[0] - 1, 3 * 2 * sos.shape[0] + 1)
    return highpass(x, 4, band_hz, fs, max(pad, 0))


def _tau_limit(result: RunResult) -> np.ndarray:
    from odv.experiments.scenario import robot_summary

    return robot_summary(result.scenario.robot).tau_max


def verdict(
    run: RunResult | RunLog,
    criterion: StabilityCriterion = DEFAULT_CRITERION,
    tau_limit: np.ndarray | None = None,
    ideal: IdealResult | None = None,
) -> Verdict:
    """The stability of a run (a RunResult, or a bare RunLog with ``tau_limit``, N m per
    joint): bounded and not oscillating, by ``criterion`` (module doc). ``ideal``: the same
    operator with the ideal virtual object, for the growth test; for a RunResult it is
    simulated when not given, for a bare RunLog the growth test needs it."""
    c = criterion
    safe_stop = None
    end = np.inf  # the growth test's end: a stop (supervisor or safe stop) ends rendering
    if isinstance(run, RunLog):
        log, diverged, why = run, False, ""
        if tau_limit is None:
            raise ParameterError("tau_limit", "is needed with a bare RunLog (N m per joint)")
    else:
        log, diverged = run.log, run.diverged
        why = f"{run.divergence_reason} at {run.divergence_time:.3f} s" if diverged else ""
        tau_limit = _tau_limit(run) if tau_limit is None else tau_limit
        safe_stop = run.safe_stop_time
        end = _rendering_end(run)
        if ideal is None:
            from odv.experiments.runner import simulate_ideal

            ideal = simulate_ideal(run.scenario)
    limit = np.asarray(tau_limit, dtype=float).reshape(-1)
    t = log["t"]
    run_length = float(t[-1]) if t.size else 0.0
    tau = log.joints("tau")
    finite = bool(np.isfinite(tau).all() and np.isfinite(log.joints("q")).all())
    bounded = not diverged and finite
    if not why and not finite:
        why = "non-finite torque or joint position in the log"
    conclusive = run_length >= c.min_length_s - 1e-9
    flags, values = _window_tests(log, t, tau, limit, c)
    onset = detection = None
    first_test = ""
    streak = 0
    for w, f in enumerate(flags):
        streak = streak + 1 if f.any() else 0
        if streak == c.sustain_windows:
            w0 = w - c.sustain_windows + 1
            onset = c.skip_s + w0 * c.window_s
            detection = c.skip_s + (w + 1) * c.window_s
            first_test = TESTS[int(np.flatnonzero(flags[w0])[0])]
            break
    g = _growth(log, ideal, min(end, run_length), c) if finite else _Growth()
    growing = g.detection_s is not None
    if g.detection_s is not None and (detection is None or g.detection_s < detection):
        onset, detection = g.onset_s, g.detection_s
        reason_osc = (f"growing oscillation ({g.what} against the ideal object, "
                      f"{g.span_rate:.2f} /s) from {onset:.2f} s, detected at {detection:.2f} s")
    else:
        reason_osc = (f"sustained oscillation ({first_test}) from {onset:.2f} s, detected at "
                      f"{detection:.2f} s") if onset is not None else ""
    oscillating = onset is not None
    reason = why if not bounded else reason_osc
    return Verdict(
        stable=bounded and not oscillating, reason=reason, bounded=bounded,
        oscillating=oscillating, onset_s=onset, detection_s=detection,
        torque_band_ratio=values[0], tracking_band_m=values[1], saturation_fraction=values[2],
        port_power_W=values[3],
        run_length_s=run_length, conclusive=conclusive, safe_stop_s=safe_stop,
        growing=growing, growth_rate_per_s=g.rate, criterion=c)


def _rendering_end(run: RunResult) -> float:
    """When the robot stopped rendering the virtual object: the passivity observer's safe
    stop or the supervisor's first stop (inf: it never did)."""
    end = np.inf if run.safe_stop_time is None else run.safe_stop_time
    events = [e.time for e in run.supervisor_events if e.kind == "fault"]
    return min([end, *events])


def hand_deviation(log: RunLog, ideal: IdealResult) -> tuple[np.ndarray, np.ndarray,
                                                             np.ndarray]:
    """The operator's hand against the ideal-object run at the log's times: (t, position
    p_OH - p_OH,ideal (n, 3) m, orientation: the rotation vector of R_OH R_OH,ideal^T (n, 3)
    rad, in O)."""
    from odv.spatial.rotation import R_from_quat, so3_log

    t = log["t"]
    k = np.clip(np.searchsorted(ideal.t, t - 1e-9), 0, ideal.t.size - 1)
    p = np.column_stack([log["x_H"], log["y_H"], log["z_H"]]) - ideal.p_OH[k]
    R = R_from_quat(log.group("qw_H", 4)) @ np.swapaxes(R_from_quat(ideal.q_OH[k]), -1, -2)
    return t, p, so3_log(R)


@dataclass(frozen=True)
class _Growth:
    """The growth test's outcome: the largest rate (1/s) sustained over growth_windows
    windows above the floors (NaN: none); for the first span that meets the criterion, what
    grew, its first window's start, its last window's end (s) and its rate (1/s)."""

    rate: float = float("nan")
    what: str = ""
    onset_s: float | None = None
    detection_s: float | None = None
    span_rate: float = float("nan")


def _growth(log: RunLog, ideal: IdealResult | None, end: float,
            c: StabilityCriterion) -> _Growth:
    """The growth test (module doc) on the run up to ``end`` s (none without an ideal run)."""
    if ideal is None or log.n < 4:
        return _Growth()
    t, dp, dr = hand_deviation(log, ideal)
    N, Tw = c.growth_windows, c.growth_window_s
    n_win = max(int(np.floor((end - c.skip_s) / Tw + 1e-9)), 0)
    best, hit = float("nan"), _Growth()
    for what, x, floor in (("hand position", dp, c.growth_floor_m),
                           ("hand orientation", dr, c.growth_floor_rad)):
        env = np.zeros(n_win)  # the RMS about the window's mean
        for w in range(n_win):
            sel = (t > c.skip_s + w * Tw) & (t <= c.skip_s + (w + 1) * Tw)
            if sel.sum() >= 2:
                y = x[sel] - x[sel].mean(axis=0)
                env[w] = np.sqrt(np.mean(np.sum(y * y, axis=1)))
        above = env >= floor
        for w in range(N, n_win):  # the span of windows w - N .. w, all above the floor
            if not above[w - N:w + 1].all():
                continue
            r = float(np.min(np.log(env[w - N + 1:w + 1] / env[w - N:w]))) / Tw
            best = r if not best >= r else best  # a NaN-safe max
            done = c.skip_s + (w + 1) * Tw
            if r >= c.growth_rate and (hit.detection_s is None or done < hit.detection_s):
                hit = _Growth(r, what, c.skip_s + (w - N) * Tw, done, r)
    return dataclasses.replace(hit, rate=best)


def _window_tests(log: RunLog, t: np.ndarray, tau: np.ndarray, limit: np.ndarray,
                  c: StabilityCriterion) -> tuple[np.ndarray, list[float]]:
    """Per window (rows) whether each test of TESTS fired (columns), and the largest value
    of each test over the windows."""
    n_tests = len(TESTS)
    if t.size < 4 or not np.isfinite(tau).all():
        return np.zeros((0, n_tests), dtype=bool), [float("nan")] * n_tests
    fs = 1.0 / float(np.median(np.diff(t)))
    hp_tau = _highpass(tau, fs, c.band_hz)
    err = np.stack([log[f"{a}_E"] - log[f"{a}_E_ref"] for a in "xyz"], axis=1)
    hp_err = _highpass(np.nan_to_num(err), fs, c.band_hz)
    at_limit = np.abs(tau) >= c.saturation_level * limit
    e_vim, e_port = log["vim_energy"], log["port_energy"]
    thresholds = np.array([c.torque_band_ratio, c.tracking_band_m, c.saturation_fraction,
                           c.port_power_W])
    n_win = max(int(np.floor((t[-1] - c.skip_s) / c.window_s + 1e-9)), 0)
    values = np.zeros((n_win, n_tests))
    for w in range(n_win):
        t0 = c.skip_s + w * c.window_s
        sel = (t > t0) & (t <= t0 + c.window_s)
        if sel.sum() < 2:
            continue
        i0, i1 = np.flatnonzero(sel)[[0, -1]]
        values[w] = (
            np.max(np.sqrt(np.mean(hp_tau[sel] ** 2, axis=0)) / limit),
            np.sqrt(np.sum(np.mean(hp_err[sel] ** 2, axis=0))),
            np.max(np.mean(at_limit[sel], axis=0)),
            ((e_vim[i1] - e_vim[i0]) - (e_port[i1] - e_port[i0])) / c.window_s,
        )
    largest = [float(x) for x in values.max(axis=0)] if n_win else [float("nan")] * n_tests
    return values > thresholds, largest
