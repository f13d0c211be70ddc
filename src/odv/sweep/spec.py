"""A sweep spec: a base scenario, the scenario keys to vary, the metrics to keep (TOML).

::

    name = "delay_mass"
    scenario = "E1"                    # built-in name, or a file (relative to this spec)
    set = ["run.duration=3.0"]         # fixed overrides, as ``odv simulate --set``
    seed = 0                           # the noise seeds and the random draws derive from it
    samples = 0                        # random draws per grid point (parameters with low/high)
    metrics = ["tracking.position_rms_m", "fidelity.hand_path_nrms"]

    [[parameters]]
    key = "sensor.delay_samples"       # any scenario key
    values = [0, 5, 10]                # a list ...
    unit = "control periods"

    [[parameters]]
    key = "virtual_object.mass"
    start = 0.5                        # ... a grid (spacing "linear" or "log") ...
    stop = 15.0
    num = 6
    spacing = "log"
    unit = "kg"
    scale = ["virtual_object.K_P"]     # keys multiplied by value / base value, with it

    [[parameters]]
    key = "operator.stiffness"
    low = 100.0                        # ... or seeded random draws (uniform or log-uniform)
    high = 1000.0

The points are the Cartesian product of the listed and gridded parameters (the first
parameter varies slowest), times ``samples`` random draws when a parameter has ``low`` and
``high``. Every point is the base scenario loaded by :func:`odv.experiments.scenario.
load_scenario` with ``set`` and the point's overrides; each parameter's values are checked
that way when the spec loads, before any run. The resource limits ``sweep_values`` (values of
one parameter) and ``sweep_points`` bound what that check and the sweep cost
(:mod:`odv.validation`; ``odv sweep --limit`` raises them).
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from odv import validation as val
from odv.config import load_toml
from odv.errors import ParameterError
from odv.experiments.scenario import builtin_scenarios, load_scenario
from odv.sweep.metrics import DEFAULT_METRICS, METRICS, OUTCOME_COLUMNS

SPACINGS = ("linear", "log")
DISTRIBUTIONS = ("uniform", "log-uniform")
#: progress(values checked, values to check) while the spec's values are checked
CheckProgress = Callable[[int, int], None]
_SPEC_KEYS = {"name", "description", "scenario", "set", "seed", "samples", "metrics",
              "parameters", "plot"}
_PARAM_KEYS = {"key", "values", "start", "stop", "num", "spacing", "low", "high",
               "distribution", "unit", "scale"}
_PLOT_KEYS = {"x", "y", "by", "fidelity"}


@dataclass(frozen=True)
class Parameter:
    """One swept scenario key: its grid values, or a random range (``low``, ``high``)."""

    key: str
    values: tuple = ()
    low: float | None = None
    high: float | None = None
    distribution: str = "uniform"
    unit: str = ""
    scale: tuple[str, ...] = ()

    @property
    def is_random(self) -> bool:
        return self.low is not None

    @property
    def kind(self) -> str:
        """The column's type: "int", "float", "str", "bool" or "floats" (a list)."""
        if self.is_random:
            return "float"
        v = self.values[0]
        return {bool: "bool", int: "int", float: "float", str: "str", list: "floats"}[type(v)]

    @property
    def label(self) -> str:
        return f"{self.key} [{self.unit}]" if self.unit else self.key

    def draw(self, rng: np.random.Generator) -> float:
        assert self.low is not None and self.high is not None
        if self.distribution == "log-uniform":
            return float(math.exp(rng.uniform(math.log(self.low), math.log(self.high))))
        return float(rng.uniform(self.low, self.high))


@dataclass(frozen=True)
class Plot:
    """Default axes of ``odv sweep --plot``: x, y, one row per value of ``by``, the fidelity
    metric (empty: the first fidelity metric kept, else the first metric)."""

    x: str = ""
    y: str = ""
    by: str = ""
    fidelity: str = ""


@dataclass(frozen=True)
class Point:
    """One run of the sweep: its index in the spec's order, its values, its seed."""

    index: int
    values: dict[str, Any]
    seed: int

    @property
    def id(self) -> str:
        return point_id(self.values)


