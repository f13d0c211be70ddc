"""The supervised closed loop, with fault injection: the compiled kernels, the rest in Python.

Per control period k (the same kernels as odv.experiments.runner.run_scenario):

    plant faults on the torque and the scene      (odv.experiments.faults.PlantFaults)
    ->  run.plant_period()                          plant, F/T sample, encoders (compiled)
    ->  sensor faults on the stamped F/T stream     (odv.experiments.faults.StampedStream)
    ->  parameter faults                            (odv.experiments.faults.ParameterFaults)
    ->  the supervised cycle, tau into the plant    (odv.safety.SupervisedControlCycle;
                                                     the bare cycle when the supervisor is off)
    ->  run.log_period(k)                           log row, divergence check (compiled)

After the passivity observer's safe stop the run goes on holding for
odv.experiments.runner.HOLD_AFTER_STOP s, as the unsupervised one does.
The log's F/T column (``F_m_E_meas_*``) is the reading the cycle got (faults included); its
torque column is the commanded torque (a torque-saturation fault clips what the plant gets).
The supervisor's mode of every logged period, its events and fault counts and the final mode
go into the :class:`odv.experiments.runner.RunResult`; ``contacts`` sums MuJoCo's contacts.
Without ``supervisor.points_E`` a scenario with its own object (``[object] mass = ...``) has
the speeds of its E, H, B and G limited (the default points are those of the paper's rod).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from odv.experiments.faults import (
    Fault,
    ParameterFaults,
    PlantFaults,
    StampedStream,
    apply_to_scenario,
)
from odv.experiments.layout import object_points_E
from odv.experiments.runner import LAST_TIMING, SAFE_STOP, RunResult, prepare
from odv.experiments.scenario import Scenario
from odv.safety.supervised import SupervisedControlCycle
from odv.safety.supervisor import SupervisorParams

__all__ = ["run_supervised", "supervisor_params"]


def supervisor_params(scenario: Scenario) -> SupervisorParams:
    """The scenario's supervisor with the points whose speed it checks: its
    ``supervisor.points_E``, else the scenario's object's E, H, B and G (the paper's rod's E,
    H, B and far end for the default object on the SCARA)."""
    sp = scenario.supervisor
    if sp.points_E is None:
        o = scenario.object
        pts = object_points_E() if o.is_default and scenario.robot.model == "scara" \
            else [np.zeros(3), o.p_EH_E, o.p_EB, o.p_EG_E]
        sp = sp.replace(points_E=pts)
    return sp


def run_supervised(scenario: Scenario, progress: Callable[[float], None] | None = None,
                   faults: tuple[Fault, ...] = ()) -> RunResult:
    """Run ``scenario`` for ``scenario.run.duration`` with ``faults`` injected, supervised when
    ``scenario.supervisor.enabled``; ``progress(fraction)`` is called about a hundred times.
    A run that diverges is stopped and reported in the result, never raised."""
    t_start = time.perf_counter()
    scenario = apply_to_scenario(scenario, tuple(faults))
    run = prepare(scenario)
    rp, sp = scenario.run, supervisor_params(scenario)
    dt = rp.control_dt
    cyc, result = run.cycle, run.result
    plant: Any = run.plant  # odv.sim.plant.Plant
    supervised = None
    if sp.enabled:
        supervised = SupervisedControlCycle(cyc, sp)
        supervised.start(plant.q)
    sens = scenario.sensor
    stream = StampedStream(sens.range, sens.period_steps * dt,
                           sens.delay_samples * sens.period_steps * dt, tuple(faults))
    plant_faults = PlantFaults(plant, tuple(faults), run.IP) if faults else None
    param_faults = ParameterFaults(scenario, tuple(faults)) if faults else None
    tau, qm, qdm, F_meas = run.se("tau"), run.se("qm"), run.se("qdm"), run.F_meas
    data = plant.data
    steps, every = rp.n_steps, rp.log_every
    period = sens.period_steps
    report = max(1, steps // 100)
    modes = result.modes
    code, k = 0, 0
    t_loop = time.perf_counter()
    while k < steps:
        if plant_faults is not None:
            plant_faults.before_step(run.time, tau)
        run.plant_period()
        result.contacts += int(data.ncon)
        t = run.time
        F, seq, stamp = stream.step(F_meas, t, k % period == 0)
        if param_faults is not None:
            param_faults.apply(t, dt, cyc, supervised)
        if supervised is not None:
            tau[:] = supervised.step(qm, qdm, F, t, seq, stamp)
            if k % every == 0:
                modes.append(supervised.mode)
        else:
            tau[:] = cyc.step(qm, qdm, F)
            if cyc.interface == "position":  # the robot's own servo follows the targets
                run.se("q_cmd")[:], run.se("qd_cmd")[:] = cyc.q_cmd, cyc.qd_cmd
        F_meas[:] = F  # logged as the cycle got it
        code = run.log_period(k)
        k += 1
        if code == SAFE_STOP and result.safe_stop_time is None:  # the cycle holds from now
            steps, code = run.begin_hold(k, steps), 0
        if code:
            break
        if progress is not None and k % report == 0:
            progress(k / steps)
    LAST_TIMING.update(setup_s=t_loop - t_start, loop_s=time.perf_counter() - t_loop)
    if supervised is not None:
        sup = supervised.supervisor
        result.supervisor_events = list(sup.events)
        result.supervisor_counts = dict(sup.fault_counts)
        result.final_mode = supervised.mode
    return run.finish(code)
