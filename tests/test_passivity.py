"""The passivity observer and controller at the operator's hand port (odv.control.passivity)."""

import numpy as np
import pytest

from odv.control import passivity as PO
from odv.errors import ParameterError
from odv.estimation import kernel as OK
from odv.experiments.runner import run_scenario
from odv.experiments.scenario import load_scenario
from odv.experiments.stability import verdict
from odv.virtual import kernel as VK

ON = "passivity.enabled=true"


def test_the_observer_tracks_the_true_energy_through_the_hand():
    # the observer's energy balance on the nominal object against the simulator's own
    # integral of F_a . v_H at the physics rate
    res = run_scenario(load_scenario("E2", ["run.duration=4.0", ON]))
    true = res.log["port_energy"][-1]
    assert true > 0.5
    assert res.passivity_energy == pytest.approx(true, rel=0.03)
    assert res.passivity_detection_time is None  # a passive rendering: the controller idles


def test_the_stiff_hinge_limit_cycle_ends_in_a_safe_stop_soon_after_detection():
    sets = ["run.duration=3.0", "operator.waypoints=[]", "testbed.flange_stiffness=20000",
            "testbed.flange_damping=0.5"]
    res = run_scenario(load_scenario("E1", [*sets, ON]))
    assert not res.diverged and res.safe_stop_time is not None
    assert res.safe_stop_time - res.passivity_detection_time <= 0.1
    v = verdict(res)
    assert v.bounded and not v.oscillating and v.safe_stop_s == res.safe_stop_time
    assert np.isfinite(res.log.joints("tau")).all()
    from odv.experiments.metrics import compute_metrics
    from odv.experiments.outputs import outcome

    assert outcome(res, compute_metrics(res))["status"] == "stopped"


def _arrays(E0: float, v: float):
    """The observer's, the VIM's and the host's arrays: a 1 kg point object at rest, the
    virtual object moving at v along X_G, and an observed energy E0 already in the state."""
    Po = np.zeros(OK.P_SIZE)
    Po[OK.P_M] = 1.0
    So = np.zeros(OK.S_SIZE)
    Sv = np.zeros(VK.S_Y + 20)
    Sv[VK.S_Y + 7] = v
    params = PO.PassivityParams(enabled=True, energy_margin=0.05, max_damping=1e6)
    P = params.pack(rho2=0.01, dt=0.002)
    S = np.zeros(PO.PO_S_SIZE)
    S[PO.PO_S_E], S[PO.PO_S_STARTED] = E0, 1.0
    return P, S, Po, So, Sv, np.zeros(6)


def test_the_controller_dissipates_the_deficit_beyond_the_margin_in_one_period():
    P, S, Po, So, Sv, F = _arrays(E0=-0.25, v=0.5)
    PO.po_step(P, 0, S, 0, Po, So, Sv, VK.S_Y, F, 0)
    # alpha v^2 dt = 0.25 - 0.05 J: alpha = 0.2 / (0.25 * 0.002) = 400 N s/m
    assert S[PO.PO_S_ALPHA] == pytest.approx(400.0)
    assert F[0] == pytest.approx(-400.0 * 0.5) and np.all(F[1:] == 0.0)
    assert S[PO.PO_S_E] == pytest.approx(-0.05)
    assert S[PO.PO_S_STOP] == 0.0


def test_a_saturated_controller_latches_the_stop_and_a_passive_port_is_left_alone():
    P, S, Po, So, Sv, F = _arrays(E0=-2.0, v=0.01)
    P[PO.PO_P_ALPHA_MAX] = 10.0
    PO.po_step(P, 0, S, 0, Po, So, Sv, VK.S_Y, F, 0)
    assert S[PO.PO_S_ALPHA] == 10.0 and S[PO.PO_S_STOP] == 1.0
    P, S, Po, So, Sv, F = _arrays(E0=0.3, v=0.5)
    PO.po_step(P, 0, S, 0, Po, So, Sv, VK.S_Y, F, 0)
    assert S[PO.PO_S_ALPHA] == 0.0 and np.all(F == 0.0)


def test_the_parameters_are_checked():
    with pytest.raises(ParameterError, match="max_damping"):
        PO.PassivityParams(max_damping=0.0)
    with pytest.raises(ParameterError, match="enabled"):
        PO.PassivityParams(enabled=1)


def test_an_episode_longer_than_stop_after_latches_the_stop():
    P, S, Po, So, Sv, F = _arrays(E0=-0.25, v=0.5)
    stops = []
    for _ in range(45):  # a deficit in every period: one episode from t = 2 ms
        S[PO.PO_S_E] = -0.25
        PO.po_step(P, 0, S, 0, Po, So, Sv, VK.S_Y, F, 0)
        stops.append(S[PO.PO_S_STOP])
    # stop_after (40 ms) after the episode began (at 2 ms): the 21st period, at 42 ms
    assert stops.index(1.0) == 20
    assert S[PO.PO_S_EPISODE_T] == pytest.approx(0.002)
