"""Where the F/T sensor sits, and its sign: a networked sensor's reading turned into ^E F_m.

A sensor reports, in its own frame S, the load the tool side applies to it (ATI's
convention): minus the wrench the robot applies to the object. odv's observer takes ^E F_m,
the wrench the robot applies to the object at E in E's axes (docs/frames.md). With S at
``p_ES_E`` from E (in E) and S's axes ``R_ES`` in E:

    f_E = s R_ES f_S,   n_E = s (R_ES n_S + p_ES_E x R_ES f_S)        (eq. 13's shift)

with s = -1 for a sensor that reports the load on it (``sign``). In odv's packaged FR3 model E
is libfranka's end-effector frame EE; a sensor whose measurement frame is elsewhere is given
by its mount (``odv run --ft-mount FILE``: a TOML file with ``p_ES_E``, ``rpy_ES`` and
``sign``; docs/franka.md says how to measure them). An adapter plate or a handle on the tool
side of the sensor moves with the object: it is part of the held object's mass and centre of
gravity (identify them together, odv identify), not of the mount.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np

from odv import validation as val
from odv.errors import ParameterError
from odv.spatial.rotation import rot_x, rot_y, rot_z

__all__ = ["SensorMount", "MountedSensor", "load_mount", "MAX_OFFSET"]

#: a wrist sensor sits within this of E (m); more is a unit mistake (mm for m)
MAX_OFFSET = 1.0


@dataclasses.dataclass(frozen=True)
class SensorMount:
    """The sensor frame S seen from E: its origin ``p_ES_E`` (m, in E), its axes ``rpy_ES``
    (rad; roll, pitch, yaw about E's fixed X, Y, Z, as a URDF joint's origin: R_ES =
    R_z(yaw) R_y(pitch) R_x(roll)) and the reading's ``sign`` (-1: the load on the sensor,
    ATI's convention; +1: the wrench the robot applies to the object)."""

    p_ES_E: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy_ES: tuple[float, float, float] = (0.0, 0.0, 0.0)
    sign: float = -1.0

    def __post_init__(self) -> None:
        p = val.finite_array("p_ES_E", self.p_ES_E, (3,))
        if np.linalg.norm(p) > MAX_OFFSET:
            raise ParameterError("p_ES_E", f"must be within {MAX_OFFSET:g} m of E (metres, not "
                                 "millimetres)", list(self.p_ES_E))
        rpy = val.finite_array("rpy_ES", self.rpy_ES, (3,))
        if np.abs(rpy).max() > 2.0 * math.pi:
            raise ParameterError("rpy_ES", "must be angles within +-2 pi rad (radians, not "
                                 "degrees)", list(self.rpy_ES))
        object.__setattr__(self, "p_ES_E", tuple(float(x) for x in p))
        object.__setattr__(self, "rpy_ES", tuple(float(x) for x in rpy))
        if self.sign not in (1.0, -1.0) or isinstance(self.sign, bool):
            raise ParameterError("sign", "must be +1 or -1", self.sign)

    @property
    def R_ES(self) -> np.ndarray:
        """S's axes in E (from ``rpy_ES``)."""
        r, p, y = self.rpy_ES
        return rot_z(y) @ rot_y(p) @ rot_x(r)

    def matrix(self) -> np.ndarray:
        """The 6x6 map from the sensor's [f_S; n_S] to ^E F_m (module doc)."""
        R, p = self.R_ES, np.asarray(self.p_ES_E)
        P = np.array([[0.0, -p[2], p[1]], [p[2], 0.0, -p[0]], [-p[1], p[0], 0.0]])
        A = np.zeros((6, 6))
        A[:3, :3] = R
        A[3:, 3:] = R
        A[3:, :3] = P @ R
        return self.sign * A


def load_mount(path: str | Path) -> SensorMount:
    """A mount file (TOML: ``p_ES_E``, ``rpy_ES``, ``sign``), strictly checked (odv.config);
    errors name the file and the key; an empty file is refused (as an empty scenario)."""
    from odv.config import from_mapping, load_toml

    data = load_toml(path)
    if not data:  # a mount given is meant to say where the sensor is (S = E is no file)
        raise ParameterError(str(path), "is empty (a mount file sets p_ES_E, rpy_ES and sign; "
                             "docs/franka.md)")
    try:
        return from_mapping(SensorMount, data)
    except ParameterError as err:
        raise err.within(source=str(path)) from None


class MountedSensor:
    """A streaming sensor (``poll``, ``wrench`` in S, ``seq``) seen as ^E F_m (odv.driver.loop
    Sensor)."""

    def __init__(self, source, mount: SensorMount) -> None:
        self.source = source
        self._A = mount.matrix()
        self.wrench = self._A @ source.wrench

    @property
    def seq(self) -> int:
        return int(self.source.seq)

    def poll(self) -> bool:
        new = bool(self.source.poll())
        if new:
            np.matmul(self._A, self.source.wrench, out=self.wrench)
        return new
