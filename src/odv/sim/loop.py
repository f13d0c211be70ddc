"""The simulated testbed, compiled: MuJoCo physics with the operator's hand, the F/T sensor and
the encoders, one control period per call; the run log; the divergence checks.

``plant_period`` advances the plant over one control period with the torque in the state
array (MuJoCo's ``mj_step1``/``mj_step2`` called through their addresses, odv.robot.ccall, on
the plant's ``MjModel``/``MjData``), the operator's grip wrench applied every physics substep,
then takes the F/T sample and the encoder readings. ``log_period`` writes one row of the run
log (the simulator's truth beside every estimate of the control cycle) and checks divergence.
The closed loop (odv.experiments.runner) calls the control cycle between the two.

Three evaluation shortcuts, all exact (the same MuJoCo computations):

* the period ends with ``mj_step1``, the operator wrench and ``mj_forwardSkip(mjSTAGE_VEL)``
  (the position and velocity stages were just computed by ``mj_step1``): the F/T reading is
  taken under the torque of the period just ended;
* the first ``mj_step1`` of the next period is skipped: nothing it computes has changed since
  (``ctrl`` enters only the acceleration stage);
* for the same reason H's velocity at the first substep is the one the end of the previous
  period evaluated.

MuJoCo's profiling timer is off during the period: the ``mujoco`` package installs a clock
as ``mjcb_time``, which every step reads twice around each of its stages to fill
``mjData.timer``: about 0.65 us of the SCARA's 2.4 us ``mj_step`` on this machine. The period
saves the callback, clears it and puts it back at its end; nothing but ``mjData.timer`` (which
odv never reads) depends on it, so the physics is the same to the bit.

The operator's hand (a 6-DOF hand impedance gripping the object at H),
the F/T sensor and the encoders are the kernels of :mod:`odv.sim.kernels`, on the arrays the
blocks of :mod:`odv.sim.operator` and :mod:`odv.sim.sensors` own (``P``, ``S``; the sensor's
noise drawn beforehand from its seeded generator, ``ForceTorqueSensor.draw_noise``). This
module's own arrays: IP (integers: MuJoCo's functions and data, sites, sensor addresses, joint
addresses), FP (floats: the physics step, the divergence limits, the object's layout) and PS
(the plant's state: time, E's unwrapped heading, the energy the operator's hand has put into
the object, the torque, the true joint state).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from odv.robot.ccall import borrowed, ccall, i64_array
from odv.sim import kernels as K
from odv.sim.servo import servo_torque
from odv.spatial.kernel import cross, mm, mtv, mv, quat_of
from odv.virtual.kernel import S_R, S_Y, vim_step

# ---------------------------------------------------------------- integer parameters IP
(I_STEP1, I_STEP2, I_FWDSKIP, I_OBJVEL, I_M, I_D) = range(6)
(I_N, I_IE, I_IB, I_IH, I_BODY, I_SENS_F, I_SENS_N, I_SUBSTEPS, I_OPERATOR) = range(6, 15)
I_TAU_DELAY = 15  # control periods between the cycle's torque and the drive (odv.sim.testbed)
I_SERVO = 16  # 1: the robot's own joint position servo takes targets (odv.sim.servo)
I_TIMER = 17  # the address of MuJoCo's profiling clock callback, mjcb_time (module doc)
I_QADR = 18  # then qposadr (n), dofadr (n), actuator ids (n)
#: IP[I_OPERATOR]: 0 released, 1 the simulated operator, HAND_EXTERNAL a wrench given in
#: the operator's OS[OS_F] ([f; n] at H in O, e.g. odv view's mouse), held over the period
HAND_EXTERNAL = 2
# ---------------------------------------------------------------- float parameters FP
F_H, F_MAX_QD, F_MAX_ERR = range(3)
F_R_EB = 3  # R_EB, row-major
F_P_BH_B = 12  # H from B, in B
F_ACT_ALPHA = 15  # the drive's low-pass gain per physics step, 1 - exp(-2 pi f_c h) (0: none)
F_R_BH = 16  # H's axes in B, row-major
F_SIZE = 25  # then the servo's gains and torque limits (n each): fp_servo
# ---------------------------------------------------------------- plant state PS
PS_TIME, PS_PHI, PS_FIRST_SKIP, PS_PORT_ENERGY, PS_TAU_HEAD = range(5)
PS_HEAD_SIZE = 5


@njit(cache=True, inline="always")
def ps_blocks(n):
    """Offsets in PS of TAU (the torque of the next period), QT, QDT (the true joint
    positions and velocities), n each; the size of PS without the drive's blocks."""
    o = PS_HEAD_SIZE
    return o, o + n, o + 2 * n, o + 3 * n


