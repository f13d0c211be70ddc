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

and a run *oscillates* when ``sustain_windows`` consecutive windows are flagged. The verdict
reports which test fired first, when (``onset_s``: the first flagged window's start;
``detection_s``: the end of the window that completed the run of flagged windows), the largest
value of each test and the run length. A run shorter than ``skip_s + sustain_windows *
window_s`` cannot show a sustained oscillation: ``conclusive`` is then false.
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
    from odv.experiments.runner import RunResult

__all__ = ["StabilityCriterion", "Verdict", "verdict", "criterion_text", "DEFAULT_CRITERION"]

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

    def __post_init__(self) -> None:
        s = object.__setattr__
        for key in ("window_s", "band_hz", "torque_band_ratio", "tracking_band_m",
                    "port_power_W"):
            s(self, key, val.positive(key, getattr(self, key)))
        s(self, "skip_s", val.nonnegative("skip_s", self.skip_s))
        s(self, "sustain_windows", val.integer("sustain_windows", self.sustain_windows, 1))
        for key in ("saturation_level", "saturation_fraction"):
            x = val.finite(key, getattr(self, key))
            if not 0.0 < x <= 1.0:
                raise ParameterError(key, "must be in (0, 1]", getattr(self, key))
            s(self, key, x)

    @property
    def sustain_s(self) -> float:
        """How long an oscillation must last to be called one (s)."""
        return self.sustain_windows * self.window_s


DEFAULT_CRITERION = StabilityCriterion()


@dataclass(frozen=True)
class Verdict:
    """A run's stability: ``stable`` = ``bounded`` and not ``oscillating``.

    ``reason``: empty when stable, else what failed and when. ``onset_s``/``detection_s``:
    the sustained oscillation's first flagged window (start) and when the criterion was met
    (None if it was not). ``torque_band_ratio``, ``tracking_band_m``, ``saturation_fraction``,
    ``port_power_W``: the largest window value of each test (the criterion's thresholds
    beside them in ``criterion``). ``run_length_s``: simulated time; ``conclusive``: long
    enough for the criterion. ``safe_stop_s``: when the passivity observer's safe stop ended
    the run (a controlled end; the tests cover the run up to it)."""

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
        f"({c.sustain_s:g} s) are a sustained oscillation (a limit cycle)."
    )


def _highpass(x: np.ndarray, fs: float, band_hz: float) -> np.ndarray:
    from scipy.signal import butter, sosfiltfilt

    if band_hz >= 0.45 * fs:
        return np.zeros_like(x)
    sos = butter(4, band_hz, btype="highpass", fs=fs, output="sos")
    pad = min(x.shape[0] - 1, 3 * 2 * sos.shape[0] + 1)
    return sosfiltfilt(sos, x, axis=0, padlen=max(pad, 0))


def _tau_limit(result: RunResult) -> np.ndarray:
    from odv.robot.model import RobotModel

    rb = result.scenario.robot
    return np.asarray(RobotModel(rb.model, rb.joints, rb.site).tau_max, dtype=float)


def verdict(
    run: RunResult | RunLog,
    criterion: StabilityCriterion = DEFAULT_CRITERION,
    tau_limit: np.ndarray | None = None,
) -> Verdict:
    """The stability of a run (a RunResult, or a bare RunLog with ``tau_limit``, N m per
    joint): bounded and not oscillating, by ``criterion`` (module doc)."""
    c = criterion
    safe_stop = None
    if isinstance(run, RunLog):
        log, diverged, why = run, False, ""
        if tau_limit is None:
            raise ParameterError("tau_limit", "is needed with a bare RunLog (N m per joint)")
    else:
        log, diverged = run.log, run.diverged
        why = f"{run.divergence_reason} at {run.divergence_time:.3f} s" if diverged else ""
        tau_limit = _tau_limit(run) if tau_limit is None else tau_limit
        safe_stop = run.safe_stop_time
    limit = np.asarray(tau_limit, dtype=float).reshape(-1)
    t = log["t"]
    run_length = float(t[-1]) if t.size else 0.0
    tau = log.joints("tau")
    finite = bool(np.isfinite(tau).all() and np.isfinite(log.joints("q")).all())
    bounded = not diverged and finite
    if not why and not finite:
        why = "non-finite torque or joint position in the log"
    conclusive = run_length >= c.skip_s + c.sustain_s - 1e-9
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
    oscillating = onset is not None
    if not bounded:
        reason = why
    elif oscillating:
        reason = (f"sustained oscillation ({first_test}) from {onset:.2f} s, detected at "
                  f"{detection:.2f} s")
    else:
        reason = ""
    return Verdict(
        stable=bounded and not oscillating, reason=reason, bounded=bounded,
        oscillating=oscillating, onset_s=onset, detection_s=detection,
        torque_band_ratio=values[0], tracking_band_m=values[1], saturation_fraction=values[2],
        port_power_W=values[3],
        run_length_s=run_length, conclusive=conclusive, safe_stop_s=safe_stop, criterion=c)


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
