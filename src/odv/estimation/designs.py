"""scipy's filter designs, kept on disk: computed once, read at every later start.

Importing ``scipy.signal`` costs 0.5-1 s of a start (it imports ``scipy.stats`` and rewrites
its functions' docstrings), and a run needs it only to sample its observer's few filters, the
same ones at every start. :func:`cached` returns a stored design, or computes it (with scipy)
and stores it in ``designs.json`` beside numba's cache of odv's kernels (odv's
``__pycache__``, or ``NUMBA_CACHE_DIR``); the newest 1000 are kept. A design is stored under
its exact inputs and scipy's version, as the shortest decimals that read back the same
doubles: a stored design is bit for bit what scipy returned. The file carries the SHA-256 of
its designs: a file that cannot be read or does not match it (cut short, a changed digit, a
number that is not finite, an array lost) is a miss for every design, with one warning, and
is rewritten whole at the next store; one that cannot be written (a read-only install) leaves
each process computing its designs.
"""

from __future__ import annotations

import hashlib
import json
import math
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

FILE = "designs.json"
_FORMAT = 2  #: 2: with the designs' SHA-256
_MAX = 1000  #: designs kept (about 250 bytes each)

_table: dict[str, list[list[float]]] | None = None  # this process's copy of the file


def path() -> Path:
    """The file of stored designs."""
    from odv.compiled import cache_dir

    return cache_dir() / FILE


def cached(kind: str, inputs: Sequence[object],
           compute: Callable[[], Sequence[np.ndarray]]) -> tuple[np.ndarray, ...]:
    """The arrays ``compute()`` returns for the design ``kind`` with these ``inputs`` (floats,
    strings, tuples of them: the exact arguments ``compute`` uses), from the file when stored
    there; else computed now and stored. Each array is returned 1-D, as float64."""
    import scipy

    key = json.dumps([kind, scipy.__version__, inputs])
    table = _load()
    if key in table:
        return tuple(np.array(a, dtype=float) for a in table[key])
    from odv.config import write_atomic

    arrays = tuple(np.asarray(a, dtype=float).ravel() for a in compute())
    table = _merged(table)
    table[key] = [a.tolist() for a in arrays]
    for old in list(table)[:-_MAX]:  # a study of many filters: keep the newest
        del table[old]
    try:
        write_atomic(path(), json.dumps({"format": _FORMAT, "sha256": _digest(table),
                                         "designs": table}) + "\n")
    except OSError:
        pass  # a read-only install: computed again in the next process
    return arrays


def _load() -> dict[str, list[list[float]]]:
    global _table
    if _table is None:
        _table = _read(path())
    return _table


def _merged(table: dict[str, list[list[float]]]) -> dict[str, list[list[float]]]:
    """This process's designs with those other processes stored since it read the file (a
    store rewrites the whole file: without them, theirs would be lost), as its copy now."""
    global _table
    _table = {**_read(path(), warn=False), **table}
    return _table


def _read(p: Path, warn: bool = True) -> dict[str, list[list[float]]]:
    try:
        data = p.read_bytes()
    except (FileNotFoundError, NotADirectoryError):  # none yet
        return {}
    except OSError as exc:
        if warn:
            _warn(p, exc)
        return {}
    try:
        doc = json.loads(data)  # bytes that are not UTF-8: a ValueError
        table = doc["designs"]
        if doc["format"] != _FORMAT or not isinstance(table, dict) or not all(
                isinstance(v, list) and v and all(_numbers(a) for a in v)
                for v in table.values()):
            raise ValueError("not a table of designs")
        if doc["sha256"] != _digest(table):
            raise ValueError("the designs do not match their SHA-256")
    except (ValueError, KeyError, TypeError) as exc:
        if warn:
            _warn(p, exc)
        return {}
    return table


def _numbers(a: object) -> bool:
    """Whether ``a`` is a non-empty list of finite numbers (a stored array)."""
    if not isinstance(a, list) or not a:
        return False
    try:
        return all(type(x) in (int, float) and math.isfinite(x) for x in a)
    except OverflowError:  # an integer beyond the doubles
        return False


def _digest(table: dict[str, list[list[float]]]) -> str:
    return hashlib.sha256(json.dumps(table, sort_keys=True).encode()).hexdigest()


_warned: set[Path] = set()


def _warn(p: Path, exc: Exception) -> None:
    """One warning per file and process (the children a run forks inherit the set)."""
    if p in _warned:
        return
    _warned.add(p)
    print(f"warning: odv: filter-design cache {p} unreadable ({type(exc).__name__}: {exc}); "
          "the designs are computed again", file=sys.stderr)


def forget() -> None:
    """Drop this process's copy of the file (it is read again at the next lookup)."""
    global _table
    _table = None
