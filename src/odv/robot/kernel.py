"""The robot's kinematics and dynamics at E, per control cycle, from MuJoCo's own functions.

One compiled call writes the measured joint state into the robot's nominal ``mjData`` (a
model of its own, never the simulated plant's) and evaluates, with MuJoCo's C functions:

- ``mj_kinematics``: the pose of site E (p_OE, R_OE);
- ``mj_comPos``, ``mj_crb``, ``mj_fullM``: the joint-space mass matrix M(q) (armature included);
- ``mj_comVel``, ``mj_rne`` (no acceleration): the bias c(q, qd) = C(q, qd) qd + g(q);
- ``mj_jacSite``: the geometric Jacobian of E in O, [linear; angular] rows;
- ``mj_jacDot``: its time derivative, for J_dot qd.

The robot is described to the kernel by one int64 array ``RI`` (sizes, ids, offsets, the
addresses of the C functions and of the ``mjModel``/``mjData`` arrays it touches, filled by
odv.robot.model) and its results land in one float64 work array ``RW``. Nothing is
allocated, and nothing is read outside the arrays MuJoCo sized for this model.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from odv.robot.ccall import ccall, f64_array

# RI: sizes and ids
I_N, I_NV, I_NQ, I_NSITE, I_SITE, I_BODY = range(6)
# RI: addresses of the C functions, of mjModel and mjData, of the mjData arrays used
(A_KIN, A_COM, A_CRB, A_COMVEL, A_FULLM, A_JACSITE, A_JACDOT, A_RNE, A_M, A_D, A_QPOS, A_QVEL,
 A_SITE_XPOS, A_SITE_XMAT) = range(6, 20)
# RI: offsets of the results and of MuJoCo's scratch in RW
(I_POS, I_R, I_V, I_J, I_JDQ, I_M, I_C, I_JP, I_JR, I_JDP, I_JDR, I_MF, I_BIAS,
 I_PT) = range(20, 34)
I_QADR = 34  # then qposadr (n), dofadr (n)


def layout(n: int, nv: int) -> tuple[list[int], int]:
    """(offsets in the order I_POS .. I_PT, size of RW) for n joints of a model with nv DOFs."""
    sizes = (3, 9, 6, 6 * n, 6, n * n, n, 3 * nv, 3 * nv, 3 * nv, 3 * nv, nv * nv, nv, 3)
    offsets, o = [], 0
    for s in sizes:
        offsets.append(o)
        o += s
    return offsets, o


@njit(cache=True, error_model="numpy", inline="always")
def robot_eval(RI, RW, q, qo, qd, qdo):
    """E's pose, twist, J, J_dot qd, M and c at the joint state (q[qo:qo+n], qd[qdo:qdo+n]).

    The offsets go on to the compiled body as run-time values (numba compiles a kernel once
    more for each set of constants its call sites pass)."""
    _robot_eval(RI, RW, q, np.int64(qo), qd, np.int64(qdo))


@njit(cache=True, error_model="numpy")
def _robot_eval(RI, RW, q, qo, qd, qdo):
    """:func:`robot_eval`'s body, compiled once for every call site."""
    n, nv = RI[I_N], RI[I_NV]
    m, d = RI[A_M], RI[A_D]
    qpos = f64_array(RI[A_QPOS], RI[I_NQ])
    qvel = f64_array(RI[A_QVEL], nv)
    qa, da_ = I_QADR, I_QADR + n
    for i in range(n):
        qpos[RI[qa + i]] = q[qo + i]
        qvel[RI[da_ + i]] = qd[qdo + i]
    ccall(RI[A_KIN], (m, d))
    ccall(RI[A_COM], (m, d))
    ccall(RI[A_CRB], (m, d))
    ccall(RI[A_COMVEL], (m, d))
    site = RI[I_SITE]
    xpos = f64_array(RI[A_SITE_XPOS], 3 * RI[I_NSITE])
    xmat = f64_array(RI[A_SITE_XMAT], 9 * RI[I_NSITE])
    jp, jr, jdp, jdr = RI[I_JP], RI[I_JR], RI[I_JDP], RI[I_JDR]
    base = RW.ctypes.data
    ccall(RI[A_JACSITE], (m, d, base + 8 * jp, base + 8 * jr, np.int32(site)))
    pt = RI[I_PT]
    for k in range(3):
        RW[pt + k] = xpos[3 * site + k]
        RW[RI[I_POS] + k] = xpos[3 * site + k]
    for k in range(9):
        RW[RI[I_R] + k] = xmat[9 * site + k]
    ccall(RI[A_JACDOT], (m, d, base + 8 * jdp, base + 8 * jdr, base + 8 * pt,
                         np.int32(RI[I_BODY])))
    ccall(RI[A_FULLM], (m, d, base + 8 * RI[I_MF]))
    ccall(RI[A_RNE], (m, d, np.int32(0), base + 8 * RI[I_BIAS]))
    # the robot's joints out of the model's nv DOFs
    oJ, oM, oC, oV, oD = RI[I_J], RI[I_M], RI[I_C], RI[I_V], RI[I_JDQ]
    mf, bias = RI[I_MF], RI[I_BIAS]
    for r in range(6):
        RW[oV + r] = 0.0
        RW[oD + r] = 0.0
    for j in range(n):
        cj = RI[da_ + j]
        qdj = qd[qdo + j]
        for r in range(3):
            a = RW[jp + r * nv + cj]
            b = RW[jr + r * nv + cj]
            RW[oJ + r * n + j] = a
            RW[oJ + (3 + r) * n + j] = b
            RW[oV + r] += a * qdj
            RW[oV + 3 + r] += b * qdj
            RW[oD + r] += RW[jdp + r * nv + cj] * qdj
            RW[oD + 3 + r] += RW[jdr + r * nv + cj] * qdj
        RW[oC + j] = RW[bias + cj]
        for k in range(n):
            RW[oM + j * n + k] = RW[mf + cj * nv + RI[da_ + k]]
