"""How the paper's kicks move c (T_s = c xi^(4/3)) and a2_s against the exact lazy noise, versus N_c.

Under "kicks" every particle is kicked by N(0, xi^2 dt) every N_c accepted collisions; between kicks
the noise is owed. A colliding pair carries its noise only up to the last kick, so the collisions see a
gas colder than the mean by the owed heating, ~ (N_c/2) x (energy input per collision): the steady T sits
higher by about (N_c + 1)(1 - alpha^2)/(d N) relative (benchmarks/frontier.py's derivation), while a2_s
should not move at first order. The synchronisations at outputs apply the owed noise, so outputs have no
sawtooth phase (docs/dsmc.md).

    python scripts/noise_schemes.py --realisations 256 --tau 40 --json docs/results/noise_schemes.json
    python scripts/noise_schemes.py --quick
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from granular_jax.dsmc import steady
from granular_jax.dsmc.thermostat import kicks_T_s_shift
from granular_jax.result import to_json_value


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--alpha", type=float, default=0.3)
    p.add_argument("--dim", type=int, default=2)
    p.add_argument("--particles", type=int, default=1024)
    p.add_argument("--realisations", type=int, default=64)
    p.add_argument("--tau", type=float, default=20.0)
    p.add_argument("--kick-every", type=int, nargs="+", default=[1, 4, 16, 64])
    p.add_argument("--seed", type=int, default=21)
    p.add_argument("--json", default=None, help="also write the rows to this file")
    p.add_argument("--quick", action="store_true")
    a = p.parse_args(argv)
    import granular_jax

    granular_jax.use_all_cores()  # one CPU device per core (before any JAX computation)
    if a.quick:
        a.particles, a.realisations, a.tau, a.kick_every = 64, 8, 2.0, [1, 8]
    kw = dict(
        alpha=a.alpha,
        dim=a.dim,
        particles=a.particles,
        realisations=a.realisations,
        seed=a.seed,
        tau=a.tau,
        progress=False,
    )
    lazy = steady(scheme="lazy", **kw)
    rows = [
        dict(
            scheme="lazy",
            N_c=None,
            **{k: lazy[k] for k in ("c", "c_err", "a2", "a2_err", "wall_s")},
            dc_rel=0.0,
            dc_rel_err=0.0,
            predicted=0.0,
        )
    ]
    for nc in a.kick_every:
        k = steady(scheme="kicks", kick_every=nc, **kw)
        dc = k["c"] / lazy["c"] - 1
        # same seed, but the streams decorrelate within a few tau: errors add in quadrature
        err = math.hypot(k["c_err"] / k["c"], lazy["c_err"] / lazy["c"])
        rows.append(
            dict(
                scheme="kicks",
                N_c=nc,
                **{q: k[q] for q in ("c", "c_err", "a2", "a2_err", "wall_s")},
                dc_rel=dc,
                dc_rel_err=err,
                predicted=kicks_T_s_shift(a.particles, nc, a.alpha, a.dim),
            )
        )
    print(f"alpha = {a.alpha}, d = {a.dim}, N = {a.particles}, R = {a.realisations}, tau = {a.tau}, seed {a.seed}\n")
    print("| scheme | N_c | c | c/c_lazy - 1 | (N_c+1)(1-alpha^2)/(dN) | a2_s | a2_s - a2_lazy | wall s |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        da = r["a2"] - lazy["a2"]
        dae = math.hypot(r["a2_err"], lazy["a2_err"]) if r["scheme"] == "kicks" else 0.0
        print(
            f"| {r['scheme']} | {r['N_c'] or '-'} | {r['c']:.5f} ± {r['c_err']:.5f} | "
            f"{r['dc_rel']:+.2e} ± {r['dc_rel_err']:.1e} | {r['predicted']:.2e} | {r['a2']:.5f} ± {r['a2_err']:.5f} | "
            f"{da:+.5f} ± {dae:.5f} | {r['wall_s']:.0f} |"
        )
    if a.json:
        Path(a.json).write_text(json.dumps(to_json_value({"settings": vars(a), "rows": rows}), indent=1))
    return rows


if __name__ == "__main__":
    main()
