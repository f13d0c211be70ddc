"""odv's compiled code: checking numba's cache, and compiling everything once.

numba stores the machine code of every kernel (``cache=True``) beside its source, in
``__pycache__`` (or under ``NUMBA_CACHE_DIR``), and loads it in the next process. A cache file
cut short (a full disk, a killed process) makes numba fail when it loads it:
:func:`check_cache` finds such files and removes them with a warning, so that the kernels are
compiled again instead. :func:`warm_up` compiles (or loads) every kernel a run uses, with
progress: ``odv compile``, which ``make`` runs after installing, so that the first run after a
fresh install does not pay the compilation. It also writes the bytecode of odv's modules
(:func:`byte_compile`), as ``pip install`` does for a regular install.
"""

from __future__ import annotations

import hashlib
import os
import pickle
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

__all__ = ["byte_compile", "cache_dir", "check_cache", "warm_up", "cache_files",
           "ensure_fresh_cache", "guard_cache"]


def guard_cache() -> None:
    """numba's cache as a cache, never a failure: an entry numba cannot load (a file cut
    short or corrupt, from another numba) is a miss, compiled again; one it cannot write (a
    read-only install, a full disk) is not cached. Each with one warning on stderr."""
    from numba.core import caching

    cache = caching.Cache
    if getattr(cache, "_odv_guarded", False):
        return
    load, save = cache.load_overload, cache.save_overload

    def load_overload(self, sig, target_context):  # noqa: ANN001, ANN202
        try:
            return load(self, sig, target_context)
        except Exception as exc:  # noqa: BLE001 - any unreadable entry: compile again
            _warn(f"compiled-code cache of {self._name} unreadable ({type(exc).__name__}: "
                  f"{exc}); compiled again")
            return None

    def save_overload(self, sig, data):  # noqa: ANN001, ANN202
        try:
            save(self, sig, data)
        except Exception as exc:  # noqa: BLE001 - an unwritable cache: run uncached
            _warn(f"compiled-code cache not writable ({type(exc).__name__}: {exc}); "
                  "kernels are compiled in memory for this run")

    setattr(cache, "load_overload", load_overload)  # noqa: B010 - patching numba's class
    setattr(cache, "save_overload", save_overload)  # noqa: B010
    setattr(cache, "_odv_guarded", True)  # noqa: B010


_warned: set[str] = set()


def _warn(message: str) -> None:
    key = message.split(" (")[0]
    if key not in _warned:
        _warned.add(key)
        print(f"warning: odv: {message}", file=sys.stderr)


def cache_files(roots: list[Path] | None = None) -> list[Path]:
    """numba's index (.nbi) and data (.nbc) files of odv's kernels (under ``roots``; by
    default beside the sources and in NUMBA_CACHE_DIR)."""
    if roots is None:
        roots = [SOURCES]
        if os.environ.get("NUMBA_CACHE_DIR"):
            roots.append(Path(os.environ["NUMBA_CACHE_DIR"]))
    out: list[Path] = []
    for root in roots:
        if root.is_dir():
            out += [p for p in root.rglob("*.nb[ic]") if p.is_file()]
    return out


def _readable(path: Path) -> bool:
    """Whether numba can load the file: a pickle stream that is complete. Reading the whole
    machine code costs about 10 ms a file; a cut-short stream lacks the final STOP opcode."""
    try:
        with path.open("rb") as f:
            f.seek(0, os.SEEK_END)
            if f.tell() == 0:
                return False
            f.seek(-1, os.SEEK_END)
            if f.read(1) != pickle.STOP:
                return False
            if path.suffix == ".nbi":  # small: check it whole
                f.seek(0)
                pickle.load(f)  # the version stamp
                pickle.loads(f.read())  # the index
        return True
    except Exception:  # noqa: BLE001 - any failure to read means: compile again
        return False


#: packages above the core: their modules feed compiled code only if they compile some
_UPPER = ("experiments", "cli", "analysis")


def _sources_digest() -> str:
    """A digest of the source files the compiled kernels can be made of: every file of the
    core, and the files of the upper packages that use numba (a report or a figure module
    changing does not make the kernels stale)."""
    h = hashlib.sha1()
    root = Path(__file__).parent
    for p in sorted(root.rglob("*.py")):
        rel = p.relative_to(root)
        text = p.read_bytes()
        if rel.parts[0] in _UPPER and b"numba" not in text:
            continue
        h.update(rel.as_posix().encode())
        h.update(text)
    return h.hexdigest()


#: odv's sources: numba caches each module's kernels in the __pycache__ beside it
SOURCES = Path(__file__).parent
#: where odv keeps its stamp and designs without NUMBA_CACHE_DIR
IN_TREE = SOURCES / "__pycache__"


def cache_dir() -> Path:
    """Where odv keeps what it derives from its sources once (the stamp below, the filter
    designs of odv.estimation.designs): where numba caches, ``NUMBA_CACHE_DIR`` or odv's
    ``__pycache__``. numba passes over a NUMBA_CACHE_DIR that is not a directory and that it
    cannot create (a file, a path below a file) and caches beside the sources: so does odv,
    with a warning."""
    env = os.environ.get("NUMBA_CACHE_DIR")
    if not env:
        return IN_TREE
    p = Path(env)
    top = p
    while not top.exists() and top != top.parent:
        top = top.parent
    if top.is_dir():  # a directory, or one numba can create below one
        return p
    _warn(f"NUMBA_CACHE_DIR={env} is not a directory numba can create: numba caches in "
          f"{IN_TREE} instead")
    return IN_TREE


