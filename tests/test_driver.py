"""The driver layer without a robot: the Net F/T RDT client against its emulator on loopback,
the sensor mount, the driver loop on odv's simulated plant, and ``odv run``'s one-line errors."""

import socket
import struct
import subprocess
import sys

import numpy as np
import pytest

from odv.driver.mount import MountedSensor, SensorMount
from odv.driver.netft import NetFTClient, NetFTConfig, NetFTEmulator, SensorSilent
from odv.errors import ParameterError
from odv.spatial.rotation import rot_z


def test_rdt_round_trip_scales_counts_and_counts_losses():
    cpf, cpt = 1_000_000.0, 500_000.0
    with NetFTEmulator(counts_per_force=cpf, counts_per_torque=cpt) as emu:
        client = NetFTClient(NetFTConfig.from_url(emu.url))
        assert "127.0.0.1" == emu.host
        emu.publish(np.zeros(6))  # nobody asked yet: nothing is sent
        import threading
        import time

        def stream() -> None:  # the emulator streams once asked; start() waits for a sample
            while not emu.streaming:
                time.sleep(0.001)
            emu.publish(np.zeros(6))
        th = threading.Thread(target=stream)
        th.start()
        client.start()
        th.join()
        w = np.array([1.25, -2.5, 9.81, 0.125, -0.0625, 0.5])
        emu.publish(w)
        assert client.wait(1.0)
        # counts are integers: the reading is w to within half a count
        np.testing.assert_allclose(client.wrench, w, atol=0.5 / cpt)
        # the datagram as ATI documents it: big-endian, 3 x uint32 then 6 x int32 counts
        seq0 = client.seq
        emu.skip(3)  # three datagrams lost on the way
        emu.publish(2 * w)
        assert client.wait(1.0)
        assert client.seq == seq0 + 4 and client.lost == 3 and client.bad_status == 0
        np.testing.assert_allclose(client.wrench, 2 * w, atol=0.5 / cpt)
        emu.silence()
        emu.publish(w)
        assert not client.wait(0.05)  # silent: the last sample stays, seq does not move
        assert client.seq == seq0 + 4
        client.close()


def test_rdt_record_layout_is_atis():
    # an independent encoding of one record by the manual's layout
    with NetFTEmulator() as emu:
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.settimeout(1.0)
        s.sendto(struct.pack(">HHI", 0x1234, 2, 0), (emu.host, emu.port))
        import time

        while not emu.streaming:
            time.sleep(0.001)
        emu.publish([1.0, 0, 0, 0, 0, -1e-6])
        data = s.recv(64)
        s.close()
    rdt, ft, status, fx, fy, fz, tx, ty, tz = struct.unpack(">III6i", data)
    assert (rdt, status, fx, tz) == (1, 0, 1_000_000, -1) and len(data) == 36


def test_silent_sensor_is_a_one_line_error():
    free = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    free.bind(("127.0.0.1", 0))
    port = free.getsockname()[1]
    free.close()  # nobody listens there
    client = NetFTClient(NetFTConfig("127.0.0.1", port, timeout=0.1))
    with pytest.raises(SensorSilent, match=r"sent no RDT sample within 0.1 s"):
        client.start()


def test_a_jump_of_the_sequence_does_not_lock_the_stream_out():
    """A datagram whose rdt_sequence jumps 2^30 ahead (corrupt) made every later, genuine one
    look old: all dropped, the reading frozen. It is dropped instead; a stream that restarts
    at 1 is followed after RESYNC datagrams; malformed datagrams are counted."""
    import threading

    from odv.driver.netft import _RECORD, RESYNC

    srv = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    srv.bind(("127.0.0.1", 0))
    srv.settimeout(2.0)
    client = NetFTClient(NetFTConfig("127.0.0.1", srv.getsockname()[1], timeout=1.0))
    peer = []

    def rec(seq: int, fx_counts: int) -> bytes:
        return _RECORD.pack(seq, seq, 0, fx_counts, 0, 0, 0, 0, 0)

    def answer() -> None:
        _, addr = srv.recvfrom(64)
        peer.append(addr)
        srv.sendto(rec(1, 1_000_000), addr)

    th = threading.Thread(target=answer)
    th.start()
    try:
        client.start()
        th.join()

        def send(data: bytes) -> bool:
            srv.sendto(data, peer[0])
            return client.wait(0.2)

        assert not send(b"") and not send(b"\0" * 35) and not send(rec(2, 0) + b"\0")
        assert client.malformed == 3 and client.seq == 1
        assert not send(rec(1 + 2**30, 7))  # the jump: dropped
        for k in range(2, 6):
            assert send(rec(k, k * 1_000_000))
        assert client.seq == 5 and client.wrench[0] == 5.0 and client.lost == 0
        for k in range(1, RESYNC):  # the stream restarts at 1
            assert not send(rec(k, 0))
        assert send(rec(RESYNC, 9_000_000)) and client.resyncs == 1
        assert client.seq == RESYNC and client.wrench[0] == 9.0
        assert send(rec(RESYNC + 1, 0)) and client.out_of_order == RESYNC
    finally:
        client.close()
        srv.close()


def _started(emu: NetFTEmulator, wrench, status: int = 0) -> NetFTClient:
    """A client of ``emu``, started on a first sample (``wrench``, ``status``)."""
    import threading
    import time

    client = NetFTClient(NetFTConfig.from_url(emu.url + "&timeout=5"))

    def stream() -> None:  # the emulator streams once asked; start() waits for a sample
        while not emu.streaming:
            time.sleep(0.001)
        emu.publish(wrench, status)
    th = threading.Thread(target=stream)
    th.start()
    try:
        client.start()
    finally:
        th.join()
    return client


