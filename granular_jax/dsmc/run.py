"""Run a driving programme (`granular_jax.programme`) with ensemble DSMC.

It builds a `Runner` and a `DSMCEngine` (`granular_jax.dsmc.backend`: the programme's semantics for DSMC),
calibrates T_s = c xi^(4/3) where the programme has a drive, runs the programme through the one interpreter
(`granular_jax.interpreter`) and reports its final stage as a `KovacsResult` with errors.
"""

from __future__ import annotations

import time

import numpy as np

from .. import theory
from ..interpreter import run_stages, t_w_of
from ..precision import float64
from ..programme import (
    Drive,
    Programme,
    ProgrammeError,
    SteadyState,
)
from ..result import KovacsResult
from . import observables as obs
from .backend import DSMCEngine
from .calibration import calibrate
from .energy_balance import controlled_temperatures, kick_start_mean
from .ensemble import kovacs_statistics
from .processes import make_runner
from .runner import Runner

__all__ = ["run_programme", "execute", "kovacs_result", "calibration_of", "finish"]


@float64
def execute(programme: Programme, runner: Runner, c: float | None, calibration_at=None):
    """Run `programme` on `runner` (already constructed) through the one interpreter, with T_s = c xi^(4/3).

    Returns one record per stage run (the inserted relaxation of a `SteadyState` first):
    {"name", "T_s", "t", "T" (R, K), "a2" (R, K), "a3" (R, K), "s" (R, K), "gs2" (R, K), "gq" (R, K),
    "t_end" (R,), "a2_start" (R,), "a3_start" (R,), "T_start" (R,), "xi2", "inserted"} (outputs only; see
    `granular_jax.dsmc.backend` for the programme's semantics)."""
    return run_stages(programme, DSMCEngine(runner, c, calibration_at))


def _get_calibration(calibration, *, alpha, dim, particles, scheme, dtype, progress, thermostat=None, **cal_kw):
    if alpha >= 1:
        return None
    if calibration is None:
        calibration = calibrate(
            alpha=alpha,
            dim=dim,
            particles=particles,
            scheme=scheme,
            dtype=dtype,
            progress=progress,
            thermostat=thermostat,
            **cal_kw,
        )
    for k in ("c", "c_err", "a2_steady", "a2_steady_err"):
        if k not in calibration:
            raise ValueError(f"calibration must give {k}")
    return dict(calibration)


