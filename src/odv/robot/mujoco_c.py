"""Addresses of MuJoCo's C functions, for compiled code to call (odv.robot.ccall).

The ``mujoco`` package loads ``libmujoco``; these are addresses in that same library, so a
compiled kernel calls MuJoCo on the ``MjModel``/``MjData`` the Python bindings built (their
``_address``), with no Python in between. They are data passed at run time, never frozen into
cached machine code (the library loads at another address in every process).
"""

from __future__ import annotations

import ctypes
import functools
import glob
import os

__all__ = ["function_address", "variable_address", "KINEMATICS", "no_log_file"]

#: what a robot model evaluates per control cycle, in the order of odv.robot.kernel's A_*
KINEMATICS = ("mj_kinematics", "mj_comPos", "mj_crb", "mj_comVel", "mj_fullM", "mj_jacSite",
              "mj_jacDot", "mj_rne")
#: what the simulated plant calls per physics step
STEPPING = ("mj_step1", "mj_step2", "mj_forwardSkip", "mj_objectVelocity")
#: the callback that feeds mjData.timer, MuJoCo's profiling statistics: the ``mujoco``
#: package installs a clock there, read twice around each stage of every step
TIMER = "mjcb_time"


@functools.cache
def _library() -> ctypes.CDLL:
    import mujoco

    folder = os.path.dirname(mujoco.__file__)
    return ctypes.CDLL(sorted(glob.glob(os.path.join(folder, "libmujoco.so*")))[0])


@functools.cache
def function_address(name: str) -> int:
    """Address of the function ``name`` of the libmujoco the ``mujoco`` package loaded."""
    address = ctypes.cast(getattr(_library(), name), ctypes.c_void_p).value
    if address is None:
        raise RuntimeError(f"libmujoco has no function {name}")
    return int(address)


@functools.cache
def variable_address(name: str) -> int:
    """Address of the global variable ``name`` of the same libmujoco (e.g. ``mjcb_time``)."""
    return int(ctypes.addressof(ctypes.c_void_p.in_dll(_library(), name)))


@functools.cache
def no_log_file() -> None:
    """MuJoCo's warnings to stderr only: by default it also appends them to MUJOCO_LOG.TXT in
    the working directory, which is the user's, not odv's (the runs count the warnings)."""
    import mujoco

    if hasattr(mujoco, "MjLogConfig"):  # MuJoCo >= 4
        config = mujoco.MjLogConfig.get()
        config.logto_file = False
        config.set()
    else:
        import sys

        mujoco.set_mju_user_warning(lambda msg: print(f"warning: MuJoCo: {msg}",
                                                      file=sys.stderr))
