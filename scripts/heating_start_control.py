"""The R = infinity heating hump with the kick's spread of T(t_w) as one more control variate (Table II's
heating cells; docs/results.md).

Under the heating programme every realisation gets the same Gaussian kick at t_w (`GaussianKick`, variance
F - T_s(xi0) with T_s(xi0) the calibrated steady temperature), so T(t_w) = F only on average: the ensemble's
own T(t_w) fluctuates, and that fluctuation shifts the whole early curve of beta - 1 (docs/results.md, the
offset at tau = 0). The engine's control variates (`energy_balance.controlled_temperatures`: the heating's
and the collisions' noises after t_w) do not see it. Here T(t_w) - F, whose mean is zero (to the
calibration's precision, an error beta - 1 already carries as c_err/(2c)), is regressed out of each
output's controlled T across realisations (b_k fitted per output, so the decay of the offset's effect is
measured, not assumed); the noises after t_w are independent of T(t_w), so the two regressions separate.
Since 2026-12-17 the package does this by default (`energy_balance.kick_start_mean`, every control regressed
jointly per output); this script keeps the two steps apart and reports the package's curve beside them.
beta - 1 and its fitted extremum (bootstrap over realisations) are then computed as `run_programme` does
(`ensemble.kovacs_statistics`), beside the run's own.

    python scripts/heating_start_control.py RUN.npz [--out FILE.json]
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np


def analyse(path, n_boot=200):
    from granular_jax.dsmc.energy_balance import controlled_mean, controlled_temperatures, kick_start_mean
    from granular_jax.dsmc.ensemble import kovacs_statistics, pooled_final_stage

    # T with the noises' control variates only (the package's default adds the start's too, jointly: beside,
    # from the same record rather than a second read of the run file)
    tau, Z, rec, arrays, headers, k = pooled_final_stage([path], start_control=False)
    h = headers[0]
    st = h["settings"]
    m0 = kick_start_mean(h["programme"])
    cv = controlled_temperatures(rec, st["alpha"], st["dim"], st["particles"], T_start_mean=m0)
    Zp = rec["T"] if cv is None else cv[0]
    T_s = h["stages"][k]["T_s"]  # the final drive's steady T: the kick's target F
    if rec["T_start"] is None:
        raise SystemExit(f"{path}: no per-realisation T_start (a run saved before control variates)")
    Z = np.asarray(Z, float)
    x0 = np.asarray(rec["T_start"], float) - T_s  # T(t_w) - F: mean zero by the kick's construction
    Z2, b, left = Z.copy(), np.zeros(Z.shape[1]), np.ones(Z.shape[1])
    for j in range(Z.shape[1]):
        _, _, bj, left[j] = controlled_mean(Z[:, j], x0[:, None])
        b[j] = bj[0]
        Z2[:, j] = Z[:, j] - b[j] * x0
    kw = dict(dim=st["dim"], particles=st["particles"], n_boot=n_boot)
    a2 = arrays[f"stage{k}_a2"]
    cal = h.get("calibration")
    plain, with_start, package = (kovacs_statistics(tau, X, a2, T_s, cal, **kw) for X in (Z, Z2, Zp))
    return {
        "run": path,
        "alpha": st["alpha"],
        "particles": st["particles"],
        "realisations": int(Z.shape[0]),
        "F": T_s,
        "T_start_mean_minus_F": float(x0.mean()),
        "T_start_sd": float(x0.std(ddof=1)),
        "tau": tau.tolist(),
        "b": b.tolist(),
        "variance_left": left.tolist(),
        "beta_minus_1": plain["beta_minus_1"].tolist(),
        "beta_minus_1_err": plain["beta_minus_1_err"].tolist(),
        "extremum": plain["extremum"],
        "beta_minus_1_start_controlled": with_start["beta_minus_1"].tolist(),
        "beta_minus_1_err_start_controlled": with_start["beta_minus_1_err"].tolist(),
        "extremum_start_controlled": with_start["extremum"],
        # the package's default since 2026-12-17 (every control regressed jointly per output)
        "beta_minus_1_package": package["beta_minus_1"].tolist(),
        "beta_minus_1_err_package": package["beta_minus_1_err"].tolist(),
        "extremum_package": package["extremum"],
    }


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", help="a saved heating run (granular-jax kovacs --protocol heating ... --out RUN.npz)")
    ap.add_argument("--out", help="JSON file for the numbers")
    ap.add_argument("--bootstrap", type=int, default=200)
    args = ap.parse_args(argv)
    r = analyse(args.run, n_boot=args.bootstrap)
    from granular_jax.result import to_json_value

    if args.out:
        with open(args.out, "w") as f:
            json.dump(to_json_value(r), f, indent=1)
    e0, e1 = r["extremum"], r["extremum_start_controlled"]
    print(f"{r['realisations']} realisations, N = {r['particles']}, alpha = {r['alpha']}, F = {r['F']:g}")
    print(f"T(t_w) - F: mean {r['T_start_mean_minus_F']:+.3e}, spread {r['T_start_sd']:.3e} per realisation")
    print("| tau | beta - 1 (run's controls) | with T(t_w) as a control | b | variance left |")
    print("|---|---|---|---|---|")
    for j in range(0, len(r["tau"]), max(1, len(r["tau"]) // 10)):
        print(
            f"| {r['tau'][j]:.3f} | {r['beta_minus_1'][j]:+.3e} ± {r['beta_minus_1_err'][j]:.1e} | "
            f"{r['beta_minus_1_start_controlled'][j]:+.3e} ± {r['beta_minus_1_err_start_controlled'][j]:.1e} | "
            f"{r['b'][j]:.3f} | {r['variance_left'][j]:.3f} |"
        )
    for name, e in (("run's controls", e0), ("with T(t_w)", e1)):
        if e.get("fit_status") == "ok":
            print(
                f"extremum ({name}): {e['beta_minus_1']:+.3e} ± {e['beta_minus_1_err']:.2e} at tau = "
                f"{e['tau']:.3f} ± {e['tau_err']:.3f}: {abs(e['beta_minus_1']) / e['beta_minus_1_err']:.1f} sigma"
            )
        else:
            print(f"extremum ({name}): none ({e.get('fit_status')})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
