"""The passivity observer and controller at the operator's hand port (odv.control.passivity)."""

import numpy as np
import pytest

from odv.control import passivity as PO
from odv.errors import ParameterError
from odv.experiments.runner import run_scenario
from odv.experiments.scenario import load_scenario
from odv.experiments.stability import verdict
from odv.virtual import kernel as VK

ON = "passivity.enabled=true"
DT = 0.002


def test_both_observers_track_the_true_energy_through_the_hand():
    # the energy balances of the held object (through the sensor) and of the arm (through the
    # drives) against the simulator's own integral of F_a . v_H at the physics rate
    res = run_scenario(load_scenario("E2", ["run.duration=4.0", ON]))
    true = res.log["port_energy"][-1]
    assert true > 0.5
    assert res.passivity_energy == pytest.approx(true, rel=0.03)
    assert res.passivity_energy_drive == pytest.approx(true, rel=0.05)
    assert res.passivity_detection_time is None  # a passive rendering: the controller idles
    assert res.passivity_max_deficit < 0.01


def test_the_stiff_hinge_limit_cycle_ends_in_a_safe_stop_soon_after_detection():
    sets = ["run.duration=1.0", "operator.waypoints=[]", "testbed.flange_stiffness=20000",
            "testbed.flange_damping=0.5"]
    res = run_scenario(load_scenario("E1", [*sets, ON]))
    assert not res.diverged and res.safe_stop_time is not None
    assert res.safe_stop_time - res.passivity_detection_time <= 0.1
    v = verdict(res)
    assert v.bounded and v.safe_stop_s == res.safe_stop_time
    # the run goes on holding: gravity compensation only, so the hinge's mode rings down
    # (a damping through the sampled joint rates would pump it)
    t = res.log["t"]
    assert t[-1] > res.safe_stop_time + 0.4
    late = t > res.safe_stop_time + 0.3
    assert np.abs(res.log.joints("qd")[late]).max() < 1.0
    assert np.isfinite(res.log.joints("tau")).all()
    from odv.experiments.metrics import compute_metrics
    from odv.experiments.outputs import outcome

    assert outcome(res, compute_metrics(res))["status"] == "stopped"


def test_with_80_ms_of_sensor_delay_the_drives_see_the_generation_and_the_stop_holds():
    # m_d = 1 kg with the F/T reading 80 ms old diverges within half a second; the energy
    # balance through the sensor pairs the old wrench with the new twist and misses it, the
    # one through the drives does not
    sets = ["sensor.delay_samples=40", 'observer.method="dob"']
    from odv.experiments.e1_study import scaled_virtual_mass

    def run(extra, duration):
        sc = load_scenario("E1", [*sets, *extra, f"run.duration={duration}"])
        return run_scenario(scaled_virtual_mass(sc, 1.0))

    off = run([], 0.6)
    assert off.diverged
    on = run([ON], 1.0)
    assert not on.diverged and on.safe_stop_time is not None
    assert on.safe_stop_time - on.passivity_detection_time <= 0.1
    assert on.safe_stop_time < off.divergence_time
    late = on.log["t"] > on.safe_stop_time + 0.25
    assert np.abs(on.log.joints("qd")[late]).max() < 1.0  # held: the arm comes to rest


def _arrays(leak: float = 0.0, margin: float = 0.2, max_damping: float = 1e6, v: float = 0.0):
    """The observer's parameters and state, and a virtual model at rest at C (its energy
    stays zero: every change of D is the port's) moving at v along X_G (m/s)."""
    params = PO.PassivityParams(enabled=True, energy_margin=margin, leak=leak,
                                max_damping=max_damping)
    P = params.pack(rho2=0.01, dt=DT)
    S = np.zeros(PO.PO_S_SIZE + 3)
    Pv, Sv = np.zeros(VK.P_SIZE), np.zeros(VK.S_SIZE)
    Sv[VK.S_Y + 3] = 1.0  # identity orientation
    Sv[VK.S_Y + 7] = v
    return P, S, Pv, Sv, np.zeros(6)


def _feed(P, S, Pv, Sv, F, energies):
    """Periods with the sensor observer's energy set to each of ``energies`` in turn; the
    times of detection (or None)."""
    for e in energies:
        S[PO.PO_S_E] = e
        F[:] = 0.0
        PO.po_control(P, 0, S, 0, Pv, Sv, F, 0)
    t = S[PO.PO_S_DETECT_T]
    return t if t > 0.0 else None


def test_energy_banked_earlier_does_not_mask_a_later_generation():
    P, S, Pv, Sv, F = _arrays(leak=0.2)
    k1 = int(1.0 / DT)
    rise = np.linspace(0.0, 5.0, k1)  # 5 J dissipated (banked) over the first second
    fall = 5.0 - 2.0 * DT * np.arange(1, k1 + 1)  # then 2 W generated
    t = _feed(P, S, Pv, Sv, F, np.concatenate([rise, fall]))
    # the deficit grows at 2 - 0.2 W from the peak: 0.2 J after 0.111 s; the cumulative
    # energy (Hannaford-Ryu) is still 4.8 J > 0 there
    assert t == pytest.approx(1.0 + 0.2 / 1.8, abs=2 * DT)


