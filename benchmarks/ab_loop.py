"""The candidate loop of two versions side by side in one process: a git revision against the working tree.

    python benchmarks/ab_loop.py --base HEAD~1                  # 504 x 1024 disks, K from N, 24 windows
    python benchmarks/ab_loop.py --base HEAD --K 1,8            # the same code at two block sizes
    taskset -c 0 python benchmarks/ab_loop.py --base v0 --particles 10000 --realisations 64

Why one process: on a shared VM the same command varies by +-15% from run to run and the machine's speed
drifts over minutes, so a change of a few percent is invisible between separate runs. Here the base
revision's `granular_jax` is exported (`git archive`) into a temporary directory under another name and
both Runners step the same heated steady state (Maxwellian at T_s(1), xi = 1, outputs every 0.25 tau,
one device, this process), alternately, in short windows of `--outputs` outputs; the table gives CPU
nanoseconds per candidate (min, first quartile, median over the windows) and the ratio. Pin the process
to one core (`taskset -c 0`) for the loop's own cost. Both versions must share the Runner interface used
here (processes=1, run_until, sync, counts).
"""

from __future__ import annotations

import argparse
import importlib
import os
import statistics
import subprocess
import sys
import tempfile
import time


def _export(rev: str, dest: str) -> str:
    """granular_jax at `rev` as package `gj_base` under `dest`."""
    root = subprocess.run(["git", "rev-parse", "--show-toplevel"], capture_output=True, text=True, check=True).stdout
    archive = subprocess.run(
        ["git", "-C", root.strip(), "archive", rev, "granular_jax"], capture_output=True, check=True
    ).stdout
    subprocess.run(["tar", "-x", "-C", dest], input=archive, check=True)
    os.rename(os.path.join(dest, "granular_jax"), os.path.join(dest, "gj_base"))
    return "gj_base"


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--base", required=True, help="git revision to compare the working tree against")
    p.add_argument("--K", default="-", help="candidates per step, base,new (e.g. 1,8; '-' = default_block)")
    p.add_argument("--particles", type=int, default=1024)
    p.add_argument("--realisations", type=int, default=504)
    p.add_argument("--dim", type=int, default=2)
    p.add_argument("--windows", type=int, default=24)
    p.add_argument("--outputs", type=int, default=2, help="outputs per timed window")
    a = p.parse_args(argv)
    ks = [None if k in ("-", "") else int(k) for k in (a.K.split(",") * 2)[:2]]
    with tempfile.TemporaryDirectory() as tmp:
        sys.path.insert(0, tmp)
        base = importlib.import_module(_export(a.base, tmp))
        import granular_jax
        from granular_jax import theory

        Ts = float(theory.steady_temperature(1.0, 0.3, a.dim))
        dt_out = 0.25 * float(theory.t_of_tau(1.0, Ts, 0.3, a.dim))
        runners = []
        for pkg, K in ((base, ks[0]), (granular_jax, ks[1])):
            mk = importlib.import_module(pkg.__name__ + ".dsmc.processes").make_runner
            r = mk(
                processes=1,
                alpha=0.3,
                dim=a.dim,
                particles=a.particles,
                realisations=a.realisations,
                seed=0,
                dtype="float32",
                scheme="lazy",
                chunk=20000,
                progress=False,
                devices=None,
                group_size=None,
                candidates_per_step=K,
            )
            r.init_velocities("maxwellian", T=Ts)
            r.set_drive(1.0)
            r.start_stage()
            r.run_until(dt_out)  # compiles, then one output of warm-up
            r.sync(dt_out)
            runners.append([r, dt_out])
        ns = ([], [])
        load0 = os.getloadavg()[0]
        for w in range(a.windows):
            for k in (0, 1) if w % 2 == 0 else (1, 0):  # alternate which goes first
                r, t = runners[k]
                c0 = r.counts()[0]
                p0 = time.process_time()
                for _ in range(a.outputs):
                    t += dt_out
                    r.run_until(t)
                    r.sync(t)
                ns[k].append(1e9 * (time.process_time() - p0) / (r.counts()[0] - c0))
                runners[k][1] = t
    load1 = os.getloadavg()[0]
    print(
        f"N = {a.particles}, R = {a.realisations}, d = {a.dim}, K = {a.K}; {a.windows} windows of {a.outputs} "
        f"outputs; load {load0:.2f} -> {load1:.2f}"
    )
    print(f"{'':10s} {'min':>8s} {'q25':>8s} {'median':>8s}   CPU ns per candidate")
    q = []
    for name, x in (("base " + a.base, ns[0]), ("working", ns[1])):
        s = sorted(x)
        q.append((s[0], s[len(s) // 4], statistics.median(s)))
        print(f"{name[:10]:10s} {q[-1][0]:8.1f} {q[-1][1]:8.1f} {q[-1][2]:8.1f}")
    print(f"{'ratio':10s} {q[1][0] / q[0][0]:8.3f} {q[1][1] / q[0][1]:8.3f} {q[1][2] / q[0][2]:8.3f}   working / base")


if __name__ == "__main__":
    main()