@njit(cache=True, inline="always")
def ps_drive(n, delay):
    """Offsets in PS of the drive's applied torque (n) and of its delay line (``delay`` + 1
    torques of n); PS's whole size."""
    o = ps_blocks(n)[3]
    return o, o + n, o + n + n * (delay + 1)


@njit(cache=True, inline="always")
def ps_targets(n, delay):
    """Offsets in PS of the joint targets of the robot's servo, Q_CMD and QD_CMD (n each,
    after the drive's blocks); PS's whole size."""
    o = ps_drive(n, delay)[2]
    return o, o + n, o + 2 * n


@njit(cache=True, inline="always")
def fp_servo(n):
    """Offsets in FP of the servo's K_p, K_d, gain on qd_cmd, torque limits (n each); FP's
    whole size."""
    return F_SIZE, F_SIZE + n, F_SIZE + 2 * n, F_SIZE + 3 * n, F_SIZE + 4 * n


@njit(cache=True, inline="always")
def _unwrap(angle, previous):
    d = (angle - previous + math.pi) % (2.0 * math.pi) - math.pi
    return previous + d


@njit(cache=True)
def _apply_operator(IP, PS, OP, OS, site_xpos, site_xmat, xipos, xfrc, vel6, advance, fresh):
    """Plant._apply_operator: the grip wrench from H's motion (the operator kernels), into
    xfrc_applied (with ``fresh=False`` vel6 already holds H's velocity at this state)."""
    iH, iE = IP[I_IH], IP[I_IE]
    PS[PS_PHI] = _unwrap(math.atan2(site_xmat[iE, 3], site_xmat[iE, 0]), PS[PS_PHI])
    b = IP[I_BODY]
    if IP[I_OPERATOR] == 0:  # released: no grip
        for i in range(6):
            OS[K.OS_F + i] = 0.0
            xfrc[b, i] = 0.0
        return
    if fresh:  # [w; v] of site H in world axes
        ccall(IP[I_OBJVEL], (IP[I_M], IP[I_D], np.int32(6), np.int32(iH), vel6.ctypes.data,
                             np.int32(0)))
    if IP[I_OPERATOR] != HAND_EXTERNAL:  # else a hand outside the simulator: OS[OS_F] given
        if advance:
            K.operator_step(OP, OS, site_xpos[iH], site_xmat[iH], 0, vel6)
        else:
            K.operator_wrench(OP, OS, site_xpos[iH], site_xmat[iH], 0, vel6)
    F = K.OS_F
    f0, f1, f2 = OS[F], OS[F + 1], OS[F + 2]
    c0, c1, c2 = cross(site_xpos[iH, 0] - xipos[b, 0], site_xpos[iH, 1] - xipos[b, 1],
                       site_xpos[iH, 2] - xipos[b, 2], f0, f1, f2)
    xfrc[b, 0], xfrc[b, 1], xfrc[b, 2] = f0, f1, f2
    xfrc[b, 3], xfrc[b, 4], xfrc[b, 5] = OS[F + 3] + c0, OS[F + 4] + c1, OS[F + 5] + c2