def _poll_until(sensor, timeout: float = 2.0) -> bool:
    """Poll ``sensor`` until a new sample arrives (loopback: within microseconds)."""
    import time

    end = time.perf_counter() + timeout
    while time.perf_counter() < end:
        if sensor.poll():
            return True
        time.sleep(0.0002)
    return False


def test_a_sample_the_sensor_flags_is_no_wrench():
    """A non-zero RDT status word is the sensor's own fault report (a saturated gauge, a
    hardware error): that sample's counts were handed on as a healthy wrench. It is a new
    sample with a NaN wrench (counted); the next healthy one is used again."""
    w = np.array([1.0, -2.0, 3.0, 0.1, -0.2, 0.3])
    with NetFTEmulator() as emu:
        client = _started(emu, w)
        try:
            np.testing.assert_allclose(client.wrench, w, atol=1e-6)
            seq0 = client.seq
            emu.publish(5 * w, status=0x8000_0001)  # ATI: bit 31, an error; its counts still sent
            assert client.wait(1.0)
            assert np.isnan(client.wrench).all() and client.seq == seq0 + 1
            assert client.status == 0x8000_0001 and client.bad_status == 1
            emu.publish(2 * w)
            assert client.wait(1.0)
            np.testing.assert_allclose(client.wrench, 2 * w, atol=1e-6)
            assert client.status == 0 and client.bad_status == 1 and client.received == 3
            # mounted, a flagged sample is still no wrench at E
            mounted = MountedSensor(client, SensorMount((0.0, 0.0, 0.05)))
            emu.publish(w, status=4)
            assert _poll_until(mounted)
            assert np.isnan(mounted.wrench).all() and client.bad_status == 2
        finally:
            client.close()


@pytest.mark.parametrize("url, key", [("http://1.2.3.4", "ft"), ("netft://h?cpf=x", "ft: cpf"),
                                      ("netft://h?foo=1", "ft"), ("netft://h?cpt=-1",
                                                                   "counts_per_torque"),
                                      ("netft://h:0", "port"),  # was the default port
                                      ("netft://h?cpf=1e-300", "counts_per_force"),  # inf N
                                      ("netft://h?timeout=1e308", "timeout"),  # OverflowError
                                      ("netft://" + "a" * 64, "host"),  # UnicodeError
                                      ("netft://a..b", "host")])
def test_bad_ft_urls(url, key):
    with pytest.raises(ParameterError) as e:
        NetFTConfig.from_url(url)
    assert str(e.value).startswith(key)


@pytest.mark.parametrize("kw, key", [({"duration": 1e308}, "duration"),
                                     ({"hold_time": 1e308}, "hold_time"),  # OverflowError
                                     ({"tare_time": 1e9}, "tare_time"),  # a tare for ever
                                     ({"still_timeout": 1e308}, "still_timeout")])
def test_absurd_driver_params_are_refused(kw, key):
    from odv.driver.loop import DriverParams

    with pytest.raises(ParameterError) as e:
        DriverParams(**kw)
    assert e.value.key == key


def test_a_driver_log_above_the_limit_is_refused_before_the_tare():
    """The driver logs every period (about 0.4 kB): 40 min at 1 kHz was allocated whole."""
    from odv.driver.loop import DriverParams, run_driver

    class Untouched:
        n, interfaces = 7, ("torque",)

        def __getattr__(self, name):
            raise AssertionError(f"the robot was used: {name}")

    with pytest.raises(ParameterError, match="the driver logs every period in memory"):
        run_driver(type("C", (), {"dt": 0.001, "interface": "torque"})(), Untouched(),
                   Untouched(), DriverParams(duration=2400.0))


def test_mount_moves_the_sensor_wrench_to_E_and_flips_its_sign():
    # sensor 5 cm beyond E along Z_E, turned 90 deg about Z_E; it reads the load on it
    R_ES, p = rot_z(np.pi / 2), np.array([0.0, 0.0, 0.05])
    f_S, n_S = np.array([1.0, 2.0, 3.0]), np.array([0.1, 0.2, 0.3])

    class Src:
        wrench, seq = np.concatenate([f_S, n_S]), 7

        def poll(self):
            return True

    m = MountedSensor(Src(), SensorMount(p, (0.0, 0.0, np.pi / 2)))
    m.poll()
    f_E = -(R_ES @ f_S)  # the robot's push on the object = minus the load on the sensor
    n_E = -(R_ES @ n_S) + np.cross(p, f_E)  # the same wrench's moment about E
    np.testing.assert_allclose(m.wrench, np.concatenate([f_E, n_E]), atol=1e-15)
    assert m.seq == 7
    with pytest.raises(ParameterError, match="rpy_ES: must be angles within"):
        SensorMount(rpy_ES=(0.0, 0.0, 90.0))  # degrees


@pytest.mark.parametrize("name, sets", [
    ("fr3_mass", ["run.duration=1.0"]),
    # a free 1 kg virtual box (no spring): the sensor's bias, which the loop's tare removes
    # and the compiled run keeps, would push it away at bias / m; the run diverges at 0.305 s
    # in both loops (docs/position_interface.md)
    ("E5_position", ["run.duration=0.25", "sensor.bias=[0, 0, 0, 0, 0, 0]"])])
