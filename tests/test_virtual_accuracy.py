"""Integration error of the 2 ms RK4 block against solve_ivp (rtol 1e-10) on eqs. (2)-(10).

10 s of the Table III models E1 and E2, driven by a smooth wrench sampled and held every 2 ms;
the reference (odv.virtual.reference) integrates the rotation matrix with DOP853, restarted at
each sample so that both see exactly the same piecewise-constant input.
"""

from __future__ import annotations

import numpy as np
import pytest

from odv.spatial import rot_z, so3_log
from odv.virtual import VirtualModel, table3_params
from odv.virtual.reference import simulate_reference

DT = 0.002
T = 10.0


def smooth_wrench(t: np.ndarray) -> np.ndarray:
    """A few sines per component, faded in; a few cm and ~0.1-0.2 rad of motion."""
    tw = 2.0 * np.pi * t
    F = np.stack([
        40.0 * np.sin(0.7 * tw), 30.0 * np.sin(0.4 * tw + 1.0),
        5.0 * np.sin(0.25 * tw) + 3.0 * np.sin(1.3 * tw),
        3.0 * np.sin(0.5 * tw), 2.0 * np.sin(0.9 * tw + 0.5), 2.5 * np.sin(0.3 * tw + 2.0),
    ], axis=1)
    return F * (1.0 - np.exp(-t / 0.3))[:, None]


def relative_errors(params, F, R0):
    ref = simulate_reference(params, DT, F, R_OG0=R0)
    model = VirtualModel(params, DT)
    model.reset(R0, params.p_OC)
    P, R = [model.p_OG.copy()], [model.R_OG.copy()]
    for k in range(F.shape[0]):
        model.step(F[k])
        P.append(model.p_OG.copy())
        R.append(model.R_OG.copy())
    P, R = np.array(P), np.array(R)
    pos_amp = np.abs(ref.p_OG - ref.p_OG[0]).max()
    att_amp = np.linalg.norm(so3_log(R0.T @ ref.R_OG), axis=1).max()
    pos_err = np.abs(P - ref.p_OG).max() / pos_amp
    att_err = np.linalg.norm(so3_log(np.swapaxes(ref.R_OG, 1, 2) @ R), axis=1).max() / att_amp
    return pos_err, att_err, pos_amp, att_amp


@pytest.mark.parametrize(("experiment", "law"), [("E1", "euler_zyz"), ("E2", "quaternion")])
def test_rk4_at_2ms_is_within_1e_4_of_solve_ivp_over_10s(experiment, law):
    n = int(round(T / DT))
    F = smooth_wrench(DT * np.arange(n))
    # C at the disc's spindle pose, G starting slightly off C's orientation
    params = table3_params(experiment, orientation_law=law, R_OC=rot_z(0.4),
                           p_OC=[0.3, 0.1, 0.0])
    pos_err, att_err, pos_amp, att_amp = relative_errors(params, F, rot_z(0.45))
    assert pos_amp > 1e-3 and att_amp > 5e-3  # the motion is not trivial
    assert pos_err < 1e-4, pos_err
    assert att_err < 1e-4, att_err
