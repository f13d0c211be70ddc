"""A virtual disc on a spindle (Table III, E2) pushed at its rim by a wrench pulse.

The operator holds the disc at H (its rim, 0.15 m from the centre G along Z_G) and pushes
tangentially (along Y_G) with 20 N for 0.3 s. The compliance centre C sits at G's initial pose:
the stiff translational springs (8000 N/m) keep the centre almost still while the soft
rotational spring (19.1 N m/rad, damping ratio 1.2 about the disc's axis X_G, which is vertical)
lets the disc turn and come back. Both orientation laws are run; for a rotation about the
spindle they differ only at second order (k sin(angle) against k angle).

Run:  python examples/virtual_disc_pulse.py [OUTPUT_DIR]   (default ./results/examples)
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from odv.experiments import layout
from odv.virtual import VirtualModel, table3_params, wrench_to_G

DT = 0.002
T_END = 3.0
PULSE = (0.1, 0.4)  # s
FORCE = 20.0  # N, along Y_G at H


def simulate(law: str) -> dict[str, np.ndarray]:
    # G = C aligned with B at phi_E = 0: X_G = -Z_O (vertical), Y_G = X_O, Z_G = -Y_O
    R_OG0 = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, -1.0], [-1.0, 0.0, 0.0]])
    p_OG0 = np.array(layout.p_EG_E)  # E at O's origin with R_OE = I: G = E + p_EG
    params = table3_params("E2", orientation_law=law, R_OC=R_OG0, p_OC=p_OG0)
    vim = VirtualModel(params, DT)
    n = int(round(T_END / DT))
    out = {k: np.zeros((n + 1, 3)) for k in ("p_OG", "p_OH", "w")}
    out["angle"] = np.zeros(n + 1)
    out["t"] = DT * np.arange(n + 1)
    F_H_H = np.zeros(6)
    for k in range(n + 1):
        if k:
            t = (k - 1) * DT
            F_H_H[1] = FORCE if PULSE[0] <= t < PULSE[1] else 0.0
            vim.step(wrench_to_G(F_H_H, np.eye(3), layout.p_GH_G))  # eq. (1), H aligned with G
        out["p_OG"][k] = vim.p_OG
        out["p_OH"][k] = vim.point_state(layout.p_GH_G).p_OX
        out["w"][k] = vim.w_OG_G
        R_CG = params.R_OC.T @ vim.R_OG
        out["angle"][k] = np.arctan2(R_CG[2, 1], R_CG[1, 1])  # rotation about X_G = X_C
    return out


def main(argv: list[str]) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir = Path(argv[1]) if len(argv) > 1 else Path("results/examples")
    out_dir.mkdir(parents=True, exist_ok=True)
    runs = {law: simulate(law) for law in ("euler_zyz", "quaternion")}
    r = runs["euler_zyz"]
    fig, ax = plt.subplots(1, 3, figsize=(13, 3.8))
    for law, s in runs.items():
        ls = "-" if law == "euler_zyz" else "--"
        ax[0].plot(s["t"], np.degrees(s["angle"]), ls, label=f"about X_G ({law})")
    ax[0].axvspan(*PULSE, color="0.9", label=f"{FORCE:.0f} N pulse at H")
    ax[0].set(xlabel="t [s]", ylabel="disc angle [deg]", title="rotation about the spindle")
    ax[0].legend(fontsize=8)
    ax[1].plot(r["t"], 1e3 * (r["p_OG"] - r["p_OG"][0]))
    ax[1].legend(["x", "y", "z"], fontsize=8)
    ax[1].set(xlabel="t [s]", ylabel="centre G displacement [mm]", title="K_P = 8000 N/m")
    ax[2].plot(r["p_OH"][:, 0], r["p_OH"][:, 1])
    ax[2].plot(r["p_OG"][0, 0], r["p_OG"][0, 1], "k+", ms=12, label="C (spindle)")
    ax[2].set(xlabel="x_O [m]", ylabel="y_O [m]", title="handle H in the X_O-Y_O plane")
    ax[2].axis("equal")
    ax[2].legend(fontsize=8)
    fig.suptitle("Virtual disc (Table III, E2) pushed at its rim")
    fig.tight_layout()
    path = out_dir / "virtual_disc_pulse.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    peak = np.degrees(np.abs(r["angle"]).max())
    diff = np.abs(runs["euler_zyz"]["angle"] - runs["quaternion"]["angle"]).max()
    print(f"peak disc angle {peak:.2f} deg; laws differ by {np.degrees(diff):.2e} deg; "
          f"centre moved at most {1e3 * np.abs(r['p_OG'] - r['p_OG'][0]).max():.3f} mm")
    print(f"wrote {path}")
    return path


if __name__ == "__main__":
    main(sys.argv)
