"""Fault injection: wrappers around the sensor, the plant and the parameters of a run.

A :class:`StampedSensor` wraps :class:`odv.sim.sensors.ForceTorqueSensor` and carries a sample
counter and a time stamp with each reading (what a real F/T driver reports); sensor faults act
on that stamped stream. Plant faults act on the torque and the scene before a control period.
Every fault is active on [t0, t0 + duration) (``duration = inf``: until the end).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Fault:
    """``kind``: nan_burst, freeze, delay_spike, bias_jump, saturation, operator_release,
    wall_strike, torque_saturation, observer_mass, tiny_virtual_mass, none."""

    kind: str
    t0: float = 1.0
    duration: float = 0.1
    value: float = 0.0  # delay [s], bias [N], torque limit [N m], mass factor, mass [kg]
    axis: int = 0  # sensor axis or joint index

    def active(self, t: float) -> bool:
        return self.t0 <= t < self.t0 + self.duration


SENSOR_KINDS = ("nan_burst", "freeze", "delay_spike", "bias_jump", "saturation")


class StampedSensor:
    """``step(F_true, t) -> (F_meas, seq, stamp)`` with the faults applied to the stream."""

    def __init__(self, sensor, faults: tuple[Fault, ...] = ()) -> None:
        self.sensor = sensor
        self.faults = tuple(f for f in faults if f.kind in SENSOR_KINDS)
        n = 64
        self._ring = np.zeros((n, 6))
        self._ring_seq = np.zeros(n, dtype=np.int64)
        self._ring_t = np.zeros(n)
        self._k = 0
        self._out = np.zeros(6)
        self._seq = 0
        self._stamp = 0.0
        self.delay = sensor.delay

    def step(self, F_true, t: float) -> tuple[np.ndarray, int, float]:
        F = self.sensor.step(F_true)
        n = self._ring.shape[0]
        i = self._k % n
        self._ring[i] = F
        self._ring_seq[i] = self._k
        self._ring_t[i] = t - self.delay
        out, seq, stamp = F, self._k, t - self.delay
        dt = self.sensor.dt
        for f in self.faults:
            if f.kind == "bias_jump" and t >= f.t0 and f.active(t):
                out = out.copy()
                out[f.axis] += f.value
            elif not f.active(t):
                continue
            elif f.kind == "nan_burst":
                out = np.full(6, np.nan)
            elif f.kind == "freeze":
                out, seq, stamp = self._out.copy(), self._seq, self._stamp
            elif f.kind == "delay_spike":
                lag = min(n - 1, int(round(f.value / dt)))
                j = (self._k - lag) % n
                out, seq, stamp = self._ring[j].copy(), int(self._ring_seq[j]), self._ring_t[j]
            elif f.kind == "saturation":
                out = out.copy()
                out[f.axis] = self.sensor.params.range[f.axis]
        self._k += 1
        self._out[:] = out
        self._seq, self._stamp = seq, stamp
        return out, seq, stamp


class PlantFaults:
    """Faults on the plant, applied each control period before it is stepped."""

    def __init__(self, plant, faults: tuple[Fault, ...] = ()) -> None:
        self.plant = plant
        self.faults = tuple(f for f in faults if f.kind in ("operator_release", "wall_strike",
                                                            "torque_saturation"))
        self._released = False
        self._wall = False
        self._tau = np.zeros(3)

    def before_step(self, t: float, tau: np.ndarray) -> np.ndarray:
        out = self._tau
        out[:] = tau
        for f in self.faults:
            if f.kind == "operator_release" and f.active(t) and not self._released:
                self.plant.set_operator(None)
                self.plant.set_operator_wrench(np.zeros(6))
                self._released = True
            elif f.kind == "wall_strike" and f.active(t) and not self._wall:
                self._wall = True
                self.plant.enable_wall(True, wall_position(self.plant, f.value))
            elif f.kind == "wall_strike" and self._wall and not f.active(t):
                self._wall = False
                self.plant.enable_wall(False)
            elif f.kind == "torque_saturation" and f.active(t):
                j = f.axis
                out[j] = min(f.value, max(-f.value, out[j]))
        return out


def apply_to_scenario(scenario, faults: tuple[Fault, ...]):
    """The scenario with the faults that are wrong parameters from the start applied:
    ``observer_mass`` (the observer's mass times ``value``) and ``tiny_virtual_mass`` at t0 = 0
    (the virtual mass set to ``value`` kg)."""
    import dataclasses

    for f in faults:
        if f.kind == "observer_mass":
            obs = dataclasses.replace(scenario.observer, mass=scenario.observer.mass * f.value)
            scenario = scenario.replace(observer=obs)
        elif f.kind == "tiny_virtual_mass" and f.t0 <= 0.0:
            vo = dataclasses.replace(scenario.virtual_object, mass=f.value)
            scenario = scenario.replace(virtual_object=vo)
    return scenario


class ParameterFaults:
    """Parameter changes requested while running (``tiny_virtual_mass`` with t0 > 0): at t0
    the virtual mass is set to ``value`` kg through the supervisor (which may refuse it) or,
    unsupervised, directly (bumpless swap of the VIM's parameters)."""

    def __init__(self, scenario, faults: tuple[Fault, ...] = ()) -> None:
        import dataclasses

        self._pending = [
            (f.t0, dataclasses.replace(scenario.virtual_object, mass=f.value))
            for f in faults if f.kind == "tiny_virtual_mass" and f.t0 > 0.0
        ]

    def apply(self, t: float, dt: float, cycle, supervised=None) -> None:
        from odv.safety.supervised import set_virtual_params

        for item in list(self._pending):
            if t >= item[0] - 0.5 * dt:
                self._pending.remove(item)
                if supervised is not None:
                    supervised.set_virtual_params(item[1])
                else:
                    set_virtual_params(cycle, item[1])


def wall_position(plant, gap: float) -> np.ndarray:
    """The wall's centre so that its face (normal Y_O, half thickness 0.01 m) is ``gap`` m
    beyond the object's far end in +Y_O or -Y_O, on the side the far end sits from E."""
    from odv.experiments import layout as L

    R_OE, p_OE = plant.pose_OE()
    far = p_OE + R_OE @ (0.41 * L.R_EB[:, 2])
    side = math.copysign(1.0, far[1] - p_OE[1])
    return np.array([far[0], far[1] + side * (gap + 0.01 + 0.012), 0.0])


def worst_abs(x: np.ndarray) -> float:
    x = np.asarray(x, dtype=float)
    return float(np.nanmax(np.abs(x))) if x.size else 0.0
