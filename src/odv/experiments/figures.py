"""The paper's Figs. 12-14 regenerated with the ground truth beside the estimates, and a
top-view animation. Each function returns the image as bytes (written atomically by the
caller); matplotlib is imported only here, lazily."""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from odv.experiments import layout as L
from odv.experiments.metrics import COMPONENTS, filtered_truth, quat_angle
from odv.experiments.runner import IdealResult, RunResult


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def prepare() -> None:
    """What the first figure of a process pays before it draws anything (matplotlib's
    import, its fonts, the mathtext parser, the PNG writer: 0.35-0.5 s), paid ahead by
    drawing a small figure; ``odv simulate`` does it in a child process during the runs
    (odv.forked)."""
    fig = _figure((1.0, 1.0), left=0.3, right=0.9, bottom=0.3, top=0.9)
    ax = fig.add_subplot()
    ax.plot([0.0, 1.0], [0.0, 1.0], label=r"$\hat f$")
    ax.legend(fontsize=8)
    _png(fig)


def _figure(figsize: tuple[float, float], **margins: float) -> Any:
    """A figure on matplotlib's Agg canvas (no pyplot, no global state) with fixed margins
    (fractions of the figure, as ``subplots_adjust`` takes them): a fixed layout costs nothing
    where the tight layout (without ``margins``) measures every text first."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, layout=None if margins else "tight")
    if margins:
        fig.subplots_adjust(**margins)
    return fig


def _png(fig: Any, dpi: float = 110.0) -> bytes:
    """The figure drawn on matplotlib's Agg canvas at ``dpi``, as a PNG: the pixels
    ``savefig`` writes (the same RGBA rows, pixels per metre and Software text), compressed
    by zlib at level 1 without PNG's row filters: half the time of savefig's encoding through
    Pillow (at the same level, with filters), for files 1-15 % larger on these figures."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = FigureCanvasAgg(fig)
    fig.dpi = dpi
    canvas.draw()
    return png_bytes(np.asarray(canvas.buffer_rgba()), dpi)


def png_bytes(rgba: np.ndarray, dpi: float) -> bytes:
    """An 8-bit RGBA image (h x w x 4) as a PNG file with ``dpi`` and matplotlib's Software
    text, as savefig writes them."""
    import struct
    import zlib

    import matplotlib

    def chunk(kind: bytes, data: bytes) -> bytes:
        body = kind + data
        return struct.pack(">I", len(data)) + body + struct.pack(">I", zlib.crc32(body))

    h, w = rgba.shape[:2]
    rows = np.empty((h, 1 + 4 * w), dtype=np.uint8)
    rows[:, 0] = 0  # filter type None on every row
    rows[:, 1:] = rgba.reshape(h, 4 * w)
    ppm = int(dpi / 0.0254 + 0.5)  # as Pillow rounds it
    software = (f"Software\0Matplotlib version{matplotlib.__version__}, "
                "https://matplotlib.org/").encode("latin-1")
    return b"".join([b"\x89PNG\r\n\x1a\n",
                     chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 6, 0, 0, 0)),
                     chunk(b"tEXt", software),
                     chunk(b"pHYs", struct.pack(">IIB", ppm, ppm, 1)),
                     chunk(b"IDAT", zlib.compress(rows.tobytes(), 1)),
                     chunk(b"IEND", b"")])


def _truth(result: RunResult, truths: dict | None, component: str) -> np.ndarray:
    """The component's filtered truth, from ``truths`` when there."""
    if truths is not None and component in truths:
        return truths[component]
    return filtered_truth(result, component)


def _label(result: RunResult) -> str:
    sc = result.scenario
    s = sc.sensor
    sensor = "ideal sensor" if not any(s.noise_std) and s.delay_samples == 0 else (
        f"sensor delay {s.delay_samples} x {sc.run.control_dt * 1e3:g} ms, noise")
    return f"{sc.name}, {sc.observer.method.upper()} estimate, {sensor}"


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x)))) if x.size else float("nan")


