"""Checks used by the parameter dataclasses; each raises :class:`ParameterError` naming the rule.

Resource limits (:data:`LIMITS`) bound what a value costs in time or memory: a run's logged
periods, MuJoCo substeps per control period, a sensor delay line, a grid's size. Each has the
reason in its message; ``--limit NAME=VALUE`` raises one for a command (:func:`raised_limits`).
A new key that costs time or memory adds an entry with :func:`limit` and checks it with
:func:`within_limit`.
"""

from __future__ import annotations

import contextlib
import re
import sys
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, replace
from typing import cast

import numpy as np
from numpy.typing import ArrayLike

from odv.errors import ParameterError


def finite_array(key: str, value: object, shape: tuple[int, ...] | None = None) -> np.ndarray:
    """``value`` as a read-only float array, finite, of the given shape."""
    if _has_bool(value):
        raise ParameterError(key, "must be numeric (true/false is not a number)", value)
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise ParameterError(key, "must be numeric", value) from None
    if shape is not None and arr.shape != shape:
        raise ParameterError(key, f"must have shape {shape}, has shape {arr.shape}", value)
    if not np.all(np.isfinite(arr)):
        raise ParameterError(key, "must be finite", value)
    arr.setflags(write=False)
    return arr


def _has_bool(value: object, limit: int = 100_000) -> bool:
    """Whether a (nested) list holds a boolean; iterative, so deep nesting cannot recurse."""
    stack, seen = [value], 0
    while stack and seen < limit:
        v = stack.pop()
        seen += 1
        if isinstance(v, bool | np.bool_):
            return True
        if isinstance(v, np.ndarray):
            if v.dtype == bool:
                return True
        elif isinstance(v, list | tuple):
            stack.extend(v)
    return False


def finite(key: str, value: object) -> float:
    if isinstance(value, bool | np.bool_):  # true is not 1.0 kg
        raise ParameterError(key, "must be a number", value)
    try:
        x = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ParameterError(key, "must be a number", value) from None
    if not np.isfinite(x):
        raise ParameterError(key, "must be finite", value)
    return x


def positive(key: str, value: object, unit: str = "") -> float:
    x = finite(key, value)
    if x <= 0.0:
        raise ParameterError(key, f"must be > 0{' ' + unit if unit else ''}", value)
    if x < sys.float_info.min:  # subnormal: flushed to 0 inside the control cycle (odv.fpmode)
        raise ParameterError(key, f"must be > 0{' ' + unit if unit else ''} and a normal "
                             f"number (>= {sys.float_info.min:.3g}: a subnormal one is 0 in "
                             "the control cycle)", value)
    return x


def at_most(key: str, value: object, limit: float, unit: str = "") -> None:
    """Refuse absurd magnitudes: every entry of ``value`` within +-``limit``."""
    arr = np.abs(np.asarray(value, dtype=float))
    if arr.size and float(arr.max()) > limit:
        raise ParameterError(key, f"must be within +-{limit:g}{' ' + unit if unit else ''}",
                             value)


def in_range(key: str, value: object, low: float, high: float, unit: str = "") -> float:
    """A finite number in [low, high] (magnitudes outside are mistakes that overflow)."""
    x = finite(key, value)
    if not low <= x <= high:
        raise ParameterError(key, f"must be in [{low:g}, {high:g}]{' ' + unit if unit else ''}",
                             value)
    return x


def nonnegative(key: str, value: object, unit: str = "") -> float:
    x = finite(key, value)
    if x < 0.0:
        raise ParameterError(key, f"must be >= 0{' ' + unit if unit else ''}", value)
    return x


def integer(key: str, value: object, minimum: int | None = None) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        if not (isinstance(value, float) and value.is_integer()):
            raise ParameterError(key, "must be an integer", value)
    n = int(value)
    if minimum is not None and n < minimum:
        raise ParameterError(key, f"must be >= {minimum}", value)
    return n


#: a DNS label (RFC 1123, with the underscore some networks use): 1-63 characters
_LABEL = re.compile(r"[A-Za-z0-9_](?:[A-Za-z0-9_-]{0,61}[A-Za-z0-9_])?")


def host(key: str, value: object) -> str:
    """A network host: an IPv4 or IPv6 address, or a DNS name (at most 253 characters, dot-
    separated labels of 1-63 letters, digits, hyphens and underscores); not a URL, not a
    host:port (a name the resolver cannot even encode was a traceback)."""
    import ipaddress

    if isinstance(value, str):
        try:
            ipaddress.ip_address(value)
            return value
        except ValueError:
            pass
        name = value[:-1] if value.endswith(".") else value
        if 0 < len(name) <= 253 and all(_LABEL.fullmatch(lb) for lb in name.split(".")):
            return value
    raise ParameterError(key, "must be an IP address or a host name (letters, digits and "
                         "hyphens, labels of at most 63 characters; no scheme, no port)",
                         value)


def one_of(key: str, value: object, choices: Iterable[str]) -> str:
    choices = tuple(choices)
    if value not in choices:
        raise ParameterError(key, f"must be one of {', '.join(choices)}", value)
    return str(value)


def symmetric(key: str, value: object, tol: float = 1e-9) -> np.ndarray:
    M = (finite_array(key, value, (3, 3)) if np.ndim(cast(ArrayLike, value)) == 2
         else _diag(key, value))
    if not np.allclose(M, M.T, atol=tol * max(1.0, float(np.abs(M).max()))):
        raise ParameterError(key, "must be symmetric", value)
    return M


