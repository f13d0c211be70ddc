"""Identification of the object held by a simulated arm (docs/identification.md, section 6).

The robot (any arm: the scenario's ``[robot] model``) runs the excitation of
:mod:`.excitation` in MuJoCo with nobody touching the object; the scenario's F/T sensor model
(noise, bias, quantisation, delay) and encoders give what a real robot would log: t, ^E F_m
measured and q measured. :func:`identify_from_joint_log` turns the log into the object's
parameters and the sensor's bias, with E's motion from the robot's model. The report checks
the limits on the *true* simulated motion (joint ranges, 0.25 m/s at every point of the
object, E and the joints, torque limits) and compares the estimate with the plant's true
object.

The robot tracks the excitation with a joint-space computed-torque law (eq. T1) on the robot's
nominal model (:class:`odv.robot.model.RobotModel`: M, c and the joint friction of its MJCF
file) holding a *guessed* payload (default: a static guess from the sensor at rest, since the
object is what is being identified); the feedback is stiff enough that the payload's error only
costs millimetres of tracking, and the identification uses the measured motion, not the
reference, so tracking errors do not bias it.

Needs MuJoCo (through :mod:`odv.sim`).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from odv import validation as v
from odv.errors import ParameterError
from odv.identification.excitation import (
    DEFAULT_N_PERIODS,
    DEFAULT_PERIOD_S,
    ISO_REDUCED_SPEED,
    FourierExcitation,
    default_excitation_params,
    design_envelope,
)
from odv.identification.least_squares import (
    IdentificationParams,
    IdentifiedObject,
    identify_from_joint_log,
)
from odv.identification.motion import GRAVITY_O, motion
from odv.identification.parameters import R_EB_FRAMES_MD, InertialParameters

if TYPE_CHECKING:
    from odv.robot.model import RobotModel
    from odv.sim.plant import Plant

Array = NDArray[np.float64]


PAYLOAD_GUESSES = ("static", "none", "given")


class PayloadGuess(NamedTuple):
    """The tracking model's payload: mass (kg), centre of mass P from E in E (m), principal
    moments about P in E's axes (kg m^2)."""

    mass: float
    p_EP_E: tuple[float, float, float]
    inertia_E: tuple[float, float, float]


NO_PAYLOAD = PayloadGuess(0.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))


