"""Spatial math: rotations, ZYZ Euler angles and their rate maps, wrench and twist shifts.

Conventions (see docs/frames.md): monogram names in Drake's order (``R_GH`` is the orientation
of H in G; ``p_GH_G`` the vector from G's origin to H's, expressed in G); 6-vectors are
[linear; angular]; SI units and radians; functions broadcast over leading dimensions.
"""

from odv.spatial.euler_rates import (
    E_zyz,
    E_zyz_inv,
    euler_rates_from_omega,
    omega_from_euler_rates,
)
from odv.spatial.rotation import (
    EULER_SINGULAR_TOL,
    R_from_euler_zyz,
    R_from_quat,
    euler_zyz_from_R,
    is_rotation,
    quat_from_R,
    rot_x,
    rot_y,
    rot_z,
    skew,
    so3_exp,
    so3_log,
    unskew,
)
from odv.spatial.transforms import (
    compose,
    invert,
    shift_twist,
    shift_wrench,
    twist_transform,
    wrench_transform,
)

__all__ = [
    "EULER_SINGULAR_TOL",
    "E_zyz",
    "E_zyz_inv",
    "R_from_euler_zyz",
    "R_from_quat",
    "compose",
    "euler_rates_from_omega",
    "euler_zyz_from_R",
    "invert",
    "is_rotation",
    "omega_from_euler_rates",
    "quat_from_R",
    "rot_x",
    "rot_y",
    "rot_z",
    "shift_twist",
    "shift_wrench",
    "skew",
    "so3_exp",
    "so3_log",
    "twist_transform",
    "unskew",
    "wrench_transform",
]
