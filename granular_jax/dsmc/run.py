"""Run a driving programme (`granular_jax.programme`) with ensemble DSMC.

Programme semantics for DSMC:

- Drives are steady temperatures; the engine maps T_s to xi with its calibrated
  T_s = c xi^(4/3) (`calibration`), never with (1.11).
- `TemperatureCrossing(T)`: each realisation stops at its own first crossing
  (the collision after which its T is past T; with noise the not-yet-applied
  noise enters as its expectation), is synchronised there, and its clock for the
  next stage starts at its own crossing.
- `RescaleTo(T)`: every realisation's velocities rescaled (about its centre of
  mass) to exactly T. `GaussianKick(T)`: every component of every velocity
  receives N(0, (T - T_s) N/(N-1)) with T_s the stage's drive (the R = inf window); the
  factor makes the mean peculiar T rise by exactly T - T_s once the centre of mass is removed.
- `MatchTemperature(None)` (the tau_w procedure) reads the ensemble-mean T at the
  stage start: such a programme is exempt from the reproducibility promise
  (realisation r's trajectory then depends on the others).
- Outputs: all particles brought to the output time exactly (the state after all
  candidates with time <= t_out); the noise is applied up to t_out (both schemes: under
  "kicks" a synchronisation kicks the noise owed since the last kick, at the current xi).
"""

from __future__ import annotations

import math
import time

import numpy as np

from .. import theory
from ..precision import float64
from ..programme import (
    Drive,
    Duration,
    GaussianKick,
    Maxwellian,
    Programme,
    ProgrammeError,
    RescaleTo,
    SavedState,
    SonineState,
    Stage,
    SteadyState,
)
from ..result import KovacsResult
from . import observables as obs
from .calibration import calibrate, progress_bar
from .ensemble import kovacs_statistics
from .runner import Runner
from .validate import check_settings

__all__ = ["run_programme", "execute", "kovacs_result"]


def _bar(progress, desc):
    return progress_bar(progress, desc)


def _drive_T(stage, runner):
    d = stage.drive
    if isinstance(d, Drive):
        return d.T_s
    if d.target is not None:
        return d.target
    return float(np.mean(runner.T))


def _t_of(x, unit, T_s, alpha, dim, what):
    if unit == "t":
        return x
    if T_s <= 0:
        raise ProgrammeError(f"{what} is given in tau, which needs a drive with T_s > 0")
    return x * 2.0 / (float(theory.zeta0(alpha, dim)) * math.sqrt(T_s))


def _xi2(T_s, c):
    return 0.0 if T_s == 0 else (T_s / c) ** 1.5


