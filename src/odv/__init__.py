"""odv: object dynamics virtualization.

A robot and a person carry one object together; the robot makes the object feel to the person
like a different, task-friendly object. The data flow of one control cycle is the package map:

    sensor readings -> odv.estimation (operator wrench) -> odv.virtual (reference motion)
                    -> odv.control (joint torques) -> plant (odv.sim: MuJoCo, or a robot)

``odv.robot`` is the robot as a model file; ``odv.cycle`` runs the blocks as one compiled
call. ``odv.spatial``, ``odv.estimation``, ``odv.virtual``, ``odv.control`` and
``odv.analysis`` import without MuJoCo or matplotlib.
"""

import os
import sys

__version__ = "0.1.0"

# odv's linear algebra is on 3x3 to 7x7 matrices: OpenBLAS's threads only cost there (scipy's
# expm of a 3x3 matrix took 4 ms with them on a loaded 2-core machine, 0.14 ms without). Takes
# effect when odv is imported before numpy; a value the user set is kept.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


def _fresh_cache() -> None:
    # numba's cache of a kernel is not invalidated when a kernel it calls, in another file,
    # changes: drop the whole cache when any of odv's sources changed (odv.compiled)
    # and a cache entry numba cannot read or write is compiled again, never an error
    from odv.compiled import ensure_fresh_cache, guard_cache

    ensure_fresh_cache()
    guard_cache()


def _the_odv_command() -> bool:
    """Whether this process is the ``odv`` command (its console script or ``python -m odv``),
    not a program that imports odv."""
    argv = getattr(sys, "orig_argv", [])
    return (len(argv) > 1 and os.path.basename(argv[1]) == "odv") or any(
        a == "-m" and b == "odv" for a, b in zip(argv, argv[1:], strict=False))


def _stop_quietly_while_starting() -> None:
    """Ctrl-C while the ``odv`` command starts (numba's import below, 0.3 s, comes before
    the command's own handlers, odv.cli.main) ends it as one later does: a line, exit 130, no
    traceback. Nothing has started then; the command's handlers replace this one."""
    import signal

    def stop(signum: int, frame: object) -> None:
        try:
            sys.stderr.write("odv: stopped by SIGINT\n")
            sys.stderr.flush()
        finally:
            os._exit(128 + signum)

    try:
        signal.signal(signal.SIGINT, stop)
    except ValueError:  # not the main thread: an embedding program's, left alone
        pass


if _the_odv_command():
    _stop_quietly_while_starting()
_fresh_cache()
