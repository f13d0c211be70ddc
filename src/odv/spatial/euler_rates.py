"""Maps between angular velocity and ZYZ Euler-angle rates: eqs. (5), (6) and (24).

For R = Rz(phi) Ry(theta) Rz(psi), the angular velocity expressed in the *parent* frame is
w = E(phi, theta) [phi_dot, theta_dot, psi_dot]. The paper uses E for ^S R_ThetaOmega (5) and
^O R~_ThetaOmega (24), and its inverse for ^S R_OmegaTheta (6) and ^O R_OmegaTheta in (8).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from odv.spatial.rotation import EULER_SINGULAR_TOL

Array = NDArray[np.float64]


class EulerSingularityError(ValueError):
    """ZYZ rates are undefined where sin(theta) = 0 (the rotation's Z axes align)."""


def E_zyz(phi: ArrayLike, theta: ArrayLike) -> Array:
    """Eqs. (5), (24): ZYZ rates -> angular velocity in the parent frame."""
    phi, theta = np.asarray(phi, dtype=float), np.asarray(theta, dtype=float)
    cf, sf, ct, st = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta)
    E = np.zeros(np.broadcast(phi, theta).shape + (3, 3))
    E[..., 0, 1], E[..., 0, 2] = -sf, cf * st
    E[..., 1, 1], E[..., 1, 2] = cf, sf * st
    E[..., 2, 0], E[..., 2, 2] = 1.0, ct
    return E


def E_zyz_inv(phi: ArrayLike, theta: ArrayLike, tol: float = EULER_SINGULAR_TOL) -> Array:
    """Eq. (6): angular velocity in the parent frame -> ZYZ rates.

    Raises :class:`EulerSingularityError` where |sin theta| < ``tol`` instead of dividing by
    zero; callers that must stay finite (the virtual model) test :func:`is_singular` first.
    """
    phi, theta = np.asarray(phi, dtype=float), np.asarray(theta, dtype=float)
    st = np.sin(theta)
    if np.any(np.abs(st) < tol):
        raise EulerSingularityError(f"ZYZ rates undefined at sin(theta) = {np.min(np.abs(st)):.3g}")
    cf, sf, ct = np.cos(phi), np.sin(phi), np.cos(theta)
    Einv = np.zeros(np.broadcast(phi, theta).shape + (3, 3))
    Einv[..., 0, 0], Einv[..., 0, 1], Einv[..., 0, 2] = -cf * ct, -sf * ct, st
    Einv[..., 1, 0], Einv[..., 1, 1] = -sf * st, cf * st
    Einv[..., 2, 0], Einv[..., 2, 1] = cf, sf
    return Einv / st[..., None, None]


def is_singular(theta: ArrayLike, tol: float = EULER_SINGULAR_TOL) -> Array:
    """True where the ZYZ parametrisation is singular (sin theta ~ 0)."""
    return np.abs(np.sin(np.asarray(theta, dtype=float))) < tol


def omega_from_euler_rates(phi: ArrayLike, theta: ArrayLike, rates: ArrayLike) -> Array:
    """Angular velocity in the parent frame from ZYZ rates (eq. 5/24 applied)."""
    return np.einsum("...ij,...j->...i", E_zyz(phi, theta), np.asarray(rates, dtype=float))


def euler_rates_from_omega(phi: ArrayLike, theta: ArrayLike, w: ArrayLike) -> Array:
    """ZYZ rates from the angular velocity in the parent frame (eq. 6 applied)."""
    return np.einsum("...ij,...j->...i", E_zyz_inv(phi, theta), np.asarray(w, dtype=float))
