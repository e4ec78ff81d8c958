"""Throughput of the DSMC engine in the heated steady state (issue 5), behind `granular-jax bench` (cli/dsmc.py).

`bench(...)` runs the engine exactly as `steady` does (Maxwellian at T_s(1.11), xi = 1, lazy noise by
default, a synchronisation and output every `dtau` of the rescaled time (1.18)), and times it after
compilation:

1. compile: the candidate loop and the synchronisation are traced and compiled with zero candidates
   (`compile_seconds`, wall time; near 0 when this process, or JAX's persistent compilation cache,
   already holds them for these shapes and settings);
2. warm-up: `relax_collisions` collisions per particle (majorant adaptation, relaxation of a2);
3. timed: `collisions` collisions per particle with outputs every `dtau` (the syncs are included;
   `sync_seconds` is their part, `sync_share` its fraction of the timed wall).

Counts come from the engine's own per-realisation counters (`n_cand`, `n_acc`), so idle realisations
waiting for the others at an output are not counted as candidates. `a2`, `a2_err` are the
per-realisation estimator time-averaged over the timed outputs, error across realisations.

`peak_memory_bytes`: the device's `peak_bytes_in_use` where the backend reports it (GPU); on CPU, where
it does not, the process's peak resident set size (`ru_maxrss`), which includes Python, JAX and XLA
themselves. `state_bytes` is the ensemble's own size (all arrays of the carried state).

The machine may be shared: `cpu_seconds` (process CPU time of the timed part) is reported next to
`seconds` (wall).
"""

from __future__ import annotations

import math
import sys
import time

import jax
import numpy as np

from .. import theory
from ..measurements import BenchResult
from ..precision import float64
from .collisions import beta1
from .processes import make_runner

__all__ = ["bench"]


def _peak_memory(devices):
    peaks = []
    for dev in devices:
        try:
            st = dev.memory_stats()
        except Exception:  # noqa: BLE001 - backends without stats raise or return None
            st = None
        if st and "peak_bytes_in_use" in st:
            peaks.append(int(st["peak_bytes_in_use"]))
    if peaks:
        return sum(peaks), "device peak_bytes_in_use"
    try:
        import resource
    except ImportError:  # not on POSIX
        return None, "unavailable"
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return int(rss * (1 if sys.platform == "darwin" else 1024)), "process peak RSS (ru_maxrss)"


def _cpu_seconds(r):
    """CPU seconds of the processes running `r`: this one, or its workers (summed)."""
    return r.cpu_seconds() if hasattr(r, "processes") else time.process_time()