@dataclass(frozen=True)
class IdentificationRunParams:
    """Settings of the simulated identification run (SI units).

    ``n_periods``: periods of the excitation to run (None: the design's 5, 20 s);
    ``hold_s``: rest at q0 before the excitation (held by the tracking law with the payload
    ``"none"``, or ``"given"``; the sensor is read, not logged); ``settle_s``: rest at q0
    logged after it; ``bandwidth_hz``, ``zeta``: the joint tracking loop's natural frequency
    and damping (eq. T1); ``payload``: the tracking model's guess of the object:
    ``"static"`` (default: mass and centre of mass across gravity from the sensor's mean
    reading during the hold, eq. T2, a point mass), ``"none"`` or ``"given"``
    (``payload_mass``, ``payload_p_EP_E``, ``payload_inertia``: principal moments about the
    centre of mass in E's axes); ``speed_limit`` (m/s) for every point of the object, E and
    the joints; ``envelope_E``: the object's points (in E) whose speed is limited (None: the
    excitation design's, :func:`odv.identification.excitation.design_envelope`);
    ``weight_half_width``: the envelope also includes a cube of this half-width (m) around the
    object's true centre of mass (the weight).
    """

    n_periods: int | None = None
    hold_s: float = 0.2
    settle_s: float = 0.2
    bandwidth_hz: float = 10.0
    zeta: float = 1.0
    payload: str = "static"
    payload_mass: float = 0.0
    payload_p_EP_E: tuple[float, float, float] = (0.0, 0.0, 0.0)
    payload_inertia: tuple[float, float, float] = (0.0, 0.0, 0.0)
    speed_limit: float = ISO_REDUCED_SPEED
    envelope_E: tuple[tuple[float, float, float], ...] | None = None
    weight_half_width: float = 0.05

    def __post_init__(self) -> None:
        if self.n_periods is not None:
            object.__setattr__(self, "n_periods", v.integer("n_periods", self.n_periods, 1))
        v.nonnegative("settle_s", self.settle_s, "s")
        v.nonnegative("hold_s", self.hold_s, "s")
        v.one_of("payload", self.payload, PAYLOAD_GUESSES)
        v.positive("bandwidth_hz", self.bandwidth_hz, "Hz")
        v.positive("zeta", self.zeta)
        v.nonnegative("payload_mass", self.payload_mass, "kg")
        p = v.finite_array("payload_p_EP_E", self.payload_p_EP_E, (3,))
        object.__setattr__(self, "payload_p_EP_E", tuple(float(x) for x in p))
        inertia = v.finite_array("payload_inertia", self.payload_inertia, (3,))
        if np.any(inertia < 0.0):
            raise ParameterError("payload_inertia", "every moment must be >= 0 kg m^2",
                                 self.payload_inertia)
        object.__setattr__(self, "payload_inertia", tuple(float(x) for x in inertia))
        v.positive("speed_limit", self.speed_limit, "m/s")
        if self.envelope_E is not None:
            env = v.finite_array("envelope_E", self.envelope_E)
            if env.ndim != 2 or env.shape[1] != 3 or env.shape[0] < 1:
                raise ParameterError("envelope_E", "must be a list of points [x, y, z] (m)",
                                     env.shape)
            object.__setattr__(self, "envelope_E", tuple(tuple(float(x) for x in r)
                                                         for r in env))
        v.nonnegative("weight_half_width", self.weight_half_width, "m")

    def check_size(self, run) -> None:  # noqa: ANN001 (odv.experiments.scenario.RunParams)
        """Refuse a run whose log or physics steps exceed the resource limits at the scenario's
        ``run.control_dt`` and ``run.physics_dt`` (before any work)."""
        periods = DEFAULT_N_PERIODS if self.n_periods is None else self.n_periods
        seconds = periods * DEFAULT_PERIOD_S + self.settle_s
        v.within_limit("log_rows", round(seconds / run.control_dt), "n_periods",
                       self.n_periods, "(n_periods x 4 s + settle_s) / control_dt =",
                       reason="every control period of the excitation is held in memory: "
                       "fewer --periods or a longer run.control_dt")
        v.within_limit("physics_steps", (self.hold_s + seconds) / run.physics_dt, "hold_s",
                       self.hold_s, "(hold_s + n_periods x 4 s + settle_s) / physics_dt =")

    def given_payload(self) -> PayloadGuess:
        if self.payload != "given":
            return NO_PAYLOAD
        return PayloadGuess(self.payload_mass, self.payload_p_EP_E, self.payload_inertia)


class JointTracker:
    """Computed-torque joint tracking on the robot's nominal model, eq. T1:

        tau = M_hat(q) (qdd_ref + K_d (qd_ref - qd) + K_p (q_ref - q)) + c_hat(q, qd) + f_hat(qd)

    K_p = w_n^2, K_d = 2 zeta w_n (per joint, in acceleration units); M_hat and c_hat
    (Coriolis, centrifugal and gravity) are the robot model's (odv.robot.model.RobotModel, from
    its MJCF file) with the payload guess on the body that carries E; f_hat is the file's
    viscous and Coulomb friction (the sign smoothed over 0.01 rad/s). The guess's error
    appears as a disturbance the feedback rejects. The tracker owns ``robot`` (it sets the
    object's inertial).
    """

    def __init__(self, robot: RobotModel, params: IdentificationRunParams, dt: float,
                 payload: PayloadGuess | None = None) -> None:
        self.robot = robot
        self.params = params
        self.dt = v.positive("dt", dt, "s")
        self._body = robot.model.body(robot.body_id).name
        self.payload = NO_PAYLOAD
        self.set_payload(params.given_payload() if payload is None else payload)
        wn = 2.0 * math.pi * params.bandwidth_hz
        self._kp = wn * wn
        self._kd = 2.0 * params.zeta * wn

    def set_payload(self, payload: PayloadGuess) -> None:
        p, inertia = (v.finite_array(k, x, (3,)) for k, x in (("p_EP_E", payload.p_EP_E),
                                                               ("inertia_E", payload.inertia_E)))
        self.payload = PayloadGuess(float(payload.mass), (float(p[0]), float(p[1]), float(p[2])),
                                    (float(inertia[0]), float(inertia[1]), float(inertia[2])))
        self.robot.set_object_inertial(self._body, self.payload.mass, self.payload.p_EP_E,
                                       np.diag(self.payload.inertia_E))

    def step(self, q: Array, qd: Array, q_ref: Array, qd_ref: Array, qdd_ref: Array) -> Array:
        r = self.robot
        st = r.evaluate(q, qd)
        # eq. T1
        acc = self._kp * (q_ref - q)
        acc += self._kd * (qd_ref - qd)
        acc += qdd_ref
        tau = st.M @ acc
        tau += st.c
        tau += r.viscous * qd + r.coulomb * np.tanh(qd / 0.01)
        return tau


