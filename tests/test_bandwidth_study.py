"""The observer-bandwidth study's criterion, and the damping the Q filter's lag takes from a
free virtual inertia (docs/arms_3d.md)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import freqs

from odv.estimation.filters import q_filter_coeffs
from odv.experiments.bandwidth_study import beyond_reach, choose


def _row(q, case, stable=True, fidelity=0.03, counts=True):
    return {"q_hz": q, "case": case, "stable": stable, "hand_path_nrms": fidelity,
            "fidelity_case": counts}


def test_the_lowest_bandwidth_stable_and_within_target_in_every_case_is_chosen():
    rows = [
        _row(10, "nominal", fidelity=0.09), _row(10, "delay", fidelity=0.10),
        _row(20, "nominal", fidelity=0.045), _row(20, "delay", fidelity=0.053),
        _row(25, "nominal", fidelity=0.037), _row(25, "delay", fidelity=0.045),
        _row(25, "long delay", fidelity=0.08, counts=False),  # stability only
        _row(40, "nominal", fidelity=0.02), _row(40, "delay", fidelity=0.03),
        _row(40, "long delay", fidelity=0.07, counts=False),
    ]
    assert choose(rows) == 25
    rows[6]["stable"] = False  # 25 Hz unstable in its stability-only case: the next one
    assert choose(rows) == 40
    rows[8]["fidelity"] = rows[8]["hand_path_nrms"] = 0.06
    assert choose(rows) is None


def test_a_margin_case_no_bandwidth_meets_is_left_out_but_never_the_nominal_run():
    rows = [
        _row(10, "nominal", stable=False), _row(10, "stiff", stable=False),
        _row(10, "delay", stable=False),
        _row(15, "nominal"), _row(15, "stiff"), _row(15, "delay", stable=False),
        _row(25, "nominal"), _row(25, "stiff"), _row(25, "delay", stable=False),
    ]
    assert beyond_reach(rows) == ["delay"]
    assert choose(rows) == 15  # the lowest meeting every case but the one beyond reach
    rows[4]["stable"] = False  # 15 Hz unstable in a case 25 Hz meets: that one counts
    assert choose(rows) == 25
    for r in rows:
        if r["case"] == "nominal":
            r["stable"] = False  # the nominal run beyond reach: nothing is chosen
    assert "nominal" not in beyond_reach(rows)
    assert choose(rows) is None


def test_the_lag_damping_is_the_real_part_of_the_rendered_impedance():
    """A free inertia I driven by Q(s) n renders n / w = I s / Q(s); its real part at s = j W
    (from the filter's frequency response, scipy) is the damping odv predicts, negative:
    -2 zeta I W^2 / omega_n, exactly, for the second-order Q."""
    from odv.experiments.report_3d import yaw_lag_damping

    b, d_wrist, f = yaw_lag_damping("E3_lift", [f"observer.q_omega_n={2 * np.pi * 10.0}"])
    num, den = q_filter_coeffs(2 * np.pi * 10.0, 1.2)  # Table III's Q
    w = 2 * np.pi * f
    _, q = freqs(num, den, worN=[w])
    i_v = 3.75e-3  # E3's virtual box about Z_G
    assert (i_v * 1j * w / q[0]).real == pytest.approx(-b, rel=1e-9)
    assert d_wrist == pytest.approx(0.05)
    # the mode: the wrist (3 N m/rad) and the grip's torsion (20) in series on the hand's
    # inertia (4e-3 kg m^2) and the virtual box's
    assert w ** 2 == pytest.approx((3.0 * 20.0 / 23.0) / (4e-3 + i_v), rel=1e-12)
