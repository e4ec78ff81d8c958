"""`granular-jax kovacs`: one Kovacs programme run with the engine `--engine` names."""

from __future__ import annotations

from .engines import ENGINES, sonine_reference
from .options import (
    CLIError,
    add_alpha_dim,
    add_control_variate_option,
    add_dsmc_options,
    add_programme_options,
    add_split_options,
    add_thermostat_options,
    apply_window_defaults,
    programme_from_args,
    thermostat_from_args,
)

__all__ = ["register"]


def _kovacs(args):
    apply_window_defaults(args)
    if args.outputs < 2:
        raise CLIError(f"outputs must be >= 2, got {args.outputs}")
    prog = programme_from_args(args)
    thermostat_from_args(args)  # a bad bath is refused before any work
    if args.engine != "dsmc" and (args.splits is not None or args.dask is not None):
        raise CLIError(
            f"--splits and --dask split a DSMC run's realisations: they need --engine dsmc (not {args.engine})"
        )
    engine = ENGINES[args.engine]
    res = engine.run(prog, args)  # alpha and dim are checked by the engine's function, not here
    if args.plot:
        from ..plots import save_hump_plot

        curves = [res, sonine_reference(prog, res)] if engine.sampled else [res]
        save_hump_plot(curves, args.plot)
    out = res.to_dict()
    if args.plot:
        out["plot"] = args.plot
    return out


def _bath(r):
    kind = r.get("thermostat", "white")
    return "" if kind == "white" else f", thermostat {kind}" + (f" (gamma = {r['drag']:g})" if kind == "drag" else "")


def _kovacs_text(r):
    ex = r["extremum"]
    A2 = r["A2_ini"]
    lines = [
        f"Kovacs {r['programme']['meta']['protocol']} programme, engine {r['engine']}, alpha = {r['alpha']}, d = {r['dim']}"  # noqa: E501 (a message or table row read whole)
        + _bath(r),
        ("  A2(t_w) undefined (a2_s = 0 at alpha_c)" if A2 is None else f"  A2(t_w) = {A2:.6g}")
        + (f" +- {r['A2_ini_err']:.2g}" if r.get("A2_ini_err") is not None else ""),
    ]
    if ex.get("tau") is not None:
        err = f" +- {ex['beta_minus_1_err']:.2e}" if ex.get("beta_minus_1_err") is not None else ""
        kind = "maximum" if ex["beta_minus_1"] > 0 else "minimum"
        lines.append(
            f"  extremum of beta - 1: {ex['beta_minus_1']:.4e}{err} at tau - tau_w = {ex['tau']:.4f} ({kind} of beta)"
        )
    elif A2 is None:
        lines.append("  no hump: a2_s = 0 at alpha_c, so a2(t_w) = a2_s and beta stays 1")
    else:
        lines.append("  no extremum within the output range (no hump)")
    if r.get("plot"):
        lines.append(f"  plot written to {r['plot']}")
    return lines


def register(sub):
    k = sub.add_parser("kovacs", help="the Kovacs hump after a cooling or heating programme")
    add_alpha_dim(k)
    add_programme_options(k)
    k.add_argument("--engine", choices=tuple(ENGINES), default="sonine")
    k.add_argument("--json", action="store_true", help="print standard JSON")
    k.add_argument("--plot", metavar="FILE", default=None, help="write a plot of beta - 1 to FILE (png, pdf, svg)")
    add_dsmc_options(k)
    add_control_variate_option(k)
    add_split_options(k)
    add_thermostat_options(k)
    k.set_defaults(func=_kovacs, text=_kovacs_text)
