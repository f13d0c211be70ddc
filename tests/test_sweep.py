"""odv sweep: Dask distributed with a worker killed mid-sweep, resume, malformed specs.

A sweep's dataset must hold each point exactly once and equal a serial run of the same spec
point by point (the noise is seeded per point), whatever happened to the workers.
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("distributed")
pytest.importorskip("pyarrow")

from odv.cli.main import main  # noqa: E402
from odv.sweep import load_spec, read_points, run_sweep, start_sweep  # noqa: E402

SCALED = ('scale = ["virtual_object.inertia_G", "virtual_object.K_P", "virtual_object.D_P", '
          '"virtual_object.K_Theta", "virtual_object.D_Theta"]')
# 5 delays x 2 virtual masses x 2 estimators = 20 short runs of E1 (0.3 s simulated each)
SPEC_20 = f"""
name = "e1_short"
scenario = "E1"
set = ["run.duration=0.3"]
metrics = ["tracking.position_rms_m", "estimate.fz.nrms_raw", "torque.peak_abs_Nm"]

[[parameters]]
key = "sensor.delay_samples"
values = [0, 5, 10, 20, 40]
unit = "control periods"

[[parameters]]
key = "virtual_object.mass"
values = [15.0, 0.5]
unit = "kg"
{SCALED}

[[parameters]]
key = "observer.method"
values = ["dob", "easy"]
"""


def _spec(tmp_path: Path, text: str, name: str = "spec.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def _rows(out: Path) -> list[dict]:
    """The dataset's rows without the wall time (the one column a rerun may change)."""
    rows = read_points(out).to_pylist()
    for r in rows:
        del r["elapsed_s"]
    return rows


def _same(a: list[dict], b: list[dict]) -> bool:
    def eq(x, y):
        if isinstance(x, float) and isinstance(y, float) and math.isnan(x) and math.isnan(y):
            return True
        return x == y

    return len(a) == len(b) and all(ra.keys() == rb.keys() and all(eq(ra[k], rb[k]) for k in ra)
                                    for ra, rb in zip(a, b, strict=True))


def _odv(args: list[str]) -> int:
    """odv's exit code (argparse's usage errors exit through SystemExit)."""
    try:
        return main(args)
    except SystemExit as exc:
        return int(exc.code or 0)


def _start(args: list[str], log: Path) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", *args], stdout=log.open("w"),
                            stderr=subprocess.STDOUT, start_new_session=True)


def _wait_for(cond, timeout: float, what: str) -> None:
    t_end = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > t_end:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.05)


@pytest.fixture
def cluster(tmp_path):
    """A Dask scheduler and two single-thread workers on 127.0.0.1, without nannies (a
    killed worker stays dead); stopped afterwards."""
    from distributed import Client

    sched_file = tmp_path / "scheduler.json"
    procs = [_start(["distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port", "0",
                     "--no-dashboard", "--scheduler-file", str(sched_file)],
                    tmp_path / "scheduler.log")]
    try:
        _wait_for(sched_file.exists, 60, "the scheduler")
        for name in ("A", "B"):
            procs.append(_start(["distributed.cli.dask_worker", "--scheduler-file",
                                 str(sched_file), "--nthreads", "1", "--no-nanny",
                                 "--no-dashboard", "--host", "127.0.0.1", "--name", name],
                                tmp_path / f"worker{name}.log"))
        client = Client(scheduler_file=str(sched_file), set_as_default=False)
        client.wait_for_workers(2, timeout=60)
        yield client, procs
        client.close()
    finally:
        for p in procs:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGTERM)
        for p in procs:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()


