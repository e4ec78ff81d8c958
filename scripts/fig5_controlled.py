"""Fig. 5 from saved DSMC runs: beta - 1 with and without the control variates, the fitted extremum of each
(bootstrap, 200 resamples), the theory and Sonine curves beside them; writes OUT/fig5_controlled.{json,png}.

    granular-jax kovacs --alpha 0.8 --engine dsmc --protocol cooling --temperature-ratio 0 \
        --temperature-change 0.01 --particles 1024 --realisations 98304 --tau-max 1 --outputs 41 --out run08.npz
    python scripts/fig5_controlled.py run08.npz docs/results/fig5_controlled
    python scripts/fig5_controlled.py --replot OUT/fig5_controlled.json OUT   # the figure again from its JSON

(docs/results.md, "Fig. 5 with control variates"). The runs given are pooled (`pooled_statistics`); the
theory curves assume alpha = 0.8, F = 0.01, 41 outputs to tau = 1, as the command above.
"""

import json
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from granular_jax import kovacs_programme  # noqa: E402
from granular_jax.dsmc.ensemble import pooled_statistics  # noqa: E402
from granular_jax.kovacs import run_programme  # noqa: E402


def measure(runs):
    """The pooled curves with and without control variates, the theory and Sonine curves: the JSON's content."""
    res = {}
    for cv in (True, False):
        tau, st, headers = pooled_statistics(runs, n_boot=200, control_variates=cv)
        res["controlled" if cv else "plain"] = {
            "tau": list(tau),
            "beta_minus_1": list(st["beta_minus_1"]),
            "beta_minus_1_err": list(st["beta_minus_1_err"]),
            "extremum": st["extremum"],
        }
    prog = kovacs_programme("cooling", 0.0, temperature_change=0.01, tau_max=1, n_outputs=41)
    for eng in ("theory", "sonine"):
        r = run_programme(prog, alpha=0.8, dim=2, engine=eng)
        res[eng] = {
            "tau": list(map(float, r.tau)),
            "beta_minus_1": list(map(float, r.beta_minus_1)),
            "extremum": {k: float(v) for k, v in (r.extremum or {}).items() if isinstance(v, (int, float))},
        }
    h = headers[0]
    res["settings"] = h["settings"]
    res["calibration"] = h["calibration"]
    res["result_meta"] = {
        k: h["result"].get(k)
        for k in ("T_estimator", "control_variates", "wall_s", "majorant_violations", "realisations")
    }
    return res


def plot(res, path):
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for name, c in (("plain", "0.6"), ("controlled", "C0")):
        d = res[name]
        t = np.array(d["tau"])
        b = np.array(d["beta_minus_1"])
        e = np.array(d["beta_minus_1_err"])
        ax.fill_between(t, b - e, b + e, color=c, alpha=0.3, lw=0)
        ax.plot(t, b, color=c, label=f"DSMC, {name} mean" + (" (control variates)" if name == "controlled" else ""))
        x = d["extremum"]
        if x and x.get("fit_status") == "ok":
            ax.errorbar(
                [x["tau"]], [x["beta_minus_1"]], yerr=[x["beta_minus_1_err"]], xerr=[x["tau_err"]], fmt="o", color=c
            )
    for eng, ls in (("sonine", "--"), ("theory", ":")):
        ax.plot(res[eng]["tau"], res[eng]["beta_minus_1"], "k" + ls, label=f"{eng} engine")
    ax.axhline(0, color="k", lw=0.5)
    ax.set_xlabel(r"$\tau$")
    ax.set_ylabel(r"$\beta - 1$")
    ax.set_title(
        r"Fig. 5: $\alpha = 0.8$, cooling to $F = 0.01$, N = %d x %d"
        % (res["settings"]["particles"], res["settings"]["realisations"])
    )
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=130)


if __name__ == "__main__":
    args = sys.argv[1:]
    if len(args) == 3 and args[0] == "--replot":  # redraw from the JSON alone (no runs needed)
        res, out = json.load(open(args[1])), args[2]
    elif len(args) >= 2 and "--replot" not in args:
        *runs, out = args
        res = measure(runs)
        json.dump(res, open(f"{out}/fig5_controlled.json", "w"), indent=1, default=float)
    else:
        raise SystemExit(
            "usage: python scripts/fig5_controlled.py RUN.npz [RUN2.npz ...] OUTDIR"
            " | --replot OUTDIR/fig5_controlled.json OUTDIR"
        )
    plot(res, f"{out}/fig5_controlled.png")
    for name in ("plain", "controlled"):
        print(name, res[name]["extremum"])
    print("theory", res["theory"]["extremum"], "sonine", res["sonine"]["extremum"])
