"""Fidelity options of the simulated testbed, off by default (the rigid, ideal-actuator plant).

``[testbed]`` in a scenario. Each option adds one physical mechanism a real set-up has and the
default simulator leaves out (docs/testbed_model.md, "Fidelity options"):

* ``flange_stiffness``/``flange_damping``: the object is held through a torsional spring and
  damper at the sensor flange E (a hinge about ``flange_axis``, in E), instead of being welded
  to the last link: the two-mass model of a compliant wrist/flange. The F/T sensor at E then
  measures the spring's wrench and the encoders see the link, not the object.
* ``actuator_bandwidth_hz``: the current loop (or drive) as a first-order low-pass from the
  commanded to the applied torque, integrated at the physics rate.
* ``torque_delay_steps``: a computation and communication delay of whole control periods
  between the control cycle's torque and the drive.

The sensor's own low-pass is ``[sensor] lowpass_hz``; the operator's arm stiffness and
co-contraction are ``[operator] arm_stiffness`` and ``co_contraction``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from odv import validation as val
from odv.errors import ParameterError


@dataclass(frozen=True)
class TestbedParams:
    """Testbed fidelity options (SI units; 0 = off, the default for each)."""

    __test__ = False  # not a pytest test class

    flange_stiffness: float = 0.0  # N m/rad
    flange_damping: float = 0.0  # N m s/rad
    flange_axis: Any = (0.0, 0.0, 1.0)  # in E
    actuator_bandwidth_hz: float = 0.0
    torque_delay_steps: int = 0

    def __post_init__(self) -> None:
        s = object.__setattr__
        s(self, "flange_stiffness",
          val.nonnegative("flange_stiffness", self.flange_stiffness, "N m/rad"))
        s(self, "flange_damping",
          val.nonnegative("flange_damping", self.flange_damping, "N m s/rad"))
        axis = val.finite_array("flange_axis", self.flange_axis, (3,))
        norm = float(np.linalg.norm(axis))
        if norm < 1e-9:
            raise ParameterError("flange_axis", "must be a non-zero vector", self.flange_axis)
        s(self, "flange_axis", tuple(float(x) for x in axis / norm))
        if self.flange_damping > 0.0 and self.flange_stiffness == 0.0:
            raise ParameterError("flange_damping", "needs flange_stiffness > 0 (a rigid "
                                 "flange has no damper)", self.flange_damping)
        s(self, "actuator_bandwidth_hz",
          val.nonnegative("actuator_bandwidth_hz", self.actuator_bandwidth_hz, "Hz"))
        s(self, "torque_delay_steps", val.integer("torque_delay_steps",
                                                  self.torque_delay_steps, 0))
        if self.torque_delay_steps > 1000:
            raise ParameterError("torque_delay_steps", "must be <= 1000 control periods",
                                 self.torque_delay_steps)

    @property
    def compliant_flange(self) -> bool:
        return self.flange_stiffness > 0.0

    @property
    def is_default(self) -> bool:
        return (not self.compliant_flange and self.actuator_bandwidth_hz == 0.0
                and self.torque_delay_steps == 0)