def fig12_png(result: RunResult, truths: dict | None = None) -> bytes:
    """Fig. 12 (E1), along Z_B: the sensor alone (-f_bar_Bm), the estimate f_hat_Ba, the
    true f_Ba and the true f_Ba through the observer's Q filter (what an exact observer would
    output); below, the errors against that filtered truth, with their RMS; at the bottom the
    inertial force m z_ddot_B that the DOB adds to the sensor. ``truths``: the run's
    filtered_truths, when the caller has them."""
    log = result.log
    t = log["t"]
    m = result.scenario.observer.mass
    q_true = _truth(result, truths, "fz")
    sensor, hat = -log["F_Bm_bar_B_fz"], log["F_Ba_B_hat_fz"]
    fig = _figure((8, 8.5), left=0.1, right=0.97, top=0.955, bottom=0.06, hspace=0.12)
    a1, a2, a3 = fig.subplots(3, 1, sharex=True, height_ratios=[2.2, 1.4, 1.2])
    a1.plot(t, log["F_Ba_B_true_fz"], color="0.65", lw=3.5, label=r"${}^B f_{Baz}$ true")
    a1.plot(t, q_true, color="k", lw=1.6, label=r"$Q\,{}^B f_{Baz}$: the truth through Q")
    a1.plot(t, sensor, color="tab:orange", lw=1, label=r"$-{}^B\bar f_{Bmz}$ (sensor alone)")
    a1.plot(t, hat, "--", color="tab:blue", lw=1.2,
            label=r"${}^B\hat f_{Baz}$ (" + result.scenario.observer.method.upper() + ")")
    a1.set_ylabel("force along $Z_B$ [N]")
    a1.legend(loc="upper right", fontsize=8, ncol=2)
    a1.set_title(_label(result), y=1.0)  # placed, not measured against the ticks
    ref = _rms(log["F_Ba_B_true_fz"])
    for y, color, name in ((sensor - q_true, "tab:orange", r"$-{}^B\bar f_{Bmz}$"),
                           (hat - q_true, "tab:blue", r"${}^B\hat f_{Baz}$")):
        err, share = _rms(y), _rms(y) / ref
        a2.plot(t, y, color=color, lw=1,
                label=f"{name} $- Q\\,f_{{Baz}}$: RMS {err:.3f} N = {share:.3f} of the wrench")
    a2.axhline(0.0, color="k", lw=0.6)
    a2.set_ylabel("error [N]")
    a2.legend(loc="upper right", fontsize=8)
    a3.plot(t, m * log["a_bar_B_z"], color="tab:green", label=r"$m\,{}^B\ddot{\bar z}_B$")
    a3.plot(t, m * log["w_B_x"] * log["v_B_y"], color="tab:red", lw=1,
            label=r"$m\,{}^B\omega_{Bx}\,{}^B\dot y_B$")
    a3.set_ylabel("inertial force [N]")
    a3.set_xlabel("t [s]")
    a3.legend(loc="upper right", fontsize=8)
    for a in (a1, a2, a3):
        a.grid(alpha=0.3)
    return _png(fig)


def fig13_png(result: RunResult) -> bytes:
    """Fig. 13: ^H f_hat_ay, ^H f_hat_az, ^H n_hat_ax with the truth (E2)."""
    log = result.log
    t = log["t"]
    fig = _figure((8, 7), left=0.1, right=0.97, top=0.945, bottom=0.07, hspace=0.12)
    axes = fig.subplots(3, 1, sharex=True)
    for ax, c, unit in zip(axes, ("fy", "fz", "nx"), ("N", "N", "N m"), strict=True):
        ax.plot(t, log[f"F_a_H_hat_{c}"], color="tab:blue", label=f"$^H\\hat {c[0]}_{{a{c[1]}}}$")
        ax.plot(t, log[f"F_a_H_true_{c}"], "k--", lw=1, label="true")
        ax.set_ylabel(f"[{unit}]")
        ax.legend(loc="upper right", fontsize=8)
        ax.grid(alpha=0.3)
    axes[0].set_title(_label(result), y=1.0)
    axes[-1].set_xlabel("t [s]")
    return _png(fig)


