"""The Mpemba effect of the heated gas: two initial states relaxing under one drive, and whether they cross.

Lasanta, Vega Reyes, Prados and Santos (PRL 119, 148001 (2017)): in the same uniformly heated gas of inelastic
smooth particles, a sample that starts hotter can reach the final temperature first, because the cooling rate
of (1.7), zeta0 T^(3/2) (1 + 3 a2/16), grows with the excess kurtosis a2: a hot sample with a larger a2 cools
faster and overtakes (the direct effect, T1 below both), and a cold sample with a smaller a2 heats faster (the
inverse effect, T1 above both). The two samples start from (T, a2) states (raw a2, not A2 = a2/a2_s) and relax
under the drive whose steady temperature is T1 (T_s(xi0) = 1 sets the unit).

Each relaxation is a one-stage programme (`relaxation_programme`) run through the one interpreter:
- `engine="sonine"`: the Sonine ODEs (1.7) + (1.14); the crossing is refined by bisection on the ODE.
- `engine="dsmc"`: two independent ensembles (seeds `seed` and `seed + 1`), each started by sampling an
  isotropic velocity distribution with the prescribed T and fourth moment (`dsmc.initial.sonine_or_gamma`: the
  first-Sonine form for 0 <= a2 <= 4/(d+2), a Gamma speed family otherwise), then driven at the calibrated
  xi of T1. The crossing is read from the ensemble means, its error by bootstrap over realisations.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import jax.numpy as jnp
import numpy as np

from . import theory
from .interpreter import run_stages
from .precision import float64
from .programme import Drive, Duration, Programme, ProgrammeError, SonineState, Stage, check_dim
from .result import to_json_value
from .sonine import solve_physical
from .sonine_engine import SonineEngine

__all__ = [
    "MpembaResult",
    "mpemba",
    "crossing_diagram",
    "relaxation_programme",
    "crossing_time",
    "check_state",
    "default_t_max",
]

ENGINES = ("sonine", "dsmc")
# DSMC: a crossing counts once T_hot - T_cold stands this many errors past zero (over ~100 correlated outputs
# a 3-sigma excursion somewhere is a few-percent event; 4 sigma makes a noise crossing rare)
SIGMAS = 4.0


@dataclass(frozen=True)
class MpembaResult:
    """Two relaxations under one drive.

    **Fields:** `t` (physical time from the start), `T_hot`, `T_cold` (temperatures, unit T_s(xi0) = 1),
    `a2_hot`, `a2_cold` (excess kurtosis (1.5); DSMC: bias-corrected per-realisation estimator), `crossing_time`
    (the first t > 0 at which T_hot = T_cold; None where the curves do not cross on the grid), `*_err`
    (DSMC: standard errors over realisations; `crossing_time_err` by bootstrap), `engine`, `meta`.
    """

    t: np.ndarray
    T_hot: np.ndarray
    T_cold: np.ndarray
    a2_hot: np.ndarray
    a2_cold: np.ndarray
    crossing_time: float | None
    engine: str
    T_hot_err: np.ndarray | None = None
    T_cold_err: np.ndarray | None = None
    a2_hot_err: np.ndarray | None = None
    a2_cold_err: np.ndarray | None = None
    crossing_time_err: float | None = None
    meta: dict = field(default_factory=dict)

    def to_json(self) -> dict:
        d = {
            "crossing_time": self.crossing_time,
            "t": self.t,
            "T_hot": self.T_hot,
            "T_cold": self.T_cold,
            "a2_hot": self.a2_hot,
            "a2_cold": self.a2_cold,
            "engine": self.engine,
        }
        for k in ("T_hot_err", "T_cold_err", "a2_hot_err", "a2_cold_err", "crossing_time_err"):
            if getattr(self, k) is not None:
                d[k] = getattr(self, k)
        d.update(self.meta)
        return to_json_value(d)


def check_state(name, state, dim) -> tuple[float, float]:
    """An initial (T, a2): T > 0 finite, a2 > -2/(d+2) (below it no distribution has that fourth moment)."""
    try:
        T, a2 = (float(x) for x in state)
    except (TypeError, ValueError):
        raise ProgrammeError(f"{name} must be two numbers, T and a2, got {state!r}") from None
    if not (T > 0 and math.isfinite(T)):
        raise ProgrammeError(f"{name} temperature must be in (0, inf), got {T}")
    if not (a2 > -2 / (dim + 2) and math.isfinite(a2)):
        # <v^4> >= <v^2>^2 gives a2 >= -2/(d+2); the bound itself is one speed for every particle, a state
        # the DSMC sampler cannot draw and the Sonine equations do not describe
        raise ProgrammeError(f"{name} a2 must be > -2/(d+2) = {-2 / (dim + 2):.4g} and finite, got {a2}")
    return T, a2


def default_t_max(target_temperature, alpha, dim):
    """Four units of the final drive's rescaled time (1.18): T relaxes at rate ~3 in tau, a2 at ~4B."""
    return float(theory.t_of_tau(4.0, target_temperature, alpha, dim))