@float64
def run_programme(
    programme: Programme,
    *,
    alpha,
    dim,
    particles,
    realisations,
    key_seed=0,
    dtype="float32",
    scheme="lazy",
    calibration=None,
    calibration_realisations=None,
    calibration_tau=None,
    chunk=20000,
    progress=None,
    out=None,
    n_boot=100,
    first_realisation=0,
    devices=None,
    group_size=None,
    candidates_per_step=None,
    thermostat=None,
    processes=None,
    control_variates=True,
    start_control=True,
) -> KovacsResult:
    """Run a Kovacs-type programme with DSMC and return the final stage's outputs as a `KovacsResult`.

    **Arguments:**

    - `programme`: e.g. `kovacs_programme(...)`; the final stage's drive sets T_s of beta, Eq. (1.12),
      and its outputs the grid (tau of (1.18) with zeta0 of (1.8)).
    - `alpha`, `dim` (2 or 3), `particles` N >= 2, `realisations` >= 1, `key_seed`, `dtype`.
    - `scheme`: "lazy" (exact noise, default) or "kicks" (the paper's).
    - `calibration`: {c, c_err, a2_steady, a2_steady_err} to reuse; measured (and cached) otherwise, with
      `calibration_realisations` (default `calibration.realisations_for_run(realisations)`: at least 256,
      and enough that c_err/(2c) stays under ~0.4 x the run's own error of beta - 1 at the extremum) and
      `calibration_tau`.
    - `out`: path to save the run (`granular_jax.dsmc.io`).
    - `devices`: None (every local device: on a CPU one per core after `granular_jax.use_all_cores()`)
      or a list of JAX devices to split the realisations over; `group_size`: realisations stepped
      together on a device (default sized to the cache). Per-realisation results are identical whatever
      the devices, the group size or the realisation count. `candidates_per_step`: K of the exact block
      scheme (default `runner.default_block(N, dim)`; every K runs the same one-pair process).
    - `processes`: worker processes, one per core, each with its block of the realisations (None: one per
      core on a CPU for a large run, else this process; `granular_jax.dsmc.processes`); 1 = this process.
      Results are bit-identical whatever the choice.
    - `thermostat`: a `granular_jax.thermostats.Thermostat` (default white noise; docs/thermostats.md). With
      drag, each drive's T_s is calibrated where the programme first sets it (cached), and the result's
      calibration is the final drive's.

    - `control_variates`: <T> of each output with the final stage's heating fluctuation (white thermostat)
      and collisional noise as control variates (`granular_jax.dsmc.energy_balance`: zero mean, so the same
      expectation; the variance of beta - 1 at a hump's extremum falls to 0.1-0.2 of the plain one,
      docs/dsmc.md); False: the plain mean. `start_control`: after an R = inf kick also T(t_w) - F
      (`energy_balance.kick_start_mean`; False: the noises' controls only, as before 2026-12-17).

    beta - 1 = sqrt(T_s / <T>) - 1 from ensemble-mean T; `beta_minus_1_err` is the jackknife error
    combined with c_err/(2c); `extremum` from a fit with bootstrap errors; A2_ini = a2(t_w)/a2_s from
    bias-corrected a2 (meta `A2_ini_raw`: the ratio of the raw estimators).
    """
    if not isinstance(programme, Programme):
        raise ProgrammeError("programme must be a granular_jax.programme.Programme")
    # the engine's construction checks alpha, dim, N, R, dtype and scheme (once: validate.check_settings)
    runner = make_runner(
        processes=processes,
        alpha=alpha,
        dim=dim,
        particles=particles,
        realisations=realisations,
        seed=key_seed,
        dtype=dtype,
        scheme=scheme,
        chunk=chunk,
        progress=progress,
        first_realisation=first_realisation,
        devices=devices,
        group_size=group_size,
        candidates_per_step=candidates_per_step,
        thermostat=thermostat,
    )
    cal, c, calibration_at = calibration_of(
        runner, calibration, calibration_realisations, calibration_tau, processes=processes, devices=devices
    )
    t_start = time.perf_counter()
    records = execute(programme, runner, c, calibration_at)
    wall = time.perf_counter() - t_start
    result, cal = finish(
        programme,
        runner,
        records,
        cal,
        calibration_at,
        n_boot=n_boot,
        wall=wall,
        control_variates=control_variates,
        start_control=start_control,
    )
    if out is not None:
        from .io import save_run

        save_run(out, programme=programme, runner=runner, records=records, calibration=cal, result=result)
    return result


@float64
def calibration_of(
    runner, calibration=None, calibration_realisations=None, calibration_tau=None, processes=None, devices=None
):
    """(cal, c, calibration_at) of a run on `runner`: the calibration record (None at alpha = 1 or with drag),
    c of T_s = c xi^(4/3), and with drag the function calibrating each drive's T_s (cached). `processes`,
    `devices`: the run's (a run on explicit devices calibrates on them, not in worker processes)."""
    from .calibration import realisations_for_run

    th = runner.thermostat
    if th.kind == "drag" and runner.alpha == 1:
        raise ProgrammeError(
            "alpha = 1 with drag: zeta0 = 0, so the Kovacs result's tau (1.18) is undefined; "
            "use steady for the elastic steady state"
        )
    # sized from this run by default, so the calibration's error stays under ~0.4 of the run's own
    cal_kw = (
        {
            "realisations": realisations_for_run(
                runner.R, calibration_tau, alpha=runner.alpha if th.kind == "white" else None
            ),
            "at_least": True,
        }
        if calibration_realisations is None
        else {"realisations": calibration_realisations}
    )
    if calibration_tau is not None:
        cal_kw["tau"] = calibration_tau
    r = runner
    common = dict(dim=r.dim, particles=r.N, scheme=r.scheme, dtype=r.dtype, progress=r.progress)
    common.update(processes=processes, devices=devices)
    if th.kind == "drag":  # no power law T_s(xi): a calibration per drive (T_s), made when the drive is set
        if calibration is not None:
            raise ProgrammeError("calibration cannot be given with drag (the engine calibrates each drive's T_s)")

        def calibration_at(T_s):
            return dict(calibrate(alpha=runner.alpha, thermostat=th, T_s=T_s, **common, **cal_kw))

        return None, None, calibration_at
    cal = _get_calibration(calibration, alpha=runner.alpha, thermostat=th, **common, **cal_kw)
    return cal, (None if cal is None else cal["c"]), None


