"""Scalar 3-D algebra for compiled kernels: matrices are row-major 3x3 at an offset of a
flat array, vectors are three scalars (no temporary arrays in a control cycle)."""

from __future__ import annotations

import math

from numba import njit


@njit(cache=True, error_model="numpy", inline="always")
def mv(A, o, x0, x1, x2):
    """A x, A at A[o:o+9]."""
    return (A[o] * x0 + A[o + 1] * x1 + A[o + 2] * x2,
            A[o + 3] * x0 + A[o + 4] * x1 + A[o + 5] * x2,
            A[o + 6] * x0 + A[o + 7] * x1 + A[o + 8] * x2)


@njit(cache=True, error_model="numpy", inline="always")
def mtv(A, o, x0, x1, x2):
    """A^T x, A at A[o:o+9]."""
    return (A[o] * x0 + A[o + 3] * x1 + A[o + 6] * x2,
            A[o + 1] * x0 + A[o + 4] * x1 + A[o + 7] * x2,
            A[o + 2] * x0 + A[o + 5] * x1 + A[o + 8] * x2)


@njit(cache=True, error_model="numpy", inline="always")
def cross(a0, a1, a2, b0, b1, b2):
    """a x b."""
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


@njit(cache=True, error_model="numpy", inline="always")
def mm(A, a, B, b, C, c):
    """C = A B (each row-major 3x3 at its offset; C may not alias A or B)."""
    for i in range(3):
        for j in range(3):
            C[c + 3 * i + j] = (A[a + 3 * i] * B[b + j] + A[a + 3 * i + 1] * B[b + 3 + j]
                                + A[a + 3 * i + 2] * B[b + 6 + j])


@njit(cache=True, error_model="numpy", inline="always")
def mtm(A, a, B, b, C, c):
    """C = A^T B (each row-major 3x3 at its offset; C may not alias A or B)."""
    for i in range(3):
        for j in range(3):
            C[c + 3 * i + j] = (A[a + i] * B[b + j] + A[a + 3 + i] * B[b + 3 + j]
                                + A[a + 6 + i] * B[b + 6 + j])


@njit(cache=True, error_model="numpy", inline="always")
def mmt(A, a, B, b, C, c):
    """C = A B^T (each row-major 3x3 at its offset; C may not alias A or B)."""
    for i in range(3):
        for j in range(3):
            C[c + 3 * i + j] = (A[a + 3 * i] * B[b + 3 * j] + A[a + 3 * i + 1] * B[b + 3 * j + 1]
                                + A[a + 3 * i + 2] * B[b + 3 * j + 2])


@njit(cache=True, error_model="numpy", inline="always")
def so3_exp(w0, w1, w2, R, o):
    """R[o:o+9] = exp([w x]), the rotation by |w| rad about w / |w| (Rodrigues; series near 0)."""
    th2 = w0 * w0 + w1 * w1 + w2 * w2
    if th2 < 1e-12:
        a, b = 1.0 - th2 / 6.0, 0.5 - th2 / 24.0
    else:
        th = math.sqrt(th2)
        a, b = math.sin(th) / th, (1.0 - math.cos(th)) / th2
    R[o] = 1.0 - b * (w1 * w1 + w2 * w2)
    R[o + 1] = b * w0 * w1 - a * w2
    R[o + 2] = b * w0 * w2 + a * w1
    R[o + 3] = b * w0 * w1 + a * w2
    R[o + 4] = 1.0 - b * (w0 * w0 + w2 * w2)
    R[o + 5] = b * w1 * w2 - a * w0
    R[o + 6] = b * w0 * w2 - a * w1
    R[o + 7] = b * w1 * w2 + a * w0
    R[o + 8] = 1.0 - b * (w0 * w0 + w1 * w1)


@njit(cache=True, error_model="numpy", inline="always")
def quat_of(R, o):
    """The unit quaternion (w, x, y, z), w >= 0, of the rotation R[o:o+9] (Shepperd's method,
    as odv.spatial.rotation.quat_from_R)."""
    return quat_of_elements(R[o], R[o + 1], R[o + 2], R[o + 3], R[o + 4], R[o + 5], R[o + 6],
                            R[o + 7], R[o + 8])


@njit(cache=True, error_model="numpy", inline="always")
def quat_of_elements(r00, r01, r02, r10, r11, r12, r20, r21, r22):
    """quat_of for a rotation given by its nine elements (row-major)."""
    tr = r00 + r11 + r22
    if tr >= r00 and tr >= r11 and tr >= r22:
        w, x, y, z = 1.0 + tr, r21 - r12, r02 - r20, r10 - r01
    elif r00 >= r11 and r00 >= r22:
        w, x, y, z = r21 - r12, 1.0 + 2.0 * r00 - tr, r01 + r10, r02 + r20
    elif r11 >= r22:
        w, x, y, z = r02 - r20, r01 + r10, 1.0 + 2.0 * r11 - tr, r12 + r21
    else:
        w, x, y, z = r10 - r01, r02 + r20, r12 + r21, 1.0 + 2.0 * r22 - tr
    s = 1.0 / math.sqrt(w * w + x * x + y * y + z * z)
    if w < 0.0:
        s = -s
    return w * s, x * s, y * s, z * s


@njit(cache=True, error_model="numpy", inline="always")
def log_of_quat(w, x, y, z):
    """The rotation vector, |v| in [0, pi], of the unit quaternion (w, x, y, z), w >= 0:
    atan2 of the quaternion keeps full precision up to the half turn, where the matrix's
    antisymmetric part (sin angle) does not."""
    s = math.sqrt(x * x + y * y + z * z)
    if s < 1e-12:
        k = 2.0 / w
    else:
        k = 2.0 * math.atan2(s, w) / s
    return k * x, k * y, k * z


@njit(cache=True, error_model="numpy", inline="always")
def so3_log(R, o):
    """The rotation vector w, |w| in [0, pi], with exp([w x]) = R[o:o+9]."""
    w, x, y, z = quat_of(R, o)
    return log_of_quat(w, x, y, z)


@njit(cache=True, error_model="numpy")
def rotation_error(R):
    """How far the 3x3 R (its 9 entries, row-major) is from a rotation: the largest entry of
    |R^T R - I| or |det R - 1| (inf for an entry that is not finite)."""
    for k in range(9):
        if not math.isfinite(R[k]):
            return math.inf
    err = 0.0
    for i in range(3):
        for j in range(3):
            t = R[i] * R[j] + R[3 + i] * R[3 + j] + R[6 + i] * R[6 + j]
            err = max(err, abs(t - (1.0 if i == j else 0.0)))
    det = (R[0] * (R[4] * R[8] - R[5] * R[7]) - R[1] * (R[3] * R[8] - R[5] * R[6])
           + R[2] * (R[3] * R[7] - R[4] * R[6]))
    return max(err, abs(det - 1.0))