def test_driver_loop_on_the_simulator_matches_the_compiled_run(name, sets):
    """odv run's default (the driver loop on the MuJoCo plant) renders what odv simulate's
    compiled loop renders: the same plant, cycle and supervisor; the loop starts from the
    encoders' reading and the tared sensor instead of the true state. E5_position: the
    position interface, the simulated robot's own joint servo following the loop's targets."""
    from odv.driver.loop import DriverParams, run_driver
    from odv.driver.sim import SimRobot, SimSensor
    from odv.experiments.runner import run_scenario
    from odv.experiments.scenario import load_scenario

    sc = load_scenario(name, [*sets, "supervisor.enabled=false"])
    ref = run_scenario(sc)
    robot = SimRobot(sc)
    res = run_driver(robot.cycle, robot, SimSensor(robot),
                     DriverParams(duration=sc.run.duration, tare_time=0.0, hold_time=0.0,
                                  deadline=1e9))
    assert res.n == sc.run.n_steps and not res.stop_reason
    if name == "E5_position":  # targets went out, the servo made the torques
        assert np.abs(res.q_cmd - res.q).max() > 0 and not res.tau.any()
    a, b = ref.log, robot.run.log
    p_ref = np.column_stack([a["x_E"], a["y_E"], a["z_E"]])
    p_drv = np.column_stack([b["x_E"], b["y_E"], b["z_E"]])[: len(p_ref)]
    excursion = np.abs(p_ref - p_ref[0]).max()
    assert excursion > 0.005  # the operator moved the object
    assert np.abs(p_drv - p_ref).max() < 0.01 * excursion
    # the bias of the simulated Mini45 is what the tare removed
    np.testing.assert_allclose(-res.bias[:3], 0.0, atol=2.0)
    assert all(v == 0 for v in robot.run.plant.warnings().values())


def test_fr3_stop_profile_keeps_the_datasheet_joint_limits():
    """The joint stop's profile (odv.safety.supervisor): k from 1 to 0, g its integral, k'
    its rate; every joint's deceleration qd0 k' and jerk qd0 k'' within the FR3's limits,
    one reaching them, in T = 1/A + A/J."""
    from odv.robot.model import RobotModel
    from odv.safety.supervisor import Supervisor, SupervisorParams

    fr3 = RobotModel("fr3")
    sup = Supervisor(SupervisorParams(), 0.001, fr3.q_min, fr3.q_max, fr3.stop_joint_accel,
                     fr3.stop_joint_jerk)
    qd0 = np.array([0.1, -0.27, 0.0, 0.05, 0.0, 0.0, 0.2])
    sup.begin_stop(0.0, 1, np.zeros(3), np.eye(3), np.zeros(6), qd0)
    A, J = 10.0 / 0.27, 5000.0 / 0.27  # the fastest joint binds
    T = sup.events[0].value
    assert T == pytest.approx(1 / A + A / J, rel=1e-12)  # 27 ms + 2 ms
    h = 1e-5
    s = np.arange(0.0, 1.2 * T, h)
    gk = []
    for si in s:
        sup._stop_t = si
        gk.append(sup.stop_scale())
    g, k, kd = np.array(gk).T
    assert k[0] == 1.0 and k[-1] == 0.0 and kd[0] == 0.0 and kd[-1] == 0.0
    np.testing.assert_allclose(np.gradient(g, h), k, atol=1e-6)  # g' = k
    np.testing.assert_allclose(np.gradient(k, h)[1:-1], kd[1:-1], atol=2e-2 * A)  # k' = kd
    decel = np.abs(np.outer(kd, qd0))
    jerk = np.abs(np.outer(np.diff(kd) / h, qd0))
    assert decel.max() == pytest.approx(10.0, rel=1e-9) and decel.max() <= 10.0 + 1e-9
    assert jerk.max() <= 5000.0 * (1 + 1e-6)
    assert g[-1] == pytest.approx(0.5 * T, rel=1e-9)  # the profile is symmetric about T/2
    # the slowest joint's time-optimal stop is the synchronised profile's duration; below
    # a^2 / j = 0.02 rad/s the deceleration limit is never reached (a triangle, 2 sqrt(v/j))
    from odv.driver.loop import stop_time_bound

    assert stop_time_bound(qd0, fr3.stop_joint_accel, fr3.stop_joint_jerk) == \
        pytest.approx(0.27 / 10.0 + 10.0 / 5000.0, rel=1e-12)
    assert stop_time_bound([0.01], [10.0], [5000.0]) == pytest.approx(2 * np.sqrt(0.01 / 5000))


@pytest.mark.parametrize("k_kill", [450, 750, 900])
def test_fr3_held_after_the_sensor_dies_in_process(k_kill):
    """The F/T stream dies during the operator's turn (E2_3D on the FR3, odv's plant; 750:
    its fastest): the stop's torque goes out in the detection's own period, and the arm is at
    rest no later than physics allows for that stop: the shortest stop within the FR3's
    datasheet joint limits (its model file's) from the joint speeds at the detection, plus
    the first command's period and the joint loop's lag (tests/_stop_bounds.py); E then
    stays where the joints are held."""
    from _stop_bounds import stop_figures
    from odv.driver.franky_scene import loopback_scenario
    from odv.driver.loop import MODES, DriverParams, run_driver
    from odv.driver.sim import SimRobot, SimSensor

    sc = loopback_scenario(k_kill * 0.001 + 0.12)
    robot = SimRobot(sc)
    sensor = SimSensor(robot)

    def kill(k, t):
        if k == k_kill:
            sensor.silence()

    res = run_driver(robot.cycle, robot, sensor,
                     DriverParams(duration=sc.run.duration, tare_time=0.0, hold_time=0.0,
                                  deadline=1e9), sc.supervisor, on_period=kill)
    fault = next(e for e in res.events if e.kind == "fault")
    assert fault.cause == "ft_stale"
    s = stop_figures(res, robot.cycle.robot, sc, fault.time, "holding")
    k = s["k"]
    # the detection's period already sends the stop's torque (every period before: normal)
    assert res.mode[k] == MODES.index("stopping") and (res.mode[:k] == 0).all()
    print(f"\nF/T died at period {k_kill}, detected {(k - k_kill) * 1e3 * 0.001:.0f} ms later; "
          f"fastest joint {np.abs(s['qd0']).max():.3f} rad/s: bound {s['bound'] * 1e3:.1f} ms, "
          f"at rest (< 0.02 rad/s) {s['rest'] * 1e3:.0f} ms after the detection (allowed "
          f"{(s['bound'] + s['allowance']) * 1e3:.1f} ms)")
    assert s["rest"] is not None and s["lower"] <= s["rest"] <= s["bound"] + s["allowance"]
    after = res.t >= fault.time + s["rest"]
    assert (res.mode[after] == MODES.index("holding")).all()
    drift = np.linalg.norm(res.p_E[after] - res.p_E[after][0], axis=1).max()
    assert drift < 1e-3  # E stays where the joints are held (the operator still pulls)
    assert all(v == 0 for v in robot.run.plant.warnings().values())


