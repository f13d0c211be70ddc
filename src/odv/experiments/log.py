"""The run log: one preallocated float array, columns named and documented with units."""

from __future__ import annotations

import io

import numpy as np

_W = ("fx", "fy", "fz", "nx", "ny", "nz")
_WU = ("N",) * 3 + ("N m",) * 3


def columns(n: int = 3) -> tuple[tuple[str, str, str], ...]:
    """(name, unit, meaning) of every column for an arm with n joints. Frames as in
    docs/frames.md; "true" = simulator ground truth."""
    j = range(1, n + 1)
    return (
        ("t", "s", "time"),
        *[(f"q{i}", "rad", f"joint {i} position (true)") for i in j],
        *[(f"qd{i}", "rad/s", f"joint {i} velocity (true)") for i in j],
        *[(f"q{i}_meas", "rad", f"joint {i} encoder reading") for i in j],
        *[(f"tau{i}", "N m", f"joint {i} commanded torque") for i in j],
        ("x_E", "m", "E's position X_O (true)"),
        ("y_E", "m", "E's position Y_O (true)"),
        ("z_E", "m", "E's position Z_O (true)"),
        ("phi_E", "rad", "E's heading about Z_O (true, unwrapped)"),
        ("x_E_ref", "m", "E's reference from the virtual model, X_O"),
        ("y_E_ref", "m", "E's reference, Y_O"),
        ("z_E_ref", "m", "E's reference, Z_O"),
        ("phi_E_ref", "rad", "E's reference heading about Z_O"),
        *[(f"F_m_E_meas_{c}", u, f"sensor reading at E in E, {c}") for c, u in
          zip(_W, _WU, strict=True)],
        *[(f"F_Ba_B_hat_{c}", u, f"estimated operator wrench at B in B, {c} (eq. 19; the "
           "directions the robot renders, eq. 27)") for c, u in zip(_W, _WU, strict=True)],
        *[(f"F_Ba_B_true_{c}", u, f"true operator wrench moved to B, in B, {c}") for c, u in
          zip(_W, _WU, strict=True)],
        *[(f"F_Bm_bar_B_{c}", u, f"filtered sensor wrench moved to B, in B, {c} (eq. 23)")
          for c, u in zip(_W, _WU, strict=True)],
        *[(f"a_bar_B_{c}", "m/s^2", f"filtered body-frame acceleration of B, {c} (eq. 20)")
          for c in "xyz"],
        *[(f"dw_bar_B_{c}", "rad/s^2", f"filtered angular acceleration, {c} (eq. 22)")
          for c in "xyz"],
        *[(f"v_B_{c}", "m/s", f"B's body velocity along {c.upper()}_B (from the encoders)")
          for c in "xyz"],
        *[(f"w_B_{c}", "rad/s", f"angular velocity about {c.upper()}_B (from the encoders)")
          for c in "xyz"],
        *[(f"F_a_H_hat_{c}", u, f"estimate moved to H, in H, {c} (eq. 25)") for c, u in
          zip(_W, _WU, strict=True)],
        *[(f"F_a_H_true_{c}", u, f"true operator wrench at H, in H, {c}") for c, u in
          zip(_W, _WU, strict=True)],
        ("x_H", "m", "H's position X_O (true)"),
        ("y_H", "m", "H's position Y_O (true)"),
        ("z_H", "m", "H's position Z_O (true)"),
        ("x_G_vim", "m", "virtual object's G, X_O"),
        ("y_G_vim", "m", "virtual object's G, Y_O"),
        ("z_G_vim", "m", "virtual object's G, Z_O"),
        ("vim_energy", "J", "virtual model's kinetic + elastic + gravity energy"),
        ("port_energy", "J", "energy the operator's hand has put into the object since the "
         "start, the integral of F_a . v_H (true; negative: the object gave energy to the hand)"),
        *[(f"q{c}_E", "1", f"E's orientation in O (true), unit quaternion {c} (w >= 0)")
          for c in "wxyz"],
        *[(f"q{c}_E_ref", "1", f"E's reference orientation, unit quaternion {c} (w >= 0)")
          for c in "wxyz"],
        *[(f"q{c}_H", "1", f"H's orientation in O (true), unit quaternion {c} (w >= 0)")
          for c in "wxyz"],
    )


COLUMNS = columns(3)  #: the SCARA's columns (docs/experiments.md)


class RunLog:
    """Rows of :func:`columns` for ``n_joints``, preallocated for ``n`` samples."""

    def __init__(self, n: int, n_joints: int = 3) -> None:
        self.columns = columns(n_joints)
        self.index = {name: i for i, (name, _, _) in enumerate(self.columns)}
        self.n_joints = n_joints
        self.data = np.full((n, len(self.columns)), np.nan)
        self.n = 0

    def __getitem__(self, name: str) -> np.ndarray:
        return self.data[: self.n, self.index[name]]

    def group(self, first: str, n: int = 6) -> np.ndarray:
        """``n`` adjacent columns from ``first`` (``group("tau1", log.n_joints)``)."""
        i = self.index[first]
        return self.data[: self.n, i : i + n]

    def joints(self, prefix: str) -> np.ndarray:
        """The per-joint columns ``prefix1 .. prefixN`` (``joints("q")``, ``joints("tau")``)."""
        return self.group(f"{prefix}1", self.n_joints)

    def to_csv(self) -> str:
        buf = io.StringIO()
        header = ",".join(f"{name} [{unit}]" for name, unit, _ in self.columns)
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
