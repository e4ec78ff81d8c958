"""The curvature of ln(a2 - a2_s) on the larger N = 10^4 ensembles of issue 12, item 3 (item 2's pending row).

Same estimator as `scripts/table1_estimators.py` (its `analyse_curve`): a weighted quadratic
y = c0 + c1 tau + c2 tau^2 through the default log-slope's points, weights and bias-corrected log of (2.8b)
(a2_s from the run's calibration, inverse-variance weights, window [0, 3/(4B)] with B of (eq:B), points
above 3 SE), so that B_eff = -(c1 + 2 c2 tau)/4 changes by -c2 (hi - lo)/2 across the window; beside it the
same quadratic through the fitted ODE solution (1.17) (noiseless), i.e. the curvature the Sonine coupling
gives by itself.

Errors: for a saved run (`--runs`, per-realisation curves) the bootstrap over realisations (200
resamples, the calibration's a2_s error included); for a stored mean curve (the results JSON that
`scripts/reproduce_dsmc.py` writes; the run files of alpha = 0 and 0.3 were not kept) the
independent-points error times the bootstrap / independent ratio that the saved N = 10^4 run at
alpha = 0.3 measured (docs/results/table1_estimators.json; alpha = 0 uses it too, as table1_estimators does).

    python scripts/curvature_n10000.py                          # the stored alpha = 0 and 0.3 curves
    python scripts/curvature_n10000.py --runs RUN_alpha0.8.npz  # and a saved run
    python scripts/curvature_n10000.py --stored --runs RUN.npz --add  # a saved run's row added to the file's
"""

from __future__ import annotations

import argparse
import json
import os
import sys

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RES = os.path.join(ROOT, "docs", "results")
sys.path.insert(0, os.path.join(ROOT, "scripts"))


def bootstrap_ratio():
    """c2's bootstrap / independent-points error ratio of the saved N = 10^4 run at alpha = 0.3."""
    doc = json.load(open(os.path.join(RES, "table1_estimators.json")))
    for e in doc["entries"]:
        cv = e["curvature"]["calibration"]
        if e["per_realisation"] and e["alpha"] == 0.3 and e["particles"] == 10000 and cv.get("c2_err_bootstrap"):
            return cv["c2_err_bootstrap"] / cv["c2_err"], e["label"]
    raise SystemExit("docs/results/table1_estimators.json has no saved N = 10^4 run at alpha = 0.3")


def row(e, err_key, scale=1.0):
    cv = e["curvature"]["calibration"]
    c2, c2e = cv["c2"], cv[err_key] * scale
    lo, hi = e["log_slope"]["window"]
    ode = e.get("ode_curve_through_log_slope") or {}
    ode_c2 = (ode.get("curvature") or {}).get("c2")
    out = {
        "label": e["label"],
        "alpha": e["alpha"],
        "particles": e["particles"],
        "realisations": e["realisations"],
        "window": [lo, hi],
        "n_points": e["log_slope"]["n_points"],
        "c2": c2,
        "c2_err": c2e,
        "c2_sigma": abs(c2) / c2e,
        "dB_eff_across_window": -c2 * (hi - lo) / 2,
        "dB_eff_err": c2e * (hi - lo) / 2,
        "error": "bootstrap over realisations"
        if err_key == "c2_err_bootstrap"
        else f"independent points x {scale:.2f}",
        "c2_of_fitted_ode_curve": ode_c2,
        "B_ode_used": ode.get("B_ode"),
        "log_slope_B": e["log_slope"]["B"],
        "log_slope_B_err": e["log_slope"]["B_err"],
    }
    if ode_c2 is not None:  # beyond what (1.17) bends by itself
        out["c2_beyond_ode"] = c2 - ode_c2
        out["c2_beyond_ode_sigma"] = abs(c2 - ode_c2) / c2e
    return out


def earlier_n10000(ratio):
    """The 1638-realisation N = 10^4 ensembles of docs/results/table1_estimators.json as (alpha, label, c2,
    c2_err, c2 of the fitted ODE curve): bootstrap errors for a saved run, the scaled independent-points
    error for a stored curve (as docs/results.md's curvature table)."""
    doc = json.load(open(os.path.join(RES, "table1_estimators.json")))
    out = []
    for e in doc["entries"]:
        if e["particles"] != 10000:
            continue
        cv = e["curvature"]["calibration"]
        err = cv["c2_err_bootstrap"] if e["per_realisation"] else cv["c2_err"] * ratio
        ode = ((e.get("ode_curve_through_log_slope") or {}).get("curvature") or {}).get("c2")
        out.append((e["alpha"], e["label"] + " (table1_estimators.json)", cv["c2"], err, ode))
    return out


