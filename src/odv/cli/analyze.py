"""``odv analyze``: the 1-DOF stability analysis (paper Sec. III-A) and its stability map."""

from __future__ import annotations

import argparse

from odv.cli.flags import add_limit_flag

# flag -> (OneDofParams field, type, help). dt is given in ms on the command line.
_FLAGS = {
    "--mass": ("mass", float, "real object mass m [kg] (Table I: 20)"),
    "--virtual-mass": ("virtual_mass", float, "virtual mass m_d [kg] (Fig. 8: 1, Fig. 7: 15)"),
    "--virtual-damping": ("virtual_damping", float, "d_d [N s/m] (default: designed)"),
    "--virtual-stiffness": ("virtual_stiffness", float, "k_d [N/m] (default: designed)"),
    "--virtual-wn-hz": ("virtual_wn_hz", float, "design natural frequency of V [Hz] (0.5)"),
    "--virtual-zeta": ("virtual_zeta", float, "design damping ratio of V (0.7)"),
    "--crossover-hz": ("crossover_hz", float, "0 dB crossover of P C [Hz] (15)"),
    "--phase-margin-deg": ("phase_margin_deg", float, "phase margin of P C [deg] (45)"),
    "--q-hz": ("q_hz", float, "natural frequency of Q(s) [Hz] (20)"),
    "--q-zeta": ("q_zeta", float, "damping ratio of Q(s) (1.2)"),
    "--dt-ms": ("dt", float, "control period of the sampled loops [ms] (2)"),
    "--delay-samples": ("delay_samples", int, "extra force-measurement delay N [samples] (0)"),
}


def _add_param_flags(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("loop parameters (override --config)")
    for flag, (_, typ, text) in _FLAGS.items():
        g.add_argument(flag, type=typ, default=None, help=text)
    p.add_argument("--config", metavar="FILE.toml", help="OneDofParams fields as TOML keys")
    add_limit_flag(p)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "analyze",
        help="1-DOF stability analysis of the easy and DOB loops",
        description="1-DOF stability analysis of the easy and DOB implementations (Sec. III-A).",
    )
    asub = p.add_subparsers(dest="analysis", metavar="ANALYSIS")
    p.set_defaults(run=lambda args: (p.print_help(), 0)[1])
    one = asub.add_parser(
        "one-dof",
        help="poles, dominant damping and stability of V, V_easy, V_DOB (continuous, sampled)",
        description=(
            "Analyse V(s), the easy implementation and the DOB implementation from f_a to x, "
            "in continuous time and sampled with a force-measurement delay. Prints a table; "
            "--json prints the result as JSON; --out DIR writes figures, tables and the map."
        ),
    )
    _add_param_flags(one)
    one.add_argument("--json", action="store_true", help="print the result as JSON")
    one.add_argument("--out", metavar="DIR", help="write Figs. 7/8, tables and the map here")
    one.set_defaults(run=run_one_dof)
    smap = asub.add_parser(
        "stability-map",
        help="stable (m_d/m, delay) region of the sampled loops (Z-width)",
        description="Stability of the sampled loops over m_d/m (log grid) and extra delay N.",
    )
    _add_param_flags(smap)
    smap.add_argument("--ratio-min", type=float, default=0.02, help="smallest m_d/m (0.02)")
    smap.add_argument("--ratio-max", type=float, default=2.0, help="largest m_d/m (2)")
    smap.add_argument("--ratios", type=int, default=100, help="number of ratios (100)")
    smap.add_argument("--max-delay", type=int, default=49, help="largest N [samples] (49)")
    smap.add_argument("--out", metavar="DIR", help="write stability_map.csv and .png here")
    smap.set_defaults(run=run_stability_map)


def params_from_args(args: argparse.Namespace):  # noqa: ANN201 (lazy import of the type)
    """OneDofParams from --config then flags; errors name the flag or the file."""
    from odv.analysis import OneDofParams
    from odv.config import from_mapping, load_toml
    from odv.errors import ParameterError

    data: dict = {}
    if args.config:
        try:
            data = dict(load_toml(args.config))
        except ParameterError as err:
            raise err.within(source="--config") from None
        if not data:  # as an empty scenario: a file given is meant to set something
            raise ParameterError(args.config, "is empty (a --config file sets at least one "
                                 "OneDofParams field, e.g. virtual_mass = 3.0)",
                                 source="--config")
    flag_of: dict[str, str] = {}
    for flag, (name, _, _) in _FLAGS.items():
        value = getattr(args, flag[2:].replace("-", "_"))
        if value is not None:
            data[name] = value / 1000.0 if name == "dt" else value
            flag_of[name] = flag
    try:
        return from_mapping(OneDofParams, data)
    except ParameterError as err:
        root = err.key.split(".")[0]
        raise err.within(source=flag_of.get(root, args.config)) from None


