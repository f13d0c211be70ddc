"""Maps of a sweep: stability and fidelity over two chosen parameters.

The other parameters are fixed (``--fix key=value``: only those points) or aggregated: a
cell's stability is the share of its points that were unstable, its fidelity the worst
(largest) value of the metric over its stable points. ``by`` draws one row per value of a
parameter (the estimator, say). Grid parameters give a heat map with one cell per value;
a randomly drawn axis gives a scatter plot of the points.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from odv.config import apply_overrides, write_atomic
from odv.errors import ParameterError
from odv.sweep.metrics import METRICS
from odv.sweep.spec import SweepSpec, canonical
from odv.sweep.store import read_points

#: cells annotated with their numbers up to this many per axis
_ANNOTATE = 12


@dataclass(frozen=True)
class MapRequest:
    x: str
    y: str
    by: str
    fix: tuple[tuple[str, Any], ...]
    fidelity: str

    @classmethod
    def from_args(cls, spec: SweepSpec, x: str | None, y: str | None, by: str | None,
                  fix: list[str], fidelity: str | None) -> MapRequest:
        """The map asked for on the command line, with the spec's [plot] as defaults;
        checked against the spec before any point runs."""
        keys = spec.keys
        pl = spec.plot
        by = by if by is not None else pl.by
        free = [k for k in keys if k != by]
        x = x or pl.x or (free[0] if free else "")
        y = y or pl.y or next((k for k in free if k != x), "")
        for flag, k in (("--x", x), ("--y", y), ("--by", by)):
            if k and k not in keys:
                raise ParameterError(flag, f"must be a parameter of the sweep "
                                     f"({', '.join(keys)})", k)
        if not x or not y or x == y:
            raise ParameterError("--plot", "needs two different parameters for the axes "
                                 f"(the sweep has {', '.join(keys)}): give --x and --y")
        if by in (x, y):
            raise ParameterError("--by", "must differ from the axes", by)
        try:  # "a.b=1" -> {"a": {"b": 1}}, parsed as TOML
            fixed = apply_overrides({}, fix)
        except ParameterError as err:  # named for the flag it came from
            raise ParameterError(err.key.replace("--set", "--fix", 1), err.problem,
                                 err.value) from None
        pairs = []
        for item in fix:
            key = item.partition("=")[0].strip()
            if key not in keys or key in (x, y, by):
                raise ParameterError("--fix", "must name a parameter other than the axes and "
                                     "--by", key)
            node: Any = fixed
            for part in key.split("."):
                node = node[part]
            p = spec.parameter(key)
            if p.is_random:
                raise ParameterError("--fix", "is drawn at random: it can only be aggregated",
                                     key)
            if canonical(_as_kind(node, p.kind)) not in \
                    {canonical(v) for v in p.values}:
                raise ParameterError("--fix", f"{key} takes the values "
                                     f"{', '.join(map(str, p.values))}", node)
            pairs.append((key, node))
        fidelity = fidelity or pl.fidelity or next(
            (m for m in spec.metrics if m.startswith("fidelity.")),
            next((m for m in spec.metrics if METRICS[m][0] in ("float", "int")), ""))
        if fidelity not in spec.metrics or METRICS[fidelity][0] not in ("float", "int"):
            raise ParameterError("--fidelity", "must be one of the sweep's scalar metrics "
                                 f"({', '.join(spec.metrics)})", fidelity)
        return cls(x, y, by, tuple(pairs), fidelity)


def _as_kind(v: Any, kind: str) -> Any:
    if kind == "float" and isinstance(v, int) and not isinstance(v, bool):
        return float(v)
    return v


def write_maps(out: Path, spec: SweepSpec, req: MapRequest) -> list[Path]:
    """Draw the maps of the dataset in ``out``; returns the file written."""
    rows = read_points(out).to_pylist()
    for key, value in req.fix:
        want = canonical(_as_kind(value, spec.parameter(key).kind))
        rows = [r for r in rows if canonical(r[key]) == want]
    if not rows:
        raise ParameterError("--fix", "leaves no point to draw", dict(req.fix))
    by = f"__by_{_slug(req.by)}" if req.by else ""
    path = out / f"map_{_slug(req.x)}__{_slug(req.y)}{by}.png"
    write_atomic(path, _figure(spec, req, rows))
    return [path]


def _slug(key: str) -> str:
    return key.replace(".", "-")


def _figure(spec: SweepSpec, req: MapRequest, rows: list[dict]) -> bytes:
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups = sorted({canonical(r[req.by]) for r in rows}) if req.by else ["null"]
    if req.by:
        order = {canonical(v): i for i, v in enumerate(spec.parameter(req.by).values)}
        groups.sort(key=lambda g: order.get(g, 0))
    px, py = spec.parameter(req.x), spec.parameter(req.y)
    grid = not px.is_random and not py.is_random
    fig, axes = plt.subplots(len(groups), 2, figsize=(11, 0.6 + 4.2 * len(groups)),
                             squeeze=False, constrained_layout=True)
    f_unit = METRICS[req.fidelity][1]
    f_label = req.fidelity + (f" [{f_unit}]" if f_unit not in ("", "1") else "")
    for (ax_s, ax_f), g in zip(axes, groups, strict=True):
        sub = [r for r in rows if not req.by or canonical(r[req.by]) == g]
        title = f"{req.by} = {_fmt(_parse(g))}: " if req.by else ""
        if grid:
            _heat(fig, ax_s, ax_f, sub, px, py, req, f_label)
        else:
            _scatter(fig, ax_s, ax_f, sub, px, py, req, f_label)
        ax_s.set_title(f"{title}stability (share of runs unstable)")
        kind = "fidelity: " if req.fidelity.startswith("fidelity.") else ""
        ax_f.set_title(f"{title}{kind}worst {req.fidelity} over stable runs", fontsize=9)
    fixed = ", ".join(f"{k} = {_fmt(v)}" for k, v in req.fix)
    others = [k for k in spec.keys if k not in (req.x, req.y, req.by, *dict(req.fix))]
    note = "; ".join(s for s in (f"fixed: {fixed}" if fixed else "",
                                 f"aggregated over: {', '.join(others)}" if others else "")
                     if s)
    fig.suptitle(f"sweep {spec.name}: {spec.scenario.split('/')[-1]}, {len(rows)} points"
                 + (f"\n{note}" if note else ""), fontsize=11)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    return buf.getvalue()


def _parse(text: str) -> Any:
    import json

    return json.loads(text)


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.3g}"
    if isinstance(v, list):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    return str(v)


def _cells(rows: list[dict], px, py, metric: str):
    """Per (x, y) value: share unstable, number of runs, worst metric over stable runs."""
    xs = [canonical(v) for v in px.values]
    ys = [canonical(v) for v in py.values]
    n = np.zeros((len(ys), len(xs)))
    unstable = np.zeros_like(n)
    failed = np.zeros_like(n)
    worst = np.full_like(n, np.nan)
    for r in rows:
        i, j = ys.index(canonical(r[py.key])), xs.index(canonical(r[px.key]))
        if r["outcome"] == "failed":
            failed[i, j] += 1
            continue
        n[i, j] += 1
        if r["outcome"] == "unstable":
            unstable[i, j] += 1
        elif r[metric] is not None and math.isfinite(r[metric]):
            worst[i, j] = np.nanmax([worst[i, j], r[metric]])
    with np.errstate(invalid="ignore", divide="ignore"):
        share = np.where(n > 0, unstable / n, np.nan)
    return share, n, unstable, failed, worst


def _heat(fig, ax_s, ax_f, rows, px, py, req: MapRequest, f_label: str) -> None:
    share, n, unstable, failed, worst = _cells(rows, px, py, req.fidelity)
    ny, nx = share.shape
    annotate = nx <= _ANNOTATE and ny <= _ANNOTATE
    for ax, data, cmap, vmin, vmax, label in (
            (ax_s, share, "Reds", 0.0, 1.0, "share of runs unstable"),
            (ax_f, worst, "viridis", None, None, f_label)):
        ax.set_facecolor("0.85")  # no run (or no stable run) in the cell
        m = np.ma.masked_invalid(data)
        im = ax.pcolormesh(np.arange(nx + 1) - 0.5, np.arange(ny + 1) - 0.5, m, cmap=cmap,
                           vmin=vmin, vmax=vmax if vmax is not None else None,
                           edgecolors="white", linewidth=0.5)
        fig.colorbar(im, ax=ax, label=label)
        ax.set_xticks(range(nx), [_fmt(v) for v in px.values],
                      rotation=45 if nx > 6 else 0)
        ax.set_yticks(range(ny), [_fmt(v) for v in py.values])
        ax.set_xlabel(px.label)
        ax.set_ylabel(py.label)
    if not annotate:
        return
    for i in range(ny):
        for j in range(nx):
            extra = f"\n{int(failed[i, j])} failed" if failed[i, j] else ""
            if n[i, j]:
                s = "stable" if unstable[i, j] == 0 else (
                    "unstable" if n[i, j] == 1 else f"{int(unstable[i, j])}/{int(n[i, j])}")
                ax_s.text(j, i, s + extra, ha="center", va="center", fontsize=7,
                          color="white" if share[i, j] > 0.5 else "black")
            txt = f"{worst[i, j]:.3g}" if math.isfinite(worst[i, j]) else \
                ("unstable" if n[i, j] else "")
            lo, hi = np.nanmin(worst) if np.isfinite(worst).any() else 0, np.nanmax(worst) \
                if np.isfinite(worst).any() else 1
            dark = math.isfinite(worst[i, j]) and worst[i, j] < lo + 0.5 * (hi - lo)
            ax_f.text(j, i, txt, ha="center", va="center", fontsize=7,
                      color="white" if dark else "black")


def _scatter(fig, ax_s, ax_f, rows, px, py, req: MapRequest, f_label: str) -> None:
    ok = [r for r in rows if r["outcome"] != "failed"]
    x = np.array([r[px.key] for r in ok], dtype=float)
    y = np.array([r[py.key] for r in ok], dtype=float)
    bad = np.array([r["outcome"] == "unstable" for r in ok], dtype=bool)
    ax_s.scatter(x[~bad], y[~bad], s=18, marker="o", color="0.6", label="stable")
    ax_s.scatter(x[bad], y[bad], s=22, marker="x", color="#b2182b", label="unstable")
    ax_s.legend(loc="best", fontsize=8)
    f = np.array([np.nan if r[req.fidelity] is None else r[req.fidelity] for r in ok],
                 dtype=float)
    good = ~bad & np.isfinite(f)
    ax_f.scatter(x[bad], y[bad], s=22, marker="x", color="0.6", label="unstable")
    sc = ax_f.scatter(x[good], y[good], c=f[good], s=22, cmap="viridis")
    fig.colorbar(sc, ax=ax_f, label=f_label)
    for ax, p in ((ax_s, px), (ax_f, px)):
        ax.set_xlabel(p.label)
        ax.set_ylabel(py.label)
    for p, setter in ((px, "xscale"), (py, "yscale")):
        if p.distribution == "log-uniform" or _log_grid(p):
            for ax in (ax_s, ax_f):
                getattr(ax, f"set_{setter}")("log")


def _log_grid(p) -> bool:
    v = [x for x in p.values if isinstance(x, int | float) and not isinstance(x, bool)]
    if len(v) < 3 or min(v) <= 0:
        return False
    r = np.diff(np.log(sorted(v)))
    return bool(np.allclose(r, r[0], rtol=1e-6))
