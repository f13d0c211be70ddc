"""A Franka arm (FR3, Panda) in torque mode through pylibfranka (``pip install odv[franka]``).

pylibfranka is Franka's own Python binding of libfranka: ``Robot(host)`` connects over the
libfranka network protocol (TCP port 1337 for commands, UDP for the 1 kHz state and command
stream), ``start_torque_control()`` then ``readOnce``/``writeOnce`` run the loop, the robot
pacing it (``readOnce`` blocks until the next state).

Conventions mapped here (docs/franka.md):

* joints: libfranka's joint order is odv's model file's (fr3_joint1..7), radians;
* torque: the robot adds its own gravity compensation (arm, hand and the load set in Desk or
  with ``set_load``) to the commanded torque. odv's controller computes the whole torque from
  its model, gravity included, so the adapter sends ``tau - g(q)`` with libfranka's model of
  g. libfranka computes g with the gravity vector the robot reports (``O_ddP_O``); a
  simulator that leaves it zero (franky-sim) is given Earth's (0, 0, -9.81);
* frames: libfranka's base O is odv's O; its end-effector frame EE (``F_T_EE`` from the
  flange F, set in Desk or with ``set_EE``) must be odv's sensor frame E. :func:`check_model`
  compares the two at the current configuration (pose, Jacobian, mass matrix, gravity).

Errors become one-line :class:`RobotError` messages (unreachable, protocol version, a
reflex or a broken stream during the run).

Scheduling: libfranka's ``Robot(host, config)`` raises the calling thread to SCHED_FIFO 99
whenever it may (``RealtimeConfig.kIgnore`` only ignores a failure to do so) and never
lowers it. The priority belongs to the robot's session: ``close()`` gives the thread its
own policy back, so that the threads and processes it starts afterwards (a Dask worker, a
test suite's next tests) do not inherit real-time priority, whose busy work starves the
machine.
"""

from __future__ import annotations

import os
import socket
import threading
from typing import Any

import numpy as np

from odv.robot.model import RobotModel

__all__ = ["FrankaRobot", "RobotError", "check_model", "COMMAND_PORT", "EARTH_GRAVITY"]

COMMAND_PORT = 1337  #: libfranka's TCP command port
EARTH_GRAVITY = (0.0, 0.0, -9.81)


class RobotError(RuntimeError):
    """A one-line reason the robot cannot be used or stopped the run."""


def _plf() -> Any:
    try:
        import pylibfranka
    except ImportError:
        raise RobotError("the Franka adapter needs pylibfranka: pip install 'odv[franka]'") \
            from None
    return pylibfranka


def _one_line(err: BaseException) -> str:
    text = " ".join(str(err).split())
    return text.removeprefix("libfranka: ") or type(err).__name__


def reachable(host: str, timeout: float = 2.0) -> None:
    """:class:`RobotError` unless something accepts TCP connections on host:1337."""
    try:
        with socket.create_connection((host, COMMAND_PORT), timeout=timeout):
            pass
    except UnicodeError:  # a name the resolver cannot encode (a label over 63 characters)
        raise RobotError(f"robot {host}: not a valid host name") from None
    except OSError as err:
        reason = err.strerror or type(err).__name__ if not isinstance(err, TimeoutError) \
            else f"no answer within {timeout:g} s"
        raise RobotError(f"robot {host}: unreachable on TCP port {COMMAND_PORT} ({reason})") \
            from None


class _Scheduling:
    """The calling thread's scheduling policy and priority, to be given back to it (by the
    thread itself; a no-op where the OS has no such calls)."""

    def __init__(self) -> None:
        self.thread = threading.get_ident()
        self.saved = ((os.sched_getscheduler(0), os.sched_getparam(0))
                      if hasattr(os, "sched_getscheduler") else None)

    def restore(self) -> None:
        if self.saved is not None and threading.get_ident() == self.thread:
            os.sched_setscheduler(0, *self.saved)  # lowering a priority needs no privilege