def test_a_generation_slower_than_the_leak_is_tolerated_a_faster_one_is_not():
    k = int(10.0 / DT)
    P, S, Pv, Sv, F = _arrays(leak=0.2)
    assert _feed(P, S, Pv, Sv, F, -0.15 * DT * np.arange(1, k + 1)) is None  # 1.5 J in 10 s
    P, S, Pv, Sv, F = _arrays(leak=0.2)
    t = _feed(P, S, Pv, Sv, F, -0.4 * DT * np.arange(1, k + 1))
    assert t == pytest.approx(0.2 / 0.2, abs=2 * DT)  # 0.4 - 0.2 W: 0.2 J after 1 s


def test_the_drive_observer_alone_detects_too():
    P, S, Pv, Sv, F = _arrays()
    for k in range(1, 200):
        S[PO.PO_S_E_DRIVE] = -0.01 * k  # 5 W through the drives, the sensor's observer quiet
        PO.po_control(P, 0, S, 0, Pv, Sv, F, 0)
    assert S[PO.PO_S_DETECT_T] == pytest.approx(21 * DT)  # the first deficit above 0.2 J
    assert S[PO.PO_S_DEFICIT] == 0.0


def test_the_controller_dissipates_the_deficit_beyond_the_margin_in_one_period():
    P, S, Pv, Sv, F = _arrays(v=0.5)
    S[PO.PO_S_E] = -0.45
    PO.po_control(P, 0, S, 0, Pv, Sv, F, 0)
    # alpha v^2 dt = 0.45 - 0.2 J: alpha = 0.25 / (0.25 * 0.002) = 500 N s/m
    assert S[PO.PO_S_ALPHA] == pytest.approx(500.0)
    assert F[0] == pytest.approx(-500.0 * 0.5) and np.all(F[1:] == 0.0)
    assert S[PO.PO_S_DISSIPATED] == pytest.approx(0.25)
    assert S[PO.PO_S_STOP] == 0.0


def test_a_saturated_controller_latches_the_stop_and_a_passive_port_is_left_alone():
    P, S, Pv, Sv, F = _arrays(v=0.01, max_damping=10.0)
    S[PO.PO_S_E] = -2.0
    PO.po_control(P, 0, S, 0, Pv, Sv, F, 0)
    assert S[PO.PO_S_ALPHA] == 10.0 and S[PO.PO_S_STOP] == 1.0
    P, S, Pv, Sv, F = _arrays(v=0.5)
    S[PO.PO_S_E] = 0.3
    PO.po_control(P, 0, S, 0, Pv, Sv, F, 0)
    assert S[PO.PO_S_ALPHA] == 0.0 and np.all(F == 0.0)


def test_the_parameters_are_checked():
    with pytest.raises(ParameterError, match="max_damping"):
        PO.PassivityParams(max_damping=0.0)
    with pytest.raises(ParameterError, match="leak"):
        PO.PassivityParams(leak=-1.0)
    with pytest.raises(ParameterError, match="enabled"):
        PO.PassivityParams(enabled=1)


@pytest.mark.parametrize("key", ["energy_margin", "leak", "max_damping", "stop_energy",
                                 "stop_after", "stop_damping"])
@pytest.mark.parametrize("value", [1e308, float("nan"), float("inf")])
def test_absurd_magnitudes_are_refused_with_the_field_named(key, value):
    with pytest.raises(ParameterError, match=key):
        PO.PassivityParams(**{key: value})


def test_an_episode_longer_than_stop_after_latches_the_stop():
    P, S, Pv, Sv, F = _arrays(v=0.5)
    stops = []
    for _ in range(45):  # a deficit in every period: one episode from t = 2 ms
        S[PO.PO_S_REF], S[PO.PO_S_E] = 0.0, -0.45
        PO.po_control(P, 0, S, 0, Pv, Sv, F, 0)
        stops.append(S[PO.PO_S_STOP])
    # stop_after (40 ms) after the episode began (at 2 ms): the 21st period, at 42 ms
    assert stops.index(1.0) == 20
    assert S[PO.PO_S_EPISODE_T] == pytest.approx(DT)


def test_observing_only_leaves_the_run_alone_and_the_delayed_sensor_sees_a_generation_late():
    # m_d = 1 kg, the F/T reading 80 ms old: the true port generates energy before the run
    # diverges; the drives' energy balance sees it as the truth does, the sensor's pairs the
    # old wrench with the new twist and sees it later
    from odv.experiments.e1_study import scaled_virtual_mass
    from odv.experiments.passivity_cases import DELAY_80MS, OBSERVE_ONLY, SEEN_J, observe

    sets = (DELAY_80MS, 'observer.method="dob"', "run.duration=0.6")
    o = observe((*sets, *OBSERVE_ONLY), 1.0)
    off = run_scenario(scaled_virtual_mass(load_scenario("E1", list(sets)), 1.0))
    assert off.diverged and o.result.divergence_time == off.divergence_time
    n = off.log.n
    assert np.array_equal(o.result.log.data[:n], off.log.data[:n])  # the controller never acted
    assert o.result.passivity_detection_time is None
    t_true = o.first_above(o.deficit_true, SEEN_J)
    assert t_true is not None and t_true < off.divergence_time
    assert abs(o.first_above(o.deficit_drive, SEEN_J) - t_true) <= 2 * DT
    assert o.first_above(o.deficit_sensor, SEEN_J) - t_true >= 0.5 * 0.080
