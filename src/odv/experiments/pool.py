"""Independent runs on every core: one pool of worker processes for a whole command.

A spawned worker costs about a second of CPU before its first run (it imports odv and loads
its compiled kernels from the cache), so ``odv reproduce`` starts one pool for all its
stages (:func:`workers`) and every :func:`pool_map` and :func:`submit` inside it uses that
pool; outside, each :func:`pool_map` starts and ends a pool of its own. The pool's queue is
first in, first out: what is submitted first runs first, so a command submits its longest
runs first and waits for the results in the order it needs them.

On an interrupt (Ctrl-C, SIGTERM) the workers are terminated at once and queued runs never
start; the workers ignore Ctrl-C (the parent terminates them), so none prints a traceback.
A worker that dies (killed) takes its run with it, which the pool would wait for forever:
the command ends with a ChildProcessError naming it instead (one line).
"""

from __future__ import annotations

import multiprocessing
import multiprocessing.pool
import os
import signal
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

_current: multiprocessing.pool.Pool | None = None


def cores() -> int:
    """The cores this process may run on."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else \
        os.cpu_count() or 1


def _start(processes: int) -> multiprocessing.pool.Pool:
    ctx = multiprocessing.get_context("spawn")
    # an ignored signal stays ignored across exec: the workers start ignoring Ctrl-C
    handler = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        return ctx.Pool(processes)
    finally:
        signal.signal(signal.SIGINT, handler)


@contextmanager
def workers(processes: int | None = None) -> Iterator[multiprocessing.pool.Pool | None]:
    """One pool of ``processes`` workers (default: one per core) for every map and submit
    inside; terminated on leaving (normally or on an interrupt). On one core: no pool, the
    runs are made in this process. Nested, the outer pool serves."""
    global _current
    n = processes or cores()
    if _current is not None or n <= 1:
        yield _current
        return
    pool = _start(n)
    _current = pool
    _tally.update(queued=0, done=0)
    died: list[str] = []
    stop = threading.Event()
    watch = threading.Thread(target=_watch, args=(pool, stop, died), daemon=True)
    if threading.current_thread() is threading.main_thread():  # where signals are handled
        watch.start()
    try:
        yield pool
    except KeyboardInterrupt:
        if died:  # the watch interrupted the wait for the lost run
            raise ChildProcessError(died[0]) from None
        raise
    finally:
        stop.set()  # before the workers are terminated: no death to report then
        if watch.is_alive():
            watch.join()
        pool.terminate()
        _current = None


def _watch(pool: multiprocessing.pool.Pool, stop: threading.Event, died: list[str]) -> None:
    """A worker that ended (killed: the pool's workers end only when it does) took its run
    with it, and the pool waits for that run forever: interrupt the main thread (a
    KeyboardInterrupt there, turned into a ChildProcessError by :func:`workers`)."""
    procs = list(pool._pool)  # type: ignore[attr-defined]
    while not stop.wait(0.2):
        for p in procs:
            if p.exitcode is not None and not stop.is_set():
                code = p.exitcode
                how = (f"was killed by {signal.Signals(-code).name}" if code < 0
                       else f"ended with exit status {code}")
                died.append(f"a worker process (pid {p.pid}) {how} while runs were queued: "
                            "its run is lost")
                main = threading.main_thread().ident
                assert main is not None
                signal.pthread_kill(main, signal.SIGINT)
                return
        procs = list(pool._pool)  # type: ignore[attr-defined]


def current() -> multiprocessing.pool.Pool | None:
    """The pool of the enclosing :func:`workers`, if any."""
    return _current


def pool_map(fn: Callable[..., Any], jobs: list[tuple]) -> list:
    """``[fn(*job) for job in jobs]`` on every core (the runs are independent)."""
    if _current is not None:
        return _current.starmap(fn, jobs, chunksize=1)
    n = min(len(jobs), cores())
    if n <= 1:
        return [fn(*job) for job in jobs]
    with workers(n) as pool:
        assert pool is not None
        return pool.starmap(fn, jobs, chunksize=1)


#: runs queued on the current pool and finished, for progress lines (odv reproduce)
_tally = {"queued": 0, "done": 0}


def progress() -> tuple[int, int]:
    """(finished, queued) runs on the current pool."""
    return _tally["done"], _tally["queued"]


def _finished(_: Any) -> None:  # in the pool's result thread: a result or an error
    _tally["done"] += 1


class Pending:
    """Runs submitted to the pool: :meth:`get` waits for them and returns their results in
    the jobs' order (without a pool they are made by :meth:`get`)."""

    def __init__(self, fn: Callable[..., Any], jobs: list[tuple]) -> None:
        self.fn, self.jobs = fn, jobs
        self._async = None if _current is None else [
            _current.apply_async(fn, job, callback=_finished, error_callback=_finished)
            for job in jobs]  # a run that raised has ended too (get() raises its error)
        if _current is not None:
            _tally["queued"] += len(jobs)

    def wait(self, timeout: float) -> bool:
        """Wait up to ``timeout`` s for the runs to end; whether they have."""
        if self._async is None:
            return True
        deadline = time.monotonic() + timeout
        for r in self._async:
            r.wait(max(0.0, deadline - time.monotonic()))
            if not r.ready():
                return False
        return True

    def get(self) -> list:
        if self._async is None:
            return pool_map(self.fn, self.jobs)
        return [r.get() for r in self._async]


def submit(fn: Callable[..., Any], jobs: list[tuple]) -> Pending:
    """``fn(*job)`` for each job, queued on the enclosing pool without waiting."""
    return Pending(fn, jobs)
