"""What the commands leave behind: complete, shareable, traceable outputs; the exit status of
a run; stopping on SIGINT/SIGTERM; a compiled-code cache that heals.

In-process calls of ``odv.cli.main.main`` where possible; a subprocess only where a signal
must be delivered to a real process.
"""

from __future__ import annotations

import json
import os
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from odv.cli.main import main
from odv.config import write_atomic
from odv.outdir import staged

SHORT = ["--set", "run.duration=0.06", "--no-ideal"]


def _mode(path: Path) -> int:
    return stat.S_IMODE(path.stat().st_mode)


@pytest.mark.parametrize("mask", [0o022, 0o077, 0o002])
def test_files_and_directories_honour_the_umask(tmp_path, mask):
    old = os.umask(mask)
    try:
        with staged(tmp_path / "out") as tmp:
            write_atomic(tmp / "a.txt", "x")
    finally:
        os.umask(old)
    assert _mode(tmp_path / "out" / "a.txt") == 0o666 & ~mask
    assert _mode(tmp_path / "out") == 0o777 & ~mask


def test_an_interrupted_write_leaves_no_temporary_file(tmp_path, monkeypatch):
    def interrupted(src, dst):
        raise KeyboardInterrupt

    monkeypatch.setattr(os, "replace", interrupted)
    with pytest.raises(KeyboardInterrupt):
        write_atomic(tmp_path / "a.txt", "x")
    assert list(tmp_path.iterdir()) == []


def test_a_full_disk_names_the_file_in_its_one_line(tmp_path, monkeypatch, capsys):
    """The disk filling up while a run is written: one line naming the file (the write
    itself raised "No space left on device" without it), exit 1, nothing left."""
    import odv.config

    real = os.fdopen

    class Full:
        def __init__(self, fd, mode):
            self.f = real(fd, mode)

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            self.f.close()

        def write(self, text):
            raise OSError(28, "No space left on device")

    monkeypatch.setattr(odv.config.os, "fdopen", Full)
    out = tmp_path / "run"
    assert main(["simulate", "E2", *SHORT, "--out", str(out)]) == 1
    err = [x for x in capsys.readouterr().err.strip().splitlines() if x.startswith("error")]
    assert len(err) == 1 and err[0].startswith(f"error: {out.parent}/.run.partial-")
    assert err[0].endswith(": No space left on device")
    assert list(tmp_path.iterdir()) == []


def test_a_staged_directory_is_whole_or_absent(tmp_path):
    out = tmp_path / "run"
    with staged(out) as tmp:
        write_atomic(tmp / "old_only.txt", "first run")
    with pytest.raises(KeyboardInterrupt), staged(out) as tmp:
        write_atomic(tmp / "log.csv", "second run, interrupted")
        raise KeyboardInterrupt
    assert sorted(p.name for p in out.iterdir()) == ["old_only.txt", "provenance.json"]
    with staged(out) as tmp:
        write_atomic(tmp / "log.csv", "third run")
    assert sorted(p.name for p in out.iterdir()) == ["log.csv", "provenance.json"]
    assert [p.name for p in tmp_path.iterdir()] == ["run"]  # no partial or old directory


def test_simulate_records_how_it_was_made_and_its_scenario_reruns(tmp_path, capsys):
    from odv.config import to_mapping
    from odv.experiments.scenario import load_scenario

    first = tmp_path / "first"
    sets = ["run.duration=0.06", "sensor.delay_samples=3"]
    code = main(["simulate", "E2", "--no-ideal", *(x for s in sets for x in ("--set", s)),
                 "--out", str(first)])
    assert code == 0
    prov = json.loads((first / "provenance.json").read_text())
    assert prov["command"][:2] == ["odv", "simulate"]
    assert set(prov["versions"]) >= {"numpy", "numba", "mujoco", "scipy"}
    assert prov["versions"]["numpy"] == np.__version__
    assert prov["wall_time_s"] > 0 and prov["date"].startswith("20")
    assert "delay_samples = 3" in (first / "scenario.toml").read_text()
    metrics = json.loads((first / "metrics.json").read_text())
    assert metrics["outcome"]["status"] == "completed"
    assert metrics["outcome"]["exit_code"] == 0
    # the same scenario, so the same run (the closed loop is deterministic)
    rerun = load_scenario(str(first / "scenario.toml"))
    assert to_mapping(rerun) == to_mapping(load_scenario("E2", sets))
    capsys.readouterr()