def fig14_png(result: RunResult, ideal: IdealResult | None = None) -> bytes:
    """Fig. 14 (E2): left, the paths in X_O-Y_O of E and its reference (top), and of the
    operator's hand H with the robot beside H on the ideal virtual object (no robot: what the
    operator should feel; bottom); right, the heading phi_E with its reference and the ideal
    object's, and the hand's distance from its ideal path (mm) and heading difference (mrad)
    over time."""
    log = result.log
    t = log["t"]
    fig = _figure((12, 7), left=0.065, right=0.985, top=0.92, bottom=0.075, wspace=0.22,
                  hspace=0.2)
    gs = fig.add_gridspec(2, 2, width_ratios=[1.0, 1.25])
    a0 = fig.add_subplot(gs[0, 0])
    a1 = fig.add_subplot(gs[1, 0])
    a2 = fig.add_subplot(gs[0, 1])
    a3 = fig.add_subplot(gs[1, 1], sharex=a2)
    a0.plot(log["x_E_ref"], log["y_E_ref"], color="tab:orange", lw=2.5, label="E's reference")
    a0.plot(log["x_E"], log["y_E"], "k--", lw=1, label="E (robot)")
    a1.plot(log["x_H"], log["y_H"], color="tab:red", lw=2.5, label="hand H, with the robot")
    a2.plot(t, log["phi_E_ref"], color="tab:orange", lw=2.5, label="reference")
    a2.plot(t, log["phi_E"], "k--", lw=1, label=r"$\phi_E$ (robot)")
    if ideal is not None:
        n = min(log.n, ideal.t.size)
        a1.plot(ideal.p_OH[:n, 0], ideal.p_OH[:n, 1], ":", color="tab:green", lw=2,
                label="hand H, ideal object")
        a2.plot(ideal.t[:n], ideal.phi[:n], ":", color="tab:green", lw=2,
                label="ideal object (no robot)")
        dp = np.hypot(log["x_H"][:n] - ideal.p_OH[:n, 0], log["y_H"][:n] - ideal.p_OH[:n, 1])
        dphi = log["phi_E"][:n] - ideal.phi[:n]
        a3.plot(t[:n], 1e3 * dp, color="tab:red", label="hand's distance from its ideal path [mm]")
        a3.plot(t[:n], 1e3 * dphi, color="tab:purple", lw=1,
                label="heading minus the ideal's [mrad]")
        a3.legend(loc="upper right", fontsize=8)
    a3.axhline(0.0, color="k", lw=0.6)
    a3.set_ylabel("difference [mm], [mrad]")
    for a in (a0, a1):
        a.set_xlabel("$X_O$ [m]")
        a.set_ylabel("$Y_O$ [m]")
        a.axis("equal")
        a.legend(fontsize=8, loc="best")
    a2.set_ylabel(r"$\phi_E$ [rad]")
    a2.legend(fontsize=8, loc="upper right")
    a3.set_xlabel("t [s]")
    for a in (a0, a1, a2, a3):
        a.grid(alpha=0.3)
    fig.suptitle(_label(result))
    return _png(fig)


def is_planar(result: RunResult) -> bool:
    """Whether the run renders only the planar SCARA's components (the paper's figures)."""
    return set(result.rendered) <= set(COMPONENTS)