def test_killed_worker_points_rerun_elsewhere_and_equal_serial(tmp_path, cluster):
    from distributed.diagnostics.plugin import WorkerPlugin

    client, procs = cluster
    spec = load_spec(_spec(tmp_path, SPEC_20))
    assert spec.n_points == 20
    out = tmp_path / "dist"
    record = tmp_path / "killed.json"

    class KillAInItsSecondPoint(WorkerPlugin):
        """Worker A sends itself SIGKILL as it starts a point, having finished one: decided
        in A's own state machine, so the kill lands on a point in progress however fast the
        points run and however the machine schedules the client (a killer polling from the
        client saw whole sweeps end between two looks)."""

        def setup(self, worker) -> None:
            self.on_a, self.finished = worker.name == "A", 0

        def transition(self, key, start, finish, **kwargs) -> None:
            if not self.on_a:
                return
            self.finished += (start, finish) == ("executing", "memory")
            if finish == "executing" and self.finished:
                stored = len(list((out / "points").glob("part-*.parquet")))
                record.write_text(json.dumps({"key": key, "stored": stored}))
                os.kill(os.getpid(), signal.SIGKILL)

    client.register_plugin(KillAInItsSecondPoint(), name="kill-a")
    summary = run_sweep(spec, out, scheduler=client.scheduler.address, flush_s=0.0)
    assert procs[1].wait(timeout=10) == -signal.SIGKILL, "worker A was not killed"
    killed = json.loads(record.read_text())  # the point A held, the rows stored by then
    assert (summary.ran, summary.failed, summary.lost) == (20, 0, 0), (killed, summary)

    rows = _rows(out)
    assert len(rows) == 20 and len({r["point_id"] for r in rows}) == 20, killed
    assert all(r["outcome"] in ("stable", "unstable") for r in rows)

    serial = tmp_path / "serial"
    run_sweep(spec, serial, serial=True)
    assert _same(rows, _rows(serial))
    # the seeds differ from point to point, so the noise does
    assert len({r["seed"] for r in rows}) == 20


def test_resume_runs_only_missing_points_and_keeps_rows(tmp_path):
    text = SPEC_20.replace("values = [0, 5, 10, 20, 40]", "values = [0, 5]").replace(
        "values = [15.0, 0.5]", "values = [15.0]")
    spec = load_spec(_spec(tmp_path, text))
    out = tmp_path / "out"

    def stop_after_two(done: int, failed: int, remaining: int) -> None:
        if done == 2:
            raise KeyboardInterrupt  # as Ctrl-C would

    with pytest.raises(KeyboardInterrupt):
        run_sweep(spec, out, serial=True, progress=stop_after_two)
    first = read_points(out).to_pylist()
    assert len(first) == 2  # the finished points were kept

    again = run_sweep(spec, out, serial=True)
    assert (again.skipped, again.ran) == (2, 2)
    rows = read_points(out).to_pylist()
    assert len(rows) == 4 and len({r["point_id"] for r in rows}) == 4
    assert {r["point_id"]: r["elapsed_s"] for r in first}.items() <= \
        {r["point_id"]: r["elapsed_s"] for r in rows}.items()  # not rerun

    assert run_sweep(spec, out, serial=True).ran == 0
    # more values: only the new points run
    wider = load_spec(_spec(tmp_path, text.replace("values = [0, 5]", "values = [0, 5, 10]"),
                            "wider.toml"))
    more = run_sweep(wider, out, serial=True)
    assert (more.skipped, more.ran) == (4, 2)
    assert [r["point_index"] for r in read_points(out).to_pylist()] == list(range(6))


def test_a_sweep_on_the_callers_process_pool_equals_a_serial_one(tmp_path):
    """odv reproduce runs its sweeps on the pool of worker processes it runs everything on."""
    from odv.experiments.pool import workers

    text = SPEC_20.replace("values = [0, 5, 10, 20, 40]", "values = [0, 40]")
    spec = load_spec(_spec(tmp_path, text))
    with workers(2) as pool:
        summary = run_sweep(spec, tmp_path / "pool", pool=pool)
    assert (summary.ran, summary.failed, summary.lost) == (8, 0, 0)
    run_sweep(spec, tmp_path / "serial", serial=True)
    assert _same(_rows(tmp_path / "pool"), _rows(tmp_path / "serial"))
    with workers(2) as pool:  # queued without waiting (odv reproduce), other work behind it
        finish = start_sweep(spec, tmp_path / "queued", pool)
        other = pool.apply_async(sum, ([1, 2],))
        summary = finish()
        assert other.get() == 3
    assert (summary.ran, summary.failed, summary.lost) == (8, 0, 0)
    assert _same(_rows(tmp_path / "queued"), _rows(tmp_path / "serial"))
    assert start_sweep(spec, tmp_path / "serial", None)().ran == 0  # no pool: in-process