def test_every_built_in_scenario_written_as_toml_loads_back_the_same():
    from odv.config import from_mapping, loads_toml, to_mapping
    from odv.experiments.outputs import scenario_toml
    from odv.experiments.scenario import Scenario, builtin_scenarios, load_scenario

    for name in builtin_scenarios():
        scenario = load_scenario(name)
        text = scenario_toml(scenario)
        again = from_mapping(Scenario, loads_toml(text.encode(), name))
        assert to_mapping(again) == to_mapping(scenario), name


def test_a_diverging_run_exits_3_with_one_line_and_metrics_say_so(tmp_path, capsys):
    out = tmp_path / "run"
    code = main(["simulate", "E2", *SHORT, "--set", "virtual_object.mass=0.01",
                 "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 3
    assert err[-1].startswith("odv: E2 diverged: tracking error above 0.15 m at t = ")
    assert not any("Traceback" in line for line in err)
    m = json.loads((out / "metrics.json").read_text())
    assert m["outcome"]["status"] == "diverged" and m["outcome"]["exit_code"] == 3
    assert m["stability"]["diverged"] is True
    assert json.loads((out / "provenance.json").read_text())["outcome"] == "diverged"


def test_a_reference_that_is_no_longer_finite_is_a_divergence(tmp_path, capsys, monkeypatch):
    """The virtual model's state made NaN before the first period (as an overflow would):
    E's reference is NaN from then on; the controller refuses it (zero torque, counted), and
    the tracking error, NaN, is never above its bound: the run was once called completed
    (exit 0). It diverged."""
    from odv.experiments import runner
    from odv.virtual import kernel as VK

    prepare = runner.prepare

    def poisoned(scenario):  # noqa: ANN001, ANN202
        run = prepare(scenario)
        run.cycle.vim.S[VK.S_Y + 7] = np.nan  # v_OG_G
        return run

    monkeypatch.setattr(runner, "prepare", poisoned)
    out = tmp_path / "run"
    code = main(["simulate", "E2", *SHORT, "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 3
    assert err[-1].startswith("odv: E2 diverged: non-finite state at t = 0.00")
    m = json.loads((out / "metrics.json").read_text())
    assert m["outcome"]["status"] == "diverged" and m["stability"]["diverged"] is True


def test_runs_stopped_by_the_supervisor_or_oscillating_have_their_own_status():
    from odv.experiments.metrics import compute_metrics
    from odv.experiments.outputs import outcome
    from odv.experiments.runner import run_scenario
    from odv.experiments.scenario import load_scenario
    from odv.safety.supervisor import FaultEvent

    res = run_scenario(load_scenario("E2", ["run.duration=0.02"]))
    metrics = compute_metrics(res)
    assert outcome(res, metrics)["status"] == "completed"
    metrics["stability"]["verdict"].update(oscillating=True, reason="torque band power")
    end = outcome(res, metrics)
    assert (end["status"], end["exit_code"], end["reason"]) == ("oscillated", 4,
                                                                "torque band power")
    res.final_mode = "latched"
    res.supervisor_events = [FaultEvent(0.01, "latched", "ref_speed", 0.3, "latched")]
    end = outcome(res, compute_metrics(res))
    assert end["status"] == "stopped" and end["exit_code"] == 5
    assert "ref_speed" in end["reason"]


def test_mujoco_writes_no_log_file_into_the_working_directory(tmp_path, monkeypatch):
    import mujoco

    import odv.robot.model  # noqa: F401 - configures MuJoCo's log

    monkeypatch.chdir(tmp_path)
    m = mujoco.MjModel.from_xml_string(
        "<mujoco><worldbody><body><freejoint/><geom size='0.1'/></body></worldbody></mujoco>")
    d = mujoco.MjData(m)
    d.qpos[0] = np.nan
    mujoco.mj_step(m, d)
    assert d.warning[mujoco.mjtWarning.mjWARN_BADQPOS].number == 1
    assert list(tmp_path.iterdir()) == []


def test_an_unreadable_cache_entry_is_compiled_again(monkeypatch, capsys):
    import pickle

    from numba import njit
    from numba.core import caching

    import odv  # noqa: F401 - guards numba's cache

    def broken(self, key):
        raise pickle.UnpicklingError("pickle data was truncated")

    monkeypatch.setattr(caching.IndexDataCacheFile, "load", broken)

    @njit(cache=True)
    def twice(x):
        return 2.0 * x

    assert twice(3.0) == 6.0
    assert "unreadable (UnpicklingError" in capsys.readouterr().err


def test_an_unwritable_cache_runs_compiled_in_memory(monkeypatch, capsys):
    from numba import njit
    from numba.core import caching

    import odv  # noqa: F401

    def read_only(self, sig, data):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(caching.Cache, "_save_overload", read_only)
    monkeypatch.setattr(caching.Cache, "_load_overload", lambda self, sig, ctx: None)

    @njit(cache=True)
    def thrice(x):
        return 3.0 * x

    assert thrice(2.0) == 6.0
    assert "not writable (PermissionError" in capsys.readouterr().err


@pytest.mark.parametrize("kind", ["file", "below a file"])
def test_numba_cache_dir_that_numba_cannot_use_keeps_the_cache_beside_the_sources(
        tmp_path, monkeypatch, capsys, kind):
    """NUMBA_CACHE_DIR naming a file (or a path below one): numba caches beside odv's
    sources then, so odv's stamp of the sources is read there and a cache that is fresh
    stays (it was removed at every start, every kernel compiled again: a minute a run)."""
    import odv.compiled as C

    tree = tmp_path / "__pycache__"
    tree.mkdir()
    kernel = tree / "cycle.cycle_step-130.py311.nbi"
    kernel.write_bytes(b"")
    (tree / "odv_sources.sha1").write_text("the digest")
    monkeypatch.setattr(C, "IN_TREE", tree)
    monkeypatch.setattr(C, "_sources_digest", lambda: "the digest")
    monkeypatch.setattr(C, "cache_files", lambda roots=None: [kernel])
    monkeypatch.setattr(C, "_warned", set())
    (tmp_path / "a_file").write_text("")
    env = tmp_path / "a_file" if kind == "file" else tmp_path / "a_file" / "numba"
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(env))
    assert C.cache_dir() == tree
    assert C.ensure_fresh_cache() is False and kernel.exists()
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"warning: odv: NUMBA_CACHE_DIR={env} is not a directory numba can "
                   f"create: numba caches in {tree} instead"]
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "new"))  # numba creates it
    assert C.cache_dir() == tmp_path / "new"


