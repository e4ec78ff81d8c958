"""B from the relaxation of a2 out of a prepared state, a cross-check of the Kovacs route (docs/results.md).

The Kovacs route fits a2(tau) after t_w, where a2(t_w) - a2_s = a2_HCS - a2_s is small at alpha = 0.8
(about -0.011), so B needs ~100x the data of alpha = 0.3 for the same error. B is the linear
relaxation rate of a2 near the steady state (1.17) whatever the initial deviation, so here each
realisation starts from the first-Sonine distribution (exact rejection sampling) with a2 = a2_0 at
T = T_s (rescaled to exactly T_s), under the drive xi with T_s(xi) = 1 (calibrated), and
the decay of a2 is fitted by `fit_B` (B and a2_s free, bootstrap over realisations). Two starts of
different size test linearity (a B that depends on a2_0 - a2_s would show non-linear or higher-
Sonine effects); the same start at alpha = 0.3 checks against the Kovacs route's B there.

    python scripts/measure_B.py --alpha 0.8 --a2-start 0.09 0.04 --particles 1024 --realisations 16384
    python scripts/measure_B.py --quick            # seconds: tiny sizes, for the tests
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np

from granular_jax import theory
from granular_jax.dsmc import run_programme
from granular_jax.fit import decay_from_saved_run, fit_B
from granular_jax.programme import Drive, Duration, Programme, RescaleTo, SonineState, Stage
from granular_jax.result import to_json_value

WINDOWS = ((0.0, 0.3), (0.0, 0.6), (0.05, 0.6), (0.0, 1.0))


def programme(a2_0, tau_max, n_out):
    start = Stage(Drive(1.0), Duration(t=0.0), action=RescaleTo(T=1.0), name="start")
    decay = Stage(Drive(1.0), Duration(tau=tau_max), outputs=tuple(np.linspace(0, tau_max, n_out)), name="decay")
    return Programme(SonineState(T=1.0, a2=a2_0), (start, decay), {"purpose": "B from a prepared a2"})


def measure(alpha, a2_0, *, dim, particles, realisations, seed, tau_max, n_out, outdir, cal_kw, progress, quick=False):
    t0 = time.perf_counter()
    path = Path(outdir) / f"B_start_alpha{alpha}_a2{a2_0}.npz"
    res = run_programme(
        programme(a2_0, tau_max, n_out),
        alpha=alpha,
        dim=dim,
        particles=particles,
        realisations=realisations,
        key_seed=seed,
        out=path,
        progress=progress,
        **cal_kw,
    )
    wall = time.perf_counter() - t0
    tau, a2, header = decay_from_saved_run(path)
    fits = {}
    for w in (None,) + (() if quick else WINDOWS):
        try:
            f = fit_B(tau, per_realisation=a2, alpha=alpha, dim=dim, window=w)
            fits["default" if w is None else f"{w[0]}-{w[1]}"] = {
                "B": f.B,
                "B_err": f.B_err,
                "a2_steady_fit": f.a2_steady_fit,
                "a2_steady_fit_err": f.a2_steady_fit_err,
                "chi2_dof": f.chi2_dof,
                "window": list(f.window),
                "B_exponential": f.B_exponential,
            }
        except ValueError as e:
            fits["default" if w is None else f"{w[0]}-{w[1]}"] = {"error": str(e)}
    cal = header["calibration"]
    return {
        "alpha": alpha,
        "dim": dim,
        "a2_start": a2_0,
        "a2_start_measured": float(a2[:, 0].mean()),
        "delta_start": float(a2[:, 0].mean() - cal["a2_steady"]),
        "particles": particles,
        "realisations": realisations,
        "seed": seed,
        "calibration": cal,
        "fits": fits,
        "B_theory_explicit": float(theory.B_explicit(alpha, dim)),
        "wall_s": wall,
        "majorant_violations": res.meta["majorant_violations"],
        "run_file": str(path),
    }


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--alpha", type=float, nargs="+", default=[0.8])
    p.add_argument(
        "--a2-start",
        type=float,
        nargs="+",
        default=[0.09, 0.04],
        help="initial a2 (first-Sonine form: 0 <= a2 <= 4/(d+2))",
    )
    p.add_argument("--dim", type=int, default=2)
    p.add_argument("--particles", type=int, default=1024)
    p.add_argument("--realisations", type=int, default=16384)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--tau-max", type=float, default=1.0)
    p.add_argument("--outputs", type=int, default=41)
    p.add_argument("--outdir", default="docs/results")
    p.add_argument("--quick", action="store_true", help="tiny sizes (seconds)")
    p.add_argument("--progress", action="store_true")
    a = p.parse_args(argv)
    import granular_jax

    granular_jax.use_all_cores()  # one CPU device per core (before any JAX computation)
    cal_kw = {}
    if a.quick:
        a.particles, a.realisations, a.outputs = 64, 64, 21
        cal_kw = {"calibration_realisations": 16, "calibration_tau": 5.0}
    Path(a.outdir).mkdir(parents=True, exist_ok=True)
    rows = []
    for alpha in a.alpha:
        for a2_0 in a.a2_start:
            r = measure(
                alpha,
                a2_0,
                dim=a.dim,
                particles=a.particles,
                realisations=a.realisations,
                seed=a.seed,
                tau_max=a.tau_max,
                n_out=a.outputs,
                outdir=a.outdir,
                cal_kw=cal_kw,
                progress=a.progress,
                quick=a.quick,
            )
            rows.append(r)
            d = r["fits"]["default"]
            print(
                f"alpha={alpha} a2_0={a2_0} (delta {r['delta_start']:+.4f}): B = {d.get('B', math.nan):.4f} "
                f"+- {d.get('B_err', math.nan):.4f}  a2_s = {d.get('a2_steady_fit', math.nan):.5f}  "
                f"chi2/dof {d.get('chi2_dof', math.nan):.2f}  [{r['wall_s']:.0f} s]",
                flush=True,
            )
    out = Path(a.outdir) / ("B_start_quick.json" if a.quick else "B_start.json")
    old = json.loads(out.read_text()) if out.exists() and not a.quick else []
    keep = [
        o
        for o in old
        if (o["alpha"], o["a2_start"], o["particles"])
        not in {(r["alpha"], r["a2_start"], r["particles"]) for r in rows}
    ]
    out.write_text(json.dumps(to_json_value(keep + rows), indent=1))
    print(f"wrote {out}")
    return rows


if __name__ == "__main__":
    main()