# ---------------------------------------------------------------- one control period
@njit(cache=True)
def plant_period(IP, FP, PS, OP, OS, FTP, FTS, noise, EP, ES, qpos, qvel, qfrc_bias, ctrl,
                 site_xpos, site_xmat, xipos, xfrc, sensordata, vel6):
    """The plant over one control period with the torque PS[TAU], then the F/T sensor
    (FTP, FTS, noise: its reading at FTS[OUT]) and the encoders (EP, ES: their readings and
    velocity estimate in ES); the truth in PS[QT], PS[QDT]. The operator's arrays: OP, OS.
    With IP[I_SERVO] the robot's own servo turns the targets PS[Q_CMD], PS[QD_CMD] into the
    torques every substep (odv.sim.servo; with MuJoCo's bias forces qfrc_bias), the last
    substep's in PS[TAU]."""
    n = IP[I_N]
    qa, da, act = I_QADR, I_QADR + n, I_QADR + 2 * n
    tau, qt, qdt, _ = ps_blocks(n)
    m, d = IP[I_M], IP[I_D]
    h = FP[F_H]
    clock = i64_array(IP[I_TIMER], 1)  # MuJoCo's profiling timer off for the period
    saved_clock = clock[0]
    clock[0] = 0
    # the torque path (odv.sim.testbed): a delay line of whole periods, then the drive's lag
    delay, alpha = IP[I_TAU_DELAY], FP[F_ACT_ALPHA]
    src = tau
    if delay > 0:
        applied, line, _ = ps_drive(n, delay)
        head = int(PS[PS_TAU_HEAD])
        for i in range(n):
            PS[line + head * n + i] = PS[tau + i]
        head = (head + 1) % (delay + 1)  # now the oldest: written ``delay`` periods ago
        PS[PS_TAU_HEAD] = head
        src = line + head * n
    applied = ps_drive(n, 0)[0]
    servo = IP[I_SERVO] != 0
    if not servo:
        for i in range(n):
            ctrl[IP[act + i]] = PS[src + i]
    for s in range(IP[I_SUBSTEPS]):
        if alpha > 0.0:
            for i in range(n):
                PS[applied + i] += alpha * (PS[src + i] - PS[applied + i])
                ctrl[IP[act + i]] = PS[applied + i]
        skip = s == 0 and PS[PS_FIRST_SKIP] != 0.0
        if not skip:  # the first mj_step1 would repeat the last period's (module doc)
            ccall(IP[I_STEP1], (m, d))
        if servo:  # the robot's own inner loop, on the state mj_step1 evaluated
            _servo(IP, FP, PS, qpos, qvel, qfrc_bias, ctrl, (IP[I_SUBSTEPS] - s) * h)
        # flags of one type (not constants): one compiled version for both calls
        _apply_operator(IP, PS, OP, OS, site_xpos, site_xmat, xipos, xfrc, vel6,
                        np.bool_(True), not skip)
        # the interaction port: the grip wrench [f; n] (OS_F, in O) on H's twist [w; v]
        # (vel6, world axes) over the substep, i.e. the energy the hand puts in (true)
        power = 0.0
        for i in range(3):
            power += OS[K.OS_F + i] * vel6[3 + i] + OS[K.OS_F + 3 + i] * vel6[i]
        PS[PS_PORT_ENERGY] += power * h
        ccall(IP[I_STEP2], (m, d))
        PS[PS_TIME] += h
    ccall(IP[I_STEP1], (m, d))
    _apply_operator(IP, PS, OP, OS, site_xpos, site_xmat, xipos, xfrc, vel6, np.bool_(False),
                    np.bool_(True))
    ccall(IP[I_FWDSKIP], (m, d, np.int32(2), np.int32(0)))  # mjSTAGE_VEL, no sensor skip
    PS[PS_FIRST_SKIP] = 1.0
    for i in range(n):
        PS[qt + i] = qpos[IP[qa + i]]
        PS[qdt + i] = qvel[IP[da + i]]
    clock[0] = saved_clock
    K.ft_step(FTP, FTS, noise, sensordata, IP[I_SENS_F], IP[I_SENS_N])
    K.encoders_step(EP, ES, PS, qt)


@njit(cache=True, inline="always")
def _servo(IP, FP, PS, qpos, qvel, qfrc_bias, ctrl, ahead):
    """The joint position servo's torques into ctrl and PS[TAU] (odv.sim.servo), on the
    targets interpolated over the period: q_cmd - qd_cmd ``ahead`` (s before the period's
    end; the targets are those of its end, and qd_cmd is their rate)."""
    n = IP[I_N]
    qa, da, act = I_QADR, I_QADR + n, I_QADR + 2 * n
    tau = ps_blocks(n)[0]
    qc, qdc, _ = ps_targets(n, IP[I_TAU_DELAY])
    kp, kd, kv, tm, _ = fp_servo(n)
    for i in range(n):
        j = IP[da + i]
        t = servo_torque(FP[kp + i], FP[kd + i], FP[kv + i], FP[tm + i],
                         PS[qc + i] - PS[qdc + i] * ahead, PS[qdc + i], qpos[IP[qa + i]],
                         qvel[j], qfrc_bias[j])
        ctrl[IP[act + i]] = t
        PS[tau + i] = t


