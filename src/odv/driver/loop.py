"""The driver loop: one loop for the simulated plant and a real robot.

Each period::

    robot.read()            -> t, q, qd          (blocks until the robot's next state)
    sensor.poll()           -> ^E F_m, its sample counter
    supervised cycle        -> tau               (odv.safety.SupervisedControlCycle on
                                                  odv.cycle.ControlCycle)
    robot.write(tau)        (or robot.write_targets(q_cmd, qd_cmd): the position interface)
    log row, deadline check

Start: the robot is read while it holds itself still (before torque control), the F/T
sensor's readings over ``tare_time`` are averaged and its offset taken out so that it reads
the static wrench of the object the observer assumes (the tare), and the cycle is reset
there (the virtual object where the real one is, a zero estimate). The tare takes finite
readings only: a NaN (a sample the sensor flags faulty, odv.driver.netft) starts it over, and
none usable within ``still_timeout`` refuses the start. During the run a NaN reading goes
to the cycle as it is: the cycle refuses it (odv.cycle: its safe output, counted), and the
supervisor stops and holds the robot on it (fault ``ft_nonfinite``) until healthy samples
have come for its ``recovery_time``.

Stop: after ``duration`` (the motion finished), or when the run ends early (the supervisor
latched, the deadline missed, the plant diverged, a SIGINT or SIGTERM: Ctrl-C,
``interrupted``), the robot stops as the supervisor stops it at a fault
(odv.safety.SupervisedControlCycle.stop: on a robot model with joint limits every joint
brought to rest by one jerk-limited profile within them, E's stop otherwise), from the
period after the last one rendered, and is held ``hold_time`` after the stop's end (a stop
under way, a fault's, goes on instead); then the robot is told the motion is finished (a
Franka then holds its position itself); a second signal during that stop ends it at once
(the robot is told the motion is finished). A period whose compute time (state in to torque out)
exceeds ``deadline`` is counted; ``max_overruns`` in a row end the run.

What a robot and a sensor must provide (:class:`Robot`, :class:`Sensor`); the simulated
plant (odv.driver.sim) and the Franka adapter (odv.driver.franka) are the two robots, the
simulated sensor and the Net F/T client (odv.driver.netft, mounted by
odv.driver.mount.MountedSensor) the two sensors.
"""

from __future__ import annotations

import dataclasses
import gc
import signal
import threading
import time
from collections.abc import Callable
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from odv import validation as val
from odv.cycle import S_F_BA_B_HAT, S_P_REF, ControlCycle
from odv.errors import ParameterError
from odv.safety.supervised import SupervisedControlCycle
from odv.safety.supervisor import SupervisorParams

Array = NDArray[np.float64]

__all__ = ["Robot", "Sensor", "DriverParams", "DriverResult", "run_driver", "static_wrench_E",
           "stop_time_bound", "MODES", "HELD_QD", "HELD_DWELL", "MAX_STOP_TIME"]

#: a period's mode: the supervisor's (normal, stopping, holding, latched), "hold" (the
#: loop's end of the run: its stop and hold), "unsupervised" (the bare cycle)
MODES = ("normal", "stopping", "holding", "latched", "hold", "unsupervised")

#: the longest end-of-run stop the loop waits for (s; a longer one is cut, the robot then
#: holds itself): an FR3 needs 0.27 s from its datasheet joint speeds
MAX_STOP_TIME = 1.0

#: held: the supervisor holding (its stop finished, the hold law active) and every joint
#: slower than HELD_QD (rad/s; about 1 cm/s at E on an FR3's reach), for HELD_DWELL s on end
#: (a settling time's dwell: an operator who goes on pulling can overpower a held arm later)
HELD_QD = 0.02
HELD_DWELL = 0.05

#: the longest run (s), as a scenario's run.duration: a day
MAX_DURATION = 86400.0
#: the largest tare bound (N or N m): beyond any F/T sensor's range
MAX_TARE = 1e4
#: the longest tare, hold and wait for a still robot (s): the robot waits on them
MAX_WAIT = 60.0


