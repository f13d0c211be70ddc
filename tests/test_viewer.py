"""Watching a run: the scene replay, the Rerun recording, the MuJoCo video, the closed loop
under an outside hand (odv view's) and odv view itself under Xvfb."""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import subprocess
import sys
import time
from collections import Counter

import numpy as np
import pytest

from odv.experiments import scene as S
from odv.experiments.interactive import HandLoop
from odv.experiments.runner import run_scenario
from odv.experiments.scenario import load_scenario


@pytest.fixture(scope="module")
def e2_run():
    return run_scenario(load_scenario("E2", ["run.duration=0.4"]))


def test_ghost_is_the_inertia_ellipsoid():
    """The semi-axes give back the inertia of a uniform ellipsoid, I_x = m (b^2 + c^2) / 5;
    E2's disc (I about its axis = m R^2 / 2, about a diameter m R^2 / 4) is a flat ellipsoid
    of semi-axis R sqrt(5) / 2."""
    sc = load_scenario("E2")
    a = S.ghost_half_sizes(sc, thickness=0.0)
    R = 0.15
    assert a[0] < 0.01
    np.testing.assert_allclose(a[1:], R * np.sqrt(5) / 2, rtol=2e-3)
    m, (a0, b0, c0) = 3.0, (0.1, 0.2, 0.3)
    ell = sc.replace(virtual_object=dataclasses.replace(
        sc.virtual_object, mass=m, inertia_G=[m / 5 * (b0**2 + c0**2), m / 5 * (a0**2 + c0**2),
                                              m / 5 * (a0**2 + b0**2)]))
    np.testing.assert_allclose(S.ghost_half_sizes(ell), [a0, b0, c0], rtol=1e-9)


def test_scene_replay_starts_with_the_ghost_on_the_real_object(e2_run):
    replay = S.SceneReplay(e2_run)
    f = replay.frame(0)
    R_OG, p_OG = f.site["G"]
    np.testing.assert_allclose(f.ghost[1], p_OG, atol=1e-6)  # the VIM starts at G
    np.testing.assert_allclose(f.ghost[0], R_OG, atol=1e-6)
    np.testing.assert_allclose(f.site["C"][1], p_OG, atol=1e-9)  # C = G at the start
    # H from the kinematics is the logged H
    np.testing.assert_allclose(f.site["H"][1], replay.hand(0), atol=1e-9)
    assert {part for _, _, part in replay.geoms} >= {"robot", "object"}


def test_rerun_recording_has_every_entity_and_sample(e2_run, tmp_path):
    pytest.importorskip("rerun", reason="rerun-sdk not installed (pip install odv[viewer])")
    from rerun.chunk import RrdReader

    from odv.experiments.viewer_log import write_recording

    path = write_recording(tmp_path / "run.rrd", e2_run)
    rows: Counter[str] = Counter()
    static = set()
    for chunk in RrdReader(path).stream().collect().stream():
        if chunk.is_static:
            static.add(chunk.entity_path)
        else:
            rows[chunk.entity_path] += chunk.num_rows
    n = e2_run.log.n
    replay = S.SceneReplay(e2_run)
    scene = [f"/world/{part}/{name}" for _, name, part in replay.geoms if part != "world"]
    scene += ["/world/virtual_object", "/world/hand"]
    scene += [f"/world/frames/{f}" for f in ("E", "B", "G", "H", "C")]
    scene += [f"/world/wrench/{w}/{p}" for w in S.WRENCH_POINT for p in ("force", "moment")]
    signals = [f"/signals/{name}" for name, _, _ in e2_run.log.columns if name != "t"]
    for entity in scene + signals:
        assert rows[entity] == n, entity
    assert "/world/frames/O" in static
    assert len(signals) == len(e2_run.log.columns) - 1


