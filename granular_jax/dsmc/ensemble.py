"""Ensemble statistics of a Kovacs run from per-realisation arrays.

beta - 1 (1.12) with jackknife errors, a2 and a3 (`observables`, a3-def) and their errors, A2_ini = a2(t_w)/a2_s
(bias-corrected, see ../shared/NOTES.md and `observables`), and the hump's
extremum (fit with bootstrap errors, `extremum`). The calibrated c shifts every
beta - 1 by c_err/(2c): that error is added in quadrature here.

Used for a fresh run (`run.kovacs_result`) and for several saved runs of one
experiment pooled into one ensemble (`pooled_statistics`).
"""

from __future__ import annotations

import math

import numpy as np

from . import observables as obs
from .energy_balance import controlled_temperatures, kick_start_mean
from .extremum import bootstrap_extremum, fit_extremum_status

__all__ = ["kovacs_statistics", "pooled_statistics"]

_NO_EXTREMUM = {
    "tau": None,
    "beta_minus_1": None,
    "beta_minus_1_err": None,
    "tau_err": None,
    "beta_minus_1_err_stat": None,
}


def kovacs_statistics(tau, T, a2, T_s, cal, *, dim, particles, a2_w=None, n_boot=100, a3=None):
    """Means and errors of one ensemble. tau (K,), T and a2 (R, K), T_s of the final drive,
    cal {c, c_err, a2_steady, a2_steady_err} or None, a2_w (R,) per-realisation a2 at t_w
    (default: the first output), a3 (R, K) or None (a saved run without it: "a3", "a3_err" None)."""
    d, N = dim, particles
    K = np.size(tau)
    c_rel = 0.0 if cal is None else cal["c_err"] / cal["c"] / 2
    if K:
        b, b_err = obs.jackknife_beta(T, T_s)
        b_err = np.sqrt(b_err**2 + c_rel**2)
        a2m, a2e = obs.mean_err(a2)
        Tm, Te = obs.mean_err(T)
    else:
        b = b_err = a2m = a2e = Tm = Te = np.zeros(0)
    a3m = a3e = None
    if a3 is not None:
        a3m, a3e = obs.mean_err(a3) if K else (np.zeros(0), np.zeros(0))
    if a2_w is None and K:
        a2_w = np.asarray(a2)[:, 0]
    a2_ini, a2_ini_e = obs.mean_err(a2_w) if a2_w is not None else (None, None)
    A2_ini = A2_ini_err = A2_ini_raw = None
    if cal is not None and a2_ini is not None and cal["a2_steady"] != 0:
        # Ratio of bias-corrected a2 (the O(1/N) estimator bias, -(2 + (d+12) a2)/(dN), does not cancel
        # in a ratio that differs from 1); the raw ratio is kept as A2_ini_raw.
        a2s, a2s_e = cal["a2_steady"], cal["a2_steady_err"]
        A2_ini_raw = float(a2_ini / a2s)
        g = 1.0 / (1 - (d + 12) / (d * N))  # d(corrected)/d(raw)
        num, den = float(obs.bias_corrected_a2(a2_ini, d, N)), float(obs.bias_corrected_a2(a2s, d, N))
        if den != 0:
            A2_ini = num / den
            A2_ini_err = float(
                abs(A2_ini) * math.hypot(g * a2_ini_e / num if num and np.isfinite(a2_ini_e) else 0, g * a2s_e / den)
            )
    if K >= 4 and T_s > 0:
        status = fit_extremum_status(tau, np.sqrt(T_s / np.mean(T, axis=0)) - 1, b_err)[2]
        if status == "ok":
            s_star, y_star, s_err, y_err = bootstrap_extremum(tau, T, T_s, n_boot=n_boot, err=b_err)
            y_tot = math.hypot(y_err, c_rel) if math.isfinite(y_err) else y_err
            extremum = {
                "tau": s_star,
                "beta_minus_1": y_star,
                "beta_minus_1_err": y_tot,
                "tau_err": s_err,
                "beta_minus_1_err_stat": y_err,
                "fit_status": "ok",
            }
        else:  # the fit hit its k2 -> 3 bound or put tau* outside the output grid: no extremum reported
            extremum = dict(_NO_EXTREMUM, fit_status=status)
    else:
        extremum = dict(_NO_EXTREMUM, fit_status="too few outputs" if T_s > 0 else "no drive")
    return {
        "beta_minus_1": b,
        "beta_minus_1_err": b_err,
        "a2": a2m,
        "a2_err": a2e,
        "a3": a3m,
        "a3_err": a3e,
        "T": Tm,
        "T_err": Te,
        "a2_ini": a2_ini,
        "a2_ini_err": a2_ini_e,
        "A2_ini": A2_ini,
        "A2_ini_err": A2_ini_err,
        "A2_ini_raw": A2_ini_raw,
        "extremum": extremum,
    }


def pooled_final_stage(paths, *, control_variates=True, start_control=True):
    """The final stage of several saved runs of one experiment as one ensemble: (tau (K,), T (R, K) -- with the
    stage's control variates (`energy_balance.controlled_temperatures`) where every run saved them and
    `control_variates`, T(t_w) - F among them after an R = inf kick unless `start_control` is False --, its
    stage record (T, gs2, gq, T_start, t, xi2), arrays, headers, stage index k)."""
    from .. import theory
    from .io import load_runs_pooled

    headers, arrays, k = load_runs_pooled(paths)
    h = headers[0]
    st = h["settings"]
    T_s = h["stages"][k]["T_s"]
    t = arrays[f"stage{k}_t"]
    if np.ndim(t) != 1:
        raise ValueError("pooling runs on a grid in collisions per particle is not supported: use time grids")
    tau = theory.tau_of_t(t, T_s, st["alpha"], st["dim"])
    xi2 = [hh["stages"][k].get("xi2") for hh in headers]
    rec = {n: arrays.get(f"stage{k}_{n}") for n in ("T", "gs2", "gq", "T_start")}
    rec.update(t=t, xi2=xi2[0] if all(x is not None and x == xi2[0] for x in xi2) else None)
    cv = None
    if control_variates:
        m0 = kick_start_mean(h.get("programme") or {}) if start_control else None
        cv = controlled_temperatures(rec, st["alpha"], st["dim"], st["particles"], T_start_mean=m0)
    return tau, (rec["T"] if cv is None else cv[0]), rec, arrays, headers, k


def pooled_statistics(paths, *, n_boot=100, control_variates=True, start_control=True):
    """`kovacs_statistics` of several saved runs of one experiment (different seeds) as one ensemble, with the
    final stage's control variates (`energy_balance.controlled_temperatures`) where every run saved them
    (`start_control`: T(t_w) - F among them after an R = inf kick, also for a run saved before 2026-12-17,
    whose own header result did not use it).

    Returns (tau, statistics, headers); the final stage must be on a time grid (tau (K,))."""
    tau, T, _, arrays, headers, k = pooled_final_stage(
        paths, control_variates=control_variates, start_control=start_control
    )
    h = headers[0]
    st = h["settings"]
    stats = kovacs_statistics(
        tau,
        T,
        arrays[f"stage{k}_a2"],
        h["stages"][k]["T_s"],
        h.get("calibration"),
        dim=st["dim"],
        particles=st["particles"],
        n_boot=n_boot,
        a3=arrays.get(f"stage{k}_a3"),
    )
    return tau, stats, headers
