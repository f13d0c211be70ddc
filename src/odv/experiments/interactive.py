"""``odv view``: the closed loop in MuJoCo's interactive viewer, the mouse as the operator's hand.

The loop is the one every run uses (odv.experiments.runner.prepare: the compiled plant period,
then the control cycle), one control period per :meth:`HandLoop.step`, with the operator's
wrench given from outside (odv.sim.loop.HAND_EXTERNAL) instead of the simulated operator.
In the viewer that wrench is MuJoCo's own mouse perturbation (double-click the object, then
Ctrl + right-drag to pull it, Ctrl + left-drag to turn it): ``mjv_applyPerturbForce`` turns
the drag into a force and torque on the object, which odv applies at the object through the
physics every substep (held over the control period), so the F/T sensor measures it and the
observer estimates it like any hand; the log keeps it as the true operator wrench. A drag on
a robot link pushes the robot (the sensor does not see it: a disturbance).

The virtual object is drawn as a ghost at the reference the controller follows; the hand's
force (red) and its estimate (orange) as arrows at H. The loop is paced to real time.
Keys: Insert switches the estimate (DOB / easy), Delete resets the run.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import mujoco
import numpy as np

from odv.estimation import kernel as OK
from odv.experiments import scene as S
from odv.experiments.runner import RunResult, prepare
from odv.experiments.scenario import Scenario
from odv.sim import kernels as SK
from odv.sim import loop as SL

KEY_INSERT, KEY_DELETE = 260, 261  #: GLFW's key codes
SYNC_EVERY_S = 1.0 / 60.0  #: the viewer is redrawn at 60 Hz


class HandLoop:
    """The scenario's closed loop, one control period per :meth:`step`, with the operator's
    wrench [f; n] at H in O (N, N m) given for each period. Logged as any run (up to
    ``run.duration``; after that it runs on without logging); :meth:`result` is the run so far.
    """

    def __init__(self, scenario: Scenario) -> None:
        self.scenario = scenario
        self.reset()

    def reset(self) -> None:
        run = self.run = prepare(self.scenario)
        run.IP[SL.I_OPERATOR] = SL.HAND_EXTERNAL
        self.hand = run.operator.S[SK.OS_F:SK.OS_F + 6]  # the wrench the plant applies at H
        self.hand[:] = 0.0
        self.k, self.code = 0, 0
        self._tau, self._qm, self._qdm = run.se("tau"), run.se("qm"), run.se("qdm")
        self.set_method(self.scenario.observer.method)

    @property
    def method(self) -> str:
        return "easy" if self.run.cycle.observer.P[OK.P_EASY] == 1.0 else "dob"

    def set_method(self, method: str) -> None:
        """Switch the estimate between "dob" and "easy" (both filter banks always run, so the
        switch is bumpless)."""
        self.run.cycle.observer.P[OK.P_EASY] = 1.0 if method == "easy" else 0.0

    @property
    def time(self) -> float:
        return self.run.time

    def step(self, F_a_O: np.ndarray) -> int:
        """One control period under the hand wrench F_a_O; returns the divergence code (the
        loop stops stepping once it is not 0)."""
        if self.code:
            return self.code
        run = self.run
        self.hand[:] = F_a_O
        run.plant_period()
        self._tau[:] = run.cycle.step(self._qm, self._qdm, run.F_meas)
        self.code = run.log_period(self.k)
        self.k += 1
        return self.code

    def result(self) -> RunResult:
        return self.run.finish(self.code)


def hand_wrench(m: mujoco.MjModel, d: mujoco.MjData, pert: mujoco.MjvPerturb, body: int,
                site_H: int) -> np.ndarray:
    """MuJoCo's perturbation force on ``body`` (the object) as a wrench [f; n] at H in O;
    zero when the perturbation is off or on another body."""
    F = np.zeros(6)
    if pert.active == 0 or pert.select != body:
        return F
    saved = d.xfrc_applied[body].copy()
    d.xfrc_applied[body] = 0.0
    mujoco.mjv_applyPerturbForce(m, d, pert)  # [f; n] at the body's centre of mass
    f, n = d.xfrc_applied[body, :3].copy(), d.xfrc_applied[body, 3:].copy()
    d.xfrc_applied[body] = saved
    F[:3] = f
    F[3:] = n + np.cross(d.xipos[body] - d.site_xpos[site_H], f)  # moved to H
    return F


@dataclass
class ScriptedDrag:
    """A perturbation as a mouse drag sets it: the object grabbed at H, the drag point at
    H's start plus ``amplitude`` (m, in O) times sin(2 pi t / period), from ``start`` s on
    (MuJoCo pulls with a spring of ``vis.map.stiffness`` times the grabbed mass). Drives
    the viewer's own perturbation struct (the headless test)."""

    amplitude: tuple[float, float, float] = (0.0, 0.06, 0.0)
    period: float = 3.0
    start: float = 0.5

    def apply(self, pert: mujoco.MjvPerturb, m: mujoco.MjModel, d: mujoco.MjData,
              body: int, site_H: int, p_OH0: np.ndarray, t: float) -> None:
        if t < self.start:
            pert.active = 0
            return
        R = d.xmat[body].reshape(3, 3)
        pert.select = body
        pert.active = mujoco.mjtPertBit.mjPERT_TRANSLATE
        pert.localpos[:] = R.T @ (d.site_xpos[site_H] - d.xpos[body])
        pert.localmass = m.body_subtreemass[body]  # as mjv_initPerturb sets it
        pert.refselpos[:] = p_OH0 + np.asarray(self.amplitude) * np.sin(
            2 * np.pi * (t - self.start) / self.period)
        pert.refquat[:] = d.xquat[body]


