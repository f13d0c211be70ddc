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


def stability_map_png(smap: StabilityMap) -> bytes:
    """One panel per implementation: stable (light) / unstable (dark) over (m_d/m, delay)."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, len(MAP_LOOPS), sharey=True, figsize=(12, 4))
    delay_ms = (1 + smap.delays) * smap.dt * 1e3
    for ax, name in zip(axes, MAP_LOOPS, strict=True):
        ax.pcolormesh(
            delay_ms,
            smap.ratios,
            smap.stable[name].astype(float),
            cmap="RdYlGn",
            vmin=0,
            vmax=1,
            shading="nearest",
        )
        ax.set_yscale("log")
        ax.set_xlabel("force-measurement delay (1 + N) dt [ms]")
        ax.set_title(f"{_LABELS[name]} (green: stable)", fontsize=9)
    axes[0].set_ylabel("m_d / m")
    fig.suptitle(
        f"Renderable virtual masses (Z-width), m = {smap.mass:g} kg, dt = {smap.dt * 1e3:g} ms"
    )
    return _save(plt, fig)


def _save(plt: Any, fig: Any) -> bytes:
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=120)
    plt.close(fig)
    return buf.getvalue()
