"""run_scenario_fast against the reference closed loop (odv.experiments.runner.run_scenario).

Same MuJoCo model, same arithmetic, the same seeded noise draws: every logged column agrees
to 1e-9 of its scale over a short E1 and E2 run, with the default (noisy, quantised, delayed)
sensors and with ideal ones. Divergence is reported the same way.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from odv.experiments.log import COLUMNS
from odv.experiments.runner import run_scenario
from odv.experiments.scenario import ObjectParams, load_scenario
from odv.fast.runner import run_scenario_fast
from odv.sim.sensors import EncoderParams, ForceTorqueSensorParams


def _short(name: str, duration: float = 0.5, **sections):
    sc = load_scenario(name)
    return sc.replace(run=dataclasses.replace(sc.run, duration=duration), **sections)


def _agree(a, b, rtol=1e-9):
    assert a.log.n == b.log.n
    A, B = a.log.data[: a.log.n], b.log.data[: b.log.n]
    for j, (name, _, _) in enumerate(COLUMNS):
        # floor 1e-3 (SI units): a column that is zero up to rounding (e.g. the ideal sensor's
        # n_y, ~1e-15 N m) has no scale to be relative to
        scale = max(np.abs(A[:, j]).max(), 1e-3)
        err = np.abs(A[:, j] - B[:, j]).max() / scale
        assert err <= rtol, f"{name}: relative error {err:.3g}"
    assert a.diverged == b.diverged
    assert a.divergence_reason == b.divergence_reason
    assert a.controller_counters == b.controller_counters
    assert a.vim_singular_steps == b.vim_singular_steps
    assert a.warnings == b.warnings


@pytest.mark.parametrize("name", ["E1", "E2"])
def test_matches_reference_with_default_sensors(name):
    sc = _short(name)
    a, b = run_scenario(sc), run_scenario_fast(sc)
    _agree(a, b)
    assert not b.diverged and b.log.n == sc.run.n_steps
    # the run did something: the operator moved the object and the estimate saw it
    assert np.abs(b.log.group("F_a_H_true_fx", 6)).max() > 0.1
    assert np.abs(b.log.group("F_Ba_B_hat_fx", 6)).max() > 0.1


def test_matches_reference_ideal_sensors_and_alpha_beta():
    ideal = ForceTorqueSensorParams(delay_samples=0, noise_std=(0.0,) * 6, bias=(0.0,) * 6,
                                    resolution=(0.0,) * 6)
    enc = EncoderParams(counts_per_rev=0, velocity="alpha_beta")
    sc = _short("E2", 0.4, sensor=ideal, encoders=enc)
    _agree(run_scenario(sc), run_scenario_fast(sc))
    sc2 = _short("E2", 0.4, sensor=ForceTorqueSensorParams(period_steps=2, delay_samples=2),
                 encoders=EncoderParams(filter_cutoff_hz=80.0))
    _agree(run_scenario(sc2), run_scenario_fast(sc2))


def test_divergence_reported_like_reference():
    sc = _short("E2", 0.5)
    sc = sc.replace(run=dataclasses.replace(sc.run, max_tracking_error=1e-5))
    a, b = run_scenario(sc), run_scenario_fast(sc)
    assert b.diverged and b.divergence_reason.startswith("tracking error")
    assert b.divergence_time == a.divergence_time
    _agree(a, b)


def test_progress_is_reported():
    seen: list[float] = []
    res = run_scenario_fast(_short("E2", 0.2), progress=seen.append)
    assert seen and seen[-1] == pytest.approx(1.0)
    assert all(np.diff(seen) > 0) and res.log.n == 100


def test_repeated_runs_are_identical():
    """run_scenario_fast reuses idle plants and memoises the cycle's reset: a run is the
    same, bit for bit, whether it is the first in the process or follows others (also of
    another scenario, which must not leak state through the pool)."""
    sc = _short("E2", 0.3)
    first = run_scenario_fast(sc)
    run_scenario_fast(_short("E1", 0.1))
    run_scenario_fast(sc.replace(run=dataclasses.replace(sc.run, max_tracking_error=1e-5)))
    again = run_scenario_fast(sc)
    n = first.log.n
    assert n == again.log.n == sc.run.n_steps
    np.testing.assert_array_equal(first.log.data[:n], again.log.data[:n])
    assert first.warnings == again.warnings


def test_matches_reference_with_another_real_object():
    """The real object of the scenario is the plant's (make_plant), not the packaged rod."""
    obj = ObjectParams(mass=2.5, p_EB_E=(0.0, -0.30, 0.04),
                       inertia_B=(2.0e-2, 2.0e-2, 1.0e-3))
    sc = _short("E2", 0.3, object=obj)
    a, b = run_scenario(sc), run_scenario_fast(sc)
    _agree(a, b)
    # the heavier object is felt: the wrench at E differs from the default rod's run
    rod = run_scenario_fast(_short("E2", 0.3))
    assert np.abs(b.log.group("F_m_E_meas_fx", 6) - rod.log.group("F_m_E_meas_fx", 6)).max() > 1.0