@dataclass(frozen=True)
class SweepSpec:
    name: str
    scenario: str  # a built-in name or an absolute path
    parameters: tuple[Parameter, ...]
    metrics: tuple[str, ...] = DEFAULT_METRICS
    set: tuple[str, ...] = ()
    seed: int = 0
    samples: int = 0
    description: str = ""
    plot: Plot = field(default_factory=Plot)
    source: str = ""

    @property
    def keys(self) -> list[str]:
        return [p.key for p in self.parameters]

    @property
    def n_points(self) -> int:
        n = math.prod(len(p.values) for p in self.parameters if not p.is_random)
        return n * (self.samples if any(p.is_random for p in self.parameters) else 1)

    @property
    def needs_ideal(self) -> bool:
        """The fidelity metrics compare with the operator on the ideal object (a second run)."""
        return any(m.startswith("fidelity.") for m in self.metrics)

    @cached_property
    def base(self) -> Any:
        """The base scenario with the spec's ``set``."""
        return load_scenario(self.scenario, list(self.set))

    @property
    def seeds_swept(self) -> bool:
        return "sensor.seed" in self.keys or any(s.split("=")[0].strip() == "sensor.seed"
                                                 for s in self.set)

    def restricted(self, values: dict[str, list], extra_set: list[str]) -> SweepSpec:
        """The same sweep with fewer values of some parameters and more ``set`` (a quick
        version of a shipped study)."""
        params = tuple(dataclasses.replace(p, values=tuple(values[p.key])) if p.key in values
                       else p for p in self.parameters)
        return dataclasses.replace(self, parameters=params, set=(*self.set, *extra_set))

    def parameter(self, key: str) -> Parameter:
        for p in self.parameters:
            if p.key == key:
                return p
        raise ParameterError(key, f"is not a parameter of this sweep ({', '.join(self.keys)})")

    def points(self) -> Iterator[Point]:
        """Every point, in the spec's order (the grid, then the random draws)."""
        grid = [p for p in self.parameters if not p.is_random]
        rand = [p for p in self.parameters if p.is_random]
        rng = np.random.default_rng(self.seed)
        draws = [{p.key: p.draw(rng) for p in rand} for _ in range(self.samples)] if rand \
            else [{}]
        combos = itertools.product(*(p.values for p in grid))
        for i, (combo, draw) in enumerate(itertools.product(combos, draws)):
            values = {p.key: v for p, v in zip(grid, combo, strict=True)} | draw
            values = {k: values[k] for k in self.keys}  # the spec's order
            yield Point(i, values, self.point_seed(values))

    def point_seed(self, values: dict[str, Any]) -> int:
        """The point's noise seed (sensor.seed): the swept or fixed one, else one derived from
        the spec's seed and the point's values (so a point's noise does not depend on which
        other points the sweep has)."""
        if "sensor.seed" in values:
            return int(values["sensor.seed"])
        if self.seeds_swept:  # fixed in ``set``
            return int(self.base.sensor.seed)
        digest = hashlib.sha256(f"{self.seed}:{canonical(values)}".encode()).digest()
        return int.from_bytes(digest[:4], "little") & 0x7FFFFFFF

    def overrides(self, point: Point) -> list[str]:
        """The ``--set`` assignments of a point: the spec's, the values, the scaled keys, the
        seed."""
        sets = list(self.set)
        for p in self.parameters:
            sets += self._assign(p, point.values[p.key])
        if not self.seeds_swept:
            sets.append(f"sensor.seed={point.seed}")
        return sets

    def _assign(self, p: Parameter, value: Any) -> list[str]:
        out = [f"{p.key}={toml_value(value)}"]
        if p.scale:
            base = _base_value(self.base, p.key)
            for key in p.scale:
                scaled = np.asarray(_base_value(self.base, key), dtype=float) * (value / base)
                out.append(f"{key}={toml_value(scaled.tolist())}")
        return out

    def fingerprint(self) -> str:
        """What makes a point's result: the base scenario (its text), the fixed overrides, the
        seed, the parameters' keys and scaled keys, the metrics. A resumed sweep must match."""
        path = Path(self.scenario)
        text = path.read_text() if path.is_file() else self.scenario
        data = {"scenario": text, "set": list(self.set), "seed": self.seed,
                "parameters": [[p.key, p.kind, list(p.scale)] for p in self.parameters],
                "metrics": list(self.metrics)}
        return hashlib.sha256(canonical(data).encode()).hexdigest()[:16]