@dataclass
class ExcitationLog:
    """What the simulated identification run logged, at the control rate (N samples, n joints).

    Measured: ``F_m_E_meas`` (N, 6), ``q_meas`` (N, n). Truth: ``q``, ``qd`` (N, n), ``F_m_E``
    (N, 6), ``tau_cmd`` and ``tau_applied`` (N, n, after MuJoCo's clipping), ``q_ref`` (N, n).
    ``sensor_delay_steps``: control periods between a wrench and its measurement.
    """

    t: Array
    F_m_E_meas: Array
    q_meas: Array
    q: Array
    qd: Array
    F_m_E: Array
    tau_cmd: Array
    tau_applied: Array
    q_ref: Array
    sensor_delay_steps: int
    warnings: dict[str, int] = field(default_factory=dict)
    payload_guess: PayloadGuess = NO_PAYLOAD


def true_object(plant) -> InertialParameters:  # noqa: ANN001 (Plant; MuJoCo-typed)
    """The object the plant simulates, read back from MuJoCo (the object body's frame is E):
    mass, centre of mass ``body_ipos`` and inertia diag(body_inertia) in the principal axes
    ``body_iquat``, moved to E's origin by the parallel-axis theorem (eq. P1)."""
    from odv.spatial import R_from_quat

    m = plant.model
    b = plant._body_obj
    mass = float(m.body_mass[b])
    c = np.array(m.body_ipos[b], dtype=float)
    R = R_from_quat(np.array(m.body_iquat[b], dtype=float))
    I_B_E = R @ np.diag(m.body_inertia[b]) @ R.T
    return InertialParameters(mass, c, I_B_E + mass * (c @ c * np.eye(3) - np.outer(c, c)))


def scenario_robot(scenario) -> RobotModel:  # noqa: ANN001 (odv.experiments.scenario.Scenario)
    """The nominal model of the scenario's ``[robot]`` (a new instance)."""
    from odv.robot.model import RobotModel

    rb = scenario.robot
    return RobotModel(rb.model, rb.joints, rb.site)


def excitation_for(robot: RobotModel, q0: Array,
                   params: IdentificationRunParams) -> FourierExcitation:
    """The robot's default excitation design started at q0, with ``n_periods``."""
    return FourierExcitation(default_excitation_params(robot, q0, params.n_periods))


