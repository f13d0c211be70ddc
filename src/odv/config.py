"""Strict loading of parameter dataclasses from TOML, with ``--set a.b=c`` overrides.

Every parameter block is a frozen dataclass that validates itself in ``__post_init__``. This
module builds such a dataclass tree from a mapping, rejecting unknown keys (naming the nearest
valid one) and prefixing every error with the dotted path of the key and the file it came from.
"""

from __future__ import annotations

import dataclasses
import difflib
import os
import tempfile
import tomllib
import typing
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, TypeVar

from odv.errors import ParameterError

T = TypeVar("T")


def load_toml(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read a TOML file; a missing file or a syntax error is a :class:`ParameterError`."""
    p = Path(path)
    try:
        with p.open("rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise ParameterError(str(p), "no such file") from None
    except tomllib.TOMLDecodeError as exc:
        raise ParameterError(str(p), f"invalid TOML: {exc}") from None


def from_mapping(cls: type[T], data: Mapping[str, Any], prefix: str = "") -> T:
    """Build dataclass ``cls`` from ``data``; nested dataclass fields take nested tables."""
    if not isinstance(data, Mapping):
        raise ParameterError(prefix or cls.__name__, "must be a table", data)
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}  # type: ignore[arg-type]
    for key in data:
        if key not in fields:
            near = difflib.get_close_matches(key, fields, n=1)
            hint = f"; did you mean '{near[0]}'?" if near else ""
            raise ParameterError(_join(prefix, key), f"unknown key{hint}")
    kwargs: dict[str, Any] = {}
    for name, value in data.items():
        sub = _dataclass_type(hints.get(name))
        kwargs[name] = from_mapping(sub, value, _join(prefix, name)) if sub else value
    try:
        return cls(**kwargs)
    except ParameterError as err:
        raise err.within(prefix or None) from None


def apply_overrides(data: dict[str, Any], assignments: Sequence[str]) -> dict[str, Any]:
    """Apply ``a.b=value`` assignments (value parsed as TOML, else taken as a string)."""
    out = _deepcopy(data)
    for item in assignments:
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ParameterError("--set", "must look like key=value", item)
        try:
            value = tomllib.loads(f"v = {text}")["v"]
        except tomllib.TOMLDecodeError:
            value = text.strip()
        node = out
        parts = key.split(".")
        for part in parts[:-1]:
            child = node.setdefault(part, {})
            if not isinstance(child, dict):
                raise ParameterError(f"--set {key}", f"'{part}' is not a table", child)
            node = child
        node[parts[-1]] = value
    return out


def write_atomic(path: str | os.PathLike[str], text: str | bytes) -> None:
    """Write a file so that a failure never leaves it truncated (temp file + rename)."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    mode = "wb" if isinstance(text, bytes) else "w"
    fd, tmp = tempfile.mkstemp(dir=p.parent, prefix=f".{p.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, mode) as fh:
            fh.write(text)
        os.replace(tmp, p)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _dataclass_type(hint: Any) -> type | None:
    if dataclasses.is_dataclass(hint) and isinstance(hint, type):
        return hint
    return None


def _join(prefix: str, key: str) -> str:
    return f"{prefix}.{key}" if prefix else key


def _deepcopy(data: Any) -> Any:
    if isinstance(data, dict):
        return {k: _deepcopy(v) for k, v in data.items()}
    if isinstance(data, list):
        return [_deepcopy(v) for v in data]
    return data
