"""Parameters of the virtual internal model (paper Sec. II-B, eqs. 1-10, Table III).

:class:`VirtualObjectParams` is frozen and validated on construction; matrices are stored as
read-only float arrays, so it can be shared between blocks and loaded from TOML through
:func:`odv.config.from_mapping` (every field accepts plain lists).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from odv import validation as V
from odv.errors import ParameterError
from odv.spatial import is_rotation

#: Values of ``compliance_axes``: translational K_P/D_P along G's axes (eq. 2) or C's (eq. 7).
COMPLIANCE_AXES = ("G", "C")
#: Values of ``orientation_law`` (see docs/virtual_model.md, "Which orientation law").
ORIENTATION_LAWS = ("euler_zyz", "quaternion")


def _eye() -> list[list[float]]:
    return np.eye(3).tolist()


def _zeros() -> list[float]:
    return [0.0, 0.0, 0.0]


@dataclass(frozen=True)
class VirtualObjectParams:
    """The virtual object: mass, inertia, impedance about the compliance centre C, gravity.

    Attributes (SI units; 3x3 matrices may be given as 3 diagonal entries):
        mass: m_d [kg], > 0.
        inertia_G: ^G I_G [kg m^2], inertia about G in G's axes; SPD, triangle inequality.
        K_P, D_P: translational stiffness [N/m] and damping [N s/m]; symmetric PSD; along G's
            axes (``compliance_axes="G"``, eq. 2) or C's (``"C"``, eq. 7).
        K_Theta, D_Theta: rotational stiffness [N m/rad] and damping [N m s/rad]; symmetric PSD.
            Entry i acts about C's axis i (X_C, Y_C, Z_C) for small errors, for both laws:
            with ``euler_zyz`` the paper's (dphi, dtheta, dpsi) map to (X_C, Y_C, Z_C) at G = C.
        gravity_v: g_v [m/s^2] in O, any direction, zero allowed. It is an *acceleration*: the
            force on the virtual object is m_d g_v (the paper prints ^G R_O g_v, see docs).
        compliance_axes: "G" (eq. 2) or "C" (eq. 7).
        orientation_law: "euler_zyz" (the paper's eqs. 3-6) or "quaternion" (singularity-free).
        euler_sin_min: |sin dtheta| below which the Euler law's eq. (6) is regularised (the
            1/sin dtheta is clamped to 1/euler_sin_min) and the step counted as singular.
        R_OC, p_OC: initial pose of the compliance centre C in O (default: O itself).
        handling_points_G: offsets p_GX_G [m] of handling points X from G, in G; a wrench list
            given to :meth:`VirtualModel.wrench_at_points` is moved from these to G (eq. 1).
    """

    mass: float = 15.0
    inertia_G: Any = field(default_factory=lambda: [0.169, 0.0844, 0.0844])
    K_P: Any = field(default_factory=lambda: [8000.0, 8000.0, 8000.0])
    D_P: Any = field(default_factory=lambda: [831.0, 831.0, 831.0])
    K_Theta: Any = field(default_factory=lambda: [19.1, 19.1, 19.1])
    D_Theta: Any = field(default_factory=lambda: [4.31, 4.31, 4.31])
    gravity_v: Any = field(default_factory=_zeros)
    compliance_axes: str = "G"
    orientation_law: str = "euler_zyz"
    euler_sin_min: float = 0.05
    R_OC: Any = field(default_factory=_eye)
    p_OC: Any = field(default_factory=_zeros)
    handling_points_G: Any = field(default_factory=list)

    def __post_init__(self) -> None:
        s = object.__setattr__
        s(self, "mass", V.body_mass("mass", self.mass))
        s(self, "inertia_G", _inertia("inertia_G", self.inertia_G))
        V.moments_at_least("inertia_G", np.asarray(self.inertia_G), self.inertia_G)
        for name in ("K_P", "D_P", "K_Theta", "D_Theta"):
            s(self, name, V.psd(name, getattr(self, name)))
        s(self, "gravity_v", V.finite_array("gravity_v", self.gravity_v, (3,)))
        # absurd magnitudes (a typo, 1e308) are refused before any integration starts
        for key, limit, unit in (("mass", 1e4, "kg"), ("inertia_G", 1e4, "kg m^2"),
                                 ("K_P", 1e9, "N/m"), ("D_P", 1e9, "N s/m"),
                                 ("K_Theta", 1e8, "N m/rad"), ("D_Theta", 1e8, "N m s/rad"),
                                 ("gravity_v", 1e3, "m/s^2")):
            V.at_most(key, getattr(self, key), limit, unit)
        s(self, "compliance_axes", V.one_of("compliance_axes", self.compliance_axes,
                                            COMPLIANCE_AXES))
        s(self, "orientation_law", V.one_of("orientation_law", self.orientation_law,
                                            ORIENTATION_LAWS))
        tol = V.positive("euler_sin_min", self.euler_sin_min)
        if tol >= 1.0:
            raise ParameterError("euler_sin_min", "must be < 1", self.euler_sin_min)
        s(self, "euler_sin_min", tol)
        R = V.finite_array("R_OC", self.R_OC, (3, 3))
        if not is_rotation(R, 1e-6):
            raise ParameterError("R_OC", "must be a rotation matrix (orthonormal, det +1)",
                                 self.R_OC)
        s(self, "R_OC", R)
        s(self, "p_OC", V.finite_array("p_OC", self.p_OC, (3,)))
        V.at_most("p_OC", self.p_OC, 1e3, "m")
        pts = np.array(self.handling_points_G, dtype=float) if len(self.handling_points_G) \
            else np.zeros((0, 3))
        if pts.ndim != 2 or pts.shape[1] != 3:
            raise ParameterError("handling_points_G", "must be a list of 3-vectors [m]",
                                 self.handling_points_G)
        s(self, "handling_points_G", V.finite_array("handling_points_G", pts))


#: Relative slack of the triangle inequality: Table III prints the thin disc's moments rounded,
#: 16.9 > 8.44 + 8.44 (= 16.88) by 0.12 %; the exact disc is on the boundary (I1 = I2 + I3).
INERTIA_TRIANGLE_RTOL = 5e-3


def _inertia(key: str, value: object) -> np.ndarray:
    """SPD, and the principal moments obey I_a + I_b >= I_c up to INERTIA_TRIANGLE_RTOL."""
    M = V.spd(key, value)
    a, b, c = np.linalg.eigvalsh(M)
    if a + b < c * (1.0 - INERTIA_TRIANGLE_RTOL):
        raise ParameterError(
            key, "principal moments must satisfy the triangle inequality (I1 + I2 >= I3)", value
        )
    return M


def table3_params(experiment: str = "E2", **overrides: Any) -> VirtualObjectParams:
    """The virtual disc of Table III with the impedance of experiment E1 or E2.

    m_d = 15 kg, ^G I_G = diag(16.9, 8.44, 8.44)e-2 kg m^2 (a disc of radius 0.15 m whose axis
    is X_G). E1: K_P = diag(8000, 8000, 20), D_P = diag(831, 831, 41.6), K_Theta = 458 I,
    D_Theta = 21.1 I. E2: K_P = 8000 I, D_P = 831 I, K_Theta = 19.1 I, D_Theta = 4.31 I.
    """
    base: dict[str, Any] = {"mass": 15.0, "inertia_G": [16.9e-2, 8.44e-2, 8.44e-2]}
    if experiment == "E1":
        base.update(K_P=[8000.0, 8000.0, 20.0], D_P=[831.0, 831.0, 41.6],
                    K_Theta=[458.0] * 3, D_Theta=[21.1] * 3)
    elif experiment == "E2":
        base.update(K_P=[8000.0] * 3, D_P=[831.0] * 3, K_Theta=[19.1] * 3, D_Theta=[4.31] * 3)
    else:
        raise ParameterError("experiment", "must be one of E1, E2", experiment)
    base.update(overrides)
    return VirtualObjectParams(**base)