@float64
def bench(
    *,
    alpha=0.3,
    dim=2,
    particles=1024,
    realisations=1000,
    dtype="float32",
    seed=0,
    scheme="lazy",
    collisions=4.0,
    relax_collisions=4.0,
    dtau=0.25,
    chunk=20000,
    devices=None,
    group_size=None,
    candidates_per_step=None,
    processes=None,
) -> BenchResult:
    """Candidates and accepted collisions per wall-clock second of the engine in the heated steady state.

    `collisions`, `relax_collisions`: timed and warm-up lengths in collisions per particle (at the
    theoretical collision frequency of T_s); `dtau`: output interval in tau (1.18), as `steady`.
    `devices`, `group_size`, `candidates_per_step`, `processes`: passed to `Runner` (None: every local device,
    groups sized to the cache, K from N; worker processes as `run_programme`'s default).
    With worker processes the CPU seconds and the peak memory are theirs (summed).
    Returns a `BenchResult` (fields: the module docstring and the type's).
    """
    t_build = time.perf_counter()
    r = make_runner(  # the engine's construction checks alpha, dim, N, R, dtype and scheme, once
        processes=processes,
        alpha=alpha,
        dim=dim,
        particles=particles,
        realisations=realisations,
        seed=seed,
        dtype=dtype,
        scheme=scheme,
        chunk=chunk,
        progress=False,
        devices=devices,
        group_size=group_size,
        candidates_per_step=candidates_per_step,
    )
    alpha = r.alpha
    if alpha >= 1:
        raise ValueError("alpha must be < 1 for a heated steady state (an elastic driven gas heats forever)")
    for name, x in (("collisions", collisions), ("dtau", dtau)):
        if not (x > 0 and math.isfinite(x)):
            raise ValueError(f"{name} must be > 0, got {x}")
    if not (relax_collisions >= 0 and math.isfinite(relax_collisions)):
        raise ValueError(f"relax-collisions must be >= 0, got {relax_collisions}")
    Ts = float(theory.steady_temperature(1.0, alpha, dim))
    # collision frequency beta1 <|g|> of a Maxwellian at T_s (<|g|> = 2 sqrt(T) Gamma((d+1)/2) / Gamma(d/2))
    nu = beta1(dim) * 2 * math.sqrt(Ts) * math.gamma((dim + 1) / 2) / math.gamma(dim / 2)
    t_of_tau = float(theory.t_of_tau(1.0, Ts, alpha, dim))  # t per unit tau, (1.18)
    dt_out = dtau * t_of_tau

    r.init_velocities("maxwellian", T=Ts)
    r.set_drive(1.0)
    r.start_stage()
    setup_seconds = time.perf_counter() - t_build

    t0 = time.perf_counter()
    r.run_until(0.0)  # zero candidates: compiles the loop
    r.sync(0.0)  # compiles the synchronisation (a sync at t = 0 changes nothing physical)
    compile_seconds = time.perf_counter() - t0

    r.start_stage()
    t_relax = relax_collisions / nu
    k = 0
    while (k + 1) * dt_out <= t_relax * (1 + 1e-12):
        k += 1
        r.run_until(k * dt_out)
        r.sync(k * dt_out)
    t_start = k * dt_out
    n_out = max(1, int(math.ceil(collisions / nu / dt_out)))
    c0, a0 = r.counts()
    a2s, Tsamp = [], []
    w0, p0 = time.perf_counter(), _cpu_seconds(r)
    sync_seconds = 0.0
    for m in range(1, n_out + 1):
        t = t_start + m * dt_out
        r.run_until(t)  # returns once the loop has stopped (it reads the loop's "more" flag)
        s0 = time.perf_counter()
        o = r.sync(t)  # returns host arrays: the synchronisation has finished
        sync_seconds += time.perf_counter() - s0
        a2s.append(o["a2"])
        Tsamp.append(o["T"])
    seconds = time.perf_counter() - w0  # (sync returns host arrays: the loop has finished)
    cpu_seconds = _cpu_seconds(r) - p0
    c1, a1 = r.counts()
    cand, acc = c1 - c0, a1 - a0
    a2r = np.mean(np.asarray(a2s), axis=0)
    Tr = np.mean(np.asarray(Tsamp), axis=0)
    R = realisations
    err = (lambda x: float(np.std(x, ddof=1) / math.sqrt(R))) if R > 1 else (lambda x: None)
    pooled = hasattr(r, "processes")
    peak, peak_kind = r.peak_rss() if pooled else _peak_memory(r.devices)
    state_bytes = (
        r.state_bytes() if pooled else int(sum(np.asarray(x).nbytes for x in jax.tree_util.tree_leaves(r.state)))
    )
    return BenchResult(
        candidates_per_s=cand / seconds,
        collisions_per_s=acc / seconds,
        seconds=seconds,
        sync_seconds=sync_seconds,  # flush, centring, moments, renormalisation at the outputs
        sync_share=sync_seconds / seconds if seconds > 0 else None,
        compile_seconds=compile_seconds,
        peak_memory_bytes=peak,
        peak_memory_kind=peak_kind,
        state_bytes=state_bytes,
        cpu_seconds=cpu_seconds,
        candidates_per_cpu_s=cand / cpu_seconds if cpu_seconds > 0 else None,
        collisions_per_cpu_s=acc / cpu_seconds if cpu_seconds > 0 else None,
        candidates=cand,
        collisions=acc,
        acceptance=acc / cand if cand else None,
        collisions_per_particle=2.0 * acc / (particles * R),
        setup_seconds=setup_seconds,
        a2=float(a2r.mean()),
        a2_err=err(a2r),
        T_over_Ts_theory=float(Tr.mean() / Ts),
        T_err=None if R < 2 else err(Tr) / Ts,
        majorant_violations=r.majorant_violations(),
        alpha=alpha,
        dim=dim,
        particles=particles,
        realisations=R,
        dtype=dtype,
        seed=seed,
        scheme=scheme,
        timed_collisions_per_particle=collisions,
        relax_collisions_per_particle=relax_collisions,
        dtau=dtau,
        outputs=n_out,
        devices=[str(d) for d in r.devices],
        group_size=r.group_size,
        groups_per_device=r.groups,
        candidates_per_step=r.block,
        backend=jax.default_backend(),
        processes=getattr(r, "processes", 1),
    )
