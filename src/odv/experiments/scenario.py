"""A scenario is one run: a tree of frozen parameter dataclasses loaded from TOML.

Every block's parameters are a section of the file (``[robot]``, ``[object]``,
``[virtual_object]``, ``[observer]``, ``[controller]``, ``[sensor]``, ``[encoders]``,
``[operator]``, ``[supervisor]``, ``[testbed]``, ``[servo]``, ``[passivity]``); ``[run]``
holds the rates, the duration and the initial configuration. Unknown keys are
rejected with the nearest valid key, every error names its dotted key and the file.
"""

from __future__ import annotations

import dataclasses
import re
from dataclasses import dataclass, field
from functools import lru_cache
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from odv import validation as val
from odv.config import apply_overrides, from_mapping, load_toml
from odv.control.passivity import PassivityParams
from odv.control.task_space import ControllerParams
from odv.errors import ParameterError
from odv.estimation.observer import ObserverParams
from odv.safety.supervisor import SupervisorParams
from odv.sim.operator import OperatorParams
from odv.sim.sensors import EncoderParams, ForceTorqueSensorParams
from odv.sim.servo import JointServoParams
from odv.sim.testbed import TestbedParams
from odv.virtual.params import VirtualObjectParams

RENDERED = ("robot", "all")
#: a scenario's name: it becomes a directory name, so no separator, no leading dot
NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.+-]{0,63}")


#: a run longer than a day or a physics step shorter than 10 us is a mistake, not a study
MAX_DURATION = 86400.0
MIN_PHYSICS_DT = 1e-5


@dataclass(frozen=True)
class RobotParams:
    """The robot: a packaged model (``scara``, ``panda``, ``ur5e``) or an MJCF file, the
    controlled joints (default: those its motors drive) and the site of the F/T sensor E."""

    model: str = "scara"
    joints: Any = None
    site: str = "E"

    def __post_init__(self) -> None:
        if not isinstance(self.model, str) or not self.model:
            raise ParameterError("model", "must be a model name or an MJCF path", self.model)
        if self.joints is not None:
            if not (isinstance(self.joints, list | tuple) and self.joints
                    and all(isinstance(j, str) for j in self.joints)):
                raise ParameterError("joints", "must be a list of joint names", self.joints)
            object.__setattr__(self, "joints", tuple(self.joints))
        if not isinstance(self.site, str) or not self.site:
            raise ParameterError("site", "must be a site name", self.site)


