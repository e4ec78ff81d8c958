"""T_s(xi) = c xi^(4/3) and a2_s of the engine, measured for its own settings.

Hard particles have no intrinsic velocity scale, so T_s(xi) = c xi^(4/3)
exactly; c and a2_s depend on N, the noise scheme and the dtype at the 1e-4
level, so they are measured in a separate run of fixed size (`realisations`,
`tau` of sampling after `relax_tau` of relaxation, all at xi = 1) with its own
key (`CALIBRATION_SEED`, never the seed of the run it serves): a run's
trajectories then do not depend on anything but (seed, r). Results are cached
in memory and on disk (`$GRANULAR_JAX_CACHE`, default ~/.cache/granular_jax;
set it to an empty string to disable the disk cache), keyed by every setting.

c and a2_s are time averages over the sampling window per realisation, then
means over realisations; errors are standard errors across realisations
(which are independent), so time correlations are accounted for.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import NamedTuple

import numpy as np

from .. import theory
from ..measurements import Calibration
from ..precision import float64
from ..thermostats import check_thermostat
from .energy_balance import collision_fluctuation, controlled_mean, heating_fluctuation, variance_factor
from .processes import make_runner
from .runner import Runner

__all__ = ["calibrate", "CALIBRATION_SEED", "DEFAULTS", "realisations_for_run"]

CALIBRATION_SEED = 20140917
# outputs every 0.125 tau: the controlled estimate's variance is 0.76 of that at 0.25 tau for ~10% more
# time (docs/dsmc.md, "Control variates"); 2.5 tau of relaxation from a Maxwellian at the first-Sonine T_s
DEFAULTS = {"realisations": 256, "tau": 50.0, "relax_tau": 2.5, "dtau": 0.125}
_MEMORY: dict[str, dict] = {}

# Sizing the calibration from the run it serves (issue 11). c_err enters every beta - 1 as c_err/(2c).
# The run's own error of beta - 1 is about 0.5 sqrt(v/(N M)) (v = N Var(T_r)/T^2, NOTES.md); the
# calibration's, time-averaged over tau_cal, about 0.5 sqrt(v KAPPA f/(N R_cal tau_cal)), KAPPA the
# integrated autocorrelation time of T_r (x 2) in tau: measured 0.6 (N = 1024, alpha = 0.3: c_err/(2c) =
# 1.2e-4 at 256 x 50 tau, plain time average), f the control variates' variance factor
# (`energy_balance.variance_factor`; 1 without them). v and N cancel: c_err/(2c) <= RATIO x the run's error
# needs R_cal tau_cal >= KAPPA f M / RATIO^2.
KAPPA = 0.6
# 0.4 (the target share) x 0.65: at the extremum of a Kovacs hump, right after t_w where every realisation
# was rescaled and with the extremum fitted over several outputs, the run's error is 0.65 of the steady-state
# estimate (measured: Fig. 3(b), N = 1024, M = 16384: 8.8e-5 against 1.36e-4)
RATIO = 0.26
# the same with the run's own control variates (run_programme's default, white thermostat): the fitted
# extremum's error over the steady-state estimate, measured at the cooling programme to F = 0.01, N = 1024:
# 0.32 at alpha = 0.3 (Fig. 3(b), M = 16384: 4.36e-5 against 1.36e-4) and 0.23 at alpha = 0.8 (Fig. 5,
# M = 98304: 1.08e-5 against 4.75e-5); interpolated in alpha, held constant outside [0.3, 0.8]
_CONTROLLED_RUN_ERROR = ((0.3, 0.32), (0.8, 0.23))


def ratio_controlled(alpha) -> float:
    """RATIO for a run with control variates: 0.4 x its extremum's error over the steady-state estimate."""
    a, f = zip(*_CONTROLLED_RUN_ERROR)
    return 0.4 * float(np.interp(float(alpha), a, f))


