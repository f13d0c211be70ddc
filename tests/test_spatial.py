"""Property tests of the spatial math; scipy's Rotation is the independent reference."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from odv.spatial import (
    E_zyz,
    E_zyz_inv,
    R_from_euler_zyz,
    R_from_quat,
    compose,
    euler_rates_from_omega,
    euler_zyz_from_R,
    invert,
    is_rotation,
    omega_from_euler_rates,
    quat_from_R,
    rot_x,
    rot_y,
    rot_z,
    shift_twist,
    shift_wrench,
    skew,
    so3_exp,
    so3_log,
    twist_transform,
    unskew,
    wrench_transform,
)
from odv.spatial.euler_rates import EulerSingularityError, is_singular

angle = st.floats(-np.pi, np.pi, allow_nan=False)
theta_regular = st.floats(1e-3, np.pi - 1e-3)
coord = st.floats(-10.0, 10.0, allow_nan=False)
vec3 = st.tuples(coord, coord, coord).map(np.array)
vec6 = st.tuples(*[coord] * 6).map(np.array)
rotation = st.tuples(angle, st.floats(0.0, np.pi), angle).map(lambda e: R_from_euler_zyz(*e))


@given(vec3, vec3)
def test_skew_is_cross_product_and_unskew_inverts(a, b):
    np.testing.assert_allclose(skew(a) @ b, np.cross(a, b), atol=1e-12)
    np.testing.assert_allclose(skew(a).T, -skew(a))
    np.testing.assert_allclose(unskew(skew(a)), a)


@given(angle)
def test_elementary_rotations_match_scipy(a):
    for fn, axis in ((rot_x, "x"), (rot_y, "y"), (rot_z, "z")):
        np.testing.assert_allclose(fn(a), Rotation.from_euler(axis, a).as_matrix(), atol=1e-12)


@given(angle, st.floats(0.0, np.pi), angle)
def test_zyz_matches_scipy_intrinsic_and_is_orthonormal(phi, theta, psi):
    R = R_from_euler_zyz(phi, theta, psi)
    ref = Rotation.from_euler("ZYZ", [phi, theta, psi]).as_matrix()
    np.testing.assert_allclose(R, ref, atol=1e-12)
    assert is_rotation(R)


@given(angle, theta_regular, angle)
def test_zyz_round_trip_away_from_singularity(phi, theta, psi):
    phi2, theta2, psi2 = euler_zyz_from_R(R_from_euler_zyz(phi, theta, psi))
    np.testing.assert_allclose(theta2, theta, atol=1e-7)
    # Angles are defined modulo 2 pi.
    np.testing.assert_allclose(np.cos(phi2 - phi), 1.0, atol=1e-9)
    np.testing.assert_allclose(np.cos(psi2 - psi), 1.0, atol=1e-9)


@given(angle, angle, st.sampled_from([0.0, np.pi]))
def test_zyz_singular_set_is_handled_without_division(phi, psi, theta):
    R = R_from_euler_zyz(phi, theta, psi)
    angles = euler_zyz_from_R(R)
    assert all(np.isfinite(a) for a in angles)
    assert angles[0] == 0.0
    np.testing.assert_allclose(R_from_euler_zyz(*angles), R, atol=1e-9)


@given(rotation)
def test_zyz_from_R_reconstructs_any_rotation(R):
    np.testing.assert_allclose(R_from_euler_zyz(*euler_zyz_from_R(R)), R, atol=1e-7)


@given(angle, angle, angle, angle)
def test_zyz_composition_about_common_z(phi1, phi2, theta, psi):
    # Rz(a) R(phi, theta, psi) = R(phi + a, theta, psi): ZYZ composes additively in phi.
    np.testing.assert_allclose(
        rot_z(phi2) @ R_from_euler_zyz(phi1, theta, psi),
        R_from_euler_zyz(phi1 + phi2, theta, psi),
        atol=1e-12,
    )
    np.testing.assert_allclose(
        R_from_euler_zyz(phi1, theta, psi) @ rot_z(phi2),
        R_from_euler_zyz(phi1, theta, psi + phi2),
        atol=1e-12,
    )


@given(angle, theta_regular, angle, vec3)
def test_euler_rate_matrix_is_the_derivative_of_R(phi, theta, psi, rates):
    # w x R = dR/dt for the parent-frame angular velocity w = E(phi, theta) rates (eqs. 5, 24).
    h = 1e-6
    ang = np.array([phi, theta, psi])
    Rp = R_from_euler_zyz(*(ang + h * rates))
    Rm = R_from_euler_zyz(*(ang - h * rates))
    dR = (Rp - Rm) / (2 * h)
    R = R_from_euler_zyz(*ang)
    w = omega_from_euler_rates(phi, theta, rates)
    np.testing.assert_allclose(unskew(dR @ R.T), w, atol=1e-6 * (1 + np.abs(rates).max()))


@given(angle, theta_regular, vec3)
def test_euler_rate_maps_are_inverse(phi, theta, w):
    np.testing.assert_allclose(E_zyz_inv(phi, theta) @ E_zyz(phi, theta), np.eye(3), atol=1e-6)
    np.testing.assert_allclose(
        omega_from_euler_rates(phi, theta, euler_rates_from_omega(phi, theta, w)),
        w,
        atol=1e-6 * (1 + np.abs(w).max()),
    )


def test_euler_rate_inverse_refuses_the_singular_set():
    assert is_singular(0.0) and is_singular(np.pi) and not is_singular(np.pi / 2)
    with pytest.raises(EulerSingularityError):
        E_zyz_inv(0.3, 0.0)


@given(vec3)
def test_so3_exp_log_round_trip(w):
    n = np.linalg.norm(w)
    if n > np.pi - 1e-6:
        w = w * (np.pi - 1e-3) / n
    R = so3_exp(w)
    assert is_rotation(R)
    np.testing.assert_allclose(R, Rotation.from_rotvec(w).as_matrix(), atol=1e-10)
    np.testing.assert_allclose(so3_log(R), w, atol=1e-7)


@given(rotation)
def test_quaternion_round_trip(R):
    q = quat_from_R(R)
    assert q[0] >= 0.0
    np.testing.assert_allclose(np.linalg.norm(q), 1.0)
    np.testing.assert_allclose(R_from_quat(q), R, atol=1e-10)


@given(rotation, st.sampled_from([0.0, 1e-9, 1e-3]), st.integers(0, 2**32 - 1))
def test_the_quaternion_of_one_matrix_is_that_of_a_stack_of_it_to_the_bit(R, noise, seed):
    """One matrix takes a scalar path (a run's set-up converts hundreds): the same numbers
    as the stacked form, also off-orthonormal and at the ties of Shepperd's choice."""
    R = R + noise * np.random.default_rng(seed).standard_normal((3, 3))
    for M in (R, np.eye(3), np.diag([1.0, -1.0, -1.0]), np.diag([-1.0, -1.0, 1.0])):
        np.testing.assert_array_equal(quat_from_R(M), quat_from_R(np.stack([M, M]))[0])
    assert np.isnan(quat_from_R(np.full((3, 3), np.nan))).all()


def test_functions_broadcast_over_samples():
    rng = np.random.default_rng(0)
    ang = rng.uniform(0.2, 2.9, size=(5, 3))
    R = R_from_euler_zyz(ang[:, 0], ang[:, 1], ang[:, 2])
    assert R.shape == (5, 3, 3)
    for i in range(5):
        np.testing.assert_allclose(R[i], R_from_euler_zyz(*ang[i]))
    np.testing.assert_allclose(np.stack(euler_zyz_from_R(R), axis=-1), ang, atol=1e-9)
    np.testing.assert_allclose(R_from_quat(quat_from_R(R)), R, atol=1e-10)
    assert E_zyz(ang[:, 0], ang[:, 1]).shape == (5, 3, 3)


@given(vec6, rotation, vec3)
def test_wrench_moved_there_and_back_is_unchanged(F_A, R_BA, p_BA_B):
    F_B = shift_wrench(F_A, R_BA, p_BA_B)
    np.testing.assert_allclose(F_B, wrench_transform(R_BA, p_BA_B) @ F_A, atol=1e-9)
    R_AB, p_AB_A = invert(R_BA, p_BA_B)
    np.testing.assert_allclose(shift_wrench(F_B, R_AB, p_AB_A), F_A, atol=1e-8)


@given(vec6, vec6, rotation, vec3)
def test_power_is_invariant_under_change_of_point_and_frame(F_A, V_A, R_BA, p_BA_B):
    F_B = shift_wrench(F_A, R_BA, p_BA_B)
    V_B = shift_twist(V_A, R_BA, p_BA_B)
    np.testing.assert_allclose(V_B, twist_transform(R_BA, p_BA_B) @ V_A, atol=1e-9)
    np.testing.assert_allclose(F_B @ V_B, F_A @ V_A, atol=1e-7 * (1 + abs(F_A @ V_A)))


@given(vec3, vec3, vec3)
def test_moment_about_a_new_point_is_r_cross_f(f, p_OA, p_OB):
    # A pure force applied at A: its moment about B is (p_A - p_B) x f (frames aligned).
    F_A = np.concatenate([f, np.zeros(3)])
    F_B = shift_wrench(F_A, np.eye(3), p_OA - p_OB)
    np.testing.assert_allclose(F_B[3:], np.cross(p_OA - p_OB, f), atol=1e-9)


@given(vec6, rotation, vec3)
def test_twist_of_a_rigid_body_seen_at_another_point(V_A, R_BA, p_BA_B):
    # Velocity of point B = v_A + w x (p_B - p_A), computed in A's axes then rotated.
    R_AB, p_AB_A = invert(R_BA, p_BA_B)
    v_B_in_A = V_A[:3] + np.cross(V_A[3:], p_AB_A)
    V_B = shift_twist(V_A, R_BA, p_BA_B)
    np.testing.assert_allclose(V_B[:3], R_BA @ v_B_in_A, atol=1e-8)
    np.testing.assert_allclose(V_B[3:], R_BA @ V_A[3:], atol=1e-9)


@given(rotation, vec3, rotation, vec3)
@settings(max_examples=50)
def test_compose_and_invert_poses(R_AB, p_AB_A, R_BC, p_BC_B):
    R_AC, p_AC_A = compose(R_AB, p_AB_A, R_BC, p_BC_B)
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R_AB, p_AB_A
    U = np.eye(4)
    U[:3, :3], U[:3, 3] = R_BC, p_BC_B
    np.testing.assert_allclose((T @ U)[:3, :3], R_AC, atol=1e-9)
    np.testing.assert_allclose((T @ U)[:3, 3], p_AC_A, atol=1e-8)
    R_BA, p_BA_B = invert(R_AB, p_AB_A)
    R_I, p_0 = compose(R_AB, p_AB_A, R_BA, p_BA_B)
    np.testing.assert_allclose(R_I, np.eye(3), atol=1e-9)
    np.testing.assert_allclose(p_0, 0.0, atol=1e-8)
