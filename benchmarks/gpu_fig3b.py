"""Fig. 3(b) at the paper's scale on one GPU (issue 5): 10^5 realisations x 10^4 disks, alpha = 0.3.

    python benchmarks/gpu_fig3b.py                 # 1e5 x 1e4, sized for one H100 (80 GB)
    python benchmarks/gpu_fig3b.py --tiny          # 64 x 64 on a CPU in seconds (the tests run this)
    python benchmarks/gpu_fig3b.py --realisations 20000 --particles 10000 --devices all --json out.json

The programme of Fig. 3(b): the heated steady state (relaxed `--relax-tau`), a free-cooling window
(R = 0) down to T = F T_s (each realisation stopped at its own crossing and rescaled to exactly F),
then the drive with T_s = F; beta - 1 = sqrt(T_s / <T>) - 1 on `--outputs` points to `--tau-max`.

Timed separately, all after compilation (the loop and the synchronisation are compiled first on a
placeholder state of the run's shapes, for each (noise, crossing) configuration the programme uses):

- `setup_s`: host-side initial velocities and the transfer to the device(s);
- `compile_s`: those compilations;
- `calibration_s`: c of T_s = c xi^(4/3) and a2_s at this N (`--calibration-realisations` x
  `--calibration-tau`, after 3 tau of relaxation), or 0 with `--calibration FILE` (a JSON of an earlier
  run's "calibration");
- `run_s`: the programme itself (the issue's target: under 10 s on one H100 at the full size).

Memory at the full size: the state is (R, N, d + 1) float32 = 12 GB, the synchronisation makes a few
temporaries of that size; the host builds the initial velocities in float64 (16 GB of host memory).
Prints a summary; `--json FILE` writes every number (device name included).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np


def _peak(devices):
    out = []
    for d in devices:
        try:
            st = d.memory_stats() or {}
        except Exception:  # noqa: BLE001
            st = {}
        if "peak_bytes_in_use" in st:
            out.append(int(st["peak_bytes_in_use"]))
    return sum(out) if out else None


def precompile(runner, configs):
    """Compile the loop and the synchronisation for each (xi2 > 0, crossing) on a placeholder state
    of the runner's shapes (the runner's own state, clocks and counters are left as they were)."""
    import jax.numpy as jnp

    from granular_jax.dsmc import engine, rng
    from granular_jax.dsmc.state import new_ensemble

    R, Rp, N, d, dt = runner.R, runner.Rp, runner.N, runner.dim, runner.np_dtype  # Rp: with the idle padding
    saved = (runner.state, runner.scale, runner.t0, runner.xi2, runner.candidates, runner.T, runner.a2)
    v = jnp.broadcast_to(jnp.where(jnp.arange(N) % 2 == 0, 1.0, -1.0).astype(dt)[None, :, None], (Rp, N, d))
    st = new_ensemble(v, rng.realisation_keys(0, 0, Rp), jnp.full((Rp,), 7.0, dt), runner.block)
    st = engine.eqx_replace(st, t=jnp.full((Rp,), 1.0, dt))
    runner.state = runner._place(st)
    runner.scale, runner.t0, runner.T = np.ones(R), np.zeros(R), np.ones(R)
    for xi2, crossing in configs:
        runner.set_drive(xi2)
        runner.start_stage()
        runner.run_until(0.0, crossing=crossing, T_cross=0.5 if crossing else None)  # zero candidates
        runner.sync(0.0)
    np.asarray(runner.state.t)
    del st, v
    (runner.state, runner.scale, runner.t0, runner.xi2, runner.candidates, runner.T, runner.a2) = saved


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--alpha", type=float, default=0.3)
    p.add_argument("--particles", type=int, default=10_000)
    p.add_argument("--realisations", type=int, default=100_000)
    p.add_argument("--temperature-change", type=float, default=0.01, help="F (default 0.01)")
    p.add_argument("--tau-max", type=float, default=1.5)
    p.add_argument("--outputs", type=int, default=31)
    p.add_argument("--relax-tau", type=float, default=3.0)
    p.add_argument("--calibration-realisations", type=int, default=16384)
    p.add_argument("--calibration-tau", type=float, default=2.0)
    p.add_argument("--calibration", default=None, metavar="FILE", help="reuse the calibration of an earlier --json")
    p.add_argument("--dtype", default="float32")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--chunk", type=int, default=1_000_000, help="loop iterations per device call")
    p.add_argument("--devices", default="one", help="'one' (default) or 'all': shard the realisations")
    p.add_argument("--tiny", action="store_true", help="64 x 64, short programme: seconds on a CPU")
    p.add_argument("--json", default=None, metavar="FILE")
    a = p.parse_args(argv)
    import granular_jax

    granular_jax.use_all_cores()  # one CPU device per core (before any JAX computation)
    if a.tiny:
        a.particles, a.realisations, a.tau_max, a.outputs, a.relax_tau = 64, 64, 0.6, 7, 0.5
        a.calibration_realisations, a.calibration_tau, a.temperature_change = 64, 1.0, 0.5

    import jax

    from granular_jax.dsmc.calibration import calibrate
    from granular_jax.dsmc.run import execute, kovacs_result
    from granular_jax.dsmc.runner import Runner
    from granular_jax.programme import kovacs_programme

    devices = jax.devices() if a.devices == "all" else jax.devices()[:1]
    dev0 = jax.devices()[0]
    info = {
        "backend": jax.default_backend(),
        "device_kind": dev0.device_kind,
        "device_count": len(jax.devices()),
        "sharded_over": len(devices),
        "jax": jax.__version__,
    }
    prog = kovacs_programme(
        "cooling",
        0.0,
        temperature_change=a.temperature_change,
        tau_max=a.tau_max,
        n_outputs=a.outputs,
        relax_tau=a.relax_tau,
    )

    t0 = time.perf_counter()
    if a.calibration:
        with open(a.calibration) as f:
            cal = json.load(f)["calibration"]
    else:
        cal = calibrate(
            alpha=a.alpha,
            dim=2,
            particles=a.particles,
            dtype=a.dtype,
            realisations=a.calibration_realisations,
            tau=a.calibration_tau,
            relax_tau=3.0 if not a.tiny else 0.5,
            progress=False,
        )
    calibration_s = time.perf_counter() - t0 if not a.calibration else 0.0

    t0 = time.perf_counter()
    r = Runner(
        alpha=a.alpha,
        dim=2,
        particles=a.particles,
        realisations=a.realisations,
        seed=a.seed,
        dtype=a.dtype,
        chunk=a.chunk,
        progress=False,
        devices=devices,
    )
    t_r = time.perf_counter() - t0
    t0 = time.perf_counter()
    precompile(r, [(1.0, 0), (0.0, -1)])  # relax and final stages (noise, no crossing); the window (xi = 0, crossing)
    compile_s = time.perf_counter() - t0

    # execute() builds the initial velocities itself: time them apart from the run
    init = r.init_velocities
    setup = {"s": t_r}

    def timed_init(*args, **kw):
        s = time.perf_counter()
        init(*args, **kw)
        np.asarray(r.state.t)
        setup["s"] += time.perf_counter() - s

    r.init_velocities = timed_init
    from granular_jax.dsmc.engine import trace_counts

    traces0 = sum(trace_counts().values())
    t0 = time.perf_counter()
    records = execute(prog, r, cal["c"])
    run_s = time.perf_counter() - t0 - (setup["s"] - t_r)
    traces_during_run = sum(trace_counts().values()) - traces0  # > 0: run_s includes a compilation
    res = kovacs_result(records[-1], prog, r, cal, n_boot=100)
    ex = res.extremum
    sn = abs(ex["beta_minus_1"]) / ex["beta_minus_1_err"] if ex.get("beta_minus_1_err") else None
    out = {
        **info,
        "alpha": a.alpha,
        "particles": a.particles,
        "realisations": a.realisations,
        "F": a.temperature_change,
        "tau_max": a.tau_max,
        "outputs": a.outputs,
        "relax_tau": a.relax_tau,
        "dtype": a.dtype,
        "seed": a.seed,
        "setup_s": setup["s"],
        "compile_s": compile_s,
        "calibration_s": calibration_s,
        "run_s": run_s,
        "traces_during_run": traces_during_run,
        "candidate_slots": r.candidates,
        "extremum": ex,
        "signal_to_noise": sn,
        "calibration": {k: cal[k] for k in ("c", "c_err", "a2_steady", "a2_steady_err")},
        "A2_ini": res.A2_ini,
        "tau": res.tau.tolist(),
        "beta_minus_1": res.beta_minus_1.tolist(),
        "beta_minus_1_err": res.beta_minus_1_err.tolist(),
        "majorant_violations": r.majorant_violations(),
        "peak_memory_bytes": _peak(devices),
    }
    print(
        f"Fig. 3(b): alpha={a.alpha}, {a.realisations} x {a.particles} disks, F={a.temperature_change}, "
        f"{info['backend']} ({info['device_kind']}) x {info['sharded_over']}"
    )
    print(
        f"  setup {out['setup_s']:.2f} s, compile {compile_s:.2f} s, calibration {calibration_s:.2f} s, "
        f"run {run_s:.2f} s (after compilation)"
    )
    if ex.get("beta_minus_1") is not None:
        print(
            f"  extremum beta-1 = {ex['beta_minus_1']:.3e} +- {ex['beta_minus_1_err']:.2e} at tau = {ex['tau']:.3f}"
            f"  (signal/noise {sn:.1f})"
        )
    if out["peak_memory_bytes"]:
        print(f"  peak device memory {out['peak_memory_bytes'] / 2**30:.2f} GiB")
    if a.json:
        from granular_jax.result import to_json_value

        with open(a.json, "w") as f:
            json.dump(to_json_value(out), f, indent=1, allow_nan=False)
    return out


if __name__ == "__main__":
    sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
    main()
