"""The simulated robot's own joint position servo: the vendor's inner loop of a robot driven
through a joint-position/velocity interface (``[controller] interface = "position"``).

A position-controlled arm (a UR through its servo interface, a Franka through its joint
position interface) closes its own loop: the driver sends joint targets q_cmd, qd_cmd each
control period and the robot's controller turns them into motor torques, at its own rate and
with its own model. odv's simulated robot does the same, at the physics rate, inside the
plant (odv.sim.loop.plant_period), for each joint k:

    tau_k = K_p,k (q_cmd,k - q_k) + K_d,k (qd_cmd,k - qd_k) + c_k(q, qd)      (clipped to
                                                                              the motor limit)

(without ``velocity_feedforward``, the default: K_d,k (0 - qd_k), position targets only)

c = C(q, qd) qd + g(q): the bias forces of the robot's own model with its payload as
configured (the real held object: MuJoCo's ``qfrc_bias`` of the plant). The gains place each
joint, decoupled, at the bandwidth ``bandwidth_hz`` with damping ratio ``damping_ratio`` on
its own inertia at the start, K_p,k = M_kk(q0) w^2, K_d,k = 2 zeta M_kk(q0) w,
w = 2 pi bandwidth_hz. The targets are held over the control period; q and qd are the
drive's own (true) readings. docs/position_interface.md gives the choice of gains.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

from odv import validation as val
from odv.errors import ParameterError

Array = NDArray[np.float64]

__all__ = ["JointServoParams", "servo_gains", "servo_torque"]


@dataclass(frozen=True)
class JointServoParams:
    """The simulated robot's joint position servo (``[servo]``; used only with the position
    interface): bandwidth (Hz) and damping ratio of each joint on its own inertia;
    ``velocity_feedforward``: whether the damping acts on qd_cmd - qd (else on -qd alone:
    a servo that takes position targets only, as a UR's ``servoj``)."""

    bandwidth_hz: float = 20.0
    damping_ratio: float = 1.0
    velocity_feedforward: bool = False

    def __post_init__(self) -> None:
        s = object.__setattr__
        if not isinstance(self.velocity_feedforward, bool | np.bool_):
            raise ParameterError("velocity_feedforward", "must be true or false",
                                 self.velocity_feedforward)
        s(self, "velocity_feedforward", bool(self.velocity_feedforward))
        s(self, "bandwidth_hz", val.positive("bandwidth_hz", self.bandwidth_hz, "Hz"))
        s(self, "damping_ratio", val.positive("damping_ratio", self.damping_ratio))
        if self.damping_ratio > 100.0:
            raise ParameterError("damping_ratio", "must be <= 100", self.damping_ratio)

    def check_rate(self, physics_dt: float) -> None:
        """The servo runs at the physics rate, explicitly: w h <= 0.5 keeps it well inside
        the stable range of the sampled PD loop."""
        w = 2.0 * math.pi * self.bandwidth_hz
        if w * (1.0 + 2.0 * self.damping_ratio) * physics_dt > 0.5:
            raise ParameterError("bandwidth_hz", "too high for the physics step "
                                 f"{physics_dt:g} s (2 pi f (1 + 2 zeta) physics_dt must be "
                                 "<= 0.5)", self.bandwidth_hz)


def servo_gains(params: JointServoParams, M_diag: ArrayLike) -> tuple[Array, Array, Array]:
    """K_p (N m/rad), K_d (N m s/rad) and the gain on qd_cmd (K_d or 0) per joint from the
    joints' inertias M_kk (kg m^2)."""
    m = np.asarray(M_diag, dtype=float)
    w = 2.0 * math.pi * params.bandwidth_hz
    kd = 2.0 * params.damping_ratio * m * w
    return m * w * w, kd, kd if params.velocity_feedforward else np.zeros_like(kd)


@njit(cache=True, inline="always")
def servo_torque(kp, kd, kv, tmax, q_cmd, qd_cmd, q, qd, bias):
    """One joint's servo torque (module doc; kv: the gain on qd_cmd), clipped to +-tmax;
    non-finite gives 0."""
    t = kp * (q_cmd - q) + kv * qd_cmd - kd * qd + bias
    if not math.isfinite(t):
        return 0.0
    return min(max(t, -tmax), tmax)
