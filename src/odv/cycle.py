"""One control cycle, as a robot driver calls it every period (no MuJoCo here).

    encoders q, qd + F/T reading ^E F_m
      -> observer: ^B F_hat_Ba (eq. 19), planar components (eq. 27), moved to G (eq. 26)
      -> virtual model: one step (eqs. 2-10); E's reference = the point E fixed in G
      -> model-following controller: joint torques

The blocks are built from their parameter dataclasses; the geometry (where B, E, G sit on
the object) comes from ``odv.experiments.layout`` by default. The compliance centre is put at
G's pose when :meth:`ControlCycle.reset` is called, as in the paper's E1/E2.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from numpy.typing import ArrayLike

from odv.control.model_following import ControllerParams, ModelFollowingController
from odv.control.scara import ScaraModel
from odv.estimation.observer import HandlingWrenchObserver, ObserverParams
from odv.spatial import rot_z, shift_wrench
from odv.virtual.model import VirtualModel
from odv.virtual.params import VirtualObjectParams

#: eq. (27): a planar robot renders only ^B f_y, ^B f_z and ^B n_x.
PAPER_MASK = np.array([0.0, 1.0, 1.0, 1.0, 0.0, 0.0])
PAPER_MASK.setflags(write=False)


def heading(R_OX: np.ndarray) -> float:
    """Rotation about Z_O of a frame whose Z is vertical (phi_E of the paper)."""
    return math.atan2(R_OX[1, 0], R_OX[0, 0])


def unwrap(angle: float, previous: float) -> float:
    """``angle`` shifted by a multiple of 2 pi to be nearest ``previous``."""
    return previous + (angle - previous + math.pi) % (2.0 * math.pi) - math.pi


@dataclasses.dataclass(frozen=True)
class ObjectGeometry:
    """Fixed points of the object (m), in E (the sensor) and in G (the virtual object's CoG).

    R_EB: B's axes in E; p_EB_E: B from E; R_EG and p_GE_G, p_GB_G: G's axes in E and E, B
    seen from G. Defaults: the paper's rod (docs/frames.md).
    """

    R_EB: np.ndarray
    p_EB_E: np.ndarray
    R_EG: np.ndarray
    p_GE_G: np.ndarray
    p_GB_G: np.ndarray

    @classmethod
    def paper(cls) -> ObjectGeometry:
        from odv.experiments import layout as L

        return cls(L.R_EB, L.p_EB_E, L.R_EG, L.p_GE_G, L.p_GB_G)


class ControlCycle:
    """Observer -> virtual model -> controller, stepped once per ``dt``.

    ``step(q_meas, qd_meas, F_m_E_meas) -> tau`` (N m). The signals of the last cycle stay
    readable as attributes (``F_Ba_B_hat``, ``x_ref``, ``xd_ref``, ``xdd_ref``, ``tau``).
    """

    def __init__(
        self,
        virtual: VirtualObjectParams,
        observer: ObserverParams,
        controller: ControllerParams,
        dt: float,
        geometry: ObjectGeometry | None = None,
        planar_mask: bool = True,
    ) -> None:
        self.dt = dt
        self.geometry = geometry or ObjectGeometry.paper()
        self.virtual_params = virtual
        self.kin = ScaraModel(controller.robot)
        self.observer = HandlingWrenchObserver(observer, dt)
        self.controller = ModelFollowingController(controller, dt)
        self.mask = PAPER_MASK.copy() if planar_mask else np.ones(6)
        self.vim: VirtualModel | None = None
        self._R_GB = self.geometry.R_EG.T @ self.geometry.R_EB
        self._R_GE = self.geometry.R_EG.T
        self.F_Ba_B_hat = np.zeros(6)
        self.F_a_E_O_hat = np.zeros(6)
        self.x_ref, self.xd_ref, self.xdd_ref = np.zeros(3), np.zeros(3), np.zeros(3)
        self.tau = np.zeros(3)
        self._v_OE_O, self._w_OE_O = np.zeros(3), np.zeros(3)
        self._phi_prev = 0.0

    def reset(self, q: ArrayLike, F_m_E: ArrayLike) -> None:
        """Start at rest at joint positions ``q`` holding the object (sensor reading
        ``F_m_E``): the virtual object starts where the real one is, C at G, zero estimate."""
        q = np.asarray(q, dtype=float)
        xE = self.kin.fk_E(q)
        R_OE = rot_z(xE[2])
        p_OE = np.array([xE[0], xE[1], 0.0])
        g = self.geometry
        R_OG = R_OE @ g.R_EG
        p_OG = p_OE - R_OG @ g.p_GE_G
        params = dataclasses.replace(self.virtual_params, R_OC=R_OG, p_OC=p_OG)
        self.vim = VirtualModel(params, self.dt)
        self.vim.reset(R_OG, p_OG)
        self.observer.reset(R_OE, np.zeros(3), np.zeros(3), np.asarray(F_m_E, dtype=float))
        self.controller.reset()
        self._phi_prev = xE[2]
        self.x_ref[:] = xE
        self.xd_ref[:] = 0.0
        self.xdd_ref[:] = 0.0
        self.tau[:] = 0.0

    def step(self, q_meas: ArrayLike, qd_meas: ArrayLike, F_m_E_meas: ArrayLike) -> np.ndarray:
        vim = self.vim
        if vim is None:
            raise RuntimeError("ControlCycle.reset() must be called before step()")
        g = self.geometry
        # E's pose and twist from the joint measurements (robot kinematics)
        xE = self.kin.fk_E(q_meas)
        xdE = self.kin.jacobian_E(q_meas) @ qd_meas
        R_OE = rot_z(xE[2])
        self._v_OE_O[0], self._v_OE_O[1] = xdE[0], xdE[1]
        self._w_OE_O[2] = xdE[2]
        # observer (eq. 19), planar components (eq. 27), moved to G (eq. 26)
        F_hat = self.observer.step(F_m_E_meas, R_OE, self._v_OE_O, self._w_OE_O)
        np.multiply(F_hat, self.mask, out=self.F_Ba_B_hat)
        vim.step(shift_wrench(self.F_Ba_B_hat, self._R_GB, g.p_GB_G))
        # E's reference: the point E fixed in the virtual object
        ps = vim.point_state(g.p_GE_G, self._R_GE)
        phi_ref = unwrap(heading(ps.R_OX), self._phi_prev)
        self._phi_prev = phi_ref
        x, xd, xdd = self.x_ref, self.xd_ref, self.xdd_ref
        x[0], x[1], x[2] = ps.p_OX[0], ps.p_OX[1], phi_ref
        xd[0], xd[1], xd[2] = ps.v_OX_O[0], ps.v_OX_O[1], ps.w_OX_O[2]
        xdd[0], xdd[1], xdd[2] = ps.a_OX_O[0], ps.a_OX_O[1], ps.dw_OX_O[2]
        # handling-force compensation takes the (masked) estimate at E, in O
        R_OB = R_OE @ g.R_EB
        self.F_a_E_O_hat[:] = shift_wrench(self.F_Ba_B_hat, R_OB, R_OE @ g.p_EB_E)
        self.controller.step(q_meas, qd_meas, x, xd, xdd, self.F_a_E_O_hat, out=self.tau)
        return self.tau