@dataclass(frozen=True)
class RunParams:
    """Rates, duration, start and divergence limits of a run (SI units).

    ``control_dt`` is the controller's period (the paper's 2 ms) and must be a whole number
    of ``physics_dt``. ``rendered = "robot"`` keeps only the components of the estimate the
    robot can render at E (for the planar SCARA ^B f_y, ^B f_z, ^B n_x: eq. 27); ``"all"``
    passes all six. ``q0``: the initial joint positions (default: the robot model's ``home``
    keyframe).
    A run is declared diverged (and stopped, not crashed) when the state is not finite, a
    joint speed exceeds ``max_joint_speed`` or E's tracking error exceeds ``max_tracking_error``.
    ``log_every``: log one control period in N (1 = every period; long soak runs use more).
    """

    duration: float = 10.0
    control_dt: float = 0.002
    physics_dt: float = 0.0005
    integrator: str = "implicitfast"
    q0: Any = None
    rendered: str = "robot"
    max_joint_speed: float = 20.0  # rad/s
    max_tracking_error: float = 0.15  # m
    log_every: int = 1

    def __post_init__(self) -> None:
        s = object.__setattr__
        s(self, "duration", val.positive("duration", self.duration, "s"))
        s(self, "control_dt", val.positive("control_dt", self.control_dt, "s"))
        s(self, "physics_dt", val.positive("physics_dt", self.physics_dt, "s"))
        ratio = self.control_dt / self.physics_dt
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise ParameterError(
                "control_dt", f"must be a whole multiple of physics_dt = {self.physics_dt} s",
                self.control_dt,
            )
        val.one_of("integrator", self.integrator, ("implicitfast", "implicit", "rk4", "euler"))
        if self.q0 is not None:
            q0 = val.finite_array("q0", self.q0)
            if q0.ndim != 1 or not 1 <= q0.size <= 64:
                raise ParameterError("q0", "must be a list of joint positions (rad)", self.q0)
            s(self, "q0", tuple(float(x) for x in q0))
        val.one_of("rendered", self.rendered, RENDERED)
        s(self, "max_joint_speed", val.positive("max_joint_speed", self.max_joint_speed, "rad/s"))
        s(self, "max_tracking_error",
          val.positive("max_tracking_error", self.max_tracking_error, "m"))
        s(self, "log_every", val.integer("log_every", self.log_every, 1))
        if self.duration > MAX_DURATION:
            raise ParameterError("duration", f"must be <= {MAX_DURATION:g} s", self.duration)
        if self.physics_dt < MIN_PHYSICS_DT:
            raise ParameterError("physics_dt", f"must be >= {MIN_PHYSICS_DT:g} s",
                                 self.physics_dt)
        if self.control_dt > 0.1:
            raise ParameterError("control_dt", "must be <= 0.1 s", self.control_dt)
        if self.n_steps < 1:
            raise ParameterError("duration", f"must be at least one control period "
                                 f"({self.control_dt:g} s)", self.duration)
        val.within_limit("substeps", self.substeps, "physics_dt", self.physics_dt,
                         "control_dt / physics_dt =")
        val.within_limit("physics_steps", self.duration / self.physics_dt, "duration",
                         self.duration, "duration / physics_dt =")
        val.within_limit("log_rows", -(-self.n_steps // self.log_every), "duration",
                         self.duration, "duration / (control_dt x log_every) =")

    @property
    def substeps(self) -> int:
        return int(round(self.control_dt / self.physics_dt))

    @property
    def n_steps(self) -> int:
        return int(round(self.duration / self.control_dt))


@dataclass(frozen=True)
class ObjectParams:
    """The real object in the simulator (the truth, independent of what the observer assumes)
    and where the frames of docs/frames.md sit on it, seen from the sensor E.

    Empty mass (the default) keeps the model file's object (the SCARA's: the rod of Table
    III). ``mass`` (kg), ``p_EB_E`` (m, centre of gravity from E in E) and ``inertia_B``
    (kg m^2 about B in B's axes, 3 or 3x3) must then be given together. ``R_EB``: B's axes
    in E; ``R_EG``, ``p_EG_E``: the virtual object's frame G (= C at the start); ``p_EH_E``:
    the operator's grip H (with G's axes). Defaults: the paper's layout (docs/frames.md).
    """

    mass: float | None = None
    p_EB_E: Any = None
    inertia_B: Any = None
    R_EB: Any = None
    R_EG: Any = None
    p_EG_E: Any = None
    p_EH_E: Any = None

    def __post_init__(self) -> None:
        from odv.experiments import layout as L
        from odv.spatial.rotation import is_rotation

        for key, default in (("R_EB", L.R_EB), ("R_EG", L.R_EG)):
            R = val.finite_array(key, default if getattr(self, key) is None
                                 else getattr(self, key), (3, 3))
            if not is_rotation(R, tol=1e-6):
                raise ParameterError(key, "must be a rotation matrix (orthonormal, det +1)",
                                     getattr(self, key))
            object.__setattr__(self, key, R)
        for key, default in (("p_EG_E", L.p_EG_E), ("p_EH_E", L.p_EH_E)):
            p = val.finite_array(key, default if getattr(self, key) is None
                                 else getattr(self, key), (3,))
            if np.abs(p).max() > 10.0:
                raise ParameterError(key, "must be within 10 m of the sensor", getattr(self, key))
            object.__setattr__(self, key, p)
        given = [x is not None for x in (self.mass, self.p_EB_E, self.inertia_B)]
        if any(given) and not all(given):
            raise ParameterError("mass", "mass, p_EB_E and inertia_B must be given together",
                                 self.mass)
        if all(given):
            object.__setattr__(self, "mass", val.positive("mass", self.mass, "kg"))
            object.__setattr__(self, "p_EB_E", val.finite_array("p_EB_E", self.p_EB_E, (3,)))
            object.__setattr__(self, "inertia_B", val.inertia("inertia_B", self.inertia_B))
            # absurd magnitudes (a typo, 1e308) are refused before MuJoCo is handed them
            for key, limit, unit in (("mass", 1e4, "kg"), ("p_EB_E", 10.0, "m"),
                                     ("inertia_B", 1e4, "kg m^2")):
                val.at_most(key, getattr(self, key), limit, unit)

    @property
    def is_default(self) -> bool:
        return self.mass is None

    @property
    def p_EB(self) -> np.ndarray:
        """B from E in E: the given one, else the paper rod's."""
        from odv.experiments import layout as L

        return L.p_EB_E if self.p_EB_E is None else np.asarray(self.p_EB_E)


@dataclass(frozen=True)
class Scenario:
    """The whole run. ``name`` and ``description`` are for reports."""

    name: str = "custom"
    description: str = ""
    robot: RobotParams = field(default_factory=RobotParams)
    run: RunParams = field(default_factory=RunParams)
    virtual_object: VirtualObjectParams = field(default_factory=VirtualObjectParams)
    observer: ObserverParams = field(default_factory=ObserverParams)
    controller: ControllerParams = field(default_factory=ControllerParams)
    sensor: ForceTorqueSensorParams = field(default_factory=ForceTorqueSensorParams)
    encoders: EncoderParams = field(default_factory=EncoderParams)
    operator: OperatorParams = field(default_factory=OperatorParams)
    object: ObjectParams = field(default_factory=ObjectParams)
    #: fidelity options of the simulated testbed, all off by default (odv.sim.testbed)
    testbed: TestbedParams = field(default_factory=TestbedParams)
    #: the passivity observer and controller at the hand port, off by default
    passivity: PassivityParams = field(default_factory=PassivityParams)
    #: off unless ``[supervisor] enabled = true``: the paper's runs are unsupervised
    supervisor: SupervisorParams = field(default_factory=lambda: SupervisorParams(enabled=False))
    #: the simulated robot's own joint position servo (``[controller] interface = "position"``)
    servo: JointServoParams = field(default_factory=JointServoParams)

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not NAME.fullmatch(self.name):
            raise ParameterError("name", "must be a name (letters, digits, '_', '-', '.', "
                                 "'+', at most 64, no path: it names the output directory)",
                                 self.name)
        self._check_robot()
        self._check_interface()
        sp = self.supervisor
        if sp.enabled and tuple(sp.ft_range) != tuple(self.sensor.range):
            raise ParameterError(
                "supervisor.ft_range", "must equal sensor.range when the supervisor is enabled "
                f"(it checks that sensor's saturation; sensor.range = {list(self.sensor.range)})",
                list(sp.ft_range))

    def _check_interface(self) -> None:
        """The position interface drives the robot's own servo: its rate must suit the physics
        step, and the torque-path options and the supervisor (a torque-level safe stop) do not
        apply to it."""
        if self.controller.interface != "position":
            return
        try:
            self.servo.check_rate(self.run.physics_dt)
        except ParameterError as err:
            raise err.within("servo") from None
        tb = self.testbed
        for key, value in (("torque_delay_steps", tb.torque_delay_steps),
                           ("actuator_bandwidth_hz", tb.actuator_bandwidth_hz)):
            if value:
                raise ParameterError(f"testbed.{key}", 'must be 0 with controller.interface = '
                                     '"position" (it acts on the torque path)', value)
        if self.supervisor.enabled:
            raise ParameterError("supervisor.enabled", 'must be false with '
                                 'controller.interface = "position" (its safe stop commands '
                                 'torques)', True)

    def _check_robot(self) -> None:
        """The robot's file loads, and q0 has one entry per joint, inside its range."""
        rb = self.robot
        try:
            robot = robot_summary(rb)
        except ParameterError as err:
            raise err.within("robot") from None
        for section in ("controller", "sensor", "encoders"):
            try:
                getattr(self, section).check_rate(self.run.control_dt)
            except ParameterError as err:
                raise err.within(section) from None
        try:
            self.supervisor.check_joints(robot.n)
        except ParameterError as err:
            raise err.within("supervisor") from None
        q0 = self.run.q0
        if q0 is None:
            return
        if len(q0) != robot.n:
            raise ParameterError("run.q0", f"must have {robot.n} entries (the joints "
                                 f"{', '.join(robot.joint_names)})", list(q0))
        for i, x in enumerate(q0):
            if not robot.q_min[i] <= x <= robot.q_max[i]:
                raise ParameterError("run.q0", f"joint {robot.joint_names[i]} = {x:g} rad is "
                                     f"outside its range [{robot.q_min[i]:g}, "
                                     f"{robot.q_max[i]:g}]", list(q0))

    def replace(self, **sections: Any) -> Scenario:
        """A copy with whole sections replaced (``scenario.replace(observer=...)``)."""
        return dataclasses.replace(self, **sections)


@dataclass(frozen=True)
class RobotSummary:
    """What a scenario's checks and a run's verdict read of its robot model."""

    n: int
    joint_names: tuple[str, ...]
    q_min: np.ndarray
    q_max: np.ndarray
    tau_max: np.ndarray


def robot_summary(robot: RobotParams) -> RobotSummary:
    """The robot's joints, their ranges and torque limits, from its model: loaded once per
    process for a model file as it is on disk (its modification time and size: a study
    checks and judges hundreds of runs of one robot, and each load compiles the MJCF)."""
    from odv.robot.model import model_path

    try:
        st = Path(model_path(robot.model)).stat()
        stamp: tuple = (st.st_mtime_ns, st.st_size)
    except (OSError, ParameterError):
        stamp = ()  # not a file: RobotModel reports it
    return _robot_summary(robot.model, robot.joints, robot.site, stamp)


@lru_cache(maxsize=32)
def _robot_summary(model: str, joints: tuple[str, ...] | None, site: str, stamp: tuple
                   ) -> RobotSummary:
    from odv.robot.model import RobotModel

    r = RobotModel(model, joints, site)
    out = RobotSummary(r.n, tuple(r.joint_names), np.array(r.q_min, dtype=float),
                       np.array(r.q_max, dtype=float), np.array(r.tau_max, dtype=float))
    for a in (out.q_min, out.q_max, out.tau_max):
        a.setflags(write=False)
    return out


def builtin_scenarios() -> list[str]:
    """Names of the scenario files shipped with odv (``E1``, ``E2``, ...)."""
    folder = resources.files("odv.experiments") / "scenarios"
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))