# ---------------------------------------------------------------- log and divergence
@njit(cache=True)
def log_period(IP, FP, PS, OS, FTS, ES, qpos, qvel, site_xpos, site_xmat, warn, W, CO, log,
               cols, row, energy, tmp):
    """Row ``row`` of the log (``row < 0``: no row, checks only), with the virtual model's
    ``energy``; returns the divergence code (0: none; see odv.experiments.runner.REASONS).
    ``tmp``: 9 floats of scratch.

    CO: offsets into the cycle's workspace W of the signals logged (see runner._cycle_offsets).
    """
    n = IP[I_N]
    tau, qt, qdt, _ = ps_blocks(n)
    qm = K.es_blocks(n)[0]
    iE, iB, iH = IP[I_IE], IP[I_IB], IP[I_IH]
    xE0, xE1, xE2 = site_xpos[iE, 0], site_xpos[iE, 1], site_xpos[iE, 2]
    pr = CO[0]  # E's reference position
    if row >= 0:
        L = log[row]
        L[cols[0]] = PS[PS_TIME]
        for i in range(n):
            L[cols[1] + i] = PS[qt + i]
            L[cols[2] + i] = PS[qdt + i]
            L[cols[3] + i] = ES[qm + i]
            L[cols[4] + i] = PS[tau + i]
        L[cols[5]], L[cols[6]], L[cols[7]] = xE0, xE1, xE2
        L[cols[8]] = PS[PS_PHI]
        L[cols[9]], L[cols[10]], L[cols[11]] = W[pr], W[pr + 1], W[pr + 2]
        Rr = CO[1]  # heading of the reference frame, unwrapped against E's
        L[cols[12]] = _unwrap(math.atan2(W[Rr + 3], W[Rr]), PS[PS_PHI])
        for i in range(6):
            L[cols[13] + i] = FTS[K.FTS_OUT + i]
            L[cols[14] + i] = W[CO[2] + i]  # F_Ba_B_hat
        # true operator wrench moved to B, in B: R_OB = R_OE R_EB
        sx = site_xmat.reshape(-1)
        mm(sx, 9 * iE, FP, F_R_EB, tmp, 0)  # R_OB = R_OE R_EB
        f0, f1, f2 = mtv(tmp, 0, OS[K.OS_F], OS[K.OS_F + 1], OS[K.OS_F + 2])
        n0, n1, n2 = mtv(tmp, 0, OS[K.OS_F + 3], OS[K.OS_F + 4], OS[K.OS_F + 5])
        d0, d1, d2 = mtv(tmp, 0, site_xpos[iH, 0] - site_xpos[iB, 0],
                         site_xpos[iH, 1] - site_xpos[iB, 1],
                         site_xpos[iH, 2] - site_xpos[iB, 2])
        c0, c1, c2 = cross(d0, d1, d2, f0, f1, f2)
        o = cols[15]
        L[o], L[o + 1], L[o + 2] = f0, f1, f2
        L[o + 3], L[o + 4], L[o + 5] = n0 + c0, n1 + c1, n2 + c2
        y = CO[3]  # the observer's filtered signals (eqs. 18-23)
        for i in range(6):
            L[cols[16] + i] = W[y + 12 + i]
        for i in range(3):
            L[cols[17] + i] = W[y + i]
            L[cols[18] + i] = W[y + 3 + i]
        u = CO[4]  # the observer's inputs: B's body twist
        for i in range(6):
            L[cols[19] + i] = W[u + i]
        # eq. (25), corrected: the estimate moved from B to H, in H's axes
        Fb = CO[2]
        g0, g1, g2 = W[Fb], W[Fb + 1], W[Fb + 2]
        c0, c1, c2 = cross(-FP[F_P_BH_B], -FP[F_P_BH_B + 1], -FP[F_P_BH_B + 2], g0, g1, g2)
        o = cols[20]
        L[o], L[o + 1], L[o + 2] = mtv(FP, F_R_BH, g0, g1, g2)
        L[o + 3], L[o + 4], L[o + 5] = mtv(FP, F_R_BH, W[Fb + 3] + c0, W[Fb + 4] + c1,
                                           W[Fb + 5] + c2)
        f0, f1, f2 = mtv(sx, 9 * iH, OS[K.OS_F], OS[K.OS_F + 1], OS[K.OS_F + 2])
        n0, n1, n2 = mtv(sx, 9 * iH, OS[K.OS_F + 3], OS[K.OS_F + 4], OS[K.OS_F + 5])
        o = cols[21]
        L[o], L[o + 1], L[o + 2] = f0, f1, f2
        L[o + 3], L[o + 4], L[o + 5] = n0, n1, n2
        L[cols[22]], L[cols[23]], L[cols[24]] = (site_xpos[iH, 0], site_xpos[iH, 1],
                                                 site_xpos[iH, 2])
        g = CO[5]  # the virtual object's G
        L[cols[25]], L[cols[26]], L[cols[27]] = W[g], W[g + 1], W[g + 2]
        L[cols[28]] = energy
        L[cols[29]] = PS[PS_PORT_ENERGY]
        o = cols[30]
        L[o], L[o + 1], L[o + 2], L[o + 3] = quat_of(sx, 9 * iE)
        o = cols[31]
        L[o], L[o + 1], L[o + 2], L[o + 3] = quat_of(W, Rr)
        o = cols[32]
        L[o], L[o + 1], L[o + 2], L[o + 3] = quat_of(sx, 9 * iH)
    # divergence: reported as a result, never raised
    for i in range(qpos.shape[0]):
        if not math.isfinite(qpos[i]):
            return 1
    for i in range(qvel.shape[0]):
        if not math.isfinite(qvel[i]):
            return 1
    for i in range(n):
        if not math.isfinite(PS[tau + i]):
            return 1
    for i in range(n):
        if abs(PS[qdt + i]) > FP[F_MAX_QD]:
            return 2
    e0, e1, e2 = xE0 - W[pr], xE1 - W[pr + 1], xE2 - W[pr + 2]
    err = math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
    if not math.isfinite(err):  # E's reference (the VIM) no longer finite
        return 1
    if err > FP[F_MAX_ERR]:
        return 3
    for i in range(warn.shape[0]):
        if warn[i] != 0:
            return 4
    if CO[6] >= 0 and W[CO[6]] != 0.0:  # the passivity observer's safe stop
        return 5
    return 0


