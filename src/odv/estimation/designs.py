"""scipy's filter designs, kept on disk: computed once, read at every later start.

Importing ``scipy.signal`` costs 0.5-1 s of a start (it imports ``scipy.stats`` and rewrites
its functions' docstrings), and a run needs it only to sample its observer's few filters, the
same ones at every start. :func:`cached` returns a stored design, or computes it (with scipy)
and stores it in ``designs.json`` beside numba's cache of odv's kernels (odv's
``__pycache__``, or ``NUMBA_CACHE_DIR``); the newest 1000 are kept. A design is stored under
its exact inputs and scipy's version, as the shortest decimals that read back the same
doubles: a stored design is bit for bit what scipy returned. A file that cannot be read (cut
short, corrupt) is a miss for every design, with one warning, and is rewritten whole at the
next store; one that cannot be written (a read-only install) leaves each process computing
its designs.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

FILE = "designs.json"
_FORMAT = 1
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
    table[key] = [a.tolist() for a in arrays]
    for old in list(table)[:-_MAX]:  # a study of many filters: keep the newest
        del table[old]
    try:
        write_atomic(path(), json.dumps({"format": _FORMAT, "designs": table}) + "\n")
    except OSError:
        pass  # a read-only install: computed again in the next process
    return arrays


def _load() -> dict[str, list[list[float]]]:
    global _table
    if _table is None:
        _table = _read(path())
    return _table


def _read(p: Path) -> dict[str, list[list[float]]]:
    try:
        text = p.read_text()
    except (FileNotFoundError, NotADirectoryError):  # none yet
        return {}
    except OSError as exc:
        _warn(p, exc)
        return {}
    try:
        doc = json.loads(text)
        table = doc["designs"]
        ok = doc["format"] == _FORMAT and isinstance(table, dict) and all(
            isinstance(v, list) and all(isinstance(a, list) for a in v) for v in table.values())
        if not ok:
            raise ValueError("not a table of designs")
        for arrays in table.values():  # every number a float: no surprise at lookup
            np.array([x for a in arrays for x in a], dtype=float)
    except (ValueError, KeyError, TypeError) as exc:
        _warn(p, exc)
        return {}
    return table


def _warn(p: Path, exc: Exception) -> None:
    print(f"warning: odv: filter-design cache {p} unreadable ({type(exc).__name__}: {exc}); "
          "rebuilt", file=sys.stderr)


def forget() -> None:
    """Drop this process's copy of the file (it is read again at the next lookup)."""
    global _table
    _table = None