def canonical(data: Any) -> str:
    return json.dumps(data, sort_keys=True, separators=(",", ":"))


def point_id(values: dict[str, Any]) -> str:
    """A point's identity in the dataset: a hash of its parameter values."""
    return hashlib.sha256(canonical(values).encode()).hexdigest()[:16]


def toml_value(v: Any) -> str:
    """A value as TOML text (what ``--set key=value`` parses)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int | np.integer):
        return str(int(v))
    if isinstance(v, float | np.floating):
        x = float(v)
        return ("nan" if math.isnan(x) else ("inf" if x > 0 else "-inf")) if not \
            math.isfinite(x) else repr(x)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list | tuple):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    raise ParameterError("values", "must be numbers, strings, booleans or lists", v)


def _base_value(scenario: Any, key: str) -> Any:
    """A key's value in the base scenario (for ``scale``)."""
    obj = scenario
    for part in key.split("."):
        if not hasattr(obj, part):
            raise ParameterError(f"scale: {key}", "is not a scenario key")
        obj = getattr(obj, part)
    arr = np.asarray(obj, dtype=float) if not isinstance(obj, str) else None
    if arr is None or arr.size == 0 or not np.all(np.isfinite(arr)):
        raise ParameterError(f"scale: {key}", "must be a numeric scenario key", obj)
    return arr.item() if arr.ndim == 0 else arr


# -- loading -----------------------------------------------------------------------------------


def load_spec(path: str | Path, progress: CheckProgress | None = None) -> SweepSpec:
    """Read and check a sweep spec; every error names the file and the key. ``progress`` is
    told of the values checked against the scenario (a few ms each)."""
    p = Path(path)
    if p.suffix != ".toml" and not p.exists():
        builtin = _builtin_spec(str(path))
        if builtin is not None:
            p = builtin
    data = load_toml(p)
    try:
        return _parse(data, p, progress)
    except ParameterError as err:
        raise err.within(source=err.source or str(path)) from None


def builtin_specs() -> list[str]:
    """Names of the sweep specs shipped with odv."""
    from importlib import resources

    folder = resources.files("odv.sweep") / "specs"
    return sorted(f.name[:-5] for f in folder.iterdir() if f.name.endswith(".toml"))


def _builtin_spec(name: str) -> Path | None:
    from importlib import resources

    f = resources.files("odv.sweep") / "specs" / f"{name}.toml"
    return Path(str(f)) if f.is_file() else None


def _parse(data: dict, path: Path, progress: CheckProgress | None = None) -> SweepSpec:
    _known(data, _SPEC_KEYS, "")
    name = data.get("name", path.stem)
    if not isinstance(name, str) or not name or "/" in name or name.startswith("."):
        raise ParameterError("name", "must be a name (no '/', not starting with '.')", name)
    scenario = data.get("scenario")
    if not isinstance(scenario, str) or not scenario:
        raise ParameterError("scenario", "must name the base scenario (a built-in name: "
                             f"{', '.join(builtin_scenarios())}; or a .toml file)", scenario)
    if scenario not in builtin_scenarios():
        scenario = str((path.parent / scenario).resolve())
    sets = data.get("set", [])
    if not isinstance(sets, list) or not all(isinstance(s, str) and "=" in s for s in sets):
        raise ParameterError("set", "must be a list of \"key=value\" strings", sets)
    seed = _int(data.get("seed", 0), "seed", 0)
    samples = _int(data.get("samples", 0), "samples", 0)
    metrics = data.get("metrics", list(DEFAULT_METRICS))
    if not isinstance(metrics, list) or not metrics:
        raise ParameterError("metrics", "must be a non-empty list of metric names", metrics)
    for m in metrics:
        if m not in METRICS:
            import difflib

            near = difflib.get_close_matches(str(m), METRICS, n=1)
            raise ParameterError("metrics", "unknown metric" + (f"; did you mean '{near[0]}'?"
                                 if near else " (see docs/sweeps.md)"), m)
    if len(set(metrics)) != len(metrics):
        raise ParameterError("metrics", "lists a metric twice", metrics)
    raw = data.get("parameters")
    if not isinstance(raw, list) or not raw:
        raise ParameterError("parameters", "must be one or more [[parameters]] tables", raw)
    params = tuple(_parameter(t, i) for i, t in enumerate(raw))
    keys = [p.key for p in params]
    for k in keys:
        if keys.count(k) > 1:
            raise ParameterError("parameters", "sweeps a key twice", k)
        if k in OUTCOME_COLUMNS or k in metrics:
            raise ParameterError("parameters", "is also a column of the results", k)
    if any(p.is_random for p in params) and samples < 1:
        raise ParameterError("samples", "must be >= 1 when a parameter has low/high", samples)
    if samples and not any(p.is_random for p in params):
        raise ParameterError("samples", "needs a parameter with low/high", samples)
    scaled: dict[str, str] = {}
    for p in params:
        for k in p.scale:
            if k in keys:
                raise ParameterError(f"parameters[{p.key}].scale", "lists a swept key (a key is "
                                     "either swept or scaled)", k)
            if k in scaled:
                raise ParameterError(f"parameters[{p.key}].scale", f"lists a key already "
                                     f"scaled with {scaled[k]}", k)
            scaled[k] = p.key
    description = data.get("description", "")
    if not isinstance(description, str):
        raise ParameterError("description", "must be a string", description)
    plot = _plot(data.get("plot", {}), keys, metrics)
    spec = SweepSpec(name=name, scenario=scenario, parameters=params, metrics=tuple(metrics),
                     set=tuple(sets), seed=seed, samples=samples,
                     description=description, plot=plot, source=str(path))
    val.within_limit("sweep_points", spec.n_points, "parameters", None,
                     "the product of the parameters' values (x samples) =")
    _check_against_scenario(spec, progress)
    return spec


