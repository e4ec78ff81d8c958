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
relaxation included, after numba's compilation; all cores, `numba.get_num_threads()`).

The peer's loop (`--peer-loop`): `careful` (the default, issue 11 item 6) is the engine's own process
(Bird's time counter, accept |g|/g_max by comparing squares, impact parameter uniform, majorant 1.2 x the
two largest speeds, SplitMix64 in registers, ziggurat normals; see numba_peer's docstring); `reference`
is the earlier loop (exponential waiting times, running-maximum majorant, xoshiro256++ with batched
ziggurat normals), with `--peer-scheme weighted` (its default here: accept |g|/g_max, then sigma_hat
from its density ~ |g.sigma_hat|) or `uniform` (sigma_hat uniform, accept |g.sigma|/w_max, 1.57x the
candidates per collision; same physics: compare accepted collisions; `--peer-scheme uniform` alone
selects the reference loop); `both` times the careful loop
(reported as "numba", the ratios are against it) and the reference loop in the same invocation.
Run on a quiet machine: both use every core; the CPU seconds stay meaningful when it is not.

    python benchmarks/compare_numba.py --peer-loop both       # engine, careful peer and reference peer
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
    p.add_argument(
        "--peer-loop",
        choices=["careful", "reference", "both"],
        default=None,
        help="the peer's loop (default careful, or reference with --peer-scheme uniform alone; "
        "both: careful and reference in one invocation)",
    )
    p.add_argument(
        "--peer-scheme",
        choices=["weighted", "uniform"],
        default="weighted",
        help="the reference loop's collision scheme (default weighted: the engine's; "
        "the careful loop runs weighted only)",
    )
    p.add_argument("--json", action="store_true")
    a = p.parse_args(argv)
    import granular_jax

    granular_jax.use_all_cores()  # the engine on one CPU device per core, as the CLI runs it
    if a.quick:
        a.particles, a.realisations, a.collisions, a.relax = 256, 32, 4.0, 2.0
    if a.peer_loop is None:
        a.peer_loop = "reference" if a.peer_scheme == "uniform" else "careful"
    if a.peer_loop == "careful" and a.peer_scheme != "weighted":
        p.error(
            "the careful peer loop runs the engine's scheme (weighted); "
            "use --peer-loop reference (or both) for --peer-scheme uniform"
        )

    from numba_peer import run_peer

    from granular_jax.dsmc.bench import bench

    load0 = os.getloadavg()[0]
    t0 = time.perf_counter()
    j = bench(
        alpha=a.alpha,
        dim=a.dim,
        particles=a.particles,
        realisations=a.realisations,
        dtype=a.dtype,
        seed=a.seed,
        collisions=a.collisions,
        relax_collisions=a.relax,
    )
    j = {**j, "total_wall_s": time.perf_counter() - t0}  # results are immutable: a dict with it added

    def peer(loop):
        t0 = time.perf_counter()
        r = run_peer(
            alpha=a.alpha,
            dim=a.dim,
            particles=a.particles,
            realisations=a.realisations,
            xi=1.0,
            n_collisions_per_particle=a.collisions,
            seed=a.seed,
            relax_collisions_per_particle=a.relax,
            scheme="weighted" if loop == "careful" else a.peer_scheme,
            loop=loop,
        )
        r["total_wall_s"] = time.perf_counter() - t0
        return r

    peer_keys = (
        "collisions_per_s",
        "candidates_per_s",
        "seconds",
        "cpu_seconds",
        "collisions_per_cpu_s",
        "acceptance",
        "a2",
        "a2_err",
        "accepted",
        "threads",
        "total_wall_s",
        "loop",
        "scheme",
        "majorant_violations",
        "T_mean",
        "T_err",
        "T_theory",
        "load_avg",
    )
    n = peer("reference" if a.peer_loop == "reference" else "careful")
    nref = peer("reference") if a.peer_loop == "both" else None
    peer_scheme = n["scheme"]
    out = {
        "settings": {
            "alpha": a.alpha,
            "dim": a.dim,
            "particles": a.particles,
            "realisations": a.realisations,
            "collisions": a.collisions,
            "relax": a.relax,
            "engine_dtype": a.dtype,
            "seed": a.seed,
            "peer_scheme": peer_scheme,
            "peer_loop": a.peer_loop,
            "cpus": os.cpu_count(),
            "load_before": load0,
            "load_after": os.getloadavg()[0],
        },
        "jax": {
            k: j[k]
            for k in (
                "collisions_per_s",
                "candidates_per_s",
                "seconds",
                "cpu_seconds",
                "compile_seconds",
                "collisions_per_cpu_s",
                "acceptance",
                "a2",
                "a2_err",
                "collisions",
                "total_wall_s",
                "peak_memory_bytes",
            )
        },
        "numba": {k: n[k] for k in peer_keys},
    }
    out["ratio_collisions_per_s"] = j["collisions_per_s"] / n["collisions_per_s"]
    out["ratio_collisions_per_cpu_s"] = j["collisions_per_cpu_s"] / n["collisions_per_cpu_s"]
    if nref is not None:
        out["numba_reference"] = {k: nref[k] for k in peer_keys}
        out["ratio_careful_over_reference_per_s"] = n["collisions_per_s"] / nref["collisions_per_s"]
        out["ratio_careful_over_reference_per_cpu_s"] = n["collisions_per_cpu_s"] / nref["collisions_per_cpu_s"]
    if a.json:
        print(json.dumps(out))
        return out
    s = out["settings"]
    print(
        f"heated steady state, d={a.dim}, alpha={a.alpha}, N={a.particles}, {a.realisations} realisations, "
        f"{a.relax:g} + {a.collisions:g} collisions/particle; {s['cpus']} CPUs, load "
        f"{s['load_before']:.2f} -> {s['load_after']:.2f}; peer loop {n['loop']} ({peer_scheme}), "
        f"{n['threads']} threads"
    )
    peers = [n] if nref is None else [n, nref]

    def row(label, engine, fmt):
        return (label, engine, *(fmt(r) for r in peers))

    rows = [
        row("", "JAX engine", lambda r: f"numba peer ({r['loop']}, {r['scheme']})"),
        row("accepted collisions/s", f"{j['collisions_per_s']:.3e}", lambda r: f"{r['collisions_per_s']:.3e}"),
        row("candidates/s", f"{j['candidates_per_s']:.3e}", lambda r: f"{r['candidates_per_s']:.3e}"),
        row("acceptance", f"{j['acceptance']:.3f}", lambda r: f"{r['acceptance']:.3f}"),
        row("collisions/CPU-s", f"{j['collisions_per_cpu_s']:.3e}", lambda r: f"{r['collisions_per_cpu_s']:.3e}"),
        row(
            "timed wall / CPU s",
            f"{j['seconds']:.2f} / {j['cpu_seconds']:.2f}",
            lambda r: f"{r['seconds']:.2f} / {r['cpu_seconds']:.2f}",
        ),
        row("compile s", f"{j['compile_seconds']:.2f}", lambda r: "(excluded)"),
        row("a2_s", f"{j['a2']:.5f} +- {j['a2_err']:.5f}", lambda r: f"{r['a2']:.5f} +- {r['a2_err']:.5f}"),
        row("majorant violations", f"{j.get('majorant_violations')}", lambda r: f"{r['majorant_violations']:.0f}"),
        row("load after", "", lambda r: f"{r['load_avg']:.2f}"),
        row("total wall s", f"{j['total_wall_s']:.1f}", lambda r: f"{r['total_wall_s']:.1f}"),
    ]
    w = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    for r in rows:
        print("  ".join(x.ljust(w[i]) for i, x in enumerate(r)))
    print(
        f"ratio JAX / numba ({n['loop']}): {out['ratio_collisions_per_s']:.2f} (wall), "
        f"{out['ratio_collisions_per_cpu_s']:.2f} (CPU)"
    )
    if nref is not None:
        print(
            f"ratio careful / reference peer: {out['ratio_careful_over_reference_per_s']:.2f} (wall), "
            f"{out['ratio_careful_over_reference_per_cpu_s']:.2f} (CPU)"
        )
    return out


if __name__ == "__main__":
    main()
