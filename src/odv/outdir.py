"""Output directories: checked before any work, complete or visibly incomplete, traceable.

:func:`check_out_dir` refuses, before a command starts working, a directory it could not
write (an empty name, an existing file, a path below a file, a directory it may not create
entries in) or one it must not replace (a directory with other content than odv's outputs).

:func:`staged` has a command write into a hidden sibling ``.NAME.partial-XXXX`` and renames it
to ``NAME`` when everything is written: ``NAME`` is never a mix of two runs, an interrupted
command removes its partial directory, and a killed one leaves it under that visible name.

:func:`provenance` is how the output was made (``provenance.json``): the command line, odv's
version and commit, the versions of Python, NumPy, SciPy, numba and MuJoCo, the date and the
wall time.
"""

from __future__ import annotations

import contextlib
import datetime
import functools
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from importlib import metadata
from pathlib import Path

from odv.config import umask
from odv.errors import ParameterError

__all__ = ["check_out_dir", "staged", "provenance", "PROVENANCE"]

#: written last into every output directory; marks a directory odv may replace
PROVENANCE = "provenance.json"
#: files of odv outputs written before provenance.json existed
_EARLIER_OUTPUTS = ("metrics.json", "report.md", "identification.json", "stability_map.csv",
                    "one_dof.json")


def check_out_dir(path: str | os.PathLike[str] | None, flag: str = "--out") -> Path:
    """``path`` as a directory this command may (re)write; anything else is a
    :class:`ParameterError` naming ``flag``. Creates nothing (a probe entry is made and
    removed in the nearest existing directory)."""
    if path is None or str(path).strip() == "":
        raise ParameterError(flag, "must be a directory path", "" if path is None else path)
    out = Path(path)
    cwd = Path.cwd().resolve()
    if out.resolve() == cwd or out.resolve() in cwd.parents:
        raise ParameterError(flag, "contains the working directory (odv replaces its output "
                             "directory whole)", str(out))
    if out.exists() or out.is_symlink():
        if not out.is_dir():
            raise ParameterError(flag, "exists and is not a directory", str(out))
        if any(out.iterdir()) and not _is_output(out):
            raise ParameterError(flag, f"is a directory with other content than odv's outputs "
                                 f"(no {PROVENANCE}); odv replaces its output directory "
                                 "whole: choose a new or empty one", str(out))
    _check_writable_parent(out, flag)
    return out


def check_out_file(path: str | os.PathLike[str], flag: str) -> Path:
    """``path`` as a file this command may (re)write, its folders made as needed; anything
    else is a :class:`ParameterError` naming ``flag``. Creates nothing."""
    out = Path(path)
    if out.is_dir():
        raise ParameterError(flag, "is a directory (it must name a file)", str(out))
    _check_writable_parent(out, flag)
    return out


def _check_writable_parent(out: Path, flag: str) -> None:
    """The nearest existing folder above ``out`` is a directory this process can write in
    (a probe entry is made and removed)."""
    parent = out.absolute().parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise ParameterError(flag, f"is below {parent}, which is not a directory", str(out))
    try:
        probe = tempfile.mkdtemp(dir=parent, prefix=".odv-probe-")
        os.rmdir(probe)
    except OSError as exc:
        raise ParameterError(flag, f"cannot be written ({parent}: {exc.strerror})",
                             str(out)) from None


def _is_output(out: Path) -> bool:
    return any((out / name).is_file() for name in (PROVENANCE, *_EARLIER_OUTPUTS))


@contextlib.contextmanager
def staged(out: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a hidden partial directory beside ``out``; on success it gets its
    ``provenance.json`` (unless the command wrote one) and replaces ``out``; on any exception
    (an interrupt too) it is removed."""
    from odv.config import write_atomic

    started = time.time()
    out = Path(out)
    out.absolute().parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=out.absolute().parent, prefix=f".{out.name}.partial-"))
    try:
        os.chmod(tmp, 0o777 & ~umask())
        yield tmp
        if not (tmp / PROVENANCE).exists():
            write_atomic(tmp / PROVENANCE, provenance(started))
        _replace(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def _replace(new: Path, out: Path) -> None:
    """Rename ``new`` to ``out``; a previous ``out`` is moved aside first, then removed."""
    if not (out.exists() or out.is_symlink()):
        os.rename(new, out)
        return
    old = Path(tempfile.mkdtemp(dir=out.absolute().parent, prefix=f".{out.name}.old-"))
    os.rename(out, old / out.name)
    os.rename(new, out)
    shutil.rmtree(old, ignore_errors=True)


#: the command line being run, set by odv.cli.main (None: this process's sys.argv)
COMMAND: list[str] | None = None


def provenance(started: float, argv: list[str] | None = None, **extra: object) -> str:
    """``provenance.json`` for an output begun at ``started`` (time.time())."""
    from odv import __version__

    doc = {
        "command": ["odv", *(argv if argv is not None else COMMAND if COMMAND is not None
                             else sys.argv[1:])],
        "odv": __version__,
        "commit": _commit(),
        "python": sys.version.split()[0],
        "versions": dict(_versions()),
        "date": datetime.datetime.fromtimestamp(started, datetime.UTC).isoformat(
            timespec="seconds"),
        "wall_time_s": round(time.time() - started, 3),
        **extra,
    }
    return json.dumps(doc, indent=2) + "\n"


@functools.cache
def _versions() -> tuple[tuple[str, str | None], ...]:
    """The versions of odv's main dependencies (read once per process: about 15 ms each)."""
    def version(dist: str) -> str | None:
        try:
            return metadata.version(dist)
        except metadata.PackageNotFoundError:
            return None

    return tuple((d, version(d)) for d in ("numpy", "scipy", "numba", "mujoco", "matplotlib",
                                           "control"))


@functools.cache
def _commit() -> str | None:
    """The git commit of odv's sources (with ``-dirty`` for uncommitted changes), when odv
    runs from a git checkout; else None. Asked once per process (a ``git`` process)."""
    src = Path(__file__).resolve().parent
    try:
        out = subprocess.run(["git", "-C", str(src), "describe", "--always", "--dirty",
                              "--abbrev=12"], capture_output=True, text=True, timeout=5,
                             check=False)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() or None if out.returncode == 0 else None
