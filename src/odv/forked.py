"""One call run in a child process forked ahead, so that its imports overlap the parent's work.

``odv simulate`` draws its figures in a child: forked before the runs, the child imports
matplotlib (0.3-0.5 s) while the parent loads its kernels and runs; it then gets the runs'
results (written to the pipe by a thread of the parent: the parent goes on while the child
may still be importing) and draws while the parent computes the metrics and writes
``log.csv``::

    with ForkedCall(prepare=figures.prepare) as child:   # forked, importing matplotlib
        result = run(...)
        child.submit(write_figures, out, result)          # the arguments are pickled over
        write_numbers(out, result)
        child.result()                                    # the figures are written

The child ignores SIGINT (Ctrl-C reaches the whole process group: the parent handles it) and
dies of SIGTERM. Leaving the ``with`` block before :meth:`result` returned (an error or an
interrupt in the parent) ends the child and waits for it: nothing of it outlives the block, so
a partial output directory can be removed after it. If the parent is killed, the child ends at
its next read of the pipe. An exception in the call is raised again by :meth:`result`: an
OSError or a ParameterError as itself (the CLI reports either in one line), anything else as a
ChildProcessError naming it, as does a child that ended without a result. Where fork is not
available (Windows), or not safe (a process with other threads running), the call runs in the
parent, in :meth:`result`.
"""

from __future__ import annotations

import multiprocessing as mp
import signal
import threading
import traceback
from collections.abc import Callable
from multiprocessing.reduction import ForkingPickler
from typing import Any

from odv.errors import ParameterError

_SIGNALS = {signal.SIGINT, signal.SIGTERM}


class ForkedCall:
    """A child process forked at construction, running ``prepare()`` (a warm-up, such as
    imports: the call must not need it) and then the one call given to :meth:`submit`;
    :meth:`result` returns what it returned."""

    def __init__(self, prepare: Callable[[], object] | None = None) -> None:
        self._call: tuple | None = None
        self._proc: Any = None
        self._sender: threading.Thread | None = None
        self._done = False
        if ("fork" not in mp.get_all_start_methods() or mp.current_process().daemon
                or threading.active_count() > 1):
            return  # a daemonic process (a pool's worker) may not have children; a fork
            # of a process with threads gets only this one, and the others' locks held
        ctx = mp.get_context("fork")
        self._conn, child_end = ctx.Pipe()
        # signals blocked across the fork: the child sets its own handlers before any arrives
        mask = signal.pthread_sigmask(signal.SIG_BLOCK, _SIGNALS)
        try:
            self._proc = ctx.Process(target=_child, args=(child_end, self._conn, prepare, mask),
                                     name="odv-child", daemon=True)
            self._proc.start()
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, mask)
            child_end.close()

    def submit(self, fn: Callable[..., object], *args: object, **kwargs: object) -> None:
        """Have the child call ``fn(*args, **kwargs)`` (all pickled; ``fn`` by name)."""
        if self._call is not None:
            raise RuntimeError("ForkedCall runs one call")
        self._call = (fn, args, kwargs)
        if self._proc is not None:
            data = ForkingPickler.dumps(self._call)  # one that does not pickle fails here
            # written by a thread: the child reads it when its prepare() has ended, and the
            # megabytes of a run's log would hold this process until then
            self._sender = threading.Thread(target=self._send, args=(data,), daemon=True)
            self._sender.start()

    def _send(self, data: bytes) -> None:
        try:
            self._conn.send_bytes(data)
        except (OSError, ValueError):  # the child is gone: result() reports it
            pass

    def result(self) -> object:
        """Wait for the call; its return value, or its exception raised here (module doc)."""
        if self._call is None:
            raise RuntimeError("nothing submitted")
        if self._proc is None:
            fn, args, kwargs = self._call
            self._done = True
            return fn(*args, **kwargs)
        name = _name(self._call[0])
        try:
            status, value, where = self._conn.recv()
        except EOFError:
            self._proc.join()
            self._join_sender()
            raise ChildProcessError(f"{name} ended without a result in its child process "
                                    f"({_exit_status(self._proc.exitcode)})") from None
        except Exception as exc:  # noqa: BLE001 - a reply that does not unpickle
            status, value, where = "error", exc, "reading its reply"
        self._done = True
        self._proc.join()
        self._join_sender()
        if status == "ok":
            return value
        if isinstance(value, OSError | ParameterError):
            raise value
        raise ChildProcessError(f"{name} failed in its child process: "
                                f"{type(value).__name__}: {value} ({where})")

    def close(self) -> None:
        """End the child (if it still runs) and wait for it."""
        if self._proc is None:
            return
        if not self._done and self._proc.is_alive():
            self._proc.terminate()
        self._proc.join()
        self._join_sender()  # its write fails once the child is gone
        self._conn.close()

    def _join_sender(self) -> None:
        if self._sender is not None:
            self._sender.join()
            self._sender = None

    def __enter__(self) -> ForkedCall:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _child(conn: Any, parent_end: Any, prepare: Callable[[], object] | None,
           mask: set[signal.Signals]) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_SETMASK, mask)
    parent_end.close()  # so that the parent's death is an end of file here
    failed = None
    try:
        if prepare is not None:
            prepare()
    except BaseException as exc:  # noqa: BLE001 - reported as the call's failure
        failed = exc
    try:
        fn, args, kwargs = conn.recv()
    except EOFError:  # the parent ended first
        return
    try:
        if failed is not None:
            raise failed
        reply: tuple = ("ok", fn(*args, **kwargs), "")
    except BaseException as exc:  # noqa: BLE001 - every failure goes back to the parent
        frame = traceback.extract_tb(exc.__traceback__)[-1]
        reply = ("error", exc, f"{frame.filename}:{frame.lineno}")
    try:
        conn.send(reply)
    except (OSError, ValueError):  # the parent is gone
        return
    except Exception as exc:  # noqa: BLE001 - a result or an exception that does not pickle
        conn.send(("error", RuntimeError(f"{type(exc).__name__}: {exc}"), reply[2]))


def _name(fn: Callable[..., object]) -> str:
    return getattr(fn, "__qualname__", repr(fn))


def _exit_status(code: int | None) -> str:
    if code is not None and code < 0:
        return f"killed by {signal.Signals(-code).name}"
    return f"exit status {code}"
