"""The run log: one preallocated float array, columns named and documented with units."""

from __future__ import annotations

import io

import numpy as np

# (name, unit, meaning). Frames as in docs/frames.md; "true" = simulator ground truth.
COLUMNS: tuple[tuple[str, str, str], ...] = (
    ("t", "s", "time"),
    *[(f"q{i}", "rad", f"joint {i} position (true)") for i in (1, 2, 3)],
    *[(f"qd{i}", "rad/s", f"joint {i} velocity (true)") for i in (1, 2, 3)],
    *[(f"q{i}_meas", "rad", f"joint {i} encoder reading") for i in (1, 2, 3)],
    *[(f"tau{i}", "N m", f"joint {i} commanded torque") for i in (1, 2, 3)],
    ("x_E", "m", "E's position X_O (true)"),
    ("y_E", "m", "E's position Y_O (true)"),
    ("phi_E", "rad", "E's heading about Z_O (true)"),
    ("x_E_ref", "m", "E's reference from the virtual model, X_O"),
    ("y_E_ref", "m", "E's reference, Y_O"),
    ("phi_E_ref", "rad", "E's reference heading"),
    *[(f"F_m_E_meas_{c}", u, f"sensor reading at E in E, {c}") for c, u in
      zip(("fx", "fy", "fz", "nx", "ny", "nz"), ("N",) * 3 + ("N m",) * 3, strict=True)],
    *[(f"F_Ba_B_hat_{c}", u, f"estimated operator wrench at B in B, {c} (eq. 19/27)") for c, u in
      zip(("fx", "fy", "fz", "nx", "ny", "nz"), ("N",) * 3 + ("N m",) * 3, strict=True)],
    *[(f"F_Ba_B_true_{c}", u, f"true operator wrench moved to B, in B, {c}") for c, u in
      zip(("fx", "fy", "fz", "nx", "ny", "nz"), ("N",) * 3 + ("N m",) * 3, strict=True)],
    *[(f"F_Bm_bar_B_{c}", u, f"filtered sensor wrench moved to B, in B, {c} (eq. 23)")
      for c, u in zip(("fx", "fy", "fz", "nx", "ny", "nz"), ("N",) * 3 + ("N m",) * 3,
                      strict=True)],
    *[(f"a_bar_B_{c}", "m/s^2", f"filtered body-frame acceleration of B, {c} (eq. 20)")
      for c in "xyz"],
    *[(f"dw_bar_B_{c}", "rad/s^2", f"filtered angular acceleration, {c} (eq. 22)")
      for c in "xyz"],
    ("v_B_y", "m/s", "B's body velocity along Y_B (from the encoders)"),
    ("v_B_z", "m/s", "B's body velocity along Z_B (from the encoders)"),
    ("w_B_x", "rad/s", "angular velocity about X_B (from the encoders)"),
    *[(f"F_a_H_hat_{c}", u, f"estimate moved to H, in H, {c} (eq. 25)") for c, u in
      zip(("fx", "fy", "fz", "nx", "ny", "nz"), ("N",) * 3 + ("N m",) * 3, strict=True)],
    *[(f"F_a_H_true_{c}", u, f"true operator wrench at H, in H, {c}") for c, u in
      zip(("fx", "fy", "fz", "nx", "ny", "nz"), ("N",) * 3 + ("N m",) * 3, strict=True)],
    ("x_H", "m", "H's position X_O (true)"),
    ("y_H", "m", "H's position Y_O (true)"),
    ("x_G_vim", "m", "virtual object's G, X_O"),
    ("y_G_vim", "m", "virtual object's G, Y_O"),
    ("vim_energy", "J", "virtual model's kinetic + elastic + gravity energy"),
)
INDEX = {name: i for i, (name, _, _) in enumerate(COLUMNS)}


class RunLog:
    """Rows of :data:`COLUMNS`, preallocated for ``n`` samples."""

    def __init__(self, n: int) -> None:
        self.data = np.full((n, len(COLUMNS)), np.nan)
        self.n = 0

    def __getitem__(self, name: str) -> np.ndarray:
        return self.data[: self.n, INDEX[name]]

    def group(self, prefix: str, n: int = 6) -> np.ndarray:
        i = next(k for k, (name, _, _) in enumerate(COLUMNS) if name.startswith(prefix))
        return self.data[: self.n, i : i + n]

    def to_csv(self) -> str:
        buf = io.StringIO()
        header = ",".join(f"{name} [{unit}]" for name, unit, _ in COLUMNS)
        np.savetxt(buf, self.data[: self.n], delimiter=",", header=header, comments="",
                   fmt="%.9g")
        return buf.getvalue()


def columns_markdown() -> str:
    """The table of columns for docs (docs/experiments.md embeds it)."""
    rows = ["| column | unit | meaning |", "|---|---|---|"]
    rows += [f"| `{n}` | {u} | {m} |" for n, u, m in COLUMNS]
    return "\n".join(rows)


if __name__ == "__main__":  # python -m odv.experiments.log  (the table in docs/experiments.md)
    print(columns_markdown())