def view(scenario: Scenario, seconds: float | None = None, script: ScriptedDrag | None = None,
         screenshot: str | None = None, realtime: bool = True) -> HandLoop:
    """Open MuJoCo's passive viewer on the closed loop until the window closes (or for
    ``seconds`` of simulated time); returns the loop (its :meth:`HandLoop.result`). A reset
    (Delete) starts a new run in a new window."""
    loop = HandLoop(scenario)
    while _session(loop, seconds, script, screenshot, realtime) == "reset":
        loop.reset()
    return loop


def _session(loop: HandLoop, seconds: float | None, script: ScriptedDrag | None,
             screenshot: str | None, realtime: bool) -> str:
    """One viewer window on the loop's current run: "reset" when Delete was pressed."""
    import threading

    # The viewer renders on a daemon thread that closing only asks to stop: left running,
    # it swaps buffers on a window GLFW's exit handler is destroying (GLXBadDrawable, and
    # Xlib's exit from that thread deadlocks the interpreter's shutdown). Join it.
    before = set(threading.enumerate())
    try:
        return _window(loop, seconds, script, screenshot, realtime)
    finally:
        for thread in set(threading.enumerate()) - before:
            thread.join(timeout=10.0)


def _window(loop: HandLoop, seconds: float | None, script: ScriptedDrag | None,
            screenshot: str | None, realtime: bool) -> str:
    import mujoco.viewer

    sc = loop.scenario
    plant = loop.run.plant
    m, d, body, iH = plant.model, plant.data, plant._body_obj, plant._site["H"]
    m.vis.scale.selectpoint = 0.03  # MuJoCo's drag marker: 1.6 cm across, not 10
    p_OH0 = plant.site_position("H")
    half = S.ghost_half_sizes(sc)
    R_EG, p_EG = np.asarray(sc.object.R_EG), np.asarray(sc.object.p_EG_E)
    per_sync = max(1, int(round(SYNC_EVERY_S / sc.run.control_dt)))
    keys: list[int] = []
    pert = mujoco.MjvPerturb()
    mujoco.mjv_defaultPerturb(pert)
    with mujoco.viewer.launch_passive(m, d, key_callback=keys.append, show_left_ui=False,
                                      show_right_ui=False) as handle:
        cam = S.camera_for(np.vstack([d.site_xpos[iH], d.xpos[body]]))
        handle.cam.lookat[:], handle.cam.distance = cam.lookat, cam.distance
        handle.cam.elevation, handle.cam.azimuth = cam.elevation, cam.azimuth
        t_wall = time.perf_counter() - loop.time
        while handle.is_running() and (seconds is None or loop.time < seconds):
            while keys:
                key = keys.pop(0)
                if key == KEY_INSERT:
                    loop.set_method("easy" if loop.method == "dob" else "dob")
                elif key == KEY_DELETE:
                    return "reset"
            with handle.lock():
                if script is not None:
                    script.apply(handle.perturb, m, d, body, iH, p_OH0, loop.time)
                for name in ("select", "active", "localpos", "refpos", "refselpos", "refquat",
                             "localmass", "scale"):
                    setattr(pert, name, getattr(handle.perturb, name))
                d.xfrc_applied[:] = 0.0
                for _ in range(per_sync):
                    F = hand_wrench(m, d, pert, body, iH)
                    if pert.active and pert.select not in (body, 0):
                        d.xfrc_applied[pert.select] = 0.0
                        mujoco.mjv_applyPerturbForce(m, d, pert)  # a push on the robot
                    loop.step(F)
                cyc = loop.run.cycle
                R_OB = d.site_xmat[plant._site["B"]].reshape(3, 3)
                F_hat = np.concatenate([R_OB @ cyc.F_Ba_B_hat[:3], R_OB @ cyc.F_Ba_B_hat[3:]])
                scn = handle.user_scn
                scn.ngeom = 0
                R_ref = cyc.R_ref
                S.decorate(scn, (R_ref @ R_EG, cyc.p_ref + R_ref @ p_EG), half,
                           d.site_xpos[iH], loop.hand.copy(), F_hat)
            state = "diverged, Delete resets" if loop.code else f"{loop.time:6.2f} s"
            handle.set_texts((None, None, f"estimate: {loop.method.upper()}   {state}",
                              "Insert: DOB/easy   Delete: reset   "
                              "Ctrl+right-drag the object: pull it"))
            handle.sync()
            if realtime:
                lag = loop.time - (time.perf_counter() - t_wall)
                if lag > 0:
                    time.sleep(lag)
        if screenshot is not None:
            _grab(screenshot)
    return "closed"


def _grab(path: str) -> None:
    """A screenshot of the X display (the viewer's window) as PNG."""
    from PIL import ImageGrab

    time.sleep(0.3)  # let the last frame reach the screen
    ImageGrab.grab().save(path)
