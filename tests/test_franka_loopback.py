"""End to end on loopback: franky-sim's FR3 (the libfranka protocol) with odv's object, F/T
sensor (Net F/T RDT emulator) and operator, driven by odv's loop through pylibfranka: E2_3D
on the FR3.

Skipped without ``pip install 'odv[franka-sim]'`` (pylibfranka, franky-sim). One scene server
for the module (127.x.y.z only); every test stops what it started. The per-period compute and
round-trip times are printed (``pytest -s``), never asserted.
"""

import contextlib
import os
import signal
import socket
import struct
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

pytest.importorskip("pylibfranka", reason="needs pylibfranka (pip install 'odv[franka-sim]')")
pytest.importorskip("franky_sim", reason="needs franky-sim (pip install 'odv[franka-sim]')")

from _stop_bounds import stop_figures  # noqa: E402
from odv.driver.franka import FrankaRobot, RobotError, check_model  # noqa: E402
from odv.driver.franky_scene import (  # noqa: E402
    FT_OFFSET,
    loopback_args,
    loopback_scenario,
    served,
)
from odv.driver.loop import HELD_QD, MODES, DriverParams, run_driver  # noqa: E402
from odv.driver.mount import MountedSensor, SensorMount, load_mount  # noqa: E402
from odv.driver.netft import NetFTClient, NetFTConfig  # noqa: E402
from odv.driver.sim import SimRobot, SimSensor  # noqa: E402
from odv.experiments.runner import make_cycle  # noqa: E402

DURATION = 1.5  # s: the operator's first turn of the disc (E2_3D on the FR3)


@contextlib.contextmanager
def _serve(*extra):
    """A franky-sim scene of LOOPBACK (``extra``: more of its arguments), on loopback only,
    stopped after."""
    with served(*extra) as info:
        assert info["robot"].startswith("127.") and "//127.0.0.1:" in info["ft"]
        yield info


@pytest.fixture(scope="module")
def scene():
    with _serve() as info:
        yield info


def _connect(scene):
    robot = FrankaRobot(scene["robot"], realtime=False)
    client = NetFTClient(NetFTConfig.from_url(scene["ft"]))
    client.start()
    return robot, client


def _report(name, res):
    c, r = res.compute * 1e6, res.period[1:] * 1e6
    q = (50, 90, 99, 100)
    print(f"\n{name}: compute (us) " + ", ".join(f"p{x} {np.percentile(c, x):.0f}" for x in q)
          + "; round trip (us) " + ", ".join(f"p{x} {np.percentile(r, x):.0f}" for x in q))


def test_model_check_and_rendering_agree_with_the_simulator(scene):
    sc = loopback_scenario(DURATION)
    # odv's in-process run of the same scenario (the driver loop on odv's plant)
    sim = SimRobot(sc)
    ref = run_driver(sim.cycle, sim, SimSensor(sim),
                     DriverParams(duration=DURATION, tare_time=0.0, deadline=1e9),
                     sc.supervisor)
    robot, client = _connect(scene)
    try:
        cycle = make_cycle(sc)
        check = check_model(robot, cycle.robot)
        # odv's fr3.xml and libfranka's model (franky-sim's URDF) are the same arm
        assert check["position_m"] < 1e-4 and check["rotation_rad"] < 1e-3
        assert check["jacobian_rel"] < 1e-3 and check["mass_rel"] < 0.02
        assert check["gravity_Nm"] < 0.02 * check["gravity_max_Nm"]
        res = run_driver(cycle, robot, MountedSensor(client, SensorMount()),
                         DriverParams(duration=DURATION, tare_time=0.1, deadline=0.01),
                         sc.supervisor)
    finally:
        client.close()
        robot.close()
    _report("franky-sim loop", res)
    assert not res.failed and res.stop_reason == "", res.stop_reason
    # the tare removed the emulated sensor's offset (the load on it is minus ^E F_m)
    np.testing.assert_allclose(res.bias, -FT_OFFSET, atol=0.3)
    fr, fs = res.figures(), ref.figures()
    print("franky-sim", fr, "\nodv", fs)
    for key in ("excursion_rms_m", "excursion_peak_m", "operator_force_rms_N"):
        assert abs(fr[key] - fs[key]) <= 0.10 * abs(fs[key]), (key, fr[key], fs[key])
    assert (res.mode[: int(DURATION / 0.001)] == MODES.index("normal")).all()