def combinations(rows, earlier):
    """Per alpha, the inverse-variance mean of c2 over every N = 10^4 ensemble (this file's rows and the
    earlier ones; independent realisations, docs/results.md), and of c2 beyond each one's fitted ODE curve."""
    one = {}  # a run given both as its stored mean curve and as its saved file counts once, by its bootstrap
    for r in rows:
        k = (r["alpha"], r["particles"], r["realisations"])
        if k not in one or r["error"].startswith("bootstrap"):
            one[k] = r
    members = [(r["alpha"], r["label"], r["c2"], r["c2_err"], r["c2_of_fitted_ode_curve"]) for r in one.values()]
    members += earlier
    out = []
    for alpha in sorted({m[0] for m in members}):
        ms = [m for m in members if m[0] == alpha]
        w = np.array([1 / m[3] ** 2 for m in ms])
        c2 = float(np.sum(w * [m[2] for m in ms]) / w.sum())
        err = float(1 / np.sqrt(w.sum()))
        comb = {"alpha": alpha, "members": [m[1] for m in ms], "c2": c2, "c2_err": err, "c2_sigma": abs(c2) / err}
        if all(m[4] is not None for m in ms):
            beyond = float(np.sum(w * [m[2] - m[4] for m in ms]) / w.sum())
            comb |= {"c2_beyond_ode": beyond, "c2_beyond_ode_sigma": abs(beyond) / err}
        out.append(comb)
    return out


def main(argv=None):
    from table1_estimators import analyse_curve, run_ode, saved_curve

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", nargs="*", default=[], help="saved N = 10^4 runs (per-realisation curves)")
    ap.add_argument(
        "--stored",
        nargs="*",
        default=[os.path.join(RES, "n10000_issue12", f"results_alpha{a}.json") for a in ("0.0", "0.3")],
    )
    ap.add_argument("--out", default=os.path.join(RES, "n10000_issue12", "curvature.json"))
    ap.add_argument(
        "--add",
        action="store_true",
        help="keep the rows already in --out (a row of the same label is replaced): a run measured later",
    )
    args = ap.parse_args(argv)
    ratio, ratio_from = bootstrap_ratio()
    rows = []
    for path in args.stored:
        for r in json.load(open(path))["results"]:
            tau, a2, a2e = (np.asarray(r[k], float) for k in ("tau", "a2", "a2_err"))
            ode = {"B_calibrated_a2s": r["B_fit_calibrated_a2s"]}
            label = f"stored mean curve, N = {r['particles']} x {r['realisations']} ({os.path.relpath(path, ROOT)})"
            e = analyse_curve(
                label, tau, a2, a2e, r["calibration"], r["alpha"], r["particles"], r["realisations"], ode=ode
            )
            rows.append(row(e, "c2_err", ratio))
    for path in args.runs:
        d, R, a2, a2e, seed, label = saved_curve(path)
        label = f"{label} ({os.path.basename(path)})"
        ode = run_ode(path, seed)
        e = analyse_curve(
            label, d.tau, a2, a2e, d.calibration, d.alpha, d.particles, R.shape[0], ode=ode, R=R, seed=seed
        )
        rows.append(row(e, "c2_err_bootstrap") | {"ode_fit": ode})
    argv_now = sys.argv[1:] if argv is None else list(argv)
    for r in rows:
        r["argv"] = argv_now
    if args.add and os.path.exists(args.out):
        new = {r["label"] for r in rows}
        old = json.load(open(args.out))
        for r in old["rows"]:
            r.setdefault("argv", old.get("argv"))  # rows written before --add carry their file's argv
        rows = [r for r in old["rows"] if r["label"] not in new] + rows
    doc = {
        "script": "scripts/curvature_n10000.py",
        "argv": argv_now,
        "error_ratio": ratio,
        "error_ratio_from": ratio_from,
        "rows": rows,
        "combined_n10000": combinations([r for r in rows if r["particles"] == 10000], earlier_n10000(ratio)),
    }
    from granular_jax.result import to_json_value

    with open(args.out, "w") as f:
        json.dump(to_json_value(doc), f, indent=1)
    print(
        "| alpha | ensemble | window | c2 | sigma | rise of B_eff across the window "
        "| c2 of the fitted ODE curve | c2 beyond it |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        beyond = f"{r['c2_beyond_ode']:+.2f} ({r['c2_beyond_ode_sigma']:.1f} sigma)" if "c2_beyond_ode" in r else ""
        ode_c2 = f"{r['c2_of_fitted_ode_curve']:+.2f}" if r["c2_of_fitted_ode_curve"] is not None else ""
        print(
            f"| {r['alpha']:g} | {r['particles']} x {r['realisations']} ({r['error']}) | [0, {r['window'][1]:.3f}] | "
            f"{r['c2']:+.2f} ± {r['c2_err']:.2f} | {r['c2_sigma']:.1f} | "
            f"{r['dB_eff_across_window']:+.3f} ± {r['dB_eff_err']:.3f} | "
            f"{ode_c2} | {beyond} |"
        )
    for c in doc["combined_n10000"]:
        beyond = ""
        if "c2_beyond_ode" in c:
            beyond = f", beyond the ODE curves {c['c2_beyond_ode']:+.2f} ({c['c2_beyond_ode_sigma']:.1f} sigma)"
        print(
            f"alpha = {c['alpha']:g}, {len(c['members'])} N = 10^4 ensembles: "
            f"c2 = {c['c2']:+.2f} ± {c['c2_err']:.2f} ({c['c2_sigma']:.1f} sigma){beyond}"
        )
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
