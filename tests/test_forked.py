"""A call in a child forked ahead: its result or its error comes back, and the child never
outlives the block that started it (an error or an interrupt in the parent ends it)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

from odv.errors import ParameterError
from odv.forked import ForkedCall

_prepared: list[int] = []


def _prepare() -> None:
    _prepared.append(os.getpid())


def _where(x: float) -> tuple[int, float, list[int]]:
    return os.getpid(), 2.0 * x, list(_prepared)


def _fail(kind: str) -> None:
    if kind == "value":
        raise ValueError("a bug")
    if kind == "os":
        raise OSError(28, "No space left on device", "/out/log.csv")
    if kind == "parameter":
        raise ParameterError("run.duration", "must be > 0 s", -1.0)
    if kind == "kill":
        os.kill(os.getpid(), signal.SIGKILL)


def _sleep_then(path: str) -> None:
    time.sleep(60)
    open(path, "w").close()


def _ignore_sigint_then(x: float) -> float:
    os.kill(os.getpid(), signal.SIGINT)  # as Ctrl-C reaches the whole process group
    time.sleep(0.2)
    return x


def test_the_call_runs_in_the_child_after_prepare_and_its_result_comes_back():
    with ForkedCall(prepare=_prepare) as child:
        child.submit(_where, 1.5)
        pid, value, prepared = child.result()
    assert pid != os.getpid() and value == 3.0
    assert prepared == [pid] and _prepared == []  # prepare ran there, not here


@pytest.mark.parametrize("kind, error, text", [
    ("value", ChildProcessError, "_fail failed in its child process: ValueError: a bug"),
    ("os", OSError, "No space left on device"),
    ("parameter", ParameterError, "run.duration: must be > 0 s (got -1.0)"),
    ("kill", ChildProcessError, "_fail ended without a result in its child process "
                                "(killed by SIGKILL)"),
])
def test_an_error_in_the_child_is_raised_in_the_parent_as_one_line(kind, error, text):
    with ForkedCall() as child:
        child.submit(_fail, kind)
        with pytest.raises(error) as info:
            child.result()
    assert text in str(info.value) and "\n" not in str(info.value)
    if kind == "value":
        assert "test_forked.py:" in str(info.value)  # where it failed
    if kind == "os":
        assert info.value.filename == "/out/log.csv"


def _no_matplotlib() -> None:
    raise ImportError("No module named 'matplotlib'")


def test_a_failed_prepare_is_the_calls_error():
    with ForkedCall(prepare=_no_matplotlib) as child:
        child.submit(_where, 1.0)
        with pytest.raises(ChildProcessError, match="_where failed in its child process: "
                           "ImportError: No module named 'matplotlib'"):
            child.result()


def test_leaving_the_block_early_ends_the_child(tmp_path):
    marker = tmp_path / "written"
    with pytest.raises(KeyError), ForkedCall() as child:
        child.submit(_sleep_then, str(marker))
        pid = child._proc.pid
        raise KeyError("the parent failed")
    with pytest.raises(ProcessLookupError):
        os.kill(pid, 0)  # ended and reaped
    assert not marker.exists()


def test_the_child_ignores_sigint_the_parent_handles_it():
    with ForkedCall() as child:
        child.submit(_ignore_sigint_then, 4.0)
        assert child.result() == 4.0


def test_a_process_with_threads_runs_the_call_itself():
    import threading

    stop = threading.Event()
    other = threading.Thread(target=stop.wait)
    other.start()
    try:
        with ForkedCall(prepare=_prepare) as child:
            child.submit(_where, 1.0)
            pid, value, prepared = child.result()
    finally:
        stop.set()
        other.join()
    assert (pid, value, prepared) == (os.getpid(), 2.0, [])


def test_a_killed_parent_leaves_no_child(tmp_path):
    """The parent killed (no clean-up at all) while its child waits for the call: the child
    ends at the end of file of its pipe."""
    code = ("import os, sys, time\n"
            "from odv.forked import ForkedCall\n"
            "c = ForkedCall()\n"
            "print(c._proc.pid, flush=True)\n"
            "time.sleep(60)\n")
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    child = int(proc.stdout.readline())
    proc.kill()
    proc.wait()
    deadline = time.monotonic() + 30
    while _alive(child):
        assert time.monotonic() < deadline, "the child outlived its killed parent"
        time.sleep(0.05)


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split(")")[-1].split()[0] != "Z"
    except FileNotFoundError:
        return False


def test_a_child_killed_before_the_call_is_the_calls_error_in_one_line():
    """The child killed while the parent runs (the out-of-memory killer, a kill by its pid):
    the call's error names the signal, no broken pipe."""
    with ForkedCall() as child:
        pid = child._proc.pid
        os.kill(pid, signal.SIGKILL)
        child._proc.join()
        child.submit(_where, 1.0)
        with pytest.raises(ChildProcessError, match=r"^_where ended without a result in its "
                           r"child process \(killed by SIGKILL\)$"):
            child.result()
