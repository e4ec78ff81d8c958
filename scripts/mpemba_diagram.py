"""Where the Mpemba effect occurs: the initial (Delta T, Delta a2) of a hot sample against a fixed cold one.

Two panels at alpha = 0.3, d = 2, drive T1 = 1 (T_s(xi0) = 1): the direct effect (cold sample (1.5, 0):
both cool, does the hotter one arrive first?) and the inverse effect (cold sample (0.5, 0): both heat, does
the colder one arrive first?). The Sonine engine maps the crossing time over a grid of Delta T = T_hot - T_cold
and Delta a2 = a2_hot - a2_cold (a2_cold = 0) and bisects the boundary; DSMC runs at a few points (N = 1000,
2000 realisations per sample) say whether the crossing is seen there, with its time and bootstrap error.

    python scripts/mpemba_diagram.py --out docs/results/mpemba       # ~2.5 min on 2 cores
    python scripts/mpemba_diagram.py --quick --out /tmp/mpemba        # a smoke run (seconds)
    python scripts/mpemba_diagram.py --replot                          # diagram.png from diagram.json
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

PANELS = {"direct": (1.5, 0.0), "inverse": (0.5, 0.0)}  # cold (T, a2); the drive's T1 = 1
DSMC_POINTS = {"direct": [(0.05, 0.8), (0.05, 0.15), (0.15, 0.9)], "inverse": [(0.02, 0.8), (0.02, 0.1)]}
DT_MAX = {"direct": 0.3, "inverse": 0.1}  # the inverse effect needs a smaller lead (both are far below T1)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--alpha", type=float, default=0.3)
    p.add_argument("--dim", type=int, default=2)
    p.add_argument("--particles", type=int, default=1000)
    p.add_argument("--realisations", type=int, default=2000)
    p.add_argument("--out", default="docs/results/mpemba")
    p.add_argument("--quick", action="store_true", help="a coarse grid and tiny DSMC runs")
    p.add_argument("--replot", action="store_true", help="redraw diagram.png from OUT/diagram.json (no runs)")
    a = p.parse_args(argv)
    if a.replot:
        _plot(json.loads((Path(a.out) / "diagram.json").read_text()), Path(a.out) / "diagram.png")
        return
    import granular_jax

    granular_jax.use_all_cores()
    from granular_jax.mpemba import crossing_diagram, mpemba
    from granular_jax.result import to_json_value

    n = 6 if a.quick else 30
    N, M = (64, 8) if a.quick else (a.particles, a.realisations)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    data, t0 = {}, time.perf_counter()
    for name, cold in PANELS.items():
        dT = np.linspace(DT_MAX[name] / 30, DT_MAX[name], n)
        a2 = np.linspace(-0.45, 0.95, n)
        ts = time.perf_counter()
        d = crossing_diagram(alpha=a.alpha, dim=a.dim, cold=cold, target_temperature=1.0, dT=dT, a2_hot=a2)
        d["sonine_wall_s"] = time.perf_counter() - ts
        pts = []
        for dt, a2h in DSMC_POINTS[name][: 1 if a.quick else None]:
            ts = time.perf_counter()
            hot = (cold[0] + dt, a2h)
            son = mpemba(alpha=a.alpha, dim=a.dim, hot=hot, cold=cold, target_temperature=1.0)
            r = mpemba(
                alpha=a.alpha, dim=a.dim, hot=hot, cold=cold, target_temperature=1.0, engine="dsmc",
                particles=N, realisations=M, n_outputs=101, seed=11,
            )  # fmt: skip
            # the Sonine overshoot (how far past T_cold the hot sample goes) against DSMC's error there
            ds = son.T_hot - son.T_cold
            i = int(np.argmin(ds))
            d_err = np.sqrt(r.T_hot_err**2 + r.T_cold_err**2)
            j = int(np.argmin(np.abs(r.t - son.t[i])))
            pts.append(
                {
                    "sonine_overshoot": float(min(ds[i], 0.0)),
                    "dsmc_difference_at_overshoot": float(r.T_hot[j] - r.T_cold[j]),
                    "dsmc_difference_err_at_overshoot": float(d_err[j]),
                    "dT": dt,
                    "a2_hot": a2h,
                    "sonine_crossing_time": son.crossing_time,
                    "dsmc_crossing_time": r.crossing_time,
                    "dsmc_crossing_time_err": r.crossing_time_err,
                    "dsmc_crossing_seen_fraction": r.meta["crossing_seen_fraction"],
                    "wall_s": time.perf_counter() - ts,
                }
            )
            print(name, pts[-1], flush=True)
        d["dsmc_points"] = pts
        d["dsmc_particles"], d["dsmc_realisations"] = N, M
        data[name] = d
    data["wall_s"] = time.perf_counter() - t0
    (out / "diagram.json").write_text(json.dumps(to_json_value(data), indent=1))
    _plot(data, out / "diagram.png")
    print(f"wrote {out / 'diagram.json'} and {out / 'diagram.png'} in {data['wall_s']:.0f} s")


def _plot(data, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axs = plt.subplots(1, 2, figsize=(11, 4.4), layout="constrained")
    for ax, name in zip(axs, PANELS):
        d = dict(data[name])
        for k in ("dT", "a2_hot", "crossing_time", "boundary_a2_hot"):  # lists when read back from the JSON
            d[k] = np.asarray(d[k], float)  # (a JSON null, an unseen crossing, becomes NaN)
        X, Y = np.meshgrid(d["dT"], d["a2_hot"] - d["cold"][1], indexing="ij")
        tc = np.where(np.isfinite(d["crossing_time"]), d["crossing_time"], np.nan)
        im = ax.pcolormesh(X, Y, tc, shading="nearest", cmap="viridis")
        fig.colorbar(im, ax=ax, label="crossing time t (Sonine engine)")
        ax.plot(d["dT"], d["boundary_a2_hot"] - d["cold"][1], "k-", lw=1.5, label="boundary (Sonine)")
        for q in d["dsmc_points"]:
            face = "k" if q["dsmc_crossing_time"] is not None else "w"  # the DSMC verdict at 4 sigma
            ax.plot(q["dT"], q["a2_hot"] - d["cold"][1], "o", mfc=face, mec="r", ms=9, mew=1.5)
            if q["dsmc_crossing_time"] is not None:
                err = q["dsmc_crossing_time_err"]
                label = f" {q['dsmc_crossing_time']:.3f}" + (f"±{err:.3f}" if err is not None else "")
                ax.annotate(label, (q["dT"], q["a2_hot"] - d["cold"][1]), color="r", fontsize=8)
        ax.set_xlabel(r"$\Delta T = T_{hot} - T_{cold}$")
        ax.set_ylabel(r"$\Delta a_2 = a_{2,hot} - a_{2,cold}$")
        ax.set_title(
            f"{name} effect: cold ({d['cold'][0]}, {d['cold'][1]}), $T_1$ = {d['target_temperature']}, "
            f"$\\alpha$ = {d['alpha']}, d = {d['dim']}",
            fontsize=9,
        )
        ax.legend(
            loc="lower right",
            fontsize=8,
            title="DSMC points: filled = crossing (4 sigma), open = none",
            title_fontsize=7,
        )
    fig.savefig(path, dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    main()