# ---------------------------------------------------------------- the ideal object
@njit(cache=True)
def ideal_loop(Pv, Sv, OP, OS, G, substeps, ctrl_dt, phi0, out_t, out_p, out_q, out_phi):
    """The operator handling the ideal virtual object directly (no robot, no sensor): the
    hand (the operator's arrays OP, OS) and the VIM (Pv, Sv at the physics rate) stepped
    together; one output row per control period: time, H's position and orientation (the
    quaternion of R_OH = R_OG, w >= 0) and the heading about Z_O of the frame E fixed in G.

    G: p_GH_G (3) then R_GE row-major (9); H has G's axes."""
    Pv, Sv, OP, OS, G, out_t, out_p, out_q, out_phi = borrowed(
        (Pv, Sv, OP, OS, G, out_t, out_p, out_q, out_phi))  # no reference counting below
    F = np.zeros(6)
    p_OH = np.zeros(3)
    vel6 = np.zeros(6)
    r0, r1, r2 = G[0], G[1], G[2]
    fo = K.OS_F
    phi = phi0
    for k in range(out_t.shape[0]):
        for _ in range(substeps):
            _point_H(Sv, r0, r1, r2, p_OH, vel6)
            K.operator_step(OP, OS, p_OH, Sv, S_R, vel6)
            # the grip wrench at H in O, moved to G in G: f_G = R_GO f, n_G = R_GO n + r x f_G
            f0, f1, f2 = mtv(Sv, S_R, OS[fo], OS[fo + 1], OS[fo + 2])
            n0, n1, n2 = mtv(Sv, S_R, OS[fo + 3], OS[fo + 4], OS[fo + 5])
            c0, c1, c2 = cross(r0, r1, r2, f0, f1, f2)
            F[0], F[1], F[2], F[3], F[4], F[5] = f0, f1, f2, n0 + c0, n1 + c1, n2 + c2
            vim_step(Pv, Sv, F, 0)
        _point_H(Sv, r0, r1, r2, p_OH, vel6)
        out_t[k] = (k + 1) * ctrl_dt
        out_p[k, 0], out_p[k, 1], out_p[k, 2] = p_OH[0], p_OH[1], p_OH[2]
        out_q[k, 0], out_q[k, 1], out_q[k, 2], out_q[k, 3] = quat_of(Sv, S_R)
        # X axis of E = R_OG (first column of R_GE)
        x0, x1, _ = mv(Sv, S_R, G[3], G[6], G[9])
        phi = _unwrap(math.atan2(x1, x0), phi)
        out_phi[k] = phi


@njit(cache=True, inline="always")
def _point_H(Sv, r0, r1, r2, p_OH, vel6):
    """H's position in O into p_OH and its twist [w; v] in O into vel6, from the VIM's state
    (p_OG, v_OG_G, w_OG_G; H at p_GH_G = r)."""
    y, R = S_Y, S_R
    v0, v1, v2 = Sv[y + 7], Sv[y + 8], Sv[y + 9]
    w0, w1, w2 = Sv[y + 10], Sv[y + 11], Sv[y + 12]
    a0, a1, a2 = mv(Sv, R, r0, r1, r2)
    p_OH[0], p_OH[1], p_OH[2] = Sv[y] + a0, Sv[y + 1] + a1, Sv[y + 2] + a2
    c0, c1, c2 = cross(w0, w1, w2, r0, r1, r2)
    vel6[3], vel6[4], vel6[5] = mv(Sv, R, v0 + c0, v1 + c1, v2 + c2)
    vel6[0], vel6[1], vel6[2] = mv(Sv, R, w0, w1, w2)