@float64
def execute(programme: Programme, runner: Runner, c: float | None, *, record_all=False):
    """Run `programme` on `runner` (already constructed). Returns a list of per-stage records:
    {"name", "T_s", "t", "T" (R, K), "a2" (R, K), "s" (R, K), "gs2" (R, K)} (outputs only)."""
    a, d = runner.alpha, runner.dim

    def need_c(T_s):
        if T_s > 0 and c is None:
            raise ProgrammeError("a programme with a drive needs alpha < 1 (no steady state at alpha = 1)")

    ini = programme.initial
    stages = list(programme.stages)
    inserted = 0
    if isinstance(ini, Maxwellian):
        runner.init_velocities("maxwellian", T=ini.T)
    elif isinstance(ini, SonineState):
        runner.init_velocities("sonine", T=ini.T, a2=ini.a2)
    elif isinstance(ini, SteadyState):
        if ini.T_s <= 0:
            raise ProgrammeError("steady state needs T_s > 0")
        need_c(ini.T_s)
        runner.init_velocities("maxwellian", T=ini.T_s)
        stages.insert(0, Stage(Drive(ini.T_s), Duration(tau=ini.relax_tau), name="relax"))
        inserted = 1  # the relaxation is not part of the programme's windows (t_w counts from its end)
    elif isinstance(ini, SavedState):
        from .io import load_state

        runner.init_velocities(velocities=load_state(ini.path, runner))
    else:
        raise ProgrammeError(f"unknown initial state {ini!r}")

    for stage in stages:  # refuse an s grid finer than one collision before any work is done
        if stage.output_unit == "s":
            _check_counts(stage, runner.N)
    records = []
    for stage in stages:
        T_s = _drive_T(stage, runner)
        need_c(T_s)
        runner.set_drive(_xi2(T_s, c))
        runner.start_stage()
        rec = {
            "name": stage.name,
            "T_s": T_s,
            "t": [],
            "T": [],
            "a2": [],
            "s": [],
            "gs2": [],
            "inserted": len(records) < inserted,
            "a2_start": np.asarray(runner.a2, float).copy(),
        }
        records.append(rec)
        bar = _bar(runner.progress, stage.name or "stage")
        try:
            if isinstance(stage.end, Duration) and stage.end.s is not None:
                _run_counts(stage, runner, rec, bar)
            elif isinstance(stage.end, Duration):
                t_end = _t_of(
                    stage.end.t if stage.end.t is not None else stage.end.tau,
                    "t" if stage.end.t is not None else "tau",
                    T_s,
                    a,
                    d,
                    "the duration",
                )
                outs = [_t_of(x, stage.output_unit, T_s, a, d, "outputs") for x in stage.outputs]
                targets = sorted(set([x for x in outs if x <= t_end * (1 + 1e-12)] + [t_end]))
                out_set = set(outs)
                for tt in targets:
                    runner.run_until(tt, bar=bar)
                    m = runner.sync(tt)
                    if tt in out_set:
                        _record(rec, tt, m, runner.N)
            else:
                if stage.outputs:
                    raise ProgrammeError("outputs are not supported in a stage that ends at a temperature crossing")
                Tc = stage.end.T
                direction = -1 if Tc < float(np.mean(runner.T)) else 1
                if (direction < 0 and T_s >= Tc) or (direction > 0 and T_s <= Tc):
                    raise ProgrammeError(
                        f"the stage drive (T_s = {T_s}) never takes T across the crossing temperature {Tc}"
                    )
                runner.run_until(np.inf, crossing=direction, T_cross=Tc, bar=bar)
                runner.sync(None, crossing=direction)
            rec["t_end"] = runner.t0.copy()  # per-realisation stage-relative physical end (crossing) time
            if isinstance(stage.action, RescaleTo):
                runner.rescale_to(stage.action.T)
            elif isinstance(stage.action, GaussianKick):
                var = stage.action.T - (T_s if T_s > 0 else float(np.mean(runner.T)))
                if var < 0:
                    raise ProgrammeError(f"GaussianKick to T = {stage.action.T} would need a negative variance")
                # N/(N-1): the kick's centre-of-mass part is removed, so the peculiar T rises by exactly var
                runner.sync(0.0, extra_var=np.full(runner.R, var * runner.N / (runner.N - 1)))
        except KeyboardInterrupt:
            runner.interrupted = True  # the state is now between outputs: not saved as a state (io.save_run)
        finally:
            if bar is not None:
                bar.close()
        for k in ("T", "a2", "s", "gs2"):
            rec[k] = np.asarray(rec[k]).T.reshape(runner.R, -1) if rec[k] else np.zeros((runner.R, 0))
        # (K,) on a time grid; (R, K) on a grid in s (each realisation reaches s_k at its own time)
        rec["t"] = np.asarray(rec["t"]).T.reshape(runner.R, -1) if rec.get("by_count") else np.asarray(rec["t"])
        if runner.interrupted:
            break
    return records


def counts_for(s_values, N):
    """Accepted-collision counts n with 2 n / N = s, rounded to the nearest count."""
    return [int(round(x * N / 2)) for x in s_values]


def _check_counts(stage, N):
    outs = counts_for(stage.outputs, N)
    if len(set(outs)) < len(outs):
        raise ProgrammeError(
            f"outputs in s are closer than one collision (2/N = {2 / N:g} in s at particles = {N}): "
            "use fewer outputs or a longer s range"
        )
    return outs


def _run_counts(stage, runner, rec, bar):
    """A stage on a grid of collisions per particle: every realisation stops right after its accepted
    collision number n_k = s_k N / 2 of the stage (at its own time), is synchronised there and recorded;
    the stage ends at Duration(s) the same way."""
    N = runner.N
    outs = counts_for(stage.outputs, N)  # distinct: `execute` checked them before any work
    n_end = counts_for([stage.end.s], N)[0]
    out_set = set(outs)
    rec["by_count"] = True
    rec["s_grid"] = np.asarray(stage.outputs, float)
    for n in sorted(set(outs + [n_end])):
        if np.all(runner.accepted() >= n):  # already there: an output at s = 0
            m = runner.sync(runner.t0)
        else:
            runner.run_until(np.inf, n_stop=n, bar=bar)
            m = runner.sync(None)
            runner.clear_stops()
        if n in out_set:
            _record(rec, m["t"], m, N)


def _record(rec, t, m, N):
    """Append one output, all keys at once (an interrupt cannot leave the lists of unequal length)."""
    row = {"t": t, "T": m["T"], "a2": m["a2"], "gs2": m["gs2"], "s": 2.0 * m["n_acc"] / N}
    for k, v in row.items():
        rec[k].append(v)


