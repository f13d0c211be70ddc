"""A scenario is one run: a tree of frozen parameter dataclasses loaded from TOML.

Every block's parameters are a section of the file (``[virtual_object]``, ``[observer]``,
``[controller]``, ``[controller.robot]``, ``[sensor]``, ``[encoders]``, ``[operator]``);
``[run]`` holds the rates, the duration and the initial configuration. Unknown keys are
rejected with the nearest valid key, every error names its dotted key and the file.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from odv import validation as val
from odv.config import apply_overrides, from_mapping, load_toml
from odv.control.model_following import ControllerParams
from odv.errors import ParameterError
from odv.estimation.observer import ObserverParams
from odv.safety.supervisor import SupervisorParams
from odv.sim.operator import OperatorParams
from odv.sim.sensors import EncoderParams, ForceTorqueSensorParams
from odv.virtual.params import VirtualObjectParams

PLANAR_MASKS = ("paper", "none")


@dataclass(frozen=True)
class RunParams:
    """Rates, duration, start and divergence limits of a run (SI units).

    ``control_dt`` is the controller's period (the paper's 2 ms) and must be a whole number
    of ``physics_dt``. ``planar_mask = "paper"`` keeps only the components of the estimate a
    planar robot can render, ^B f_y, ^B f_z, ^B n_x (eq. 27); ``"none"`` passes all six.
    A run is declared diverged (and stopped, not crashed) when the state is not finite, a
    joint speed exceeds ``max_joint_speed`` or E's tracking error exceeds ``max_tracking_error``.
    ``log_every``: log one control period in N (1 = every period; long soak runs use more).
    """

    duration: float = 10.0
    control_dt: float = 0.002
    physics_dt: float = 0.0005
    integrator: str = "implicitfast"
    q0: Any = (0.0, 1.2, 0.9)
    planar_mask: str = "paper"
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
        q0 = val.finite_array("q0", self.q0, (3,))
        s(self, "q0", tuple(float(x) for x in q0))
        val.one_of("planar_mask", self.planar_mask, PLANAR_MASKS)
        s(self, "max_joint_speed", val.positive("max_joint_speed", self.max_joint_speed, "rad/s"))
        s(self, "max_tracking_error",
          val.positive("max_tracking_error", self.max_tracking_error, "m"))
        s(self, "log_every", val.integer("log_every", self.log_every, 1))

    @property
    def substeps(self) -> int:
        return int(round(self.control_dt / self.physics_dt))

    @property
    def n_steps(self) -> int:
        return int(round(self.duration / self.control_dt))


@dataclass(frozen=True)
class ObjectParams:
    """The real object in the simulator (the truth), independent of what the observer assumes.

    Empty (the default) keeps the packaged model's rod (Table III). ``mass`` (kg), ``p_EB_E``
    (m, centre of gravity from E in E) and ``inertia_B`` (kg m^2 about B in B's axes, 3 or
    3x3) must then be given together; B's axes are those of docs/frames.md.
    """

    mass: float | None = None
    p_EB_E: Any = None
    inertia_B: Any = None

    def __post_init__(self) -> None:
        given = [x is not None for x in (self.mass, self.p_EB_E, self.inertia_B)]
        if any(given) and not all(given):
            raise ParameterError("mass", "mass, p_EB_E and inertia_B must be given together",
                                 self.mass)
        if all(given):
            object.__setattr__(self, "mass", val.positive("mass", self.mass, "kg"))
            object.__setattr__(self, "p_EB_E", val.finite_array("p_EB_E", self.p_EB_E, (3,)))
            object.__setattr__(self, "inertia_B", val.inertia("inertia_B", self.inertia_B))

    @property
    def is_default(self) -> bool:
        return self.mass is None


@dataclass(frozen=True)
class Scenario:
    """The whole run. ``name`` and ``description`` are for reports."""

    name: str = "custom"
    description: str = ""
    run: RunParams = field(default_factory=RunParams)
    virtual_object: VirtualObjectParams = field(default_factory=VirtualObjectParams)
    observer: ObserverParams = field(default_factory=ObserverParams)
    controller: ControllerParams = field(default_factory=ControllerParams)
    sensor: ForceTorqueSensorParams = field(default_factory=ForceTorqueSensorParams)
    encoders: EncoderParams = field(default_factory=EncoderParams)
    operator: OperatorParams = field(default_factory=OperatorParams)
    object: ObjectParams = field(default_factory=ObjectParams)
    #: off unless ``[supervisor] enabled = true``: the paper's runs are unsupervised
    supervisor: SupervisorParams = field(default_factory=lambda: SupervisorParams(enabled=False))

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ParameterError("name", "must be a non-empty string", self.name)
        sp = self.supervisor
        if sp.enabled and tuple(sp.ft_range) != tuple(self.sensor.range):
            raise ParameterError(
                "supervisor.ft_range", "must equal sensor.range when the supervisor is enabled "
                f"(it checks that sensor's saturation; sensor.range = {list(self.sensor.range)})",
                list(sp.ft_range))

    def replace(self, **sections: Any) -> Scenario:
        """A copy with whole sections replaced (``scenario.replace(observer=...)``)."""
        return dataclasses.replace(self, **sections)


def builtin_scenarios() -> list[str]:
    """Names of the scenario files shipped with odv (``E1``, ``E2``, ...)."""
    folder = resources.files("odv.experiments") / "scenarios"
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))


def scenario_path(name_or_path: str) -> Path:
    """A file path, or the path of a built-in scenario given by its name (``E1``)."""
    p = Path(name_or_path)
    if p.suffix == ".toml" and p.exists():
        return p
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
    if overrides:
        data = apply_overrides(data, overrides)
    try:
        return from_mapping(Scenario, data)
    except ParameterError as err:
        raise err.within(source=str(name_or_path) if not overrides else
                         f"{name_or_path} (with --set)") from None
