"""A video of a run from MuJoCo's own renderer: the robot and the real object as the model
draws them, the virtual object as a ghost, the operator's hand and its force (true and
estimated), with the time written on each frame. MP4 (H.264) through imageio-ffmpeg
(``pip install odv[video]``).

MuJoCo picks its OpenGL platform when it is imported, so rendering runs in a process started
with ``MUJOCO_GL`` set (EGL unless the caller chose another): :func:`write_video` starts one.
"""

from __future__ import annotations

import multiprocessing
import os
import tempfile
from pathlib import Path

import numpy as np

from odv.experiments.runner import RunResult

#: the default clip: small and short, so that odv reproduce stays cheap
WIDTH, HEIGHT, FPS, MAX_SECONDS = 384, 288, 20, 10.0
LEGEND = "purple: virtual object, red: hand force, orange: its estimate"


def available() -> bool:
    """True when imageio-ffmpeg (the MP4 writer) is installed."""
    try:
        import imageio_ffmpeg  # noqa: F401
    except ImportError:
        return False
    return True


def frames(result: RunResult, width: int = WIDTH, height: int = HEIGHT, fps: int = FPS,
           max_seconds: float = MAX_SECONDS):
    """The video's frames (height x width x 3 uint8), one per 1/fps s of simulated time."""
    import mujoco
    from PIL import Image, ImageDraw, ImageFont

    from odv.experiments import scene as S

    replay = S.SceneReplay(result)
    log = result.log
    dt = float(log["t"][1] - log["t"][0]) if log.n > 1 else 1.0
    stride = max(1, int(round(1.0 / (fps * dt))))
    n = min(log.n, int(max_seconds / dt) + 1)
    path = np.column_stack([log["x_E"], log["y_E"], log["z_E"]])[:n]
    ghost = np.column_stack([log["x_G_vim"], log["y_G_vim"], log["z_G_vim"]])[:n]
    cam = S.camera_for(np.vstack([path, ghost]))
    sc = result.scenario
    title = f"{sc.name}, {sc.observer.method.upper()} estimate"
    from matplotlib import font_manager

    font = ImageFont.truetype(font_manager.findfont("DejaVu Sans"), 11)
    renderer = mujoco.Renderer(replay.model, height, width)
    flags = renderer.scene.flags  # shadows and reflections triple a software renderer's cost
    flags[mujoco.mjtRndFlag.mjRND_SHADOW] = flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
    try:
        for k in range(0, n, stride):
            f = replay.frame(k)
            renderer.update_scene(replay.data, cam)
            S.decorate(renderer.scene, f.ghost, replay.half_sizes, replay.hand(k),
                       f.wrench["H_true"], f.wrench["H_hat"])
            img = Image.fromarray(renderer.render())
            draw = ImageDraw.Draw(img)
            draw.text((6, 4), f"{title}   t = {f.t:5.2f} s", fill=(0, 0, 0), font=font)
            draw.text((6, height - 15), LEGEND, fill=(60, 60, 60), font=font)
            yield np.asarray(img)
    finally:
        renderer.close()


def _render_mp4(result: RunResult, path: str, width: int, height: int, fps: int,
                max_seconds: float) -> None:
    import imageio_ffmpeg

    writer = imageio_ffmpeg.write_frames(path, (width, height), fps=fps, codec="libx264",
                                         pix_fmt_out="yuv420p", macro_block_size=16,
                                         ffmpeg_log_level="error")
    writer.send(None)
    try:
        for img in frames(result, width, height, fps, max_seconds):
            writer.send(np.ascontiguousarray(img))
    finally:
        writer.close()


def render_mp4(result: RunResult, path: str | Path, width: int = WIDTH, height: int = HEIGHT,
               fps: int = FPS, max_seconds: float = MAX_SECONDS) -> Path:
    """Write the run's MP4 to ``path`` (atomically) in this process: MuJoCo must have been
    imported with an offscreen OpenGL (``MUJOCO_GL=egl``); see :func:`write_video`."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=p.parent, prefix=f".{p.stem}.", suffix=p.suffix)
    os.close(fd)
    try:
        _render_mp4(result, tmp, width, height, fps, max_seconds)
        os.chmod(tmp, 0o644)
        os.replace(tmp, p)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return p


def offscreen_here() -> bool:
    """True when this process's MuJoCo was imported with an offscreen OpenGL (EGL, OSMesa)."""
    from mujoco.rendering.classic import gl_context

    return getattr(gl_context, "_MUJOCO_GL", "") in ("egl", "osmesa")


def write_video(result: RunResult, path: str | Path, **kwargs) -> Path:
    """:func:`render_mp4`, here if MuJoCo renders offscreen in this process, else in a
    worker process started with ``MUJOCO_GL`` (default ``egl``)."""
    if offscreen_here():
        return render_mp4(result, path, **kwargs)
    env = os.environ.get("MUJOCO_GL")
    os.environ["MUJOCO_GL"] = env or "egl"  # the spawned worker inherits it
    try:
        ctx = multiprocessing.get_context("spawn")
        with ctx.Pool(1) as pool:
            return pool.apply(render_mp4, (result, path), kwargs)
    finally:
        if env is None:
            del os.environ["MUJOCO_GL"]
