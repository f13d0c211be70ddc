"""FastControlCycle and its kernels against the reference blocks (odv.cycle and friends).

The fast path must reproduce the reference arithmetic: every signal agrees to 1e-9 of its
scale (relative to the largest magnitude of that signal over the run, so that entries that
are zero up to rounding do not make the test meaningless), on random inputs and on the
inputs a closed-loop E1/E2 run feeds the cycle. No wall-clock assertions (benchmarks/).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from odv.control.model_following import ControllerParams
from odv.cycle import ControlCycle
from odv.estimation.observer import ObserverParams
from odv.experiments.scenario import load_scenario
from odv.fast import kernels as K
from odv.fast.cycle import FastControlCycle, pack_params, pack_state
from odv.virtual.params import VirtualObjectParams, table3_params

Q0 = np.array([0.0, 1.2, 0.9])
RTOL = 1e-9


def _close(ref: np.ndarray, fast: np.ndarray, what: str) -> None:
    ref, fast = np.asarray(ref, float), np.asarray(fast, float)
    # non-finite values (NaN inputs propagate) must appear at the same places
    bad = ~np.isfinite(ref)
    assert np.array_equal(bad, ~np.isfinite(fast)), f"{what}: non-finite entries differ"
    ref, fast = ref[~bad], fast[~bad]
    if ref.size == 0:
        return
    scale = max(np.abs(ref).max(), 1e-12)
    err = np.abs(ref - fast).max() / scale
    assert err <= RTOL, f"{what}: relative error {err:.3g}"


def _pair(virtual=None, observer=None, controller=None, planar=True, F0=None):
    args = (virtual or table3_params("E2"), observer or ObserverParams(),
            controller or ControllerParams(), 0.002)
    ref = ControlCycle(*args, planar_mask=planar)
    fast = FastControlCycle(*args, planar_mask=planar)
    F0 = np.array([0.1, -11.0, 0.2, 0.003, 1.2, 0.002]) if F0 is None else F0
    ref.reset(Q0, F0)
    fast.reset(Q0, F0)
    return ref, fast, F0


def _random_inputs(rng, n, F0, q_amp=0.3, qd_amp=1.0, F_amp=5.0):
    k = np.arange(n)[:, None]
    q = Q0 + q_amp * np.sin(2 * np.pi * k * 0.002 * np.array([0.7, 1.3, 2.1])) \
        + 1e-3 * rng.standard_normal((n, 3))
    qd = qd_amp * rng.standard_normal((n, 3))
    F = F0 + F_amp * rng.standard_normal((n, 6))
    return q, qd, F


def _run_both(ref, fast, q, qd, F):
    names = ("tau", "F_Ba_B_hat", "F_a_E_O_hat", "x_ref", "xd_ref", "xdd_ref")
    out = {n: (np.zeros((len(q), 6 if n.startswith("F") else 3)),) * 1 for n in names}
    R = {n: np.zeros_like(out[n][0]) for n in names}
    Fa = {n: np.zeros_like(out[n][0]) for n in names}
    for k in range(len(q)):
        ref.step(q[k], qd[k], F[k])
        fast.step(q[k], qd[k], F[k])
        for n in names:
            R[n][k] = getattr(ref, n)
            Fa[n][k] = getattr(fast, n)
    for n in names:
        _close(R[n], Fa[n], n)
    return R, Fa


def test_random_inputs_match_reference():
    rng = np.random.default_rng(0)
    ref, fast, F0 = _pair()
    q, qd, F = _random_inputs(rng, 1500, F0)
    _run_both(ref, fast, q, qd, F)
    # internal state and the read-only views
    _close(ref.vim.p_OG, fast.vim.p_OG, "p_OG")
    _close(ref.vim.R_OG, fast.vim.R_OG, "R_OG")
    _close(ref.vim.w_OG_G, fast.vim.w_OG_G, "w_OG_G")
    assert fast.vim.energy() == pytest.approx(ref.vim.energy(), rel=RTOL)
    s_ref, s_fast = ref.observer.snapshot(), fast.observer.snapshot()
    for f in dataclasses.fields(s_ref):
        _close(getattr(s_ref, f.name), getattr(s_fast, f.name), f.name)
    c_ref, c_fast = ref.controller.status(), fast.controller.status()
    for f in dataclasses.fields(c_ref):
        a, b = getattr(c_ref, f.name), getattr(c_fast, f.name)
        if isinstance(a, np.ndarray):
            _close(a, b, f.name)
        else:
            assert a == pytest.approx(b, rel=RTOL), f.name


@pytest.mark.parametrize(
    "virtual, observer, controller, planar",
    [
        (table3_params("E1"), ObserverParams(), ControllerParams(), True),
        (table3_params("E2", orientation_law="quaternion", compliance_axes="C",
                       gravity_v=[0.0, 0.3, -1.0]),
         ObserverParams(method="easy"),
         ControllerParams(handling_force_compensation=True, disturbance_cancellation=True,
                          friction_feedforward=False), False),
        (VirtualObjectParams(), ObserverParams(filter_nonlinear_terms=False,
                                               discretisation="tustin"),
         ControllerParams(elbow=-1, nan_policy="hold"), True),
    ],
)
def test_variants_match_reference(virtual, observer, controller, planar):
    rng = np.random.default_rng(1)
    ref, fast, F0 = _pair(virtual, observer, controller, planar)
    q, qd, F = _random_inputs(rng, 600, F0)
    _run_both(ref, fast, q, qd, F)
    assert fast.controller.status().steps == ref.controller.status().steps == 600


@pytest.mark.filterwarnings("ignore:invalid value encountered:RuntimeWarning")  # NaN inputs
def test_singular_saturated_and_nonfinite_paths():
    """Near q2 = 0 (damped least squares), large errors (saturation), NaN inputs (guard)."""
    rng = np.random.default_rng(2)
    ref, fast, F0 = _pair()
    n = 300
    q = np.tile([0.1, 0.01, 0.2], (n, 1)) + 1e-3 * rng.standard_normal((n, 3))
    qd = 5.0 * rng.standard_normal((n, 3))
    F = F0 + 40.0 * rng.standard_normal((n, 6))
    q[100:103, 1] = np.nan
    qd[200, 0] = np.inf
    _run_both(ref, fast, q, qd, F)
    a, b = ref.controller.status(), fast.controller.status()
    assert a.nonfinite_count == b.nonfinite_count >= 4
    assert a.saturation_count == b.saturation_count > 0
    assert a.singular_count == b.singular_count


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**31 - 1), st.floats(0.0, 2.0), st.floats(0.0, 30.0))
def test_property_random_seeds(seed, qd_amp, F_amp):
    rng = np.random.default_rng(seed)
    ref, fast, F0 = _pair()
    q, qd, F = _random_inputs(rng, 40, F0, qd_amp=qd_amp, F_amp=F_amp)
    _run_both(ref, fast, q, qd, F)


@pytest.mark.parametrize("name", ["E1", "E2"])
def test_replay_scenario_inputs(name):
    """Inputs logged by a short closed-loop run (reference runner) replayed through both."""
    from odv.experiments.runner import run_scenario

    sc = load_scenario(name)
    sc = sc.replace(run=dataclasses.replace(sc.run, duration=0.6))
    res = run_scenario(sc)
    log = res.log
    q = log.group("q1_meas", 3)
    F = log.group("F_m_E_meas_fx", 6)
    qd = np.vstack([np.zeros(3), np.diff(q, axis=0) / sc.run.control_dt])
    args = (sc.virtual_object, sc.observer, sc.controller, sc.run.control_dt)
    ref, fast = ControlCycle(*args), FastControlCycle(*args)
    ref.reset(sc.run.q0, F[0])
    fast.reset(sc.run.q0, F[0])
    R, _ = _run_both(ref, fast, q, qd, F)
    # the replay is the same run: the reference cycle reproduces the logged torques
    np.testing.assert_allclose(R["tau"], log.group("tau1", 3), rtol=0, atol=1e-9)


def test_kernels_individually():
    """observer_step, vim_step and controller_step each against their block."""
    rng = np.random.default_rng(3)
    ref, fast, F0 = _pair()
    P = pack_params(ref)
    S = pack_state(ref)
    ob, vim, ctl = ref.observer, ref.vim, ref.controller
    scratch = np.empty(64)
    for _ in range(50):
        R_OE = np.linalg.qr(rng.standard_normal((3, 3)))[0]
        R_OE *= np.sign(np.linalg.det(R_OE))
        v, w, F = rng.standard_normal(3), rng.standard_normal(3), rng.standard_normal(6) * 5
        F_ref = ob.step(F, R_OE, v, w)
        K.observer_step(P, S, F, R_OE.ravel().copy(), v, w)
        _close(F_ref, S[K.SO_FHAT:K.SO_FHAT + 6], "observer")
        FG = rng.standard_normal(6) * 3
        vim.step(FG)
        K.vim_step(P, S, FG, scratch)
        _close(vim.p_OG, S[K.SV_Y:K.SV_Y + 3], "vim p_OG")
        _close(vim.quat_OG_wxyz, S[K.SV_Y + 3:K.SV_Y + 7], "vim q")
        _close(vim.dw_OG_G, S[K.SV_ACC + 3:K.SV_ACC + 6], "vim dw")
        assert K.vim_energy(P, S) == pytest.approx(vim.energy(), rel=RTOL)
        # the runner's shortcut: the Euler errors vim_step's last derivative call left behind
        # are those of the new state, computed from the same bits of R_OG
        assert K.vim_energy_after_step(P, S) == K.vim_energy(P, S)
        q = Q0 + 0.2 * rng.standard_normal(3)
        qd = rng.standard_normal(3)
        x = ref.kin.fk_E(q + 0.01)
        xd, xdd, Fo = rng.standard_normal(3), rng.standard_normal(3), rng.standard_normal(6)
        tau = ctl.step(q, qd, x, xd, xdd, Fo)
        K.controller_step(P, S, q, qd, x, xd, xdd, Fo)
        _close(tau, S[K.ST_TAU:K.ST_TAU + 3], "controller")
        _close(ctl.d_hat, S[K.ST_D_HAT:K.ST_D_HAT + 3], "d_hat")


def test_unwrap_and_wrap_match_python():
    from odv.control.scara import _wrap
    from odv.cycle import unwrap

    rng = np.random.default_rng(4)
    for a, b in rng.uniform(-20, 20, (500, 2)):
        assert K._unwrap(a, b) == pytest.approx(unwrap(a, b), abs=1e-12)
        assert K._wrap(a) == pytest.approx(_wrap(a), abs=1e-12)


def test_api_like_reference():
    ref, fast, F0 = _pair()
    with pytest.raises(RuntimeError):
        FastControlCycle(table3_params("E2"), ObserverParams(), ControllerParams(),
                         0.002).step(Q0, np.zeros(3), F0)
    tau = fast.step([0.0, 1.2, 0.9], (0.0, 0.0, 0.0), list(F0))  # lists are converted
    np.testing.assert_allclose(tau, ref.step(Q0, np.zeros(3), F0), rtol=RTOL, atol=1e-12)
    assert not tau.flags.writeable
    for name in ("dt", "geometry", "virtual_params", "kin", "mask"):
        assert hasattr(fast, name)
    # at rest holding the object: zero estimate, reference where E is (physics of reset)
    _, fast2, _ = _pair()
    np.testing.assert_allclose(fast2.F_Ba_B_hat, 0.0, atol=1e-12)
    np.testing.assert_allclose(fast2.x_ref, ref.kin.fk_E(Q0), atol=1e-12)
