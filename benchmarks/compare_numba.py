"""The JAX engine against the numba peer, side by side in one invocation (issue 5 target).

    python benchmarks/compare_numba.py            # d=2, alpha=0.3, N=1024, 1000 realisations (the target size)
    python benchmarks/compare_numba.py --quick    # N=256, 32 realisations: seconds
    python benchmarks/compare_numba.py --json     # one JSON object instead of the table

Both run the heated steady state (xi = 1, from a Maxwellian at T_s of (1.11)), with `--relax`
collisions per particle of warm-up and `--collisions` measured, and report accepted collisions and
candidates per second of wall time after compilation, the CPU seconds, and a2_s (the per-realisation
estimator (1.5), time-averaged, error across realisations) with its error, so the rates are compared at
equal accuracy. The engine: `granular_jax.dsmc.bench.bench` (default settings: float32, lazy noise,
outputs every 0.25 tau; its rate covers the measured part only). The peer: `numba_peer.run_peer`
(float64, exact lazy noise, realisations in parallel over the cores; its rate covers the whole run,
relaxation included, after numba's compilation). The peer runs the engine's own collision scheme by
default (`--peer-scheme weighted`: pair accepted with |g|/g_max, then sigma_hat from its density
~ |g.sigma_hat|, the textbook Bird scheme); `uniform` (sigma_hat uniform, accept |g.sigma|/w_max, 1.57x
the candidates per collision) is the same physics, cheaper per candidate: compare accepted collisions.
Run on a quiet machine: both use every core; the CPU seconds stay meaningful when it is not.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--alpha", type=float, default=0.3)
    p.add_argument("--dim", type=int, default=2)
    p.add_argument("--particles", type=int, default=1024)
    p.add_argument("--realisations", type=int, default=1000)
    p.add_argument("--collisions", type=float, default=10.0, help="measured collisions per particle")
    p.add_argument("--relax", type=float, default=4.0, help="warm-up collisions per particle")
    p.add_argument("--dtype", default="float32", help="engine dtype (the peer is float64)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--quick", action="store_true", help="N=256, 32 realisations, 4 + 2 collisions per particle")
    p.add_argument("--peer-scheme", choices=["weighted", "uniform"], default="weighted",
                   help="the peer's collision scheme (default weighted: the engine's)")
    p.add_argument("--json", action="store_true")
    a = p.parse_args(argv)
    if a.quick:
        a.particles, a.realisations, a.collisions, a.relax = 256, 32, 4.0, 2.0

    from numba_peer import run_peer

    from granular_jax.dsmc.bench import bench

    load0 = os.getloadavg()[0]
    t0 = time.perf_counter()
    j = bench(alpha=a.alpha, dim=a.dim, particles=a.particles, realisations=a.realisations, dtype=a.dtype,
              seed=a.seed, collisions=a.collisions, relax_collisions=a.relax)
    j["total_wall_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    n = run_peer(alpha=a.alpha, dim=a.dim, particles=a.particles, realisations=a.realisations, xi=1.0,
                 n_collisions_per_particle=a.collisions, seed=a.seed, relax_collisions_per_particle=a.relax,
                 scheme=a.peer_scheme)
    n["total_wall_s"] = time.perf_counter() - t0
    out = {
        "settings": {"alpha": a.alpha, "dim": a.dim, "particles": a.particles, "realisations": a.realisations,
                     "collisions": a.collisions, "relax": a.relax, "engine_dtype": a.dtype, "seed": a.seed,
                     "peer_scheme": a.peer_scheme,
                     "cpus": os.cpu_count(), "load_before": load0, "load_after": os.getloadavg()[0]},
        "jax": {k: j[k] for k in ("collisions_per_s", "candidates_per_s", "seconds", "cpu_seconds", "compile_seconds",
                                  "collisions_per_cpu_s", "acceptance", "a2", "a2_err", "collisions",
                                  "total_wall_s", "peak_memory_bytes")},
        "numba": {k: n[k] for k in ("collisions_per_s", "candidates_per_s", "seconds", "cpu_seconds",
                                    "collisions_per_cpu_s", "acceptance", "a2", "a2_err", "accepted", "threads",
                                    "total_wall_s")},
    }
    out["ratio_collisions_per_s"] = j["collisions_per_s"] / n["collisions_per_s"]
    out["ratio_collisions_per_cpu_s"] = j["collisions_per_cpu_s"] / n["collisions_per_cpu_s"]
    if a.json:
        print(json.dumps(out))
        return out
    s = out["settings"]
    print(f"heated steady state, d={a.dim}, alpha={a.alpha}, N={a.particles}, {a.realisations} realisations, "
          f"{a.relax:g} + {a.collisions:g} collisions/particle; {s['cpus']} CPUs, load "
          f"{s['load_before']:.2f} -> {s['load_after']:.2f}; peer scheme {a.peer_scheme}")
    rows = [("", "JAX engine", "numba peer"),
            ("accepted collisions/s", f"{j['collisions_per_s']:.3e}", f"{n['collisions_per_s']:.3e}"),
            ("candidates/s", f"{j['candidates_per_s']:.3e}", f"{n['candidates_per_s']:.3e}"),
            ("acceptance", f"{j['acceptance']:.3f}", f"{n['acceptance']:.3f}"),
            ("collisions/CPU-s", f"{j['collisions_per_cpu_s']:.3e}", f"{n['collisions_per_cpu_s']:.3e}"),
            ("timed wall / CPU s", f"{j['seconds']:.2f} / {j['cpu_seconds']:.2f}",
             f"{n['seconds']:.2f} / {n['cpu_seconds']:.2f}"),
            ("compile s", f"{j['compile_seconds']:.2f}", "(excluded)"),
            ("a2_s", f"{j['a2']:.5f} +- {j['a2_err']:.5f}", f"{n['a2']:.5f} +- {n['a2_err']:.5f}"),
            ("total wall s", f"{j['total_wall_s']:.1f}", f"{n['total_wall_s']:.1f}")]
    w = [max(len(r[i]) for r in rows) for i in range(3)]
    for r in rows:
        print("  ".join(x.ljust(w[i]) for i, x in enumerate(r)))
    print(f"ratio JAX / numba: {out['ratio_collisions_per_s']:.2f} (wall), "
          f"{out['ratio_collisions_per_cpu_s']:.2f} (CPU)")
    return out


if __name__ == "__main__":
    main()
