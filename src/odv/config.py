"""Strict loading of parameter dataclasses from TOML, with ``--set a.b=c`` overrides.

Every parameter block is a frozen dataclass that validates itself in ``__post_init__``. This
module builds such a dataclass tree from a mapping, rejecting unknown keys (naming the nearest
valid one) and prefixing every error with the dotted path of the key and the file it came from.

The dataclasses' type hints are the schema of the files. Before a block is built, every value
is checked against its field's hint (:func:`check_type`): ``float`` takes a number and not
``true``, ``int`` a whole number, ``bool`` only true/false, ``str`` a string,
``tuple[float, float, float]`` a list of three numbers, ``tuple[float, ...]`` a list of
numbers, ``tuple[tuple[float, float, float, float], ...]`` rows of four, a nested dataclass a
table; any list must be a rectangular array of numbers or a list of strings. Ranges, shapes of
``Any`` fields and rules between fields stay in ``__post_init__`` (:mod:`odv.validation`).

How to add a key: add a field with its type hint and default to the section's dataclass
(``scenario.py`` for ``[run]``, ``[robot]``, ``[object]``; the block's own ``...Params``
otherwise); check its range in ``__post_init__`` with :mod:`odv.validation` (a key that
costs time or memory checks a :data:`odv.validation.LIMITS` entry); add a bad value of it to
``tests/test_cli_corpus.py``. The file and ``--set`` then accept it with every check above.
"""

from __future__ import annotations

import dataclasses
import difflib
import os
import stat
import tempfile
import tomllib
import types
import typing
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, TypeVar

from odv.errors import ParameterError

T = TypeVar("T")

#: a parameter file larger than this is not a parameter file
MAX_FILE_BYTES = 1_000_000
#: deeper nesting than this is no array a block takes (a 3x3 matrix is 2 deep)
MAX_DEPTH = 4


