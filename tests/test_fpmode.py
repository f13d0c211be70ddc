"""Subnormals inside the control cycle (odv.fpmode): a robot at rest with a constant reading
drives the filters' states towards zero, where subnormal arithmetic would slow every cycle;
inside the cycle they are flushed, and outside it IEEE arithmetic is untouched."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("mujoco")

from odv import fpmode  # noqa: E402
from odv.experiments.runner import make_cycle  # noqa: E402
from odv.experiments.scenario import load_scenario  # noqa: E402
from odv.safety.supervised import SupervisedControlCycle  # noqa: E402

TINY = np.finfo(np.float64).tiny  # the smallest normal number

needs_x86 = pytest.mark.skipif(not fpmode.SUPPORTED, reason="FTZ/DAZ are set on x86-64 only")


def _subnormals(a: np.ndarray) -> int:
    return int(np.count_nonzero((a != 0.0) & (np.abs(a) < TINY)))


def _ieee_outside() -> None:
    """Subnormal arithmetic works as IEEE says out here (no FTZ/DAZ left behind)."""
    x = np.array([TINY])
    assert (x / 4.0)[0] == TINY / 4.0 != 0.0  # a subnormal result kept (no FTZ)
    assert (x / 4.0 * 4.0)[0] == TINY  # and read back as itself (no DAZ)


def _at_rest(name: str):
    sc = load_scenario(name)
    cyc = make_cycle(sc)
    q0 = cyc.robot.model.key("home").qpos[cyc.robot.qadr].copy()
    F0 = np.array([0.1, -1.0, 0.2, 0.003, 0.1, 0.002])  # held still: the reading never moves
    return sc, cyc, q0, np.zeros_like(q0), F0


# 24 s at rest: without the flush, E2's states hold 22 subnormals from about 20 s on (the
# 7-joint arm's, none in 120 s)
REST = 12_000


@needs_x86
@pytest.mark.parametrize("name", ["E2", "panda_mass"])
def test_the_cycle_at_rest_has_no_subnormal_state_and_leaves_ieee_arithmetic(name):
    _, cyc, q0, qd0, F0 = _at_rest(name)
    mode = fpmode.current_mode()
    cyc.reset(q0, F0)
    for _ in range(REST if name == "E2" else 500):
        tau = cyc.step(q0, qd0, F0)
    assert _subnormals(cyc.W) == 0
    assert np.all(np.isfinite(tau))
    assert fpmode.current_mode() == mode
    _ieee_outside()


@needs_x86
def test_the_supervised_cycle_at_rest_has_no_subnormal_state():
    sc, cyc, q0, qd0, F0 = _at_rest("E2")
    sup = SupervisedControlCycle(cyc, sc.supervisor)
    mode = fpmode.current_mode()
    sup.reset(q0, F0)
    for k in range(REST):
        sup.step(q0, qd0, F0, 2e-3 * k)
    assert _subnormals(cyc.W) == 0
    assert fpmode.current_mode() == mode
    _ieee_outside()


@needs_x86
def test_flushed_sets_the_bits_and_restores_them_after_an_exception():
    mode = fpmode.current_mode()
    assert mode & fpmode.FTZ_DAZ == 0  # Python's (and numpy's) mode: IEEE
    with pytest.raises(KeyError), fpmode.flushed():
        assert fpmode.current_mode() == mode | fpmode.FTZ_DAZ
        raise KeyError("out")
    assert fpmode.current_mode() == mode
    _ieee_outside()


@needs_x86
def test_a_division_by_zero_inside_the_compiled_cycle_leaves_the_callers_mode():
    """A cycle whose virtual mass was zeroed in its workspace (validation refuses it; the
    kernels divide under numpy's error model: inf and NaN, no exception) gives a finite torque
    within the limits, and the caller's mode (IEEE) is back."""
    from odv.virtual import kernel as VK

    _, cyc, q0, qd0, F0 = _at_rest("E2")
    mode = fpmode.current_mode()
    cyc.reset(q0, F0)
    cyc.vim.P[VK.P_M] = 0.0
    for _ in range(3):
        tau = cyc.step(q0, qd0, F0)
        assert np.all(np.isfinite(tau)) and np.all(np.abs(tau) <= cyc.robot.tau_max)
    assert not np.all(np.isfinite(cyc.vim.S))  # the division did happen
    assert fpmode.current_mode() == mode
    _ieee_outside()


@pytest.mark.parametrize("key", ["virtual_object.euler_sin_min", "passivity.stop_energy"])
def test_a_subnormal_positive_parameter_is_refused(key):
    """A positive parameter below the smallest normal double is zero inside the flushed
    cycle: refused, named."""
    from odv.errors import ParameterError

    with pytest.raises(ParameterError, match=key.split(".")[1] + ": must be > 0"):
        load_scenario("E2", [f"{key}=1e-310"])
    load_scenario("E2", [f"{key}=1e-300"])


@pytest.mark.parametrize(("key", "low", "rule"), [
    ("virtual_object.mass", "1e-6", "mass: must be >= 1e-06 kg"),
    ("observer.mass", "1e-6", "mass: must be >= 1e-06 kg"),
    ("virtual_object.inertia_G", "[1e-12, 1e-12, 1e-12]", "inertia_G: principal moments"),
    ("observer.inertia_B", "[1e-12, 1e-12, 1e-12]", "inertia_B: principal moments"),
])
def test_a_body_lighter_than_a_milligram_is_refused(key, low, rule):
    """Masses and moments far below any body's, subnormal (zero in the flushed cycle) or not
    (1e-300 kg overflowed the virtual model's first step), are refused, named; a milligram
    (and its 1e-12 kg m^2) is accepted."""
    from odv.errors import ParameterError

    tiny = "1e-300" if "mass" in key else "[1e-300, 1e-300, 1e-300]"
    sub = "1e-310" if "mass" in key else "[1e-310, 1e-310, 1e-310]"
    with pytest.raises(ParameterError, match=rule):
        load_scenario("E2", [f"{key}={tiny}"])
    with pytest.raises(ParameterError, match="must be > 0 kg and a normal" if "mass" in key
                       else "must be positive definite"):
        load_scenario("E2", [f"{key}={sub}"])
    load_scenario("E2", [f"{key}={low}"])
