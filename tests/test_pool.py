"""odv reproduce's one pool of worker processes: what is queued ends, failed or not."""

from __future__ import annotations

import math
import re
import subprocess
import sys
import threading

import pytest

from odv.experiments.pool import progress, submit, workers


def test_a_run_that_fails_on_the_pool_counts_as_ended_and_its_error_comes_back():
    """odv reproduce waits, with progress lines, until the runs it queued have ended: a run
    that raised never counted as ended, so the wait never did (the command hung, printing
    'N of M runs done' every 10 s, instead of reporting the error)."""
    from odv.experiments.reproduce import _progress_until

    with workers(2):
        pending = submit(math.sqrt, [(4.0,), (-1.0,), (9.0,)])  # -1: math domain error
        waiter = threading.Thread(target=_progress_until, args=(3, 60.0), daemon=True)
        waiter.start()
        waiter.join(timeout=30)
        assert not waiter.is_alive(), "the wait for the queued runs never ended"
        assert progress() == (3, 3)
        with pytest.raises(ValueError, match="math domain error"):
            pending.get()


def test_a_worker_that_dies_is_one_error_not_a_hang():
    """A worker killed while it runs (the out-of-memory killer, a kill by its pid): the pool
    starts another, but the run it had is lost and a wait for it never ended (odv reproduce
    hung with its workers idle). It is an error naming the worker, and the pool ends."""
    code = ("import os, sys\n"
            "from odv.experiments.pool import submit, workers\n"
            "try:\n"
            "    with workers(2):\n"
            "        submit(os._exit, [(9,)]).get()\n"
            "except ChildProcessError as exc:\n"
            "    print(exc)\n")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=120)
    assert p.returncode == 0, p.stderr
    assert re.fullmatch(r"a worker process \(pid \d+\) ended with exit status 9 while runs "
                        r"were queued: its run is lost\n", p.stdout), p.stdout