def test_a_process_with_its_own_numba_cache_dir_leaves_the_cache_beside_the_sources(
        tmp_path, monkeypatch):
    """A new NUMBA_CACHE_DIR has no stamp of the sources yet: its stale kernels go, but the
    cache beside the sources, which other processes use, stays (it was dropped too, and the
    next run there compiled every kernel again: a benchmark's start-up measured in a
    temporary cache cost the next odv simulate 66 s)."""
    import odv.compiled as C

    src = tmp_path / "odv"
    (src / "__pycache__").mkdir(parents=True)
    beside = src / "__pycache__" / "cycle.cycle_step-130.py311.nbi"
    beside.write_bytes(b"kernel")
    own = tmp_path / "cache"
    (own / "odv").mkdir(parents=True)
    stale = own / "odv" / "cycle.cycle_step-130.py311.nbi"
    stale.write_bytes(b"old kernel")
    monkeypatch.setattr(C, "SOURCES", src)
    monkeypatch.setattr(C, "IN_TREE", src / "__pycache__")
    monkeypatch.setattr(C, "_sources_digest", lambda: "the digest")
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(own))
    assert C.ensure_fresh_cache() is True
    assert beside.exists() and not stale.exists()
    assert (own / "odv_sources.sha1").read_text() == "the digest"
    assert C.ensure_fresh_cache() is False


