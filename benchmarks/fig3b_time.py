"""Time to result: Fig. 3(b) at its default flags, calibration included (issue 11 target: S/N >= 10 in <= 2 min).

    python benchmarks/fig3b_time.py                    # the issue's command: N = 1024, 16384 realisations
    python benchmarks/fig3b_time.py --realisations 2048 --json
    python benchmarks/fig3b_time.py --xla-cache DIR    # XLA's compiled programs from DIR (a second run: warm)

Runs, as a user would, in a fresh process with an empty calibration cache (a temporary
GRANULAR_JAX_CACHE), the one command

    granular-jax kovacs --alpha 0.3 --engine dsmc --protocol cooling --temperature-ratio 0
        --temperature-change 0.01 --particles 1024 --realisations 16384 --tau-max 1 --outputs 41 --json

and prints its wall time (compilation and calibration included), the extremum's beta - 1 with its error
and S/N, the calibration's share of that error (c_err/(2c) against beta_minus_1_err), the majorant
violations, and the machine's load before and after. Nothing is timed inside the package: the clock is
this script's, around the subprocess. By default XLA's compilation cache lives in that temporary
directory too (granular_jax.compile_cache), so the run compiles everything, as a new user's first run
does; `--xla-cache DIR` keeps it in DIR instead (JAX_COMPILATION_CACHE_DIR), so that a second run with the
same DIR shows the time without the compiling, the calibration still computed afresh.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--particles", type=int, default=1024)
    p.add_argument("--realisations", type=int, default=16384)
    p.add_argument("--json", action="store_true")
    p.add_argument("--xla-cache", metavar="DIR", help="XLA compilation cache directory (default: a fresh one)")
    a = p.parse_args(argv)
    cmd = [
        sys.executable,
        "-m",
        "granular_jax",
        "kovacs",
        "--alpha",
        "0.3",
        "--engine",
        "dsmc",
        "--protocol",
        "cooling",
        "--temperature-ratio",
        "0",
        "--temperature-change",
        "0.01",
        "--particles",
        str(a.particles),
        "--realisations",
        str(a.realisations),
        "--tau-max",
        "1",
        "--outputs",
        "41",
        "--json",
        "--no-progress",
    ]
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, GRANULAR_JAX_CACHE=cache)
        env.pop("XLA_FLAGS", None)  # the defaults a new user gets
        env.pop("JAX_COMPILATION_CACHE_DIR", None)
        if a.xla_cache:
            env["JAX_COMPILATION_CACHE_DIR"] = os.path.abspath(a.xla_cache)
            env["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"] = "0.5"  # the package's own threshold
        load0 = os.getloadavg()
        t0 = time.perf_counter()
        out = subprocess.run(cmd, env=env, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        load1 = os.getloadavg()
    if out.returncode != 0:
        sys.stderr.write(out.stderr)
        raise SystemExit(out.returncode)
    r = json.loads(out.stdout)
    ext = r["extremum"]
    cal = r["calibration"]
    b, be = ext["beta_minus_1"], ext["beta_minus_1_err"]
    cal_part = cal["c_err"] / (2 * cal["c"])
    res = {
        "command": " ".join(cmd[2:]),
        "wall_s": wall,
        "extremum_tau": ext["tau"],
        "beta_minus_1": b,
        "beta_minus_1_err": be,
        "signal_to_noise": abs(b) / be if be else None,
        "calibration_c_err_over_2c": cal_part,
        "run_error_without_calibration": (be**2 - cal_part**2) ** 0.5 if be > cal_part else None,
        "majorant_violations": r.get("majorant_violations"),
        "candidates": r.get("candidates"),
        "load_before": load0,
        "load_after": load1,
        "cpus": os.cpu_count(),
        "xla_cache": a.xla_cache,
    }
    if a.json:
        print(json.dumps(res))
        return res
    print(f"Fig. 3(b): {res['command']}")
    xla = f"XLA cache {a.xla_cache}" if a.xla_cache else "empty XLA cache"
    print(f"  wall (fresh process, empty calibration cache, {xla})  {wall:.1f} s")
    print(f"  extremum  tau = {ext['tau']:.3f}   beta - 1 = {b:.3e} +- {be:.2e}   S/N = {res['signal_to_noise']:.1f}")
    print(f"  calibration c_err/(2c) = {cal_part:.2e}  (run's own error {res['run_error_without_calibration']:.2e})")
    print(
        f"  majorant violations {res['majorant_violations']}; load {load0[0]:.2f} -> {load1[0]:.2f} "
        f"on {res['cpus']} CPUs"
    )
    return res


if __name__ == "__main__":
    main()
