"""The optimised schedule run by DSMC, against the direct quench, each measured against the DSMC's own steady
state at T1 (issue 15, item 2's confirmation).

Both programmes (`optimal_driving.schedule_programme`: the steady state of T0, the pieces, the final drive of
T1) run on one Runner seed: the relaxed initial ensembles are the same realisations, so the two reach times
are paired and the gain's bootstrap resamples realisations jointly. The drive of T_s is xi = (T_s / c)^(3/4)
with the run's calibrated c, so the final steady temperature is T1 up to c_err / c; a2_s is the
calibration's measured one (same raw per-realisation estimator as the curves).

What DSMC can decide: the temperature criterion |T/T1 - 1| <= EPS at EPS = 1e-2 needs the mean T to a few
1e-3, which 10^5-10^6 particle-realisations give (N = 1000, 400 realisations: 1.6e-3); the a2 criterion
|a2 - a2_s| <= EPS |a2_s| (6.5e-4 at alpha = 0.3) is below the a2 error of such a run (~2e-3), so it is
reported (the measured a2 - a2_s and its error at the reach time) but not used. The reach time is read on
the final drive only (the clock of "from then on" starts there, as in `optimal_driving`): the start of the
final stage, or the last output after it at which the mean |T/T1 - 1| exceeds EPS (interpolated linearly);
the same rule is applied to the Sonine engine's curves on the same grid.
"""

from __future__ import annotations

import time

import numpy as np

from .interpreter import run_stages
from .optimal_driving import whole_curve
from .precision import float64
from .programme import ProgrammeError
from .sonine_engine import SonineEngine

__all__ = ["confirm_with_dsmc", "temperature_reach"]


def temperature_reach(t, T, T1, eps, t_start=None):
    """The first time after which |T/T1 - 1| <= eps on the grid points t >= `t_start` (linear interpolation at
    the last exit): t_start (or t[0]) if inside throughout, None if outside at the end."""
    t, T = np.asarray(t, float), np.asarray(T, float)
    if t_start is not None:
        keep = t >= t_start
        t, T = t[keep], T[keep]
    dev = np.abs(T / T1 - 1) - eps
    out = np.flatnonzero(dev > 0)
    if out.size == 0:
        return float(t[0])
    k = int(out[-1])
    if k == dev.size - 1:
        return None
    return float(t[k] + (t[k + 1] - t[k]) * dev[k] / (dev[k] - dev[k + 1]))


@float64
def check_dsmc_options(*, particles, realisations, seed):
    """The DSMC settings refused before any work (the optimisation before a DSMC run takes minutes)."""
    if isinstance(seed, bool) or int(seed) != seed or seed < 0:
        raise ProgrammeError(f"seed must be an integer >= 0, got {seed}")
    if isinstance(realisations, bool) or int(realisations) != realisations or realisations < 2:
        raise ProgrammeError(
            f"realisations must be an integer >= 2 for the dsmc engine (errors need two), got {realisations}"
        )
    if isinstance(particles, bool) or int(particles) != particles or particles < 2:
        raise ProgrammeError(f"particles must be an integer >= 2, got {particles}")