def _start(args: list[str], tmp_path: Path, wait_for: str) -> subprocess.Popen:
    """odv in a subprocess (its own process group), once ``wait_for`` is on its stderr."""
    err = tmp_path / "stderr.txt"
    proc = subprocess.Popen([sys.executable, "-m", "odv", *args], cwd=tmp_path,
                            stdout=subprocess.DEVNULL, stderr=err.open("w"),
                            start_new_session=True)
    deadline = time.monotonic() + 120
    while wait_for not in err.read_text():
        assert proc.poll() is None, err.read_text()
        assert time.monotonic() < deadline, err.read_text()
        time.sleep(0.05)
    return proc


@pytest.mark.parametrize("signum,code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_signal_during_a_run_exits_128_plus_it_and_removes_the_partial_output(
        tmp_path, monkeypatch, capsys, signum, code):
    import odv.experiments.runner as R

    real = R.run_scenario

    def signalled(scenario, progress=None, faults=()):
        result = real(scenario, progress, faults)
        signal.raise_signal(signum)
        return result

    monkeypatch.setattr(R, "run_scenario", signalled)
    assert main(["simulate", "E2", *SHORT, "--out", str(tmp_path / "run")]) == code
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert err.strip().splitlines()[-1] == f"odv: stopped by {signal.Signals(signum).name}"
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("command", [["-m", "odv"], ["console script"]])
def test_ctrl_c_while_the_command_imports_numba_ends_it_without_a_traceback(tmp_path, command):
    """The signal lands while numba loads (its libraries appear in the process's maps): before
    the command's own handlers exist, after odv's first lines."""
    script = Path(sys.executable).with_name("odv")
    if command == ["console script"]:
        if not script.exists():
            pytest.skip("odv is not installed as a console script beside this Python")
        command = [str(script)]
    proc = subprocess.Popen([sys.executable, *command, "simulate", "E2", "--out", "run"],
                            cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            start_new_session=True)
    maps = Path(f"/proc/{proc.pid}/maps")
    deadline = time.monotonic() + 60
    while True:
        try:
            if "numba" in maps.read_text():
                break
        except (FileNotFoundError, ProcessLookupError):
            pass
        assert proc.poll() is None and time.monotonic() < deadline
        time.sleep(0.002)
    proc.send_signal(signal.SIGINT)
    err = proc.communicate(timeout=60)[1].decode()
    assert proc.returncode == 130, err
    assert "Traceback" not in err and err.strip().splitlines()[-1] == "odv: stopped by SIGINT"
    assert list(tmp_path.iterdir()) == []


def test_importing_odv_leaves_the_programs_sigint_handler_alone():
    r = subprocess.run([sys.executable, "-c", "import signal, odv; print(signal.getsignal("
                        "signal.SIGINT) is signal.default_int_handler)"],
                       capture_output=True, text=True, timeout=60)
    assert r.stdout.strip() == "True", r.stderr


def test_sigterm_stops_a_long_simulation(tmp_path):
    proc = _start(["simulate", "E2", "--set", "run.duration=600", "--out", "run"], tmp_path,
                  "simulate E2: 1%")
    proc.send_signal(signal.SIGTERM)  # inside the compiled loop: handled between two chunks
    assert proc.wait(timeout=30) == 143
    err = (tmp_path / "stderr.txt").read_text()
    assert "Traceback" not in err
    assert err.strip().splitlines()[-1] == "odv: stopped by SIGTERM"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["stderr.txt"]


@pytest.mark.parametrize("signum,code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_signal_while_the_figures_are_drawn_leaves_no_output_and_no_process(
        tmp_path, signum, code):
    """odv simulate draws its figures in a child process: a signal then (SIGINT as a
    terminal sends it, to both; SIGTERM to odv alone) ends both, the partial output
    removed."""
    proc = _start(["simulate", "E2", "--set", "run.duration=2", "--out", "run"], tmp_path,
                  "simulate E2: done")
    if signum == signal.SIGINT:
        os.killpg(proc.pid, signum)
    else:
        proc.send_signal(signum)
    assert proc.wait(timeout=30) == code
    err = (tmp_path / "stderr.txt").read_text()
    assert "Traceback" not in err
    assert err.strip().splitlines()[-1] == f"odv: stopped by {signal.Signals(signum).name}"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["stderr.txt"]
    assert _session(proc) == []


