"""The simulated person: a hand with arm impedance, gripping the object at H, in 3-D.

Model (docs/testbed_model.md has the literature values):

* the hand is a rigid body of mass ``m_h`` and isotropic rotational inertia ``I_h``, with
  pose (p_h, R_Oh) and twist (v_h, w_h) in O;
* the arm pulls it toward the *intended* pose (p_i, R_Oi) through an endpoint impedance
      m_h dv_h/dt = K_a (p_i - p_h) + D_a (v_i - v_h) + f_ff - f_g
      I_h dw_h/dt = k_w log(R_Oi R_Oh^T) + d_w (w_i - w_h) - n_g
* the hand holds the object at H through a stiff grip (skin and palm compliance)
      f_g = K_g (p_h - p_H) + D_g (v_h - v_H),   n_g = k_g log(R_Oh R_OH^T) + d_g (w_h - w_H)
  which is the operator's true wrench on the object at H: F_a = [f_g; n_g] in O.

The intent is a sequence of minimum-jerk moves (Flash & Hogan 1985) of H's position and of
the grip's orientation (each rotation about a fixed axis, so the angular velocity is that axis
times the profile's rate). The hand is integrated by semi-implicit Euler at the physics rate,
inside the plant's substep loop, so it reacts to how the object moves. The hand's own weight
is the person's to carry; gravity acts on the real object, and what the robot does not carry
of it, the operator's arm does: through its stiffness, and through ``feedforward_force``
f_ff, the force a person sets up to hold the weight they expect (E3: the virtual box's).

On the planar SCARA the object only translates in the horizontal plane and turns about Z_O:
the grip's other components then stay zero and the model is the paper's planar hand.

The arithmetic is that of odv.sim.kernels: :class:`Operator` holds its arrays and calls it, and
the compiled plant (odv.sim.loop) runs the same kernels on them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from odv import validation as val
from odv.arrays import float_array
from odv.errors import ParameterError
from odv.sim import kernels as K
from odv.spatial.rotation import so3_exp, so3_log

Array = NDArray[np.float64]

FRAMES = ("O", "H0")
#: the largest rotation of one move: a move turns about one axis by less than half a turn
MAX_MOVE_ANGLE = 0.9 * math.pi


def min_jerk(tau: float) -> tuple[float, float, float]:
    """Minimum-jerk profile s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5 on [0, 1] and its first two
    derivatives with respect to tau (clamped outside [0, 1]); odv.sim.kernels.min_jerk."""
    s, ds, dds = K.min_jerk(float(tau))
    return s, ds, dds


@dataclass(frozen=True)
class OperatorParams:
    """Hand impedance, grip and intent. SI units; defaults documented in testbed_model.md.

    ``waypoints`` is a sequence of rows; at each row's time t (s, strictly increasing, > 0)
    the intent reaches the pose the row gives, relative to the grip pose at the start:

    * 7 values (t, dx, dy, dz, rx, ry, rz): the grip point displaced by (dx, dy, dz) m and the
      grip turned by the rotation vector (rx, ry, rz) rad, both along the axes of ``frame``;
    * 4 values (t, a, b, dpsi), the planar shorthand: with ``frame = "O"``, (a, b) along
      (X_O, Y_O); with ``frame = "H0"``, along (Y_H, Z_H) of the initial H frame (for E1: b is
      along Z_B); the grip turned by dpsi about Z_O (counter-clockwise from above).

    Each move starts at the previous row (the first at the start pose), follows a minimum-jerk
    profile and turns about one axis by less than 0.9 pi; after the last row the intent holds.
    ``frame = "O"``: the world's axes; ``"H0"``: the axes of H at the start. With ``pivot`` (an
    offset from the initial H, 3 values in the frame's axes, or 2 as (Y_H, Z_H) / (X_O, Y_O) in
    the planar shorthand) the intent is a rigid turn of the grip about the pivot (the rows'
    displacements must then be 0), so the grip point moves on a circle (E2: the pivot is C).
    ``feedforward_force`` (N, in O): a constant force the arm adds to its impedance.
    ``co_contraction`` (> 0, 1 = relaxed as the defaults): the person stiffens the arm by
    co-contracting; the arm's and wrist's stiffness scale by it, their damping by its square
    root (the damping ratio is kept).
    """

    hand_mass: float = 1.5
    arm_stiffness: float = 400.0
    arm_damping: float = 20.0
    hand_inertia: float = 4.0e-3
    wrist_stiffness: float = 3.0
    wrist_damping: float = 0.05
    grip_stiffness: float = 3000.0
    grip_damping: float = 30.0
    grip_torsional_stiffness: float = 20.0
    grip_torsional_damping: float = 0.2
    waypoints: tuple[tuple[float, ...], ...] = ()
    frame: str = "O"
    pivot: tuple[float, ...] | None = None
    feedforward_force: tuple[float, float, float] = (0.0, 0.0, 0.0)
    co_contraction: float = 1.0
    _wp: Array = field(init=False, repr=False, compare=False)
    _planar_turn: bool = field(init=False, repr=False, compare=False, default=False)

    def __post_init__(self) -> None:
        for name in ("hand_mass", "hand_inertia", "grip_stiffness", "grip_torsional_stiffness",
                     "co_contraction"):
            object.__setattr__(self, name, val.positive(name, getattr(self, name)))
        for name in ("arm_stiffness", "arm_damping", "wrist_stiffness", "wrist_damping",
                     "grip_damping", "grip_torsional_damping"):
            object.__setattr__(self, name, val.nonnegative(name, getattr(self, name)))
        val.one_of("frame", self.frame, FRAMES)
        ff = val.finite_array("feedforward_force", self.feedforward_force, (3,))
        object.__setattr__(self, "feedforward_force", tuple(map(float, ff)))
        # absurd magnitudes (a typo, 1e308) are refused before MuJoCo is handed them
        for key, low, high, unit in (("hand_mass", 1e-3, 1e3, "kg"),
                                     ("hand_inertia", 1e-7, 1e2, "kg m^2"),
                                     ("co_contraction", 1e-3, 1e3, "")):
            val.in_range(key, getattr(self, key), low, high, unit)
        for key, limit, unit in (("arm_stiffness", 1e9, "N/m"), ("arm_damping", 1e9, "N s/m"),
                                 ("grip_stiffness", 1e9, "N/m"), ("grip_damping", 1e9, "N s/m"),
                                 ("wrist_stiffness", 1e8, "N m/rad"),
                                 ("wrist_damping", 1e8, "N m s/rad"),
                                 ("grip_torsional_stiffness", 1e8, "N m/rad"),
                                 ("grip_torsional_damping", 1e8, "N m s/rad"),
                                 ("feedforward_force", 1e4, "N")):
            val.at_most(key, getattr(self, key), limit, unit)
        rows = [tuple(r) if isinstance(r, list | tuple) else (r,) for r in self.waypoints]
        widths = {len(r) for r in rows}
        if len(widths) > 1 or widths - {4, 7}:
            raise ParameterError("waypoints", "rows must all have 4 values (t, a, b, dpsi) or "
                                 "all 7 (t, dx, dy, dz, rx, ry, rz)", self.waypoints)
        planar = widths == {4}
        wp = val.finite_array("waypoints", np.array(rows, dtype=float).reshape(len(rows), -1),
                              (len(rows), 4 if planar else 7)) if rows else np.zeros((0, 7))
        t = np.concatenate([[0.0], wp[:, 0]])
        if np.any(np.diff(t) <= 0.0):
            raise ParameterError(
                "waypoints", "times must be > 0 and strictly increasing", self.waypoints
            )
        object.__setattr__(self, "waypoints", tuple(tuple(map(float, w)) for w in wp))
        val.at_most("waypoints", wp[:, 1:3 if planar else 4], 10.0, "m (the displacements)")
        if planar:  # (t, a, b, dpsi) -> (t, d, r) in the frame's axes, dpsi about Z_O
            d = (np.c_[np.zeros(len(wp)), wp[:, 1:3]] if self.frame == "H0"
                 else np.c_[wp[:, 1:3], np.zeros(len(wp))])
            wp = np.c_[wp[:, :1], d, np.zeros((len(wp), 2)), wp[:, 3]]
            object.__setattr__(self, "_planar_turn", True)
        else:
            object.__setattr__(self, "_planar_turn", False)
        object.__setattr__(self, "_wp", wp)
        rot = np.vstack([np.zeros(3), wp[:, 4:7]])
        for k in range(len(wp)):
            step = so3_log(so3_exp(rot[k + 1]) @ so3_exp(rot[k]).T)
            if np.linalg.norm(step) > MAX_MOVE_ANGLE:
                raise ParameterError("waypoints", f"row {k + 1} turns more than 0.9 pi rad from "
                                     "the previous one (split the move)", self.waypoints[k])
        if self.pivot is not None:
            piv = np.asarray(self.pivot, dtype=float).ravel()
            if piv.size not in (2, 3):
                raise ParameterError("pivot", "must have 2 (planar) or 3 values", self.pivot)
            piv = val.finite_array("pivot", piv, (piv.size,))
            val.at_most("pivot", piv, 10.0, "m")
            object.__setattr__(self, "pivot", tuple(map(float, piv)))
            if np.any(wp[:, 1:4] != 0.0):
                raise ParameterError(
                    "waypoints",
                    "with a pivot, the displacements must be 0 (the grip turns)",
                    self.waypoints,
                )
            if not np.any(piv):
                raise ParameterError("pivot", "must differ from the initial grip point", piv)

    @property
    def pivot_3d(self) -> Array | None:
        """The pivot's offset from the initial H along the frame's axes (3,), or None."""
        if self.pivot is None:
            return None
        piv = np.asarray(self.pivot, dtype=float)
        if piv.size == 3:
            return piv
        return np.array([0.0, *piv]) if self.frame == "H0" else np.array([*piv, 0.0])

    # -- derived numbers used by docs and tests
    @property
    def arm_natural_frequency(self) -> float:
        """sqrt(c K_a / m_h), rad/s: the hand on the arm alone (object released), with the
        co-contraction c."""
        return math.sqrt(self.co_contraction * self.arm_stiffness / self.hand_mass)

    @property
    def arm_damping_ratio(self) -> float:
        return self.arm_damping / (2.0 * math.sqrt(self.arm_stiffness * self.hand_mass))


class Operator:
    """Hand block: ``step(p_OH, R_OH, v_OH_O, w_OH_O) -> F_a`` (6,) at H in O, every ``dt``.

    ``dt`` is the physics timestep (the plant calls it once per substep). The block owns the
    arrays of odv.sim.kernels: ``P`` (the parameters, the grip pose set by :meth:`reset` and
    the waypoints resolved in O) and ``S`` (the hand's state and the last grip wrench); its
    methods call the kernels, which the compiled plant (odv.sim.loop) runs on the same arrays.
    """

    def __init__(self, params: OperatorParams, dt: float) -> None:
        self.params = params
        self.dt = val.positive("dt", dt, "s")
        p = params
        self.P = np.zeros(K.OP_WP + K.OP_WP_SIZE * len(params._wp))
        # co-contraction c scales the arm's and wrist's stiffness by c and their damping by
        # sqrt(c): stiffer, same damping ratio (docs/testbed_model.md)
        c, rc = p.co_contraction, math.sqrt(p.co_contraction)
        self.P[K.OP_MH:K.OP_DGT + 1] = (
            p.hand_mass, c * p.arm_stiffness, rc * p.arm_damping, p.hand_inertia,
            c * p.wrist_stiffness, rc * p.wrist_damping, p.grip_stiffness, p.grip_damping,
            p.grip_torsional_stiffness, p.grip_torsional_damping)
        self.P[K.OP_DT] = self.dt
        self.P[K.OP_FF:K.OP_FF + 3] = p.feedforward_force
        self.S = np.zeros(K.OS_SIZE)
        self._vel6 = np.zeros(6)
        self.reset(np.zeros(3), np.eye(3))

    def reset(self, p_OH: ArrayLike, R_OH: ArrayLike) -> None:
        """Start gripping at H (position ``p_OH`` in O, orientation ``R_OH``), at rest: the
        waypoints are resolved in O from this pose."""
        p0 = val.finite_array("p_OH", p_OH, (3,))
        R0 = val.finite_array("R_OH", R_OH, (3, 3))
        P, S, prm = self.P, self.S, self.params
        A = R0 if prm.frame == "H0" else np.eye(3)
        P[K.OP_ORIGIN:K.OP_ORIGIN + 3] = p0
        P[K.OP_R0:K.OP_R0 + 9] = R0.ravel()
        piv = prm.pivot_3d
        P[K.OP_PIVOT] = 0.0 if piv is None else 1.0
        P[K.OP_PIV:K.OP_PIV + 3] = 0.0 if piv is None else p0 + A @ piv
        R_prev = np.eye(3)
        for k, row in enumerate(prm._wp):
            o = K.OP_WP + K.OP_WP_SIZE * k
            # the planar shorthand turns about Z_O whatever the frame
            r = row[4:7] if prm._planar_turn else A @ row[4:7]
            R_k = so3_exp(r)
            P[o + K.WP_T] = row[0]
            P[o + K.WP_D:o + K.WP_D + 3] = A @ row[1:4]
            P[o + K.WP_R:o + K.WP_R + 9] = R_k.ravel()
            P[o + K.WP_A:o + K.WP_A + 3] = so3_log(R_k @ R_prev.T)
            R_prev = R_k
        S[:] = 0.0
        S[K.OS_PH:K.OS_PH + 3] = p0
        S[K.OS_RH:K.OS_RH + 9] = R0.ravel()
        self.wrench(p0, R0, np.zeros(3), np.zeros(3))

    # ------------------------------------------------------------------ state
    @property
    def t(self) -> float:
        """Time since the reset (s)."""
        return float(self.S[K.OS_T])

    @property
    def p_h(self) -> Array:
        """The hand's position in O, m (a view)."""
        return self.S[K.OS_PH:K.OS_PH + 3]

    @property
    def v_h(self) -> Array:
        """The hand's velocity in O, m/s (a view)."""
        return self.S[K.OS_VH:K.OS_VH + 3]

    @property
    def R_Oh(self) -> Array:
        """The hand's orientation in O (a copy)."""
        return self.S[K.OS_RH:K.OS_RH + 9].reshape(3, 3).copy()

    @property
    def w_h(self) -> Array:
        """The hand's angular velocity in O, rad/s (a view)."""
        return self.S[K.OS_WH:K.OS_WH + 3]

    # ------------------------------------------------------------------ intent
    def intent(self, t: float) -> tuple[Array, Array, Array, Array, Array, Array]:
        """Intended (p_i, v_i, a_i) of the grip point in O and (R_Oi, w_i, dw_i/dt) at t
        (copies; evaluating the intent does not change the hand's state)."""
        tmp = self.S.copy()
        K.operator_intent(self.P, tmp, float(t))
        i = tmp[K.OS_I:K.OS_I + 24]
        return (i[K.I_P:K.I_P + 3], i[K.I_V:K.I_V + 3], i[K.I_A:K.I_A + 3],
                i[K.I_R:K.I_R + 9].reshape(3, 3), i[K.I_W:K.I_W + 3], i[K.I_DW:K.I_DW + 3])

    # ------------------------------------------------------------------ step
    @staticmethod
    def _pose(p_OH: ArrayLike, R_OH: ArrayLike) -> tuple[Array, Array]:
        """H's pose as the kernels read it, p (3) and R row-major (9; ``R_OH`` may be 3x3):
        shapes checked, and own writable copies, so that the kernels have one compiled
        version."""
        try:
            R = np.array(R_OH, dtype=float)
        except (TypeError, ValueError, OverflowError):
            raise ParameterError("R_OH", "must be numeric", R_OH) from None
        if R.shape not in ((3, 3), (9,)):
            raise ParameterError("R_OH", f"must have shape (3, 3) or (9,), has shape {R.shape}")
        return float_array("p_OH", p_OH, (3,)).copy(), R.reshape(9)

    def _twist(self, v_OH_O: ArrayLike, w_OH_O: ArrayLike) -> Array:
        self._vel6[:3] = float_array("w_OH_O", w_OH_O, (3,))
        self._vel6[3:] = float_array("v_OH_O", v_OH_O, (3,))
        return self._vel6

    def wrench(self, p_OH: ArrayLike, R_OH: ArrayLike, v_OH_O: ArrayLike,
               w_OH_O: ArrayLike) -> Array:
        """The grip wrench on the object at H, [f; n] in O (N, N m), without advancing.

        ``p_OH``, ``R_OH``: the pose of the object's frame H in O; ``v_OH_O``, ``w_OH_O``: its
        velocity and angular velocity in O. Returns a view of the block's state (copy it to
        keep it).
        """
        K.operator_wrench(self.P, self.S, *self._pose(p_OH, R_OH), 0,
                          self._twist(v_OH_O, w_OH_O))
        return self.S[K.OS_F:K.OS_F + 6]

    def step(self, p_OH: ArrayLike, R_OH: ArrayLike, v_OH_O: ArrayLike,
             w_OH_O: ArrayLike) -> Array:
        """:meth:`wrench` at the current state, then advance the hand by ``dt``."""
        K.operator_step(self.P, self.S, *self._pose(p_OH, R_OH), 0,
                        self._twist(v_OH_O, w_OH_O))
        return self.S[K.OS_F:K.OS_F + 6]
