"""The ten inertial parameters of a rigid object as seen from the sensor frame E.

pi = [m, m c_x, m c_y, m c_z, Ixx, Ixy, Ixz, Iyy, Iyz, Izz]: mass, first moment (c = p_EB_E,
the centre of mass B from E, in E) and the inertia about E's origin in E axes. The observer
wants the mass, p_EB_E and the inertia about the centre of mass in B axes: eq. P1 (parallel
axis theorem) converts,  I_E = I_B_E + m ([c]^T [c]) = I_B_E + m (|c|^2 1 - c c^T),  and
I_B (in B axes) = R_EB^T I_B_E R_EB.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from odv import validation as v
from odv.errors import ParameterError

Array = NDArray[np.float64]

#: R_EB of docs/frames.md (X_B = -Z_E down, Y_B = X_E, Z_B = -Y_E): B's axes in E.
R_EB_FRAMES_MD = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, -1.0], [-1.0, 0.0, 0.0]])
R_EB_FRAMES_MD.setflags(write=False)


def _sym(v6: Array) -> Array:
    xx, xy, xz, yy, yz, zz = v6
    return np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])


def _parallel_axis(mass: float, c: Array) -> Array:
    """m (|c|^2 1 - c c^T): the inertia of a point mass m at c about the origin (eq. P1)."""
    return mass * (float(c @ c) * np.eye(3) - np.outer(c, c))


@dataclass(frozen=True)
class ConsistencyReport:
    """Result of :meth:`InertialParameters.physically_consistent`; truthy when consistent."""

    consistent: bool
    reasons: tuple[str, ...]
    principal_moments_B: tuple[float, float, float]

    def __bool__(self) -> bool:
        return self.consistent


@dataclass(frozen=True)
class InertialParameters:
    """A rigid object's inertial parameters in the sensor frame E (SI units).

    ``mass`` (kg); ``p_EB_E`` the centre of mass B from E in E (m); ``inertia_E`` the inertia
    about E's origin in E axes (kg m^2, symmetric 3x3). Values are only checked to be finite
    and symmetric: a least-squares estimate may be non-physical, which
    :meth:`physically_consistent` reports.
    """

    mass: float
    p_EB_E: Array
    inertia_E: Array = field(repr=True)

    def __post_init__(self) -> None:
        object.__setattr__(self, "mass", v.finite("mass", self.mass))
        object.__setattr__(self, "p_EB_E", v.finite_array("p_EB_E", self.p_EB_E, (3,)))
        I = v.finite_array("inertia_E", self.inertia_E, (3, 3))
        object.__setattr__(self, "inertia_E", v.symmetric("inertia_E", I))

    # ---- constructors -------------------------------------------------------------------
    @classmethod
    def from_vector(cls, pi: ArrayLike) -> InertialParameters:
        """From pi = [m, h_x, h_y, h_z, Ixx, Ixy, Ixz, Iyy, Iyz, Izz] (c = h / m)."""
        pi = v.finite_array("pi", pi, (10,))
        m = float(pi[0])
        if m == 0.0:
            raise ParameterError("pi[0]", "mass must be non-zero to locate the centre", m)
        return cls(m, pi[1:4] / m, _sym(pi[4:]))

    @classmethod
    def from_body(
        cls, mass: float, p_EB_E: ArrayLike, inertia_B: ArrayLike, R_EB: ArrayLike = R_EB_FRAMES_MD
    ) -> InertialParameters:
        """From the observer's description: mass, COM B from E, ^B I_B in B axes, R_EB."""
        R = v.finite_array("R_EB", R_EB, (3, 3))
        I_B = np.diag(v.finite_array("inertia_B", inertia_B, (3,))) if np.ndim(inertia_B) == 1 \
            else v.finite_array("inertia_B", inertia_B, (3, 3))
        c = v.finite_array("p_EB_E", p_EB_E, (3,))
        m = v.finite("mass", mass)
        return cls(m, c, R @ I_B @ R.T + _parallel_axis(m, c))  # eq. P1

    # ---- views --------------------------------------------------------------------------
    def to_vector(self) -> Array:
        """pi (10,), the regressor's parameter order."""
        I = self.inertia_E
        h = self.mass * self.p_EB_E
        return np.array(
            [self.mass, *h, I[0, 0], I[0, 1], I[0, 2], I[1, 1], I[1, 2], I[2, 2]], dtype=float
        )

    @property
    def inertia_B_E(self) -> Array:
        """Inertia about the centre of mass B, in E axes (eq. P1 inverted)."""
        return self.inertia_E - _parallel_axis(self.mass, self.p_EB_E)

    def inertia_B(self, R_EB: ArrayLike = R_EB_FRAMES_MD) -> Array:
        """^B I_B: inertia about the centre of mass in B axes, R_EB^T I_B_E R_EB."""
        R = np.asarray(R_EB, dtype=float)
        I = R.T @ self.inertia_B_E @ R
        return 0.5 * (I + I.T)

    def physically_consistent(self, rtol: float = 1e-9) -> ConsistencyReport:
        """Mass > 0, inertia about the COM positive definite, principal moments obey the
        triangle inequality (each <= the sum of the other two): the conditions for some mass
        distribution to have these parameters (equivalently a positive-definite pseudo-inertia
        matrix, Wensing et al. 2017)."""
        reasons = []
        if not self.mass > 0.0:
            reasons.append(f"mass must be > 0 kg (got {self.mass:.6g})")
        lam = np.linalg.eigvalsh(self.inertia_B_E)
        scale = max(float(np.abs(lam).max()), 1e-300)
        if lam[0] <= rtol * scale:
            reasons.append(f"inertia about the COM must be positive definite (eigenvalues {lam})")
        elif lam[0] + lam[1] < lam[2] * (1.0 - rtol):
            reasons.append(
                "principal moments must satisfy the triangle inequality I1 + I2 >= I3 "
                f"(got {lam})"
            )
        return ConsistencyReport(not reasons, tuple(reasons), (float(lam[0]), float(lam[1]),
                                                               float(lam[2])))