def test_cli_sweep_and_maps(tmp_path, capsys):
    """The command on a local cluster of one worker, then --plot from the finished dataset."""
    text = SPEC_20.replace("values = [0, 5, 10, 20, 40]", "values = [0, 40]").replace(
        'values = ["dob", "easy"]', 'values = ["dob"]').replace(
        'metrics = ["tracking.position_rms_m"', 'metrics = ["fidelity.hand_path_nrms", '
        '"tracking.position_rms_m"')
    spec = _spec(tmp_path, text)
    out = tmp_path / "cli"
    assert main(["sweep", str(spec), "--out", str(out), "--workers", "1"]) == 0
    assert "4 points, 0 already done, 4 run on 1 Dask workers" in capsys.readouterr().out
    assert main(["sweep", str(spec), "--out", str(out), "--serial", "--plot", "--x",
                 "sensor.delay_samples", "--y", "virtual_object.mass"]) == 0
    printed = capsys.readouterr().out
    assert "4 already done, 0 run" in printed
    png = out / "map_sensor-delay_samples__virtual_object-mass.png"
    assert f"wrote {png}" in printed and png.read_bytes()[:4] == b"\x89PNG"
    rows = read_points(out).to_pylist()
    assert all(0.0 < r["fidelity.hand_path_nrms"] < 10.0 for r in rows
               if r["outcome"] == "stable")


BAD = [
    ("unknown_top_key", "seed = 0", "sed = 0", "sed: unknown key; did you mean 'seed'?"),
    ("no_scenario", 'scenario = "E1"', "", "scenario: must name the base scenario"),
    ("missing_scenario", 'scenario = "E1"', 'scenario = "nope.toml"', "nope.toml"),
    ("unknown_scenario_key", 'key = "observer.method"', 'key = "observer.metod"',
     "observer.metod: unknown key; did you mean 'method'?"),
    ("bad_value", "values = [15.0, 0.5]", "values = [15.0, -0.5]",
     "virtual_object.mass: must be > 0"),
    ("bad_string_value", 'values = ["dob", "easy"]', 'values = ["dob", "magic"]',
     "observer.method"),
    ("empty_values", 'values = ["dob", "easy"]', "values = []", "must be a non-empty list"),
    ("mixed_values", 'values = ["dob", "easy"]', 'values = ["dob", 1]', "must all be numbers"),
    ("two_kinds", 'values = ["dob", "easy"]', 'values = ["dob"]\nstart = 1.0',
     "needs exactly one of"),
    ("unknown_metric", '"estimate.fz.nrms_raw"', '"estimate.fz.nrms"', "unknown metric"),
    ("param_typo", 'unit = "kg"', 'units = "kg"', "unknown key; did you mean 'unit'?"),
    ("bad_scale_key", '"virtual_object.D_Theta"]', '"virtual_object.D_Thet"]',
     "virtual_object.D_Thet"),
    ("samples_without_random", "seed = 0", "seed = 0\nsamples = 3", "samples"),
    ("bad_toml", "seed = 0", "seed = = 0", "invalid TOML"),
    ("huge_grid", "values = [15.0, 0.5]", "start = 1.0\nstop = 2.0\nnum = 2000000000",
     "num: 2e+09 values of one parameter is above the limit of 10000 (each is checked "
     "against the scenario before any run, about 4 ms each; --limit sweep_values=N raises it)"),
    ("huge_list", "values = [15.0, 0.5]",
     "values = [" + ", ".join(str(1.0 + i) for i in range(10_001)) + "]",
     "values: the list's 10001 values of one parameter is above the limit of 10000"),
    ("scale_swept_key", 'key = "observer.method"\nvalues = ["dob", "easy"]',
     'key = "virtual_object.K_P"\nvalues = [[900.0, 900.0, 900.0]]',
     "scale: lists a swept key (a key is either swept or scaled) (got 'virtual_object.K_P')"),
    ("description_table", "seed = 0", "seed = 0\ndescription = {a = 1}",
     "description: must be a string"),
]


