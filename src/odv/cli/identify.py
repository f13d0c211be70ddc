"""``odv identify``: identify the object held by the scenario's simulated arm
(docs/identification.md)."""

from __future__ import annotations

import argparse

from odv.cli.flags import add_limit_flag, add_set_flag, check_overrides


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "identify",
        help="identify the held object's inertial parameters from an excitation run",
        description=(
            "Run the safe excitation trajectory on the scenario's simulated robot (its [robot], "
            "[object], [sensor], [encoders]), identify mass, centre of mass, inertia and the "
            "sensor bias by least squares, check the limits on the true motion. Writes "
            "DIR/identified_object.toml (an [observer] table the observer uses directly) and "
            "DIR/identification.json."
        ),
    )
    p.add_argument("scenario", metavar="SCENARIO.toml", help="scenario file or built-in name")
    add_set_flag(p)
    p.add_argument("--out", metavar="DIR", default="identification",
                   help="output directory (default: ./identification)")
    p.add_argument("--periods", type=int, default=None,
                   help="excitation periods (4 s each) to run (default: the design's 5)")
    add_limit_flag(p)
    p.set_defaults(run=run_identify)


def _table(report) -> str:  # noqa: ANN001
    e, t = report.estimate, report.truth
    err = report.errors or {}
    se = e["std_error"]
    m_se = se.get("m", float("nan"))
    rows = [
        ("mass [kg]", f"{e['mass_kg']:.4f}", f"+-{m_se:.1e}",
         f"{t['mass_kg']:.4f}" if t else "-",
         f"{100 * err['mass_rel']:+.2f} %" if err else "-"),
    ]
    for i, ax in enumerate("xyz"):
        rows.append((f"COM {ax} in E [mm]", f"{1e3 * e['p_EB_E_m'][i]:.2f}", "",
                     f"{1e3 * t['p_EB_E_m'][i]:.2f}" if t else "-",
                     f"{1e3 * err['com_E_m'][i]:+.2f} mm" if err else "-"))
    rows.append(("I_zz about COM [kg m^2]", f"{e['I_zz_about_com_kgm2']:.5f}", "",
                 f"{t['I_zz_about_com_kgm2']:.5f}" if t else "-",
                 f"{100 * err['I_zz_rel']:+.2f} %" if err else "-"))
    for i, nm in enumerate(("f_x", "f_y", "f_z", "n_x", "n_y", "n_z")):
        rows.append((f"bias {nm}", f"{e['bias_E'][i]:+.4f}", "",
                     f"{t['bias_E'][i]:+.4f}" if t else "-", ""))
    lines = ["| quantity | identified | std error | true (plant) | error |",
             "|---|---|---|---|---|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    lim = report.limits
    lines.append("")
    lines.append(f"condition number {report.condition_number:.3g} (rank {report.rank}/16, "
                 f"{len(report.identifiable_names)} identifiable unknowns), "
                 f"{report.duration_s:g} s excitation, {report.n_samples} samples")
    margins = [None if x is None else round(x, 3) for x in lim["joints"]["margin_rad"]]
    lines.append(f"joints: margin to the nearer limit {margins} rad: "
                 f"{'ok' if lim['joints']['ok'] else 'VIOLATED'}")
    lines.append(f"speed: max {1e3 * lim['speed']['max_point_speed_m_s']:.1f} mm/s at a point of "
                 f"the object, E or a joint (limit {1e3 * lim['speed']['limit_m_s']:.0f}): "
                 f"{'ok' if lim['speed']['ok'] else 'VIOLATED'}")
    lines.append(f"torque: peak {[round(x, 2) for x in lim['torque']['peak_abs_Nm']]} N m "
                 f"(limits {lim['torque']['limit_Nm']}): "
                 f"{'ok' if lim['torque']['ok'] else 'VIOLATED'}")
    return "\n".join(lines)


def run_identify(args: argparse.Namespace) -> int:
    import sys

    from odv import validation as v
    from odv.errors import ParameterError
    from odv.experiments.scenario import load_scenario
    from odv.identification.experiment import IdentificationRunParams, identify_in_simulation
    from odv.outdir import check_out_dir, staged

    check_overrides(args.overrides)
    scenario = load_scenario(args.scenario, args.overrides or None)
    try:
        params = IdentificationRunParams(n_periods=args.periods)
        if args.periods is not None:
            v.within_limit("identify_periods", args.periods, "periods", args.periods)
        params.check_size(scenario.run)
    except ParameterError as err:  # the periods, or the scenario's run at the default ones
        source = ("--periods" if args.periods is not None else
                  f"{args.scenario} (with --set)" if args.overrides else args.scenario)
        raise err.within(source=source) from None
    final = check_out_dir(args.out)
    print(f"identify: {scenario.name}, excitation running in MuJoCo ...", file=sys.stderr)

    def progress(f: float) -> None:
        print(f"\r  {100 * f:5.1f} %", end="", file=sys.stderr, flush=True)

    with staged(final) as out:
        res = identify_in_simulation(scenario, params, progress)
        print("", file=sys.stderr)
        _write(out, scenario, res)
    print(_table(res.report))
    print(f"wrote {final / 'identified_object.toml'}, {final / 'identification.json'}")
    return 0 if res.report.within_limits else 1


def _write(out, scenario, res) -> None:  # noqa: ANN001
    import json

    from odv.config import write_atomic
    from odv.experiments.outputs import scenario_toml
    from odv.identification.regressor import THETA_NAMES

    ident = res.identified
    toml_path = out / "identified_object.toml"
    res.identified.write_toml(toml_path, R_EB=res.R_EB)
    doc = {
        "scenario": scenario.name,
        "parameters": {nm: {"value": float(x), "std_error": float(se) if ok else None,
                            "identifiable": bool(ok)}
                       for nm, x, se, ok in zip(THETA_NAMES, ident.theta, ident.std_error,
                                                ident.identifiable, strict=True)},
        "condition_number": float(ident.condition_number),
        "observer": res.identified.observer_params(res.R_EB),
        "report": res.report.to_dict(),
    }
    text = json.dumps(doc, indent=1, default=_jsonable, allow_nan=False)
    write_atomic(out / "identification.json", text)
    write_atomic(out / "scenario.toml", scenario_toml(scenario))


def _jsonable(x: object) -> object:
    import math

    if isinstance(x, float) and not math.isfinite(x):
        return None
    if hasattr(x, "tolist"):
        return x.tolist()
    raise TypeError(type(x).__name__)