def realisations_for_run(realisations: int, tau: float | None = None, alpha: float | None = None) -> int:
    """Calibration realisations for a run of `realisations`: at least `DEFAULTS["realisations"]`, and
    enough that c_err/(2c) stays under ~0.4 x the run's statistical error of beta - 1 at a hump's extremum
    (`RATIO` x its steady-state estimate; a multiple of 64). With `alpha` (white thermostat: the run and
    the calibration both use their control variates, `energy_balance`) the run's error is smaller
    (`ratio_controlled`, measured at alpha = 0.3 and 0.8) and the calibration's variance is
    `energy_balance.variance_factor(alpha)` of the plain one (measured at the default `tau` and `dtau`: a
    calibration sampled more coarsely than `DEFAULTS["dtau"]` is less precise than this sizing assumes)."""
    tau = DEFAULTS["tau"] if tau is None else float(tau)
    if not (tau > 0 and np.isfinite(tau)):
        raise ValueError(f"calibration-tau must be > 0, got {tau}")
    if alpha is None:
        need = KAPPA * int(realisations) / (RATIO**2 * tau)
    else:
        need = KAPPA * variance_factor(alpha) * int(realisations) / (ratio_controlled(alpha) ** 2 * tau)
    return max(DEFAULTS["realisations"], 64 * int(-(-need // 64)))


def _cache_file():
    root = os.environ.get("GRANULAR_JAX_CACHE", str(Path.home() / ".cache" / "granular_jax"))
    return None if root == "" else Path(root) / "dsmc_calibration.json"


def _key(**kw):
    return json.dumps(kw, sort_keys=True)


def steady_drive(alpha, dim, thermostat, T_s=None):
    """The drive a calibration runs at and the first-Sonine T_s it sustains: xi = 1 (white, T_s of (1.11)),
    gamma_G = 1 (gaussian), or the drive of first-Sonine temperature `T_s` (drag, (T-labels of
    docs/thermostats.md)). Returns (drive, T_s^theory)."""
    from .. import thermostat_theory as tt

    if thermostat.kind == "white":
        return 1.0, float(theory.steady_temperature(1.0, alpha, dim))
    if thermostat.kind == "gaussian":
        return 1.0, float(tt.steady_temperature(1.0, alpha, dim, thermostat))
    if T_s is None or not (T_s > 0 and np.isfinite(T_s)):
        raise ValueError(f"a calibration with drag needs the steady temperature it is for (T_s > 0), got {T_s}")
    return float(tt.drive_for(T_s, alpha, dim, thermostat)), float(T_s)


def time_unit(T_s, alpha, dim, thermostat):
    """Physical time per unit of the relaxation and sampling times of a steady run: tau of (1.18) at T_s
    for alpha < 1; with drag at alpha = 1 (zeta0 = 0, no (1.18) scale) the friction time 1/gamma."""
    if alpha < 1:
        return float(theory.t_of_tau(1.0, T_s, alpha, dim))
    return 1.0 / thermostat.drag


class SteadySeries(NamedTuple):
    """What `steady_series` sampled: per-realisation series (R, n) of T (in units of `Ts_th`), a2 and a3; the
    first-Sonine T_s of the drive; the runner; and the window's zero-mean noises per realisation (R, p), in
    units of `Ts_th` (`energy_balance`): the collisions' (eb-m), and under the white thermostat the
    heating's (eb-y); `control_names` says which."""

    T: np.ndarray
    a2: np.ndarray
    a3: np.ndarray
    Ts_th: float
    runner: Runner
    controls: np.ndarray
    control_names: tuple

    def time_averaged_T(self, controlled: bool = True):
        """(mean, error, estimator) of the window's T in units of `Ts_th`: the time average per realisation,
        then its mean over realisations, with the window's noises as control variates ("controlled"; not
        `controlled`, or too few realisations: "time_average")."""
        X = self.T.mean(axis=1)
        m, e, b, _ = controlled_mean(X, self.controls if controlled else np.zeros((X.size, 0)))
        return m, e, ("controlled" if np.any(b != 0) else "time_average")


def steady_series(r: Runner, *, tau, relax_tau, dtau, T_s=None) -> SteadySeries:
    """Per-realisation time series of T (in units of the first-Sonine T_s of the drive, `steady_drive`), a2
    and a3 in the steady state, sampled every `dtau` over `tau` after `relax_tau` (all in tau of (1.18)) on
    the runner `r` (fresh: its construction checked the settings); with the window's noises for the control
    variates (`SteadySeries`). Ctrl-C keeps the outputs taken (`r.interrupted`)."""
    drive, Ts_th = steady_drive(r.alpha, r.dim, r.thermostat, T_s)
    t_of_tau = time_unit(Ts_th, r.alpha, r.dim, r.thermostat)
    r.init_velocities("maxwellian", T=Ts_th)
    r.set_drive(drive)
    r.start_stage()
    r.run_until(relax_tau * t_of_tau)
    T_prev = r.sync(relax_tau * t_of_tau)["T"]
    r.start_stage()
    white = r.thermostat.kind == "white"
    n = max(1, int(round(tau / dtau)))
    Ts, a2s, a3s, noise = [], [], [], []
    bar = progress_bar(r.progress, "steady state", total=n, unit=" output")
    try:
        for k in range(1, n + 1):
            t = k * dtau * t_of_tau
            r.run_until(t)
            m = r.sync(t)
            ys = [collision_fluctuation(m["gs2"], m["gq"], r.alpha, r.dim, r.N)]
            if white:
                ys.append(heating_fluctuation(T_prev, m["T"], m["gs2"], dtau * t_of_tau, drive, r.alpha, r.dim, r.N))
            T_prev = m["T"]
            Ts.append(m["T"] / Ts_th)
            a2s.append(m["a2"])
            a3s.append(m["a3"])
            noise.append(np.stack(ys, axis=1) / Ts_th)
            if bar is not None:
                bar.update(1)
    except KeyboardInterrupt:
        # keep the outputs already taken (r.interrupted tells the caller); with none there is nothing to keep
        if not Ts or getattr(r, "lost", None):  # (lost: a second Ctrl-C killed the workers)
            raise
        r.interrupted = True
    finally:
        if bar is not None:
            bar.close()
    k = min(len(Ts), len(a2s), len(a3s), len(noise))  # an interrupt between the appends leaves one output short
    T, a2, a3 = (np.asarray(x[:k]).T for x in (Ts, a2s, a3s))
    controls = np.sum(noise[:k], axis=0)  # (R, p): sums over the window
    names = ("collisions", "heating") if white else ("collisions",)
    return SteadySeries(T, a2, a3, Ts_th, r, controls, names)


def progress_bar(progress, desc, total=None, unit=" iter"):
    """A tqdm bar when `progress` (None otherwise): loop iterations, or outputs with `total`."""
    if not progress:
        return None
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit=unit, leave=False, mininterval=0.5)


def _larger_cached(settings, entries):
    """A cached calibration of the same settings with more realisations (the most), or None."""
    want = {k: v for k, v in settings.items() if k != "realisations"}
    best = None
    for k, v in entries.items():
        try:
            s = json.loads(k)
        except ValueError:
            continue
        if (
            {a: b for a, b in s.items() if a != "realisations"} == want
            and s.get("realisations", 0) >= settings["realisations"]
            and (best is None or s["realisations"] > best["settings"]["realisations"])
        ):
            best = v
    return best


@float64
def calibrate(
    *,
    alpha,
    dim,
    particles,
    scheme="lazy",
    dtype="float32",
    realisations=None,
    tau=None,
    relax_tau=None,
    dtau=None,
    cache=True,
    progress=None,
    kick_every=None,
    at_least=False,
    thermostat=None,
    T_s=None,
    processes=None,
    devices=None,
) -> Calibration:
    """Measure c (T_s = c xi^(4/3)) and a2_s for these settings; cached per settings.

    `thermostat` (docs/thermostats.md): "white" (default); "gaussian": c of T_s = c gamma_G^2 (exact: no
    velocity scale); "drag": at the steady temperature `T_s` (required; drag has a time scale, so T_s(xi) is
    no power law), c is the ratio of the engine's T_s to the first-Sonine T_s at the drive
    `thermostat_theory.drive_for(T_s)`, used as T_s^DSMC(xi) = c T_s^Sonine(xi) near that T_s.

    `at_least`: a cached calibration of the same settings with more realisations serves too (the run
    only needs its error to be small enough). `processes`, `devices`: as `run_programme`'s (not part of the
    cache key: results are identical whatever they are). Returns a `Calibration` (c, c_err, a2_steady, a2_steady_err,
    settings); the caches hold its JSON form.
    """
    alpha = float(alpha)
    th = check_thermostat(thermostat)
    if alpha >= 1 and not th.elastic_steady_state:
        raise ValueError("alpha must be < 1 for a heated steady state (an elastic driven gas heats forever)")
    p = dict(DEFAULTS)
    for k, v in (("realisations", realisations), ("tau", tau), ("relax_tau", relax_tau), ("dtau", dtau)):
        if v is not None:
            p[k] = v
    settings = dict(
        alpha=alpha,
        dim=int(dim),
        particles=int(particles),
        scheme=scheme,
        dtype=dtype,
        seed=CALIBRATION_SEED,
        version=7,
        **p,
        # how c is estimated from the window: time averages with the collisions' and (white) the heating's
        # noise as control variates (energy_balance.py)
        c_estimator="controlled",
    )  # 7: c_estimator (the window's noises as control variates: several times smaller c_err), outputs every
    # 0.125 tau; 6: the CPU sync in blocks of realisations (its rounding); 5: majorant reset to G_MAX0 at every
    # sync, new collision arithmetic (4: padded groups, majorant follows T)
    if th.kind != "white":  # (white keeps its cache keys)
        settings.update(th.settings())
        if th.kind == "drag":
            settings["T_s"] = float(T_s) if T_s is not None else None
    if scheme == "kicks" and kick_every is not None:  # a non-default N_c moves c by ~(N_c+1)(1-alpha^2)/(dN)
        settings["kick_every"] = int(kick_every)
    key = _key(**settings)
    if cache and key in _MEMORY:
        return Calibration.from_mapping(_MEMORY[key])
    if cache and at_least and (hit := _larger_cached(settings, _MEMORY)) is not None:
        return Calibration.from_mapping(hit)
    f = _cache_file() if cache else None
    if f is not None and f.exists():
        try:
            disk = json.loads(f.read_text())
            if key in disk:
                cal = Calibration.from_mapping(disk[key])  # ValueError if damaged: measured again below
                _MEMORY[key] = disk[key]
                return cal
            if at_least and (hit := _larger_cached(settings, disk)) is not None:
                return Calibration.from_mapping(hit)
        except (OSError, ValueError):
            pass
    runner = make_runner(
        processes=processes,
        devices=devices,
        alpha=alpha,
        dim=dim,
        particles=particles,
        realisations=p["realisations"],
        seed=CALIBRATION_SEED,
        dtype=dtype,
        scheme=scheme,
        progress=progress,
        kick_every=kick_every if scheme == "kicks" else None,
        thermostat=th,
    )
    ser = steady_series(runner, tau=p["tau"], relax_tau=p["relax_tau"], dtau=p["dtau"], T_s=T_s)
    if ser.runner.interrupted:  # a shorter calibration than its settings say must never be cached or used
        raise KeyboardInterrupt
    # white, gaussian: the physical T_s at xi = 1 (gamma_G = 1) per realisation = c; drag: T_s / T_s^Sonine
    unit = 1.0 if th.kind == "drag" else ser.Ts_th
    Tm, Te, estimator = ser.time_averaged_T()
    ar = ser.a2.mean(axis=1)
    out = {
        "c": Tm * unit,
        "c_err": Te * unit,
        "a2_steady": float(ar.mean()),
        "a2_steady_err": float(ar.std(ddof=1) / np.sqrt(ar.size)),
        "settings": settings,
    }
    _MEMORY[key] = out
    if f is not None:
        try:
            f.parent.mkdir(parents=True, exist_ok=True)
            disk = json.loads(f.read_text()) if f.exists() else {}
            disk[key] = out
            f.write_text(json.dumps(disk, indent=1))
        except (OSError, ValueError):
            pass
    return Calibration.from_mapping(out)
