"""The compiled closed loop (odv.experiments.runner.run_scenario: plant with the operator's
hand, F/T sensor, encoders, control cycle, log) against bare MuJoCo stepping the same model
for the same number of physics steps, on the SCARA (E2, 10 s) and on the 7-joint testbed
(E2_3D: the paper's rod on the Panda-class arm in 3-D, 8 s).

Bare MuJoCo is the plant's own MjModel/MjData (odv.experiments.runner.make_plant: same MJCF,
object, integrator and timestep) stepped by ``mj_step`` in a compiled loop (MuJoCo's C function
called through its address, as odv.sim.loop does), two ways:

* ``constant torques``: the gravity torques of the start (Plant.hold_still), no operator. The
  arm stays still, so MuJoCo's constraint solver has little to do.
* ``same motion``: before every physics step, the ctrl and the object's xfrc_applied that the
  closed loop fed that step (recorded once by a compiled loop mirroring runner.run_loop; the
  recorded torques are checked against every torque run_scenario logs, the final joints
  against its last row, and the replay to end in the same joint state): MuJoCo computing the
  same trajectory, without operator model, sensors, control cycle or log.

Both with MuJoCo's profiling timer off, as the plant's periods run (odv.sim.loop: the clock
the ``mujoco`` package installs as ``mjcb_time``, read around every stage of a step, costs
about a quarter of a small model's ``mj_step``). For context, ``constant torques`` once more
with the timer on, as MuJoCo runs by default from Python.

The floor, MuJoCo's own share of the closed loop: bare MuJoCo on the same motion, plus per
control period the two MuJoCo evaluations the loop cannot do without, the end-of-period
acceleration stage that gives the F/T sample under the torque of the period just ended
(``mj_forwardSkip``, as odv.sim.loop) and the controller's nominal robot model at the joint
state (odv.robot.kernel.robot_eval: MuJoCo's functions on a model separate from the plant).
What the target leaves odv's own arithmetic (observer, virtual model, control law, the
operator's hand, the sensor models, the log) is 1.5 x bare - floor, printed per period.

For the breakdown, a further run: the closed loop's plant periods alone (odv.sim.loop.
plant_period: MuJoCo with the operator's hand, F/T sensor, encoders) under the torques the
control cycle computed (recorded), so that loop - plant periods = control cycle + log.

The six runs (closed loop, constant, same motion, floor, plant periods, constant timed) are
repeated
``--pairs``
times per robot, rotating the order; the ratios are taken within each repetition (same moment
of the shared machine) and reported as median [min, max]. The closed-loop time is
run_scenario's whole call (set-up: the MJCF parsed, the blocks built; then the compiled loop);
the loop alone is reported too.
Target: closed loop <= 1.5 x bare MuJoCo (constant torques), paired median, both robots.
``python benchmarks/bench_closed_loop.py [--pairs 15]``; writes results/bench/closed_loop.json.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
from numba import njit

from odv.cycle import cycle_step
from odv.robot.ccall import ccall, i64_array
from odv.robot.kernel import robot_eval
from odv.sim import kernels as SK
from odv.sim import loop as SL

TARGET = 1.5
ROBOTS = (("scara", "E2", 10.0), ("panda, 7 joints", "E2_3D", 8.0))


@njit
def _bare_steps(step, m, d, n, clock, timer_off):
    """n mj_step calls, nothing else (the torques stay what ctrl holds); with ``timer_off``
    MuJoCo's profiling timer off, as in the plant's periods (odv.sim.loop)."""
    c = i64_array(clock, 1)
    saved = c[0]
    if timer_off:
        c[0] = 0
    for _ in range(n):
        ccall(step, (m, d))
    c[0] = saved


@njit
def _replay(step, m, d, ctrl, xfrc, act, body, u_ctrl, u_xfrc, clock):
    """Bare MuJoCo through a recorded motion: per step, set ctrl and the object's xfrc
    (MuJoCo's profiling timer off, as in the plant's periods)."""
    c = i64_array(clock, 1)
    saved = c[0]
    c[0] = 0
    for k in range(u_ctrl.shape[0]):
        for i in range(act.size):
            ctrl[act[i]] = u_ctrl[k, i]
        for i in range(6):
            xfrc[body, i] = u_xfrc[k, i]
        ccall(step, (m, d))
    c[0] = saved


@njit
def _floor(step, fwdskip, m, d, ctrl, xfrc, act, body, u_ctrl, u_xfrc, clock, substeps, qadr,
           dadr, qpos, qvel, RI, RW, q, qd):
    """_replay, and after each control period's ``substeps`` physics steps the plant's
    end-of-period acceleration stage (mjSTAGE_VEL skipped, as SL.plant_period) and the
    nominal robot model at the plant's joint state (the controller's MuJoCo work)."""
    c = i64_array(clock, 1)
    saved = c[0]
    c[0] = 0
    for k in range(u_ctrl.shape[0]):
        for i in range(act.size):
            ctrl[act[i]] = u_ctrl[k, i]
        for i in range(6):
            xfrc[body, i] = u_xfrc[k, i]
        ccall(step, (m, d))
        if (k + 1) % substeps == 0:
            ccall(fwdskip, (m, d, np.int32(2), np.int32(0)))
            for i in range(q.size):
                q[i] = qpos[qadr[i]]
                qd[i] = qvel[dadr[i]]
            robot_eval(RI, RW, q, 0, qd, 0)
    c[0] = saved


@njit
def _record_loop(IP, IP0, FP, PS, OP, OS, FTP, FTS, noise, EP, ES, qpos, qvel, qfrc_bias, ctrl,
                 site_xpos, site_xmat, xipos, xfrc, sensordata, vel6, W, O, RI, CO, steps,
                 u_ctrl, u_xfrc):
    """The periods of runner.run_loop (plant, then the control cycle; the log, which changes
    no state, left out), with the physics substeps of SL.plant_period spelled out so that the
    inputs of each physics step can be recorded; the end of the period is SL.plant_period
    itself with no substep (IP0)."""
    n = IP[SL.I_N]
    tau = SL.ps_blocks(n)[0]
    qm, qdm = SK.es_blocks(n)[:2]
    act = SL.I_QADR + 2 * n
    body = IP[SL.I_BODY]
    m, d = IP[SL.I_M], IP[SL.I_D]
    h = FP[SL.F_H]
    ktau = CO[7]
    r = 0
    for _ in range(steps):
        for i in range(n):
            ctrl[IP[act + i]] = PS[tau + i]
        for s in range(IP[SL.I_SUBSTEPS]):  # as in SL.plant_period
            skip = s == 0 and PS[SL.PS_FIRST_SKIP] != 0.0
            if not skip:
                ccall(IP[SL.I_STEP1], (m, d))
            SL._apply_operator(IP, PS, OP, OS, site_xpos, site_xmat, xipos, xfrc, vel6, True,
                               not skip)
            for i in range(n):
                u_ctrl[r, i] = ctrl[IP[act + i]]
            for i in range(6):
                u_xfrc[r, i] = xfrc[body, i]
            r += 1
            ccall(IP[SL.I_STEP2], (m, d))
            PS[SL.PS_TIME] += h
        SL.plant_period(IP0, FP, PS, OP, OS, FTP, FTS, noise, EP, ES, qpos, qvel, qfrc_bias,
                        ctrl, site_xpos, site_xmat, xipos, xfrc, sensordata, vel6)
        cycle_step(W, O, RI, ES[qm:qm + n], ES[qdm:qdm + n], FTS[SK.FTS_OUT:SK.FTS_OUT + 6])
        for i in range(n):
            PS[tau + i] = W[ktau + i]


def record_inputs(sc):
    """The closed loop of ``sc`` once, recording every physics step's ctrl and object xfrc;
    returns them with the final joint state."""
    from odv.experiments.runner import prepare

    run = prepare(sc)
    d, cyc, rp = run.plant.data, run.cycle, sc.run
    n_phys = rp.n_steps * rp.substeps
    u_ctrl, u_xfrc = np.zeros((n_phys, run.n)), np.zeros((n_phys, 6))
    IP0 = run.IP.copy()
    IP0[SL.I_SUBSTEPS] = 0
    IP, FP, PS, OP, OS, FTP, FTS, noise, EP, ES = run.plant_arrays()
    _record_loop(IP, IP0, FP, PS, OP, OS, FTP, FTS, noise, EP, ES, d.qpos, d.qvel, d.qfrc_bias,
                 d.ctrl, d.site_xpos, d.site_xmat, d.xipos, d.xfrc_applied, d.sensordata,
                 run.scratch, cyc.W, cyc.O, cyc.robot.RI, run.CO, rp.n_steps, u_ctrl, u_xfrc)
    return u_ctrl, u_xfrc, d.qpos[run.plant._qadr].copy(), d.qvel[run.plant._dadr].copy()


def _check_recording(res, u_ctrl, q_end, substeps: int) -> float:
    """Largest difference between the recording run and run_scenario's log: every logged
    torque (applied over the next period) and the final joint positions."""
    log, every = res.log, res.scenario.run.log_every
    k = np.arange(log.n) * every  # the period of each row
    rows = np.flatnonzero((k + 1) * substeps < u_ctrl.shape[0])
    tau_diff = np.abs(log.joints("tau")[rows] - u_ctrl[(k[rows] + 1) * substeps]).max()
    q_diff = np.abs(log.joints("q")[-1] - q_end).max() if k[-1] == res.scenario.run.n_steps - 1 \
        else 0.0
    return float(max(tau_diff, q_diff))


@njit
def _plant_only(IP, FP, PS, OP, OS, FTP, FTS, noise, EP, ES, qpos, qvel, qfrc_bias, ctrl,
                site_xpos, site_xmat, xipos, xfrc, sensordata, vel6, taus):
    """The plant periods of the closed loop alone (MuJoCo with the operator's hand, F/T
    sensor, encoders: SL.plant_period) under the torques the control cycle computed."""
    n = IP[SL.I_N]
    tau = SL.ps_blocks(n)[0]
    for k in range(taus.shape[0]):
        for i in range(n):
            PS[tau + i] = taus[k, i]
        SL.plant_period(IP, FP, PS, OP, OS, FTP, FTS, noise, EP, ES, qpos, qvel, qfrc_bias,
                        ctrl, site_xpos, site_xmat, xipos, xfrc, sensordata, vel6)


def _stats(x) -> dict:
    x = np.asarray(x, dtype=float)
    q1, q3 = np.percentile(x, [25, 75])
    return {"median": float(np.median(x)), "min": float(x.min()), "max": float(x.max()),
            "q1": float(q1), "q3": float(q3), "values": [float(v) for v in x]}


def bench_robot(name: str, duration: float, pairs: int) -> dict:
    import dataclasses

    from odv.experiments.runner import LAST_TIMING, make_plant, prepare, run_scenario
    from odv.experiments.scenario import load_scenario
    from odv.robot.mujoco_c import TIMER, function_address, variable_address

    sc = load_scenario(name)
    sc = sc.replace(run=dataclasses.replace(sc.run, duration=duration))
    rp = sc.run
    n_phys = rp.n_steps * rp.substeps
    one = sc.replace(run=dataclasses.replace(rp, duration=rp.control_dt))
    t0 = time.perf_counter()
    run_scenario(one)  # load the numba cache (or compile)
    t_first = time.perf_counter() - t0

    res = run_scenario(sc)
    assert not res.diverged, res.divergence_reason
    u_ctrl, u_xfrc, q_rec, qd_rec = record_inputs(sc)
    rec_diff = _check_recording(res, u_ctrl, q_rec, rp.substeps)

    plant = make_plant(sc)  # the bare baselines step this plant's model and data
    m, d = plant.model, plant.data
    ma, da = m._address, d._address
    step = function_address("mj_step")
    act = np.asarray(plant._act, dtype=np.int64)
    body = int(plant._body_obj)
    fm = prepare(sc).plant.model  # what run_scenario steps
    same_model = bool(fm.opt.timestep == m.opt.timestep == rp.physics_dt
                      and fm.opt.integrator == m.opt.integrator and fm.nv == m.nv
                      and np.array_equal(fm.body_mass, m.body_mass))
    assert same_model

    clock = variable_address(TIMER)

    def bare(timer_off: bool) -> float:
        plant.reset()
        plant.hold_still()  # ctrl: the gravity torques at the start
        t = time.perf_counter()
        _bare_steps(step, ma, da, n_phys, clock, timer_off)
        return time.perf_counter() - t

    def bare_constant():
        return bare(True)

    def bare_timed():
        return bare(False)

    def bare_motion():
        plant.reset()
        t = time.perf_counter()
        _replay(step, ma, da, d.ctrl, d.xfrc_applied, act, body, u_ctrl, u_xfrc, clock)
        return time.perf_counter() - t

    robot = prepare(sc).cycle.robot  # the controller's nominal model, its own MjData
    qadr = np.asarray(plant._qadr, dtype=np.int64)
    dadr = np.asarray(plant._dadr, dtype=np.int64)
    q_f, qd_f = np.zeros(plant.n), np.zeros(plant.n)

    def floor():
        plant.reset()
        t = time.perf_counter()
        _floor(step, function_address("mj_forwardSkip"), ma, da, d.ctrl, d.xfrc_applied, act,
               body, u_ctrl, u_xfrc, clock, rp.substeps, qadr, dadr, d.qpos, d.qvel,
               robot.RI, robot.RW, q_f, qd_f)
        return time.perf_counter() - t

    floor()
    bare_constant()
    bare_timed()
    bare_motion()  # compile both loops (and check the replay below)
    replay_err = float(max(np.abs(d.qpos[plant._qadr] - q_rec).max(),
                           np.abs(d.qvel[plant._dadr] - qd_rec).max()))
    loops: list[float] = []
    taus = np.ascontiguousarray(u_ctrl[:: rp.substeps])  # the torque of each period
    plant_err = []

    def plant_only():
        run = prepare(sc)
        pd = run.plant.data
        args = (*run.plant_arrays(), pd.qpos, pd.qvel, pd.qfrc_bias, pd.ctrl, pd.site_xpos,
                pd.site_xmat, pd.xipos, pd.xfrc_applied, pd.sensordata, run.scratch, taus)
        t = time.perf_counter()
        _plant_only(*args)
        dt = time.perf_counter() - t
        plant_err.append(float(np.abs(pd.qpos[run.plant._qadr] - q_rec).max()))
        return dt

    plant_only()  # compile

    def closed():
        t = time.perf_counter()
        run_scenario(sc)
        dt = time.perf_counter() - t
        loops.append(LAST_TIMING["loop_s"])
        return dt

    runs = {"closed": closed, "constant": bare_constant, "motion": bare_motion,
            "floor": floor, "plant": plant_only, "timed": bare_timed}
    order = list(runs)
    T: dict[str, list[float]] = {k: [] for k in runs}
    for i in range(pairs):
        j = i % len(order)
        for key in order[j:] + order[:j]:  # rotate: no systematic position
            T[key].append(runs[key]())
    tc, tb, tm, tp, tt = (np.array(T[k]) for k in ("closed", "constant", "motion", "plant",
                                                    "timed"))
    tl, tf = np.array(loops), np.array(T["floor"])
    r_const, r_motion = _stats(tc / tb), _stats(tc / tm)
    # what 1.5 x bare leaves odv's own arithmetic per control period, after the floor
    left_const = (TARGET * tb - tf) / rp.n_steps
    left_motion = (TARGET * tm - tf) / rp.n_steps
    return {
        "scenario": name, "robot": sc.robot.model, "joints": int(plant.n),
        "duration_s": rp.duration, "control_steps": rp.n_steps, "physics_steps": n_phys,
        "pairs": pairs, "same_model": same_model,
        "recording_max_abs_diff_to_run_scenario_log": rec_diff,
        "replay_max_abs_joint_state_error": replay_err,
        "closed_loop_s": _stats(tc), "closed_loop_compiled_loop_s": _stats(tl),
        "closed_loop_setup_s": _stats(tc - tl), "closed_loop_first_call_s": t_first,
        "bare_constant_s": _stats(tb), "bare_same_motion_s": _stats(tm),
        "bare_constant_mujoco_timer_on_s": _stats(tt),
        "ratio_vs_bare_constant_mujoco_timer_on": _stats(tc / tt),
        "ratio_vs_bare_constant": r_const, "ratio_vs_bare_same_motion": r_motion,
        "ratio_loop_vs_bare_constant": _stats(tl / tb),
        "ratio_loop_vs_bare_same_motion": _stats(tl / tm),
        "mujoco_floor_s": _stats(tf),
        "ratio_mujoco_floor_vs_bare_constant": _stats(tf / tb),
        "ratio_mujoco_floor_vs_bare_same_motion": _stats(tf / tm),
        "target_leaves_per_period_vs_bare_constant_s": _stats(left_const),
        "target_leaves_per_period_vs_bare_same_motion_s": _stats(left_motion),
        "odv_own_work_per_period_s": _stats((tl - tf) / rp.n_steps),
        "ratio_vs_mujoco_floor": _stats(tc / tf),
        "ratio_loop_vs_mujoco_floor": _stats(tl / tf),
        "plant_periods_only_s": _stats(tp),
        "plant_periods_only_max_abs_q_error": float(max(plant_err)),
        "ratio_plant_periods_vs_bare_constant": _stats(tp / tb),
        "cycle_and_log_in_loop_s": _stats(tl - tp),
        "real_time_factor_closed_loop": rp.duration / float(np.median(tc)),
        "real_time_factor_bare_constant": rp.duration / float(np.median(tb)),
        "real_time_factor_bare_same_motion": rp.duration / float(np.median(tm)),
        "target_ratio": TARGET,
        "target_met": r_const["median"] <= TARGET,
        "target_met_vs_same_motion": r_motion["median"] <= TARGET,
    }


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pairs", type=int, default=15, help="interleaved repetitions per robot")
    args = ap.parse_args(argv)
    out: dict = {"target_ratio": TARGET}
    for label, name, duration in ROBOTS:
        out[label] = bench_robot(name, duration, args.pairs)

    def ms(s):
        return f"{s['median'] * 1e3:.1f} [{s['min'] * 1e3:.1f}-{s['max'] * 1e3:.1f}]"

    def ratio(s):
        return f"{s['median']:.2f} [{s['min']:.2f}, {s['max']:.2f}]"

    print(f"{args.pairs} interleaved repetitions per robot; times: median [min-max]")
    print("| run | closed loop [ms] | bare MuJoCo [ms] | ratio (paired median [min, max]) | "
          "real-time factor (closed loop / bare) |")
    print("|---|---|---|---|---|")
    for label, _, _ in ROBOTS:
        r = out[label]
        head = f"{r['scenario']} ({label}), {r['duration_s']:g} s, {r['physics_steps']} steps"
        for base, key in (("constant torques", "constant"), ("same motion", "same_motion")):
            b = r[f"bare_{key}_s"]
            print(f"| {head}, vs bare {base} | {ms(r['closed_loop_s'])} | {ms(b)} | "
                  f"{ratio(r[f'ratio_vs_bare_{key}'])} | "
                  f"{r['real_time_factor_closed_loop']:.0f} / "
                  f"{r[f'real_time_factor_bare_{key}']:.0f} |")
        print(f"| {head}, vs bare constant torques with MuJoCo's profiling timer on "
              f"(the mujoco package's default) | {ms(r['closed_loop_s'])} | "
              f"{ms(r['bare_constant_mujoco_timer_on_s'])} | "
              f"{ratio(r['ratio_vs_bare_constant_mujoco_timer_on'])} | |")
        print(f"| {head}, compiled loop only, vs bare constant torques | "
              f"{ms(r['closed_loop_compiled_loop_s'])} | {ms(r['bare_constant_s'])} | "
              f"{ratio(r['ratio_loop_vs_bare_constant'])} | |")
        print(f"| {head}, MuJoCo's own work alone (same motion, the end-of-period F/T "
              f"evaluation, the nominal robot model), vs bare constant torques | "
              f"{ms(r['mujoco_floor_s'])} | {ms(r['bare_constant_s'])} | "
              f"{ratio(r['ratio_mujoco_floor_vs_bare_constant'])} | |")
        print(f"| {head}, plant periods only (recorded torques), vs bare constant torques | "
              f"{ms(r['plant_periods_only_s'])} | {ms(r['bare_constant_s'])} | "
              f"{ratio(r['ratio_plant_periods_vs_bare_constant'])} | |")
    for label, _, _ in ROBOTS:
        r = out[label]
        med = {k: r[k]["median"] * 1e3 for k in ("closed_loop_setup_s",
                                                  "closed_loop_compiled_loop_s",
                                                  "plant_periods_only_s",
                                                  "cycle_and_log_in_loop_s")}
        print(f"{r['scenario']}: of each run (medians), set-up {med['closed_loop_setup_s']:.1f}"
              f" ms, compiled loop {med['closed_loop_compiled_loop_s']:.1f} ms; plant periods "
              f"alone {med['plant_periods_only_s']:.1f} ms; control cycle and log (loop - plant"
              f" periods, paired) {med['cycle_and_log_in_loop_s']:.1f} ms; first call in the "
              f"process "
              f"{r['closed_loop_first_call_s']:.2f} s")
        print(f"{r['scenario']}: the recording run's torques and final joints against "
              f"run_scenario's log: {r['recording_max_abs_diff_to_run_scenario_log']:.1e}; the "
              f"replay ends at the closed "
              f"loop's joint state to {r['replay_max_abs_joint_state_error']:.1e}, the plant "
              f"periods to {r['plant_periods_only_max_abs_q_error']:.1e}")
        us = {k: r[k]["median"] * 1e6 for k in (
            "target_leaves_per_period_vs_bare_constant_s",
            "target_leaves_per_period_vs_bare_same_motion_s", "odv_own_work_per_period_s")}
        print(f"{r['scenario']}: MuJoCo's own work is "
              f"{r['ratio_mujoco_floor_vs_bare_constant']['median']:.2f} x bare constant "
              f"torques ({r['ratio_mujoco_floor_vs_bare_same_motion']['median']:.2f} x the same"
              f" motion); {TARGET} x bare leaves odv's own arithmetic "
              f"{us['target_leaves_per_period_vs_bare_constant_s']:.2f} us per control period "
              f"({us['target_leaves_per_period_vs_bare_same_motion_s']:.2f} us against the "
              f"same motion), where its compiled loop spends "
              f"{us['odv_own_work_per_period_s']:.2f} us (loop - floor); the closed loop is "
              f"{r['ratio_vs_mujoco_floor']['median']:.2f} x that floor (the loop alone "
              f"{r['ratio_loop_vs_mujoco_floor']['median']:.2f} x)")
        print(f"{r['scenario']}: target closed loop <= {TARGET} x bare MuJoCo (constant "
              f"torques): {'met' if r['target_met'] else 'NOT met'} "
              f"({r['ratio_vs_bare_constant']['median']:.2f}); against the same motion: "
              f"{'met' if r['target_met_vs_same_motion'] else 'NOT met'} "
              f"({r['ratio_vs_bare_same_motion']['median']:.2f})")
    path = Path("results/bench/closed_loop.json")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=1) + "\n")
    return out


if __name__ == "__main__":
    main()