def spd(key: str, value: object) -> np.ndarray:
    """A symmetric positive-definite 3x3 matrix (a diagonal may be given as 3 numbers)."""
    M = symmetric(key, value)
    smallest = np.linalg.eigvalsh(M).min()
    if smallest <= 0.0:
        raise ParameterError(key, "must be positive definite", value)
    if smallest < sys.float_info.min:  # as positive(): 0 in the cycle
        raise ParameterError(key, f"must be positive definite with normal numbers (its "
                             f"principal values >= {sys.float_info.min:.3g}: a subnormal one "
                             "is 0 in the control cycle)", value)
    return M


def psd(key: str, value: object) -> np.ndarray:
    """A symmetric positive semi-definite 3x3 matrix (a diagonal may be given as 3 numbers)."""
    M = symmetric(key, value)
    if np.linalg.eigvalsh(M).min() < -1e-12 * max(1.0, float(np.abs(M).max())):
        raise ParameterError(key, "must be positive semi-definite", value)
    return M


def inertia(key: str, value: object) -> np.ndarray:
    """A physical inertia tensor: SPD and its principal moments obey the triangle inequality."""
    M = spd(key, value)
    a, b, c = np.linalg.eigvalsh(M)
    if a + b < c * (1.0 - 1e-9):
        raise ParameterError(
            key, "principal moments must satisfy the triangle inequality (I1 + I2 >= I3)", value
        )
    return M


#: the lightest body odv integrates or compensates (kg) and its smallest principal moment of
#: inertia (kg m^2): a milligram, and a 1 mg sphere of 3 mm (1e-12); lighter ones are typos
#: that overflow the virtual model's first step (F / m) or vanish in the observer's terms
MIN_BODY_MASS = 1e-6
MIN_BODY_MOMENT = 1e-12


def body_mass(key: str, value: object) -> float:
    """A body's mass (kg): > 0, and at least MIN_BODY_MASS."""
    x = positive(key, value, "kg")
    if x < MIN_BODY_MASS:
        raise ParameterError(key, f"must be >= {MIN_BODY_MASS:g} kg (a milligram)", value)
    return x


def moments_at_least(key: str, M: np.ndarray, value: object,
                     low: float = MIN_BODY_MOMENT) -> None:
    """Every principal moment of the inertia ``M`` at least ``low`` (kg m^2)."""
    if float(np.linalg.eigvalsh(M)[0]) < low:
        raise ParameterError(key, f"principal moments must be >= {low:g} kg m^2", value)


def _diag(key: str, value: object) -> np.ndarray:
    v = finite_array(key, value, (3,))
    M = np.diag(v)
    M.setflags(write=False)
    return M


@dataclass(frozen=True)
class Limit:
    """A resource limit: ``name`` (what ``--limit`` sets), the largest ``value`` allowed,
    its ``unit`` and the ``reason`` printed with it."""

    name: str
    value: float
    unit: str
    reason: str


#: every resource limit by name; extend with :func:`limit`
LIMITS: dict[str, Limit] = {}


def limit(name: str, value: float, unit: str, reason: str) -> Limit:
    """Register (or return the registered) resource limit ``name``."""
    return LIMITS.setdefault(name, Limit(name, float(value), unit, reason))


limit("log_rows", 2_000_000, "logged periods", "the log is held in memory, about 0.8 kB a "
      "period: set run.log_every to log fewer")
limit("substeps", 1000, "physics steps per control period", "each control period waits for "
      "all of them: a smaller physics_dt is rarely more accurate")
limit("physics_steps", 2e9, "physics steps", "about 10 us each: hours of computing")
limit("delay_samples", 10_000, "samples", "a delay line of that many readings")
limit("one_dof_delay", 500, "samples", "the sampled loop's order grows with the delay "
      "(polynomial roots of that degree)")
limit("identify_periods", 100, "excitation periods", "4 s of simulation each")
limit("grid_points", 1_000_000, "grid points", "every point is a root-finding problem")
limit("sweep_values", 10_000, "values of one parameter", "each is checked against the "
      "scenario before any run, about 4 ms each")
limit("sweep_points", 1_000_000, "points", "each is a simulation run, and the points to run "
      "are listed in memory before the first starts")


def within_limit(name: str, amount: float, key: str, value: object, what: str = "",
                 reason: str | None = None) -> None:
    """Refuse ``amount`` above limit ``name``, naming ``key``, the reason and the flag.

    ``reason`` replaces the limit's own where its remedy does not apply (a command that has
    no such setting)."""
    lim = LIMITS[name]
    if amount > lim.value:
        counted = f"{what} {amount:.6g}" if what else f"{amount:.6g}"
        raise ParameterError(
            key, f"{counted.strip()} {lim.unit} is above the limit of {lim.value:.6g} "
            f"({lim.reason if reason is None else reason}; --limit {name}=N raises it)", value)


@contextlib.contextmanager
def raised_limits(assignments: Sequence[str]) -> Iterator[None]:
    """``--limit NAME=VALUE`` for the duration of a command; restores the limits after."""
    saved = dict(LIMITS)
    try:
        for item in assignments:
            name, sep, text = item.partition("=")
            if not sep or name not in LIMITS:
                names = ", ".join(sorted(LIMITS))
                raise ParameterError("--limit", f"must be NAME=VALUE with NAME one of {names}",
                                     item)
            try:
                value = float(text)
            except ValueError:
                raise ParameterError(f"--limit {name}", "must be a number", text) from None
            if not value > 0 or value != value or value == float("inf"):
                raise ParameterError(f"--limit {name}", "must be a finite number > 0", text)
            LIMITS[name] = replace(LIMITS[name], value=value)
        yield
    finally:
        LIMITS.clear()
        LIMITS.update(saved)
