"""The package's worker processes against one process with a device per core, and against independent pinned processes.

    python benchmarks/pinned_processes.py                 # d=2, alpha=0.3, N=1024, 1000 realisations, 3 rounds
    python benchmarks/pinned_processes.py --quick         # N=256, 64 realisations: seconds

Why: a profile of the candidate loop (docs/performance.md, "Where the time goes") shows XLA:CPU
splitting the step's gather and scatter (the two particles' rows of the (R, N, d + 1) state) into two
parallel tasks on its intra-op thread pool, shared by every device of a process, so the devices'
loops interleave on both cores and read each other's caches; a process whose every thread is pinned to
one core has no such split. Since issue 11 a large run therefore uses worker processes by default
(`granular_jax.dsmc.processes`). Three configurations, side by side and alternating:
(a) one process with one device per core (`--processes 1` after `granular_jax.use_all_cores()`), all
realisations sharded over the devices; (b) the package's default, its pinned worker processes, one per
core, each with its block of the realisations (results bit-identical to (a)); (c) independent
single-device processes, one per core, pinned with `os.sched_setaffinity` before JAX starts, each running
1/P of the realisations by itself (seed + k: a throughput measurement, the ideal (b) approaches).
The processes compile and warm up first, then start their timed runs together; the rate of (c) is the
sum of their accepted collisions over the longest timed wall. Linux only (`sched_setaffinity`).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

IN_PROCESS = "one process, a device per core (--processes 1)"
WORKERS = "worker processes (the default)"
PINNED = "independent pinned processes"


def _child(a):
    """Run in a subprocess: compile, say ready, wait for 'go' on stdin, run the timed bench, print JSON."""
    if a.pin is not None:
        os.sched_setaffinity(0, {a.pin})  # before JAX starts: every thread it makes inherits the mask
    import jax

    import granular_jax
    from granular_jax.dsmc.bench import bench

    if a.pin is None:
        granular_jax.use_all_cores()
    kw = dict(alpha=a.alpha, dim=a.dim, particles=a.particles, realisations=a.realisations, seed=a.seed)
    # the package's worker processes, one per core (as its default for a large run), or this process only
    kw["processes"] = len(os.sched_getaffinity(0)) if a.workers else 1
    bench(**kw, collisions=0.05, relax_collisions=0.05)  # compiles the loop and the sync
    print("ready", flush=True)
    sys.stdin.readline()
    r = bench(**kw, collisions=a.collisions, relax_collisions=a.relax)
    r = {**r, "devices_in_process": len(jax.devices())}  # results are immutable: a dict with it added
    print(
        json.dumps(
            {
                k: r[k]
                for k in (
                    "candidates_per_s",
                    "collisions_per_s",
                    "seconds",
                    "cpu_seconds",
                    "a2",
                    "a2_err",
                    "devices",
                    "devices_in_process",
                )
            }
        ),
        flush=True,
    )


def _launch(args, pin, realisations, seed, workers=False):
    cmd = [
        sys.executable,
        os.path.abspath(__file__),
        "--child",
        "--alpha",
        str(args.alpha),
        "--dim",
        str(args.dim),
        "--particles",
        str(args.particles),
        "--realisations",
        str(realisations),
        "--seed",
        str(seed),
        "--collisions",
        str(args.collisions),
        "--relax",
        str(args.relax),
    ]
    if pin is not None:
        cmd += ["--pin", str(pin)]
    if workers:
        cmd += ["--workers"]
    env = dict(os.environ)
    if pin is not None:
        env["XLA_FLAGS"] = (env.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=1").strip()
        env["GRANULAR_JAX_CORES_HINT"] = "0"
    return subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=env)


def _round(args, cores, config):
    """One configuration: returns (accepted/s, candidates/s, timed wall, a2 list)."""
    if config == PINNED:
        share = [args.realisations // len(cores) + (k < args.realisations % len(cores)) for k in range(len(cores))]
        procs = [_launch(args, c, share[k], args.seed + k) for k, c in enumerate(cores)]
    else:
        procs = [_launch(args, None, args.realisations, args.seed, workers=config == WORKERS)]
    for p in procs:
        line = p.stdout.readline()
        if line.strip() != "ready":
            raise RuntimeError(f"a benchmark process failed before its timed run: {line!r}")
    for p in procs:
        p.stdin.write("go\n")
        p.stdin.flush()
    out = []
    for p in procs:
        text, _ = p.communicate()
        if p.returncode:
            raise RuntimeError(f"a benchmark process exited with {p.returncode}")
        out.append(json.loads(text.strip().splitlines()[-1]))
    wall = max(o["seconds"] for o in out)
    acc = sum(o["collisions_per_s"] * o["seconds"] for o in out) / wall
    cand = sum(o["candidates_per_s"] * o["seconds"] for o in out) / wall
    return acc, cand, wall, [o["a2"] for o in out]


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--alpha", type=float, default=0.3)
    p.add_argument("--dim", type=int, default=2)
    p.add_argument("--particles", type=int, default=1024)
    p.add_argument("--realisations", type=int, default=1000)
    p.add_argument("--collisions", type=float, default=6.0, help="timed collisions per particle")
    p.add_argument("--relax", type=float, default=2.0, help="warm-up collisions per particle")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--rounds", type=int, default=3, help="alternating rounds of the two configurations")
    p.add_argument("--quick", action="store_true", help="N=256, 64 realisations, 1 + 1 collisions, 1 round")
    p.add_argument("--json", action="store_true")
    p.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--pin", type=int, default=None, help=argparse.SUPPRESS)
    p.add_argument("--workers", action="store_true", help=argparse.SUPPRESS)
    a = p.parse_args(argv)
    if a.child:
        return _child(a)
    if not hasattr(os, "sched_setaffinity"):
        p.error("pinning needs os.sched_setaffinity (Linux)")
    if a.quick:
        a.particles, a.realisations, a.collisions, a.relax, a.rounds = 256, 64, 1.0, 1.0, 1
    if a.rounds < 1:
        p.error(f"--rounds must be >= 1, got {a.rounds}")
    cores = sorted(os.sched_getaffinity(0))
    rows = []
    for k in range(a.rounds):
        for config in (IN_PROCESS, WORKERS, PINNED):
            load = os.getloadavg()[0]
            acc, cand, wall, a2 = _round(a, cores, config)
            rows.append(
                dict(
                    round=k,
                    config=config,
                    processes=1 if config == IN_PROCESS else len(cores),
                    accepted_per_s=acc,
                    candidates_per_s=cand,
                    timed_wall_s=wall,
                    load=load,
                    a2=a2,
                )
            )
    best = {c: max(r["accepted_per_s"] for r in rows if r["config"] == c) for c in {r["config"] for r in rows}}
    summary = dict(
        cores=len(cores),
        particles=a.particles,
        realisations=a.realisations,
        dim=a.dim,
        alpha=a.alpha,
        rows=rows,
        best=best,
        ratio_best=best[PINNED] / best[IN_PROCESS],
        ratio_workers=best[WORKERS] / best[IN_PROCESS],
        workers_of_pinned=best[WORKERS] / best[PINNED],
        date=time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
    )
    if a.json:
        print(json.dumps(summary, indent=1))
        return 0
    print(
        f"heated steady state, d = {a.dim}, alpha = {a.alpha}, N = {a.particles}, {a.realisations} realisations, "
        f"{len(cores)} cores, {summary['date']}"
    )
    print("| round | configuration | processes | accepted/s | candidates/s | timed wall s | load |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        print(
            f"| {r['round']} | {r['config']} | {r['processes']} | {r['accepted_per_s']:.3g} | "
            f"{r['candidates_per_s']:.3g} | {r['timed_wall_s']:.2f} | {r['load']:.2f} |"
        )
    print(
        f"best of {a.rounds}: workers / one process = {summary['ratio_workers']:.2f}, pinned / one process = "
        f"{summary['ratio_best']:.2f}, workers / pinned = {summary['workers_of_pinned']:.2f}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
