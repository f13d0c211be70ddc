"""``write_one_dof_results``: everything the 1-DOF analysis produces, in one directory."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from odv.analysis.one_dof import LOOPS, OneDofParams, Result, analyze_continuous
from odv.analysis.sampled import analyze_sampled
from odv.analysis.stability_map import stability_map
from odv.config import write_atomic

CASES = {"fig7_md15": 15.0, "fig8_md1": 1.0}
"""Table I's two virtual masses (m = 20 kg); V is designed for 0.5 Hz, zeta 0.7 (Table I's
d_d, k_d are these values rounded)."""


def case_dict(params: OneDofParams) -> dict[str, Any]:
    """The JSON record of one parameter set: params, continuous and sampled results."""
    return {
        "params": params.to_dict(),
        "continuous": analyze_continuous(params).to_dict(),
        "sampled": analyze_sampled(params).to_dict(),
    }


def table(result: Result) -> str:
    """A markdown table of one analysis."""
    head = (
        "| loop | stable | dominant f_n [Hz] | dominant zeta | least-damped f_n [Hz] "
        "| least-damped zeta | max Re s [1/s] |\n|---|---|---|---|---|---|---|\n"
    )
    rows = []
    for name in LOOPS:
        r = result[name]
        rows.append(
            f"| {name} | {'yes' if r.stable else 'NO'} | {r.dominant_wn_hz:.3f} "
            f"| {r.dominant_zeta:.3f} | {r.least_damped_wn_hz:.3f} | {r.least_damped_zeta:.3f} "
            f"| {r.spectral_abscissa:.3g} |"
        )
    return head + "\n".join(rows) + "\n"


def write_one_dof_results(
    out_dir: str | os.PathLike[str], params: OneDofParams | None = None,
    points: tuple = (),
) -> dict[str, Path]:
    """Write under ``out_dir``: fig7_md15.png, fig8_md1.png (Bode of V, V_easy, V_DOB),
    one_dof.json, one_dof.md, stability_map.png, stability_map.csv. ``params`` sets everything
    but m_d for the two figure cases (default: Table I); its own m_d is reported as "given".
    ``points``: more operating points (label, m_d/m, extra delay N, marker) for the map,
    beside the paper's Figs. 7 and 8. Returns the paths written."""
    from odv.analysis.figures import PAPER_POINTS, bode_png, stability_map_png

    base = OneDofParams() if params is None else params
    out = Path(out_dir)
    paths: dict[str, Path] = {}
    record: dict[str, Any] = {"cases": {}}
    md_parts = ["# 1-DOF analysis (paper Sec. III-A)\n"]
    cases = {k: base.with_virtual_mass(m_d) for k, m_d in CASES.items()}
    cases["given"] = base
    for label, p in cases.items():
        cont = analyze_continuous(p)
        samp = analyze_sampled(p)
        record["cases"][label] = {
            "params": p.to_dict(),
            "continuous": cont.to_dict(),
            "sampled": samp.to_dict(),
        }
        md_parts.append(
            f"\n## {label}: m = {p.mass:g} kg, m_d = {p.virtual_mass:g} kg, "
            f"d_d = {p.d_d:.4g} N s/m, k_d = {p.k_d:.4g} N/m\n\n### continuous\n\n"
            f"{table(cont)}\n### sampled, dt = {p.dt * 1e3:g} ms, force delay (1 + "
            f"{p.delay_samples}) samples\n\n{table(samp)}"
        )
        if label in CASES:
            name = f"{label}.png"
            title = f"m = {p.mass:g} kg, m_d = {p.virtual_mass:g} kg (continuous)"
            paths[name] = out / name
            write_atomic(paths[name], bode_png(cont, title))
    smap = stability_map(base)
    paths["stability_map.csv"] = out / "stability_map.csv"
    write_atomic(paths["stability_map.csv"], smap.to_csv())
    paths["stability_map.png"] = out / "stability_map.png"
    write_atomic(paths["stability_map.png"], stability_map_png(smap, PAPER_POINTS + points))
    record["stability_map"] = smap.summary() | {"csv": "stability_map.csv"}
    paths["one_dof.json"] = out / "one_dof.json"
    write_atomic(paths["one_dof.json"], json.dumps(record, indent=1) + "\n")
    paths["one_dof.md"] = out / "one_dof.md"
    write_atomic(paths["one_dof.md"], "".join(md_parts))
    return paths