def test_a_failure_drawing_the_figures_is_one_line_and_nothing_is_written(tmp_path):
    """An error in the figures' child process: one line, exit 1 (not the input's), no
    output directory."""
    code = ("import sys\n"
            "import odv.experiments.figures as F\n"
            "def broken(result):\n"
            "    raise ValueError('no room for the legend')\n"
            "F.fig13_png = broken\n"
            "from odv.cli.main import main\n"
            "sys.exit(main(['simulate', 'E2', '--set', 'run.duration=0.2', '--out', 'run']))\n")
    p = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True,
                       text=True, timeout=120)
    assert p.returncode == 1
    last = p.stderr.strip().splitlines()[-1]
    assert last.startswith("error: write_figures failed in its child process: ValueError: "
                           "no room for the legend (")
    assert "Traceback" not in p.stderr
    assert list(tmp_path.iterdir()) == []


def test_ctrl_c_stops_reproduce_and_its_workers(tmp_path):
    proc = _start(["reproduce", "--quick", "--out", "res"], tmp_path, "[2/")
    deadline = time.monotonic() + 60
    while len(_session(proc)) < 3:  # odv, multiprocessing's tracker, a worker running E1
        assert proc.poll() is None and time.monotonic() < deadline
        time.sleep(0.1)
    time.sleep(0.5)
    os.killpg(proc.pid, signal.SIGINT)  # as a terminal does: odv and every worker
    assert proc.wait(timeout=30) == 130
    err = (tmp_path / "stderr.txt").read_text()
    assert "Traceback" not in err and err.strip().endswith("odv: stopped by SIGINT")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["stderr.txt"]
    deadline = time.monotonic() + 10
    while _session(proc) and time.monotonic() < deadline:  # the tracker exits on its own
        time.sleep(0.1)
    assert _session(proc) == []


def _session(proc: subprocess.Popen) -> list[str]:
    """The processes of ``proc``'s session (it and the pool it started)."""
    out = subprocess.run(["pgrep", "-s", str(proc.pid)], capture_output=True, text=True)
    return out.stdout.split()


@pytest.mark.parametrize("signum,code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_signal_inside_a_callback_from_c_still_stops_the_command(monkeypatch, capsys, signum,
                                                                   code):
    """A signal whose handler runs inside a callback from C (numba's compiler calls Python
    while it loads a kernel from the cache) raises there, where Python drops the exception
    ("Exception ignored on calling ctypes callback function"): the command must stop all the
    same, with its one line and 128 + the signal."""
    import ctypes

    import odv.compiled as C

    ran_on = []

    def command() -> int:
        ctypes.CFUNCTYPE(None)(lambda: signal.raise_signal(signum))()
        for _ in range(100):  # the work that follows, in Python
            time.sleep(0.002)
        ran_on.append(True)
        return 0

    monkeypatch.setattr(C, "main", command)
    previous = signal.getsignal(signal.SIGALRM)
    assert main(["compile"]) == code
    err = capsys.readouterr().err
    assert "Exception ignored" not in err and "Traceback" not in err
    assert err.strip().splitlines()[-1] == f"odv: stopped by {signal.Signals(signum).name}"
    assert ran_on == []
    assert signal.getsignal(signal.SIGALRM) is previous


@pytest.mark.parametrize("signum,code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_signal_while_an_extension_module_initialises_stops_the_command(monkeypatch, capsys,
                                                                        signum, code):
    """A signal while a compiled extension initialises (``import mujoco``: pybind11 turns
    the KeyboardInterrupt into "ImportError: initialization failed", from it) is the
    interrupt: its one line and 128 + the signal, no traceback."""
    import odv.compiled as C

    def command() -> int:
        try:
            signal.raise_signal(signum)
        except KeyboardInterrupt as exc:
            raise ImportError("initialization failed") from exc
        return 0

    monkeypatch.setattr(C, "main", command)
    assert main(["compile"]) == code
    err = capsys.readouterr().err
    assert err.strip().splitlines() == [f"odv: stopped by {signal.Signals(signum).name}"]