def confirm_with_dsmc(
    result, *, particles=1000, realisations=400, seed=0, dtype="float32", progress=None, n_boot=200, n_outputs=201
):
    """Run `result` (an `OptimalSchedule`) and the direct quench by DSMC; returns a dict of the DSMC and
    Sonine temperature-criterion reach times, the DSMC gain with its paired bootstrap error, the a2 at the
    reach time against the calibration's a2_s, the curves and the settings."""
    from .dsmc import observables as obs
    from .dsmc.calibration import calibrate
    from .dsmc.processes import make_runner
    from .dsmc.run import execute

    check_dsmc_options(particles=particles, realisations=realisations, seed=seed)
    wall = time.perf_counter()
    m = result.meta
    alpha, dim, T1, eps = m["alpha"], m["dim"], m["to_temperature"], result.tolerance
    t_after = 1.5 * result.t_reach_direct  # the direct quench's reach and a margin after it
    progs = {
        "optimised": result.programme(t_after=t_after, n_outputs=n_outputs),
        "direct": _direct(result).programme(t_after=t_after, n_outputs=n_outputs),
    }
    # the final drive starts after the pieces (zero-length ones are no stage)
    starts = {"optimised": float(sum(d for _, d in result.schedule if d > 0)), "direct": 0.0}
    mk = dict(alpha=alpha, dim=dim, particles=particles, realisations=realisations, dtype=dtype, progress=progress)
    runners = {k: make_runner(seed=seed, **mk) for k in progs}
    R = runners["direct"].R
    cal = calibrate(alpha=alpha, dim=dim, particles=particles, dtype=runners["direct"].dtype, progress=progress)
    sonine = SonineEngine(alpha=alpha, dim=dim)
    out = {"calibration": {k: cal[k] for k in ("c", "c_err", "a2_steady", "a2_steady_err")}}
    curves = {}
    for name, prog in progs.items():
        recs = execute(prog, runners[name], cal["c"])
        if runners[name].interrupted:
            raise KeyboardInterrupt
        t, T, a2 = whole_curve(recs)
        t_son, T_son, a2_son = whole_curve(run_stages(prog, sonine))
        t_final = starts[name]
        curves[name] = (t, T, a2)
        Tm, Te = obs.mean_err(T)
        am, ae = obs.mean_err(a2)
        reach = temperature_reach(t, Tm, T1, eps, t_final)
        k = None if reach is None else int(np.searchsorted(t, reach))
        out[name] = {
            "t_reach_T": reach,
            "t_reach_T_sonine": temperature_reach(t_son, T_son, T1, eps, t_final),
            "a2_minus_a2s_at_reach": None if k is None else float(am[min(k, am.size - 1)] - cal["a2_steady"]),
            "a2_minus_a2s_at_reach_err": None
            if k is None
            else float(np.hypot(ae[min(k, ae.size - 1)], cal["a2_steady_err"])),
            "t": t,
            "T": Tm,
            "T_err": Te,
            "a2": am,
            "a2_err": ae,
            "T_sonine": T_son,
            "a2_sonine": a2_son,
        }
    # paired bootstrap over realisations: the same resample for both programmes (same seed, same ensembles)
    g = np.random.default_rng(seed)
    gains, reaches = [], []
    for _ in range(n_boot):
        idx = g.integers(0, R, R)
        r = [
            temperature_reach(curves[n][0], curves[n][1][idx].mean(axis=0), T1, eps, starts[n])
            for n in ("optimised", "direct")
        ]
        if None not in r and r[0] > 0:
            gains.append(r[1] / r[0])
            reaches.append(r)
    ro, rd = out["optimised"]["t_reach_T"], out["direct"]["t_reach_T"]
    reaches = np.asarray(reaches)
    out.update(
        gain_T=_ratio(rd, ro),
        gain_T_err=float(np.std(gains, ddof=1)) if len(gains) > 1 else None,
        gain_T_sonine=_ratio(out["direct"]["t_reach_T_sonine"], out["optimised"]["t_reach_T_sonine"]),
        t_reach_T_err={
            "optimised": float(np.std(reaches[:, 0], ddof=1)),
            "direct": float(np.std(reaches[:, 1], ddof=1)),
        }
        if len(reaches) > 1
        else None,
        bootstrap_kept=len(gains) / n_boot,
        tolerance=eps,
        particles=particles,
        realisations=R,
        seed=seed,
        dtype=runners["direct"].dtype,
        criterion="the temperature criterion only, |<T>/T1 - 1| <= tolerance from then on (last exit on the "
        "output grid, interpolated): the a2 criterion tolerance |a2_s| is far below the run's a2 error",
        wall_time_s=time.perf_counter() - wall,
    )
    return out


def _direct(result):
    """The direct quench as an `OptimalSchedule`-like object with no pieces (for its programme)."""
    import dataclasses

    return dataclasses.replace(result, schedule=())


def _ratio(a, b):
    return None if a is None or b is None or b <= 0 else a / b
