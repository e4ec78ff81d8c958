"""The Kovacs hump under three baths (issue 14): white noise, drag + noise, the Gaussian thermostat.

One cooling programme (Fig. 3(b)'s: alpha = 0.3, a free-cooling window down to F = 0.01, then the drive
of T_s = F), one size and one seed for every bath, by DSMC beside the Sonine engine's curve of the same
bath. Writes docs/results/thermostats/humps.{json,png} (or --out DIR) and prints each run's wall time.

    python scripts/thermostat_humps.py [--particles 1024] [--realisations 8192] [--drag 0.5] [--out DIR]
    python scripts/thermostat_humps.py --out DIR --replot   # humps.png again from DIR/humps.json
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import granular_jax

granular_jax.use_all_cores()

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from granular_jax.dsmc.run import run_programme as dsmc_run  # noqa: E402
from granular_jax.kovacs import run_programme as sonine_run  # noqa: E402
from granular_jax.programme import kovacs_programme  # noqa: E402
from granular_jax.result import to_json_value  # noqa: E402
from granular_jax.thermostats import Thermostat  # noqa: E402


def plot(doc, path):
    """Each bath's DSMC hump with its Sonine curve, from the JSON this script writes."""
    st, colours = doc["settings"], {"white": "C0", "drag": "C1", "gaussian": "C2"}
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for name, r in doc["baths"].items():
        tau, b, e = (np.asarray(r[k], float) for k in ("tau", "beta_minus_1", "beta_minus_1_err"))
        ax.errorbar(tau, 1e3 * b, 1e3 * e, fmt="o", ms=3, color=colours[name], label=f"DSMC, {name}")
        sb = 1e3 * np.asarray(r["sonine_beta_minus_1"], float)
        ax.plot(tau, sb, "-", color=colours[name], lw=1, label=f"Sonine, {name}")
    ax.axhline(0, color="k", lw=0.5)
    ax.set_xlabel(r"$\tau - \tau_w$")
    ax.set_ylabel(r"$10^3\,(\beta - 1)$")
    title = (
        rf"Kovacs hump by bath: $\alpha$ = {st['alpha']}, F = 0.01, N = {st['particles']}, "
        f"{st['realisations']} realisations"
    )
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--alpha", type=float, default=0.3)
    ap.add_argument("--particles", type=int, default=1024)
    ap.add_argument("--realisations", type=int, default=8192)
    ap.add_argument("--drag", type=float, default=0.5)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", default="docs/results/thermostats")
    ap.add_argument("--baths", nargs="+", default=["white", "drag", "gaussian"], choices=["white", "drag", "gaussian"])
    ap.add_argument("--replot", action="store_true", help="redraw humps.png from OUT/humps.json (no runs)")
    a = ap.parse_args()
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    if a.replot:
        plot(json.loads((out / "humps.json").read_text()), out / "humps.png")
        return
    prog = kovacs_programme("cooling", 0.0, temperature_change=0.01, tau_max=1.0, n_outputs=41)
    every = {"white": Thermostat(), "drag": Thermostat("drag", a.drag), "gaussian": Thermostat("gaussian")}
    baths = {k: v for k, v in every.items() if k in a.baths}
    rows = {}
    for name, th in baths.items():
        t0 = time.perf_counter()
        res = dsmc_run(prog, alpha=a.alpha, dim=2, particles=a.particles, realisations=a.realisations,
                       key_seed=a.seed, thermostat=th, progress=False)  # fmt: skip
        wall = time.perf_counter() - t0
        ref = sonine_run(prog, alpha=a.alpha, dim=2, engine="sonine", thermostat=th)
        b, e = np.asarray(res.beta_minus_1), np.asarray(res.beta_minus_1_err)
        ext = res.extremum
        rows[name] = {
            "thermostat": th.settings(),
            "wall_s_with_calibration": wall,
            "extremum": ext,
            "extremum_sigma": None
            if not ext.get("beta_minus_1_err")
            else abs(ext["beta_minus_1"]) / ext["beta_minus_1_err"],
            "max_abs_beta_minus_1_over_err": float(np.max(np.abs(b[1:]) / e[1:])),
            "A2_ini": res.A2_ini,
            "A2_ini_err": res.A2_ini_err,
            "sonine_extremum": ref.extremum,
            "tau": res.tau,
            "beta_minus_1": b,
            "beta_minus_1_err": e,
            "sonine_beta_minus_1": ref.beta_minus_1,
            "calibration": res.meta["calibration"],
        }
        worst = rows[name]["max_abs_beta_minus_1_over_err"]
        print(f"{name:9s} extremum {ext.get('beta_minus_1')} +- {ext.get('beta_minus_1_err')} "
              f"(Sonine {ref.extremum.get('beta_minus_1')}), max |b|/err {worst:.2f}, "
              f"A2_ini {res.A2_ini:.4f} +- {res.A2_ini_err:.4f}, wall {wall:.0f} s", flush=True)  # fmt: skip
    settings = {"alpha": a.alpha, "particles": a.particles, "realisations": a.realisations, "seed": a.seed,
                "programme": prog.to_dict(), "command": "python scripts/thermostat_humps.py " + " ".join(
                    f"--{k} {v}" for k, v in vars(a).items())}  # fmt: skip
    doc = to_json_value({"settings": settings, "baths": rows})
    (out / "humps.json").write_text(json.dumps(doc, indent=1))
    plot(doc, out / "humps.png")
    print(f"wrote {out / 'humps.json'} and {out / 'humps.png'}")


if __name__ == "__main__":
    main()
