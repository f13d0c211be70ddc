"""Top view (X_O-Y_O plane) of the testbed at q0: links, E, B, H, G = C, the rod, the disc.

Positions are read from the MJCF model (sites E, B, H, G) so the figure shows what is
simulated. ``python -m odv.experiments.layout_figure [PATH]`` regenerates it (default
``docs/figures/layout.png``).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from odv.experiments.layout import DISC_RADIUS
from odv.sim.plant import Q0, Plant


def _xy(p: np.ndarray) -> tuple[float, float]:
    """The (x_O, y_O) of a point, as matplotlib's stubs want a 2-tuple."""
    return float(p[0]), float(p[1])


def draw_layout(path: str | Path, q0: tuple[float, float, float] = Q0) -> Path:
    """Draw the layout at joint angles ``q0`` (rad) and save it to ``path`` (PNG, SVG, ...)."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle

    plant = Plant()
    plant.reset(q0)
    d, m = plant.data, plant.model
    joints = [d.xpos[m.body(b).id][:2] for b in ("link1", "link2", "link3")]
    R_OE, p_OE = plant.pose_OE()
    R_OB, p_OB = plant.pose_OB()
    _, p_OH = plant.pose_OH()
    _, p_OG = plant.pose_OG()
    rod_end = p_OE + R_OE @ np.array([0.0, -0.41, 0.0])

    fig, ax = plt.subplots(figsize=(7, 7))
    chain = np.array([*joints, p_OE[:2]])
    ax.plot(chain[:, 0], chain[:, 1], "-", color="tab:blue", lw=6, alpha=0.6, label="SCARA links")
    ax.plot(chain[:-1, 0], chain[:-1, 1], "o", color="k", ms=7, label="joints j1, j2, j3")
    ax.plot(*zip(p_OE[:2], rod_end[:2], strict=True), "-", color="goldenrod", lw=3, label="rod")
    ax.add_patch(Circle(_xy(rod_end), 0.03, color="saddlebrown", label="end weight"))
    ax.add_patch(
        Circle(
            _xy(p_OG),
            DISC_RADIUS,
            fill=False,
            ls="--",
            color="tab:green",
            lw=1.5,
            label="virtual disc (0.3 m)",
        )
    )
    pts = {"E": p_OE, "B": p_OB, "H": p_OH, "G = C": p_OG}
    colors = {"E": "red", "B": "blue", "H": "magenta", "G = C": "green"}
    for name, p in pts.items():
        ax.plot(p[0], p[1], "o", color=colors[name], ms=6)
        ax.annotate(name, _xy(p), textcoords="offset points", xytext=(6, 6), fontsize=11)
    # axes of E (X_E, Y_E) and the horizontal axes of B (Y_B, Z_B)
    s = 0.08
    for vec, lab, col in (
        (R_OE[:, 0], "X_E", "red"),
        (R_OE[:, 1], "Y_E", "red"),
        (R_OB[:, 1], "Y_B", "blue"),
        (R_OB[:, 2], "Z_B", "blue"),
    ):
        base = p_OE if lab.endswith("E") else p_OB
        ax.annotate(
            "",
            _xy(base + s * vec),
            _xy(base),
            arrowprops={"arrowstyle": "->", "color": col, "lw": 1.2},
        )
        ax.text(*_xy(base + 1.15 * s * vec), lab, color=col, fontsize=9)
    ax.annotate("", (0.1, 0.0), (0.0, 0.0), arrowprops={"arrowstyle": "->"})
    ax.annotate("", (0.0, 0.1), (0.0, 0.0), arrowprops={"arrowstyle": "->"})
    ax.text(0.1, -0.03, "X_O")
    ax.text(-0.05, 0.1, "Y_O")
    ax.set_aspect("equal")
    ax.grid(alpha=0.3)
    ax.set_xlabel("x_O [m]")
    ax.set_ylabel("y_O [m]")
    ax.set_title(f"Top view at q0 = ({q0[0]:.2f}, {q0[1]:.2f}, {q0[2]:.2f}) rad; X_B = -Z_O (down)")
    ax.legend(loc="upper left", fontsize=8)
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120, bbox_inches="tight")
    plt.close(fig)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m odv.experiments.layout_figure",
        description="Draw the SCARA testbed's layout (top view at q0) from its MJCF model.")
    parser.add_argument("path", nargs="?", default="docs/figures/layout.png",
                        help="the image to write (PNG, SVG, ...; default %(default)s)")
    args = parser.parse_args(argv)
    path = Path(args.path)
    if path.suffix.lower() not in (".png", ".svg", ".pdf"):  # matplotlib would add .png
        parser.error(f"{args.path}: must end in .png, .svg or .pdf")
    if path.is_dir():
        parser.error(f"{args.path}: is a directory")
    print(f"wrote {draw_layout(path)}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
