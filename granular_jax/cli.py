"""The command line: `granular-jax <command> ...` (also `python -m granular_jax`).

Bad input becomes one line on stderr and exit status 2; a traceback means a bug.
`--json` prints standard JSON (no NaN or Infinity: undefined values are null).
"""

from __future__ import annotations

import argparse
import json
import math
import sys

__all__ = ["main", "build_parser"]


class CLIError(ValueError):
    pass


class _Parser(argparse.ArgumentParser):
    """argparse, but a usage error is one line on stderr and exit status 2."""

    def error(self, message):
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        sys.exit(2)


def _float(name):
    def parse(text):
        try:
            return float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number, got {text!r}") from None

    return parse


def _dim(text):
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"dim must be one of (2, 3), got {text!r}") from None


def _emit(obj, as_json, text_lines):
    from .result import to_json_value

    if as_json:
        sys.stdout.write(json.dumps(to_json_value(obj), allow_nan=False) + "\n")
    else:
        sys.stdout.write("\n".join(text_lines(obj)) + "\n")


# --- theory -------------------------------------------------------------------


def _theory(args):
    from . import theory
    from .kovacs import check_alpha, check_dim

    a = check_alpha(args.alpha)
    d = check_dim(args.dim)
    a2s, a2h = float(theory.a2_steady(a, d)), float(theory.a2_hcs(a, d))
    B = float(theory.B_explicit(a, d)) if a < 1 else math.inf
    s_star = float(theory.hump_extremum(a2h, a2s, B)[0]) if math.isfinite(B) else None
    return {
        "alpha": a,
        "dim": d,
        "a2_steady": a2s,
        "a2_hcs": a2h,
        "B": B,
        "B_gmt12": float(theory.B_gmt12(a, d)) if a < 1 else math.inf,
        "B_ratio": (a2h / (a2h - a2s)) if a2h != a2s else None,
        "gamma": float(theory.gamma(B)) if math.isfinite(B) else 0.0,
        "alpha_c": theory.ALPHA_C,
        "zeta0": float(theory.zeta0(a, d)),
        "a2_hcs_over_a2_steady": (a2h / a2s) if a2s != 0 else None,
        "hump_tau_extremum": s_star,
        "kurtosis_rate_zeta0_B": float(theory.kurtosis_rate(a, d)),
    }


def _theory_text(r):
    def f(x):
        return "undefined" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f"{x:.6g}"

    return [
        f"first-Sonine theory, alpha = {r['alpha']}, d = {r['dim']}",
        f"  a2_s   (1.10)     = {f(r['a2_steady'])}",
        f"  a2_HCS (eq:a2hcs) = {f(r['a2_hcs'])}",
        f"  B      (eq:B)     = {f(r['B'])}",
        f"  B      (1.15)     = {f(r['B_gmt12'])}",
        f"  gamma  (2.12)     = {f(r['gamma'])}",
        f"  zeta0  (1.8)      = {f(r['zeta0'])}",
        f"  alpha_c           = {f(r['alpha_c'])}",
    ]


# --- kovacs -------------------------------------------------------------------


def _kovacs_programme(args):
    from .programme import kovacs_programme

    return kovacs_programme(
        args.protocol,
        args.temperature_ratio,
        tau_w=args.tau_w,
        temperature_change=args.temperature_change,
        tau_max=args.tau_max,
        n_outputs=args.outputs,
        s_max=getattr(args, "s_max", None),
    )


def _kovacs(args):
    from .kovacs import check_alpha, check_dim, run_programme

    a = check_alpha(args.alpha)
    d = check_dim(args.dim)
    prog = _kovacs_programme(args)
    results = []
    if args.engine == "dsmc":
        from .dsmc import commands as dsmc_commands

        res = dsmc_commands.kovacs_from_args(prog, args)
        results.append(res)
        if args.plot:
            # The Sonine curve beside the DSMC points, same programme.
            results.append(run_programme(prog, alpha=a, dim=d, engine="sonine"))
    else:
        res = run_programme(prog, alpha=a, dim=d, engine=args.engine)
        results.append(res)
    if args.plot:
        from .plots import save_hump_plot

        save_hump_plot(results, args.plot)
    out = res.to_dict()
    if args.plot:
        out["plot"] = args.plot
    return out