def ensure_fresh_cache() -> bool:
    """Drop numba's cache when any source of odv changed since it was written; returns
    whether it did.

    numba invalidates a cached kernel when *its own* file changes, but not when a kernel it
    calls from another file does (numba 0.68): after editing ``odv/control/task_space.py``,
    ``odv.cycle.cycle_step`` would still run the old controller from its cache. A digest of
    all of odv's sources, stamped beside the cache, catches that."""
    stamp = cache_dir() / "odv_sources.sha1"
    digest = _sources_digest()
    try:
        if stamp.read_text() == digest:
            return False
    except OSError:
        pass
    # only the cache this stamp is for: a process with its own NUMBA_CACHE_DIR (a new empty
    # one has no stamp yet) must not drop the cache beside the sources that others use
    root = SOURCES if cache_dir() == IN_TREE else cache_dir()
    for p in cache_files([root]):
        try:
            p.unlink()
        except OSError:
            pass
    try:
        stamp.parent.mkdir(parents=True, exist_ok=True)
        stamp.write_text(digest)
    except OSError:
        pass  # a read-only install: numba then caches elsewhere or not at all
    return True


def check_cache() -> list[Path]:
    """Remove the cache files numba could not load (with a warning); returns them."""
    bad = [p for p in cache_files() if not _readable(p)]
    for p in bad:
        try:
            p.unlink()
        except OSError:
            pass
    if bad:
        print(f"warning: odv: {len(bad)} corrupt compiled-code cache file(s) removed "
              f"(e.g. {bad[0].name}); those kernels are compiled again", file=sys.stderr)
    return bad


def warm_up(progress: Callable[[str, float], None] | None = None) -> float:
    """Compile (or load from the cache) every kernel of a simulated run on the SCARA and on
    a 7-joint arm: the control cycle and its stages, the closed loop, the stability
    verdict's filter, the ideal object; ``progress(label, fraction)`` before each.
    Returns the wall time (s)."""
    from odv.experiments.runner import simulate_ideal
    from odv.experiments.scenario import load_scenario

    t0 = time.perf_counter()
    steps: list[tuple[str, Callable[..., object], object]] = []
    for label, name in (("SCARA", "E2"), ("7-joint arm", "panda_mass")):
        sc = load_scenario(name, ["run.duration=0.01"])
        steps += [(f"{label}: control cycle", _cycle_calls, sc),  # the most of it
                  (f"{label}: closed loop and stability verdict", _verdict_of_run, sc),
                  (f"{label}: ideal object", simulate_ideal, sc)]
    for i, (label, call, arg) in enumerate(steps):
        if progress:
            progress(label, i / len(steps))
        call(arg)
    if progress:
        progress("done", 1.0)
    return time.perf_counter() - t0


def _cycle_calls(sc) -> None:  # noqa: ANN001 - an odv.experiments Scenario
    """Every entry of the control cycle a driver or a supervisor calls from Python."""
    import numpy as np

    from odv.experiments.runner import make_cycle

    cyc = make_cycle(sc)
    q = cyc.robot.model.key("home").qpos[cyc.robot.qadr].copy()
    cyc.reset(q, np.zeros(6))  # compiles the whole cycle (its one entry)
    qd, F = np.zeros(cyc.robot.n), np.zeros(6)
    cyc.step(q, qd, F)
    cyc.observe(q, qd, F)
    cyc.advance()
    cyc.control(q, qd)
    cyc.hold(qd)
    cyc.sample_ok(q, qd, F)
    cyc.controller.step(q, qd, cyc.p_ref, cyc.R_ref, cyc.V_ref, cyc.A_ref)


def _verdict_of_run(sc) -> None:  # noqa: ANN001 - an odv.experiments Scenario
    """The closed loop, and the stability verdict of its log (its high-pass filter)."""
    from odv.experiments.runner import run_scenario
    from odv.experiments.stability import verdict

    verdict(run_scenario(sc))


def byte_compile() -> bool:
    """Write the bytecode of odv's modules into their ``__pycache__`` (whether they all were
    written). An editable install run with PYTHONDONTWRITEBYTECODE set never writes it, and
    then compiles every module's source at every start (about 0.1 s for ``import odv.cycle``,
    0.2 s for ``odv simulate``); Python reads bytecode whatever that variable says."""
    import compileall

    return bool(compileall.compile_dir(Path(__file__).parent, quiet=2))


def main() -> int:  # odv compile
    check_cache()
    byte_compile()
    t0 = time.perf_counter()
    now = ["starting", 0.0]  # the step running and the fraction done
    lock = threading.Lock()
    done = threading.Event()

    def line() -> None:
        with lock:
            print(f"\rcompiling odv's kernels: {now[0]} ({now[1]:.0%}, "
                  f"{time.perf_counter() - t0:.0f} s)          ", end="", file=sys.stderr,
                  flush=True)

    def show(label: str, frac: float) -> None:
        now[:] = [label, frac]
        line()

    def tick() -> None:  # a step compiles for up to a minute: the seconds keep counting
        while not done.wait(1.0):
            line()

    if sys.stderr.isatty():
        threading.Thread(target=tick, daemon=True).start()
    try:
        seconds = warm_up(show)
    except BaseException:  # an interrupt, an error: its message on a line of its own
        done.set()
        with lock:
            print(file=sys.stderr)
        raise
    finally:
        done.set()
    with lock:
        print(f"\rcompiled odv's kernels in {seconds:.1f} s (cached for the next runs)"
              "          ", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
