"""The closed-form motion generator against central finite differences of its own pose."""

from __future__ import annotations

import numpy as np

from odv.estimation import rigid_body as rb
from odv.spatial import so3_log

MOTION = rb.SinusoidalMotion(
    p0=(0.5, 0.2, 0.0), amp=(0.05, 0.04, 0.03), freq=(2.0, 1.5, 1.0), phase=(0.0, 1.0, 2.0),
    axis_a=(0.0, 0.3, 1.0), alpha=(0.3, 0.8, 1.5, 0.0),
    axis_b=(1.0, 0.3, 0.0), beta=(0.1, 0.6, 2.0, 1.0),
)


def test_velocities_and_accelerations_match_finite_differences():
    h = 1e-5
    for t in (0.0, 0.37, 1.21):
        s, sp, sm = MOTION.state(t), MOTION.state(t + h), MOTION.state(t - h)
        np.testing.assert_allclose((sp.p_OB_O - sm.p_OB_O) / (2 * h), s.v_OB_O, atol=1e-8)
        np.testing.assert_allclose((sp.v_OB_O - sm.v_OB_O) / (2 * h), s.a_OB_O, atol=1e-7)
        # body angular velocity: R(t)^T R(t+h) = exp([w_B] h) to first order
        w_fd = (so3_log(s.R_OB.T @ sp.R_OB) - so3_log(s.R_OB.T @ sm.R_OB)) / (2 * h)
        np.testing.assert_allclose(w_fd, s.w_OB_B, atol=1e-7)
        np.testing.assert_allclose((sp.w_OB_B - sm.w_OB_B) / (2 * h), s.dw_OB_B, atol=1e-6)
        assert np.abs(s.dw_OB_B).max() > 1.0  # the axis moves: a general 3-D motion


def test_newton_euler_balance_and_E_kinematics():
    """inertial = operator + robot + gravity at B; E's velocity is that of a point of the body."""
    R_EB = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, -1.0], [-1.0, 0.0, 0.0]])
    p_EB_E = np.array([0.0, -0.342, 0.0])
    I_B = np.diag([1.57e-2, 1.57e-2, 3.4e-4])
    g = np.array([0.0, 0.0, -9.81])
    F_a = np.array([1.0, 2.0, -3.0, 0.1, 0.2, -0.3])
    s = MOTION.state(0.8)
    F_m_E = rb.sensor_wrench_E(s, 1.12, I_B, g, F_a, R_EB, p_EB_E)
    # move F_m from E back to B by hand: moment about B = n_E + (E - B) x f
    f_B = R_EB.T @ F_m_E[:3]
    n_B = R_EB.T @ F_m_E[3:] + np.cross(-R_EB.T @ p_EB_E, f_B)
    total = F_a + np.r_[f_B, n_B] + rb.gravity_wrench_B(s, 1.12, g)
    np.testing.assert_allclose(total, rb.inertial_wrench_B(s, 1.12, I_B), atol=1e-12)
    h = 1e-5
    _, pp, _, _ = rb.pose_twist_E(MOTION.state(0.8 + h), R_EB, p_EB_E)
    _, pm, _, _ = rb.pose_twist_E(MOTION.state(0.8 - h), R_EB, p_EB_E)
    _, _, v_OE_O, w_OE_O = rb.pose_twist_E(s, R_EB, p_EB_E)
    np.testing.assert_allclose((pp - pm) / (2 * h), v_OE_O, atol=1e-8)
    np.testing.assert_allclose(w_OE_O, s.R_OB @ s.w_OB_B)