def _kovacs_text(r):
    ex = r["extremum"]
    A2 = r["A2_ini"]
    lines = [
        f"Kovacs {r['programme']['meta']['protocol']} programme, engine {r['engine']}, alpha = {r['alpha']}, d = {r['dim']}",  # noqa: E501 (a message or table row read whole)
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


# --- sweep ----------------------------------------------------------------------


def _sweep(args):
    from .sweep import SweepSpec, run_sweep

    spec = SweepSpec(
        engine=args.engine,
        alphas=tuple(args.alpha),
        protocol=args.protocol,
        temperature_ratios=tuple(args.temperature_ratio)
        if args.temperature_ratio
        else ((0.0,) if args.protocol == "cooling" else (math.inf,)),
        tau_ws=tuple(args.tau_w) if args.tau_w else None,
        temperature_changes=(
            tuple(args.temperature_change)
            if args.temperature_change
            else (None if args.tau_w else ((0.01,) if args.protocol == "cooling" else (2.0,)))
        ),
        particles=tuple(args.particles),
        realisations=tuple(args.realisations),
        dim=args.dim,
        tau_max=args.tau_max,
        outputs=args.outputs,
        seed=args.seed,
        dtype=args.dtype,
    )
    ds = run_sweep(
        spec,
        args.out,
        scheduler="dask" if args.dask else "serial",
        dask_address=None if args.dask in (None, "local") else args.dask,
        n_workers=args.workers,
    )
    ok = int((ds["status"] == "ok").sum())
    return {
        "out": args.out,
        "file": f"{args.out}/sweep.nc",
        "points": int(ds.sizes["point"]),
        "ok": ok,
        "failed": int(ds.sizes["point"]) - ok,
        "errors": [str(e) for e in ds["error"].values if str(e)],
    }


def _sweep_text(r):
    lines = [f"sweep: {r['ok']} of {r['points']} points ok, results in {r['file']}"]
    lines += [f"  failed: {e}" for e in r["errors"]]
    return lines


# --- fit-b --------------------------------------------------------------------


def _fit_b(args):
    import os
    import tempfile

    from . import theory
    from .fit import fit_B_saved_run
    from .kovacs import check_alpha, check_dim

    window = tuple(args.window) if args.window else None
    a2s = _a2_steady_choice(args)
    fit_kw = dict(
        window=window,
        fit_a2_ini=args.fit_a2_ini,
        n_bootstrap=args.bootstrap,
        seed=args.seed,
        a2_steady=a2s,
        a2_steady_err=args.a2_steady_err,
    )
    if args.from_file:
        f = fit_B_saved_run(args.from_file if len(args.from_file) > 1 else args.from_file[0], **fit_kw)
    else:
        check_alpha(args.alpha)
        check_dim(args.dim)
        from .dsmc import commands as dsmc_commands

        _default_window(args)
        prog = _kovacs_programme(args)
        tmp = None
        if args.out is None:
            fd, tmp = tempfile.mkstemp(suffix=".npz")
            os.close(fd)
            args.out = tmp
        try:
            dsmc_commands.kovacs_from_args(prog, args)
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


# --- plot ---------------------------------------------------------------------


def _plot(args):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from . import plots
    from .sweep import load_sweep

    ds = load_sweep(args.file)
    if args.kind == "humps":
        fig = plots.plot_sweep_humps(ds)
    elif args.kind == "extrema":
        fig = plots.plot_sweep_extrema(ds)
    elif args.kind == "A2-map":
        fig = plots.plot_A2_map(ds)
    else:
        from .fit import B_fits_of_sweep

        fits = B_fits_of_sweep(ds)  # the fitter fits; the plot draws
        if not fits:
            raise CLIError("no point of this sweep has a2 error bars to fit B to (B needs a dsmc sweep)")
        fig = plots.plot_B_vs_alpha(fits, dim=int(ds.attrs.get("dim", 2)))
    fig.savefig(args.out, dpi=130)
    plt.close(fig)
    return {"plot": args.out, "kind": args.kind, "points": int(ds.sizes["point"])}


def _add_programme_options(k):
    k.add_argument("--protocol", choices=("cooling", "heating"), default="cooling")
    k.add_argument(
        "--temperature-ratio",
        type=_float("temperature-ratio"),
        default=None,
        help="R = T_s(xi1)/T_s(xi0): [0, 1) cooling, (1, inf] heating; 'inf' accepted (default 0 cooling, inf heating)",
    )
    w = k.add_mutually_exclusive_group()
    w.add_argument(
        "--tau-w", type=_float("tau-w"), default=None, help="window length in tau (1.18) of xi1 (0 < R < inf)"
    )
    w.add_argument(
        "--temperature-change",
        type=_float("temperature-change"),
        default=None,
        help="F = T(t_w)/T_s(xi0), strictly between R and 1 (default 0.01 if R = 0, 2 if R = inf, sqrt(R) otherwise)",
    )
    k.add_argument("--tau-max", type=_float("tau-max"), default=5.0, help="output range after t_w in tau (default 5)")
    k.add_argument("--outputs", type=int, default=201, help="number of output times (default 201)")
    k.add_argument(
        "--s-max",
        type=_float("s-max"),
        default=None,
        help="dsmc only: outputs after t_w on a grid of collisions per particle s = 2 n_acc/N from 0 to "
        "S (instead of tau; --tau-max is then unused); the final stage ends at s = S",
    )


def _was_interrupted(result):
    meta = getattr(result, "meta", None)
    if isinstance(meta, dict) and meta.get("interrupted"):
        return True
    return isinstance(result, dict) and bool(result.get("interrupted"))


def build_parser():
    p = _Parser(
        prog="granular-jax", description="Memory effect in uniformly heated granular gases (Trizac & Prados 2014)."
    )
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    t = sub.add_parser("theory", help="closed-form first-Sonine coefficients at one alpha")
    t.add_argument("--alpha", type=_float("alpha"), required=True, help="restitution coefficient in [0, 1]")
    t.add_argument("--dim", type=_dim, default=2, help="dimension, 2 or 3 (default 2)")
    t.add_argument("--json", action="store_true", help="print standard JSON")
    t.set_defaults(func=_theory, text=_theory_text)

    k = sub.add_parser("kovacs", help="the Kovacs hump after a cooling or heating programme")
    k.add_argument("--alpha", type=_float("alpha"), required=True, help="restitution coefficient in [0, 1]")
    k.add_argument("--dim", type=_dim, default=2, help="dimension, 2 or 3 (default 2)")
    _add_programme_options(k)
    k.add_argument("--engine", choices=("theory", "sonine", "dsmc"), default="sonine")
    k.add_argument("--json", action="store_true", help="print standard JSON")
    k.add_argument("--plot", metavar="FILE", default=None, help="write a plot of beta - 1 to FILE (png, pdf, svg)")
    from .dsmc import commands as dsmc_commands

    dsmc_commands.add_dsmc_options(k)
    dsmc_commands.register(sub)
    from .dsmc import bench as dsmc_bench

    dsmc_bench.register(sub)
    k.set_defaults(func=_kovacs, text=_kovacs_text)

    fb = sub.add_parser("fit-b", help="fit B (and a2_s) to the kurtosis decay after t_w of a DSMC run")
    fb.add_argument(
        "--alpha", type=_float("alpha"), default=None, help="restitution coefficient in [0, 1] (not with --from)"
    )
    fb.add_argument("--dim", type=_dim, default=2)
    _add_programme_options(fb)
    dsmc_commands.add_dsmc_options(fb)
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
        type=_float("window"),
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
        type=_float("a2-steady-err"),
        default=0.0,
        help="standard error of a fixed --a2-steady VALUE, propagated into B_err (default 0)",
    )
    fb.add_argument("--bootstrap", type=int, default=200, help="bootstrap resamples of realisations (default 200)")
    fb.add_argument("--json", action="store_true")
    fb.set_defaults(func=_fit_b, text=_fit_b_text)

    sw = sub.add_parser("sweep", help="a resumable grid of Kovacs runs, saved as netCDF")
    sw.add_argument("--engine", choices=("theory", "sonine", "dsmc"), default="sonine")
    sw.add_argument("--alpha", type=_float("alpha"), nargs="+", required=True)
    sw.add_argument("--dim", type=_dim, default=2)
    sw.add_argument("--protocol", choices=("cooling", "heating"), default="cooling")
    sw.add_argument(
        "--temperature-ratio",
        type=_float("temperature-ratio"),
        nargs="+",
        default=None,
        help="R values (default 0 for cooling, inf for heating)",
    )
    sww = sw.add_mutually_exclusive_group()
    sww.add_argument("--tau-w", type=_float("tau-w"), nargs="+", default=None)
    sww.add_argument("--temperature-change", type=_float("temperature-change"), nargs="+", default=None)
    sw.add_argument("--particles", type=int, nargs="+", default=[1024], help="DSMC: N values (default 1024)")
    sw.add_argument("--realisations", type=int, nargs="+", default=[100], help="DSMC: realisation counts (default 100)")
    sw.add_argument("--seed", type=int, default=0)
    sw.add_argument("--dtype", choices=("float32", "float64"), default="float32")
    sw.add_argument("--tau-max", type=_float("tau-max"), default=3.0)
    sw.add_argument("--outputs", type=int, default=61)
    sw.add_argument("--out", required=True, metavar="DIR", help="sweep folder (rerun the same command to resume)")
    sw.add_argument(
        "--dask",
        nargs="?",
        const="local",
        default=None,
        metavar="ADDRESS",
        help="run points on a Dask cluster: a scheduler address, or a local cluster if omitted",
    )
    sw.add_argument("--workers", type=int, default=2, help="local Dask cluster size (default 2)")
    sw.add_argument("--json", action="store_true")
    sw.set_defaults(func=_sweep, text=_sweep_text)

    pl = sub.add_parser("plot", help="plot a saved sweep: hump families, extrema, A2(t_w) map, B against alpha")
    pl.add_argument("file", help="a sweep folder or its sweep.nc")
    pl.add_argument("--kind", choices=("humps", "extrema", "A2-map", "B"), default="humps")
    pl.add_argument("--out", required=True, metavar="FILE", help="image file to write (png, pdf, svg)")
    pl.add_argument("--json", action="store_true")
    pl.set_defaults(func=_plot, text=lambda r: [f"{r['kind']} plot of {r['points']} points written to {r['plot']}"])
    return p