def run_one_dof(args: argparse.Namespace) -> int:
    import json

    from odv.analysis import analyze_continuous, analyze_sampled
    from odv.analysis.outputs import table

    params = params_from_args(args)
    out = _out_dir(args)
    cont = analyze_continuous(params)
    samp = analyze_sampled(params)
    if out is not None:
        from odv.analysis.outputs import write_one_dof_results
        from odv.outdir import staged

        with staged(out) as tmp:
            write_one_dof_results(tmp, params)
    if args.json:
        doc = {"params": params.to_dict(), "continuous": cont.to_dict(), "sampled": samp.to_dict()}
        print(json.dumps(doc, indent=1))
    else:
        print(
            f"m = {params.mass:g} kg, m_d = {params.virtual_mass:g} kg, "
            f"d_d = {params.d_d:.4g} N s/m, k_d = {params.k_d:.4g} N/m\n\ncontinuous:\n"
        )
        print(table(cont))
        print(
            f"sampled, dt = {params.dt * 1e3:g} ms, force delay (1 + {params.delay_samples}) "
            f"samples:\n"
        )
        print(table(samp))
        if args.out:
            print(f"wrote {args.out}")
    return 0


def run_stability_map(args: argparse.Namespace) -> int:
    import numpy as np

    from odv import validation as val
    from odv.analysis import stability_map
    from odv.errors import ParameterError

    params = params_from_args(args)
    for flag, value in (("--ratio-min", args.ratio_min), ("--ratio-max", args.ratio_max)):
        try:
            val.in_range(flag[2:].replace("-", "_"), value, 1e-6, 1e3)
        except ParameterError as err:
            raise err.within(source=flag) from None
    if not args.ratio_min < args.ratio_max:
        raise ParameterError(
            "ratio_min", "must satisfy 0 < ratio_min < ratio_max", args.ratio_min, "--ratio-min"
        )
    if args.ratios < 2:
        raise ParameterError("ratios", "must be >= 2", args.ratios, "--ratios")
    if args.max_delay < 0:
        raise ParameterError("max_delay", "must be >= 0", args.max_delay, "--max-delay")
    try:
        val.within_limit("one_dof_delay", args.max_delay, "max_delay", args.max_delay)
        val.within_limit("grid_points", args.ratios * (args.max_delay + 1), "ratios",
                         args.ratios, "ratios x (max_delay + 1) =")
    except ParameterError as err:
        raise err.within(source="--max-delay" if err.key == "max_delay" else "--ratios") from None
    out = _out_dir(args)
    ratios = np.logspace(np.log10(args.ratio_min), np.log10(args.ratio_max), args.ratios)
    smap = stability_map(params, ratios, np.arange(args.max_delay + 1))
    print("smallest stable m_d/m per extra delay N (total delay (1+N) dt):")
    print("| N | delay [ms] | easy | dob | dob_nocomp |\n|---|---|---|---|---|")
    mins = {k: smap.min_stable_ratio(k) for k in ("easy", "dob", "dob_nocomp")}
    for j, n in enumerate(smap.delays):
        cells = " | ".join("none" if np.isnan(mins[k][j]) else f"{mins[k][j]:.3g}" for k in mins)
        print(f"| {n} | {(1 + n) * params.dt * 1e3:g} | {cells} |")
    if out is not None:
        from odv.analysis.figures import stability_map_png
        from odv.config import write_atomic
        from odv.outdir import staged

        with staged(out) as tmp:
            write_atomic(tmp / "stability_map.csv", smap.to_csv())
            write_atomic(tmp / "stability_map.png", stability_map_png(smap))
        print(f"wrote {out}/stability_map.csv, stability_map.png")
    return 0


def _out_dir(args: argparse.Namespace):  # noqa: ANN202
    """--out checked before any work (None without --out)."""
    from odv.outdir import check_out_dir

    return None if args.out is None else check_out_dir(args.out)