class Robot(Protocol):
    """An arm, as the loop sees it (joint order of odv's robot model). ``interfaces``: what
    it takes, "torque" (:meth:`write`) and/or "position" (:meth:`write_targets`: targets
    for its own joint position servo)."""

    n: int
    interfaces: tuple[str, ...]

    def read_idle(self) -> tuple[float, Array, Array]:
        """(t, q, qd) while the robot holds itself (before :meth:`start`)."""
        ...

    def start(self) -> None:
        """Switch to torque control (the loop writes every period from now on)."""
        ...

    def read(self) -> tuple[float, Array, Array]:
        """(t [s, the robot's clock], q [rad], qd [rad/s]) of the next period; blocks."""
        ...

    def write(self, tau: Array) -> None:
        """The joint torques of this period (N m), odv's convention (gravity included)."""
        ...

    def write_targets(self, q_cmd: Array, qd_cmd: Array) -> None:
        """The joint position (rad) and velocity (rad/s) targets of this period."""
        ...

    def finish(self) -> None:
        """End torque control cleanly (the robot holds itself); idempotent."""
        ...

    def log(self, k: int) -> int:
        """Period k's log row, written by the robot when it knows more than the loop (the
        simulator's truth); 0, or a divergence code. A real robot returns -1: the loop
        writes the row itself."""
        ...


class Sensor(Protocol):
    """A wrist F/T sensor: ``wrench`` is ^E F_m (the wrench the robot applies to the object,
    at E, in E; N and N m), ``seq`` its sample counter."""

    wrench: Array

    @property
    def seq(self) -> int: ...

    def poll(self) -> bool:
        """Take the samples waiting (no blocking); whether a new one arrived."""
        ...


@dataclasses.dataclass(frozen=True)
class DriverParams:
    """The loop's own settings (SI units).

    duration: how long odv renders the virtual object [s]. tare_time: the F/T readings
    averaged for the tare [s] (0: one reading), taken while every joint is slower than
    still_qd [rad/s], waiting up to still_timeout [s] for that. hold_time: the robot held
    after the end-of-run stop, before the robot takes over [s]. deadline: the
    compute budget of one period, state in to torque out [s]. max_overruns: periods over the
    deadline in a row that end the run. max_tare_force, max_tare_moment: the largest offset
    the tare takes out of the sensor, |f| [N] and |n| [N m]; a larger one refuses the start
    (someone pressing on the object, a sensor not biased, an observer's object that is not
    the one held: each would be taken for the sensor's offset and rendered as no push).
    """

    duration: float = 4.0
    tare_time: float = 0.1
    hold_time: float = 0.2
    deadline: float = 0.0008
    max_overruns: int = 5
    still_qd: float = 0.01
    still_timeout: float = 5.0
    max_tare_force: float = 20.0
    max_tare_moment: float = 2.0

    def __post_init__(self) -> None:
        val.positive("duration", self.duration, "s")
        for key, unit in (("max_tare_force", "N"), ("max_tare_moment", "N m")):
            val.positive(key, getattr(self, key), unit)
            if getattr(self, key) > MAX_TARE:
                raise ParameterError(key, f"must be <= {MAX_TARE:g} {unit} (beyond any F/T "
                                     "sensor's range)", getattr(self, key))
        val.nonnegative("tare_time", self.tare_time, "s")
        val.nonnegative("hold_time", self.hold_time, "s")
        val.positive("deadline", self.deadline, "s")
        val.positive("still_qd", self.still_qd, "rad/s")
        val.positive("still_timeout", self.still_timeout, "s")
        if not isinstance(self.max_overruns, int) or self.max_overruns < 1:
            raise ParameterError("max_overruns", "must be an integer >= 1", self.max_overruns)
        if self.duration > MAX_DURATION:
            raise ParameterError("duration", f"must be <= {MAX_DURATION:g} s", self.duration)
        for key in ("tare_time", "hold_time", "still_timeout"):
            if getattr(self, key) > MAX_WAIT:
                raise ParameterError(key, f"must be <= {MAX_WAIT:g} s (the robot waits on it)",
                                     getattr(self, key))

    def check_size(self, dt: float) -> None:
        """Refuse a run whose log (every period, in memory) exceeds the ``log_rows`` limit at
        the control period ``dt`` (before anything moves)."""
        periods = (round(self.duration / dt) + round(self.hold_time / dt)
                   + round(MAX_STOP_TIME / dt))
        val.within_limit("log_rows", periods, "duration", self.duration,
                         "(duration + hold_time + the stop's 1 s) / control_dt =",
                         reason="the driver logs every period in memory, about 0.4 kB "
                         "each: a shorter run")


