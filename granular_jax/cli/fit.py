"""`granular-jax fit-b`: B (and a2_s) fitted to the kurtosis decay after t_w of a DSMC run (granular_jax.fit).

`--method ode` (the default) reports the B of the ODE fit (1.17); `--method log-slope` the paper's log-slope
of (2.8b) (granular_jax.log_slope), with the ODE fit's keys beside it.
"""

from __future__ import annotations

import math

from .options import (
    CLIError,
    add_alpha_dim,
    add_dsmc_options,
    add_programme_options,
    apply_window_defaults,
    parse_float,
    programme_from_args,
)

__all__ = ["register"]


def _fit_b(args):
    import os
    import tempfile

    from .. import theory
    from ..fit import METHODS, fit_B_saved_run
    from .dsmc import kovacs_from_args

    if args.from_file is None and args.alpha is None:
        raise CLIError("fit-b needs --alpha (and the programme and DSMC options), or --from FILE")
    if args.method not in METHODS:
        raise CLIError(f"--method must be one of {', '.join(METHODS)}, got {args.method!r}")
    if args.window is not None and not args.window[0] < args.window[1]:
        lo, hi = args.window
        raise CLIError(f"--window must have TAU_LO < TAU_HI, got {lo:g} {hi:g}")
    if args.bootstrap < 0:
        raise CLIError(f"--bootstrap must be >= 0 (0: no bootstrap), got {args.bootstrap}")
    fit_kw = dict(
        method=args.method,
        window=tuple(args.window) if args.window else None,
        fit_a2_ini=args.fit_a2_ini,
        n_bootstrap=args.bootstrap,
        seed=args.seed,
        a2_steady=_a2_steady_choice(args),
        a2_steady_err=args.a2_steady_err,
    )
    if args.from_file:
        f = fit_B_saved_run(args.from_file if len(args.from_file) > 1 else args.from_file[0], **fit_kw)
    else:
        apply_window_defaults(args)
        prog = programme_from_args(args)
        tmp = None
        if args.out is None:  # the fitter reads the run back from a file: a temporary one
            fd, tmp = tempfile.mkstemp(suffix=".npz")
            os.close(fd)
            args.out = tmp
        try:
            kovacs_from_args(prog, args)  # the DSMC run checks alpha and dim
            f = fit_B_saved_run(args.out, **fit_kw)
        finally:
            if tmp is not None:
                os.unlink(tmp)
    d = f.to_dict()
    a, dim = d.get("alpha", args.alpha), d.get("dim", args.dim)
    d["B_eqB"] = float(theory.B_explicit(a, dim))
    d["B_gmt12"] = float(theory.B_gmt12(a, dim))
    return d


def _a2_steady_choice(args):
    """--a2-steady: "free" (fit it, None), "calibration", or a number; not given: "free" for the ODE fit,
    "calibration" for the log-slope (which needs a measured a2_s)."""
    v = args.a2_steady
    if v is None:
        if args.a2_steady_err:
            raise CLIError("--a2-steady-err is only for a fixed --a2-steady VALUE")
        return None  # fit_B_saved_run: free for the ODE, the calibration's for the log-slope
    if v == "free" and args.method == "log-slope":
        raise CLIError("--a2-steady free does not go with --method log-slope, which needs a measured a2_s")
    if v in ("free", "calibration"):
        if args.a2_steady_err:
            raise CLIError(f"--a2-steady-err is only for a fixed --a2-steady VALUE, not with --a2-steady {v}")
        return None if v == "free" else v
    try:
        x = float(v)
    except ValueError:
        raise CLIError(f"--a2-steady must be 'free', 'calibration' or a number, got {v!r}") from None
    if not math.isfinite(x):
        raise CLIError(f"--a2-steady must be finite, got {v!r}")
    return x


