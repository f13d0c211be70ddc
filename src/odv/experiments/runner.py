"""The closed loop: MuJoCo plant, sensors, operator and the control cycle, compiled.

One control period (``run.control_dt``, the paper's 2 ms):

    plant (physics substeps, operator hand inside)  ->  F/T sensor, encoders    (odv.sim.loop)
    ->  the control cycle: observer, virtual model, controller                   (odv.cycle)
    ->  log row and divergence check                                             (odv.sim.loop)

The whole run is one compiled loop over these kernels, in chunks so that progress can be
shown. Everything is logged (:mod:`odv.experiments.log`) with the simulator's ground truth
beside every estimate. A run that diverges is stopped and reported, never raised.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from numba import njit

from odv.control import passivity as PO
from odv.cycle import S_F_BA_B_HAT, S_P_REF, S_PO, S_R_REF, ControlCycle, ObjectGeometry, cycle_step
from odv.estimation import kernel as OK
from odv.experiments.log import RunLog
from odv.experiments.scenario import Scenario
from odv.robot.ccall import borrowed
from odv.robot.model import RobotModel
from odv.robot.mujoco_c import STEPPING, TIMER, function_address, variable_address
from odv.sim import kernels as SK
from odv.sim import loop as SL
from odv.sim.operator import Operator
from odv.sim.sensors import Encoders, ForceTorqueSensor
from odv.virtual import kernel as VK

if TYPE_CHECKING:
    from odv.sim.plant import Plant

__all__ = ["RunResult", "IdealResult", "run_scenario", "simulate_ideal", "make_plant",
           "make_cycle", "REASONS", "LAST_TIMING"]

#: divergence codes of odv.sim.loop.log_period
REASONS = ("", "non-finite state", "joint speed above {} rad/s", "tracking error above {} m",
           "MuJoCo warning", "the passivity observer's safe stop")
#: the code of a run the passivity observer stopped (a controlled end, not a divergence)
SAFE_STOP = 5
#: control periods per call of the compiled loop (tens of ms: Python sees signals between)
CHUNK = 2000
#: after the passivity observer's safe stop, the run goes on this long (s) with the cycle
#: holding (its safe output), so that the result shows whether the stop held the robot
HOLD_AFTER_STOP = 0.5
#: wall-clock split of the last run: set-up and compiled loop (s)
LAST_TIMING: dict[str, float] = {}
#: the logged columns, in the order of odv.sim.loop.log_period's ``cols``
_LOG_COLS = ("t", "q1", "qd1", "q1_meas", "tau1", "x_E", "y_E", "z_E", "phi_E", "x_E_ref",
             "y_E_ref", "z_E_ref", "phi_E_ref", "F_m_E_meas_fx", "F_Ba_B_hat_fx",
             "F_Ba_B_true_fx", "F_Bm_bar_B_fx", "a_bar_B_x", "dw_bar_B_x", "v_B_x",
             "F_a_H_hat_fx", "F_a_H_true_fx", "x_H", "y_H", "z_H", "x_G_vim", "y_G_vim",
             "z_G_vim", "vim_energy", "port_energy", "qw_E", "qw_E_ref", "qw_H")


@dataclass
class RunResult:
    """What one closed-loop run produced.

    With ``[supervisor] enabled = true``: ``modes`` (the supervisor's mode each logged period),
    ``supervisor_events`` (FaultEvent: time, kind, cause, value, mode), ``supervisor_counts``
    (periods with each fault), ``final_mode``. ``contacts``: MuJoCo contacts summed over periods.
    """

    scenario: Scenario
    log: RunLog
    diverged: bool = False
    divergence_time: float | None = None
    divergence_reason: str = ""
    warnings: dict[str, int] = field(default_factory=dict)
    controller_counters: dict[str, int] = field(default_factory=dict)
    vim_singular_steps: int = 0
    modes: list[str] = field(default_factory=list)
    supervisor_events: list = field(default_factory=list)
    supervisor_counts: dict[str, int] = field(default_factory=dict)
    final_mode: str = "unsupervised"
    contacts: int = 0
    #: the components of the operator's wrench at B (B's axes at the start) the loop renders:
    #: all six for an arm of six joints or more, (fy, fz, nx) for the paper's planar SCARA
    rendered: tuple[str, ...] = ("fx", "fy", "fz", "nx", "ny", "nz")
    #: the passivity observer ([passivity] enabled): its port energy at the end through the
    #: sensor and through the drives (J), its largest deficit (J), when it first detected a
    #: deficit beyond its margin, when the episode that led to the safe stop began, and when
    #: the safe stop came (s, or None; the run then goes on HOLD_AFTER_STOP s holding)
    passivity_energy: float = 0.0
    passivity_energy_drive: float = 0.0
    passivity_max_deficit: float = 0.0
    passivity_detection_time: float | None = None
    passivity_episode_time: float | None = None
    safe_stop_time: float | None = None


@dataclass
class IdealResult:
    """The operator handling the ideal virtual object directly (no robot): what they should feel."""

    t: np.ndarray  # (n,) s
    p_OH: np.ndarray  # (n, 3) m, H's position in O
    q_OH: np.ndarray  # (n, 4) H's orientation in O, unit quaternion (w, x, y, z), w >= 0
    phi: np.ndarray  # (n,) rad, heading of the object about Z_O (as phi_E)


def make_plant(scenario: Scenario):
    """The MuJoCo plant of a scenario, at its initial configuration, with its real object."""
    from odv.sim.plant import Plant  # MuJoCo only here

    rp, obj = scenario.run, scenario.object
    plant = Plant(scenario.robot.model, physics_dt=rp.physics_dt, integrator=rp.integrator,
                  q0=rp.q0, testbed=scenario.testbed, site=scenario.robot.site)
    if obj.mass is not None:
        plant.set_object_inertial(obj.mass, obj.p_EB_E, obj.inertia_B, obj.R_EB)
    B = plant.site_pose("B")
    if not obj.is_default or scenario.robot.model != "scara":
        R_OE, p_OE = plant.pose_OE()
        p_EB_E = R_OE.T @ (B[1] - p_OE) if obj.p_EB_E is None else obj.p_EB_E
        plant.set_layout(obj.R_EB, p_EB_E, obj.R_EG, obj.p_EG_E, obj.p_EH_E)
    plant.reset()
    return plant


def unmodelled_at_start(scenario: Scenario) -> tuple[str, ...]:
    """What the scenario's plant has at its start that the controller does not model: joint
    springs, equality constraints, contacts, ... (odv.sim.robot_check), one phrase each."""
    from odv.sim.robot_check import unmodelled_forces

    plant = make_plant(scenario)
    return unmodelled_forces(plant, plant.q)


def make_cycle(scenario: Scenario, robot: RobotModel | None = None) -> ControlCycle:
    """The scenario's control cycle (not reset): the robot's nominal model holds the object
    the observer assumes (mass, centre of gravity, inertia)."""
    rb = scenario.robot
    robot = robot or RobotModel(rb.model, rb.joints, rb.site)
    ob = scenario.observer
    I_E = np.asarray(ob.R_EB) @ np.asarray(ob.inertia_B) @ np.asarray(ob.R_EB).T
    robot.set_object_inertial("object", ob.mass, ob.p_EB_E, I_E)
    obj = scenario.object
    return ControlCycle(robot, scenario.virtual_object, ob, scenario.controller,
                        scenario.run.control_dt, ObjectGeometry(obj.R_EG, obj.p_EG_E),
                        rendered=scenario.run.rendered, passivity=scenario.passivity)


@njit(cache=True)
def run_loop(IP, FP, PS, OP, OS, FTP, FTS, noise, EP, ES, qpos, qvel, qfrc_bias, ctrl,
             site_xpos, site_xmat, xipos, xfrc, sensordata, warn, vel6, W, O, RI, CO, Pv, Sv,
             log, cols, every, k0, k1):
    """Control periods k0..k1-1 of the closed loop; returns (k_done, reason code)."""
    # no reference counting in the loop (odv.robot.ccall.borrowed)
    (IP, FP, PS, OP, OS, FTP, FTS, noise, EP, ES, qpos, qvel, qfrc_bias, ctrl, site_xpos,
     site_xmat, xipos, xfrc, sensordata, warn, vel6, W, O, RI, CO, Pv, Sv, log, cols) = borrowed(
        (IP, FP, PS, OP, OS, FTP, FTS, noise, EP, ES, qpos, qvel, qfrc_bias, ctrl, site_xpos,
         site_xmat, xipos, xfrc, sensordata, warn, vel6, W, O, RI, CO, Pv, Sv, log, cols))
    n = IP[SL.I_N]
    qm, qdm = SK.es_blocks(n)[:2]
    for k in range(k0, k1):
        SL.plant_period(IP, FP, PS, OP, OS, FTP, FTS, noise, EP, ES, qpos, qvel, qfrc_bias,
                        ctrl, site_xpos, site_xmat, xipos, xfrc, sensordata, vel6)
        cycle_step(W, O, RI, ES[qm:qm + n], ES[qdm:qdm + n], FTS[SK.FTS_OUT:SK.FTS_OUT + 6])
        deliver(IP, PS, W, CO)
        row, energy = -1, 0.0
        if k % every == 0:
            row, energy = k // every, VK.vim_energy(Pv, Sv)
        code = SL.log_period(IP, FP, PS, OS, FTS, ES, qpos, qvel, site_xpos, site_xmat, warn,
                             W, CO, log, cols, row, energy, vel6[6:])
        if code != 0:
            return k + 1, code
    return k1, 0


@njit(cache=True)
def deliver(IP, PS, W, CO):
    """The cycle's output to the robot, as a driver sends it: the torques, or with the
    robot's own servo (IP[I_SERVO]) the joint position and velocity targets."""
    n = IP[SL.I_N]
    if IP[SL.I_SERVO] != 0:
        qc, qdc, _ = SL.ps_targets(n, IP[SL.I_TAU_DELAY])
        for i in range(n):
            PS[qc + i] = W[CO[8] + i]
            PS[qdc + i] = W[CO[9] + i]
    else:
        tau = SL.ps_blocks(n)[0]
        for i in range(n):
            PS[tau + i] = W[CO[7] + i]


def _cycle_offsets(cycle: ControlCycle) -> np.ndarray:
    """Where log_period finds the cycle's signals in its workspace W: E's reference position,
    the reference rotation, F_Ba_B_hat, the observer's filtered signals and inputs, the VIM's
    G, the passivity observer's stop flag, the controller's torque, its joint position and
    velocity targets."""
    O = cycle.O
    k = cycle.controller
    from odv.control.task_space import _s_blocks, _s_targets

    qc, qdc, _ = _s_targets(k.n, k.r)
    return np.array([O[1] + S_P_REF, O[1] + S_R_REF, O[1] + S_F_BA_B_HAT, O[3] + OK.S_Y,
                     O[3] + OK.S_U, O[5] + VK.S_Y, O[1] + S_PO + PO.PO_S_STOP,
                     O[7] + _s_blocks(k.n, k.r)[0], O[7] + qc, O[7] + qdc], dtype=np.int64)


_A = np.ndarray
_PlantArrays = tuple[_A, _A, _A, _A, _A, _A, _A, _A, _A, _A]


@dataclass
class Run:
    """A prepared closed-loop run: the plant, the reset control cycle, the operator, sensor
    and encoder blocks (whose arrays the compiled plant steps) and the plant's own arrays
    IP, FP, PS of odv.sim.loop (see :func:`prepare`)."""

    scenario: Scenario
    plant: Plant
    cycle: ControlCycle
    operator: Operator
    sensor: ForceTorqueSensor
    encoders: Encoders
    log: RunLog
    result: RunResult
    IP: np.ndarray
    FP: np.ndarray
    PS: np.ndarray
    cols: np.ndarray
    CO: np.ndarray
    scratch: np.ndarray  # H's velocity (6), then 9 floats for log_period

    @property
    def n(self) -> int:
        return int(self.IP[SL.I_N])

    def se(self, name: str) -> np.ndarray:
        """A view of the per-joint signal ``name``: tau (the torque the next period applies;
        with the robot's own servo, the torque it applied last), qm, qdm (the encoders'
        readings and velocity estimate), qt, qdt (the truth), q_cmd, qd_cmd (the targets the
        servo follows)."""
        if name == "qm":
            return self.encoders.q
        if name == "qdm":
            return self.encoders.qd
        if name in ("q_cmd", "qd_cmd"):
            o = SL.ps_targets(self.n, int(self.IP[SL.I_TAU_DELAY]))[name == "qd_cmd"]
            return self.PS[o:o + self.n]
        o = SL.ps_blocks(self.n)[("tau", "qt", "qdt").index(name)]
        return self.PS[o:o + self.n]

    @property
    def F_meas(self) -> np.ndarray:
        """A view of the F/T reading of the last period (^E F_m, N and N m)."""
        return self.sensor.reading

    @property
    def time(self) -> float:
        return float(self.PS[SL.PS_TIME])

    def plant_arrays(self) -> _PlantArrays:
        """The first arguments of odv.sim.loop.plant_period (and run_loop): IP, FP, PS, the
        operator's P and S, the sensor's P, S and noise, the encoders' P and S."""
        op, ft, enc = self.operator, self.sensor, self.encoders
        return self.IP, self.FP, self.PS, op.P, op.S, ft.P, ft.S, ft.noise, enc.P, enc.S

    def plant_period(self) -> None:
        """The plant over one period with the torque se("tau"), then the sensors."""
        d = self.plant.data
        SL.plant_period(*self.plant_arrays(), d.qpos, d.qvel, d.qfrc_bias, d.ctrl, d.site_xpos,
                        d.site_xmat, d.xipos, d.xfrc_applied, d.sensordata, self.scratch)

    def log_period(self, k: int) -> int:
        """Log period k (every ``run.log_every``-th) and check divergence; returns the code."""
        d = self.plant.data
        every = self.scenario.run.log_every
        logged = k % every == 0 and k // every < len(self.log.data)  # a full log: checks only
        row, energy = (k // every, self.cycle.vim.energy()) if logged else (-1, 0.0)
        code = SL.log_period(self.IP, self.FP, self.PS, self.operator.S, self.sensor.S,
                             self.encoders.S, d.qpos, d.qvel, d.site_xpos, d.site_xmat,
                             d.warning.number, self.cycle.W, self.CO, self.log.data, self.cols,
                             row, energy, self.scratch[6:])
        self.log.n = min(k // every + 1, len(self.log.data))
        return int(code)

    def begin_hold(self, k: int, steps: int) -> int:
        """The passivity observer's safe stop after k periods: recorded, and the run goes on
        HOLD_AFTER_STOP s holding (the stop flag no longer ends it), judged on finite state
        and joint speeds only (no reference to track). Returns the run's new length in
        periods (at most ``steps``)."""
        self.result.safe_stop_time = self.time
        self.FP[SL.F_MAX_ERR] = np.inf
        self.CO = self.CO.copy()
        self.CO[6] = -1
        return min(steps, k + int(round(HOLD_AFTER_STOP / self.scenario.run.control_dt)))

    def finish(self, code: int) -> RunResult:
        """The result, with the divergence (code), the warnings and the counters."""
        rp, result = self.scenario.run, self.result
        if code == SAFE_STOP:  # a loop that ends at the stop (run_scenario holds on instead)
            result.safe_stop_time = self.time
        elif code:
            result.diverged = True
            result.divergence_time = self.time
            result.divergence_reason = REASONS[code].format(
                rp.max_joint_speed if code == 2 else rp.max_tracking_error)
        result.warnings = self.plant.warnings()
        cyc = self.cycle
        status = cyc.controller.status()
        result.controller_counters = {
            "nonfinite_count": status.nonfinite_count,
            "saturation_count": status.saturation_count,
            "singular_count": status.singular_count, "limit_count": status.limit_count,
            "bad_samples": cyc.bad_samples}
        result.vim_singular_steps = int(cyc.vim.singular_count)
        result.passivity_energy = cyc.port_energy
        result.passivity_energy_drive = cyc.drive_port_energy
        result.passivity_max_deficit = float(cyc.S[S_PO + PO.PO_S_DEFICIT_MAX])
        t_detect = float(cyc.S[S_PO + PO.PO_S_DETECT_T])
        result.passivity_detection_time = t_detect if t_detect > 0.0 else None
        t_episode = float(cyc.S[S_PO + PO.PO_S_EPISODE_T])
        result.passivity_episode_time = (t_episode if cyc.passivity_stopped and t_episode > 0.0
                                         else None)
        return result


def prepare(scenario: Scenario) -> Run:
    """The plant at its initial configuration with the operator, the sensors and the control
    cycle reset on the first F/T reading, the noise of the run drawn, and the plant's arrays
    of the compiled loop."""
    rp = scenario.run
    dt = rp.control_dt
    plant = make_plant(scenario)
    n = plant.n
    operator = Operator(scenario.operator, rp.physics_dt)
    plant.set_operator(operator)  # reset to the grip pose (H, the object's heading)
    sensor = ForceTorqueSensor(scenario.sensor, dt)
    encoders = Encoders(scenario.encoders, dt, n)
    q0 = plant.data.qpos[plant._qadr].copy()
    encoders.reset(q0)
    plant.hold_still()  # the run starts with the object held still (the reading at rest)
    cycle = make_cycle(scenario)
    cycle.reset(q0, sensor.step(plant.sensor_wrench_E()))
    sensor.reset()
    steps, every = rp.n_steps, rp.log_every
    sensor.draw_noise(steps // scenario.sensor.period_steps + 2)
    log = RunLog((steps + every - 1) // every, n)
    m, d = plant.model, plant.data
    IP = np.zeros(SL.I_QADR + 3 * n, dtype=np.int64)
    IP[: SL.I_N] = [function_address(f) for f in STEPPING] + [m._address, d._address]
    IP[SL.I_N] = n
    IP[SL.I_IE], IP[SL.I_IB], IP[SL.I_IH] = plant._site["E"], plant._site["B"], plant._site["H"]
    IP[SL.I_BODY] = plant._body_obj
    IP[SL.I_SENS_F], IP[SL.I_SENS_N] = plant._sens_f, plant._sens_n
    IP[SL.I_SUBSTEPS] = rp.substeps
    IP[SL.I_OPERATOR] = 1
    IP[SL.I_TIMER] = variable_address(TIMER)
    IP[SL.I_QADR:SL.I_QADR + n] = plant._qadr
    IP[SL.I_QADR + n:SL.I_QADR + 2 * n] = plant._dadr
    IP[SL.I_QADR + 2 * n:SL.I_QADR + 3 * n] = plant._act
    FP = np.zeros(SL.fp_servo(n)[-1])
    FP[SL.F_H] = rp.physics_dt
    FP[SL.F_MAX_QD], FP[SL.F_MAX_ERR] = rp.max_joint_speed, rp.max_tracking_error
    FP[SL.F_R_EB:SL.F_R_EB + 9] = np.asarray(scenario.object.R_EB).ravel()
    R_OB, p_OB = plant.pose_OB()
    p_OH = plant.pose_OH()[1]
    FP[SL.F_P_BH_B:SL.F_P_BH_B + 3] = R_OB.T @ (p_OH - p_OB)
    FP[SL.F_R_BH:SL.F_R_BH + 9] = (R_OB.T @ plant.pose_OH()[0]).ravel()
    tb = scenario.testbed
    IP[SL.I_TAU_DELAY] = tb.torque_delay_steps
    FP[SL.F_ACT_ALPHA] = 1.0 - np.exp(-2.0 * np.pi * tb.actuator_bandwidth_hz * rp.physics_dt) \
        if tb.actuator_bandwidth_hz > 0.0 else 0.0
    tau = SL.ps_blocks(n)[0]
    applied, line, size = SL.ps_drive(n, tb.torque_delay_steps)
    qc = SL.ps_targets(n, tb.torque_delay_steps)[0]
    PS = np.zeros(SL.ps_targets(n, tb.torque_delay_steps)[-1])
    PS[qc:qc + n] = q0  # the servo's first target: hold still
    if cycle.interface == "position":
        _servo_arrays(scenario, plant, IP, FP)
    PS[SL.PS_TIME] = d.time
    PS[SL.PS_PHI] = plant.phi_E
    # the first period: the controller's own gravity compensation (also what the drive and
    # its delay line hold at the start)
    PS[tau:tau + n] = cycle.robot.evaluate(q0).c
    PS[applied:applied + n] = PS[tau:tau + n]
    PS[line:size] = np.tile(PS[tau:tau + n], tb.torque_delay_steps + 1)
    cols = np.array([log.index[c] for c in _LOG_COLS], dtype=np.int64)
    result = RunResult(scenario, log, rendered=_rendered_components(cycle, R_OB))
    return Run(scenario, plant, cycle, operator, sensor, encoders, log, result,
               IP, FP, PS, cols, _cycle_offsets(cycle), np.zeros(15))


def _servo_arrays(scenario: Scenario, plant: Plant, IP: np.ndarray, FP: np.ndarray) -> None:
    """The robot's own joint position servo on (odv.sim.servo): its gains from the plant's
    joint inertias at the start (with the real object) and the motors' torque limits."""
    import mujoco

    from odv.sim.servo import servo_gains

    n = plant.n
    m, d = plant.model, plant.data
    M = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, M)
    IP[SL.I_SERVO] = 1
    kp, kd, kv, tm, _ = SL.fp_servo(n)
    FP[kp:kp + n], FP[kd:kd + n], FP[kv:kv + n] = servo_gains(scenario.servo,
                                                              np.diag(M)[plant._dadr])
    FP[tm:tm + n] = plant.tau_limit


def _rendered_components(cycle: ControlCycle, R_OB: np.ndarray) -> tuple[str, ...]:
    """The wrench components at B (B's axes) the cycle's projector passes (eq. 27)."""
    from odv.cycle import P_PI

    Pi = cycle.P[P_PI:P_PI + 36].reshape(6, 6)
    T = np.kron(np.eye(2), R_OB)
    diag = np.diag(T.T @ Pi @ T)
    return tuple(c for c, d in zip(("fx", "fy", "fz", "nx", "ny", "nz"), diag, strict=True)
                 if d > 0.5)


def run_scenario(
    scenario: Scenario,
    progress: Callable[[float], None] | None = None,
    faults: tuple = (),
) -> RunResult:
    """Run the closed loop for ``scenario.run.duration``; ``progress(fraction)`` is called
    about a hundred times. With ``faults`` (odv.experiments.faults) or ``[supervisor]
    enabled`` the supervised loop (odv.experiments.supervised_run) runs instead (the same
    kernels, the supervisor in Python between them)."""
    if faults or scenario.supervisor.enabled:
        from odv.experiments.supervised_run import run_supervised

        return run_supervised(scenario, progress, faults)
    t_start = time.perf_counter()
    run = prepare(scenario)
    d, cyc = run.plant.data, run.cycle
    arrays = run.plant_arrays()
    steps, every = scenario.run.n_steps, scenario.run.log_every
    # chunks of at most CHUNK periods: a signal (Ctrl-C) is handled between two
    chunk = min(CHUNK, max(1, steps // 100) if progress is not None else steps)
    k, code = 0, 0
    t_loop = time.perf_counter()
    CO = run.CO
    while k < steps and code == 0:
        k_end = min(steps, k + chunk)
        k, code = run_loop(*arrays, d.qpos, d.qvel, d.qfrc_bias, d.ctrl, d.site_xpos,
                           d.site_xmat, d.xipos, d.xfrc_applied, d.sensordata, d.warning.number,
                           run.scratch, cyc.W, cyc.O, cyc.robot.RI, CO, cyc.vim.P,
                           cyc.vim.S, run.log.data, run.cols, every, k, k_end)
        run.log.n = (k + every - 1) // every
        if code == SAFE_STOP and run.result.safe_stop_time is None:
            steps = run.begin_hold(k, steps)
            CO = run.CO
            code = 0
        if progress is not None and code == 0 and k % chunk == 0:
            progress(k / steps)
    LAST_TIMING.update(setup_s=t_loop - t_start, loop_s=time.perf_counter() - t_loop)
    return run.finish(code)


#: the last ideal-object runs of this process: (scenario, duration, result); a run's metrics,
#: its stability verdict and its figures each need the one of its scenario
_IDEAL_RUNS: list[tuple[Scenario, float | None, IdealResult]] = []
_IDEAL_KEEP = 2


def simulate_ideal(scenario: Scenario, duration: float | None = None) -> IdealResult:
    """The same operator handling the ideal virtual object (true wrench, no robot, no sensor).

    Starts from the same pose as the closed-loop run; the hand model is integrated at the
    physics rate together with the virtual model (odv.sim.loop.ideal_loop, compiled), so the
    operator reacts to the ideal object. The run is deterministic: asked again for the same
    scenario (the same object: a scenario is immutable) and duration, the result of the last
    two calls is returned again, its arrays read-only.
    """
    for sc, d, res in _IDEAL_RUNS:
        if sc is scenario and d == duration:
            return res
    res = _simulate_ideal(scenario, duration)
    for a in (res.t, res.p_OH, res.q_OH, res.phi):
        a.setflags(write=False)
    _IDEAL_RUNS.insert(0, (scenario, duration, res))
    del _IDEAL_RUNS[_IDEAL_KEEP:]
    return res


def _simulate_ideal(scenario: Scenario, duration: float | None) -> IdealResult:
    from odv.virtual.model import VirtualModel

    rp, obj = scenario.run, scenario.object
    plant = make_plant(scenario)
    R_OG0, p_OG0 = plant.pose_OG()
    h = rp.physics_dt
    vim = VirtualModel(dataclasses.replace(scenario.virtual_object, R_OC=R_OG0, p_OC=p_OG0), h)
    vim.reset(R_OG0, p_OG0)
    operator = Operator(scenario.operator, h)
    plant.set_operator(operator)  # reset to the grip pose (H, the object's heading)
    R_GE = np.asarray(obj.R_EG).T
    G = np.concatenate([R_GE @ (np.asarray(obj.p_EH_E) - np.asarray(obj.p_EG_E)),
                        R_GE.ravel()])
    n_ctrl = int(round((duration or rp.duration) / rp.control_dt))
    t, phi = np.zeros(n_ctrl), np.zeros(n_ctrl)
    p_OH, q_OH = np.zeros((n_ctrl, 3)), np.zeros((n_ctrl, 4))
    SL.ideal_loop(vim.P, vim.S, operator.P, operator.S, G, rp.substeps, rp.control_dt,
                  plant.phi_E, t, p_OH, q_OH, phi)
    return IdealResult(t, p_OH, q_OH, phi)

