"""The compiled plant period steps the very blocks a run prepared: the F/T sensor and the
encoders stepped from Python on the plant's truth give the run's readings bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from odv.experiments.runner import prepare
from odv.experiments.scenario import load_scenario
from odv.sim import kernels as K
from odv.sim.sensors import Encoders, ForceTorqueSensor


@pytest.mark.parametrize("overrides", [
    [],
    ["sensor.period_steps=3", "sensor.delay_samples=2", "sensor.seed=5",
     'encoders.velocity="alpha_beta"'],
    ["encoders.filter_cutoff_hz=40.0"],
])
def test_the_run_steps_the_blocks_own_kernels_and_noise(overrides):
    sc = load_scenario("E2", ["run.duration=0.2", *overrides])
    run = prepare(sc)
    dt = sc.run.control_dt
    assert run.sensor.noise.shape[0] >= sc.run.n_steps // sc.sensor.period_steps
    sensor = ForceTorqueSensor(sc.sensor, dt)  # fresh, as the run's after its reset
    encoders = Encoders(sc.encoders, dt, run.n)
    encoders.reset(run.plant.q)
    data, fo, no = run.plant.data, run.plant._sens_f, run.plant._sens_n
    for _ in range(60):
        run.plant_period()
        F_true = np.concatenate([data.sensordata[fo:fo + 3], data.sensordata[no:no + 3]])
        np.testing.assert_array_equal(sensor.step(F_true), run.F_meas)
        q, qd = encoders.step(run.se("qt"))
        np.testing.assert_array_equal(q, run.se("qm"))
        np.testing.assert_array_equal(qd, run.se("qdm"))
        run.se("tau")[:] = run.cycle.step(run.se("qm"), run.se("qdm"), run.F_meas)
    # the operator block the plant holds is the one the compiled substeps advanced
    assert run.operator.t == pytest.approx(60 * dt)
    assert run.plant._operator is run.operator
    assert np.abs(run.operator.S[K.OS_F:K.OS_F + 6]).max() > 0.0


def test_the_periods_run_without_mujocos_profiling_timer_and_put_it_back():
    """The clock the mujoco package installs as mjcb_time feeds only mjData.timer: the plant's
    periods clear it (its timer stays at zero) and leave it as they found it."""
    import ctypes

    import mujoco

    from odv.robot.mujoco_c import TIMER, variable_address

    clock = ctypes.c_void_p.from_address(variable_address(TIMER))
    before = clock.value
    if before is None:
        pytest.skip("this mujoco package installs no profiling clock")
    run = prepare(load_scenario("E2", ["run.duration=0.05"]))
    data = run.plant.data
    data.timer[mujoco.mjtTimer.mjTIMER_STEP].duration = 0.0
    for _ in range(10):
        run.plant_period()
    assert clock.value == before
    assert data.timer[mujoco.mjtTimer.mjTIMER_STEP].duration == 0.0
    mujoco.mj_step(run.plant.model, data)  # outside a period: timed as MuJoCo does
    assert data.timer[mujoco.mjtTimer.mjTIMER_STEP].duration > 0.0