def test_end_of_run_is_the_supervisors_joint_stop_then_the_hold():
    """The run ends at the operator's fastest turn (E2_3D on the FR3, odv's plant, 0.75 s):
    the loop stops the arm as the supervisor does at a fault (every joint scaled down by one
    jerk-limited profile within the FR3's limits, the redundant arm's null space included)
    and holds it. No joint speeds up (the elbow swung at 0.26 rad/s with E's step to rest),
    the arm is at rest within the physics bound of that stop, and the force at the hand
    changes no more than the hand's and the object's deceleration and the person's arm
    impedance explain (tests/_stop_bounds.py)."""
    from _stop_bounds import stop_figures
    from odv.driver.franky_scene import loopback_scenario
    from odv.driver.loop import MODES, DriverParams, run_driver
    from odv.driver.sim import SimRobot, SimSensor

    sc = loopback_scenario(0.75)
    robot = SimRobot(sc)
    res = run_driver(robot.cycle, robot, SimSensor(robot),
                     DriverParams(duration=0.75, tare_time=0.0, hold_time=0.2, deadline=1e9),
                     sc.supervisor)
    assert not res.stop_reason
    (stop,) = res.events
    assert (stop.kind, stop.cause, stop.mode) == ("stop", "end of run", "stopping")
    s = stop_figures(res, robot.cycle.robot, sc, stop.time, "hold")
    k = s["k"]
    assert k == 750 and (res.mode[k:] == MODES.index("hold")).all()
    print(f"\nend of run at {np.abs(s['qd0']).max():.3f} rad/s (fastest joint), H at "
          f"{s['v_H0'] * 1e3:.0f} mm/s: bound {s['bound'] * 1e3:.1f} ms, at rest "
          f"{s['rest'] * 1e3:.0f} ms; joints at most {s['speedup']:+.4f} rad/s over their "
          f"speed at the end; force at the hand changed by up to {s['force_change']:.2f} N "
          f"(bound {s['force_bound']:.2f} N)")
    assert s["rest"] is not None and s["lower"] <= s["rest"] <= s["bound"] + s["allowance"]
    assert s["speedup"] <= s["speedup_bound"]
    assert s["force_change"] <= s["force_bound"]
    # held for hold_time after the stop's profile (its duration: the event's value)
    assert res.n == pytest.approx(750 + (stop.value + 0.2) / 0.001, abs=2)
    assert all(v == 0 for v in robot.run.plant.warnings().values())


def test_end_of_run_through_the_position_interface_sends_the_stops_targets():
    """fr3_mass through the position interface (odv's simulated joint servo): the end-of-run
    joint stop goes out as joint targets, continuing from the last targets (no step for the
    servo) and stopping within the FR3's joint acceleration limit (its model file's
    10 rad/s^2: the targets' second difference, the switch included), constant once the
    stop's profile is over; the servo then brings the arm to rest."""
    from odv.driver.loop import DriverParams, run_driver
    from odv.driver.sim import SimRobot, SimSensor
    from odv.experiments.scenario import load_scenario

    sc = load_scenario("fr3_mass", ['controller.interface="position"',
                                    "supervisor.enabled=false", "run.duration=0.3"])
    robot = SimRobot(sc)
    res = run_driver(robot.cycle, robot, SimSensor(robot),
                     DriverParams(duration=0.3, tare_time=0.0, hold_time=0.2, deadline=1e9))
    (stop,) = res.events
    dt, k = 0.001, 300
    assert stop.cause == "end of run" and res.t[k] == pytest.approx(stop.time)
    vel = np.diff(res.q_cmd, axis=0) / dt
    assert np.abs(vel[k - 2]).max() > 0.1  # the targets were moving at the end
    acc = np.abs(np.diff(vel[k - 3:], axis=0)) / dt
    print(f"\ntargets at {np.abs(vel[k - 2]).max():.3f} rad/s at the end, stopped in "
          f"{stop.value * 1e3:.1f} ms at up to {acc.max():.3f} rad/s^2")
    assert acc.max() <= 10.0 * (1 + 1e-6)
    done = k + int(np.ceil(stop.value / dt)) + 1
    assert (res.q_cmd[done:] == res.q_cmd[done]).all()
    assert not res.tau.any()  # targets went out, no torque
    assert res.held_after(stop.time, mode="hold") is not None
    assert all(v == 0 for v in robot.run.plant.warnings().values())


class _DriveFault:
    """A robot whose joint ``j``'s drive adds ``bias`` N m to every torque from period
    ``k0`` on (a motor or current-sensor fault)."""

    def __init__(self, robot, j: int, bias: float, k0: int) -> None:
        self.robot, self.j, self.bias, self.k0 = robot, j, bias, k0
        self.n, self.interfaces = robot.n, robot.interfaces
        self.k = 0
        self.tau = np.zeros(robot.n)

    def read_idle(self):
        return self.robot.read_idle()

    def start(self):
        self.robot.start()

    def read(self):
        self.k += 1
        return self.robot.read()

    def write(self, tau):
        self.tau[:] = tau
        if self.k > self.k0:
            self.tau[self.j] += self.bias
        self.robot.write(self.tau)

    def finish(self):
        self.robot.finish()

    def log(self, k):
        return self.robot.log(k)