def estimate_3d_png(result: RunResult, truths: dict | None = None) -> bytes:
    """The estimate at B in B in all six components (a 6- or 7-joint arm in 3-D): the true
    wrench (pale), the true wrench through the observer's Q filter (black: what an exact
    observer would output) and the estimate (blue, beneath), with the RMS of the estimate
    minus the filtered truth (``truths``: the run's filtered_truths, when the caller has
    them)."""
    log = result.log
    t = log["t"]
    fig = _figure((12, 6))
    axes = fig.subplots(2, 3, sharex=True)
    for ax, c in zip(axes.ravel(), ("fx", "fy", "fz", "nx", "ny", "nz"), strict=True):
        q_true, hat = _truth(result, truths, c), log[f"F_Ba_B_hat_{c}"]
        ax.plot(t, hat, color="tab:blue", lw=0.6, alpha=0.7, label="estimate")
        ax.plot(t, log[f"F_Ba_B_true_{c}"], color="0.6", lw=3, alpha=0.6, label="true")
        ax.plot(t, q_true, color="k", lw=1.2, label="true through Q")
        unit = "N" if c[0] == "f" else "N m"
        ax.set_title(rf"${{}}^B\hat {c[0]}_{{a{c[1]}}}$: error RMS {_rms(hat - q_true):.3f} "
                     f"{unit}", fontsize=9)
        ax.set_ylabel(f"[{unit}]")
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=7, loc="best")
    for ax in axes[1]:
        ax.set_xlabel("t [s]")
    fig.suptitle(_label(result) + ": the operator's wrench at B, in B")
    return _png(fig)


