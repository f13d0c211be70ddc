"""Entry point of the ``odv`` console script.

Exit status: 0 done (a run completed as designed); 1 a failure that is not the input's (a
write that failed, a bug); 2 bad input (one line ``error: <file or flag>: <key>: <problem>
(got <value>)``, before any work, nothing written); 3 a run diverged, 4 it oscillated, 5 the
supervisor stopped it (one line with the reason; metrics.json's ``outcome`` says the same);
130 interrupted by SIGINT (Ctrl-C), 143 by SIGTERM (partial outputs removed).
"""

from __future__ import annotations

import argparse
import gc
import signal
import sys
from collections.abc import Callable, Sequence
from typing import Any

from odv import __version__
from odv.errors import ParameterError

EXIT_STATUS = """exit status: 0 done; 1 failure (not the input's); 2 bad input (nothing written);
3 a run diverged, 4 oscillated, 5 was stopped by the supervisor; 130 SIGINT, 143 SIGTERM"""

# Subcommand modules: each defines register(subparsers) and keeps its imports light.
_COMMANDS = ("odv.cli.analyze", "odv.cli.simulate", "odv.cli.identify", "odv.cli.run",
             "odv.cli.view", "odv.cli.sweep", "odv.cli.robot")


def _register_compile(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("compile", help="compile odv's kernels now (make does it on install)",
                       description="Compile (or load from numba's cache) every compiled kernel "
                                   "a run uses, removing corrupt cache files first.")
    p.set_defaults(run=lambda args: __import__("odv.compiled", fromlist=["main"]).main())


class _Parser(argparse.ArgumentParser):
    """argparse's usage errors as one line, ``error: <flag>: <problem> (got <value>)``, exit 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        import re

        m = re.match(r"argument (\S+?)(?:/\S+)?: ([^:]*?)(?:: '([^']*)'(.*))?$", message)
        if m:
            flag, problem, value, rest = m.groups()
            got = f" (got {value!r})" if value is not None else ""
            message = f"{flag}: {problem}{(rest or '').rstrip()}{got}"
        print(f"error: {message}", file=sys.stderr)
        raise SystemExit(2)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="odv",
        description=(
            "Object dynamics virtualization: a robot makes a jointly carried object feel like a "
            "different, task-friendly one. Analyse the 1-DOF loops, simulate an arm "
            "testbed, reproduce the paper's experiments."
        ),
        epilog=EXIT_STATUS,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"odv {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    import importlib

    for name in _COMMANDS:
        importlib.import_module(name).register(sub)
    _register_compile(sub)
    return parser

class Interrupted(KeyboardInterrupt):
    """SIGTERM (or SIGINT) received: unwinds like Ctrl-C, so partial outputs are removed."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


def _raise_interrupted(signum: int, frame: object) -> None:
    raise Interrupted(signum)


_dropped: list[int] = []  # a signal whose Interrupted Python dropped, to be raised again


def _unraisable(default: Callable[[Any], object]) -> Callable[[Any], None]:
    """sys.unraisablehook while a command runs: an :class:`Interrupted` raised inside a
    callback from C (numba's compiler calls Python while it loads a kernel from its cache; a
    __del__) is dropped by Python with an "Exception ignored" message, and the command would
    run on. It is raised again instead, 1 ms later (SIGALRM), once the callback returned."""

    def hook(unraisable: Any) -> None:
        exc = unraisable.exc_value
        if not isinstance(exc, Interrupted):
            default(unraisable)
            return
        _dropped[:] = [exc.signum]
        signal.setitimer(signal.ITIMER_REAL, 0.001)

    return hook


def _raise_dropped(signum: int, frame: object) -> None:
    if _dropped:
        raise Interrupted(_dropped.pop())


def main(argv: Sequence[str] | None = None) -> int:
    """Run one command; returns the exit status (see the module's docstring)."""
    previous, hook = _handle_signals()
    # A command imports about a million objects (numba, MuJoCo, scipy, matplotlib) and makes
    # few reference cycles: at Python's default (a collection every 700 allocations) the
    # collector scanned them some 600 times, 0.4 s of an `odv simulate`; every 10,000: 40 times
    thresholds = gc.get_threshold()
    gc.set_threshold(10_000, 10, 10)
    try:
        return _main(argv)
    except BaseException as exc:
        interrupt = _interrupt(exc)
        if interrupt is None:
            raise
        signum = getattr(interrupt, "signum", signal.SIGINT)
        print(f"odv: stopped by {signal.Signals(signum).name}", file=sys.stderr)
        return 128 + signum
    finally:
        gc.set_threshold(*thresholds)
        if hook is not None:
            signal.setitimer(signal.ITIMER_REAL, 0.0)
            _dropped.clear()
            sys.unraisablehook = hook
        for signum, handler in previous.items():
            signal.signal(signum, handler)


def run() -> None:
    """The ``odv`` command (the console script, ``python -m odv``): :func:`main`, then the
    process ends at once, without tearing the interpreter down, when nothing else runs in it
    (no other thread, no child process), it made no multiprocessing lock or semaphore (a
    pool's: multiprocessing's own exit releases them) and its output is flushed: freeing
    numba's, MuJoCo's and the imports' million objects one by one took 0.2-0.3 s of CPU
    after an ``odv simulate``."""
    code = main()
    import multiprocessing
    import os
    import threading

    try:
        sys.stdout.flush()
        sys.stderr.flush()
    except (OSError, ValueError):  # a closed pipe: Python's own exit reports it
        raise SystemExit(code) from None
    if (threading.active_count() == 1 and not multiprocessing.active_children()
            and "multiprocessing.synchronize" not in sys.modules):
        os._exit(code)
    raise SystemExit(code)


def _interrupt(exc: BaseException | None) -> KeyboardInterrupt | None:
    """The interrupt that ``exc`` is, or was raised from (an extension module that
    initialised when the signal came turns it into "ImportError: initialization failed")."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return exc
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return None


def _handle_signals() -> tuple[dict, Callable[[Any], object] | None]:
    """SIGTERM and SIGINT raise :class:`Interrupted` (main thread only: in-process callers
    from other threads keep theirs), also from a callback from C (:func:`_unraisable`);
    returns the previous handlers and sys.unraisablehook (None: left as it was)."""
    import threading

    if threading.current_thread() is not threading.main_thread():
        return {}, None
    previous = {s: signal.signal(s, _raise_interrupted) for s in (signal.SIGTERM, signal.SIGINT)}
    if not hasattr(signal, "setitimer"):  # Windows
        return previous, None
    previous[signal.SIGALRM] = signal.signal(signal.SIGALRM, _raise_dropped)
    hook = sys.unraisablehook
    sys.unraisablehook = _unraisable(hook)
    return previous, hook


def _main(argv: Sequence[str] | None) -> int:
    from odv import outdir

    parser = build_parser()
    args = parser.parse_args(argv)
    outdir.COMMAND = list(sys.argv[1:] if argv is None else argv)
    if not getattr(args, "run", None):
        parser.print_help()
        return 0
    from odv.validation import raised_limits

    try:
        with raised_limits(getattr(args, "limits", None) or []):
            if args.command != "analyze":  # the commands that run compiled kernels
                from odv.compiled import check_cache

                check_cache()
            return int(args.run(args) or 0)
    except ParameterError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    except OSError as err:  # a write that failed after the checks (a full disk, ...)
        where = f"{err.filename}: " if err.filename else ""
        print(f"error: {where}{err.strerror or err}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    run()