@float64
def finish(
    programme,
    runner,
    records,
    cal,
    calibration_at=None,
    *,
    n_boot=100,
    wall=None,
    control_variates=True,
    start_control=True,
):
    """(KovacsResult, calibration) of the records of a run on `runner` (or on a runner-like pool of parts,
    `granular_jax.dsmc.split`): the final stage's statistics, or an empty curve if it was interrupted."""
    final = records[-1]
    reached = len(records) >= len(programme.stages) + isinstance(programme.initial, SteadyState)
    if calibration_at is not None and reached and final["T_s"] > 0:
        cal = calibration_at(final["T_s"])  # the final drive's (cached: made when the drive was set)
    if len(records) < len(programme.stages) + (isinstance(programme.initial, SteadyState)):
        # interrupted before the final stage: no curve (a window's records are not the final stage's)
        final = dict(
            final,
            t=np.zeros(0),
            T=np.zeros((runner.R, 0)),
            a2=np.zeros((runner.R, 0)),
            a3=np.zeros((runner.R, 0)),
            s=np.zeros((runner.R, 0)),
            T_s=_final_T_s(programme, final),
            a2_start=None,
        )
    result = kovacs_result(
        final,
        programme,
        runner,
        cal,
        n_boot=n_boot,
        wall=wall,
        complete=(len(records) >= len(programme.stages) and not runner.interrupted),
        records=records,
        control_variates=control_variates,
        start_control=start_control,
    )
    return result, cal


def _final_T_s(programme, rec):
    d = programme.stages[-1].drive
    if isinstance(d, Drive):
        return d.T_s
    return d.target if d.target is not None else rec["T_s"]


