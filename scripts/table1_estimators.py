"""Table I by both estimators (issue 12, item 2): the ODE fit (1.17) and the paper's log-slope (2.8b).

Reads the stored mean curves (docs/results/current/results.json: alpha = 0 and 0.3 at N = 10^4,
alpha = 0.8 at N = 1024 from six pooled runs; docs/results/reruns.json: alpha = 0.3 at N = 1024) and,
with `--runs`, saved runs with per-realisation curves (`--make-run` writes them). For every curve:

- the ODE fit's B as stored (a2_s from the calibration, and fitted; bootstraps over realisations);
- the log-slope `log_slope.log_slope_B` at its defaults (a2_s from the calibration with its error,
  inverse-variance weights, window [0, 3/(4B)] with B of (eq:B), points above 3 SE, bias-corrected log);
  error: the independent-points one for a stored mean curve (no per-realisation data), the bootstrap over
  realisations for a saved run (the independent-points one beside it);
- the log-slope over a grid of a2_s (calibration, (1.10)), window and weighting: the systematic spread;
- the curvature of ln|a2 - a2_s|: a weighted quadratic fit on the default window (its tau^2 coefficient
  and the change of the local slope across the window, with significance) and the local slope in three
  windows of 0.15;
- B_eff(tau): `log_slope.local_slope_B` with its bootstrap band for a saved run; for a stored mean curve
  the same sliding windows with independent-points errors (one line through all the data decides every
  window's cut and weights, as `local_slope_B` does).

Writes docs/results/table1_estimators.json and docs/results/fig4_inset_local_slope.png.

    python scripts/table1_estimators.py                                   # stored curves only
    python scripts/table1_estimators.py --make-run 0.3 10000 1638 0 RUN.npz   # a saved run (see docs)
    python scripts/table1_estimators.py --runs RUN1.npz RUN2.npz ...      # stored curves + saved runs
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RES = os.path.join(ROOT, "docs", "results")
PAPER_B_DSMC = {0.0: 1.802, 0.3: 1.920, 0.8: 2.440}  # Table I, first row
FIG4_CAPTION_A2S = 0.00638  # Fig. 4's caption, alpha = 0.3 (an open question: (1.10) gives 0.0651)


def stored_curves():
    """The stored mean curves: [(label, record)] with tau, a2, a2_err, calibration, ODE-fit keys."""
    out = []
    cur = json.load(open(os.path.join(RES, "current", "results.json")))
    for r in cur["results"]:
        n = "98304 (6 runs pooled)" if r.get("runs_pooled", 1) > 1 else str(r["realisations"])
        out.append((f"stored, N = {r['particles']} x {n}", r))
    for e in json.load(open(os.path.join(RES, "reruns.json"))):
        if e["label"] == "N1024_cal2048":  # the current-engine alpha = 0.3 rerun at N = 1024
            r = e["results"][0]
            out.append((f"stored, N = {r['particles']} x {r['realisations']}", r))
    return out


def make_run(alpha, particles, realisations, seed, path):
    """A saved Kovacs run (the reproduce_dsmc programme: F = 0.01, tau to 1.5, 61 outputs, float32, lazy
    noise) reusing the calibration of the stored run of the same alpha and N (no new calibration)."""
    from granular_jax import dsmc
    from granular_jax.programme import kovacs_programme

    cal = None
    for _, r in stored_curves():
        if r["alpha"] == alpha and r["particles"] == particles:
            cal = {k: r["calibration"][k] for k in ("c", "c_err", "a2_steady", "a2_steady_err")}
            break
    if cal is None:
        sys.exit(f"no stored calibration at alpha = {alpha}, N = {particles}")
    prog = kovacs_programme("cooling", 0.0, temperature_change=0.01, tau_max=1.5, n_outputs=61)
    t0, c0 = time.perf_counter(), time.process_time()
    dsmc.run_programme(
        prog,
        alpha=alpha,
        dim=2,
        particles=particles,
        realisations=realisations,
        key_seed=seed,
        calibration=cal,
        progress=False,
        out=path,
    )
    print(json.dumps({"run": path, "wall_s": time.perf_counter() - t0, "cpu_s": time.process_time() - c0}))


def _fin(x):
    return None if x is None or not math.isfinite(x) else float(x)


def systematics_grid(tau, a2, a2_err, a2s, a2s_err, alpha, B0):
    """The log-slope over a2_s x window x weights, on the mean curve (independent-points errors)."""
    from granular_jax import theory
    from granular_jax.log_slope import log_slope_B

    a2s_variants = {"calibration": (a2s, a2s_err), "(1.10)": (float(theory.a2_steady(alpha, 2)), 0.0)}
    windows = {
        "[0, 2/(4B)]": (0.0, 2 / (4 * B0)),
        "[0, 3/(4B)] (default)": (0.0, 3 / (4 * B0)),
        "[0, 4/(4B)]": (0.0, 4 / (4 * B0)),
        "[0, 0.6]": (0.0, 0.6),
    }
    grid = []
    for sname, (s, se) in a2s_variants.items():
        for wname, w in windows.items():
            for wt in ("inverse-variance", "uniform"):
                try:
                    f = log_slope_B(tau, a2=a2, a2_err=a2_err, a2_steady=s, a2_steady_err=se, window=w, weights=wt)
                    b, e, n = f.B, f.B_err_independent, f.n_points
                except ValueError:
                    b = e = n = None
                grid.append(
                    {"a2_steady": sname, "a2_steady_value": s, "window": wname, "window_tau": list(w)}
                    | {"weights": wt, "B": _fin(b), "B_err_independent": _fin(e), "n_points": n}
                )
    return grid


def curvature(tau, a2, a2_err, a2s, a2s_err, window):
    """Weighted quadratic fit y = c0 + c1 tau + c2 tau^2 to the bias-corrected log of (2.8b), on the
    points and with the weights that the default log-slope's fitted line decides (inverse variance).
    Returns c2 and the local slope's change across the window, dB = -c2 (hi - lo) / 2 (B_eff = -(c1 + 2 c2
    tau)/4), with independent-points errors (None where fewer than 4 points survive)."""
    from granular_jax.log_slope import in_window, log_slope_B

    f = log_slope_B(tau, a2=a2, a2_err=a2_err, a2_steady=a2s, a2_steady_err=a2s_err, window=window)
    lo, hi = f.window
    mu = np.exp(f.intercept - 4 * f.B * tau)
    d = f.sign * (a2 - a2s)
    d0 = abs(d[0])
    d, e = d / d0, a2_err / d0
    var = e**2 + a2s_err**2 / d0**2
    keep = in_window(tau, lo, hi) & (mu > 3 * e) & (d > 0)
    if keep.sum() < 4:
        return None
    x, m = tau[keep], mu[keep]
    y = np.log(d[keep]) + var[keep] / (2 * m**2)
    w = (m / e[keep]) ** 2
    A = np.stack([np.ones_like(x), x, x**2], 1)
    cov = np.linalg.inv(A.T @ (A * w[:, None]))
    c = cov @ (A.T @ (w * y))
    c2, c2e = float(c[2]), float(math.sqrt(cov[2, 2]))
    return {"c2": c2, "c2_err": c2e, "dB_eff": -c2 * (hi - lo) / 2, "dB_eff_err": c2e * (hi - lo) / 2}


def local_slope_mean_curve(tau, a2, a2_err, a2s, a2s_err, width, tau_max, weights="inverse-variance"):
    """B_eff(tau) in sliding windows of `width` on a mean curve, independent-points errors; the cut and
    weights of every window from one line through all the data (as `local_slope_B` does)."""
    from granular_jax.log_slope import _slopes, in_window

    sign = 1 if a2[0] >= a2s else -1
    opts = dict(weights=weights, cut=3.0, bias_correction=True)
    s, sv = np.array([a2s]), np.array([a2s_err**2])
    mu = _slopes(tau, a2[None], a2_err[None], s, sv, sign, tau <= tau_max * (1 + 1e-12), **opts)[4]
    starts = tau[tau + width <= tau_max * (1 + 1e-12)]
    rows = []
    for a in starts:
        inw = in_window(tau, a, a + width)
        B, _, n, Be, _ = _slopes(tau, a2[None], a2_err[None], s, sv, sign, inw, **opts, mu=mu)
        rows.append((a + width / 2, _fin(B[0]), _fin(Be[0]), int(n[0]), int(inw.sum())))
    t, B, Be, n, nw = zip(*rows)
    return {
        "tau": list(t),
        "B_eff": list(B),
        "B_eff_err_independent": list(Be),
        "n_points": list(n),
        "n_window": list(nw),
    }


def three_windows(tau, a2, a2_err, a2s, a2s_err, weights):
    """The local slope on [0, 0.15], [0.15, 0.3], [0.3, 0.45] (the issue's), independent-points errors."""
    ls = local_slope_mean_curve(tau, a2, a2_err, a2s, a2s_err, 0.15, 0.45 + 1e-9, weights)
    out = {}
    for lo in (0.0, 0.15, 0.3):
        j = int(np.argmin(np.abs(np.asarray(ls["tau"]) - (lo + 0.075))))
        out[f"[{lo:g}, {lo + 0.15:g}]"] = {"B_eff": ls["B_eff"][j], "err_independent": ls["B_eff_err_independent"][j]}
    return out


def analyse_curve(label, tau, a2, a2_err, cal, alpha, particles, realisations, ode=None, R=None, seed=0):
    from granular_jax import theory
    from granular_jax.log_slope import local_slope_B, log_slope_B

    B0 = float(theory.B_explicit(alpha, 2))
    a2s, a2s_err = float(cal["a2_steady"]), float(cal["a2_steady_err"])
    kw = dict(a2_steady=a2s, a2_steady_err=a2s_err, alpha=alpha)
    if R is not None:
        ls = log_slope_B(tau, R, **kw, systematics=True, seed=seed)
        ls_th = log_slope_B(tau, R, a2_steady=float(theory.a2_steady(alpha, 2)), alpha=alpha, seed=seed)
    else:
        ls = log_slope_B(tau, a2=a2, a2_err=a2_err, **kw, systematics=True)
        ls_th = log_slope_B(tau, a2=a2, a2_err=a2_err, a2_steady=float(theory.a2_steady(alpha, 2)), alpha=alpha)
    win = ls.window
    # dB/da2_s x its error: in a saved run's bootstrap (a fresh a2_s per resample), not in a mean curve's
    # independent-points error, so a stored curve adds it (summary); shared by ensembles of one calibration
    Bp, Bm = (log_slope_B(tau, a2=a2, a2_err=a2_err, a2_steady=a2s + h, alpha=alpha).B for h in (a2s_err, -a2s_err))
    out = {
        "label": label,
        "alpha": alpha,
        "particles": particles,
        "realisations": realisations,
        "per_realisation": R is not None,
        "a2_steady_calibration": [a2s, a2s_err],
        "a2_steady_1_10": float(theory.a2_steady(alpha, 2)),
        "a2_late_mean_tau_1_1.5": float(np.mean(a2[tau >= 1.0])),
        "a2_late_err": float(np.sqrt(np.mean(a2_err[tau >= 1.0] ** 2) / (tau >= 1.0).sum())),
        "a2_ini": float(a2[0]),
        "ode": ode,
        "log_slope": ls.to_dict(),
        "log_slope_a2s_error_term": abs(Bp - Bm) / 2,
        "log_slope_1_10_a2s": {
            "B": ls_th.B,
            "B_err": ls_th.B_err,
            "B_err_independent": ls_th.B_err_independent,
            "error_method": ls_th.error_method,
            "intercept": ls_th.intercept,
        },
        "grid": systematics_grid(tau, a2, a2_err, a2s, a2s_err, alpha, B0),
        "curvature": {
            "calibration": curvature(tau, a2, a2_err, a2s, a2s_err, win),
            "(1.10)": curvature(tau, a2, a2_err, float(theory.a2_steady(alpha, 2)), 0.0, win),
        },
        "three_windows": {
            wt: three_windows(tau, a2, a2_err, a2s, a2s_err, wt) for wt in ("inverse-variance", "uniform")
        },
        "local_slope_mean_curve": local_slope_mean_curve(tau, a2, a2_err, a2s, a2s_err, 1 / (4 * B0), 0.75),
        "B_eqB": B0,
        "B_1_15": float(theory.B_gmt12(alpha, 2)),
        "B_paper_dsmc": PAPER_B_DSMC.get(alpha),
    }
    if ode is not None:  # the fitted ODE solution (1.17) itself, noiseless, through the same estimator
        from granular_jax.fit import model_a2

        B_ode = ode.get("B_calibrated_a2s") or ode["B_calibrated_a2s_mean_curve"]
        m = np.asarray(model_a2(np.array([B_ode, a2s]), tau, float(a2[0])))
        f = log_slope_B(tau, a2=m, a2_err=a2_err, a2_steady=a2s, alpha=alpha, bias_correction=False)
        out["ode_curve_through_log_slope"] = {
            "B_ode": B_ode,
            "log_slope_B": f.B,
            "curvature": curvature(tau, m, a2_err, a2s, 0.0, win),
        }
    if alpha == 0.3:  # Fig. 4's caption value taken literally as the subtracted a2_s
        try:
            f = log_slope_B(tau, a2=a2, a2_err=a2_err, a2_steady=FIG4_CAPTION_A2S, alpha=alpha)
            out["log_slope_caption_a2s"] = {"a2_steady": FIG4_CAPTION_A2S, "B": f.B, "n_points": f.n_points}
        except ValueError as e:
            out["log_slope_caption_a2s"] = {"a2_steady": FIG4_CAPTION_A2S, "error": str(e)}
    if R is not None:
        ls_loc = local_slope_B(tau, R, **kw, tau_max=0.75, seed=seed)
        out["local_slope"] = ls_loc.to_dict()
        # the curvature's bootstrap: the quadratic on each resample's mean curve
        from granular_jax.log_slope import resample_moments

        rng = np.random.default_rng(seed + 1)
        idx = rng.integers(0, R.shape[0], (200, R.shape[0]))
        mb, eb = resample_moments(R, idx)
        sb = a2s + a2s_err * rng.standard_normal(200)
        c2b = []
        for m, e, s in zip(mb, eb, sb):
            c = curvature(tau, m, e, s, a2s_err, win)
            if c is not None:
                c2b.append(c["c2"])
        c2b = np.asarray(c2b)
        cv = out["curvature"]["calibration"]
        cv["c2_err_bootstrap"] = float(c2b.std(ddof=1))
        cv["dB_eff_err_bootstrap"] = float(c2b.std(ddof=1) * (win[1] - win[0]) / 2)
        cv["bootstrap_resamples"] = len(c2b)
    return out


def _wmean(vals):
    v = [(b, e) for b, e in vals if b is not None and e]
    w = np.array([1 / e**2 for _, e in v])
    return float(np.sum(w * np.array([b for b, _ in v])) / w.sum()), float(1 / math.sqrt(w.sum()))


def summary(entries):
    """Table I's rows: per alpha, the stored N = 10^4 (alpha = 0, 0.3) or pooled (0.8) curve, with the saved
    runs of the same alpha and N combined in (independent ensembles). A stored curve's log-slope and
    curvature errors are its independent-points errors times the bootstrap/independent ratio that a saved
    run of the same alpha measured (alpha = 0 has no run: the ratio of alpha = 0.3 at N = 10^4 is used);
    the log-slope's error then gets the calibrated a2_s's term (dB/da2_s x its error) once, since the
    saved runs reuse the stored curve's calibration. (The ratio's bootstrap drew the run's own a2_s too, so
    the scaled stored error already holds a little of that term: an overcount of about 1% of the error,
    left in as the conservative side; a second review's estimate, not measured here.)"""
    runs = {e["alpha"]: e for e in entries if e["per_realisation"]}
    ratio = {
        a: {
            "log_slope": e["log_slope"]["B_err"] / e["log_slope"]["B_err_independent"],
            "log_slope_1_10": e["log_slope_1_10_a2s"]["B_err"] / e["log_slope_1_10_a2s"]["B_err_independent"],
            "curvature": e["curvature"]["calibration"]["c2_err_bootstrap"] / e["curvature"]["calibration"]["c2_err"],
            "from": e["label"],
        }
        for a, e in runs.items()
    }
    rows = []
    for a in (0.0, 0.3, 0.8):
        st = [e for e in entries if e["alpha"] == a and not e["per_realisation"]][0]  # the headline curve
        none = {"log_slope": 1.0, "log_slope_1_10": 1.0, "curvature": 1.0, "from": None}  # no run: unscaled
        r = ratio.get(a) or ratio.get(0.3) or none
        same = [e for e in entries if e["per_realisation"] and e["alpha"] == a and e["particles"] == st["particles"]]
        ls = st["log_slope"]
        # the curves' errors without the shared a2_s term (the runs reuse the stored curve's calibration),
        # combined by inverse variance, then that term added once
        a2s_term = st["log_slope_a2s_error_term"]
        ls_vals = [(ls["B"], ls["B_err_independent"] * r["log_slope"])] + [
            (e["log_slope"]["B"], math.sqrt(max(e["log_slope"]["B_err"] ** 2 - a2s_term**2, 0.0)) or None) for e in same
        ]
        th = st["log_slope_1_10_a2s"]
        th_vals = [(th["B"], th["B_err_independent"] * r["log_slope_1_10"])] + [
            (e["log_slope_1_10_a2s"]["B"], e["log_slope_1_10_a2s"]["B_err"]) for e in same
        ]
        cv = st["curvature"]["calibration"]
        cv_vals = [(cv["c2"], cv["c2_err"] * r["curvature"])] + [
            (e["curvature"]["calibration"]["c2"], e["curvature"]["calibration"]["c2_err_bootstrap"]) for e in same
        ]
        ode_vals = [(st["ode"]["B_calibrated_a2s"], st["ode"]["B_calibrated_a2s_err"])] + [
            (e["ode"]["B_calibrated_a2s"], e["ode"]["B_calibrated_a2s_err"]) for e in same
        ]
        free_vals = [(st["ode"]["B_free"], st["ode"]["B_free_err"])] + [
            (e["ode"]["B_free"], e["ode"]["B_free_err"]) for e in same
        ]
        c2, c2e = _wmean(cv_vals)
        win = ls["window"]
        rows.append(
            {
                "alpha": a,
                "curves": [st["label"]] + [e["label"] for e in same],
                "error_ratio_used": r,
                "ode_calibrated_a2s": _wmean(ode_vals),
                "ode_free_a2s": _wmean(free_vals),
                "log_slope_default": (lambda b, e: (b, math.sqrt(e**2 + a2s_term**2)))(*_wmean(ls_vals)),
                "log_slope_a2s_error_term": a2s_term,
                "log_slope_1_10_a2s": _wmean(th_vals),
                "window": win,
                "systematics_spread_headline_curve": {
                    k: st["log_slope"]["systematics"][k]["spread"] for k in ("a2_steady", "window", "weights")
                },
                "curvature_c2": [c2, c2e],
                "curvature_sigma": abs(c2) / c2e,
                "dB_eff_across_window": [-c2 * (win[1] - win[0]) / 2, c2e * (win[1] - win[0]) / 2],
                "B_paper_dsmc": PAPER_B_DSMC[a],
                "B_1_15": st["B_1_15"],
                "B_eqB": st["B_eqB"],
            }
        )
    return rows


def stored_ode(r):
    from granular_jax.fit import fit_B

    tau, a2, a2e = (np.asarray(r[k], float) for k in ("tau", "a2", "a2_err"))
    cal = r["calibration"]
    # the ODE fit on the mean curve (Jacobian errors, points taken as independent): a cross-check of the
    # stored bootstraps, and the only calibrated-a2_s ODE number of the N = 1024 rerun (none stored)
    fc = fit_B(tau, a2, a2e, alpha=r["alpha"], a2_steady=cal["a2_steady"], a2_steady_err=cal["a2_steady_err"])
    return {
        "B_calibrated_a2s_mean_curve": fc.B,
        "B_calibrated_a2s_mean_curve_err_jacobian": fc.B_err,
        "B_calibrated_a2s": r.get("B_fit_calibrated_a2s"),
        "B_calibrated_a2s_err": r.get("B_fit_calibrated_a2s_err"),
        "B_free": r.get("B_fit"),
        "B_free_err": r.get("B_fit_err"),
        "a2_steady_fit": r.get("a2_steady_fit"),
        "a2_steady_fit_err": r.get("a2_steady_fit_err"),
        "window": r.get("window"),
        "error_method": r.get("B_fit_method"),
        "B_exponential": r.get("B_exponential"),
        # the old "paper's route" column: fit_exponential against (1.10)'s a2_s on the default window
        "B_fit_exponential_1_10_a2s": r.get("B_log_slope_theory_a2s"),
        "B_fit_exponential_1_10_a2s_err": r.get("B_log_slope_theory_a2s_err"),
        "source": "stored (reproduce_dsmc.py)",
    }


def saved_curve(path):
    """A saved run's kurtosis decay: (decay, per-realisation a2 (M, n), mean curve, its SE, seed, label)."""
    from granular_jax.dsmc.io import kurtosis_decay

    d = kurtosis_decay(path)
    R = d.a2
    a2, a2e = R.mean(0), R.std(0, ddof=1) / math.sqrt(R.shape[0])
    seed = d.seeds[0]
    return d, R, a2, a2e, seed, f"saved run, N = {d.particles} x {R.shape[0]}, seed {seed}"


def run_ode(path, seed):
    from granular_jax.fit import fit_B_saved_run

    cal = fit_B_saved_run(path, a2_steady="calibration", seed=seed)
    free = fit_B_saved_run(path, seed=seed)
    return {
        "B_calibrated_a2s": cal.B,
        "B_calibrated_a2s_err": cal.B_err,
        "B_free": free.B,
        "B_free_err": free.B_err,
        "a2_steady_fit": free.a2_steady_fit,
        "a2_steady_fit_err": free.a2_steady_fit_err,
        "window": list(cal.window),
        "error_method": cal.error_method,
        "B_exponential": free.B_exponential,
        "source": "fit_B_saved_run on the saved run",
    }


def figure(entries, table, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    alphas = [a for a in (0.3, 0.0, 0.8) if any(e["alpha"] == a for e in entries)]
    fig, axes = plt.subplots(len(alphas), 2, figsize=(11, 3.6 * len(alphas)), squeeze=False)
    for row, a in zip(axes, alphas):
        es = [e for e in entries if e["alpha"] == a]
        # the curve drawn: a saved run (bootstrap band) where it is at least as large as the stored curve,
        # else the stored one, its independent-points band scaled by a run's bootstrap/independent ratio
        run = next((x for x in es if x["per_realisation"]), None)
        size = lambda x: x["particles"] * x["realisations"]  # noqa: E731
        e = run if run is not None and size(run) >= size(es[0]) else es[0]
        ratio = next(r for r in table if r["alpha"] == a)["error_ratio_used"]
        tau, a2, a2e = (np.asarray(e["_curve"][k]) for k in ("tau", "a2", "a2_err"))
        ax = row[0]
        ls = e["log_slope"]
        for s, lab, col in (
            (ls["a2_steady"], "a2_s: calibration", "C0"),
            (e["a2_steady_1_10"], "a2_s: (1.10)", "C3"),
        ):
            sg = 1 if a2[0] >= s else -1
            d = sg * (a2 - s)
            ok = d > 3 * a2e
            ax.errorbar(tau[ok], d[ok], a2e[ok], fmt="o", ms=3, color=col, label=f"{lab} = {s:.5f}")
        tt = np.linspace(0, ls["window"][1], 50)
        d0 = abs(a2[0] - ls["a2_steady"])
        ax.plot(tt, d0 * np.exp(ls["intercept"] - 4 * ls["B"] * tt), "k-", lw=1, label=f"log-slope B = {ls['B']:.3f}")
        th = e["log_slope_1_10_a2s"]
        d0 = abs(a2[0] - e["a2_steady_1_10"])
        ax.plot(tt, d0 * np.exp(th["intercept"] - 4 * th["B"] * tt), "C3--", lw=1, label=f"log-slope B = {th['B']:.3f}")
        ax.axvspan(*ls["window"], color="0.9", zorder=0)
        ax.set_yscale("log")
        ax.set_xlim(0, 0.8)
        ax.set_xlabel("tau")
        ax.set_ylabel("|a2 - a2_s|")
        ax.set_title(f"Fig. 4 inset, alpha = {a}: {e['label']}")
        ax.legend(fontsize=7)
        ax = row[1]
        if "local_slope" in e:
            lsl = e["local_slope"]
            t, B = np.asarray(lsl["tau"], float), np.asarray(lsl["B_eff"], float)
            lo, hi = np.asarray(lsl["band_lo"], float), np.asarray(lsl["band_hi"], float)
            band = "bootstrap 16-84%"
        else:
            lsl = e["local_slope_mean_curve"]
            t, B = np.asarray(lsl["tau"], float), np.asarray(lsl["B_eff"], float)
            err = np.asarray(lsl["B_eff_err_independent"], float) * ratio["log_slope"]
            lo, hi = B - err, B + err
            band = f"+-1 sigma: independent points x {ratio['log_slope']:.2f} (a run's bootstrap/independent)"
        thin = np.asarray(lsl["n_points"]) < np.asarray(lsl["n_window"])
        ax.fill_between(t, lo, hi, color="C0", alpha=0.3, label=band)
        ax.plot(t, B, "C0-", label=f"B_eff(tau), width {1 / (4 * e['B_eqB']):.3f}")
        ax.plot(t[thin], B[thin], "C0x", label="window thinned by the cut (biased low)")
        ode = e["ode"]
        b_ode = ode.get("B_calibrated_a2s") or ode["B_calibrated_a2s_mean_curve"]
        ax.axhline(b_ode, color="C2", ls="--", label=f"ODE fit (calibrated a2_s) {b_ode:.3f}")
        ax.axhline(ls["B"], color="k", ls="-", lw=0.8, label=f"log-slope {ls['B']:.3f}")
        ax.axhline(e["B_eqB"], color="C1", ls=":", label=f"(eq:B) {e['B_eqB']:.3f}")
        if e["B_paper_dsmc"]:
            ax.axhline(e["B_paper_dsmc"], color="C3", ls="-.", label=f"paper DSMC {e['B_paper_dsmc']}")
        ax.set_ylim(e["B_eqB"] - 0.5, e["B_eqB"] + 0.9)
        ax.set_xlabel("tau (window centre)")
        ax.set_ylabel("B_eff")
        ax.set_title(f"local slope, a2_s from the calibration, alpha = {a}")
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", nargs="*", default=[], help="saved runs (per-realisation curves) to add")
    ap.add_argument("--make-run", nargs=5, metavar=("ALPHA", "N", "M", "SEED", "OUT"))
    ap.add_argument("--out", default=os.path.join(RES, "table1_estimators.json"))
    ap.add_argument("--figure", default=os.path.join(RES, "fig4_inset_local_slope.png"))
    args = ap.parse_args(argv)
    if args.make_run:
        a, n, m, s, out = args.make_run
        make_run(float(a), int(n), int(m), int(s), out)
        return
    t0 = time.perf_counter()
    entries = []
    for label, r in stored_curves():
        tau, a2, a2e = (np.asarray(r[k], float) for k in ("tau", "a2", "a2_err"))
        e = analyse_curve(
            label, tau, a2, a2e, r["calibration"], r["alpha"], r["particles"], r["realisations"], ode=stored_ode(r)
        )
        e["_curve"] = {"tau": tau.tolist(), "a2": a2.tolist(), "a2_err": a2e.tolist()}
        entries.append(e)
    for path in args.runs:
        d, R, a2, a2e, seed, label = saved_curve(path)
        e = analyse_curve(
            label,
            d.tau,
            a2,
            a2e,
            d.calibration,
            d.alpha,
            d.particles,
            R.shape[0],
            ode=run_ode(path, seed),
            R=R,
            seed=seed,
        )
        e["_curve"] = {"tau": d.tau.tolist(), "a2": a2.tolist(), "a2_err": a2e.tolist()}
        e["run_file"] = os.path.basename(path)
        e["run_wall_s"] = (d.headers[0].get("result") or {}).get("wall_s")
        # a stored curve of the same alpha, N and size: the same ensemble (it is not: the engine changed)?
        for _, r in stored_curves():
            if r["alpha"] == d.alpha and r["particles"] == d.particles and r["realisations"] == R.shape[0]:
                e["max_abs_diff_from_stored_mean_a2"] = float(np.max(np.abs(a2 - np.asarray(r["a2"]))))
        entries.append(e)
    table = summary(entries)
    figure(entries, table, args.figure)
    from granular_jax.result import to_json_value

    for e in entries:
        e.pop("_curve")
    doc = {
        "script": "scripts/table1_estimators.py",
        "argv": sys.argv[1:],
        "wall_s": time.perf_counter() - t0,
        "notes": (
            "log_slope: log_slope.log_slope_B at its defaults (a2_s from the calibration); B_err is a "
            "bootstrap over realisations for saved runs, the independent-points error for stored mean "
            "curves (no per-realisation data); grid: every a2_s x window x weights variant with "
            "independent-points errors; curvature: weighted quadratic on the default window."
        ),
        "table1": table,
        "entries": entries,
    }
    with open(args.out, "w") as f:
        json.dump(to_json_value(doc), f, indent=1)
    print(f"wrote {args.out} and {args.figure} in {doc['wall_s']:.0f} s")


if __name__ == "__main__":
    main()
