"""Closed-loop E2, 10 s of simulated time, all sensors + operator + controller, against bare
MuJoCo stepping the same model for the same number of physics steps (same run).

Target (issue 5): run_scenario_fast <= 1.5 x bare MuJoCo. Two bare baselines, both the
plant's MjModel (same MJCF, integrator, timestep; checked below), both compiled loops:

* ``at rest``: ``mj_step(m, d, nstep=N)`` from q0 with no torque and no operator -- the
  issue's wording taken literally. The arm does not move, so MuJoCo's constraint solver
  (the joints' friction loss) converges in zero iterations and no applied force is summed.
* ``same motion``: N ``mj_step`` calls (a numba loop through the C API) fed, before each
  step, with the ctrl and the object's xfrc_applied that the closed loop applied at that
  step (recorded once): MuJoCo computing the same trajectory (checked: same final state),
  without sensors, operator model, controller or log.

The triple (at rest, same motion, run_scenario_fast) is run ``--pairs`` times, rotating the
order; the ratios are taken pair by pair (same moment of the shared machine) and reported
as median and spread. ``python benchmarks/bench_closed_loop.py [--pairs 15]``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

import mujoco
import numpy as np
from numba import njit


@njit
def _replay(step, ma, da, ctrl, xfrc, act, body, u_ctrl, u_xfrc):
    """Bare MuJoCo through a recorded motion: per step, set ctrl and the object's xfrc."""
    for k in range(u_ctrl.shape[0]):
        for i in range(3):
            ctrl[act[i]] = u_ctrl[k, i]
        for i in range(6):
            xfrc[body, i] = u_xfrc[k, i]
        step(ma, da)


