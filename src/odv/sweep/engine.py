"""Running a sweep: the points not yet in the dataset, on Dask distributed (or serially).

Dask's scheduler places the points on the workers, reruns those of a worker that died
(``distributed.scheduler.allowed-failures`` times before it gives up on a point), and hands
each finished point back once; the client appends the rows to the Parquet dataset as they
arrive (:mod:`odv.sweep.store`), so an interrupted sweep loses at most the last ``flush_s``
seconds of points, and rerunning the same spec runs only the points that are missing.
"""

from __future__ import annotations

import itertools
import logging
import os
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from odv.errors import ParameterError
from odv.sweep.point import Job, run_point
from odv.sweep.spec import Point, SweepSpec
from odv.sweep.store import Store, require_pyarrow

#: points submitted ahead of the finished ones: per worker, and at least
WINDOW_PER_WORKER, WINDOW_MIN = 4, 64
#: progress(done, failed, remaining): points finished (stable or unstable), failed, to go
ProgressFn = Callable[[int, int, int], None]


@dataclass
class Summary:
    """What a call of :func:`run_sweep` did: points already there, run now (and of those,
    failed), and lost (their workers died too often: not in the dataset, rerun next time)."""

    out: Path
    total: int
    skipped: int
    ran: int = 0
    failed: int = 0
    lost: int = 0
    lost_errors: list[str] = field(default_factory=list)
    wall_s: float = 0.0
    workers: int = 0


def job(spec: SweepSpec, point: Point) -> Job:
    return Job(spec.scenario, tuple(spec.overrides(point)), point.id, point.index,
               tuple(point.values.items()), point.seed, spec.metrics, spec.needs_ideal)


def run_sweep(spec: SweepSpec, out: str | Path, *, scheduler: str | None = None,
              workers: int | None = None, serial: bool = False, client: Any = None,
              pool: Any = None, progress: ProgressFn | None = None,
              flush_s: float = 2.0) -> Summary:
    """Run the points of ``spec`` that ``out`` does not hold yet; append each as it ends.

    ``scheduler``: the address of a running Dask scheduler (``tcp://host:8786``); else a
    local cluster of ``workers`` processes (default: this machine's cores), one thread each.
    ``serial``: run in this process, without Dask (the reference a distributed sweep equals).
    ``client``: a Dask client to use (several sweeps on one cluster).
    ``pool``: a multiprocessing pool of the caller's to run the points on, without Dask (a
    program that runs more than sweeps on its workers: odv reproduce).
    """
    require_pyarrow()
    t0 = time.perf_counter()
    store = Store.open(out, spec)
    done = store.done_ids()
    todo = [job(spec, p) for p in spec.points() if p.id not in done]
    if client is not None:
        context = _given(client)
    else:  # no cluster to start when every point is done
        local = serial or pool is not None or not todo
        context = _given(None) if local else dask_client(scheduler, workers)
    with context as client:
        store.create()
        summary = Summary(Path(out), spec.n_points, spec.n_points - len(todo))
        if client is not None:
            summary.workers = len(client.scheduler_info(n_workers=-1)["workers"])
        batch = _Batch(store, flush_s)
        ok = summary.skipped

        def finished(row: dict[str, Any] | None, error: str = "") -> None:
            nonlocal ok
            summary.ran += row is not None
            if row is None:
                summary.lost += 1
                summary.lost_errors.append(error)
            elif row["outcome"] == "failed":
                summary.failed += 1
            else:
                ok += 1
            if row is not None:
                batch.add(row)
            if progress is not None:
                bad = summary.failed + summary.lost
                progress(ok, bad, summary.total - ok - bad)

        if progress is not None:
            progress(ok, 0, len(todo))
        try:
            if client is None:
                for row in (map if pool is None else pool.imap_unordered)(run_point, todo):
                    finished(row)
            else:
                _distributed(client, spec, todo, finished)
        finally:
            batch.flush()
    summary.wall_s = time.perf_counter() - t0
    return summary