def scenario_path(name_or_path: str) -> Path:
    """A file path, or the path of a built-in scenario given by its name (``E1``)."""
    if not name_or_path.strip():
        raise ParameterError("scenario", "must be a TOML file or a built-in name "
                             f"({', '.join(builtin_scenarios())})", name_or_path)
    p = Path(name_or_path)
    if p.suffix == ".toml" and (p.exists() or p.is_symlink()):
        return p
    if NAME.fullmatch(name_or_path):
        builtin = resources.files("odv.experiments") / "scenarios" / f"{name_or_path}.toml"
        if builtin.is_file():
            return Path(str(builtin))
    if p.suffix == ".toml":
        raise ParameterError(str(p), "no such file")
    names = ", ".join(builtin_scenarios())
    raise ParameterError(str(name_or_path), f"not a scenario file or a built-in name ({names})")


def load_scenario(name_or_path: str, overrides: list[str] | None = None) -> Scenario:
    """Load a scenario file (or built-in name) and apply ``--set key=value`` overrides."""
    path = scenario_path(name_or_path)
    data = load_toml(path)
    if not data:
        raise ParameterError(str(name_or_path), "is empty (a scenario sets at least its name; "
                             "the built-in E1.toml is an example)")
    if overrides:
        data = apply_overrides(data, overrides)
    try:
        return from_mapping(Scenario, data)
    except ParameterError as err:
        raise err.within(source=str(name_or_path) if not overrides else
                         f"{name_or_path} (with --set)") from None