def _target(target_temperature) -> float:
    T1 = float(target_temperature)
    if not (T1 > 0 and math.isfinite(T1)):
        raise ProgrammeError(f"target-temperature must be in (0, inf), got {target_temperature}")
    return T1


def _t_max(t_max, T1, alpha, dim) -> float:
    t_max = default_t_max(T1, alpha, dim) if t_max is None else float(t_max)
    if not (t_max > 0 and math.isfinite(t_max)):
        raise ProgrammeError(f"t-max must be in (0, inf), got {t_max}")
    return t_max


def relaxation_programme(T, a2, target_temperature, t_max, n_outputs=201) -> Programme:
    """From (T, a2), the drive of steady temperature T1 for `t_max`, outputs evenly spaced in t from 0."""
    outputs = tuple(np.linspace(0.0, t_max, n_outputs))
    stage = Stage(Drive(target_temperature), Duration(t=t_max), outputs=outputs, output_unit="t", name="relax")
    return Programme(SonineState(T=T, a2=a2), (stage,), meta={"mpemba": True})


def crossing_time(t, T_hot, T_cold, err=None, sigmas=3.0, start=None):
    """The first t > 0 where T_hot - T_cold changes sign, by linear interpolation on the grid (None: none),
    and the index k of the bracketing interval [t_k, t_k+1].

    With `err` (the standard error of T_hot - T_cold at each point, DSMC) a crossing counts only once the
    difference stands at more than `sigmas` errors on the other side: noise makes two curves that relax to
    the same T1 cross many times; the crossing reported is the last sign change before that point. `start`:
    the sign of T_hot - T_cold at t = 0 when it is known (+1: the hot sample is hotter by construction; a
    measured first point within noise must not set it); by default the sign of the first point."""
    d = np.asarray(T_hot, float) - np.asarray(T_cold, float)
    s0 = np.sign(d[0]) if start is None else float(start)
    other = (np.sign(d) == -s0) & (np.arange(d.size) > 0)
    if err is not None:
        other &= np.abs(d) > sigmas * np.asarray(err, float)
    if s0 == 0 or not other.any():
        return None, None
    k_sig = int(np.argmax(other))
    same = np.flatnonzero(np.sign(d[:k_sig]) == s0)
    if same.size == 0:  # already past zero at the first point (start given): the crossing is before t_0
        return float(t[0]), 0
    k = int(same[-1])  # the last point on the starting side before the significant one
    if d[k + 1] == 0:
        return float(t[k + 1]), k
    return float(t[k] + (t[k + 1] - t[k]) * d[k] / (d[k] - d[k + 1])), k


def _sonine(eng, hot, cold, T1, t_max, n_outputs):
    recs = [run_stages(relaxation_programme(*s, T1, t_max, n_outputs), eng)[0] for s in (hot, cold)]
    return recs[0]["t"], recs, _sonine_crossing(eng, T1, *recs)