def test_the_run_supervisor_checks_every_joint_of_the_fr3():
    """odv run's supervisor is odv simulate's (the object's points checked) with every
    joint's limits from the model file: the FR3's datasheet joint speeds (2.62 rad/s on
    joints 1-4) and ranges, and its torques. A drive fault on the elbow (joint 3, +60 N m from
    0.3 s; E2_3D on the FR3, odv's plant, the base turned to -2.4 rad) swings the redundant arm
    in its null space: E stays on its reference, so no check on E or the object sees it, while
    joint 1 runs at the FR3's limit. The supervisor stops at joint 1's speed limit, and
    the stop holds the arm within the physics bound of that stop."""
    from _stop_bounds import stop_figures
    from odv.driver.franky_scene import LOOPBACK
    from odv.driver.loop import MODES, DriverParams, run_driver
    from odv.driver.sim import SimRobot, SimSensor
    from odv.experiments.scenario import load_scenario
    from odv.experiments.supervised_run import supervisor_params
    from odv.safety.supervised import SupervisedControlCycle

    name, sets = LOOPBACK
    sc = load_scenario(name, [x for x in sets if not x.startswith("run.q0")] + [
        "run.q0=[-2.4, -0.7853982, 0.0, -2.3561945, 0.0, 1.5707963, 0.7853982]",
        "run.duration=1.0"])
    robot = SimRobot(sc)
    sp = supervisor_params(sc)
    assert len(sp.points_E) == 4  # E, H, B and G of the object, as odv simulate checks
    sup = SupervisedControlCycle(robot.cycle, sp).supervisor
    np.testing.assert_array_equal(sup.qd_limit, [2.62, 2.62, 2.62, 2.62, 4.0, 4.0, 4.0])
    res = run_driver(robot.cycle, _DriveFault(robot, 2, 60.0, 300), SimSensor(robot),
                     DriverParams(duration=1.0, tare_time=0.0, hold_time=0.1, deadline=1e9),
                     sp)
    fault = res.events[0]
    k = int(np.searchsorted(res.t, fault.time - 1e-9))
    e_E = np.linalg.norm(res.p_E[k] - res.p_E_ref[k])
    print(f"\ndrive fault on joint 3 at 0.3 s: {fault.cause} at {fault.time:.3f} s, joint "
          f"speeds {np.round(res.qd[k], 2)} rad/s, E {e_E * 1e3:.3f} mm from its reference")
    assert fault.kind == "fault" and fault.cause == "joint_velocity" and fault.time > 0.3
    assert abs(res.qd[k, 0]) > 2.62 and (np.abs(res.qd[k - 1]) <= sup.qd_limit).all()
    assert e_E < 1e-3 < sp.max_tracking_error  # E on its reference: E's checks cannot see it
    st = stop_figures(res, robot.cycle.robot, sc, fault.time, "holding")
    assert st["lower"] <= st["rest"] <= st["bound"] + st["allowance"]
    assert (res.mode[k:] != MODES.index("normal")).all()
    assert all(v == 0 for v in robot.run.plant.warnings().values())


def _odv(*args):
    return subprocess.run([sys.executable, "-m", "odv", *args], capture_output=True,
                          text=True, timeout=120)


@pytest.mark.parametrize("args, message", [
    (["--robot", "franka", "--ft", "netft://127.0.0.1"], "error: --robot-host: is needed"),
    (["--robot", "franka", "--robot-host", "127.0.0.1"], "error: --ft: is needed"),
    (["--robot-host", "127.0.0.1"], "error: --robot-host: only with --robot franka"),
    (["--robot", "franka", "--robot-host", "h", "--ft", "udp://x"], "error: ft: must be netft"),
    # a label over 63 characters: the resolver's UnicodeError was a traceback, exit 1
    (["--robot", "franka", "--robot-host", "a" * 64, "--ft", "netft://127.0.0.1"],
     "error: --robot-host: must be an IP address or a host name"),
    (["--robot", "franka", "--robot-host", "http://10.0.0.2:1337", "--ft", "netft://h"],
     "error: --robot-host: must be an IP address or a host name"),
    (["--robot", "franka", "--robot-host", "127.0.0.1", "--ft", "netft://127.0.0.1"],
     'error: --robot franka: drives the arm in torque mode; E5_position sets '
     'controller.interface = "position"'),
])
def test_odv_run_refuses_bad_flags_in_one_line(args, message):
    r = _odv("run", "E5_position" if "position" in message else "fr3_mass", *args)
    assert r.returncode == 2 and r.stderr.startswith(message) and r.stderr.count("\n") == 1
    assert "Traceback" not in r.stderr


@pytest.mark.parametrize("text", ["", "# p_ES_E = [0.0, 0.0, 0.05]\n"])
def test_an_empty_mount_file_is_refused_before_anything_connects(tmp_path, text):
    """An empty --ft-mount file was S = E and the load's sign, silently: a mount given is
    meant to say where the sensor is. One line, exit 2, before the robot is reached."""
    mount = tmp_path / "mount.toml"
    mount.write_text(text)
    r = _odv("run", "fr3_mass", "--robot", "franka", "--robot-host", "127.0.0.254", "--ft",
             "netft://127.0.0.1", "--ft-mount", str(mount), "--dry-run")
    assert r.returncode == 2 and r.stderr == (
        f"error: {mount}: is empty (a mount file sets p_ES_E, rpy_ES and sign; "
        "docs/franka.md)\n")


