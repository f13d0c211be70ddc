"""A simulated FR3 on loopback: franky-sim's MuJoCo scene with odv's object, F/T sensor and
operator, served over the libfranka protocol, its F/T sensor over Net F/T RDT.

franky-sim (``pip install franky-sim``) simulates an FR3 with its hand in MuJoCo and speaks the
libfranka network protocol on a 127.x.y.z address; it exposes its MJCF scene before it starts.
:func:`build_scene` adds to it what a real experiment has: the scenario's object rigidly held
at the hand's tool centre point (E, libfranka's EE frame), a 6-axis F/T sensor between them,
and the simulated operator (odv.sim.operator, the same hand model as odv's own testbed)
gripping the object at H, applied before every physics step while a motion runs (its plan
starts with the client's torque control, as odv's own runs start with the operator's).
After every step the sensor's reading goes out as an ATI Net F/T would send it
(odv.driver.netft.NetFTEmulator: the load on the sensor, in counts, with an offset the
client's tare must remove).

The sensor's measurement frame S is E, or where ``--ft-mount FILE`` puts it (the file
``odv run --ft-mount`` takes, odv.driver.mount): MuJoCo's force and torque sensors at a site S
on the object report the wrench between the object and the hand at S in S's axes, the reading
of a sensor moved there.

``python -m odv.driver.franky_scene SCENARIO [--set KEY=VALUE ...] [--ft-mount FILE]
[--silence-ft-at T]``
serves it and prints one JSON line ``{"robot": HOST, "ft": URL}``; SIGUSR1 silences its F/T
stream, SIGUSR2 resumes it; it stops on SIGTERM, SIGINT or when its standard input closes.
The scenario's robot must be odv's ``fr3`` (the same arm). :func:`served` runs it in a
child process for tests and benchmarks.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import signal
import subprocess
import sys
import threading
import xml.etree.ElementTree as ET
from collections.abc import Iterator

import numpy as np

from odv.driver.mount import SensorMount, load_mount
from odv.experiments.scenario import Scenario, load_scenario
from odv.spatial import quat_from_R

__all__ = ["build_scene", "FT_OFFSET", "LOOPBACK", "loopback_scenario", "served", "main"]

#: the loopback tests' scenario: E2_3D (the paper's rod rendered as a disc on a spindle,
#: turned about C) on the FR3 franky-sim simulates, at its physics step, from Franka's ready
#: pose, with the loopback sensor (no noise, no delay but the network's) and the supervisor on
#: (its stop: the FR3's datasheet joint limits, from the model file)
LOOPBACK = ("E2_3D", ('robot.model="fr3"', "run.physics_dt=0.001",
                      "run.q0=[0.0, -0.7853982, 0.0, -2.3561945, 0.0, 1.5707963, 0.7853982]",
                      "sensor.delay_samples=0", "sensor.noise_std=[0, 0, 0, 0, 0, 0]",
                      "supervisor.enabled=true"))


def loopback_scenario(duration: float | None = None) -> Scenario:
    """:data:`LOOPBACK` loaded, for ``duration`` seconds (default: the scenario's)."""
    name, sets = LOOPBACK
    extra = [] if duration is None else [f"run.duration={duration}"]
    return load_scenario(name, list(sets) + extra)


def loopback_args() -> list[str]:
    """:data:`LOOPBACK` as command-line arguments (``SCENARIO --set ...``)."""
    name, sets = LOOPBACK
    return [name, *[a for x in sets for a in ("--set", x)]]


@contextlib.contextmanager
def served(*extra: str) -> Iterator[dict]:
    """The :data:`LOOPBACK` scene served by a child process (``extra``: more of its
    arguments, e.g. ``--ft-mount FILE``); yields ``{"robot": HOST, "ft": URL, "process":
    Popen}`` once it serves (SIGUSR1 to the process silences the F/T stream, SIGUSR2 resumes
    it) and stops it on exit (SIGTERM, then SIGKILL after 20 s)."""
    p = subprocess.Popen([sys.executable, "-m", "odv.driver.franky_scene", *loopback_args(),
                          *extra], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        line = p.stdout.readline() if p.stdout is not None else ""
        if not line:
            raise RuntimeError("the franky-sim scene did not start")
        info = json.loads(line)
        info["process"] = p
        yield info
    finally:
        if p.poll() is None:
            p.terminate()
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        for f in (p.stdin, p.stdout):
            if f is not None:
                f.close()

#: the emulated sensor's offset (N, N m): what a real sensor reads with nothing on it
FT_OFFSET = np.array([1.5, -0.8, 2.0, 0.05, -0.03, 0.02])
_TCP = (0.0, 0.0, 0.1034)  # the Franka Hand's tool centre point in the hand frame (m)


def _fmt(a) -> str:
    return " ".join(f"{float(x):.10g}" for x in np.ravel(a))


def build_scene(sim, scenario: Scenario, mount: SensorMount | None = None) -> None:
    """Add the object, its sites and the F/T sensor (at ``mount``'s S, default E) to
    franky-sim's scene (before start)."""
    mount = mount or SensorMount()
    obj, hand = scenario.object, None
    for body in sim.worldbody.iter("body"):
        if body.get("name") == "robot0_hand":
            hand = body
    if hand is None:
        raise RuntimeError("franky-sim's scene has no robot0_hand body")
    mass = 1e-3 if obj.mass is None else obj.mass
    R_EB = np.asarray(obj.R_EB, dtype=float)
    I_E = R_EB @ np.asarray(obj.inertia_B, dtype=float) @ R_EB.T
    p_EB = np.zeros(3) if obj.p_EB_E is None else np.asarray(obj.p_EB_E, dtype=float)
    b = ET.SubElement(hand, "body", name="object", pos=_fmt(_TCP))
    ET.SubElement(b, "inertial", pos=_fmt(p_EB), mass=f"{mass:.10g}",
                  fullinertia=_fmt([I_E[0, 0], I_E[1, 1], I_E[2, 2], I_E[0, 1], I_E[0, 2],
                                    I_E[1, 2]]))
    ET.SubElement(b, "geom", type="box", size="0.05 0.05 0.05", pos=_fmt(p_EB),
                  contype="0", conaffinity="0", rgba="0.8 0.5 0.2 0.6")
    ET.SubElement(b, "site", name="E", pos="0 0 0")
    ET.SubElement(b, "site", name="H", pos=_fmt(obj.p_EH_E),
                  quat=_fmt(quat_from_R(np.asarray(obj.R_EG, dtype=float))))
    sensor = sim.scene.find("sensor")
    if sensor is None:
        sensor = ET.SubElement(sim.scene, "sensor")
    ET.SubElement(b, "site", name="S", pos=_fmt(mount.p_ES_E), quat=_fmt(quat_from_R(mount.R_ES)))
    ET.SubElement(sensor, "force", name="ft_force", site="S")
    ET.SubElement(sensor, "torque", name="ft_torque", site="S")


class _Scene:
    """The operator before each physics step, the F/T sample after it."""

    def __init__(self, sim, server, scenario: Scenario, emulator,
                 silence_at: float | None, sign: float = -1.0) -> None:
        import mujoco

        from odv.sim.operator import Operator

        self.mj, self.server = mujoco, server
        self.sim, self.emulator, self.silence_at = sim, emulator, silence_at
        self.sign = sign
        m = sim.model
        self.dt = float(m.opt.timestep)
        self.operator = Operator(scenario.operator, self.dt)
        self.iH = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "H")
        self.body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "object")
        sf = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SENSOR, "ft_force")
        sn = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SENSOR, "ft_torque")
        self.adr_f, self.adr_n = int(m.sensor_adr[sf]), int(m.sensor_adr[sn])
        self.vel6 = np.zeros(6)
        self.F = np.zeros(6)
        self.started = False
        # load the operator's compiled kernels now: a first call in the physics thread when
        # the client starts its motion would stall the stream past libfranka's timeout
        d = sim.data
        p, R = d.site_xpos[self.iH].copy(), d.site_xmat[self.iH].reshape(3, 3).copy()
        self.operator.reset(p, R)
        self.operator.step(p, R, np.zeros(3), np.zeros(3))

    def before(self, sim) -> None:
        m, d = sim.model, sim.data
        self.mj.mj_forward(m, d)
        if self.server.robot_servers[0].current_motion_id == 0:
            # no motion running (before the client's torque control, or after it): the
            # operator holds the object still and leaves it to the robot
            d.xfrc_applied[self.body] = 0.0
            self.started = False
            return
        p_OH, R_OH = d.site_xpos[self.iH], d.site_xmat[self.iH]
        if not self.started:  # a run starts: the operator's plan starts from where H is
            self.operator.reset(p_OH.copy(), R_OH.reshape(3, 3).copy())
            self.started = True
        # mj_objectVelocity: [w; v] of H in world axes
        self.mj.mj_objectVelocity(m, d, self.mj.mjtObj.mjOBJ_SITE, self.iH, self.vel6, 0)
        F = self.operator.step(p_OH, R_OH, self.vel6[3:6], self.vel6[0:3])
        xfrc = d.xfrc_applied[self.body]
        xfrc[:3] = F[:3]
        xfrc[3:] = F[3:] + np.cross(p_OH - d.xipos[self.body], F[:3])

    def after(self, sim) -> None:
        d = sim.data
        if self.silence_at is not None and d.time >= self.silence_at:
            self.emulator.silence()
        s = d.sensordata
        self.F[:3] = s[self.adr_f:self.adr_f + 3]
        self.F[3:] = s[self.adr_n:self.adr_n + 3]
        # the robot's push on the object at S in S; a sensor (sign -1) reports the load on it
        self.emulator.publish(self.sign * self.F)


