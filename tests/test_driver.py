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


@pytest.mark.parametrize("url, key", [("http://1.2.3.4", "ft"), ("netft://h?cpf=x", "ft: cpf"),
                                      ("netft://h?foo=1", "ft"), ("netft://h?cpt=-1",
                                                                   "counts_per_torque")])
def test_bad_ft_urls(url, key):
    with pytest.raises(ParameterError) as e:
        NetFTConfig.from_url(url)
    assert str(e.value).startswith(key)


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


def test_fr3_held_after_the_sensor_dies_in_process():
    """The F/T stream dies at the operator's fastest turn (E2_3D on the FR3, odv's plant):
    the supervisor stops every joint within the FR3's datasheet limits (its model file's, no
    setting needed) and holds them. Held (every joint below HELD_QD, the hold law on) comes
    after the stop's profile, T = max|qd0| / 10 rad/s^2 + 2 ms at the FR3's limits, and
    within the hold law's settling (4 / omega, the controller's 15 Hz) after it."""
    from odv.driver.franky_scene import loopback_scenario
    from odv.driver.loop import HELD_QD, MODES, DriverParams, run_driver
    from odv.driver.sim import SimRobot, SimSensor

    sc = loopback_scenario(0.85)
    robot = SimRobot(sc)
    sensor = SimSensor(robot)

    def kill(k, t):
        if k == 750:
            sensor.silence()

    res = run_driver(robot.cycle, robot, sensor,
                     DriverParams(duration=0.85, tare_time=0.0, hold_time=0.0, deadline=1e9),
                     sc.supervisor, on_period=kill)
    fault = next(e for e in res.events if e.kind == "fault")
    assert fault.cause == "ft_stale"
    k = int(np.searchsorted(res.t, fault.time))
    qd0 = np.abs(res.qd[k]).max()
    T = fault.value
    assert T == pytest.approx(qd0 / 10.0 + 10.0 / 5000.0, rel=0.05)  # measured at the fault
    held = res.held_after(fault.time)
    omega = 2 * np.pi * sc.controller.bandwidth_hz
    print(f"\nF/T died at 0.750 s, detected at {fault.time:.3f} s, fastest joint "
          f"{qd0:.3f} rad/s: stop profile {T * 1e3:.1f} ms, held (< {HELD_QD} rad/s) "
          f"{held * 1e3:.0f} ms after the detection")
    assert held is not None and T - 0.001 <= held <= T + 4 / omega
    after = res.t >= fault.time + held
    assert (res.mode[after] == MODES.index("holding")).all()
    drift = np.linalg.norm(res.p_E[after] - res.p_E[after][0], axis=1).max()
    assert drift < 1e-3  # E stays where the joints are held (the operator still pulls)
    assert all(v == 0 for v in robot.run.plant.warnings().values())


def _odv(*args):
    return subprocess.run([sys.executable, "-m", "odv", *args], capture_output=True,
                          text=True, timeout=120)


@pytest.mark.parametrize("args, message", [
    (["--robot", "franka", "--ft", "netft://127.0.0.1"], "error: --robot-host: is needed"),
    (["--robot", "franka", "--robot-host", "127.0.0.1"], "error: --ft: is needed"),
    (["--robot-host", "127.0.0.1"], "error: --robot-host: only with --robot franka"),
    (["--robot", "franka", "--robot-host", "h", "--ft", "udp://x"], "error: ft: must be netft"),
    (["--robot", "franka", "--robot-host", "127.0.0.1", "--ft", "netft://127.0.0.1"],
     'error: --robot franka: drives the arm in torque mode; E5_position sets '
     'controller.interface = "position"'),
])
def test_odv_run_refuses_bad_flags_in_one_line(args, message):
    r = _odv("run", "E5_position" if "position" in message else "fr3_mass", *args)
    assert r.returncode == 2 and r.stderr.startswith(message) and r.stderr.count("\n") == 1
    assert "Traceback" not in r.stderr


def test_odv_run_unreachable_robot_is_one_line():
    pytest.importorskip("pylibfranka", reason="the Franka adapter needs pylibfranka")
    r = _odv("run", "fr3_mass", "--robot", "franka", "--robot-host", "127.0.0.254", "--ft",
             "netft://127.0.0.1", "--realtime", "ignore", "--dry-run")
    assert r.returncode == 2, r.stderr
    assert r.stderr.startswith("error: robot 127.0.0.254: unreachable on TCP port 1337")
    assert r.stderr.count("\n") == 1


def test_odv_run_on_the_simulator_writes_the_logs(tmp_path):
    r = _odv("run", "fr3_mass", "--set", "run.duration=0.2", "--out", str(tmp_path))
    assert r.returncode == 0, r.stderr
    import json

    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["periods"] == 400 and s["stop_reason"] == "" and not s["failed"]  # 0.2 s + hold
    assert s["modes"]["normal"] == 200 and s["modes"]["hold"] == 200
    head = (tmp_path / "driver.csv").read_text().splitlines()[0].split(",")
    assert head[:2] == ["t [s]", "q1 [rad]"] and head[-1] == "period [s]"
    data = np.loadtxt(tmp_path / "driver.csv", delimiter=",", skiprows=1)
    assert data.shape == (400, len(head)) and np.isfinite(data).all()
    assert (tmp_path / "log.csv").exists()  # the simulator's own log, with its truth