def test_outside_hand_goes_through_the_sensor():
    """A constant 5 N push along Y_O at H (E2's hand, through the physics): the observer, which
    sees only the F/T sensor and the encoders, estimates it at H once its Q filter settled;
    no hand: the object stays put."""
    sc = load_scenario("E2", ["run.duration=0.6", "sensor.delay_samples=0",
                              "sensor.noise_std=[0, 0, 0, 0, 0, 0]",
                              "sensor.bias=[0, 0, 0, 0, 0, 0]"])
    still = HandLoop(sc)
    p0 = still.run.plant.site_position("E")
    for _ in range(200):
        still.step(np.zeros(6))
    assert np.linalg.norm(still.run.plant.site_position("E") - p0) < 1e-4
    loop = HandLoop(sc)
    F = np.array([0.0, 5.0, 0.0, 0.0, 0.0, 0.0])
    for _ in range(300):
        loop.step(F)
    res = loop.result()
    assert not res.diverged and sum(res.warnings.values()) == 0
    R_OH = loop.run.plant.site_pose("H")[0]
    f_H_true = R_OH.T @ F[:3]
    log = res.log
    np.testing.assert_allclose(log["F_a_H_true_fy"][-1], f_H_true[1], atol=1e-9)
    hat = np.array([log[f"F_a_H_hat_f{c}"][-1] for c in "yz"])
    np.testing.assert_allclose(hat, f_H_true[1:], atol=0.15)  # 3 % of 5 N
    # the estimate switched to "easy" and back
    loop.set_method("easy")
    assert loop.method == "easy"
    loop.set_method("dob")
    assert loop.method == "dob"


def test_video_has_frames_and_the_ghost(e2_run, tmp_path):
    ffmpeg = pytest.importorskip("imageio_ffmpeg",
                                 reason="imageio-ffmpeg not installed (pip install odv[video])")
    from odv.experiments.video import FPS, HEIGHT, WIDTH, write_video

    path = write_video(e2_run, tmp_path / "run.mp4")
    frames = list(ffmpeg.read_frames(str(path)))
    meta, images = frames[0], frames[1:]
    assert tuple(meta["size"]) == (WIDTH, HEIGHT)
    stride = round(1 / (FPS * e2_run.scenario.run.control_dt))  # one frame per 1/FPS s
    assert len(images) == -(-e2_run.log.n // stride)
    img = np.frombuffer(images[-1], np.uint8).reshape(HEIGHT, WIDTH, 3).astype(int)
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    purple = (b > 180) & (r > 150) & (g < 170) & (r - g > 40)  # the translucent ghost
    assert purple.sum() > 500


def _xvfb():
    exe = shutil.which("Xvfb")
    if exe is None:
        pytest.skip("Xvfb not installed (apt-get install xvfb)")
    display = f":{90 + os.getpid() % 50}"
    proc = subprocess.Popen([exe, display, "-screen", "0", "800x600x24", "-nolisten", "tcp"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    time.sleep(1.0)
    if proc.poll() is not None:
        pytest.skip("Xvfb did not start")
    return proc, display


def test_view_headless_scripted_drag(tmp_path):
    """odv view under Xvfb with the scripted drag: the session's figures of merit (as for a
    scripted operator) show the drag measured and estimated, and a screenshot is written."""
    proc, display = _xvfb()
    try:
        env = dict(os.environ, DISPLAY=display)
        shot = tmp_path / "view.png"
        out = subprocess.run(
            [sys.executable, "-m", "odv", "view", "E2", "--drag", "--seconds", "2.5",
             "--screenshot", str(shot), "--out", str(tmp_path / "session")],
            env=env, capture_output=True, text=True, timeout=300)
    finally:
        proc.terminate()
        proc.wait()
    assert out.returncode == 0, out.stderr
    m = json.loads((tmp_path / "session" / "metrics.json").read_text())
    assert m["stability"]["mujoco_warnings"] == 0 and not m["stability"]["diverged"]
    fy = m["estimate"]["fy"]
    assert fy["rms_truth"] > 1.0  # the drag pulls with newtons
    assert fy["nrms_vs_filtered"] < 0.1
    from PIL import Image

    img = np.asarray(Image.open(shot).convert("RGB")).astype(int)
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    assert ((b > 180) & (r > 150) & (g < 170) & (r - g > 40)).sum() > 500  # the ghost


def test_view_needs_a_display(tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    out = subprocess.run([sys.executable, "-m", "odv", "view", "E2"], env=env,
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 2
    assert out.stderr.startswith("error: view: needs a display")
    assert "Traceback" not in out.stderr


def test_simulate_refuses_a_bad_viewer_file_before_running(tmp_path):
    from odv.cli.main import main

    assert main(["simulate", "E2", "--log-viewer", str(tmp_path / "x.txt"),
                 "--out", str(tmp_path / "o")]) == 2
    assert not (tmp_path / "o").exists()