def start_sweep(spec: SweepSpec, out: str | Path, pool: Any) -> Callable[[], Summary]:
    """:func:`run_sweep` on a multiprocessing ``pool`` without waiting for it: the points
    ``out`` does not hold yet are queued on the pool now (behind what it holds already: its
    queue is first in, first out); the function returned takes their rows, appends them to
    the dataset and returns the summary. Without a pool that function runs the sweep, in
    this process. Nothing may write to ``out`` in between."""
    if pool is None:
        return lambda: run_sweep(spec, out, serial=True)
    require_pyarrow()
    store = Store.open(out, spec)
    done = store.done_ids()
    todo = [job(spec, p) for p in spec.points() if p.id not in done]
    queued = _Queued(todo, [pool.apply_async(run_point, (j,)) for j in todo])
    return lambda: run_sweep(spec, out, pool=queued)


class _Queued:
    """Points queued on a pool ahead (:func:`start_sweep`), handed to :func:`run_sweep` as
    the pool's ``imap_unordered`` would hand them (in the order they were queued)."""

    def __init__(self, jobs: list[Job], results: list[Any]) -> None:
        self.jobs, self.results = jobs, results

    def imap_unordered(self, fn: Callable[[Job], dict[str, Any]], jobs: list[Job]
                       ) -> Iterator[dict[str, Any]]:
        if fn is not run_point or list(jobs) != self.jobs:
            raise RuntimeError("the sweep's points changed since they were queued")
        return (r.get() for r in self.results)


def _distributed(client, spec: SweepSpec, todo: list[Job],
                 finished: Callable[..., None]) -> None:
    """Submit the points as a moving window (a few per worker ahead), so that the scheduler
    holds thousands of tasks at most, whatever the sweep's size."""
    from distributed import as_completed

    fp = spec.fingerprint()
    pending = iter(todo)
    window = max(WINDOW_MIN, WINDOW_PER_WORKER * len(client.scheduler_info()["workers"]))
    running = as_completed(loop=client.loop)

    def submit(n: int) -> None:
        for j in itertools.islice(pending, n):
            running.add(client.submit(run_point, j, key=f"odv-point-{fp}-{j.point_id}",
                                      pure=False))

    submit(window)
    seen: set[str] = set()
    for fut in running:
        if fut.status == "finished":
            row = fut.result()
            if row["point_id"] not in seen:  # the scheduler hands each key back once
                seen.add(row["point_id"])
                finished(row)
        else:
            exc = fut.exception()
            finished(None, f"{type(exc).__name__}: {exc}")
        fut.release()
        submit(1)


class _Batch:
    """Rows waiting to be written: flushed as one part every ``flush_s`` seconds."""

    def __init__(self, store: Store, flush_s: float) -> None:
        self.store, self.flush_s = store, flush_s
        self.rows: list[dict[str, Any]] = []
        self.t = time.monotonic()

    def add(self, row: dict[str, Any]) -> None:
        self.rows.append(row)
        if time.monotonic() - self.t >= self.flush_s:
            self.flush()

    def flush(self) -> None:
        self.store.append(self.rows)
        self.rows, self.t = [], time.monotonic()


@contextmanager
def _given(client: Any) -> Iterator[Any]:
    yield client


@contextmanager
def dask_client(scheduler: str | None, workers: int | None) -> Iterator[Any]:
    """A Dask client on the scheduler at ``scheduler``, or on a new local cluster."""
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise ParameterError("odv sweep", "needs Dask and pyarrow: pip install 'odv[sweep]' "
                             "(or run with --serial)") from None
    if scheduler is not None:
        try:
            client = Client(scheduler, timeout="5s", set_as_default=False)
        except (OSError, TimeoutError, ValueError) as exc:
            raise ParameterError("--scheduler", f"cannot reach a Dask scheduler there "
                                 f"({type(exc).__name__})", scheduler) from None
        with client:
            if not client.scheduler_info()["workers"]:
                try:
                    client.wait_for_workers(1, timeout=60)
                except TimeoutError:
                    raise ParameterError("--scheduler", "has no worker (waited 60 s)",
                                         scheduler) from None
            yield client
        return
    n = workers or os.cpu_count() or 1
    with LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None, silence_logs=logging.CRITICAL) as cluster, \
            Client(cluster, set_as_default=False) as client:
        yield client
