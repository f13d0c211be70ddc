"""The simulated plant as the driver loop's robot and sensor (the default of ``odv run``).

:class:`SimRobot` is the scenario's closed-loop testbed (odv.experiments.runner.prepare: the
MuJoCo plant, the operator's hand, the F/T sensor and the encoders, compiled): ``read`` runs
one control period of the plant with the last torque written (or, for a scenario with the
position interface, with the robot's own joint servo following the last targets written:
odv.sim.servo, as ``odv simulate`` runs it) and returns the encoders;
``log`` writes the simulator's log row (the truth beside every estimate, as ``odv
simulate``). :class:`SimSensor` is its F/T sensor, at E with odv's sign, a new sample every
sensor period. The loop around them is odv.driver.loop, the same as on a real robot.
"""

from __future__ import annotations

import numpy as np

from odv.experiments.runner import Run, prepare
from odv.experiments.scenario import Scenario

__all__ = ["SimRobot", "SimSensor"]


class SimRobot:
    """The scenario's plant, one control period per :meth:`read`."""

    interfaces: tuple[str, ...] = ("torque", "position")

    def __init__(self, scenario: Scenario) -> None:
        self.run: Run = prepare(scenario)
        self.n = self.run.n
        self.cycle = self.run.cycle  # the loop resets it; the log reads its workspace
        self._tau = self.run.se("tau")
        self._q_cmd, self._qd_cmd = self.run.se("q_cmd"), self.run.se("qd_cmd")
        self._k = 0

    def read_idle(self):
        r = self.run
        return r.time, r.se("qm").copy(), r.se("qdm").copy()

    def start(self) -> None:
        pass

    def read(self):
        r = self.run
        r.plant_period()
        return r.time, r.se("qm"), r.se("qdm")

    def write(self, tau: np.ndarray) -> None:
        self._tau[:] = tau

    def write_targets(self, q_cmd: np.ndarray, qd_cmd: np.ndarray) -> None:
        self._q_cmd[:] = q_cmd
        self._qd_cmd[:] = qd_cmd

    def finish(self) -> None:
        pass

    def log(self, k: int) -> int:
        if k >= self.run.log.data.shape[0] * self.run.scenario.run.log_every:
            return 0
        return self.run.log_period(k)


class SimSensor:
    """The plant's F/T sensor: ^E F_m as the simulated sensor reads it, ``seq`` counting its
    samples (one per ``[sensor] period_steps`` control periods)."""

    def __init__(self, robot: SimRobot) -> None:
        r = robot.run
        self._run = r
        self.wrench = np.asarray(r.plant.sensor_wrench_E(), dtype=float).copy()
        self._every = r.scenario.sensor.period_steps
        self._k = 0
        self.seq = 0
        self.silent = False

    def silence(self) -> None:
        """Stop the stream for good (a cable pulled): no new sample, the last one stays."""
        self.silent = True

    def poll(self) -> bool:
        if self.silent:
            return False
        self._k += 1
        self.wrench[:] = self._run.F_meas
        if (self._k - 1) % self._every == 0:
            self.seq += 1
            return True
        return False