def _fit_b_text(d):
    how = {"fitted": "fitted", "calibration": "fixed to the calibration's", "given": "fixed to the given"}.get(
        d.get("a2_steady_source"), ""
    )
    lines = [
        f"B ({d['method']}) = {d['B']:.4f} +- {d['B_err']:.4f} ({d['error_method']}); (eq:B) gives {d['B_eqB']:.4f}, (1.15) {d['B_gmt12']:.4f}",  # noqa: E501 (a message or table row read whole)
        f"ODE fit (1.17): B = {d['B_ode']:.4f} +- {d['B_ode_err']:.4f} ({d['B_ode_error_method']}); a2_s ({how}) = {d['a2_steady_fit']:.5f} +- {d['a2_steady_fit_err']:.5f}; chi2/dof = {d['chi2_dof']:.2f}; window tau in {d['window']}",  # noqa: E501 (a message or table row read whole)
        f"exponential (2.8b) cross-check: B = {d['B_exponential']}",
    ]
    ls = d.get("log_slope")
    if ls:
        sy = ls["systematics"]
        spreads = ", ".join(
            f"{k} {sy[k]['spread']:.3g}" for k in ("a2_steady", "window", "weights") if sy[k]["spread"] is not None
        )
        lines.append(
            f"log-slope (2.8b): B = {ls['B']:.4f} +- {ls['B_err']:.4f} ({ls['error_method']}) with a2_s = {ls['a2_steady']:.5f}, {ls['weights']} weights, cut {ls['cut_sigma']:g} SE, {ls['n_points']} points; systematic spread over {spreads}"  # noqa: E501 (a message or table row read whole)
        )
    return lines


def register(sub):
    fb = sub.add_parser("fit-b", help="fit B (and a2_s) to the kurtosis decay after t_w of a DSMC run")
    add_alpha_dim(fb, alpha_help="restitution coefficient in [0, 1] (not with --from)", required=False)
    add_programme_options(fb)
    add_dsmc_options(fb)
    fb.add_argument(
        "--from",
        dest="from_file",
        metavar="FILE",
        nargs="+",
        default=None,
        help="a run saved by `kovacs --engine dsmc --out FILE` (no new simulation); several runs of the "
        "same experiment with different seeds are pooled into one ensemble",
    )
    fb.add_argument(
        "--method",
        default="ode",
        metavar="{ode,log-slope}",
        help="the B reported as B, B_err: the ODE fit of (1.17) (ode, the default) or the paper's log-slope of "
        "ln[(a2 - a2_s)/(a2(t_w) - a2_s)] (log-slope: inverse-variance weights, points above 3 SE, "
        "bias-corrected logarithm, a2_s the calibration's unless --a2-steady VALUE; with its systematics and "
        "the local slope B_eff(tau)); the ODE fit's keys are reported in both cases",
    )
    fb.add_argument(
        "--window",
        type=parse_float("window"),
        nargs=2,
        metavar=("TAU_LO", "TAU_HI"),
        default=None,
        help="fit window in tau after t_w, for both methods (default [0, 3/(4B)] with B of (eq:B))",
    )
    fb.add_argument("--fit-a2-ini", action="store_true", help="also fit a2(t_w)")
    fb.add_argument(
        "--a2-steady",
        default=None,
        metavar="{free,calibration,VALUE}",
        help="a2_s: fitted with B (free, the default with --method ode), fixed to the steady a2 the run's "
        "calibration measured (calibration, the default with --method log-slope; its error is propagated), "
        "or fixed to VALUE",
    )
    fb.add_argument(
        "--a2-steady-err",
        type=parse_float("a2-steady-err"),
        default=0.0,
        help="standard error of a fixed --a2-steady VALUE, propagated into B_err (default 0)",
    )
    fb.add_argument("--bootstrap", type=int, default=200, help="bootstrap resamples of realisations (default 200)")
    fb.add_argument("--json", action="store_true")
    fb.set_defaults(func=_fit_b, text=_fit_b_text)
