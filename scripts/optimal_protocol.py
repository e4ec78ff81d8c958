"""The optimal driving protocol between two steady states (issue 15, item 2), for docs/results.md.

At alpha = 0.3, d = 2, xi_max = twice the larger of the two drives: heating T = 1 -> 2 with P = 1, 2, 3 pieces
and cooling T = 1 -> 0.5 with P = 2, at the default tolerance EPS = 1e-2; the heating P = 2 case again at
EPS = 1e-1 and 1e-3 (the gain depends on EPS: the direct quench's time grows like ln(1/EPS)). Each optimised
P = 2 schedule is then run by DSMC beside the direct quench (N = 1000, 400 realisations, paired ensembles),
read with the temperature criterion only (the a2 one is below any such run's error).

    python scripts/optimal_protocol.py --out docs/results/optimal     # ~7 min on 2 cores
    python scripts/optimal_protocol.py --quick --out /tmp/optimal      # a smoke run (a few minutes)
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

CASES = {"heating": (1.0, 2.0), "cooling": (1.0, 0.5)}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--alpha", type=float, default=0.3)
    p.add_argument("--dim", type=int, default=2)
    p.add_argument("--particles", type=int, default=1000)
    p.add_argument("--realisations", type=int, default=400)
    p.add_argument("--out", default="docs/results/optimal")
    p.add_argument("--quick", action="store_true", help="fewer candidates, P = 2 only, tiny DSMC runs")
    a = p.parse_args(argv)
    import granular_jax

    granular_jax.use_all_cores()
    from granular_jax.optimal_driving import optimise, sonine_curves
    from granular_jax.optimal_dsmc import confirm_with_dsmc
    from granular_jax.plots import save_optimal_plot
    from granular_jax.result import to_json_value

    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    opt_kw = dict(n_random=128, n_starts=2) if a.quick else {}
    N, M = (128, 32) if a.quick else (a.particles, a.realisations)
    runs = []
    plan = [("heating", P, 1e-2) for P in ((2,) if a.quick else (1, 2, 3))]
    plan += [("cooling", 2, 1e-2)]
    plan += [] if a.quick else [("heating", 2, 1e-1), ("heating", 2, 1e-3)]
    for case, P, eps in plan:
        T0, T1 = CASES[case]
        xi_max = 2 * max(T0, T1) ** 0.75
        t = time.perf_counter()
        r = optimise(alpha=a.alpha, dim=a.dim, from_temperature=T0, to_temperature=T1, pieces=P, xi_max=xi_max,
                     tolerance=eps, **opt_kw)  # fmt: skip
        row = {"case": case, **r.to_json(), "wall_s": time.perf_counter() - t}
        if P == 2 and eps == 1e-2:
            t = time.perf_counter()
            d = confirm_with_dsmc(r, particles=N, realisations=M, seed=5)
            row["dsmc"] = d
            row["dsmc_wall_s"] = time.perf_counter() - t
            save_optimal_plot(r, sonine_curves(r), out / f"{case}.png", dsmc=d)
        runs.append(row)
        print(
            f"{case} P={P} EPS={eps:g}: t_reach {r.t_reach:.5g}, direct {r.t_reach_direct:.5g}, gain {r.gain:.4g}; "
            f"two-bang {r.two_bang['max_then_zero']['t_reach']:.5g} / {r.two_bang['zero_then_max']['t_reach']:.5g}"
            + (f"; DSMC gain {row['dsmc']['gain_T']} +- {row['dsmc']['gain_T_err']} (Sonine same criterion "
               f"{row['dsmc']['gain_T_sonine']:.4g})" if "dsmc" in row else "")
            + f" [{row['wall_s']:.0f} s]",
            flush=True,
        )  # fmt: skip
    (out / "optimal.json").write_text(json.dumps(to_json_value({"runs": runs}), allow_nan=False, indent=1))


if __name__ == "__main__":
    main()
