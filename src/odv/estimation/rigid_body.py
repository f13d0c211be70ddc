"""Synthetic rigid-body motions known in closed form, and the wrenches Newton-Euler gives.

Used by the observer's tests, example and benchmark: a motion of the object's centre of
gravity B whose velocity, acceleration, angular velocity and angular acceleration are
analytic; the wrench the sensor at E then reads for a given operator wrench follows from
eqs. (15)-(16) and (14):

    inertial wrench at B, in B:  [m R_BO a_OB_O;  I_B dw_OB_B + w_OB_B x (I_B w_OB_B)]
    gravity wrench at B, in B:   [m R_BO g_O; 0]
    Newton-Euler:                inertial = F_Ba_B + F_Bm_B + gravity
    sensor reading:              F_m_E = F_Bm_B moved to E, in E (inverse of eq. 14)

The rotation is R_OB(t) = R0 exp([a] alpha(t)) exp([b] beta(t)) with unit axes a, b (in the
intermediate frames) and sinusoidal angles, so that its body angular velocity is

    w_OB_B = alpha' R2^T a + beta' b,        R2 = exp([b] beta)
    dw_OB_B = alpha'' R2^T a - alpha' beta' (b x R2^T a) + beta'' b

(derivation in docs/observer.md; a test checks it against finite differences). With a not
parallel to b the axis of rotation moves in the body: a general 3-D motion.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from odv.spatial import shift_wrench, so3_exp

Array = NDArray[np.float64]


@dataclass(frozen=True)
class BodyState:
    """The state of B at one instant: pose, velocities and accelerations."""

    R_OB: Array
    p_OB_O: Array
    v_OB_O: Array
    a_OB_O: Array
    w_OB_B: Array
    dw_OB_B: Array  # derivative of the body-frame components (= body components of dw_OB_O)

    @property
    def w_OB_O(self) -> Array:
        return self.R_OB @ self.w_OB_B

    @property
    def v_OB_B(self) -> Array:
        return self.R_OB.T @ self.v_OB_O


def _sin(amp: Array, freq: Array, phase: Array, t: float) -> tuple[Array, Array, Array]:
    w = 2.0 * np.pi * freq
    arg = w * t + phase
    return amp * np.sin(arg), amp * w * np.cos(arg), -amp * w * w * np.sin(arg)


@dataclass(frozen=True)
class SinusoidalMotion:
    """p_OB(t) = p0 + amp sin(2 pi f t + phase) per axis; R_OB(t) = R0 exp([a]alpha) exp([b]beta).

    alpha(t) = alpha0 + alpha_amp sin(2 pi alpha_freq t + alpha_phase), beta likewise.
    """

    p0: ArrayLike = (0.0, 0.0, 0.0)
    amp: ArrayLike = (0.0, 0.0, 0.0)
    freq: ArrayLike = (0.0, 0.0, 0.0)
    phase: ArrayLike = (0.0, 0.0, 0.0)
    R0: ArrayLike = field(default_factory=lambda: np.eye(3))
    axis_a: ArrayLike = (0.0, 0.0, 1.0)
    alpha: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)  # alpha0, amp, freq, phase
    axis_b: ArrayLike = (1.0, 0.0, 0.0)
    beta: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)

    def state(self, t: float) -> BodyState:
        p, v, a = _sin(np.asarray(self.amp, float), np.asarray(self.freq, float),
                       np.asarray(self.phase, float), t)
        ax = np.asarray(self.axis_a, float)
        bx = np.asarray(self.axis_b, float)
        ax, bx = ax / np.linalg.norm(ax), bx / np.linalg.norm(bx)
        al_s, dal, ddal = _sin(np.array(self.alpha[1]), np.array(self.alpha[2]),
                               np.array(self.alpha[3]), t)
        be_s, dbe, ddbe = _sin(np.array(self.beta[1]), np.array(self.beta[2]),
                               np.array(self.beta[3]), t)
        al, be = float(al_s) + self.alpha[0], float(be_s) + self.beta[0]
        R1, R2 = so3_exp(al * ax), so3_exp(be * bx)
        a_in_B = R2.T @ ax
        w_B = float(dal) * a_in_B + float(dbe) * bx
        dw_B = float(ddal) * a_in_B - float(dal) * float(dbe) * np.cross(bx, a_in_B) \
            + float(ddbe) * bx
        return BodyState(
            R_OB=np.asarray(self.R0, float) @ R1 @ R2,
            p_OB_O=np.asarray(self.p0, float) + p,
            v_OB_O=v,
            a_OB_O=a,
            w_OB_B=w_B,
            dw_OB_B=dw_B,
        )


def inertial_wrench_B(state: BodyState, mass: float, inertia_B: ArrayLike) -> Array:
    """[m R_BO a_OB_O; I dw + w x (I w)] at B, in B: the left-hand sides of eqs. (15)-(16)."""
    I_B = np.asarray(inertia_B, float)
    w = state.w_OB_B
    return np.concatenate([mass * (state.R_OB.T @ state.a_OB_O),
                           I_B @ state.dw_OB_B + np.cross(w, I_B @ w)])


def gravity_wrench_B(state: BodyState, mass: float, gravity_O: ArrayLike) -> Array:
    """The object's weight as a wrench at B (its centre of gravity), in B: [m R_BO g; 0]."""
    return np.concatenate([mass * (state.R_OB.T @ np.asarray(gravity_O, float)), np.zeros(3)])


def sensor_wrench_E(
    state: BodyState,
    mass: float,
    inertia_B: ArrayLike,
    gravity_O: ArrayLike,
    F_Ba_B: ArrayLike,
    R_EB: ArrayLike,
    p_EB_E: ArrayLike,
) -> Array:
    """^E F_m: the wrench the robot applies at E, in E, for operator wrench ``F_Ba_B`` at B.

    Newton-Euler (15)-(16): F_Bm = inertial - gravity - F_Ba at B; then moved to E.
    """
    F_Bm_B = (inertial_wrench_B(state, mass, inertia_B) - gravity_wrench_B(state, mass, gravity_O)
              - np.asarray(F_Ba_B, float))
    return shift_wrench(F_Bm_B, R_EB, p_EB_E)


def pose_twist_E(
    state: BodyState, R_EB: ArrayLike, p_EB_E: ArrayLike
) -> tuple[Array, Array, Array, Array]:
    """(R_OE, p_OE_O, v_OE_O, w_OE_O) of the sensor frame E rigidly attached to B."""
    R_EB = np.asarray(R_EB, float)
    R_OE = state.R_OB @ R_EB.T
    p_EB_O = R_OE @ np.asarray(p_EB_E, float)
    w_O = state.w_OB_O
    return R_OE, state.p_OB_O - p_EB_O, state.v_OB_O - np.cross(w_O, p_EB_O), w_O