def _sonine_crossing(eng, T1, rh, rc):
    """The crossing of two Sonine records on one grid: bracketed on the grid, bisected on the ODE; or None."""
    tc, k = crossing_time(rc["t"], rh["T"], rc["T"], start=1)
    if tc is None:
        return None
    y_h, y_c = (rh["T"][k], rh["a2"][k]), (rc["T"][k], rc["a2"][k])
    return _refine(eng, T1, y_h, y_c, rc["t"][k], rc["t"][k + 1])


def _refine(eng, T1, y_hot, y_cold, t0, t1, iters=60):
    """Bisection of T_hot - T_cold on the ODE under the drive of T1 from the states at t0 (bracket [t0, t1])
    to rounding."""
    y_h, y_c = jnp.asarray(y_hot, eng.dtype), jnp.asarray(y_cold, eng.dtype)
    xi2 = jnp.asarray(eng.model.drive_xi2(T1), eng.dtype)  # (1.9)

    def diff(s):
        if s == 0:
            return float(y_h[0] - y_c[0])
        dt = jnp.asarray(s, eng.dtype)
        T_h = solve_physical(eng.model, xi2, y_h, dt, tol=eng.tol)[1][0]
        T_c = solve_physical(eng.model, xi2, y_c, dt, tol=eng.tol)[1][0]
        return float(T_h - T_c)

    lo, hi = 0.0, t1 - t0
    f_lo = diff(lo)
    for _ in range(iters):
        mid = 0.5 * (lo + hi)
        if mid in (lo, hi):
            break
        f_mid = diff(mid)
        if f_mid == 0:
            return float(t0 + mid)
        if (f_mid > 0) == (f_lo > 0):
            lo, f_lo = mid, f_mid
        else:
            hi = mid
    return float(t0 + 0.5 * (lo + hi))


def _dsmc_runners(alpha, dim, particles, realisations, seed, dtype, progress):
    """The two ensembles (their construction checks alpha, dim, N, R, dtype once)."""
    from .dsmc.processes import make_runner

    if isinstance(seed, bool) or int(seed) != seed or seed < 0:
        raise ProgrammeError(f"seed must be an integer >= 0, got {seed}")

    runners = [
        make_runner(
            alpha=alpha,
            dim=dim,
            particles=particles,
            realisations=realisations,
            seed=seed + i,
            dtype=dtype,
            progress=progress,
        )
        for i in (0, 1)
    ]
    if runners[0].alpha >= 1:
        raise ProgrammeError("alpha must be < 1 for a heated gas (an elastic driven gas heats forever)")
    if runners[0].R < 2:
        raise ProgrammeError(f"realisations must be >= 2 for the dsmc engine (errors need two), got {realisations}")
    return runners