@dataclasses.dataclass
class DriverResult:
    """What a run of the loop produced.

    ``t``, ``compute`` (s: state in to torque out), ``period`` (s: wall time between two
    states, the round trip on a real robot), ``mode`` (index into MODES), ``ft_seq`` per
    period; ``q``, ``qd`` the joints as read, ``tau`` the torque written, ``q_cmd`` the
    position targets written (zeros with the torque interface); ``stop_reason`` ("" when
    the run ended as planned), ``bias`` (the tare removed from the sensor, N and N m),
    ``overruns`` (periods over the deadline), ``failed`` (the
    robot or its link raised: ``stop_reason`` says what), ``events`` (the supervisor's),
    ``interrupted`` (the signal, SIGINT or SIGTERM, that stopped the run; 0: none).
    """

    t: Array
    compute: Array
    period: Array
    mode: NDArray[np.int8]
    ft_seq: NDArray[np.int64]
    p_E: Array
    p_E_ref: Array
    F_m_E: Array
    F_Ba_B_hat: Array
    tau: Array
    q: Array
    qd: Array
    q_cmd: Array
    n: int = 0
    stop_reason: str = ""
    bias: Array = dataclasses.field(default_factory=lambda: np.zeros(6))
    overruns: int = 0
    failed: bool = False
    events: list = dataclasses.field(default_factory=list)
    interrupted: int = 0

    def trim(self) -> DriverResult:
        """The arrays cut to the periods run."""
        k = self.n
        for f in ("t", "compute", "period", "mode", "ft_seq", "p_E", "p_E_ref", "F_m_E",
                  "F_Ba_B_hat", "tau", "q", "qd", "q_cmd"):
            setattr(self, f, getattr(self, f)[:k])
        return self

    def held_after(self, t: float, qd_max: float = HELD_QD, dwell: float = HELD_DWELL,
                   mode: str = "holding") -> float | None:
        """The time from t to the first period from which the robot is held (:data:`HELD_QD`)
        for ``dwell`` s, every period; None if it never is. ``mode``: the supervisor's
        "holding" after a fault, "hold" after the end-of-run stop."""
        k0 = int(np.searchsorted(self.t[: self.n], t - 1e-9))
        held = (self.mode[k0:self.n] == MODES.index(mode)) & \
            (np.abs(self.qd[k0:self.n]).max(axis=1) < qd_max)
        tt = self.t[k0:self.n]
        run_start = None
        for i in range(len(held)):
            if not held[i]:
                run_start = None
                continue
            if run_start is None:
                run_start = i
            if tt[i] - tt[run_start] >= dwell - 1e-9:
                return float(tt[run_start] - t)
        return None

    def figures(self) -> dict[str, float]:
        """Figures of merit from the loop's own signals (no simulator truth needed): E's
        excursion from its start (RMS and peak, m), the tracking error (RMS, m), the
        estimated operator force (RMS of |f|, N), the peak torque (N m)."""
        run = self.mode[: self.n] != MODES.index("hold")
        p, r = self.p_E[run], self.p_E_ref[run]
        d = np.linalg.norm(p - p[0], axis=1) if len(p) else np.zeros(1)
        e = np.linalg.norm(p - r, axis=1) if len(p) else np.zeros(1)
        f = np.linalg.norm(self.F_Ba_B_hat[run, :3], axis=1) if len(p) else np.zeros(1)
        return {"excursion_rms_m": float(np.sqrt(np.mean(d ** 2))),
                "excursion_peak_m": float(d.max()),
                "tracking_rms_m": float(np.sqrt(np.mean(e ** 2))),
                "operator_force_rms_N": float(np.sqrt(np.mean(f ** 2))),
                "peak_torque_Nm": float(np.abs(self.tau[: self.n]).max())}