def hand_paths_png(title: str, runs: list[tuple[str, str, dict]], ideal: dict) -> bytes:
    """The operator's hand on rendered objects against the same operator on the ideal one:
    H's displacement from its start along X_O, Y_O, Z_O (mm, above) and the angle H has
    turned since the start (deg, below). ``runs``: (label, line style, trace) with a trace a
    dict of ``t`` (s), ``p_H`` (n x 3, m) and ``turn`` (rad); ``ideal`` a trace too."""
    from matplotlib.lines import Line2D

    fig = _figure((9.5, 6.0))
    a1, a2 = fig.subplots(2, 1, sharex=True)
    p0 = ideal["p_H"][0]
    colours = ("tab:blue", "tab:orange", "tab:green")
    for i, c in enumerate(colours):
        a1.plot(ideal["t"], 1e3 * (ideal["p_H"][:, i] - p0[i]), "-", color=c, lw=2.5,
                alpha=0.35)
        for _, style, tr in runs:
            a1.plot(tr["t"], 1e3 * (tr["p_H"][:, i] - p0[i]), style, color=c, lw=1.0)
    a1.set_ylabel("H's displacement [mm]")
    # colour: the axis, style: the run (nine curves, six legend entries, beside the axes)
    keys = [Line2D([], [], color=c, lw=2.0, label=f"along {axis}_O")
            for axis, c in zip("XYZ", colours, strict=True)]
    keys += [Line2D([], [], color="grey", lw=2.5, alpha=0.5, label="ideal object")]
    keys += [Line2D([], [], color="grey", ls=style, lw=1.0, label=label)
             for label, style, _ in runs]
    a1.legend(handles=keys, fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    a2.plot(ideal["t"], np.degrees(ideal["turn"]), "-", color="k", lw=2.5, alpha=0.3,
            label="ideal object")
    for (label, style, tr), c in zip(runs, ("tab:red", "tab:purple", "tab:brown"),
                                     strict=False):
        a2.plot(tr["t"], np.degrees(tr["turn"]), style, color=c, lw=1.0, label=label)
    a2.set_ylabel("angle H has turned since the start [deg]")
    a2.set_xlabel("time [s]")
    a2.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    for a in (a1, a2):
        a.grid(alpha=0.3)
    fig.suptitle(title)
    return _png(fig)


def hand_traces(result: RunResult, ideal: IdealResult, every: int = 1) -> tuple[dict, dict]:
    """The traces of :func:`hand_paths_png` of a run and of its ideal-object run (every
    ``every``-th sample, over their common length)."""
    log = result.log
    n = min(log.n, ideal.t.size)
    k = slice(0, n, every)
    q_H = log.group("qw_H", 4)
    run = {"t": log["t"][k], "p_H": np.column_stack([log["x_H"], log["y_H"], log["z_H"]])[k],
           "turn": quat_angle(q_H, q_H[0])[k]}
    ide = {"t": ideal.t[k], "p_H": ideal.p_OH[k],
           "turn": quat_angle(ideal.q_OH[:n], ideal.q_OH[0])[::every]}
    return run, ide


def animation_gif(result: RunResult, fps: int = 12, max_seconds: float | None = None) -> bytes:
    """Top view of the robot, the real rod and the virtual disc (G, radius 0.15 m)."""
    plt = _pyplot()
    from matplotlib.animation import FuncAnimation, PillowWriter
    from matplotlib.patches import Circle

    from odv.robot.model import RobotModel

    log = result.log
    rb = result.scenario.robot
    robot = RobotModel(rb.model, rb.joints, rb.site)
    bodies = [int(robot.model.jnt_bodyid[j]) for j in robot.joint_ids]
    dt = result.scenario.run.control_dt
    stride = max(1, int(round(1.0 / (fps * dt))))
    n = log.n if max_seconds is None else min(log.n, int(max_seconds / dt))
    frames = range(0, n, stride)
    q = log.joints("q")
    fig, ax = plt.subplots(figsize=(5, 5))
    ax.set_xlim(-0.2, 1.0)
    ax.set_ylim(-0.3, 0.9)
    ax.set_aspect("equal")
    ax.set_xlabel("$X_O$ [m]")
    ax.set_ylabel("$Y_O$ [m]")
    ax.grid(alpha=0.3)
    (links,) = ax.plot([], [], "-o", color="tab:blue", lw=5, alpha=0.7, label="robot")
    (rod,) = ax.plot([], [], "-", color="goldenrod", lw=3, label="real rod")
    (weight,) = ax.plot([], [], "o", color="saddlebrown", ms=10)
    disc = Circle((0, 0), L.DISC_RADIUS, fill=False, color="tab:purple", lw=2,
                  label="virtual disc")
    ax.add_patch(disc)
    (spoke,) = ax.plot([], [], "-", color="tab:purple", lw=1)
    (hand,) = ax.plot([], [], "s", color="tab:red", ms=7, label="operator's hand (H)")
    title = ax.set_title("")
    ax.legend(loc="upper left", fontsize=7)
    def draw(k: int):
        robot.evaluate(q[k])  # the joints' positions from the robot's own model
        joints = robot.data.xpos[bodies]
        xE, yE, phi = log["x_E"][k], log["y_E"][k], log["phi_E"][k]
        links.set_data([*joints[:, 0], xE], [*joints[:, 1], yE])
        zB = np.array([np.sin(phi), -np.cos(phi)])
        end = np.array([xE, yE]) + 0.41 * zB
        rod.set_data([xE, end[0]], [yE, end[1]])
        weight.set_data([end[0]], [end[1]])
        # the virtual disc: centre G of the reference, turning with the reference heading
        phr = log["phi_E_ref"][k]
        R = np.array([[np.cos(phr), -np.sin(phr)], [np.sin(phr), np.cos(phr)]])
        pE = np.array([log["x_E_ref"][k], log["y_E_ref"][k]])
        pG = pE + R @ L.p_EG_E[:2]
        disc.center = (pG[0], pG[1])
        rim = pG + R @ (L.p_EH_E[:2] - L.p_EG_E[:2])
        spoke.set_data([pG[0], rim[0]], [pG[1], rim[1]])
        hand.set_data([log["x_H"][k]], [log["y_H"][k]])
        title.set_text(f"{result.scenario.name}  t = {log['t'][k]:.2f} s")
        return links, rod, weight, disc, spoke, hand, title

    anim = FuncAnimation(fig, draw, frames=frames, blit=False)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "anim.gif"
        anim.save(path, writer=PillowWriter(fps=fps))
        plt.close(fig)
        return path.read_bytes()