@pytest.mark.parametrize("name", ["a" * 64, "10.0.0.2", "fr3.lab", "fe80::1%lo", "fr3_lab."])
def test_host_names(name):
    from odv.validation import host

    if len(name) > 63:
        with pytest.raises(ParameterError, match="must be an IP address or a host name"):
            host("--robot-host", name)
        from odv.driver.franka import RobotError, reachable

        with pytest.raises(RobotError, match="not a valid host name"):  # the library's own
            reachable(name)
    else:
        assert host("--robot-host", name) == name


def test_odv_run_unreachable_robot_is_one_line():
    pytest.importorskip("pylibfranka", reason="the Franka adapter needs pylibfranka")
    r = _odv("run", "fr3_mass", "--robot", "franka", "--robot-host", "127.0.0.254", "--ft",
             "netft://127.0.0.1", "--realtime", "ignore", "--dry-run")
    assert r.returncode == 2, r.stderr
    assert r.stderr.startswith("error: robot 127.0.0.254: unreachable on TCP port 1337")
    assert r.stderr.count("\n") == 1


def _compile_the_driver_run(name: str) -> None:
    """The kernels ``odv run NAME`` on the simulator loads, compiled here into numba's cache:
    with a cold cache (odv's sources changed since the last compile) the ``odv`` process
    compiled them itself, some 40 s of CPU, 84 s of wall time beside three busy processes
    and 177 s beside six, past its 120 s timeout. The subprocess then loads them (2 s)."""
    from odv.driver.loop import DriverParams, run_driver
    from odv.driver.sim import SimRobot, SimSensor
    from odv.experiments.scenario import load_scenario
    from odv.experiments.supervised_run import supervisor_params

    sc = load_scenario(name, ["run.duration=0.01"])
    robot = SimRobot(sc)
    run_driver(robot.cycle, robot, SimSensor(robot),
               DriverParams(duration=0.01, tare_time=0.0, hold_time=0.01, deadline=1e9),
               supervisor_params(sc))


def test_odv_run_on_the_simulator_writes_the_logs(tmp_path):
    _compile_the_driver_run("fr3_mass")
    r = _odv("run", "fr3_mass", "--set", "run.duration=0.2", "--out", str(tmp_path))
    assert r.returncode == 0, r.stderr
    import json

    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["stop_reason"] == "" and not s["failed"]
    # 0.2 s rendered, then the end-of-run stop and 0.2 s of hold
    stop = s["end_of_run_stop"]
    assert stop["cause"] == "end of run" and 0.0 <= stop["duration_s"] < 0.1
    n = s["periods"]
    assert s["modes"]["normal"] == 200 and s["modes"]["hold"] == n - 200
    assert n == pytest.approx(400 + stop["duration_s"] / 0.001, abs=2)
    head = (tmp_path / "driver.csv").read_text().splitlines()[0].split(",")
    assert head[:2] == ["t [s]", "q1 [rad]"] and head[-1] == "period [s]"
    data = np.loadtxt(tmp_path / "driver.csv", delimiter=",", skiprows=1)
    assert data.shape == (n, len(head)) and np.isfinite(data).all()
    assert (tmp_path / "log.csv").exists()  # the simulator's own log, with its truth


class _RDTSensor:
    """odv's simulated F/T sensor streamed over RDT: each sample of ``sim`` published by a
    Net F/T emulator (S = E, sign +1: it reports ^E F_m itself) with the status word
    ``status_of(seq)`` (seq: its rdt_sequence) and read back by the client, as run_driver
    reads a Net F/T; ``constant``: that wrench instead of the plant's (odv's simulated sensor
    reads the plant only once it runs, and a tare over several samples needs a reading)."""

    def __init__(self, sim, emu: NetFTEmulator, status_of, constant=None) -> None:
        self.sim, self.emu, self.status_of, self.constant = sim, emu, status_of, constant
        self.client = _started(emu, sim.wrench if constant is None else constant)
        self.mounted = MountedSensor(self.client, SensorMount(sign=1.0))
        self.wrench = self.mounted.wrench

    @property
    def seq(self) -> int:
        return self.mounted.seq

    def poll(self) -> bool:
        if not self.sim.poll():
            return False
        # the status of the sample numbered as the client will number it (no loss here)
        w = self.sim.wrench if self.constant is None else self.constant
        self.emu.publish(w, self.status_of(self.client.seq + 1))
        assert _poll_until(self.mounted)
        return True