@pytest.mark.parametrize("case", BAD, ids=[c[0] for c in BAD])
def test_malformed_spec_one_line_exit_2_nothing_written(tmp_path, capsys, case):
    _, old, new, expect = case
    text = SPEC_20.replace('set = ["run.duration=0.3"]', 'set = ["run.duration=0.3"]\nseed = 0')
    assert old in text
    spec = _spec(tmp_path, text.replace(old, new, 1))
    out = tmp_path / "out"
    t0 = time.perf_counter()
    assert main(["sweep", str(spec), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and "\n" not in err and "Traceback" not in err, err
    assert expect in err, err
    assert not out.exists()
    assert time.perf_counter() - t0 < 30  # refused while checking, not after runs


GRID = """
name = "grid"
scenario = "E1"
{axes}
"""
AXIS = """
[[parameters]]
key = "{key}"
start = 1.0
stop = 2.0
num = {num}
"""


@pytest.mark.parametrize(("axes", "flags", "expect"), [
    ([("virtual_object.mass", 20_000)], [],
     "parameters[virtual_object.mass].num: 20000 values of one parameter is above the limit "
     "of 10000 (each is checked against the scenario before any run"),
    ([("virtual_object.mass", 200), ("observer.mass", 200), ("operator.hand_mass", 200)], [],
     "parameters: the product of the parameters' values (x samples) = 8e+06 points is above "
     "the limit of 1e+06"),
    ([("virtual_object.mass", 20_000)], ["--limit", "sweep_values=20000"],
     "scenario E1: stub: the check started"),
])
def test_an_absurd_sweep_is_refused_before_its_values_are_checked(tmp_path, capsys, monkeypatch,
                                                                  axes, flags, expect):
    """A grid of 20000 values was checked against the scenario once a value (4 ms each, and
    silently) before any run; a product of 8e6 points listed 8e6 jobs in memory."""
    import odv.sweep.spec as S
    from odv.errors import ParameterError

    def stub(*args, **kwargs):
        raise ParameterError("stub", "the check started")

    monkeypatch.setattr(S, "load_scenario", stub)
    spec = _spec(tmp_path, GRID.format(axes="".join(AXIS.format(key=k, num=n) for k, n in axes)))
    assert _odv(["sweep", str(spec), "--out", str(tmp_path / "out"), *flags]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and "\n" not in err and expect in err, err
    assert not (tmp_path / "out").exists()


def test_a_long_check_of_the_values_shows_its_progress(tmp_path, capsys, monkeypatch):
    import odv.sweep.spec as S

    calls = []
    monkeypatch.setattr(S, "load_scenario", lambda *a, **k: calls.append(a))
    spec = _spec(tmp_path, GRID.format(axes=AXIS.format(key="virtual_object.mass", num=300)))
    assert _odv(["sweep", str(spec), "--out", str(tmp_path / "out"), "--plot", "--x",
                 "nope"]) == 2  # refused after the check, before any run
    err = capsys.readouterr().err
    assert "sweep: checking 300 values against the scenario" in err
    assert "done in" in err and err.strip().splitlines()[-1].startswith("error: --x")
    assert len(calls) == 301  # the base, then each value
    seen: list[tuple[int, int]] = []
    S.load_spec(spec, lambda i, n: seen.append((i, n)))
    assert seen[0] == (0, 300) and seen[-1] == (300, 300) and len(seen) == 301


def test_bad_flags_and_another_sweeps_directory(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    text = SPEC_20.replace("values = [0, 5, 10, 20, 40]", "values = [0]").replace(
        "values = [15.0, 0.5]", "values = [15.0]")
    spec = _spec(tmp_path, text)
    out = tmp_path / "out"
    cases = [
        (["--plot", "--x", "run.duration"], "--x: must be a parameter"),
        (["--plot", "--fix", "observer.method=\"magic\""], "--fix"),
        (["--serial", "--workers", "2"], "--serial"),
        (["--workers", "0"], "--workers"),
        (["--plot", "--fix", "virtual_object.mass"], "--fix: must look like key=value"),
        (["--out", ""], "--out: must be a directory path"),  # not the working directory
    ]
    assert _odv(["sweep", "", "--out", str(out)]) == 2  # was ".: must be a TOML file"
    assert capsys.readouterr().err.startswith("error: spec: must be a sweep spec file or a "
                                              "shipped spec's name (delay_mass, ")
    for flags, expect in cases:
        assert _odv(["sweep", str(spec), "--out", str(out), *flags]) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith("error: ") and expect in err and "\n" not in err, err
        assert not out.exists() and not (tmp_path / "points").exists()
    assert main(["sweep", str(spec), "--out", str(out), "--serial"]) == 0
    other = _spec(tmp_path, text.replace('set = ["run.duration=0.3"]',
                                         'set = ["run.duration=0.2"]'), "other.toml")
    assert main(["sweep", str(other), "--out", str(out), "--serial"]) == 2
    assert "holds the results of another sweep" in capsys.readouterr().err
    assert len(read_points(out)) == 2


def test_a_damaged_results_directory_is_refused_before_any_run(tmp_path, capsys):
    text = SPEC_20.replace("values = [0, 5, 10, 20, 40]", "values = [0]").replace(
        "values = [15.0, 0.5]", "values = [15.0]")
    spec = _spec(tmp_path, text)
    damaged = tmp_path / "damaged"
    assert main(["sweep", str(spec), "--out", str(damaged), "--serial"]) == 0
    capsys.readouterr()
    (damaged / "points" / "part-00000000000000000001-1-000001.parquet").write_text("garbage")
    (tmp_path / "meta_dir" / "sweep.json").mkdir(parents=True)
    (tmp_path / "points_file").mkdir()
    (tmp_path / "points_file" / "points").write_text("")
    for out, expect in ((damaged, "holds a part that cannot be read as this sweep's rows"),
                        (tmp_path / "meta_dir", "sweep.json is not a file"),
                        (tmp_path / "points_file", "points is not a directory")):
        before = sorted(out.rglob("*"))
        assert main(["sweep", str(spec), "--out", str(out), "--serial"]) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith("error: ") and expect in err and "\n" not in err, err
        assert sorted(out.rglob("*")) == before


def test_a_3d_sweep_keeps_every_rendered_component_and_the_orientation_metrics(tmp_path):
    """An arm in 3-D renders all six components: a sweep may keep each, the magnitudes and
    the orientation's figures, as the run's metrics.json has them; the SCARA's fx is empty."""
    from odv.experiments.metrics import compute_metrics
    from odv.experiments.runner import run_scenario, simulate_ideal
    from odv.experiments.scenario import load_scenario

    keep = ["estimate.fx.nrms_raw", "estimate.nz.rms_truth", "estimate_norm.force.rms_truth",
            "tracking.orientation_rms_rad", "fidelity.orientation_nrms"]
    text = f"""
name = "arm"
scenario = "E2_3D"
set = ["run.duration=0.3", "sensor.seed=7"]
metrics = {json.dumps(keep)}

[[parameters]]
key = "observer.method"
values = ["dob"]
"""
    run_sweep(load_spec(_spec(tmp_path, text)), tmp_path / "arm", serial=True)
    (row,) = read_points(tmp_path / "arm").to_pylist()
    sc = load_scenario("E2_3D", ["run.duration=0.3", "sensor.seed=7"])
    res = run_scenario(sc)
    m = compute_metrics(res, simulate_ideal(sc))
    for name in keep:
        group, *rest = name.split(".")
        node = m[group]
        for part in rest:
            node = node[part]
        assert row[name] == pytest.approx(node, rel=1e-12) and math.isfinite(row[name])
    scara = text.replace('"E2_3D"', '"E1"').replace('"arm"', '"scara"')
    run_sweep(load_spec(_spec(tmp_path, scara, "scara.toml")), tmp_path / "scara", serial=True)
    (row,) = read_points(tmp_path / "scara").to_pylist()
    assert row["estimate.fx.nrms_raw"] is None and row["estimate.nz.rms_truth"] is None