def _default_window(args):
    """Defaults that agree with what the user typed: R from the protocol, F from R."""
    if getattr(args, "temperature_ratio", "absent") is None:
        args.temperature_ratio = 0.0 if args.protocol == "cooling" else math.inf
    if getattr(args, "tau_w", "absent") is None and getattr(args, "temperature_change", "absent") is None:
        R = args.temperature_ratio
        if R == 0:
            args.temperature_change = 0.01
        elif math.isinf(R) and R > 0:
            args.temperature_change = 2.0
        elif R > 0:
            args.temperature_change = math.sqrt(R)
        # otherwise R itself is invalid: the programme builder names it


def main(argv=None):
    parser = build_parser()
    args = parser.parse_args(argv)
    from .cores import use_all_cores

    use_all_cores()  # one CPU device per core, before JAX starts (granular_jax.cores)
    import equinox as eqx

    from .programme import ProgrammeError

    try:
        if args.command == "fit-b" and args.from_file is None and args.alpha is None:
            raise CLIError("fit-b needs --alpha (and the programme and DSMC options), or --from FILE")
        if args.command == "kovacs":
            _default_window(args)
            if args.outputs < 2:
                raise CLIError(f"outputs must be >= 2, got {args.outputs}")
        result = args.func(args)
        _emit(result, getattr(args, "json", False), getattr(args, "text", lambda r: [json.dumps(r)]))
        if _was_interrupted(result):  # what was computed is printed (and saved); the exit says it is partial
            sys.stderr.write(f"granular-jax {args.command}: interrupted; partial results above\n")
            return 130
    except (ProgrammeError, CLIError, ValueError, OSError) as e:
        msg = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        sys.stderr.write(f"granular-jax {args.command}: error: {msg}\n")
        return 2
    except eqx.EquinoxRuntimeError as e:
        # A solver that gave up (e.g. max_steps at an extreme input): say which, in one line.
        lines = [
            ln.strip()
            for ln in str(e).splitlines()
            if ln.strip() and not ln.strip().startswith(("File", "Above", "Below", "-"))
        ]
        msg = next((ln for ln in lines if "equinox.EquinoxRuntimeError" in ln), lines[0] if lines else "solver failure")
        msg = msg.replace("equinox.EquinoxRuntimeError: ", "")
        sys.stderr.write(f"granular-jax {args.command}: error: the numerical solver failed for these inputs: {msg}\n")
        return 2
    except ArithmeticError as e:
        sys.stderr.write(
            f"granular-jax {args.command}: error: arithmetic failure for these inputs ({type(e).__name__}: {e})\n"
        )
        return 2
    except KeyboardInterrupt:
        sys.stderr.write(f"granular-jax {args.command}: interrupted\n")
        return 130
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
