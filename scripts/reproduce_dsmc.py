"""Reproduce the paper's DSMC results: Figs. 3, 4, 5 and Table I.

For each alpha: the cooling programme with a free-cooling window (R = 0, the
paper's xi1 = 0) down to F = T(t_w)/T_s(xi0), each realisation rescaled to
exactly F at its own crossing (Sec. III.B), then the drive with T_s(xi) = F.
The DSMC hump beta - 1 is drawn beside

- the raw theory (2.13) with a2_s (1.10), a2_HCS (eq:a2hcs) and B (eq:B);
- the improved theory: (2.13) with the fitted B (and, for alpha = 0.8, also
  the measured a2(t_w) - a2_s, as the paper does);

and B is fitted to the a2 decay (Fig. 4) with `granular_jax.fit` (bootstrap
errors over realisations), once with a2_s free and once with a2_s fixed to the
steady a2 that the run's calibration measured. Writes PNGs, `table1.md` and
`results.json` into --outdir. `--from-runs` rebuilds them from saved runs; runs
of the same experiment with different seeds (same alpha, N, programme and
calibration) are pooled into one ensemble; `--replot` redraws the figures
from the results JSON alone.

    python scripts/reproduce_dsmc.py --quick              # seconds: the default test suite runs this
    python scripts/reproduce_dsmc.py                      # the documented size (see docs/results.md)
    python scripts/reproduce_dsmc.py --alphas 0.3 --particles 1024 --realisations 8000
    python scripts/reproduce_dsmc.py --from-runs s1/run_alpha0.8.npz s2/run_alpha0.8.npz --outdir pooled
    python scripts/reproduce_dsmc.py --replot OUT/results.json --outdir OUT
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from types import SimpleNamespace

import numpy as np

PAPER_B_DSMC = {0.0: 1.802, 0.3: 1.920, 0.8: 2.440}  # Table I, first row: shown beside ours, never used


def run_alpha(
    alpha,
    *,
    particles,
    realisations,
    F,
    tau_max,
    outputs,
    seed,
    dim=2,
    outdir=".",
    dtype="float32",
    progress=False,
    window=None,
    n_bootstrap=200,
    calibration=None,
):
    from granular_jax import dsmc
    from granular_jax.programme import kovacs_programme

    prog = kovacs_programme("cooling", 0.0, temperature_change=F, tau_max=tau_max, n_outputs=outputs)
    path = os.path.join(outdir, f"run_alpha{alpha}.npz")
    t0 = time.perf_counter()
    dsmc.run_programme(
        prog,
        alpha=alpha,
        dim=dim,
        particles=particles,
        realisations=realisations,
        key_seed=seed,
        dtype=dtype,
        out=path,
        progress=progress,
        **(calibration or {}),
    )
    wall = time.perf_counter() - t0
    return summarise(path, wall=wall, window=window, n_bootstrap=n_bootstrap)


def summarise(path, *, wall=None, window=None, n_bootstrap=200):
    """Everything the figures and tables need, from a saved run (also for runs made earlier), or from
    a list of saved runs of one experiment with different seeds, pooled into one ensemble."""
    from granular_jax import theory
    from granular_jax.dsmc.ensemble import pooled_statistics
    from granular_jax.dsmc.io import load_run
    from granular_jax.fit import fit_B_saved_run

    paths = [path] if isinstance(path, str) else list(path)
    path = paths[0] if len(paths) == 1 else paths
    nan = lambda v: math.nan if v is None else v  # noqa: E731
    if len(paths) == 1:
        header = load_run(paths[0], names=())["header"]
        rd = header["result"]
        arr = lambda k: np.asarray([nan(v) for v in rd[k]], float)  # noqa: E731
        res = SimpleNamespace(  # the saved KovacsResult, as arrays
            tau=np.asarray(rd["tau"], float),
            beta_minus_1=arr("beta_minus_1"),
            beta_minus_1_err=arr("beta_minus_1_err"),
            a2=arr("a2"),
            a2_err=arr("a2_err"),
            extremum=rd["extremum"],
            A2_ini=rd.get("A2_ini"),
            A2_ini_err=rd.get("A2_ini_err"),
            meta={"calibration": header["calibration"]},
        )
        seed, realisations = header["settings"]["seed"], header["settings"]["realisations"]
        if wall is None:
            wall = rd.get("wall_s")
    else:
        tau_p, ps, headers = pooled_statistics(paths)
        header = headers[0]
        res = SimpleNamespace(
            tau=tau_p,
            **{
                k: ps[k]
                for k in ("beta_minus_1", "beta_minus_1_err", "a2", "a2_err", "extremum", "A2_ini", "A2_ini_err")
            },
            meta={"calibration": header["calibration"]},
        )
        seed = [h["settings"]["seed"] for h in headers]
        realisations = sum(h["settings"]["realisations"] for h in headers)
        if wall is None:
            walls = [h["result"].get("wall_s") for h in headers]
            wall = sum(walls) if all(w is not None for w in walls) else None
    st = header["settings"]
    alpha, dim, particles = st["alpha"], st["dim"], st["particles"]
    F = header["programme"]["meta"].get("temperature_change")
    boot_seed = seed if isinstance(seed, int) else seed[0]
    try:
        fit = fit_B_saved_run(path, window=window, n_bootstrap=n_bootstrap, seed=boot_seed)
    except ValueError as e:  # too little data for a fit (e.g. --quick at alpha = 0.8): say so, keep the run
        print(f"alpha = {alpha}: {e}", file=sys.stderr)
        fit = None
    try:  # a2_s fixed to the calibration's measured steady a2 (same N, scheme, dtype): only B from the decay
        fit_cal = fit_B_saved_run(path, window=window, n_bootstrap=n_bootstrap, seed=boot_seed, a2_steady="calibration")
    except ValueError as e:
        print(f"alpha = {alpha} (a2_s from the calibration): {e}", file=sys.stderr)
        fit_cal = None
    a2s_th, a2h_th, B_th = (float(f(alpha, dim)) for f in (theory.a2_steady, theory.a2_hcs, theory.B_explicit))
    cal = res.meta["calibration"]
    a2_ini_meas = float(res.a2[0])
    raw = np.asarray(theory.hump(res.tau, a2h_th, a2s_th, B_th))
    # The paper's estimator (Fig. 4 inset, (2.8b)): the log-slope of a2 - a2_s at its defaults (a2_s the
    # calibration's, log_slope.py), and with (1.10)'s a2_s (its largest systematic); bootstrap errors
    from granular_jax.fit import decay_from_saved_runs, fit_exponential
    from granular_jax.log_slope import log_slope_B

    tau_d, per_r, _ = decay_from_saved_runs(paths)
    log_slope = {}
    for name, a2s_used, a2s_err in (
        ("calibration", cal["a2_steady"], cal["a2_steady_err"]),
        ("(1.10)", a2s_th, 0.0),
    ):
        try:
            f = log_slope_B(
                tau_d,
                per_r,
                a2_steady=a2s_used,
                a2_steady_err=a2s_err,
                alpha=alpha,
                dim=dim,
                n_bootstrap=n_bootstrap,
                seed=boot_seed,
            )
            log_slope[name] = (f.B, f.B_err, f.n_points)
        except ValueError as e:  # fewer than 3 points above the cut
            print(f"alpha = {alpha} (log-slope, a2_s {name}): {e}", file=sys.stderr)
            log_slope[name] = (None, None, 0)
    # kept for older readers: the first, data-decided pass against (1.10)'s a2_s, independent-points error
    m_d, e_d = per_r.mean(0), per_r.std(0, ddof=1) / math.sqrt(per_r.shape[0])
    sel = tau_d <= 3.0 / (4 * float(theory.B_explicit(alpha, dim)))
    B_log_th, B_log_th_err = fit_exponential(
        tau_d[sel], m_d[sel], e_d[sel], float(theory.a2_steady(alpha, dim)), m_d[0]
    )
    B_used = fit.B if fit is not None else math.nan
    improved = np.asarray(theory.hump(res.tau, a2h_th, a2s_th, B_used))
    improved_da2 = np.asarray(theory.hump(res.tau, a2_ini_meas, cal["a2_steady"], B_used))
    B_cal = fit_cal.B if fit_cal is not None else math.nan
    improved_da2_cal = np.asarray(theory.hump(res.tau, a2_ini_meas, cal["a2_steady"], B_cal))
    ex = res.extremum
    return {
        "alpha": alpha,
        "particles": particles,
        "realisations": realisations,
        "F": F,
        "seed": seed,
        "wall_s": wall,
        "tau": res.tau.tolist(),
        "beta_minus_1": res.beta_minus_1.tolist(),
        "beta_minus_1_err": res.beta_minus_1_err.tolist(),
        "a2": res.a2.tolist(),
        "a2_err": res.a2_err.tolist(),
        "raw_theory": raw.tolist(),
        "improved_theory": improved.tolist(),
        "improved_theory_measured_da2": improved_da2.tolist(),
        "improved_theory_measured_da2_calibrated_B": improved_da2_cal.tolist(),
        "extremum": ex,
        "signal_to_noise": (abs(ex["beta_minus_1"]) / ex["beta_minus_1_err"]) if ex.get("beta_minus_1_err") else None,
        "raw_theory_extremum": dict(
            zip(("tau", "beta_minus_1"), map(float, theory.hump_extremum(a2h_th, a2s_th, B_th)))
        ),
        "calibration": cal,
        "A2_ini": res.A2_ini,
        "A2_ini_err": res.A2_ini_err,
        "a2_ini_minus_a2_s_measured": a2_ini_meas - cal["a2_steady"],
        "a2_hcs_minus_a2_s_theory": a2h_th - a2s_th,
        "B_fit": fit.B if fit else None,
        "B_fit_err": fit.B_err if fit else None,
        "B_fit_method": fit.error_method if fit else "fit failed",
        "a2_steady_fit": fit.a2_steady_fit if fit else None,
        "a2_steady_fit_err": fit.a2_steady_fit_err if fit else None,
        "B_fit_calibrated_a2s": fit_cal.B if fit_cal else None,
        "B_fit_calibrated_a2s_err": fit_cal.B_err if fit_cal else None,
        "chi2_dof_calibrated_a2s": fit_cal.chi2_dof if fit_cal else None,
        "runs_pooled": len(paths),
        "B_exponential": fit.B_exponential if fit else None,
        "B_log_slope": log_slope["calibration"][0],
        "B_log_slope_err": log_slope["calibration"][1],
        "B_log_slope_points": log_slope["calibration"][2],
        "B_log_slope_1_10_a2s": log_slope["(1.10)"][0],
        "B_log_slope_1_10_a2s_err": log_slope["(1.10)"][1],
        # the old "paper's route" column: fit_exponential (data-decided cut and weights, no bias
        # correction) against (1.10)'s a2_s, independent-points error (low by ~2x: correlated tau points)
        "B_log_slope_theory_a2s": B_log_th,
        "B_log_slope_theory_a2s_err": B_log_th_err,
        "chi2_dof": fit.chi2_dof if fit else None,
        "window": list(fit.window) if fit else None,
        "B_eqB": B_th,
        "B_gmt12": float(theory.B_gmt12(alpha, dim)),
        "B_paper_dsmc": PAPER_B_DSMC.get(alpha),
        "run_file": path,  # a list for pooled runs
    }


def window_dependence(path, windows, n_bootstrap=100):
    from granular_jax.fit import fit_B_saved_run

    out = []
    for w in windows:
        row = {"window": list(w)}
        for key, a2s in (("", None), ("_calibrated_a2s", "calibration")):
            try:
                f = fit_B_saved_run(path, window=w, n_bootstrap=n_bootstrap, a2_steady=a2s)
                row.update({f"B{key}": f.B, f"B{key}_err": f.B_err, f"chi2_dof{key}": f.chi2_dof})
            except ValueError as e:
                row[f"error{key}"] = str(e)
        out.append(row)
    return out


def plot_humps(results, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(results), figsize=(4.6 * len(results), 3.8), layout="constrained", squeeze=False)
    for ax, r in zip(axes[0], results):
        tau = np.asarray(r["tau"])
        ax.errorbar(tau, r["beta_minus_1"], yerr=r["beta_minus_1_err"], fmt="o", ms=3, label="DSMC")
        ax.plot(tau, r["raw_theory"], "--", label="raw theory (2.13)")
        if r["B_fit"] is not None:
            ax.plot(tau, r["improved_theory"], "-", label=f"(2.13), fitted B = {r['B_fit']:.3f}")
        if r["alpha"] > 0.7071 and r["B_fit"] is not None:
            ax.plot(tau, r["improved_theory_measured_da2"], ":", label="fitted B and measured $a_2(t_w)-a_2^s$")
            if r.get("B_fit_calibrated_a2s"):
                ax.plot(
                    tau,
                    r["improved_theory_measured_da2_calibrated_B"],
                    "-.",
                    label=f"B = {r['B_fit_calibrated_a2s']:.3f} (calibrated $a_2^s$), measured difference",
                )
        ax.axhline(0, color="0.6", lw=0.8)
        sn = r["signal_to_noise"]
        ax.set_title(
            f"alpha = {r['alpha']}: N = {r['particles']}, M = {r['realisations']}"
            + (f", S/N = {sn:.1f}" if sn else ", extremum not resolved"),
            fontsize=9,
        )
        ax.set_xlabel(r"$\tau - \tau_w$")
        ax.set_ylabel(r"$\beta - 1$")
        ax.ticklabel_format(axis="y", style="sci", scilimits=(-2, 2))
        ax.legend(fontsize=7)
    fig.savefig(path, dpi=130)
    plt.close(fig)


def plot_a2_decay(r, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from granular_jax.fit import model_a2

    if r["B_fit"] is None:
        return
    tau = np.asarray(r["tau"])
    a2, e = np.asarray(r["a2"]), np.asarray(r["a2_err"])
    fitted = np.asarray(model_a2(np.asarray([r["B_fit"], r["a2_steady_fit"]]), np.asarray(tau), a2[0]))
    fig, ax = plt.subplots(figsize=(5.5, 4), layout="constrained")
    ax.errorbar(tau, a2, yerr=e, fmt="o", ms=3, label="DSMC")
    ax.plot(tau, fitted, "-", label=f"(1.17) fit: B = {r['B_fit']:.3f} ± {r['B_fit_err']:.3f}")
    if r.get("B_fit_calibrated_a2s"):
        fc = np.asarray(
            model_a2(np.asarray([r["B_fit_calibrated_a2s"], r["calibration"]["a2_steady"]]), np.asarray(tau), a2[0])
        )
        ax.plot(
            tau,
            fc,
            "--",
            label=f"a2_s from the calibration: B = {r['B_fit_calibrated_a2s']:.3f} ± "
            f"{r['B_fit_calibrated_a2s_err']:.3f}",
        )
    ax.axhline(
        r["calibration"]["a2_steady"],
        ls="--",
        c="0.5",
        label=f"calibrated $a_2^s$ = {r['calibration']['a2_steady']:.4f}",
    )
    ax.axvspan(*r["window"], color="0.9", zorder=0, label="fit window")
    ax.set_xlabel(r"$\tau - \tau_w$")
    ax.set_ylabel("$a_2$")
    ax.set_title(f"Fig. 4: kurtosis decay, alpha = {r['alpha']}")
    ax.legend(fontsize=8)
    ins = ax.inset_axes([0.55, 0.35, 0.4, 0.3])
    sgn = 1.0 if a2[0] >= r["a2_steady_fit"] else -1.0  # at alpha = 0.8 the decay is from below
    d = sgn * (a2 - r["a2_steady_fit"])
    ok = d > 2 * e
    ins.semilogy(tau[ok], d[ok], "o", ms=2)
    ins.semilogy(tau, np.abs(fitted - r["a2_steady_fit"]), "-")
    ins.set_ylabel(r"$|a_2 - a_2^s|$", fontsize=7)
    ins.set_xlabel(r"$\tau-\tau_w$", fontsize=7)
    ins.tick_params(labelsize=6)
    fig.savefig(path, dpi=130)
    plt.close(fig)


def plot_figures(results, outdir):
    """Fig. 3 (the humps below alpha_c, one panel each), Fig. 5 (above it) and Fig. 4 per alpha into outdir."""
    humps = [r for r in results if r["alpha"] < 0.7071]
    if humps:
        plot_humps(humps, os.path.join(outdir, "fig3_humps.png"))
    for r in results:
        if r["alpha"] > 0.7071:
            plot_humps([r], os.path.join(outdir, f"fig5_hump_alpha{r['alpha']}.png"))
        plot_a2_decay(r, os.path.join(outdir, f"fig4_a2_decay_alpha{r['alpha']}.png"))


def table1_markdown(results):
    """Table I's rows: the ODE fit (1.17) (a2_s fitted; a2_s the calibration's), the paper's log-slope (2.8b)
    at its defaults and with (1.10)'s a2_s (bootstrap errors), the paper's B_DSMC and the theories."""
    lines = [
        "| alpha | ODE fit, a2_s fitted | ODE fit, a2_s calibration | **log-slope, defaults** "
        "| log-slope, a2_s of (1.10) | B from DSMC (paper) | B from (1.15) | B from (eq:B) "
        "| (log-slope - paper) / sigma | N x M |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]

    def pm(r, k):
        return f"{r[k]:.3f} ± {r[k + '_err']:.3f}" if r.get(k) is not None and r.get(k + "_err") is not None else ""

    for r in results:
        p = r["B_paper_dsmc"]
        ls, ls_err = r.get("B_log_slope"), r.get("B_log_slope_err")
        pull = f"{(ls - p) / ls_err:+.1f}" if p is not None and ls is not None and ls_err else ""
        lines.append(
            f"| {r['alpha']} | {pm(r, 'B_fit') or 'fit failed'} | {pm(r, 'B_fit_calibrated_a2s')} | "
            f"{pm(r, 'B_log_slope')} | {pm(r, 'B_log_slope_1_10_a2s')} | {p if p is not None else ''} | "
            f"{r['B_gmt12']:.3f} | {r['B_eqB']:.3f} | {pull} | {r['particles']} x {r['realisations']} |"
        )
    return "\n".join(lines) + "\n"


def _experiments(paths):
    """Saved runs grouped by experiment (`dsmc.io.experiment_key`: all but seed and realisations
    equal), in order; each group is pooled by `summarise`, a run alone stays alone."""
    from granular_jax.dsmc.io import experiment_key, load_run

    groups = {}
    for p in paths:
        h = load_run(p, names=())["header"]
        key = p if (h.get("result") or {}).get("reads_ensemble") else experiment_key(h)
        groups.setdefault(key, []).append(p)
    return [g[0] if len(g) == 1 else g for g in groups.values()]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--alphas", type=float, nargs="+", default=[0.0, 0.3, 0.8])
    ap.add_argument("--particles", type=int, default=1024)
    ap.add_argument("--realisations", type=int, default=4096)
    ap.add_argument(
        "--temperature-change", type=float, default=0.01, help="F of the free-cooling window (default 0.01)"
    )
    ap.add_argument("--tau-max", type=float, default=1.5)
    ap.add_argument("--outputs", type=int, default=61)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--dtype", default="float32")
    ap.add_argument("--outdir", default="docs/results")
    ap.add_argument("--quick", action="store_true", help="tiny size (the tests run this)")
    ap.add_argument("--progress", action="store_true")
    ap.add_argument(
        "--calibration-realisations",
        type=int,
        default=None,
        help="realisations of the T_s calibration run (default 256: c_err/(2c) ~ 1.2e-4 at N = 1024)",
    )
    ap.add_argument(
        "--from-runs",
        nargs="+",
        default=None,
        metavar="NPZ",
        help="rebuild the figures and tables from runs saved earlier (no new simulation)",
    )
    ap.add_argument(
        "--replot",
        nargs="+",
        default=None,
        metavar="JSON",
        help="redraw the figures from results JSON files this script wrote (no simulation, no tables)",
    )
    args = ap.parse_args(argv)
    if args.replot:  # the JSON holds every curve the figures draw
        os.makedirs(args.outdir, exist_ok=True)
        results = [r for path in args.replot for r in json.load(open(path))["results"]]
        plot_figures(results, args.outdir)
        return results
    import granular_jax

    granular_jax.use_all_cores()  # one CPU device per core (before any JAX computation)
    if args.quick:
        args.particles, args.realisations, args.outputs, args.tau_max = 64, 64, 16, 1.0
    os.makedirs(args.outdir, exist_ok=True)
    results = []
    for group in _experiments(args.from_runs or []):
        r = summarise(group)
        B0 = r["B_eqB"]
        r["window_dependence"] = window_dependence(
            r["run_file"], [(0.0, 2.0 / (4 * B0)), (0.0, 3.0 / (4 * B0)), (0.0, 4.0 / (4 * B0)), (0.05, 3.0 / (4 * B0))]
        )
        results.append(r)
    for a in [] if args.from_runs else args.alphas:
        r = run_alpha(
            a,
            particles=args.particles,
            realisations=args.realisations,
            F=args.temperature_change,
            tau_max=args.tau_max,
            outputs=args.outputs,
            seed=args.seed,
            outdir=args.outdir,
            dtype=args.dtype,
            progress=args.progress,
            n_bootstrap=50 if args.quick else 200,
            calibration={"calibration_realisations": 32, "calibration_tau": 10.0}
            if args.quick
            else (
                {"calibration_realisations": args.calibration_realisations} if args.calibration_realisations else None
            ),
        )
        B0 = r["B_eqB"]
        r["window_dependence"] = (
            []
            if args.quick
            else window_dependence(
                r["run_file"],
                [(0.0, 2.0 / (4 * B0)), (0.0, 3.0 / (4 * B0)), (0.0, 4.0 / (4 * B0)), (0.05, 3.0 / (4 * B0))],
            )
        )
        results.append(r)
        ex = r["extremum"]
        hump = (
            f"hump {ex['beta_minus_1']:.3e} ± {ex['beta_minus_1_err']:.1e} at tau = {ex['tau']:.3f}"
            if ex.get("beta_minus_1") is not None
            else f"hump not resolved ({ex.get('fit_status')})"
        )
        print(
            f"alpha = {a}: B = {r['B_fit']} ± {r['B_fit_err']} (paper DSMC {r['B_paper_dsmc']}), {hump}, "
            f"{r['wall_s']:.0f} s",
            file=sys.stderr,
        )
    plot_figures(results, args.outdir)
    with open(os.path.join(args.outdir, "table1.md"), "w") as f:
        f.write(table1_markdown(results))
    from granular_jax.result import to_json_value

    with open(os.path.join(args.outdir, "results.json"), "w") as f:
        json.dump(
            to_json_value({"argv": sys.argv[1:] if argv is None else argv, "results": results}),
            f,
            indent=1,
            allow_nan=False,
        )
    print(table1_markdown(results))
    return results


if __name__ == "__main__":
    main()