def stop_time_bound(qd0: Array, accel: Array, jerk: Array) -> float:
    """The shortest time in which joints moving at qd0 (rad/s) can be brought to rest within
    the per-joint deceleration limits ``accel`` (rad/s^2) and jerk limits ``jerk``
    (rad/s^3), starting from zero deceleration: each joint's time-optimal jerk-limited stop,
    |qd0| / a + a / j (the deceleration ramped up at j, held at a, ramped down), or
    2 sqrt(|qd0| / j) when |qd0| < a^2 / j (a never reached); the slowest joint's. What a
    robot's datasheet limits allow, whatever the controller does."""
    v = np.abs(np.asarray(qd0, dtype=float))
    a, j = np.asarray(accel, dtype=float), np.asarray(jerk, dtype=float)
    T = np.where(v * j >= a * a, v / a + a / j, 2.0 * np.sqrt(v / j))
    return float(T.max()) if T.size else 0.0


def static_wrench_E(cycle: ControlCycle, q: Array) -> Array:
    """^E F_m holding the observer's object at rest at q: its weight carried at B, in E."""
    ob = cycle.observer.params
    st = cycle.robot.evaluate(q)
    f_E = st.R_OE.T @ (-ob.mass * np.asarray(ob.gravity_O, dtype=float))
    n_E = np.cross(np.asarray(ob.p_EB_E, dtype=float), f_E)
    return np.concatenate([f_E, n_E])


def _tare_samples(robot: Robot, sensor: Sensor, params: DriverParams):
    """The F/T readings over ``tare_time`` with the robot still (|qd| below ``still_qd`` on
    every joint) and every reading finite (a sample the sensor flags faulty, NaN, starts the
    tare over), waiting up to ``still_timeout`` for that; the last (t, q, qd)."""
    t, q, qd = robot.read_idle()
    samples: list[Array] = []
    t_give_up = time.perf_counter() + params.still_timeout
    t_first = 0.0
    fresh = True  # the reading at hand is taken without a poll (the start, after a motion)
    while True:
        if np.abs(qd).max() > params.still_qd:
            samples.clear()
            fresh = True
            if time.perf_counter() > t_give_up:
                raise RuntimeError(f"the robot is moving (|qd| up to {np.abs(qd).max():.3g} "
                                   "rad/s): the tare needs the object held still")
        elif (fresh and not samples) or sensor.poll():
            fresh = False
            if not np.isfinite(sensor.wrench).all():  # a sample the sensor flags: start over
                samples.clear()
            else:
                if not samples:
                    t_first = time.perf_counter()
                samples.append(sensor.wrench.copy())
        if samples and time.perf_counter() - t_first >= params.tare_time:
            return t, q, qd, samples
        if not samples and time.perf_counter() > t_give_up:  # flagged, then none or silent
            raise RuntimeError("the F/T sensor gave no usable reading for the tare within "
                               f"{params.still_timeout:g} s (its samples flagged faulty, or "
                               "not finite): check the sensor")
        time.sleep(0.001)
        t, q, qd = robot.read_idle()


def _warm_up(cycle: ControlCycle, sup: SupervisedControlCycle | None,
             stopper: SupervisedControlCycle, q: Array, F: Array) -> None:
    """Every path of a period run once before the robot is handed over (loading or compiling
    a kernel in the first period would stall the robot); the caller resets afterwards."""
    cycle.reset(q, F)
    qd = np.zeros_like(q)
    X = np.zeros(24)
    X[3:12] = np.eye(3).ravel()
    for _ in range(3):
        cycle.step(q, qd, F)
        cycle.observe(q, qd, F)
        cycle.control(q, qd, X, use_estimate=False)
        cycle.hold(qd)
        cycle.robot.evaluate(q)
    if sup is not None:  # a normal period, then a stale sensor: the stop and the hold
        sup.start(q)
        for k in range(sup.params.stale_cycles + 5):
            sup.step(q, qd, F, k * cycle.dt, 0)
    stopper.start(q)  # the end-of-run stop, from a moving arm
    stopper.stop(q, np.full_like(q, 0.01), 0.0)
    for k in range(3):
        stopper.step(q, qd, F, k * cycle.dt, k)


