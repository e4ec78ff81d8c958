"""Throughput of the DSMC engine (issue 5): candidates and accepted collisions per second after compilation.

    python benchmarks/dsmc_throughput.py [--particles 1024] [--realisations 1000] [--alpha 0.3] [--dim 2]
                                         [--scheme lazy] [--seconds 20] [--quick]

Runs the heated steady state (xi = 1) from a Maxwellian, discards a warm-up
(compilation and majorant adaptation), then times a fixed physical interval.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from granular_jax import theory
from granular_jax.dsmc.runner import Runner


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--particles", type=int, default=1024)
    p.add_argument("--realisations", type=int, default=1000)
    p.add_argument("--alpha", type=float, default=0.3)
    p.add_argument("--dim", type=int, default=2)
    p.add_argument("--scheme", default="lazy")
    p.add_argument("--dtype", default="float32")
    p.add_argument("--collisions", type=float, default=2.0, help="timed collisions per particle")
    p.add_argument("--quick", action="store_true")
    a = p.parse_args()
    import granular_jax

    granular_jax.use_all_cores()  # one CPU device per core (before any JAX computation)
    if a.quick:
        a.particles, a.realisations, a.collisions = 128, 64, 1.0
    r = Runner(
        alpha=a.alpha,
        dim=a.dim,
        particles=a.particles,
        realisations=a.realisations,
        seed=0,
        dtype=a.dtype,
        scheme=a.scheme,
        progress=False,
    )
    Ts = float(theory.steady_temperature(1.0, a.alpha, a.dim))
    nu = 2 * np.pi ** ((a.dim - 1) / 2) * np.sqrt(Ts) / __import__("math").gamma(a.dim / 2)
    r.init_velocities("maxwellian", T=Ts)
    r.set_drive(1.0)
    r.start_stage()
    r.run_until(0.5 / nu)  # warm-up: compile, adapt the majorant
    c0 = r.candidates
    n0 = int(np.sum(np.asarray(r.state.n_acc)))
    t0 = time.perf_counter()
    r.run_until((0.5 + a.collisions) / nu)
    np.asarray(r.state.v[0, 0])
    wall = time.perf_counter() - t0
    n1 = int(np.sum(np.asarray(r.state.n_acc)))
    out = {
        "particles": a.particles,
        "realisations": a.realisations,
        "alpha": a.alpha,
        "dim": a.dim,
        "scheme": a.scheme,
        "dtype": a.dtype,
        "wall_s": wall,
        "candidates_per_s": (r.candidates - c0) / wall,
        "accepted_per_s": (n1 - n0) / wall,
        "acceptance": (n1 - n0) / max(1, r.candidates - c0),
    }
    print(json.dumps(out))


if __name__ == "__main__":
    main()
