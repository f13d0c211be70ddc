"""Figures of the 1-DOF analysis (matplotlib imported lazily, Agg backend, PNG bytes out)."""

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


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def bode_png(result: Result, title: str, f_hz: np.ndarray | None = None) -> bytes:
    """Gain [dB re 1 m/N] and phase [deg] of V, V_easy, V_DOB from f_a to x (Figs. 7, 8)."""
    plt = _pyplot()
    f = np.logspace(-2, 2, 800) if f_hz is None else np.asarray(f_hz)
    w = 2 * np.pi * f
    fig, (ax_g, ax_p) = plt.subplots(2, 1, sharex=True, figsize=(7, 6))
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
    return _save(plt, fig)


#: the paper's operating points on the map: (label, m_d/m, extra delay N in samples, marker);
#: Figs. 7 and 8 are Table I's m = 20 kg with m_d = 15 and 1 kg
PAPER_POINTS = (("Fig. 7 (m_d = 15 kg)", 0.75, 0, "o"), ("Fig. 8 (m_d = 1 kg)", 0.05, 0, "s"))


def stability_map_png(smap: StabilityMap, points=PAPER_POINTS) -> bytes:
    """One panel per implementation: stable / unstable over (m_d/m, delay) in two colours of
    cividis (readable with any colour vision and in grey), a colour bar naming them, and
    ``points`` (label, m_d/m, extra delay N, marker) marked on every panel."""
    plt = _pyplot()
    from matplotlib.colors import BoundaryNorm, ListedColormap

    cmap = ListedColormap([plt.get_cmap("cividis")(0.1), plt.get_cmap("cividis")(0.9)])
    norm = BoundaryNorm([-0.5, 0.5, 1.5], 2)
    fig, axes = plt.subplots(1, len(MAP_LOOPS), sharey=True, figsize=(13, 4.6))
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
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=120)
    plt.close(fig)
    return buf.getvalue()


def _save(plt: Any, fig: Any) -> bytes:
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=120)
    plt.close(fig)
    return buf.getvalue()