class FrankaRobot:
    """The odv.driver.loop Robot for a Franka arm at ``host``.

    ``realtime``: libfranka's RealtimeConfig, enforced (the default; needs a real-time
    kernel) or ignored (a simulator, a development machine).
    """

    n = 7
    #: torque control only: the arm's own joint position interface (libfranka's motion
    #: generators and its internal joint impedance) is not the servo odv's position interface
    #: is designed and checked against (docs/franka.md)
    interfaces: tuple[str, ...] = ("torque",)

    def __init__(self, host: str, realtime: bool = True) -> None:
        plf = _plf()
        reachable(host)
        cfg = plf.RealtimeConfig.kEnforce if realtime else plf.RealtimeConfig.kIgnore
        self._sched = _Scheduling()
        try:
            self.robot = plf.Robot(host, cfg)
            self.model = self.robot.load_model()
            self._state = self.robot.read_once()
        except Exception as err:  # pylibfranka raises its own exception types
            self._sched.restore()
            msg = _one_line(err)
            if "version" in msg.lower():
                raise RobotError(f"robot {host}: wrong libfranka protocol version ({msg})") \
                    from None
            raise RobotError(f"robot {host}: {msg}") from None
        self.host = host
        self._plf = plf
        self._ctl: Any = None
        self._q, self._qd = np.zeros(7), np.zeros(7)
        self._cmd = np.zeros(7)

    # ------------------------------------------------------------------ state
    def _gravity(self, state: Any) -> np.ndarray:
        g = np.asarray(state.O_ddP_O, dtype=float)
        if not np.linalg.norm(g) > 1.0:  # a simulator that does not report it (module doc)
            state.O_ddP_O = list(EARTH_GRAVITY)
        return np.asarray(self.model.gravity(state), dtype=float)

    def _unpack(self, state: Any) -> tuple[float, np.ndarray, np.ndarray]:
        self._state = state
        self._q[:] = state.q
        self._qd[:] = state.dq
        return state.time.to_sec(), self._q, self._qd

    @property
    def state(self) -> Any:
        """The last libfranka RobotState read."""
        return self._state

    # ------------------------------------------------------------------ loop
    def read_idle(self) -> tuple[float, np.ndarray, np.ndarray]:
        try:
            return self._unpack(self.robot.read_once())
        except Exception as err:
            raise RobotError(f"robot {self.host}: {_one_line(err)}") from None

    def start(self) -> None:
        try:
            self._ctl = self.robot.start_torque_control()
        except Exception as err:
            raise RobotError(f"robot {self.host}: cannot start torque control "
                             f"({_one_line(err)})") from None

    def read(self) -> tuple[float, np.ndarray, np.ndarray]:
        try:
            state, _ = self._ctl.readOnce()
        except Exception as err:
            self._ctl = None
            raise RobotError(f"robot {self.host}: {_one_line(err)}") from None
        return self._unpack(state)

    def write(self, tau: np.ndarray) -> None:
        np.subtract(tau, self._gravity(self._state), out=self._cmd)
        try:
            self._ctl.writeOnce(self._plf.Torques(self._cmd.tolist()))
        except Exception as err:
            self._ctl = None
            raise RobotError(f"robot {self.host}: {_one_line(err)}") from None

    def write_targets(self, q_cmd: np.ndarray, qd_cmd: np.ndarray) -> None:
        raise RobotError("the Franka adapter drives torques only")

    def finish(self) -> None:
        """Tell the robot the motion is finished (it then holds its position itself)."""
        ctl, self._ctl = self._ctl, None
        if ctl is None:
            return
        cmd = self._plf.Torques([0.0] * 7)
        cmd.motion_finished = True
        try:
            ctl.writeOnce(cmd)
        except Exception:  # the robot or the link is gone: nothing left to stop
            pass

    def log(self, k: int) -> int:
        return -1

    def close(self) -> None:
        self.finish()
        self.robot = None
        self._sched.restore()


def _T(col_major: Any) -> np.ndarray:
    return np.asarray(col_major, dtype=float).reshape(4, 4, order="F")


def check_model(robot: FrankaRobot, model: RobotModel) -> dict[str, float]:
    """The robot's own model (libfranka: O_T_EE, zero Jacobian at EE, mass matrix, gravity)
    against odv's at the robot's current configuration. odv's model is evaluated without
    its object (libfranka knows only the hand and the configured load) and its mass matrix
    without the motors' armature (libfranka's is the links' alone).

    Returns ``position_m`` (|p_OE odv - p_OEE libfranka|), ``rotation_rad`` (the angle
    between the two frames), ``jacobian_rel``, ``mass_rel`` (relative Frobenius norms of the
    differences), ``gravity_Nm`` (max |g odv - g libfranka|) and ``gravity_max_Nm``."""
    s = robot.state
    q = np.asarray(s.q, dtype=float)
    bare = RobotModel(model.path, model.joint_names, model.site_name)
    st = bare.evaluate(q)
    armature = bare.model.dof_armature[bare.dadr]
    T = _T(s.O_T_EE)
    dR = st.R_OE.T @ T[:3, :3]
    angle = float(np.arccos(np.clip((np.trace(dR) - 1.0) / 2.0, -1.0, 1.0)))
    J_f = np.asarray(robot.model.zero_jacobian(s), dtype=float).reshape(6, 7, order="F")
    M_f = np.asarray(robot.model.mass(s), dtype=float).reshape(7, 7, order="F")
    M_o = st.M - np.diag(armature)
    g_f = robot._gravity(s)
    g_o = st.c  # at rest: gravity alone
    return {
        "position_m": float(np.linalg.norm(st.p_OE - T[:3, 3])),
        "rotation_rad": angle,
        "jacobian_rel": float(np.linalg.norm(st.J_OE_O - J_f) / np.linalg.norm(J_f)),
        "mass_rel": float(np.linalg.norm(M_o - M_f) / np.linalg.norm(M_f)),
        "gravity_Nm": float(np.abs(g_o - g_f).max()),
        "gravity_max_Nm": float(np.abs(g_f).max()),
    }