def serve(scenario: Scenario, silence_ft_at: float | None = None,
          stop: threading.Event | None = None, ready=None, emulators: list | None = None,
          mount: SensorMount | None = None) -> None:
    """Run the scene until ``stop`` is set; ``ready(robot_host, ft_url)`` once it serves;
    the emulator is appended to ``emulators``."""
    from franky_sim import SimulationServer
    from franky_sim.mujoco_simulator import MujocoSimulator

    from odv.driver.netft import NetFTEmulator

    q0 = scenario.run.q0
    if q0 is None:  # the model file's "home" keyframe, as odv's own plant starts
        from odv.sim.plant import Plant
        q0 = Plant(scenario.robot.model, site=scenario.robot.site).q
    stop = stop or threading.Event()
    with NetFTEmulator(bias_offset=FT_OFFSET) as emulator, \
            MujocoSimulator(enable_visualization=False) as sim:
        if emulators is not None:
            emulators.append(emulator)
        robot = sim.add_robot(initial_q=tuple(float(x) for x in q0))
        mount = mount or SensorMount()
        build_scene(sim, scenario, mount)
        with SimulationServer(sim) as server:
            scene = _Scene(sim, server, scenario, emulator, silence_ft_at, mount.sign)
            sim.register_pre_step_callback(scene.before)
            sim.register_post_step_callback(scene.after)
            server.run_async()
            if ready is not None:
                ready(robot.hostname, emulator.url)
            stop.wait()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m odv.driver.franky_scene",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("scenario")
    ap.add_argument("--set", dest="overrides", action="append", default=[],
                    metavar="KEY=VALUE", help="override a scenario value (as odv run)")
    ap.add_argument("--ft-mount", metavar="FILE", default=None,
                    help="where the sensor measures (odv run's --ft-mount file; default E)")
    ap.add_argument("--silence-ft-at", type=float, default=None, metavar="T",
                    help="stop the F/T stream at simulated time T (s)")
    args = ap.parse_args(argv)
    scenario = load_scenario(args.scenario, args.overrides)
    mount = load_mount(args.ft_mount) if args.ft_mount else None
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())

    def ready(host: str, url: str) -> None:
        print(json.dumps({"robot": host, "ft": url}), flush=True)

        def watch() -> None:  # the parent went away: stop
            sys.stdin.read()
            stop.set()
        threading.Thread(target=watch, daemon=True).start()

    scene_emulator: list = []
    signal.signal(signal.SIGUSR1, lambda *_: scene_emulator and scene_emulator[0].silence())
    signal.signal(signal.SIGUSR2, lambda *_: scene_emulator and scene_emulator[0].resume())
    serve(scenario, args.silence_ft_at, stop, ready, scene_emulator, mount)
    return 0


if __name__ == "__main__":
    sys.exit(main())
