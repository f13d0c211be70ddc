"""Where the F/T sensor sits, and its sign: a networked sensor's reading turned into ^E F_m.

A sensor reports, in its own frame S, the load the tool side applies to it (ATI's
convention): minus the wrench the robot applies to the object. odv's observer takes ^E F_m,
the wrench the robot applies to the object at E in E's axes (docs/frames.md). With S at
``p_ES_E`` from E (in E) and S's axes ``R_ES`` in E:

    f_E = s R_ES f_S,   n_E = s (R_ES n_S + p_ES_E x R_ES f_S)        (eq. 13's shift)

with s = -1 for a sensor that reports the load on it (``sign``). In odv's packaged FR3 model E
is the sensor frame itself (identity mount).
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numpy.typing import ArrayLike

from odv import validation as val
from odv.errors import ParameterError
from odv.spatial.rotation import is_rotation

__all__ = ["SensorMount", "MountedSensor"]


@dataclasses.dataclass(frozen=True)
class SensorMount:
    """The sensor frame S seen from E (``R_ES``, ``p_ES_E`` in m) and the reading's sign."""

    R_ES: ArrayLike = dataclasses.field(default_factory=lambda: np.eye(3))
    p_ES_E: ArrayLike = (0.0, 0.0, 0.0)
    sign: float = -1.0

    def __post_init__(self) -> None:
        R = val.finite_array("R_ES", self.R_ES, (3, 3))
        if not is_rotation(R, tol=1e-6):
            raise ParameterError("R_ES", "must be a rotation matrix (orthonormal, det +1)",
                                 self.R_ES)
        object.__setattr__(self, "R_ES", R)
        object.__setattr__(self, "p_ES_E", val.finite_array("p_ES_E", self.p_ES_E, (3,)))
        if self.sign not in (1.0, -1.0):
            raise ParameterError("sign", "must be +1 or -1", self.sign)

    def matrix(self) -> np.ndarray:
        """The 6x6 map from the sensor's [f_S; n_S] to ^E F_m (module doc)."""
        R, p = np.asarray(self.R_ES), np.asarray(self.p_ES_E)
        P = np.array([[0.0, -p[2], p[1]], [p[2], 0.0, -p[0]], [-p[1], p[0], 0.0]])
        A = np.zeros((6, 6))
        A[:3, :3] = R
        A[3:, 3:] = R
        A[3:, :3] = P @ R
        return self.sign * A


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