def _stats(x) -> dict:
    x = np.asarray(x, dtype=float)
    q1, q3 = np.percentile(x, [25, 75])
    return {"median": float(np.median(x)), "min": float(x.min()), "max": float(x.max()),
            "q1": float(q1), "q3": float(q3), "values": [float(v) for v in x]}


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pairs", type=int, default=15, help="interleaved repetitions")
    ap.add_argument("--no-reference", action="store_true", help="skip the reference runner")
    args = ap.parse_args(argv)

    from odv.experiments.runner import make_plant, run_scenario
    from odv.experiments.scenario import load_scenario
    from odv.fast.runner import LAST_INPUTS, LAST_TIMING, mujoco_function, run_scenario_fast

    sc = load_scenario("E2")
    rp = sc.run
    n_phys = rp.n_steps * rp.substeps
    plant = make_plant(sc)  # the model run_scenario and run_scenario_fast step
    m, d = plant.model, plant.data
    mj_step = mujoco_function("mj_step")

    one = sc.replace(run=dataclasses.replace(rp, duration=rp.control_dt))
    t0 = time.perf_counter()
    run_scenario_fast(one)  # load the numba cache (or compile); build the blocks once
    t_first = time.perf_counter() - t0

    # the closed loop's MuJoCo inputs, and a check that replaying them is the same motion
    res = run_scenario_fast(sc, record_inputs=True)
    u_ctrl = np.ascontiguousarray(LAST_INPUTS["ctrl"])
    u_xfrc = np.ascontiguousarray(LAST_INPUTS["xfrc_object"])
    body = int(LAST_INPUTS["body"])
    assert u_ctrl.shape[0] == n_phys
    act = np.asarray(plant._act, dtype=np.int64)

    def bare_rest():
        plant.reset(rp.q0)
        t = time.perf_counter()
        mujoco.mj_step(m, d, nstep=n_phys)
        return time.perf_counter() - t

    def bare_motion():
        plant.reset(rp.q0)
        t = time.perf_counter()
        _replay(mj_step, m._address, d._address, d.ctrl, d.xfrc_applied, act, body, u_ctrl,
                u_xfrc)
        return time.perf_counter() - t

    bare_motion()  # compile the replay loop
    q_end = d.qpos[plant._qadr].copy()
    from odv.experiments.log import INDEX

    replay_err = float(np.abs(q_end - res.log.data[res.log.n - 1, INDEX["q1"]:INDEX["q1"] + 3])
                       .max())
    fm = make_plant(sc).model  # what run_scenario_fast builds
    same_model = bool(fm.opt.timestep == m.opt.timestep == rp.physics_dt
                      and fm.opt.integrator == m.opt.integrator and fm.nv == m.nv
                      and np.array_equal(fm.body_mass, m.body_mass))
    assert same_model

    loops, setups = [], []

    def fast():
        t = time.perf_counter()
        run_scenario_fast(sc)
        dt = time.perf_counter() - t
        loops.append(LAST_TIMING["loop_s"])
        setups.append(LAST_TIMING["setup_s"])
        return dt

    runs = {"rest": bare_rest, "motion": bare_motion, "fast": fast}
    order = list(runs)
    T: dict[str, list[float]] = {k: [] for k in runs}
    loop_by_pair: list[float] = []
    for i in range(args.pairs):
        for name in order[i % 3:] + order[: i % 3]:  # rotate: no systematic position
            T[name].append(runs[name]())
        loop_by_pair.append(loops[-1])
    rest, motion, tf = (np.array(T[k]) for k in ("rest", "motion", "fast"))
    tl = np.array(loop_by_pair)
    t_ref = float("nan")
    if not args.no_reference:
        t0 = time.perf_counter()
        ref = run_scenario(sc)
        t_ref = time.perf_counter() - t0
        assert not ref.diverged
    r_rest, r_motion, r_loop = _stats(tf / rest), _stats(tf / motion), _stats(tl / rest)
    out = {
        "scenario": "E2", "duration_s": rp.duration, "physics_steps": n_phys,
        "control_steps": rp.n_steps, "pairs": args.pairs, "same_model": bool(same_model),
        "replay_max_abs_q_error_rad": replay_err,
        "bare_rest_s": _stats(rest), "bare_same_motion_s": _stats(motion),
        "fast_total_s": _stats(tf), "fast_loop_s": _stats(tl), "fast_setup_s": _stats(setups),
        "fast_first_call_s": t_first, "reference_s": None if args.no_reference else t_ref,
        "ratio_total_vs_bare_rest": r_rest, "ratio_total_vs_bare_same_motion": r_motion,
        "ratio_loop_vs_bare_rest": r_loop,
        "ratio_bare_same_motion_vs_rest": _stats(motion / rest),
        "real_time_factor_fast": rp.duration / float(np.median(tf)),
        "real_time_factor_reference": None if args.no_reference else rp.duration / t_ref,
        "speedup_vs_reference": None if args.no_reference else t_ref / float(np.median(tf)),
        "fast_diverged": res.diverged, "target_ratio": 1.5,
        "target_met": r_rest["median"] <= 1.5,
    }
    print(f"E2, {rp.duration:g} s simulated, {n_phys} physics steps, {args.pairs} interleaved "
          "repetitions (times: median [min-max])")
    print("| run | time [ms] | x bare at rest (paired median [min-max]) | real-time factor |")
    print("|---|---|---|---|")

    def row(name, t, ratio=None):
        r = "" if ratio is None else (f"{ratio['median']:.2f} [{ratio['min']:.2f}-"
                                      f"{ratio['max']:.2f}]")
        print(f"| {name} | {np.median(t) * 1e3:.1f} [{np.min(t) * 1e3:.1f}-"
              f"{np.max(t) * 1e3:.1f}] | {r} | {rp.duration / np.median(t):.0f} |")

    row("bare MuJoCo at rest, mj_step(nstep=N)", rest, _stats(rest / rest))
    row("bare MuJoCo, same motion (replayed inputs)", motion, _stats(motion / rest))
    row("run_scenario_fast (total)", tf, r_rest)
    row("  of which the compiled loop", tl, r_loop)
    row("  of which set-up", np.array(setups))
    if not args.no_reference:
        row("run_scenario (reference)", np.array([t_ref]))
    print(f"fast / bare same motion: {r_motion['median']:.2f} [{r_motion['min']:.2f}-"
          f"{r_motion['max']:.2f}]; replay reproduces the closed loop's joints to "
          f"{replay_err:.1e} rad")
    speedup = "" if args.no_reference else \
        f"; speed-up vs reference {out['speedup_vs_reference']:.0f}x"
    print(f"first call in a process: {t_first:.3f} s; target 1.5x bare (paired median): "
          f"{'met' if out['target_met'] else 'NOT met'}{speedup}")
    path = Path("results/bench/closed_loop.json")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=1) + "\n")
    return out


if __name__ == "__main__":
    main()
