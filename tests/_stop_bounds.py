"""What physics allows for a stop of an arm held by a person (the driver tests' oracles).

From the joints at the stop's start (q0, qd0), the model file's joint deceleration and jerk
limits, the controller's bandwidth and the operator's arm impedance:

* ``bound``: the shortest stop the joint limits allow (odv.driver.loop.stop_time_bound:
  each joint's time-optimal jerk-limited stop, the slowest joint's); rest (every joint below
  HELD_QD for HELD_DWELL) comes no earlier than ``lower`` (the shortest time to shed the
  speed above HELD_QD, less the period within which the speeds are read) and after
  ``bound`` by at most ``allowance``: the period that sends the first stop torque, plus
  2 / omega, two time constants of the joint loop that makes the joints follow the profile
  (critically damped at the controller's bandwidth omega): the settling of the tracking
  error the profile's end leaves (friction, which the stop's law does not compensate, and
  the operator's pull);
* ``force_bound``: how much the force between the hand and the object can change from the
  stop's start until the arm is held, when the arm stops along its path (every joint scaled
  by one profile, within the limits): the hand decelerates at most at
  a_H = |v_H0| A + |Jdot qd0|_H (A = min_i a_i / |qd0_i|, the profile's largest rate, and
  the path's curvature at H), and the object with it; the person's arm, still moving with
  its intent at about v_H0, pulls through its damping D_a |v_H0| and its stiffness
  K_a |v_H0| W over the window W; gravity turns in E's axes by |w_E0| W at most:
  (m_h + m_o) a_H + (D_a + K_a W) |v_H0| + m_o g |w_E0| W.
"""

from __future__ import annotations

import numpy as np

from odv.driver.loop import HELD_DWELL, HELD_QD, MODES, stop_time_bound
from odv.spatial.rotation import so3_log


def _H(robot, q, p_EH_E):
    st = robot.evaluate(q)
    return st.p_OE + st.R_OE @ p_EH_E, st.R_OE


def stop_figures(res, robot, scenario, t_stop: float, mode: str) -> dict:
    """The stop that began at ``t_stop`` (the held ``mode``: "holding" for a fault's,
    "hold" for the end of the run's) against the bounds (module doc). Times in s."""
    dt = scenario.run.control_dt
    k = int(np.searchsorted(res.t, t_stop - 1e-9))
    q0, qd0 = res.q[k], res.qd[k]
    bound = stop_time_bound(qd0, robot.stop_joint_accel, robot.stop_joint_jerk)
    # no stop within the limits sheds the speed above HELD_QD faster (the same profile's
    # time for that change of speed): at rest no earlier than that, less the one period
    # within which the speeds are read
    lower = stop_time_bound(np.maximum(np.abs(qd0) - HELD_QD, 0.0), robot.stop_joint_accel,
                            robot.stop_joint_jerk) - dt
    omega = 2 * np.pi * scenario.controller.bandwidth_hz
    rest = res.held_after(res.t[k], mode=mode)
    # the hand's speed and the path's curvature at H along the joints' motion (qdd = 0)
    h = 1e-4
    p_EH = np.asarray(scenario.object.p_EH_E, dtype=float)
    (pm, Rm), (p0, _), (pp, Rp) = (_H(robot, q0 + s * h * qd0, p_EH) for s in (-1, 0, 1))
    v_H0 = float(np.linalg.norm(pp - pm) / (2 * h))
    a_path = float(np.linalg.norm(pp - 2 * p0 + pm) / h ** 2)
    w_E0 = float(np.linalg.norm(so3_log(Rp @ Rm.T)) / (2 * h))
    moving = np.abs(qd0) > 0
    A = float(np.min(np.asarray(robot.stop_joint_accel)[moving] / np.abs(qd0[moving])))
    op = scenario.operator
    K_a = op.arm_stiffness * op.co_contraction
    D_a = op.arm_damping * np.sqrt(op.co_contraction)
    W = (rest if rest is not None else bound + 2 / omega + dt) + HELD_DWELL
    m_o = scenario.object.mass or 0.0
    force_bound = ((op.hand_mass + m_o) * (v_H0 * A + a_path) + (D_a + K_a * W) * v_H0
                   + m_o * 9.81 * w_E0 * W)
    window = (res.t >= res.t[k]) & (res.t <= res.t[k] + W)
    f0 = res.F_m_E[k - 1, :3]
    df = float(np.linalg.norm(res.F_m_E[window, :3] - f0, axis=1).max())
    end = res.mode == MODES.index(mode)
    end[:k] = False
    speedup = float((np.abs(res.qd[end]) - np.abs(qd0)).max())
    return {"k": k, "qd0": qd0, "bound": bound, "lower": lower, "allowance": dt + 2 / omega,
            "rest": rest,
            "v_H0": v_H0, "force_change": df, "force_bound": force_bound,
            "speedup": speedup, "speedup_bound": HELD_QD}
