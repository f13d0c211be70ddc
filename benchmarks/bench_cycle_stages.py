"""Where one control cycle's time goes: each stage of odv.cycle.cycle_step in a compiled loop
(no Python per cycle), each of MuJoCo's functions the robot model calls, and what a call from
Python adds (numba's call of the entry's four arguments, ControlCycle.step's wrapper).

Every figure is the median over chunks of 50 calls (a chunk the shared machine preempted does
not count) on the cycle of the benchmark's scenario, fed the same encoder-like inputs as
bench_cycle. Stages run on the state the full cycle leaves: the robot model at (q, qd), the
observer and the estimate moved to E, B and G, one VIM step and E's reference, the controller.
"""

from __future__ import annotations

import sys
import time

import numpy as np
from numba import njit

from odv.cycle import cycle_entry, cycle_step, stage_control, stage_observe, stage_virtual
from odv.fpmode import flush_subnormals, restore_mode
from odv.robot import kernel as RK
from odv.robot.ccall import ccall
from odv.robot.mujoco_c import KINEMATICS

CHUNK = 50


@njit
def _loop_stage(which, W, O, RI, Q, QD, FF, k0, n):
    """n calls of one stage (0: the whole cycle_step, 1: the robot model, 2: stage_observe,
    3: stage_virtual, 4: stage_control on the cycle's last reference), FTZ/DAZ set as
    cycle_entry sets them (odv.fpmode)."""
    mode = flush_subnormals()
    RW = W[O[8]:O[9]]
    X = np.empty(24)
    S = W[O[1]:O[2]]
    for j in range(24):
        X[j] = S[18 + j]  # the cycle's p_ref, R_ref, V_ref, A_ref (odv.cycle S_P_REF..)
    for k in range(k0, k0 + n):
        i = k % Q.shape[0]
        if which == 0:
            cycle_step(W, O, RI, Q[i], QD[i], FF[i])
        elif which == 1:
            RK.robot_eval(RI, RW, Q[i], 0, QD[i], 0)
        elif which == 2:
            stage_observe(W, O, RI, Q[i], QD[i], FF[i])
        elif which == 3:
            stage_virtual(W, O)
        else:
            stage_control(W, O, RI, Q[i], QD[i], X, False)
    restore_mode(mode)


@njit
def _loop_entry(CI, Q, QD, FF, out, k0, n):
    for k in range(k0, k0 + n):
        i = k % Q.shape[0]
        cycle_entry(CI, Q[i], QD[i], FF[i], out)


@njit
def _noop(CI, a, b, c, out):
    return 0


@njit
def _loop_mujoco(RI, which, RW, k0, n):
    mode = flush_subnormals()  # as cycle_entry (odv.fpmode)
    m, d = RI[RK.A_M], RI[RK.A_D]
    base = RW.ctypes.data
    site, body = np.int32(RI[RK.I_SITE]), np.int32(RI[RK.I_BODY])
    for _ in range(n):
        if which == 0:
            ccall(RI[RK.A_KIN], (m, d))
        elif which == 1:
            ccall(RI[RK.A_COM], (m, d))
        elif which == 2:
            ccall(RI[RK.A_CRB], (m, d))
        elif which == 3:
            ccall(RI[RK.A_COMVEL], (m, d))
        elif which == 4:
            ccall(RI[RK.A_FULLM], (m, d, base + 8 * RI[RK.I_MF]))
        elif which == 5:
            ccall(RI[RK.A_JACSITE], (m, d, base + 8 * RI[RK.I_JP], base + 8 * RI[RK.I_JR],
                                     site))
        elif which == 6:
            ccall(RI[RK.A_JACDOT], (m, d, base + 8 * RI[RK.I_JDP], base + 8 * RI[RK.I_JDR],
                                    base + 8 * RI[RK.I_PT], body))
        elif which == 7:
            ccall(RI[RK.A_RNE], (m, d, np.int32(0), base + 8 * RI[RK.I_BIAS]))
    restore_mode(mode)