class _Deferred:
    """SIGINT and SIGTERM while the robot is driven: the first one is noted (``caught``) and
    the loop stops the robot and holds it as at the end of the run; another one during that
    stop acts at once, as the handler before (Python's KeyboardInterrupt; odv's commands:
    odv.cli.main). Only in the main thread (the only one signals reach), and not for a
    signal the program ignores; :meth:`restore` puts the handlers back."""

    def __init__(self) -> None:
        self.caught = 0
        self._previous: dict[int, object] = {}
        if threading.current_thread() is not threading.main_thread():
            return
        for signum in (signal.SIGINT, signal.SIGTERM):
            if signal.getsignal(signum) in (signal.SIG_IGN, None):  # ignored: left so
                continue
            self._previous[signum] = signal.signal(signum, self._note)

    def _note(self, signum: int, frame: object) -> None:
        if self.caught:  # a second one: at once
            self.restore()
            signal.raise_signal(signum)
            return
        self.caught = signum

    def restore(self) -> None:
        previous, self._previous = self._previous, {}
        for signum, handler in previous.items():
            signal.signal(signum, handler)  # type: ignore[arg-type]


def _alloc(steps: int, n: int) -> DriverResult:
    z = np.zeros
    return DriverResult(z(steps), z(steps), z(steps), z(steps, np.int8), z(steps, np.int64),
                        z((steps, 3)), z((steps, 3)), z((steps, 6)), z((steps, 6)),
                        z((steps, n)), z((steps, n)), z((steps, n)), z((steps, n)))