@pytest.mark.parametrize("first, last", [(300, 340), (300, 10**9)])
def test_samples_the_sensor_flags_stop_and_hold_the_fr3(first, last):
    """fr3_mass on odv's plant, its F/T samples over RDT; the sensor flags samples first to
    last (a saturated gauge): the supervisor stops the arm in the first flagged period
    (ft_nonfinite) and holds it as long as they come, every torque finite and within the
    FR3's limits; after healthy samples for its recovery_time it renders again."""
    from odv.driver.loop import MODES, DriverParams, run_driver
    from odv.driver.sim import SimRobot, SimSensor
    from odv.experiments.scenario import load_scenario
    from odv.experiments.supervised_run import supervisor_params

    sc = load_scenario("fr3_mass", ["run.duration=1.0"])
    sp = supervisor_params(sc)
    robot = SimRobot(sc)
    sim = SimSensor(robot)
    assert sc.sensor.period_steps == 1  # one sample a period: sample k is period k's
    with NetFTEmulator() as emu:
        sensor = _RDTSensor(sim, emu, lambda seq: 0x8000_0000 if first <= seq < last else 0)
        try:
            res = run_driver(robot.cycle, robot, sensor,
                             DriverParams(duration=sc.run.duration, tare_time=0.0,
                                          hold_time=0.1, deadline=1e9), sp)
        finally:
            sensor.client.close()
    flagged = (res.ft_seq >= first) & (res.ft_seq < last)
    n_flagged = int(flagged.sum())
    assert n_flagged >= 40 and sensor.client.bad_status == n_flagged
    assert np.isnan(res.F_m_E[flagged]).all() and np.isfinite(res.F_m_E[~flagged]).all()
    k0 = int(np.argmax(flagged))
    fault = next(e for e in res.events if e.kind == "fault")
    assert fault.cause == "ft_nonfinite" and fault.time == pytest.approx(res.t[k0])
    assert (res.mode[:k0] == MODES.index("normal")).all()
    assert (res.mode[flagged] != MODES.index("normal")).all()
    tau_max = robot.cycle.robot.tau_max
    assert np.isfinite(res.tau).all() and (np.abs(res.tau) <= tau_max + 1e-12).all()
    assert res.held_after(fault.time) is not None  # at rest and held
    assert all(v == 0 for v in robot.run.plant.warnings().values())
    end = res.mode != MODES.index("hold")
    if last < 10**9:  # healthy again: rendering after recovery_time of healthy samples
        k1 = int(np.flatnonzero(flagged)[-1]) + 1
        back = np.flatnonzero(end & (res.mode == MODES.index("normal"))
                              & (np.arange(res.n) > k1))
        # recovery_time / dt healthy periods, the first healthy one's included
        assert back.size and res.t[back[0]] - res.t[k1] >= sp.recovery_time - 0.001 - 1e-9
        assert any(e.kind == "recovered" for e in res.events), res.events
    else:  # flagged to the end: held to the end, never rendering again
        assert (res.mode[k0:][end[k0:]] != MODES.index("normal")).all()
        assert res.stop_reason in ("", "the supervisor latched")


def test_the_end_of_run_stop_after_flagged_samples_starts_where_the_arm_is():
    """Unsupervised, the cycle holds on flagged samples (its safe output: gravity
    compensation and damping) while the operator moves the arm on; the end-of-run stop
    started from the virtual object's frozen reference and drove the arm back to it: every
    joint at its torque limit, the wrist speeding up to 1.1 rad/s. It starts from the
    measured joints: no torque near a limit, the arm at rest and held."""
    from odv.driver.loop import MODES, DriverParams, run_driver
    from odv.driver.sim import SimRobot, SimSensor
    from odv.experiments.scenario import load_scenario

    sc = load_scenario("fr3_mass", ["run.duration=1.0", "supervisor.enabled=false"])
    robot = SimRobot(sc)
    with NetFTEmulator() as emu:
        sensor = _RDTSensor(SimSensor(robot), emu, lambda seq: 1 if seq >= 300 else 0)
        try:
            res = run_driver(robot.cycle, robot, sensor,
                             DriverParams(duration=1.0, tare_time=0.0, hold_time=0.1,
                                          deadline=1e9))
        finally:
            sensor.client.close()
    run = res.mode == MODES.index("unsupervised")
    assert robot.cycle.bad_samples >= 700 and run.sum() == 1000
    tau_max = robot.cycle.robot.tau_max
    assert np.isfinite(res.tau).all() and (np.abs(res.tau) < 0.9 * tau_max).all()
    k = int(run.sum())  # the stop's first period: no joint faster than when it began
    assert np.abs(res.qd[k:]).max() <= np.abs(res.qd[k]).max() + 0.01
    assert res.held_after(1.0, mode="hold") is not None
    assert all(v == 0 for v in robot.run.plant.warnings().values())


class _Offset:
    """A sensor reading ``offset`` more than ``sensor`` (a sensor not biased, or a hand
    pressing on the object while the tare is taken)."""

    def __init__(self, sensor, offset) -> None:
        self._sensor, self._offset = sensor, np.asarray(offset, dtype=float)
        self.wrench = sensor.wrench + self._offset

    @property
    def seq(self) -> int:
        return self._sensor.seq

    def poll(self) -> bool:
        new = self._sensor.poll()
        self.wrench[:] = self._sensor.wrench + self._offset
        return new


@pytest.mark.parametrize(("offset", "refused"), [
    ([2.0, -1.0, 1.5, 0.05, 0.0, 0.02], False),  # an offset the tare is for
    ([0.0, 0.0, -25.0, 0.0, 0.0, 0.0], True),  # a 2.5 kg push on the object
    ([0.0, 0.0, 0.0, 0.0, 2.5, 0.0], True),
])
def test_a_tare_beyond_its_bounds_refuses_the_start(offset, refused):
    """The tare takes the sensor's offset out; an offset beyond max_tare_force (20 N) or
    max_tare_moment (2 N m) would take a push on the object for the sensor's and render it
    as none: the start is refused, before the robot is handed over."""
    from odv.driver.loop import DriverParams, run_driver
    from odv.driver.sim import SimRobot, SimSensor
    from odv.experiments.scenario import load_scenario

    sc = load_scenario("fr3_mass", ["run.duration=0.05"])
    robot = SimRobot(sc)
    started = []
    start = robot.start
    robot.start = lambda: (started.append(1), start())  # type: ignore[method-assign]
    sensor = _Offset(SimSensor(robot), offset)
    params = DriverParams(duration=0.05, tare_time=0.0, hold_time=0.0, deadline=1e9)
    if refused:
        with pytest.raises(RuntimeError, match=r"the tare would take .* out of the sensor "
                           r"\(at most 20 N and 2 N m\): is something pressing"):
            run_driver(robot.cycle, robot, sensor, params)
        assert not started
    else:
        res = run_driver(robot.cycle, robot, sensor, params)
        assert started
        np.testing.assert_allclose(res.bias, offset, atol=1e-3)  # the offset, taken out


