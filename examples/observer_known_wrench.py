"""The handling-wrench observer recovering a known operator wrench from a synthetic motion.

The object (the paper's rod, Table III) moves in 3-D (translation and rotation about a moving
axis, 0.5-1 Hz) while an "operator" pushes with a known wrench: two smooth pulses. The sensor
wrench at E follows from Newton-Euler. The DOB (eq. 19) recovers the operator's wrench with
Q's lag; the easy estimate -Q f_m (Sec. III-A) is off by the object's inertial wrench.

    .venv/bin/python examples/observer_known_wrench.py [output_dir]

writes observer_known_wrench.png to output_dir (default ./results/examples).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from odv.estimation import HandlingWrenchObserver, ObserverParams
from odv.estimation import rigid_body as rb

DT = 0.002
T = 6.0


def operator_wrench(t: float) -> np.ndarray:
    """Two smooth (raised-cosine) pushes, along Z_B (the rod) and about X_B (vertical)."""
    def pulse(t0, width):
        x = (t - t0) / width
        return 0.5 * (1 - np.cos(2 * np.pi * x)) if 0.0 <= x <= 1.0 else 0.0
    return np.array([0.0, 0.0, 5.0 * pulse(1.0, 1.0), 0.8 * pulse(3.5, 1.0), 0.0, 0.0])


def main(out_dir: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    p = ObserverParams.paper_rod()
    motion = rb.SinusoidalMotion(
        p0=(0.5, 0.2, 0.0), amp=(0.04, 0.03, 0.02), freq=(1.0, 0.7, 0.5), phase=(0, 1, 2),
        R0=p.R_EB, axis_a=(1.0, 0.0, 0.0), alpha=(0.3, 0.5, 0.8, 0.0),
        axis_b=(0.0, 0.0, 1.0), beta=(0.0, 0.3, 0.6, 0.5))
    dob = HandlingWrenchObserver(p, DT)
    easy = HandlingWrenchObserver(ObserverParams(method="easy"), DT)
    n = int(T / DT)
    t = np.arange(n) * DT
    truth, est_dob, est_easy, inertial = (np.zeros((n, 6)) for _ in range(4))
    for k in range(n):
        s = motion.state(t[k])
        truth[k] = operator_wrench(t[k])
        inertial[k] = rb.inertial_wrench_B(s, p.mass, p.inertia_B)
        F_m_E = rb.sensor_wrench_E(s, p.mass, p.inertia_B, p.gravity_O, truth[k], p.R_EB,
                                   p.p_EB_E)
        R_OE, _, v, w = rb.pose_twist_E(s, p.R_EB, p.p_EB_E)
        if k == 0:
            est_dob[k] = dob.reset(R_OE, v, w, F_m_E)
            est_easy[k] = easy.reset(R_OE, v, w, F_m_E)
        else:
            est_dob[k] = dob.step(F_m_E, R_OE, v, w)
            est_easy[k] = easy.step(F_m_E, R_OE, v, w)

    fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for ax, i, label in ((axes[0], 2, "f_Baz [N] (along the rod)"),
                         (axes[1], 3, "n_Bax [N m] (about vertical X_B)")):
        ax.plot(t, truth[:, i], "k", lw=2, label="operator (truth)")
        ax.plot(t, est_dob[:, i], "C0", label="DOB estimate, eq. (19)")
        ax.plot(t, est_easy[:, i], "C3", alpha=0.7, label="easy: -Q f_m")
        ax.plot(t, inertial[:, i], "C2:", label="object's inertial wrench")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=8)
    axes[1].set_xlabel("t [s]")
    fig.suptitle("Handling-wrench observer on a synthetic 3-D motion (paper's rod, Q: 10 Hz)")
    fig.tight_layout()
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / "observer_known_wrench.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    keep = t > 0.5
    print(f"max |DOB - truth|:  f {np.abs(est_dob - truth)[keep, :3].max():.3f} N, "
          f"n {np.abs(est_dob - truth)[keep, 3:].max():.3f} N m (Q's lag)")
    print(f"max |easy - truth|: f {np.abs(est_easy - truth)[keep, :3].max():.3f} N, "
          f"n {np.abs(est_easy - truth)[keep, 3:].max():.3f} N m (the inertial wrench)")
    print(f"wrote {path}")
    return path


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path("results/examples"))
