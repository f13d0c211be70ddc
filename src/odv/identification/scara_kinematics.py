"""Planar forward kinematics of the SCARA of brief/robot.md, with velocities and accelerations.

Kept inside the identification package (not odv.control) so that it depends on nothing else;
it implements only what the identification needs: E's pose, E's inertial acceleration in E and
the planar velocity of points attached to the links or to the object.
Joint angles theta_i = q_1 + ... + q_i; link i lies along its local X.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]

#: Link lengths l1, l2, l3 (joint 3 to E), m (brief/robot.md, paper Table II).
LINK_LENGTHS = (0.360, 0.290, 0.072)
#: Joint ranges (rad), +- each value.
JOINT_LIMITS = (2.9, 2.6, 2.9)
GRAVITY_O = np.array([0.0, 0.0, -9.81])


def _cumulative(q: Array) -> Array:
    return np.cumsum(q, axis=-1)


def scara_kinematics(
    q: ArrayLike, qd: ArrayLike, qdd: ArrayLike, lengths: tuple[float, ...] = LINK_LENGTHS
) -> dict[str, Array]:
    """E's planar motion from joint values (..., 3).

    Returns ``p_OE`` (..., 3), ``phi_E``, ``w_OE_E`` and ``dw_OE_E`` (..., 3) (vertical),
    ``v_OE_O`` and ``a_OE_O`` (..., 3) and ``a_OE_E`` = R_EO a_OE_O (the inertial acceleration
    of E's origin in E axes), ``joints_O`` (..., 3, 3): positions of joints 1..3 and
    ``joint_velocities_O`` (..., 3, 3) their velocities.
    """
    q, qd, qdd = (np.asarray(x, dtype=float) for x in (q, qd, qdd))
    th, thd, thdd = _cumulative(q), _cumulative(qd), _cumulative(qdd)
    L = np.asarray(lengths, dtype=float)
    c, s = np.cos(th), np.sin(th)
    # link i adds l (c, s); velocity l thd (-s, c); accel l (thdd (-s, c) - thd^2 (c, s))
    px, py = L * c, L * s
    vx, vy = -L * thd * s, L * thd * c
    ax = L * (-thdd * s - thd**2 * c)
    ay = L * (thdd * c - thd**2 * s)
    zeros = np.zeros(q.shape[:-1])

    def stack(x: Array, y: Array) -> Array:
        return np.stack([x, y, np.zeros_like(x)], axis=-1)

    # joints: joint 1 at O, joint 2 after link 1, joint 3 after link 2.
    cx, cy = np.cumsum(px, axis=-1), np.cumsum(py, axis=-1)
    cvx, cvy = np.cumsum(vx, axis=-1), np.cumsum(vy, axis=-1)
    joints = np.stack([stack(zeros, zeros), stack(cx[..., 0], cy[..., 0]),
                       stack(cx[..., 1], cy[..., 1])], axis=-2)
    jvel = np.stack([stack(zeros, zeros), stack(cvx[..., 0], cvy[..., 0]),
                     stack(cvx[..., 1], cvy[..., 1])], axis=-2)
    phi = th[..., 2]
    a_O = stack(ax.sum(-1), ay.sum(-1))
    cp, sp = np.cos(phi), np.sin(phi)
    a_E = np.stack([cp * a_O[..., 0] + sp * a_O[..., 1], -sp * a_O[..., 0] + cp * a_O[..., 1],
                    zeros], axis=-1)
    return {
        "p_OE": stack(cx[..., 2], cy[..., 2]),
        "phi_E": phi,
        "v_OE_O": stack(cvx[..., 2], cvy[..., 2]),
        "a_OE_O": a_O,
        "a_OE_E": a_E,
        "w_OE_E": np.stack([zeros, zeros, thd[..., 2]], axis=-1),
        "dw_OE_E": np.stack([zeros, zeros, thdd[..., 2]], axis=-1),
        "joints_O": joints,
        "joint_velocities_O": jvel,
    }


def point_speeds(kin: dict[str, Array], points_E: ArrayLike) -> Array:
    """Speeds (..., k) of points rigidly attached to E (given in E, (k, 3)).

    v_P = v_OE + w x (R_OE r_EP): the vertical component of r does not move (w is vertical).
    """
    r = np.asarray(points_E, dtype=float)
    phi = kin["phi_E"][..., None]
    rx = np.cos(phi) * r[:, 0] - np.sin(phi) * r[:, 1]
    ry = np.sin(phi) * r[:, 0] + np.cos(phi) * r[:, 1]
    wz = kin["w_OE_E"][..., 2:3]
    vx = kin["v_OE_O"][..., 0:1] - wz * ry
    vy = kin["v_OE_O"][..., 1:2] + wz * rx
    return np.hypot(vx, vy)
