"""`granular-jax optimise`: the piecewise-constant xi(t) that reaches a new steady state soonest (Sonine ODEs,
gradients through diffrax), against the direct quench and the two-bang protocols; `--dsmc` runs it by DSMC."""

from __future__ import annotations

from .options import add_alpha_dim, add_ensemble_options, parse_float, parse_int, signature_defaults

__all__ = ["register"]


def _optimise(args):
    import os

    from ..optimal_driving import optimise
    from .options import CLIError

    if args.plot and not os.path.isdir(os.path.dirname(os.path.abspath(args.plot))):
        raise CLIError(f"--plot: no directory for {args.plot}")  # said before the optimisation, not after it
    if args.dsmc:
        from ..optimal_dsmc import check_dsmc_options

        check_dsmc_options(particles=args.particles, realisations=args.realisations, seed=args.seed)
    res = optimise(
        alpha=args.alpha,
        dim=args.dim,
        from_temperature=args.from_temperature,
        to_temperature=args.to_temperature,
        pieces=args.pieces,
        xi_max=args.xi_max,
        tolerance=args.tolerance,
    )
    out = res.to_json()
    dsmc = None
    if args.dsmc:
        from ..optimal_dsmc import confirm_with_dsmc

        dsmc = confirm_with_dsmc(
            res, particles=args.particles, realisations=args.realisations, seed=args.seed, dtype=args.dtype,
            progress=args.progress,
        )  # fmt: skip
        out["dsmc"] = dsmc
    if args.plot:
        from ..optimal_driving import sonine_curves
        from ..plots import save_optimal_plot

        save_optimal_plot(res, sonine_curves(res), args.plot, dsmc=dsmc)
        out["plot"] = args.plot
    return out


def _optimise_text(r):
    lines = [
        f"Optimal driving, alpha = {r['alpha']}, d = {r['dim']}: steady state of T = {r['from_temperature']} -> "
        f"{r['to_temperature']}, xi in [0, {r['xi_max']:.6g}], {r['pieces']} piece(s), tolerance {r['tolerance']:g}",
        "  schedule (xi, duration), then the final drive xi = {:.6g}:".format(r["xi_final"]),
    ]
    lines += [f"    xi = {p['xi']:.6g} for t = {p['duration']:.6g}" for p in r["schedule"]]
    lines.append(
        f"  t_reach = {r['t_reach']:.6g} against {r['t_reach_direct']:.6g} for the direct quench: gain {r['gain']:.4g} "
        f"at tolerance {r['tolerance']:g}"
    )
    for k in ("max_then_zero", "zero_then_max"):
        b = r["two_bang"][k]
        lines.append(f"  two-bang {k}: t_reach = {b['t_reach']:.6g} (gain {b['gain']:.4g})")
    if not r["converged"]:
        lines.append(
            "  warning: the constrained optimisation did not meet its tolerance; the best schedule found is shown"
        )
    d = r.get("dsmc")
    if d:
        err = f" +- {d['gain_T_err']:.2g}" if d.get("gain_T_err") is not None else ""
        gain = "undefined" if d["gain_T"] is None else f"{d['gain_T']:.4g}{err}"
        sonine = "undefined" if d["gain_T_sonine"] is None else f"{d['gain_T_sonine']:.4g}"
        lines.append(
            f"  DSMC (N = {d['particles']}, {d['realisations']} realisations), temperature criterion: gain {gain} "
            f"(Sonine, same criterion and grid: {sonine})"
        )
    if r.get("plot"):
        lines.append(f"  plot written to {r['plot']}")
    return lines


def register(sub):
    from ..optimal_driving import optimise
    from ..optimal_dsmc import confirm_with_dsmc

    d = signature_defaults(optimise)
    p = sub.add_parser("optimise", help="optimal driving: the xi(t) schedule that reaches a new steady state soonest")
    add_alpha_dim(p, alpha_help="restitution coefficient in [0, 1)")
    p.add_argument(
        "--from-temperature",
        type=parse_float("from-temperature"),
        default=d["from_temperature"],
        help="T0, the initial steady state (unit T_s(xi0) = 1; default %(default)s)",
    )
    p.add_argument(
        "--to-temperature", type=parse_float("to-temperature"), required=True, help="T1, the target steady state"
    )
    p.add_argument("--pieces", type=parse_int("pieces"), default=d["pieces"], help="P pieces (default %(default)s)")
    p.add_argument(
        "--xi-max",
        type=parse_float("xi-max"),
        required=True,
        help="the largest drive, in the unit of the drive with T_s = 1 (T_s = xi^(4/3))",
    )
    p.add_argument(
        "--tolerance",
        type=parse_float("tolerance"),
        default=d["tolerance"],
        help="EPS: reached when |T/T1 - 1| <= EPS and |a2 - a2_s| <= EPS |a2_s| for ever after (default %(default)s)",
    )
    g = p.add_argument_group("DSMC confirmation")
    g.add_argument("--dsmc", action="store_true", help="run the optimised schedule and the direct quench by DSMC")
    dd = signature_defaults(confirm_with_dsmc)
    add_ensemble_options(
        g, particles=dd["particles"], realisations=dd["realisations"], seed=dd["seed"], dtype=dd["dtype"]
    )
    p.add_argument("--json", action="store_true", help="print standard JSON")
    p.add_argument("--plot", metavar="FILE", default=None, help="write the relaxation curves to FILE")
    p.set_defaults(func=_optimise, text=_optimise_text)