def _get_calibration(calibration, *, alpha, dim, particles, scheme, dtype, progress, **cal_kw):
    if alpha >= 1:
        return None
    if calibration is None:
        calibration = calibrate(
            alpha=alpha, dim=dim, particles=particles, scheme=scheme, dtype=dtype, progress=progress, **cal_kw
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
      scheme (default `runner.default_block(N)`; every K runs the same one-pair process).

    beta - 1 = sqrt(T_s / <T>) - 1 from ensemble-mean T; `beta_minus_1_err` is the jackknife error
    combined with c_err/(2c); `extremum` from a fit with bootstrap errors; A2_ini = a2(t_w)/a2_s from
    bias-corrected a2 (meta `A2_ini_raw`: the ratio of the raw estimators).
    """
    alpha = check_settings(
        alpha=alpha, dim=dim, particles=particles, realisations=realisations, dtype=dtype, scheme=scheme
    )
    if not isinstance(programme, Programme):
        raise ProgrammeError("programme must be a granular_jax.programme.Programme")
    from .calibration import realisations_for_run

    # sized from this run by default, so the calibration's error stays under ~0.4 of the run's own
    cal_kw = (
        {"realisations": realisations_for_run(realisations, calibration_tau), "at_least": True}
        if calibration_realisations is None
        else {"realisations": calibration_realisations}
    )
    if calibration_tau is not None:
        cal_kw["tau"] = calibration_tau
    runner = Runner(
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
    )
    cal = _get_calibration(
        calibration,
        alpha=alpha,
        dim=dim,
        particles=particles,
        scheme=scheme,
        dtype=dtype,
        progress=runner.progress,
        **cal_kw,
    )
    if cal is None and any(not (isinstance(s.drive, Drive) and s.drive.T_s == 0) for s in programme.stages):
        raise ProgrammeError("alpha must be < 1 for a programme with a drive (no steady state at alpha = 1)")
    c = None if cal is None else cal["c"]
    t_start = time.perf_counter()
    records = execute(programme, runner, c)
    wall = time.perf_counter() - t_start
    final = records[-1]
    if len(records) < len(programme.stages) + (isinstance(programme.initial, SteadyState)):
        # interrupted before the final stage: no curve (a window's records are not the final stage's)
        final = dict(
            final,
            t=np.zeros(0),
            T=np.zeros((runner.R, 0)),
            a2=np.zeros((runner.R, 0)),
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
    )
    if out is not None:
        from .io import save_run

        save_run(out, programme=programme, runner=runner, records=records, calibration=cal, result=result)
    return result


def _final_T_s(programme, rec):
    d = programme.stages[-1].drive
    if isinstance(d, Drive):
        return d.T_s
    return d.target if d.target is not None else rec["T_s"]


def _t_w(records):
    """Per-realisation t_w: the summed durations of the windows (the stages before the final one, not the
    inserted relaxation), each realisation's own crossing time for a crossing stage."""
    win = [r for r in records[:-1] if not r.get("inserted")]
    if not records or any("t_end" not in r for r in win):
        return None
    return sum((np.asarray(r["t_end"], float) for r in win), np.zeros_like(np.asarray(records[-1]["a2_start"])))


def kovacs_result(final, programme, runner, cal, *, n_boot=100, wall=None, complete=True, records=None) -> KovacsResult:
    a, d, N = runner.alpha, runner.dim, runner.N
    T_s = final["T_s"]
    tau = theory.tau_of_t(final["t"], T_s, a, d) if T_s > 0 else np.asarray(final["t"])
    by_count = tau.ndim == 2  # a grid in s: each realisation reached s_k at its own tau
    tau_r = tau
    if by_count:
        tau = tau.mean(axis=0) if tau.shape[0] else np.zeros(tau.shape[1])
    T, a2 = final["T"], final["a2"]
    K = tau.size
    # a2 at t_w: the per-realisation a2 measured at the final stage's start (the state at t_w)
    a2_w = final.get("a2_start") if "a2_start" in final else None
    st = kovacs_statistics(tau, T, a2, T_s, cal, dim=d, particles=N, a2_w=a2_w, n_boot=n_boot)
    b, b_err, a2m, a2e, Te = st["beta_minus_1"], st["beta_minus_1_err"], st["a2"], st["a2_err"], st["T_err"]
    Tm, a2_ini, a2_ini_e, extremum = st["T"], st["a2_ini"], st["a2_ini_err"], st["extremum"]
    A2_ini, A2_ini_err, A2_ini_raw = st["A2_ini"], st["A2_ini_err"], st["A2_ini_raw"]
    t_w = _t_w(records) if records is not None else None
    meta = {
        "particles": N,
        "realisations": runner.R,
        "seed": runner.seed,
        "dtype": runner.dtype,
        "scheme": runner.scheme,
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
    )