@float64
def kovacs_result(
    final,
    programme,
    runner,
    cal,
    *,
    n_boot=100,
    wall=None,
    complete=True,
    records=None,
    control_variates=True,
    start_control=True,
) -> KovacsResult:
    a, d, N = runner.alpha, runner.dim, runner.N
    T_s = final["T_s"]
    tau = theory.tau_of_t(final["t"], T_s, a, d) if T_s > 0 else np.asarray(final["t"])
    by_count = tau.ndim == 2  # a grid in s: each realisation reached s_k at its own tau
    tau_r = tau
    if by_count:
        tau = tau.mean(axis=0) if tau.shape[0] else np.zeros(tau.shape[1])
    T, a2 = final["T"], final["a2"]
    K = tau.size
    # T with the final stage's zero-mean noises (the heating's, the collisions') as control variates: the same
    # mean, a smaller spread (energy_balance.py); None where they are not known (an s grid, a saved run)
    # (and, after an R = inf kick, T(t_w) - F: energy_balance.kick_start_mean)
    m0 = kick_start_mean(programme) if start_control else None
    cv = controlled_temperatures(final, a, d, N, T_start_mean=m0) if control_variates else None
    # a2 at t_w: the per-realisation a2 measured at the final stage's start (the state at t_w)
    a2_w = final.get("a2_start") if "a2_start" in final else None
    st = kovacs_statistics(
        tau, T if cv is None else cv[0], a2, T_s, cal, dim=d, particles=N, a2_w=a2_w, n_boot=n_boot, a3=final.get("a3")
    )
    b, b_err, a2m, a2e, Te = st["beta_minus_1"], st["beta_minus_1_err"], st["a2"], st["a2_err"], st["T_err"]
    Tm, a2_ini, a2_ini_e, extremum = st["T"], st["a2_ini"], st["a2_ini_err"], st["extremum"]
    A2_ini, A2_ini_err, A2_ini_raw = st["A2_ini"], st["A2_ini_err"], st["A2_ini_raw"]
    t_w = t_w_of(records) if records is not None else None
    if t_w is not None:  # per realisation (zeros without windows)
        t_w = np.zeros(runner.R) + t_w
    meta = {
        "particles": N,
        "realisations": runner.R,
        "seed": runner.seed,
        "dtype": runner.dtype,
        "scheme": runner.scheme,
        **runner.thermostat.settings(),  # "thermostat", "drag"
        "alpha": a,
        "dim": d,
        "T_s_final": T_s,
        "T_final_drive": T_s,  # the sonine engine's name for T_s_final
        "a2_steady": None if cal is None else cal["a2_steady"],  # calibrated (raw estimator, this N)
        "a2_steady_bias_corrected": None if cal is None else float(obs.bias_corrected_a2(cal["a2_steady"], d, N)),
        "a2_ini": None if a2_ini is None else float(a2_ini),  # measured (raw) ensemble-mean a2 at t_w
        "a2_ini_err": None if a2_ini_e is None else float(a2_ini_e),
        "a2_ini_bias_corrected": None if a2_ini is None else float(obs.bias_corrected_a2(a2_ini, d, N)),
        "A2_ini_raw": A2_ini_raw,
        "t_w": None if t_w is None else float(np.mean(t_w)),  # mean over realisations of t_w (physical time)
        "t_w_std": None if t_w is None or t_w.size < 2 else float(np.std(t_w, ddof=1)),
        "B": None,  # not measured by the DSMC engine (see `granular-jax fit-b`)
        "calibration": None if cal is None else {k: cal[k] for k in ("c", "c_err", "a2_steady", "a2_steady_err")},
        "a2_estimator": "per-realisation (d/(d+2)) m4/m2^2 - 1 about the centre of mass, averaged; "
        "bias about -(2 + (d+12) a2)/(d N)",
        "a2_bias_estimate": float(obs.a2_bias(a2m[-1], d, N)) if K else None,
        "a3_estimator": "per-realisation 1 + 3 a2 - d^2/((d+2)(d+4)) m6/m2^3 about the centre of mass, averaged "
        "(<c^6>/<c^6>_M = 1 + 3 a2 - a3); bias about (24 a2 - 6(d+6) a3)/(d N)",
        "a3_bias_estimate": (
            float(obs.a3_bias(obs.bias_corrected_a2(a2m[-1], d, N), st["a3"][-1], d, N))
            if K and st["a3"] is not None
            else None
        ),
        "collisions_per_particle": (np.mean(final["s"], axis=0) if K else np.zeros(0)),
        # "tau" (the grid is tau or t) or "s": then `tau` is each output's mean over realisations of the
        # tau at which the realisation reached s_k, and `tau_spread` its standard deviation
        "output_grid": "s" if by_count else "time",
        # event sampling: an s output is the state right after a collision, weighted by the collision rate,
        # so its steady-state <T> sits O(1/N) below the time-grid calibration's T_s (docs/dsmc.md)
        "s_grid_offset_note": (
            "beta - 1 on an s grid carries an O(1/N) positive offset against the time-grid "
            "T_s (about +0.1/N in the steady state)"
        )
        if by_count
        else None,
        "tau_spread": (np.std(tau_r, axis=0) if by_count and K else None),
        "T_err": Te,
        # "controlled": <T> (and beta - 1) with the final stage's noises as control variates; "ensemble_mean"
        # without (an s grid, control_variates=False); the variance factor 1 - R^2 per output
        "T_estimator": "ensemble_mean" if cv is None else "controlled",
        "control_variates": None if cv is None else list(cv[2]),
        "T_variance_factor": None if cv is None else cv[1],
        "candidates": runner.candidates,
        "majorant_violations": runner.majorant_violations(),
        "majorant_adaptations": runner.majorant_adaptations(),
        "candidates_per_step": runner.block,
        "reads_ensemble": programme.reads_ensemble,
        "complete": bool(complete),
        "interrupted": bool(runner.interrupted),
        "wall_s": wall,
        "programme": programme.to_dict(),
    }
    return KovacsResult(
        tau=tau,
        beta_minus_1=b,
        a2=a2m,
        A2_ini=A2_ini,
        extremum=extremum,
        engine="dsmc",
        beta_minus_1_err=b_err,
        a2_err=a2e,
        A2_ini_err=A2_ini_err,
        T=Tm,
        meta=meta,
        a3=st["a3"],
        a3_err=st["a3_err"],
    )
