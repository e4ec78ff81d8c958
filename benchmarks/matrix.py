"""Benchmark matrix of the DSMC engine (issue 5): candidates and accepted collisions per wall second.

    python benchmarks/matrix.py                 # one knob at a time around the reference point (10 rows)
    python benchmarks/matrix.py --quick         # tiny sizes, 6 rows, seconds (tests/test_benchmarks_quick.py)
    python benchmarks/matrix.py --full          # the cartesian product d x N x R x dtype x scheme (128 rows: hours)
    python benchmarks/matrix.py --json out.json # also keep every number

Every row is one call of `granular_jax.dsmc.bench.bench` (the engine as `steady` runs it: heated steady state
at xi = 1 from a Maxwellian at T_s of (1.11), outputs every 0.25 tau, syncs included in the timing), timed
after compilation. Reference point: d = 2, alpha = 0.3, N = 1024, R = 1000 realisations, float32, lazy noise.
The default lines change one knob at a time from it: d = 3; N = 256, 4096, 10^4, 16384; R = 100, 10^4;
float64; the paper's kicks.

Work per row: the timed part is sized to about `--work` accepted collisions (default 4e6), i.e.
2 work / (N R) collisions per particle, clipped to [0.5, 20]; the warm-up (majorant adaptation) is the
same length clipped to [0.5, 4]. Rates are per wall second of the timed part; the CPU-second rate
(`accepted/CPU-s`, process CPU time over the same part) stays meaningful when other jobs share the cores,
and the 1-minute load average at the start of each row is printed. Only rows of one invocation compare.

Memory: `B/particle` = bench's `state_bytes / (N R)` (the ensemble's own arrays: velocities, noise level
received, and the per-realisation clocks and counters, which matter only at small N), and
`max N x R` = `--memory-gb` (default 24, GB = 1e9 bytes) divided by it: the largest ensemble whose state
fits. The synchronisation's working set is about 3.3x (d = 2) to 3.5x (d = 3) the state
(docs/performance.md, Memory), so the practical limit is that much lower.

Every row runs through `bench`, whose calls are x64-scoped (granular_jax.precision): float32 and float64 rows
run under the same mode.
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import sys
import time

REFERENCE = {"dim": 2, "alpha": 0.3, "particles": 1024, "realisations": 1000, "dtype": "float32", "scheme": "lazy"}
LINES = {  # one knob at a time around REFERENCE
    "d": ("dim", [3]),
    "N": ("particles", [256, 4096, 10000, 16384]),
    "R": ("realisations", [100, 10000]),
    "dtype": ("dtype", ["float64"]),
    "scheme": ("scheme", ["kicks"]),
}
QUICK_REFERENCE = dict(REFERENCE, particles=64, realisations=16)
QUICK_LINES = {
    "d": ("dim", [3]),
    "N": ("particles", [128]),
    "R": ("realisations", [32]),
    "dtype": ("dtype", ["float64"]),
    "scheme": ("scheme", ["kicks"]),
}
FULL_AXES = {
    "dim": [2, 3],
    "particles": [256, 1024, 4096, 16384],
    "realisations": [10, 100, 1000, 10000],
    "dtype": ["float32", "float64"],
    "scheme": ["lazy", "kicks"],
}
COLUMNS = [
    "line",
    "d",
    "N",
    "R",
    "dtype",
    "scheme",
    "coll/particle",
    "candidates/s",
    "accepted/s",
    "acceptance",
    "accepted/CPU-s",
    "timed wall s",
    "sync %",
    "compile s",
    "load",
    "B/particle",
    "max N x R",
]


def plan(mode="default"):
    """The rows to run: a list of (line label, settings dict)."""
    if mode == "full":
        keys = list(FULL_AXES)
        rows = [
            ("product", dict(REFERENCE, **dict(zip(keys, vals))))
            for vals in itertools.product(*(FULL_AXES[k] for k in keys))
        ]
    else:
        ref, lines = (QUICK_REFERENCE, QUICK_LINES) if mode == "quick" else (REFERENCE, LINES)
        rows = [("reference", dict(ref))]
        for label, (key, values) in lines.items():
            rows += [(f"{label}", dict(ref, **{key: v})) for v in values]
    return rows


def sizing(particles, realisations, work, max_cpp=20.0):
    """(timed, warm-up) collisions per particle for about `work` timed accepted collisions."""
    timed = min(max(2.0 * work / (particles * realisations), 0.5), max_cpp)
    return timed, min(max(timed, 0.5), 4.0)


def run_row(label, s, *, work, memory_bytes, seed=0):
    from granular_jax.dsmc.bench import bench

    timed, relax = sizing(s["particles"], s["realisations"], work)
    load = os.getloadavg()[0]
    b = bench(
        alpha=s["alpha"],
        dim=s["dim"],
        particles=s["particles"],
        realisations=s["realisations"],
        dtype=s["dtype"],
        seed=seed,
        scheme=s["scheme"],
        collisions=timed,
        relax_collisions=relax,
    )
    bpp = b["state_bytes"] / (s["particles"] * s["realisations"])
    return {
        "line": label,
        "d": s["dim"],
        "N": s["particles"],
        "R": s["realisations"],
        "dtype": s["dtype"],
        "scheme": s["scheme"],
        "alpha": s["alpha"],
        "coll/particle": timed,
        "warmup coll/particle": relax,
        "candidates/s": b["candidates_per_s"],
        "accepted/s": b["collisions_per_s"],
        "acceptance": b["acceptance"],
        "accepted/CPU-s": b["collisions_per_cpu_s"],
        "timed wall s": b["seconds"],
        "cpu s": b["cpu_seconds"],
        "compile s": b["compile_seconds"],
        "load": load,
        "B/particle": bpp,
        "sync %": 100 * b["sync_share"],
        "K": b["candidates_per_step"],
        "group_size": b["group_size"],
        "devices": len(b["devices"]),
        "max N x R": int(memory_bytes // bpp),
        "state_bytes": b["state_bytes"],
        "peak_memory_bytes": b["peak_memory_bytes"],
        "a2": b["a2"],
        "a2_err": b["a2_err"],
        "majorant_violations": b["majorant_violations"],
    }


def _fmt(row, col):
    x = row[col]
    if col in ("candidates/s", "accepted/s", "accepted/CPU-s", "max N x R"):
        return f"{x:.2e}" if x is not None else "-"
    if col in ("timed wall s", "compile s", "load", "coll/particle", "sync %"):
        return f"{x:.2f}"
    if col in ("acceptance", "B/particle"):
        return f"{x:.3f}" if col == "acceptance" else f"{x:.2f}"
    return str(x)


def markdown(rows, columns=COLUMNS):
    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    lines += ["| " + " | ".join(_fmt(r, c) for c in columns) + " |" for r in rows]
    return "\n".join(lines)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    g = p.add_mutually_exclusive_group()
    g.add_argument("--quick", action="store_true", help="tiny sizes (N = 64, R = 16 reference), seconds")
    g.add_argument("--full", action="store_true", help="the full cartesian product (128 rows, hours here)")
    p.add_argument(
        "--work", type=float, default=None, help="timed accepted collisions per row (default 4e6; --quick 2e4)"
    )
    p.add_argument("--memory-gb", type=float, default=24.0, help="memory for the max N x R column (GB = 1e9 B)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", default=None, metavar="FILE", help="write the settings and rows as JSON")
    a = p.parse_args(argv)
    import granular_jax

    granular_jax.use_all_cores()  # one CPU device per core (before any JAX computation)
    mode = "quick" if a.quick else "full" if a.full else "default"
    work = a.work if a.work is not None else (2e4 if a.quick else 4e6)
    todo = plan(mode)
    t0 = time.perf_counter()
    load0 = os.getloadavg()
    rows = []
    for label, s in todo:
        rows.append(run_row(label, s, work=work, memory_bytes=a.memory_gb * 1e9, seed=a.seed))
        print(
            f"  [{len(rows)}/{len(todo)}] {label}: d={s['dim']} N={s['particles']} R={s['realisations']} "
            f"{s['dtype']} {s['scheme']}: {rows[-1]['accepted/s']:.3e} accepted/s",
            file=sys.stderr,
            flush=True,
        )
    wall = time.perf_counter() - t0
    import jax

    head = (
        f"DSMC heated steady state, alpha = {todo[0][1]['alpha']}, `bench` after compilation; mode {mode}; "
        f"{os.cpu_count()} CPUs ({jax.default_backend()}), load {load0[0]:.2f} -> {os.getloadavg()[0]:.2f}; "
        f"total wall {wall:.0f} s"
    )
    print(head)
    print()
    print(markdown(rows))
    out = {
        "mode": mode,
        "work": work,
        "memory_gb": a.memory_gb,
        "seed": a.seed,
        "cpus": os.cpu_count(),
        "backend": jax.default_backend(),
        "load_before": load0,
        "load_after": os.getloadavg(),
        "wall_s": wall,
        "reference": QUICK_REFERENCE if a.quick else REFERENCE,
        "columns": COLUMNS,
        "rows": rows,
    }
    if a.json:
        with open(a.json, "w") as f:
            json.dump(out, f, indent=1)
    return out


if __name__ == "__main__":
    main()