def run_driver(cycle: ControlCycle, robot: Robot, sensor: Sensor, params: DriverParams,
               supervisor: SupervisorParams | None = None,
               on_period: Callable[[int, float], None] | None = None) -> DriverResult:
    """Run the loop (module doc); ``supervisor`` None runs the bare cycle. ``on_period(k,
    t)`` is called every period after the torque is written (tests use it to inject faults;
    keep it cheap). An exception of the robot at the start propagates; during the run it
    ends the run (``failed``, ``stop_reason``), and the robot is told to finish."""
    dt, n = cycle.dt, robot.n
    params.check_size(dt)
    interface = cycle.interface
    if interface not in robot.interfaces:
        raise ValueError(f"the scenario's controller sends {interface} commands; this robot "
                         f"takes {' or '.join(robot.interfaces)} commands")
    position = interface == "position"
    # ---------------------------------------------------------------- start: tare, reset
    t, q, qd, samples = _tare_samples(robot, sensor, params)
    F_static = static_wrench_E(cycle, q)
    bias = np.mean(samples, axis=0) - F_static
    f_off, n_off = float(np.linalg.norm(bias[:3])), float(np.linalg.norm(bias[3:]))
    if not (f_off <= params.max_tare_force and n_off <= params.max_tare_moment):
        raise RuntimeError(f"the tare would take {f_off:.3g} N and {n_off:.3g} N m out of the "
                           f"sensor (at most {params.max_tare_force:g} N and "
                           f"{params.max_tare_moment:g} N m): is something pressing on the "
                           "object, the sensor not biased, or the observer's object not the "
                           "one held?")
    sup = None if supervisor is None else SupervisedControlCycle(cycle, supervisor)
    # the end-of-run stop: the supervisor's (without one, the same stop with no checks)
    stopper = sup or SupervisedControlCycle(cycle, SupervisorParams(enabled=False))
    _warm_up(cycle, sup, stopper, q, F_static)
    cycle.reset(q, F_static)
    stopper.start(q)
    steps = int(round(params.duration / dt))
    hold_steps = int(round(params.hold_time / dt))
    end_steps = hold_steps + int(round(MAX_STOP_TIME / dt))
    res = _alloc(steps + end_steps, n)
    res.bias = bias
    F = np.zeros(6)
    tau_out = np.zeros(n)  # the unsupervised cycle's torque: nothing allocated per period
    p_ref = cycle.S[S_P_REF:S_P_REF + 3]
    F_hat = cycle.S[S_F_BA_B_HAT:S_F_BA_B_HAT + 6]
    hold_mode = MODES.index("hold")
    unsup_mode = MODES.index("unsupervised")
    mode_index = {m: i for i, m in enumerate(MODES)}
    overruns = 0
    holding = False
    stop_begun = False
    hold_left, end_left = hold_steps, end_steps
    k = 0
    t_prev = time.perf_counter()
    gc.collect()
    gc.freeze()
    gc.disable()
    signals = _Deferred()
    try:
        robot.start()
        while True:
            if not holding and k >= steps:
                holding = True
            if holding and (hold_left <= 0 or end_left <= 0):
                break
            try:
                t, q, qd = robot.read()
            except Exception as err:  # the robot or its link failed: the run ends here
                res.stop_reason, res.failed = str(err), True
                break
            t0 = time.perf_counter()
            sensor.poll()
            np.subtract(sensor.wrench, bias, out=F)
            if holding:  # the end of the run: the stop, then the hold
                if not stop_begun:
                    stop_begun = True
                    stopper.stop(q, qd, t, res.stop_reason or "end of run")
                tau = stopper.step(q, qd, F, t, sensor.seq)
                end_left -= 1
                if stopper.mode != "stopping":
                    hold_left -= 1
                mode = hold_mode
            elif sup is not None:
                tau = sup.step(q, qd, F, t, sensor.seq)
                mode = mode_index[sup.mode]
            else:
                tau = cycle.step(q, qd, F, tau_out)
                mode = unsup_mode
            try:
                if position:
                    if holding and stopper.supervisor.joint_stop:  # the stop's own targets
                        q_cmd, qd_cmd = stopper.joint_reference
                    else:
                        q_cmd, qd_cmd = cycle.q_cmd, cycle.qd_cmd
                    robot.write_targets(q_cmd, qd_cmd)
                else:
                    robot.write(tau)
            except Exception as err:
                res.stop_reason, res.failed = str(err), True
                break
            t1 = time.perf_counter()
            res.t[k], res.compute[k], res.period[k] = t, t1 - t0, t0 - t_prev
            t_prev = t0
            res.mode[k], res.ft_seq[k] = mode, sensor.seq
            res.q[k], res.qd[k], res.F_m_E[k] = q, qd, F
            if position:  # targets went out, no torque (the joint stop computes one)
                res.q_cmd[k], res.tau[k] = q_cmd, 0.0
            else:
                res.tau[k] = tau
            res.p_E_ref[k] = p_ref
            res.F_Ba_B_hat[k] = F_hat
            code = robot.log(k)
            k += 1
            if on_period is not None:
                on_period(k, t)
            if holding:
                continue
            if code > 0:
                res.stop_reason = f"the plant diverged (code {code})"
                holding = True
            overruns = overruns + 1 if t1 - t0 > params.deadline else 0
            if overruns:
                res.overruns += 1
            if overruns >= params.max_overruns:
                res.stop_reason = (f"{overruns} periods in a row over the "
                                   f"{params.deadline * 1e3:g} ms deadline")
                holding = True
            if sup is not None and sup.mode == "latched":
                res.stop_reason = "the supervisor latched"
                holding = True
            if signals.caught:
                res.stop_reason = f"stopped by {signal.Signals(signals.caught).name}"
                res.interrupted = signals.caught
                holding = True
    finally:
        signals.restore()
        gc.enable()
        gc.unfreeze()
        robot.finish()
    res.n = k
    # E's measured pose, from the nominal model (outside the loop: no allocation there)
    for i in range(k):
        res.p_E[i] = cycle.robot.evaluate(res.q[i]).p_OE
    res.events = list(stopper.supervisor.events)
    return res.trim()