def run_excitation(
    scenario,  # noqa: ANN001 (odv.experiments.scenario.Scenario)
    params: IdentificationRunParams | None = None,
    progress: Callable[[float], None] | None = None,
) -> tuple[ExcitationLog, FourierExcitation, Plant]:
    """Run the excitation on the scenario's plant (its robot, ``[object]``, sensor and
    encoders, no operator). Returns the log, the trajectory and the plant (for its true
    object)."""
    from odv.experiments.runner import make_plant
    from odv.sim.sensors import Encoders, ForceTorqueSensor

    params = params or IdentificationRunParams()
    rp = scenario.run
    params.check_size(rp)
    dt = rp.control_dt
    plant = make_plant(scenario)
    robot = scenario_robot(scenario)
    if robot.n != plant.n:
        raise ParameterError("robot", "the scenario's joints differ from the plant's",
                             robot.joint_names)
    q0 = np.array(plant.q0, dtype=float)
    traj = excitation_for(robot, q0, params)
    plant.set_operator(None)
    plant.set_operator_wrench(np.zeros(6))
    sensor = ForceTorqueSensor(scenario.sensor, dt)
    encoders = Encoders(scenario.encoders, dt, robot.n)
    encoders.reset(q0)
    tracker = JointTracker(robot, params, dt)
    g_E = robot.evaluate(q0).R_OE.T @ GRAVITY_O
    # hold the measured start (the tracking law without the guess) and read the sensor; its
    # mean gives the static payload guess (eq. T2). The torque of each period is the one
    # computed at the end of the previous period, so the first period of the excitation
    # still applies the hold's last torque.
    zeros = np.zeros(robot.n)
    q_hold = encoders.quantise(q0)
    tau = tracker.step(q_hold, zeros, q_hold, zeros, zeros)
    F_rest = np.zeros(6)
    n_hold = int(round(params.hold_s / dt))
    for _ in range(n_hold):
        plant.set_torque(tau)
        plant.step(rp.substeps)
        F_rest += sensor.step(plant.sensor_wrench_E())
        q_m, qd_m = encoders.step(plant.q)
        tau = tracker.step(q_m, qd_m, q_hold, zeros, zeros)
    if params.payload == "static":
        tracker.set_payload(static_payload_guess(F_rest / n_hold, g_E) if n_hold
                            else NO_PAYLOAD)
    t0 = plant.time
    n = int(round((traj.duration + params.settle_s) / dt))
    nj = robot.n
    log = ExcitationLog(
        t=np.zeros(n), F_m_E_meas=np.zeros((n, 6)), q_meas=np.zeros((n, nj)),
        q=np.zeros((n, nj)), qd=np.zeros((n, nj)), F_m_E=np.zeros((n, 6)),
        tau_cmd=np.zeros((n, nj)), tau_applied=np.zeros((n, nj)), q_ref=np.zeros((n, nj)),
        sensor_delay_steps=scenario.sensor.delay_samples * scenario.sensor.period_steps,
    )
    every = max(1, n // 50)
    for k in range(n):
        plant.set_torque(tau)
        plant.step(rp.substeps)
        t = plant.time - t0
        F_true = plant.sensor_wrench_E()
        F_meas = sensor.step(F_true)
        q_m, qd_m = encoders.step(plant.q)
        q_now, qd_now, _ = traj(t)
        # the torque acts over the coming period: feed forward its mid-period acceleration
        qdd_ff = traj(t + 0.5 * dt)[2]
        tau = tracker.step(q_m, qd_m, q_now, qd_now, qdd_ff)
        log.t[k] = t
        log.F_m_E_meas[k] = F_meas
        log.q_meas[k] = q_m
        log.q[k] = plant.q
        log.qd[k] = plant.qd
        log.F_m_E[k] = F_true
        log.tau_cmd[k] = tau
        log.tau_applied[k] = plant.tau_applied
        log.q_ref[k] = q_now
        if not plant.state_is_finite():
            raise ParameterError("identification", "simulation diverged during the excitation",
                                 t)
        if progress is not None and (k + 1) % every == 0:
            progress((k + 1) / n)
    log.warnings = plant.warnings()
    log.payload_guess = tracker.payload
    return log, traj, plant


def static_payload_guess(F_m_E_rest: ArrayLike,
                         g_E: ArrayLike = (0.0, 0.0, -9.81)) -> PayloadGuess:
    """Mass and centre of mass across gravity from the sensor at rest, eq. T2 (R1-R2 with
    a = w = dw = 0): f = -m g_E, n = c x f. With u = -g_E / |g_E| (up, in E): m = f.u / |g|,
    c_perp = (u x n) / (f.u), the component of c along gravity being invisible at rest; the
    bias is ignored (it is what the identification estimates), so this is only a guess for the
    tracking model: a point mass (zero inertia)."""
    F = np.asarray(F_m_E_rest, dtype=float)
    g = np.asarray(g_E, dtype=float)
    u = -g / np.linalg.norm(g)
    fu = float(F[:3] @ u)
    if fu <= 0.0:
        return NO_PAYLOAD
    c = np.cross(u, F[3:]) / fu
    return PayloadGuess(fu / float(np.linalg.norm(g)), (float(c[0]), float(c[1]), float(c[2])),
                        (0.0, 0.0, 0.0))


@dataclass(frozen=True)
class IdentificationReport:
    """Information and safety of the simulated run, and errors against the plant's object."""

    duration_s: float
    n_samples: int
    condition_number: float
    rank: int
    identifiable_names: tuple[str, ...]
    sigma_F_hat: tuple[float, ...]
    limits: dict
    tracking: dict
    errors: dict | None
    estimate: dict
    truth: dict | None
    mujoco_warnings: int

    @property
    def within_limits(self) -> bool:
        return all(bool(x["ok"]) for x in self.limits.values())

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["within_limits"] = self.within_limits
        return d


def _object_summary(p: InertialParameters, R_EB: Array) -> dict:
    return {
        "mass_kg": float(p.mass),
        "p_EB_E_m": p.p_EB_E.tolist(),
        "I_zz_about_com_kgm2": float(p.inertia_B_E[2, 2]),
        "inertia_B_kgm2": p.inertia_B(R_EB).tolist(),
    }


def _finite_or_none(x: Array) -> list[float | None]:
    return [float(a) if np.isfinite(a) else None for a in x]


def limits_of(robot: RobotModel, log: ExcitationLog, truth: InertialParameters,
              params: IdentificationRunParams, tau_limit: Array) -> dict:
    """Joint ranges, point speeds (true motion: the joints, E, the object's envelope and a
    cube around its true centre of mass) and torques of a run."""
    mo = motion(robot, log.q, log.qd, np.zeros_like(log.q))
    c = truth.p_EB_E
    w = params.weight_half_width
    env = design_envelope(robot) if params.envelope_E is None else params.envelope_E
    pts = np.array(list(env) + [(c[0] + sx * w, c[1] + sy * w, c[2] + sz * w)
                                for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    sp_obj = mo.point_speeds(pts)
    vmax = float(max(sp_obj.max(), mo.joint_speeds().max()))
    margin = np.minimum(log.q - robot.q_min, robot.q_max - log.q).min(axis=0)
    tmax = np.abs(log.tau_cmd).max(axis=0)
    sat = int(np.any(np.abs(log.tau_cmd) > tau_limit, axis=1).sum())
    return {
        "joints": {"q_min_rad": log.q.min(axis=0).tolist(),
                   "q_max_rad": log.q.max(axis=0).tolist(),
                   "limit_min_rad": _finite_or_none(robot.q_min),
                   "limit_max_rad": _finite_or_none(robot.q_max),
                   "margin_rad": _finite_or_none(margin), "ok": bool(np.all(margin > 0.0))},
        "speed": {"max_point_speed_m_s": vmax, "max_object_speed_m_s": float(sp_obj.max()),
                  "limit_m_s": params.speed_limit, "ok": vmax <= params.speed_limit},
        "torque": {"peak_abs_Nm": tmax.tolist(), "limit_Nm": np.asarray(tau_limit).tolist(),
                   "saturated_steps": sat, "ok": sat == 0},
    }


def identification_errors(est: InertialParameters, truth: InertialParameters) -> dict:
    """Mass (relative), centre of mass (m; 3-D and in E's X-Y plane), inertia about Z_E through
    the COM (relative; the vertical on the SCARA)."""
    dc = est.p_EB_E - truth.p_EB_E
    Izz_t = float(truth.inertia_B_E[2, 2])
    return {
        "mass_rel": float(est.mass / truth.mass - 1.0),
        "com_m": float(np.linalg.norm(dc)),
        "com_planar_m": float(np.hypot(dc[0], dc[1])),
        "com_E_m": dc.tolist(),
        "I_zz_rel": float(est.inertia_B_E[2, 2] / Izz_t - 1.0),
    }


def aligned_log(log: ExcitationLog) -> tuple[Array, Array, Array]:
    """(t, F_m_E, q) with the wrench re-timed to the joint samples (eq. A1):

        F_k = (F_meas[k + d] + F_meas[k + d + 1]) / 2

    d = the sensor's delay in control periods (a fixed, known property of the interface).
    The half-sample average: the torque is held over each control period, so the
    acceleration jumps at every sample; the wrench read at t_k is the one at the end of the
    period just ended (the left limit), the next reading is close to the right limit, and the
    central second difference of q (what the zero-phase filter differentiates) sees their
    mean. Without it the torque ripple of the tracking loop leaks into the fit as a
    half-sample misalignment (measured: COM error 3.9 mm instead of 1.4 mm on the rod).
    """
    d = log.sensor_delay_steps
    n = log.t.size
    if n < d + 3:
        raise ParameterError("log", "too short for the sensor delay", n)
    F = 0.5 * (log.F_m_E_meas[d : n - 1] + log.F_m_E_meas[d + 1 : n])
    m = F.shape[0]
    return log.t[:m], F, log.q_meas[:m]


@dataclass
class SimulatedIdentification:
    """Result of :func:`identify_in_simulation`; ``R_EB``: B's axes in E the observer's
    parameters are written with (the scenario's ``[observer] R_EB``)."""

    identified: IdentifiedObject
    report: IdentificationReport
    log: ExcitationLog
    truth: InertialParameters
    R_EB: Array = field(default_factory=lambda: np.array(R_EB_FRAMES_MD))


def identify_in_simulation(
    scenario,  # noqa: ANN001 (odv.experiments.scenario.Scenario)
    params: IdentificationRunParams | None = None,
    progress: Callable[[float], None] | None = None,
) -> SimulatedIdentification:
    """Run the excitation in MuJoCo and identify the object from the measured log.

    The log is aligned by :func:`aligned_log` before the fit. Velocities and accelerations
    come from the zero-phase filter of the measured joint angles (the encoders'
    backward-difference velocity lags half a sample, so it is not used); E's motion from
    the scenario's robot model.
    """
    params = params or IdentificationRunParams()
    log, traj, plant = run_excitation(scenario, params, progress)
    robot = scenario_robot(scenario)
    t, F, q = aligned_log(log)
    noise = np.asarray(scenario.sensor.noise_std, dtype=float)
    ip = IdentificationParams(sigma_F=tuple(noise)) if np.all(noise > 0) else None
    ident = identify_from_joint_log(robot, t, F, q, None, params=ip)
    truth = true_object(plant)
    R = np.array(scenario.observer.R_EB, dtype=float)
    err_q = log.q - log.q_ref
    guess = log.payload_guess
    report = IdentificationReport(
        duration_s=float(traj.duration),
        n_samples=ident.n_samples,
        condition_number=float(ident.condition_number),
        rank=int(ident.rank),
        identifiable_names=ident.identifiable_names,
        sigma_F_hat=tuple(float(x) for x in ident.sigma_F_hat),
        limits=limits_of(robot, log, truth, params, plant.tau_limit),
        tracking={"payload_guess": {"mass_kg": guess.mass, "p_EP_E_m": list(guess.p_EP_E),
                                    "inertia_E_kgm2": list(guess.inertia_E)},
                  "max_abs_joint_error_rad": np.abs(err_q).max(axis=0).tolist(),
                  "rms_joint_error_rad": np.sqrt(np.mean(err_q**2, axis=0)).tolist()},
        errors=identification_errors(ident.parameters, truth),
        estimate={**_object_summary(ident.parameters, R),
                  "bias_E": ident.bias_E.tolist(),
                  "std_error": {nm: ident.std_error_of(nm) for nm in ident.identifiable_names}},
        truth={**_object_summary(truth, R), "bias_E": list(scenario.sensor.bias)},
        mujoco_warnings=int(sum(log.warnings.values())),
    )
    return SimulatedIdentification(ident, report, log, truth, R)


def observer_overrides(identified: IdentifiedObject, section: str = "observer",
                       R_EB: ArrayLike = R_EB_FRAMES_MD) -> list[str]:
    """``--set`` assignments putting the identified object into a scenario's ``[section]``
    (for :func:`odv.experiments.scenario.load_scenario`), with B's axes ``R_EB``."""
    out = []
    for key, value in identified.observer_params(R_EB).items():
        out.append(f"{section}.{key}={_toml(value)}")
    return out


def observer_overrides_from_toml(path: str, section: str = "observer") -> list[str]:
    """The same assignments read from a file written by ``odv identify``."""
    from odv.config import load_toml

    data = load_toml(path)
    if section not in data or not isinstance(data[section], dict):
        raise ParameterError(section, "no such table in the identified-object file", path)
    return [f"{section}.{k}={_toml(val)}" for k, val in data[section].items()]


def _toml(value: object) -> str:
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_toml(x) for x in value) + "]"
    if isinstance(value, str):
        return f'"{value}"'
    return repr(float(value))  # type: ignore[arg-type]