def _dsmc(runners, hot, cold, T1, t_max, n_outputs, *, seed, n_boot):
    from .dsmc import observables as obs
    from .dsmc.calibration import calibrate
    from .dsmc.run import execute

    r0 = runners[0]
    dim, particles, realisations = r0.dim, r0.N, r0.R
    cal = calibrate(alpha=r0.alpha, dim=dim, particles=particles, dtype=r0.dtype, progress=r0.progress)
    recs = [
        execute(relaxation_programme(*s, T1, t_max, n_outputs), r, cal["c"])[0] for s, r in zip((hot, cold), runners)
    ]
    if any(r.interrupted for r in runners):
        raise KeyboardInterrupt
    t = recs[0]["t"]
    out = {}
    for name, rec in zip(("hot", "cold"), recs):
        Tm, Te = obs.mean_err(rec["T"])
        am, ae = obs.mean_err(rec["a2"])
        out[f"T_{name}"], out[f"T_{name}_err"] = Tm, Te
        out[f"a2_{name}"], out[f"a2_{name}_err"] = am, ae  # the raw estimator, as every a2 curve of the package
    d_err = np.sqrt(out["T_hot_err"] ** 2 + out["T_cold_err"] ** 2)  # independent ensembles
    tc, _ = crossing_time(t, out["T_hot"], out["T_cold"], err=d_err, sigmas=SIGMAS, start=1)
    # bootstrap over realisations of each ensemble: the crossing's error and how often it is seen at all
    g = np.random.default_rng(seed)
    boots = []
    for _ in range(n_boot):
        Th = recs[0]["T"][g.integers(0, realisations, realisations)].mean(axis=0)
        Tc = recs[1]["T"][g.integers(0, realisations, realisations)].mean(axis=0)
        boots.append(crossing_time(t, Th, Tc, err=d_err, sigmas=SIGMAS, start=1)[0])
    seen = [b for b in boots if b is not None]
    extra = {
        # half the 16-84% range: one late bootstrap crossing must not set the error
        "crossing_time_err": float(np.diff(np.percentile(seen, [16, 84]))[0] / 2)
        if tc is not None and len(seen) > 1
        else None,
        # resampled about the observed means: a diagnostic, not a p-value (noise alone gives ~5-15% here)
        "crossing_seen_fraction": len(seen) / n_boot,
        "calibration": {k: cal[k] for k in ("c", "c_err", "a2_steady", "a2_steady_err")},
        "particles": particles,
        "realisations": realisations,
        "seed": seed,
        "dtype": r0.dtype,
        "initial_states": "sampled: isotropic with the prescribed T and fourth moment (first-Sonine form for "
        "0 <= a2 <= 4/(d+2), Gamma speed family otherwise), the centre of mass removed (so the peculiar T "
        "starts (N-1)/N of the prescribed one on average); hot with seed, cold with seed + 1",
        "crossing_rule": f"the last sign change of the mean T_hot - T_cold before it stands {SIGMAS:g} standard "
        "errors on the other side",
        "a2_estimator": "raw: per-realisation (d/(d+2)) m4/m2^2 - 1 about the centre of mass, averaged; bias "
        "O(1/N): about -(2 + (d+12) a2)/(dN) in DSMC states (docs/dsmc.md), different at sampled states",
    }
    return t, out, tc, extra


@float64
def mpemba(
    *,
    alpha,
    dim=2,
    hot,
    cold,
    target_temperature,
    engine="sonine",
    t_max=None,
    n_outputs=201,
    particles=1000,
    realisations=200,
    seed=0,
    dtype="float32",
    progress=None,
    n_boot=200,
) -> MpembaResult:
    """Relax `hot` = (T, a2) and `cold` = (T, a2) under the drive of steady temperature `target_temperature`.

    `t_max` (default `default_t_max`: 4 in the final drive's tau), `n_outputs` points evenly in t from 0;
    `engine` "sonine" or "dsmc" (then `particles`, `realisations`, `seed`, `dtype`, `n_boot`).
    Returns an `MpembaResult`; `meta["effect"]` names what a crossing means here: "direct" (T1 below both:
    the hotter sample cools faster), "inverse" (T1 above both) or "mixed" (T1 between them: the curves meet
    only by overshooting).
    """
    if engine not in ENGINES:
        raise ProgrammeError(f"engine must be one of {', '.join(ENGINES)}, got {engine!r}")
    dim = check_dim(dim)
    hot, cold = check_state("hot", hot, dim), check_state("cold", cold, dim)
    if not hot[0] > cold[0]:
        raise ProgrammeError(f"hot must be hotter than cold: T_hot = {hot[0]} <= T_cold = {cold[0]}")
    T1 = _target(target_temperature)
    if int(n_outputs) != n_outputs or n_outputs < 3:
        raise ProgrammeError(f"outputs must be an integer >= 3, got {n_outputs}")
    n_outputs = int(n_outputs)
    effect = "direct" if T1 < cold[0] else "inverse" if T1 > hot[0] else "mixed"
    meta = {
        "hot": list(hot),
        "cold": list(cold),
        "target_temperature": T1,
        "effect": effect,
    }
    if engine == "sonine":
        eng = SonineEngine(alpha=alpha, dim=dim)
        t_max = _t_max(t_max, T1, eng.alpha, dim)
        t, (rh, rc), tc = _sonine(eng, hot, cold, T1, t_max, n_outputs)
        meta.update(alpha=eng.alpha, dim=dim, a2_steady=eng.a2_s, B=eng.B, t_max=t_max)
        return MpembaResult(
            t=t, T_hot=rh["T"], T_cold=rc["T"], a2_hot=rh["a2"], a2_cold=rc["a2"], crossing_time=tc,
            engine="sonine", meta=meta,
        )  # fmt: skip
    runners = _dsmc_runners(alpha, dim, particles, realisations, seed, dtype, progress)
    alpha = runners[0].alpha
    t_max = _t_max(t_max, T1, alpha, dim)
    t, out, tc, extra = _dsmc(runners, hot, cold, T1, t_max, n_outputs, seed=seed, n_boot=n_boot)
    meta.update(alpha=alpha, dim=dim, t_max=t_max, **{k: v for k, v in extra.items() if k != "crossing_time_err"})
    meta["crossing_time_err"] = extra["crossing_time_err"]  # null in the JSON where there is no crossing
    return MpembaResult(
        t=t, crossing_time=tc, engine="dsmc", crossing_time_err=extra["crossing_time_err"], meta=meta, **out
    )