def _parameter(t: Any, i: int) -> Parameter:
    where = f"parameters[{i}]"
    if not isinstance(t, dict):
        raise ParameterError(where, "must be a table", t)
    _known(t, _PARAM_KEYS, where)
    key = t.get("key")
    if not isinstance(key, str) or not key or any(not part for part in key.split(".")):
        raise ParameterError(f"{where}.key", "must be a dotted scenario key", key)
    where = f"parameters[{key}]"
    kinds = [k for k in (("values",), ("start", "stop", "num"), ("low", "high"))
             if any(x in t for x in k)]
    if len(kinds) != 1:
        raise ParameterError(where, "needs exactly one of: values = [...]; start, stop, num; "
                             "low, high")
    unit = t.get("unit", "")
    if not isinstance(unit, str):
        raise ParameterError(f"{where}.unit", "must be a string", unit)
    scale = t.get("scale", [])
    if not isinstance(scale, list) or not all(isinstance(s, str) and s for s in scale):
        raise ParameterError(f"{where}.scale", "must be a list of scenario keys", scale)
    if "low" in t or "high" in t:
        low, high = _num(t.get("low"), f"{where}.low"), _num(t.get("high"), f"{where}.high")
        dist = t.get("distribution", "uniform")
        if dist not in DISTRIBUTIONS:
            raise ParameterError(f"{where}.distribution", f"must be one of "
                                 f"{', '.join(DISTRIBUTIONS)}", dist)
        if not low < high:
            raise ParameterError(f"{where}.high", f"must be > low = {low:g}", high)
        if dist == "log-uniform" and low <= 0:
            raise ParameterError(f"{where}.low", "must be > 0 for a log-uniform draw", low)
        return Parameter(key, low=low, high=high, distribution=dist, unit=unit,
                         scale=tuple(scale))
    if "distribution" in t:
        raise ParameterError(f"{where}.distribution", "only applies with low, high")
    if "values" in t:
        if "spacing" in t:
            raise ParameterError(f"{where}.spacing", "only applies with start, stop, num")
        values = t["values"]
        if not isinstance(values, list) or not values:
            raise ParameterError(f"{where}.values", "must be a non-empty list", values)
        val.within_limit("sweep_values", len(values), f"{where}.values", None,
                         "the list's")
        values = _uniform_kind(values, f"{where}.values")
    else:
        start, stop = _num(t.get("start"), f"{where}.start"), _num(t.get("stop"), f"{where}.stop")
        num = _int(t.get("num"), f"{where}.num", 1)
        val.within_limit("sweep_values", num, f"{where}.num", num)  # before the grid exists
        spacing = t.get("spacing", "linear")
        if spacing not in SPACINGS:
            raise ParameterError(f"{where}.spacing", f"must be one of {', '.join(SPACINGS)}",
                                 spacing)
        if spacing == "log" and (start <= 0 or stop <= 0):
            raise ParameterError(f"{where}.start", "must be > 0 (with stop) for a log grid",
                                 start)
        grid = np.geomspace(start, stop, num) if spacing == "log" else \
            np.linspace(start, stop, num)
        values = [float(x) for x in grid]
    if len({canonical(v) for v in values}) != len(values):
        raise ParameterError(f"{where}.values", "lists a value twice", values)
    if scale and not all(isinstance(v, int | float) and not isinstance(v, bool)
                         for v in values):
        raise ParameterError(f"{where}.scale", "needs numeric values", values)
    return Parameter(key, values=tuple(values), unit=unit, scale=tuple(scale))