def _median_us(f, args, n: int) -> float:
    f(*args, 0, 10)
    pc = time.perf_counter_ns
    ts = np.empty(n // CHUNK)
    for j in range(ts.size):
        t0 = pc()
        f(*args, j * CHUNK, CHUNK)
        ts[j] = (pc() - t0) / CHUNK
    return float(np.median(ts)) / 1e3


def _python_us(call, q, qd, F, n: int, *extra) -> float:
    """Median cost from Python of call(q, qd, F, *extra) (the timer's own cost included, as
    in bench_cycle)."""
    pc = time.perf_counter_ns
    ts = np.empty(n)
    m = len(q)
    for k in range(n):
        i = k % m
        a, b, c = q[i], qd[i], F[i]
        t0 = pc()
        call(a, b, c, *extra)
        ts[k] = pc() - t0
    return float(np.median(ts[2000:])) / 1e3


def _compiled_call_us(f, CI, q, qd, F, out, n: int) -> float:
    """The same for the compiled f(CI, q, qd, F, out), called as ControlCycle.step calls it."""
    pc = time.perf_counter_ns
    ts = np.empty(n)
    m = len(q)
    for k in range(n):
        i = k % m
        a, b, c = q[i], qd[i], F[i]
        t0 = pc()
        f(CI, a, b, c, out)
        ts[k] = pc() - t0
    return float(np.median(ts[2000:])) / 1e3


def _timer_us(n: int) -> float:
    pc = time.perf_counter_ns
    ts = np.empty(n)
    for k in range(n):
        t0 = pc()
        ts[k] = pc() - t0
    return float(np.median(ts)) / 1e3


def stages(name: str, n: int = 50_000) -> list[tuple[str, float]]:
    from bench_cycle import _inputs

    from odv.experiments.runner import make_cycle
    from odv.experiments.scenario import load_scenario

    cycle = make_cycle(load_scenario(name))
    q0 = cycle.robot.model.key("home").qpos[cycle.robot.qadr].copy()
    q, qd, F = _inputs(q0, 10_000)
    cycle.reset(q0, F[0])
    for k in range(2000):
        cycle.step(q[k], qd[k], F[k])
    Q, QD, FF = np.array(q), np.array(qd), np.array(F)
    args = (cycle.W, cycle.O, cycle.robot.RI, Q, QD, FF)

    def stage(which: int) -> float:
        return _median_us(_loop_stage, (which, *args), n)

    rows = [("cycle_step (all stages)", stage(0))]
    rows.append(("robot model (robot_eval)", stage(1)))
    RW, RI = cycle.robot.RW, cycle.robot.RI
    for code, fname in enumerate(KINEMATICS):  # _loop_mujoco's codes are KINEMATICS' order
        rows.append((f"  {fname}", _median_us(_loop_mujoco, (RI, code, RW), n)))
    obs = stage(2)
    rows.append(("observe (robot model, observer, estimate at E, B, G)", obs))
    rows.append(("  observer and estimate alone (difference)", obs - rows[1][1]))
    rows.append(("virtual model step and E's reference", stage(3)))
    rows.append(("controller", stage(4)))
    rows.append(("the rest of cycle_step (sample check, stages' glue)",
                 rows[0][1] - obs - rows[-2][1] - rows[-1][1]))
    cycle.reset(q0, F[0])
    out = np.empty(cycle.robot.n)
    CI = cycle.CI
    rows.append(("cycle_entry in a compiled loop (+ length checks, FTZ, torque out)",
                 _median_us(_loop_entry, (CI, Q, QD, FF, out), n)))
    rows.append(("from Python: the timer alone (in every row below)", _timer_us(n)))
    rows.append(("from Python: a no-op compiled call of the entry's five arguments",
                 _compiled_call_us(_noop, CI, q, qd, F, out, n)))
    rows.append(("from Python: cycle_entry (numba's call, no wrapper)",
                 _compiled_call_us(cycle_entry, CI, q, qd, F, out, n)))
    rows.append(("from Python: ControlCycle.step(q, qd, F, out=tau)",
                 _python_us(cycle.step, q, qd, F, n, out)))
    rows.append(("from Python: ControlCycle.step(q, qd, F) (a new array)",
                 _python_us(cycle.step, q, qd, F, n)))
    return rows


def main() -> None:
    names = sys.argv[1:] or ["E2", "panda_mass"]
    for name in names:
        print(f"| {name}: stage | median [us] |")
        print("|---|---|")
        for label, us in stages(name):
            print(f"| {label} | {us:.3f} |")
        print()


if __name__ == "__main__":
    sys.path.insert(0, str(__import__("pathlib").Path(__file__).parent))
    main()
