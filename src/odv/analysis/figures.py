"""Figures of the 1-DOF analysis (matplotlib imported lazily, its Agg canvas without pyplot,
fixed layouts, PNG bytes out)."""

from __future__ import annotations

import io
from typing import Any

import numpy as np

from odv.analysis.one_dof import Result
from odv.analysis.stability_map import MAP_LOOPS, StabilityMap

_LABELS = {
    "V": "V(s) (reference)",
    "easy": "V_easy (eq. 11, corrected)",
    "dob": "V_DOB (eq. 12)",
    "dob_nocomp": "DOB without compensation",
}


def figure(figsize: tuple[float, float], **margins: float) -> Any:
    """A figure on matplotlib's Agg canvas (no pyplot, no global state) with fixed margins
    (fractions of the figure, as ``subplots_adjust`` takes them): a fixed layout costs
    nothing where a tight layout measures every text first."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize)
    fig.subplots_adjust(**margins)
    return fig


def png(fig: Any, dpi: int = 120) -> bytes:
    """The figure as PNG bytes (zlib level 1: 4x faster to encode than the default level 6,
    files about 1.3x larger)."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, pil_kwargs={"compress_level": 1})
    return buf.getvalue()


def bode_png(result: Result, title: str, f_hz: np.ndarray | None = None) -> bytes:
    """Gain [dB re 1 m/N] and phase [deg] of V, V_easy, V_DOB from f_a to x (Figs. 7, 8)."""
    f = np.logspace(-2, 2, 800) if f_hz is None else np.asarray(f_hz)
    w = 2 * np.pi * f
    fig = figure((7, 6), left=0.12, right=0.975, top=0.945, bottom=0.085, hspace=0.1)
    ax_g, ax_p = fig.subplots(2, 1, sharex=True)
    for name, style in (("V", "k-"), ("easy", "r--"), ("dob", "b-.")):
        loop = result[name]
        x = 1j * w if not result.dt else np.exp(1j * w * result.dt)
        g = np.ravel(loop.tf(x))
        tag = "" if loop.stable else " [unstable]"
        label = (
            f"{_LABELS[name]}{tag}: zeta={loop.dominant_zeta:.3f} @ {loop.dominant_wn_hz:.2f} Hz"
        )
        ax_g.semilogx(f, 20 * np.log10(np.abs(g)), style, label=label)
        ax_p.semilogx(f, np.degrees(np.unwrap(np.angle(g))), style)
    ax_g.set_ylabel("gain |x/f_a| [dB re 1 m/N]")
    ax_p.set_ylabel("phase [deg]")
    ax_p.set_xlabel("frequency [Hz]")
    ax_g.set_title(title)
    ax_g.legend(fontsize=7)
    for ax in (ax_g, ax_p):
        ax.grid(True, which="both", alpha=0.3)
    return png(fig)


#: the paper's operating points on the map: (label, m_d/m, extra delay N in samples, marker);
#: Figs. 7 and 8 are Table I's m = 20 kg with m_d = 15 and 1 kg
PAPER_POINTS = (("Fig. 7 (m_d = 15 kg)", 0.75, 0, "o"), ("Fig. 8 (m_d = 1 kg)", 0.05, 0, "s"))


def stability_map_png(smap: StabilityMap, points=PAPER_POINTS) -> bytes:
    """One panel per implementation: stable / unstable over (m_d/m, delay) in two colours of
    cividis (readable with any colour vision and in grey), a colour bar naming them, and
    ``points`` (label, m_d/m, extra delay N, marker) marked on every panel."""
    from matplotlib import colormaps
    from matplotlib.colors import BoundaryNorm, ListedColormap

    cividis = colormaps["cividis"]
    cmap = ListedColormap([cividis(0.1), cividis(0.9)])
    norm = BoundaryNorm([-0.5, 0.5, 1.5], 2)
    fig = figure((13, 4.6), left=0.055, right=0.935, top=0.87, bottom=0.115, wspace=0.1)
    axes = fig.subplots(1, len(MAP_LOOPS), sharey=True)
    delay_ms = (1 + smap.delays) * smap.dt * 1e3
    mesh = None
    for ax, name in zip(axes, MAP_LOOPS, strict=True):
        mesh = ax.pcolormesh(delay_ms, smap.ratios, smap.stable[name].astype(float),
                             cmap=cmap, norm=norm, shading="nearest")
        for label, ratio, n, marker in points:
            ax.plot((1 + n) * smap.dt * 1e3, ratio, marker, color="#d62728", mfc="white",
                    mew=1.8, ms=8, label=label, clip_on=False)
        ax.set_yscale("log")
        ax.set_xlabel("force-measurement delay (1 + N) dt [ms]")
        ax.set_title(_LABELS[name], fontsize=9)
    axes[0].set_ylabel("m_d / m")
    axes[0].legend(loc="lower right", fontsize=7, framealpha=0.9)
    cbar = fig.colorbar(mesh, ax=list(axes), ticks=[0, 1], fraction=0.025, pad=0.02)
    cbar.ax.set_yticklabels(["unstable", "stable"])
    fig.suptitle(
        f"Renderable virtual masses (Z-width), 1-DOF loops of Table I (m = {smap.mass:g} kg), "
        f"dt = {smap.dt * 1e3:g} ms"
    )
    return png(fig)