def test_silent_sensor_and_dry_run_through_the_cli(scene, tmp_path):
    base = [sys.executable, "-m", "odv", "run", *loopback_args(), "--robot", "franka",
            "--robot-host", scene["robot"], "--realtime", "ignore", "--dry-run"]
    (tmp_path / "mount.toml").write_text(MOUNT)
    r = subprocess.run(base + ["--ft", scene["ft"], "--ft-mount", str(tmp_path / "mount.toml")],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert "nothing moved" in r.stdout and "0 lost, 0 flagged faulty by the sensor" in r.stdout
    assert "mount: S at 0.03 -0.02 -0.05 m from E, rpy 0.4 -0.3 1.2 rad, sign -1" in r.stdout
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    r = subprocess.run(base + ["--ft", f"netft://127.0.0.1:{port}?timeout=0.2"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    assert r.stderr == (f"error: F/T sensor at 127.0.0.1:{port} sent no RDT sample within "
                        "0.2 s\n")


def test_killing_the_ft_stream_trips_the_supervisor_and_holds(scene):
    sc = loopback_scenario(1.2)
    robot, client = _connect(scene)
    cycle = make_cycle(sc)
    killed = {}

    def kill(k, t):
        if k == 750:  # mid-turn, at the operator's highest speed
            os.kill(scene["process"].pid, signal.SIGUSR1)
            killed["t"] = t
    try:
        res = run_driver(cycle, robot, MountedSensor(client, SensorMount()),
                         DriverParams(duration=1.2, tare_time=0.05, deadline=0.01),
                         sc.supervisor, on_period=kill)
    finally:
        client.close()
        robot.close()
        os.kill(scene["process"].pid, signal.SIGUSR2)  # the sensor back for the next test
    _report("franky-sim loop, F/T killed", res)
    stale = [e for e in res.events if e.cause == "ft_stale" and e.kind == "fault"]
    assert stale, res.events
    t_detect = stale[0].time
    after = res.t >= t_detect
    assert (res.mode[after] != MODES.index("normal")).all()  # stopped from the detection on
    # stale after stale_cycles periods without a sample (+ the signal's and the last
    # datagram's way); the stop's torque goes out in the detection's own period
    assert 0.0 < t_detect - killed["t"] <= (sc.supervisor.stale_cycles + 3) * 0.001
    st = stop_figures(res, cycle.robot, sc, t_detect, "holding")
    k = st["k"]
    assert res.mode[k] == MODES.index("stopping") and (res.mode[:k] == 0).all()
    # at rest (every joint below HELD_QD for 50 ms) within what physics allows for this very
    # stop: the FR3's datasheet joint limits (its model file's) from the joint speeds at the
    # detection, plus the first command's period and the joint loop's lag
    held = st["rest"]
    print(f"F/T killed at {killed['t']:.3f} s, stale detected at {t_detect:.3f} s (the stop's "
          f"torque in that period), fastest joint {np.abs(st['qd0']).max():.3f} rad/s: bound "
          f"{st['bound'] * 1e3:.1f} ms, at rest (< {HELD_QD} rad/s) "
          f"{held * 1e3 if held is not None else float('nan'):.0f} ms after the detection "
          f"(allowed {(st['bound'] + st['allowance']) * 1e3:.1f} ms); events {res.events}")
    assert held is not None and st["lower"] <= held <= st["bound"] + st["allowance"]
    # held: E stays where the joints are held while the supervisor holds (the operator still
    # pulls on a stiff arm; in the loop's own hold after the run its turn goes on and bends
    # the arm more)
    held_E = res.p_E[(res.t >= t_detect + held) & (res.mode == MODES.index("holding"))]
    drift = np.linalg.norm(held_E - held_E[0], axis=1)
    print(f"E within {drift.max() * 1e3:.2f} mm of the held pose")
    assert drift.max() < 0.001


MOUNT = """# a sensor 6 cm from E, turned (what odv run --ft-mount takes)
p_ES_E = [0.03, -0.02, -0.05]
rpy_ES = [0.4, -0.3, 1.2]
sign = -1.0
"""


def test_a_moved_sensor_gives_the_same_wrench_at_E(tmp_path):
    """The MuJoCo F/T sensor moved to S (the scene's --ft-mount) and the same mount given to
    the loop: the wrench at E is the one the sensor at E gives (the same wrench shifted,
    eq. 13, computed by MuJoCo at S and by odv back to E), tare included."""
    path = tmp_path / "mount.toml"
    path.write_text(MOUNT)
    mount = load_mount(path)
    sc = loopback_scenario(0.5)

    def run(info, m):
        robot, client = _connect(info)
        try:
            return run_driver(make_cycle(sc), robot, MountedSensor(client, m),
                              DriverParams(duration=0.5, tare_time=0.1, deadline=0.01),
                              sc.supervisor)
        finally:
            client.close()
            robot.close()
    with _serve() as at_E:  # both scenes fresh: the arm at rest at q0
        ref = run(at_E, SensorMount())
    with _serve("--ft-mount", str(path)) as moved:
        res = run(moved, mount)
    assert not ref.stop_reason and not res.stop_reason
    # the end of the run, mid-turn: the supervisor's joint stop, then the hold; no joint
    # speeds up, at rest and the force at the hand within the physics bounds of that stop
    # (tests/_stop_bounds.py)
    for r in (ref, res):
        (stop,) = (e for e in r.events if e.kind == "stop")
        st = stop_figures(r, make_cycle(sc).robot, sc, stop.time, "hold")
        print(f"\nend of run at {stop.time:.3f} s (period {st['k']} of {r.n}), fastest joint "
              f"{np.abs(st['qd0']).max():.3f} rad/s: at rest "
              f"{st['rest'] * 1e3:.0f} ms (bound {st['bound'] * 1e3:.1f} ms), joints at most "
              f"{st['speedup']:+.4f} rad/s over their speed at the end, force at the hand "
              f"changed by {st['force_change']:.2f} N (bound {st['force_bound']:.2f} N)")
        assert st["lower"] <= st["rest"] <= st["bound"] + st["allowance"]
        assert st["speedup"] <= st["speedup_bound"]
        assert st["force_change"] <= st["force_bound"]
    # the emulated offset is the sensor's, in S: the mount carries it to E (at E: -offset)
    np.testing.assert_allclose(res.bias, mount.matrix() @ FT_OFFSET, atol=0.3)
    # on the robot's clock from each run's start (the operator's plan starts with it)
    t = ref.t - ref.t[0]
    F = np.column_stack([np.interp(t, res.t - res.t[0], res.F_m_E[:, i]) for i in range(6)])
    scale = np.abs(ref.F_m_E).max(axis=0)  # per component, over the operator's pull
    d = np.abs(F - ref.F_m_E)
    # the operator's grip (the first ~10 ms, 4 N in 5 ms) and the loop's stop and hold after
    # the run are transients, and the two runs' clocks start within a period of
    # each other; in between, over the rendering, the wrench at E agrees
    render = (t >= 0.02) & (t < sc.run.duration)
    err = d[render].max(axis=0)
    print(f"\nmoved sensor vs at E: |dF| over the rendering up to {np.round(err, 3)}, p99 "
          f"{np.round(np.percentile(d[render], 99, axis=0), 3)}; in the transients up to "
          f"{np.round(d[~render].max(axis=0), 2)} (N, N m) of {np.round(scale, 2)}")
    assert (err <= 0.03 * scale + 0.1).all()
    # without the mount the same readings are far off (the test can fail)
    wrong = (SensorMount().matrix() @ np.linalg.inv(mount.matrix()) @ F.T).T
    assert (np.abs(wrong - ref.F_m_E).max(axis=0) > 0.2 * scale).any()


class _WrongVersionServer:
    """Answers libfranka's Connect with 'incompatible library version' (127.0.0.x:1337)."""

    def __init__(self):
        for last in range(200, 250):
            s = socket.socket()
            try:
                s.bind((f"127.0.0.{last}", 1337))
                break
            except OSError:
                s.close()
        else:
            pytest.skip("no free loopback address for the fake robot")
        s.listen(1)
        self.sock, self.host = s, f"127.0.0.{last}"
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    def _serve(self):
        while True:  # odv probes the port first (a connection that sends nothing)
            try:
                c, _ = self.sock.accept()
            except OSError:
                return
            with c:
                c.settimeout(5)
                head = c.recv(12, socket.MSG_WAITALL)
                if len(head) < 12:
                    continue
                cmd, cid, size = struct.unpack("<III", head)
                c.recv(size - 12, socket.MSG_WAITALL)  # the client's version and UDP port
                c.sendall(struct.pack("<III", cmd, cid, 12 + 8) + struct.pack("<HH4x", 1, 1))
                time.sleep(0.5)
                return

    def close(self):
        self.sock.close()
        self.thread.join(timeout=2)


def _scheduling():
    return os.sched_getscheduler(0), os.sched_getparam(0)


def test_a_closed_robot_leaves_the_threads_scheduling_as_it_was(scene):
    """libfranka raises its caller to SCHED_FIFO 99 for the session, with real time ignored
    too; once the robot is closed, the thread and the processes it starts are at their own
    policy again."""
    before = _scheduling()
    robot = FrankaRobot(scene["robot"], realtime=False)
    robot.close()
    assert _scheduling() == before
    child = subprocess.run([sys.executable, "-c", "import os; print(os.sched_getscheduler(0))"],
                           capture_output=True, text=True, timeout=60, check=True)
    assert int(child.stdout) == before[0]


def test_wrong_protocol_version_is_one_line():
    server = _WrongVersionServer()
    try:
        r = subprocess.run([sys.executable, "-m", "odv", "run", "fr3_mass", "--robot", "franka",
                            "--robot-host", server.host, "--ft", "netft://127.0.0.1",
                            "--realtime", "ignore", "--dry-run"],
                           capture_output=True, text=True, timeout=60)
    finally:
        server.close()
    assert r.returncode == 2, r.stderr
    assert r.stderr.startswith(f"error: robot {server.host}: wrong libfranka protocol version")
    assert r.stderr.count("\n") == 1 and "Traceback" not in r.stderr


def test_a_protocol_error_ends_the_run_cleanly(scene):
    """The robot's server dies mid-run (last: it takes the module's scene down)."""
    sc = loopback_scenario(1.0)
    robot, client = _connect(scene)

    def die(k, t):
        if k == 100:
            scene["process"].kill()
    try:
        res = run_driver(make_cycle(sc), robot, MountedSensor(client, SensorMount()),
                         DriverParams(duration=1.0, tare_time=0.05, deadline=0.01),
                         sc.supervisor, on_period=die)
    finally:
        client.close()
        robot.close()
    scene["process"].wait(timeout=10)
    assert res.failed and 100 <= res.n < 1000
    assert res.stop_reason.startswith(f"robot {scene['robot']}: ")
    assert "\n" not in res.stop_reason
    with pytest.raises(RobotError):
        robot.read()