def _uniform_kind(values: list, where: str) -> list:
    """All numbers (ints kept ints only if all are), all strings, all booleans or all lists."""
    def kind(v: Any) -> str:
        if isinstance(v, bool):
            return "bool"
        if isinstance(v, int | float):
            return "number"
        if isinstance(v, str):
            return "string"
        if isinstance(v, list):
            return "list"
        return type(v).__name__

    kinds = {kind(v) for v in values}
    if len(kinds) > 1 or not kinds <= {"bool", "number", "string", "list"}:
        raise ParameterError(where, "must all be numbers, all strings, all booleans or all "
                             "lists", values)
    if kinds == {"number"}:
        if not all(math.isfinite(v) for v in values):
            raise ParameterError(where, "must be finite", values)
        if not all(isinstance(v, int) for v in values):
            values = [float(v) for v in values]
        elif not all(abs(v) < 2**63 for v in values):
            raise ParameterError(where, "must fit in 64 bits", values)
    if kinds == {"list"}:
        try:
            arrs = [np.asarray(v, dtype=float) for v in values]
        except (TypeError, ValueError):
            raise ParameterError(where, "lists must hold numbers", values) from None
        if len({a.shape for a in arrs}) != 1 or arrs[0].ndim != 1:
            raise ParameterError(where, "lists must be flat and of one length", values)
        values = [a.tolist() for a in arrs]
    return values


def _plot(t: Any, keys: list[str], metrics: list[str]) -> Plot:
    if not isinstance(t, dict):
        raise ParameterError("plot", "must be a table", t)
    _known(t, _PLOT_KEYS, "plot")
    for k in ("x", "y", "by"):
        if k in t and t[k] not in keys:
            raise ParameterError(f"plot.{k}", f"must be a parameter ({', '.join(keys)})", t[k])
    if "fidelity" in t and t["fidelity"] not in metrics:
        raise ParameterError("plot.fidelity", "must be one of the metrics kept", t["fidelity"])
    return Plot(**{k: str(v) for k, v in t.items()})


def _check_against_scenario(spec: SweepSpec, progress: CheckProgress | None = None) -> None:
    """Load the base scenario with each value of each parameter (random ones: low and high)
    on its own, so a bad key or value fails now with the scenario's own message."""
    try:
        spec.base  # noqa: B018 (loads it)
    except ParameterError as err:
        raise err.within(source=f"{spec.source}: scenario {spec.scenario}") from None
    checks = [(p, v) for p in spec.parameters
              for v in ((p.low, p.high) if p.is_random else p.values)]
    for i, (p, v) in enumerate(checks):
        if progress is not None:
            progress(i, len(checks))
        try:
            load_scenario(spec.scenario, [*spec.set, *spec._assign(p, v)])
        except ParameterError as err:
            raise ParameterError(f"parameters[{p.key}]", f"value {toml_value(v)}: "
                                 f"{err.key}: {err.problem}", source=spec.source) from None
    if progress is not None:
        progress(len(checks), len(checks))


def _known(t: dict, allowed: set[str], where: str) -> None:
    import difflib

    for k in t:
        if k not in allowed:
            near = difflib.get_close_matches(k, sorted(allowed), n=1)
            hint = f"; did you mean '{near[0]}'?" if near else ""
            raise ParameterError(f"{where}.{k}" if where else k, f"unknown key{hint}")


def _num(v: Any, where: str) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise ParameterError(where, "must be a finite number", v)
    return float(v)


def _int(v: Any, where: str, minimum: int) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or v < minimum or v >= 2**31:
        raise ParameterError(where, f"must be an integer >= {minimum}", v)
    return v