@pytest.mark.parametrize(("key", "value"), [("max_tare_force", 0.0),
                                            ("max_tare_moment", float("nan")),
                                            ("max_tare_force", 1e5)])
def test_the_tare_bounds_are_checked(key, value):
    from odv.driver.loop import DriverParams

    with pytest.raises(ParameterError, match=key):
        DriverParams(**{key: value})


def test_a_tare_takes_healthy_samples_only():
    """Flagged samples during the tare (NaN) made the bias NaN: every reading after it
    unusable. The tare starts over on one; a sensor that flags every sample refuses the
    start in one line, before the robot is handed over."""
    from odv.driver.loop import DriverParams, run_driver
    from odv.driver.sim import SimRobot, SimSensor
    from odv.experiments.scenario import load_scenario
    from odv.experiments.supervised_run import supervisor_params

    sc = load_scenario("fr3_mass", ["run.duration=0.05"])
    bias = []
    for status_of in (lambda seq: 0, lambda seq: 1 if seq <= 3 else 0):  # healthy; flagged first
        robot = SimRobot(sc)
        with NetFTEmulator() as emu:
            sim = SimSensor(robot)
            sensor = _RDTSensor(sim, emu, status_of, constant=sim.wrench.copy())
            try:
                res = run_driver(robot.cycle, robot, sensor,
                                 DriverParams(duration=0.05, tare_time=0.002, hold_time=0.0,
                                              deadline=1e9), supervisor_params(sc))
            finally:
                sensor.client.close()
        assert not any(e.kind == "fault" for e in res.events)
        bias.append(res.bias)
    assert sensor.client.bad_status == 2  # samples 2 and 3 (1 started the client)
    np.testing.assert_allclose(bias[1], bias[0], atol=1e-6)  # the healthy samples' mean
    robot = SimRobot(sc)
    started = []
    robot.start = lambda: started.append(1)  # type: ignore[method-assign]
    with NetFTEmulator() as emu:  # every sample flagged
        sensor = _RDTSensor(SimSensor(robot), emu, lambda seq: 1)
        emu.publish(np.zeros(6), 1)
        _poll_until(sensor.mounted)
        try:
            with pytest.raises(RuntimeError, match="no usable reading for the tare within "
                               "0.05 s"):
                run_driver(robot.cycle, robot, sensor,
                           DriverParams(duration=0.05, still_timeout=0.05, deadline=1e9))
        finally:
            sensor.client.close()
    assert not started

    class FlaggedThenSilent:  # one flagged sample, then nothing: the tare waited for ever
        wrench, seq = np.full(6, np.nan), 1

        def poll(self):
            return False

    with pytest.raises(RuntimeError, match="no usable reading for the tare within 0.05 s"):
        run_driver(robot.cycle, robot, FlaggedThenSilent(),
                   DriverParams(duration=0.05, still_timeout=0.05, deadline=1e9))
    assert not started


@pytest.mark.parametrize("signals", [1, 2])
def test_ctrl_c_stops_and_holds_the_arm_before_the_robot_takes_over(signals):
    """Ctrl-C (SIGINT) while the loop drives the arm ran the loop's finally at once: the
    robot told the motion is finished wherever, however fast, the arm was (a Franka then
    brakes). The loop stops the arm and holds it as at the end of the run, and reports the
    signal; a second Ctrl-C during that stop ends it at once, as before."""
    import signal

    from odv.driver.loop import MODES, DriverParams, run_driver
    from odv.driver.sim import SimRobot, SimSensor
    from odv.experiments.scenario import load_scenario
    from odv.experiments.supervised_run import supervisor_params

    sc = load_scenario("fr3_mass", ["run.duration=1.0"])
    robot = SimRobot(sc)
    finished = []
    robot.finish = lambda: finished.append(robot.run.time)  # type: ignore[method-assign]
    before = signal.getsignal(signal.SIGINT)
    k_int = (300, 310)[:signals]

    def interrupt(k, t):
        if k in k_int:
            signal.raise_signal(signal.SIGINT)

    def run():
        return run_driver(robot.cycle, robot, SimSensor(robot),
                          DriverParams(duration=1.0, tare_time=0.0, hold_time=0.1,
                                       deadline=1e9), supervisor_params(sc),
                          on_period=interrupt)
    if signals == 2:
        with pytest.raises(KeyboardInterrupt):
            run()
        assert len(finished) == 1 and finished[0] == pytest.approx(0.31, abs=0.0015)
    else:
        res = run()
        assert res.interrupted == signal.SIGINT and res.stop_reason == "stopped by SIGINT"
        assert not res.failed and len(finished) == 1
        assert (res.mode[:300] == MODES.index("normal")).all()
        assert (res.mode[300:] == MODES.index("hold")).all()
        stop = next(e for e in res.events if e.kind == "stop")
        assert stop.cause == "stopped by SIGINT" and stop.time == pytest.approx(res.t[300])
        assert res.held_after(stop.time, mode="hold") is not None
    assert signal.getsignal(signal.SIGINT) is before


def test_a_signal_the_program_ignores_stays_ignored_while_the_loop_runs():
    import signal

    from odv.driver.loop import _Deferred

    before = signal.signal(signal.SIGTERM, signal.SIG_IGN)
    try:
        d = _Deferred()
        assert signal.getsignal(signal.SIGTERM) is signal.SIG_IGN
        assert signal.getsignal(signal.SIGINT) == d._note
        d.restore()
        assert signal.getsignal(signal.SIGTERM) is signal.SIG_IGN
    finally:
        signal.signal(signal.SIGTERM, before)
