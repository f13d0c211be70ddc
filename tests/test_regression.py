"""The paper reproduction before and after the robot-agnostic cycle (tests/fixtures/regression).

What changed between the two: the controller. The fixture's runs used a SCARA-only
joint-space law (analytic inverse kinematics, then joint PD on q_ref); today's use the
task-space law for any arm (docs/controller.md), with the same gains on E's error. The
observer and the virtual model are the same arithmetic (the ideal-object runs, which use no
controller, agree to rounding). So the closed-loop metrics agree to the small differences
two tracking laws make in a loop with the operator in it: within 1.5 % for every metric whose
signal is not noise; the one exception is E1's ^B f_y, an 0.04 N RMS signal (the operator
pushes along Z_B) whose "error" is sensor noise (nrms 2.4), within 3 %.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from odv.analysis.outputs import write_one_dof_results
from odv.experiments.metrics import compute_metrics
from odv.experiments.runner import run_scenario, simulate_ideal
from odv.experiments.scenario import load_scenario

FIXTURE = Path(__file__).parent / "fixtures" / "regression"


def _numbers(tree: dict, path: str = "") -> dict[str, float]:
    out: dict[str, float] = {}
    for key, value in tree.items():
        p = f"{path}.{key}" if path else key
        if isinstance(value, dict):
            out.update(_numbers(value, p))
        elif isinstance(value, int | float) and not isinstance(value, bool):
            out[p] = float(value)
    return out


@pytest.fixture(scope="module", params=["E1", "E2"])
def runs(request):
    sc = load_scenario(request.param)
    res = run_scenario(sc)
    old = json.loads((FIXTURE / f"{request.param}_metrics.json").read_text())
    return request.param, compute_metrics(res, simulate_ideal(sc)), old


def test_closed_loop_metrics_agree_with_the_fixture(runs):
    name, new, old = runs
    a, b = _numbers(new), _numbers(old)
    for key, ref in b.items():
        if key not in a or key.startswith("torque"):
            continue
        tol = 0.03 if (name, key.split(".")[1]) == ("E1", "fy") else 0.015
        if key.startswith("fidelity.ideal"):
            tol = 1e-12  # no controller in the ideal-object run: the same arithmetic
        assert a[key] == pytest.approx(ref, rel=tol, abs=1e-12), key


def test_peak_torques_agree_with_the_fixture(runs):
    _, new, old = runs
    np.testing.assert_allclose(new["torque"]["peak_abs_Nm"], old["torque"]["peak_abs_Nm"],
                               rtol=0.03)


#: how closely a sampled loop's poles are reproduced in the z-plane. numpy's roots of the
#: characteristic polynomial move by up to 8e-12 between OpenBLAS's kernels for different CPUs
#: (OPENBLAS_CORETYPE Haswell, Sandybridge, Prescott: the same code, other rounding).
Z_TOL = 1e-10


def _dominant_tol(key: str, old: dict) -> float:
    """A sampled loop's dominant wn and zeta come from a pole z = exp(s T) near 1: an error dz
    in z is an error dz / (2 pi wn T) relative in s, which is 1e-9 (the other scalars'
    tolerance) for the 0.11 Hz pole of E1's easy loop only if dz < 1.4e-12."""
    parts = key.split(".")
    if len(parts) != 6 or parts[2] != "sampled" or not parts[5].startswith("dominant_"):
        return 1e-9
    case, time, _, loop, _ = parts[1:]
    table = old["cases"][case][time]
    wn = table["loops"][loop]["dominant_wn_hz"]
    if wn <= 0.0:  # a pole at z = 1: its wn is 0 in both, compared to abs=1e-12
        return 1e-9
    return max(1e-9, Z_TOL / (2 * np.pi * wn * table["dt"]))


def _poles(loop: dict) -> np.ndarray:
    return np.array([complex(re, im) for re, im in loop["poles"]])


def test_one_dof_tables_are_unchanged(tmp_path):
    old = json.loads((FIXTURE / "one_dof.json").read_text())
    new = json.loads(write_one_dof_results(tmp_path)["one_dof.json"].read_text())
    assert _numbers(new).keys() == _numbers(old).keys()
    for key, ref in _numbers(old).items():
        assert _numbers(new)[key] == pytest.approx(ref, rel=_dominant_tol(key, old),
                                                   abs=1e-12), key
    for case, tables in old["cases"].items():
        for time in ("continuous", "sampled"):
            for loop, ref in tables[time]["loops"].items():
                a, b = _poles(ref), _poles(new["cases"][case][time]["loops"][loop])
                assert a.size == b.size, (case, time, loop)
                # each old pole has a new one beside it (z: absolute; s: relative to |s|, 1 s^-1)
                tol = Z_TOL if time == "sampled" else 1e-9 * np.maximum(np.abs(a), 1.0)
                gap = np.min(np.abs(a[:, None] - b[None, :]), axis=1)
                assert (gap <= tol).all(), (case, time, loop, gap.max())