@float64
def crossing_diagram(*, alpha, dim=2, cold, target_temperature, dT, a2_hot, t_max=None, n_outputs=101, tol=1e-4):
    """Where the Mpemba effect occurs, by the Sonine engine: for a fixed `cold` (T, a2) and drive T1, the
    crossing time of a hot sample (T_cold + dT, a2_hot) on the grid `dT` x `a2_hot` (NaN: no crossing before
    `t_max`), and for each dT the boundary: the smallest a2_hot with a crossing, by bisection to `tol`
    (NaN if none in the range of `a2_hot`). Returns a dict of numpy arrays and the settings."""
    eng = SonineEngine(alpha=alpha, dim=dim)
    cold = check_state("cold", cold, eng.dim)
    T1 = _target(target_temperature)
    t_max = _t_max(t_max, T1, eng.alpha, eng.dim)
    dT, a2_hot = np.asarray(dT, float), np.sort(np.asarray(a2_hot, float))
    if not np.all(dT > 0):
        raise ProgrammeError("dT must be > 0 (the hot sample is the hotter one)")
    rc = run_stages(relaxation_programme(*cold, T1, t_max, n_outputs), eng)[0]

    def cross(dt, a2):
        hot = check_state("hot", (cold[0] + dt, a2), eng.dim)
        rh = run_stages(relaxation_programme(*hot, T1, t_max, n_outputs), eng)[0]
        tc = _sonine_crossing(eng, T1, rh, rc)
        return math.nan if tc is None else tc

    times = np.array([[cross(dt, a2) for a2 in a2_hot] for dt in dT])
    boundary = np.full(dT.size, math.nan)  # NaN: no crossing in the range, or already at its lowest a2
    below = np.zeros(dT.size, bool)  # True: a crossing at the lowest a2 of the grid (the boundary is below it)
    for i, dt in enumerate(dT):
        yes = np.flatnonzero(np.isfinite(times[i]))
        if yes.size == 0:
            continue
        hi = a2_hot[yes[0]]
        lo = a2_hot[yes[0] - 1] if yes[0] > 0 else None
        if lo is None:
            below[i] = True
            continue
        while hi - lo > tol:
            mid = 0.5 * (lo + hi)
            lo, hi = (lo, mid) if math.isfinite(cross(dt, mid)) else (mid, hi)
        boundary[i] = hi
    return {
        "alpha": eng.alpha,
        "dim": eng.dim,
        "cold": list(cold),
        "target_temperature": T1,
        "t_max": t_max,
        "dT": dT,
        "a2_hot": a2_hot,
        "crossing_time": times,
        "boundary_a2_hot": boundary,
        "boundary_below_range": below,
        "boundary_note": "the smallest a2_hot with a crossing before t_max",
        "a2_steady": eng.a2_s,
    }
