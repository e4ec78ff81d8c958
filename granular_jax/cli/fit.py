"""`granular-jax fit-b`: B (and a2_s) fitted to the kurtosis decay after t_w of a DSMC run (granular_jax.fit)."""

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
    from ..fit import fit_B_saved_run
    from .dsmc import kovacs_from_args

    if args.from_file is None and args.alpha is None:
        raise CLIError("fit-b needs --alpha (and the programme and DSMC options), or --from FILE")
    fit_kw = dict(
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
    """--a2-steady: "free" (fit it, None), "calibration", or a number."""
    v = args.a2_steady
    if v in ("free", "calibration"):
        if args.a2_steady_err:
            raise CLIError(f"a2-steady-err is only for a fixed --a2-steady VALUE, not with --a2-steady {v}")
        return None if v == "free" else v
    try:
        x = float(v)
    except ValueError:
        raise CLIError(f"a2-steady must be 'free', 'calibration' or a number, got {v!r}") from None
    if not math.isfinite(x):
        raise CLIError(f"a2-steady must be finite, got {v!r}")
    return x


def _fit_b_text(d):
    how = {"fitted": "fitted", "calibration": "fixed to the calibration's", "given": "fixed to the given"}.get(
        d.get("a2_steady_source"), ""
    )
    return [
        f"B = {d['B']:.4f} +- {d['B_err']:.4f} ({d['error_method']}); (eq:B) gives {d['B_eqB']:.4f}, (1.15) {d['B_gmt12']:.4f}",  # noqa: E501 (a message or table row read whole)
        f"a2_s ({how}) = {d['a2_steady_fit']:.5f} +- {d['a2_steady_fit_err']:.5f}; chi2/dof = {d['chi2_dof']:.2f}; window tau in {d['window']}",  # noqa: E501 (a message or table row read whole)
        f"exponential (2.8b) cross-check: B = {d['B_exponential']}",
    ]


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
        "--window",
        type=parse_float("window"),
        nargs=2,
        metavar=("TAU_LO", "TAU_HI"),
        default=None,
        help="fit window in tau after t_w (default [0, 3/(4B)] with B of (eq:B))",
    )
    fb.add_argument("--fit-a2-ini", action="store_true", help="also fit a2(t_w)")
    fb.add_argument(
        "--a2-steady",
        default="free",
        metavar="{free,calibration,VALUE}",
        help="a2_s: fitted with B (free, the default), fixed to the steady a2 the run's calibration "
        "measured (calibration; its error is propagated), or fixed to VALUE",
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