def load_toml(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read a parameter file: a regular file (not a directory or a FIFO, which would block),
    at most :data:`MAX_FILE_BYTES`, UTF-8 text, valid TOML. Anything else is a
    :class:`ParameterError` naming the file."""
    p = Path(path)
    name = str(p)
    try:
        st = p.stat()
    except FileNotFoundError:
        raise ParameterError(name, "no such file") from None
    except OSError as exc:
        raise ParameterError(name, f"cannot be read: {exc.strerror}") from None
    if not stat.S_ISREG(st.st_mode):
        kind = "a directory" if stat.S_ISDIR(st.st_mode) else "not a regular file"
        raise ParameterError(name, f"must be a TOML file, is {kind}")
    if st.st_size > MAX_FILE_BYTES:
        raise ParameterError(name, f"must be at most {MAX_FILE_BYTES} bytes (a parameter "
                             "file, not data)", f"{st.st_size} bytes")
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise ParameterError(name, f"cannot be read: {exc.strerror}") from None
    return loads_toml(raw, name)


def loads_toml(raw: bytes, name: str) -> dict[str, Any]:
    """Parse TOML bytes (UTF-8, no NUL byte) as :func:`load_toml` does."""
    if b"\x00" in raw:
        raise ParameterError(name, "must be a TOML text file, is binary (has NUL bytes)")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ParameterError(name, f"must be UTF-8 text (byte {raw[exc.start]:#04x} at "
                             f"offset {exc.start} is not)") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ParameterError(name, f"invalid TOML: {exc}") from None
    except RecursionError:
        raise ParameterError(name, f"invalid TOML: arrays nested deeper than {MAX_DEPTH} "
                             "levels") from None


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
        if sub:
            kwargs[name] = from_mapping(sub, value, _join(prefix, name))
        else:
            check_type(_join(prefix, name), value, hints.get(name, Any))
            kwargs[name] = value
    try:
        return cls(**kwargs)
    except ParameterError as err:
        raise err.within(prefix or None) from None


def check_type(key: str, value: Any, hint: Any) -> None:
    """Refuse ``value`` (from a file or ``--set``) that does not have the type ``hint``."""
    if isinstance(value, list):
        _check_array(key, value)
    problem = _mismatch(value, hint)
    if problem:
        raise ParameterError(key, problem, value)


def _mismatch(value: Any, hint: Any) -> str | None:
    """What is wrong with ``value`` for ``hint`` (None: nothing, or not checkable here)."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        options = [a for a in args if a is not type(None)]
        problems = [_mismatch(value, a) for a in options]
        return None if any(p is None for p in problems) else problems[0]
    if hint is bool:
        return None if isinstance(value, bool) else "must be true or false"
    if hint is float:
        return None if _is_number(value) else "must be a number"
    if hint is int:
        ok = _is_number(value) and float(value).is_integer()
        return None if ok else "must be an integer"
    if hint is str:
        return None if isinstance(value, str) else "must be a string"
    if origin is tuple:
        if not isinstance(value, list):
            return "must be a list"
        if len(args) == 2 and args[1] is Ellipsis:
            inner = [_mismatch(v, args[0]) for v in value]
        elif len(value) != len(args):
            return f"must have {len(args)} entries, has {len(value)}"
        else:
            inner = [_mismatch(v, a) for v, a in zip(value, args, strict=True)]
        bad = [(i, p) for i, p in enumerate(inner) if p]
        return f"entry {bad[0][0]}: {bad[0][1]}" if bad else None
    return None  # Any, ArrayLike, ...: checked by the block


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _check_array(key: str, value: list) -> None:
    """A list is a rectangular array of numbers (at most MAX_DEPTH deep) or of strings."""
    shape: list[int] = []
    level: list[Any] = [value]
    for depth in range(MAX_DEPTH + 1):
        lists = [isinstance(v, list) for v in level]
        if not any(lists):
            break
        if depth == MAX_DEPTH:
            raise ParameterError(key, f"must be an array at most {MAX_DEPTH} deep", value)
        if not all(lists) or len({len(v) for v in level}) > 1:
            raise ParameterError(key, "must be a rectangular array (rows of equal length, "
                                 "numbers in every row)", value)
        shape.append(len(level[0]))
        level = [x for v in level for x in v]
    kinds = {"string" if isinstance(v, str) else "number" if _is_number(v)
             else "true/false" if isinstance(v, bool) else "table" for v in level}
    if len(kinds) > 1 or "table" in kinds or (kinds == {"string"} and len(shape) > 1):
        raise ParameterError(key, "must be an array of numbers", value)


def apply_overrides(data: dict[str, Any], assignments: Sequence[str]) -> dict[str, Any]:
    """Apply ``a.b=value`` assignments (value parsed as TOML, else taken as a string)."""
    out = _deepcopy(data)
    for item in assignments:
        key, sep, text = item.partition("=")
        key = key.strip()
        parts = key.split(".")
        if not sep or not key or not all(parts):
            raise ParameterError("--set", "must look like key=value", item)
        try:
            value = tomllib.loads(f"v = {text}")["v"]
        except tomllib.TOMLDecodeError:
            value = text.strip()
        except RecursionError:
            raise ParameterError(f"--set {key}", f"nested deeper than {MAX_DEPTH} levels",
                                 text) from None
        node = out
        for part in parts[:-1]:
            child = node.setdefault(part, {})
            if not isinstance(child, dict):
                raise ParameterError(f"--set {key}", f"'{part}' is not a table", child)
            node = child
        node[parts[-1]] = value
    return out


def write_atomic(path: str | os.PathLike[str], text: str | bytes) -> None:
    """Write a file so that a failure never leaves it truncated (temp file + rename), with
    the permissions of a newly created file (0666 less the umask)."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    mode = "wb" if isinstance(text, bytes) else "w"
    fd, tmp = tempfile.mkstemp(dir=p.parent, prefix=f".{p.name}.", suffix=".tmp")
    try:
        os.fchmod(fd, 0o666 & ~umask())
        with os.fdopen(fd, mode) as fh:
            fh.write(text)
        os.replace(tmp, p)
    except BaseException as exc:
        Path(tmp).unlink(missing_ok=True)
        if isinstance(exc, OSError) and exc.filename is None:
            exc.filename = str(p)  # a full disk: the write names no file
        raise


def umask() -> int:
    """The process's umask (read by setting it and setting it back)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def to_mapping(obj: Any) -> dict[str, Any]:
    """The inverse of :func:`from_mapping`: a dataclass tree as plain TOML values (arrays as
    nested lists, ``None`` left out: its default)."""
    out: dict[str, Any] = {}
    for f in dataclasses.fields(obj):
        if f.init:
            value = _plain(getattr(obj, f.name))
            if value is not None:
                out[f.name] = value
    return out


def dumps_toml(data: Mapping[str, Any]) -> str:
    """TOML text of a mapping (what :func:`loads_toml` reads back)."""
    import tomli_w

    return tomli_w.dumps(data, multiline_strings=False)


def _plain(value: Any) -> Any:
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return to_mapping(value)
    if hasattr(value, "tolist"):  # numpy arrays and scalars
        return _plain(value.tolist())
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    return value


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
