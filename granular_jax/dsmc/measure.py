"""Measurements of DSMC states that are not a programme: the heated steady state and free cooling.

`steady` samples the steady state under a constant drive (the calibration's series, reported with the
bias-corrected a2); `cool` follows free cooling (xi = 0) into the homogeneous cooling state and measures
Haff's cooling rate two ways.
"""

from __future__ import annotations

import math
import time

import numpy as np

from .. import theory, thermostat_theory
from ..measurements import CoolingResult, SteadyResult
from ..precision import float64
from . import observables as obs
from .calibration import progress_bar
from .processes import make_runner

__all__ = ["steady", "cool"]


@float64
def steady(
    *,
    alpha,
    dim,
    particles,
    realisations,
    seed=0,
    dtype="float32",
    scheme="lazy",
    tau=20.0,
    relax_tau=5.0,
    dtau=0.25,
    progress=None,
    chunk=20000,
    kick_every=None,
    thermostat=None,
    temperature=None,
    processes=None,
    control_variates=True,
) -> SteadyResult:
    """Heated steady state: a2, a2_err, a3, a3_err, T, T_err with T in units of T_s of (1.11) (measured over `tau`
    after `relax_tau` of relaxation, both in the rescaled time (1.18)); also the bias-corrected a2, a3 and theory.
    `thermostat` (docs/thermostats.md): white (default), gaussian (at gamma_G = 1) or drag (at the first-Sonine
    drive of `temperature`, default 1; at alpha = 1 the times are in units of 1/gamma). `control_variates`: T with
    the window's zero-mean noises as control variates (`dsmc.energy_balance`), else the plain time average.
    Returns a `SteadyResult`."""
    t0 = time.perf_counter()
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
        progress=progress,
        kick_every=kick_every,
        thermostat=thermostat,
    )
    alpha, th = r.alpha, r.thermostat
    if alpha >= 1 and not th.elastic_steady_state:
        raise ValueError(
            "alpha must be < 1 for a heated steady state (an elastic driven gas heats forever; "
            "with thermostat drag alpha = 1 is allowed)"
        )
    if th.kind != "drag" and temperature is not None:
        raise ValueError("temperature is the drag thermostat's (white and gaussian run at xi = 1, gamma_G = 1)")
    if th.kind == "drag":
        temperature = 1.0 if temperature is None else float(temperature)
        if not (temperature > 0 and math.isfinite(temperature)):
            raise ValueError(f"temperature must be > 0 and finite, got {temperature}")
    for name, x in (("tau", tau), ("relax-tau", relax_tau)):
        if not (x > 0 and math.isfinite(x)):
            raise ValueError(f"{name} must be > 0, got {x}")
    from .calibration import steady_series

    ser = steady_series(r, tau=tau, relax_tau=relax_tau, dtau=dtau, T_s=temperature)
    T, a2, a3, Ts_th = ser.T, ser.a2, ser.a3, ser.Ts_th
    Tm, Te, T_estimator = ser.time_averaged_T(controlled=control_variates)
    am, ae = obs.mean_err(a2.mean(axis=1))
    a3m, a3e = obs.mean_err(a3.mean(axis=1))
    a2c = float(obs.bias_corrected_a2(am, dim, particles))
    if r.interrupted:  # Ctrl-C during sampling: the outputs taken so far, flagged
        tau = T.shape[1] * dtau
    return SteadyResult(
        a2=float(am),
        a2_err=float(ae),
        a3=float(a3m),
        a3_err=float(a3e),
        T=float(Tm),
        T_err=float(Te),
        a2_bias_corrected=a2c,
        a3_bias_corrected=float(obs.bias_corrected_a3(a3m, a2c, dim, particles)),
        a2_theory=float(
            theory.a2_steady(alpha, dim) if th.kind == "white" else thermostat_theory.steady_a2(Ts_th, alpha, dim, th)
        ),
        c=float(Tm * Ts_th),
        c_err=float(Te * Ts_th),
        alpha=alpha,
        dim=dim,
        particles=particles,
        realisations=realisations,
        seed=seed,
        dtype=dtype,
        scheme=scheme,
        tau=tau,
        relax_tau=relax_tau,
        kick_every=r.base_cfg.kick_every if scheme == "kicks" else None,
        candidates=r.candidates,
        majorant_violations=r.majorant_violations(),
        interrupted=bool(r.interrupted),
        wall_s=time.perf_counter() - t0,
        thermostat=th.kind,
        drag=th.drag,
        T_s_theory=Ts_th,
        T_estimator=T_estimator,
    )


@float64
def cool(
    *,
    alpha,
    dim,
    particles,
    realisations,
    seed=0,
    dtype="float32",
    s_relax=None,
    s_measure=None,
    dlnT=0.1,
    progress=None,
    chunk=20000,
    processes=None,
) -> CoolingResult:
    """Free cooling from a Maxwellian at T = 1 (xi = 0): Haff's law and the homogeneous cooling state.

    After `s_relax` collisions per particle (default 10/(1 - alpha^2), several a2 relaxation times),
    over `s_measure` more (default the same), measures:
    `cooling_rate` = -d ln T / ds (s = 2 x accepted collisions / N), by least squares of ln T_r on s_r per
    realisation, then averaged; `cooling_rate_collisions` = (1 - alpha^2) <(g.sigma)^2> / (4 d T) over the
    accepted collisions (T the logarithmic mean over each output interval); `a2`, `a3` (Eq. a3-def of
    `observables`, time-averaged like a2) and the first-Sonine
    form (1 - alpha^2)/d (1 + 3 a2/16)/(1 - a2/16) with the bias-corrected a2. Returns a `CoolingResult`.
    """
    t0 = time.perf_counter()
    r = make_runner(  # the engine's construction checks alpha, dim, N, R and dtype, once
        processes=processes,
        alpha=alpha,
        dim=dim,
        particles=particles,
        realisations=realisations,
        seed=seed,
        dtype=dtype,
        chunk=chunk,
        progress=progress,
    )
    alpha = r.alpha
    if alpha >= 1:
        raise ValueError("alpha must be < 1 for free cooling (an elastic gas does not cool)")
    lam = (1 - alpha**2) / dim  # approximate -dlnT/ds
    s_relax = 10.0 / (1 - alpha**2) if s_relax is None else float(s_relax)
    s_measure = 10.0 / (1 - alpha**2) if s_measure is None else float(s_measure)
    z0 = float(theory.zeta0(alpha, dim))
    r.init_velocities("maxwellian", T=1.0)
    r.set_drive(0.0)
    r.start_stage()
    # Output times from Haff's law T = (1 + z0 t/2)^-2: a drop of dlnT per output.
    n_rel = max(1, int(math.ceil(lam * s_relax / dlnT)))
    n_meas = max(3, int(math.ceil(lam * s_measure / dlnT)))
    ks = np.arange(1, n_rel + n_meas + 1)
    times = (2 / z0) * (np.exp(ks * dlnT / 2) - 1)
    Ts, a2s, a3s, ss, gs = [], [], [], [], []
    bar = progress_bar(r.progress, "free cooling", total=times.size, unit=" output")
    try:
        for t in times:
            r.run_until(t)
            m = r.sync(t)
            Ts.append(m["T"])
            a2s.append(m["a2"])
            a3s.append(m["a3"])
            ss.append(2.0 * m["n_acc"] / particles)
            gs.append(m["gs2"])
            if bar is not None:
                bar.update(1)
    except KeyboardInterrupt:
        # keep what was measured if the homogeneous cooling state was reached and 3 outputs taken in it
        if len(Ts) < n_rel + 3 or getattr(r, "lost", None):  # (lost: the workers were killed, nothing to ask)
            raise
        r.interrupted = True
        s_measure = s_measure * (len(Ts) - n_rel) / n_meas
    finally:
        if bar is not None:
            bar.close()
    T = np.asarray(Ts).T[:, n_rel - 1 :]
    a2 = np.asarray(a2s).T[:, n_rel:]
    a3 = np.asarray(a3s[: len(Ts)]).T[:, n_rel:]
    s = np.asarray(ss).T[:, n_rel - 1 :]
    gs2 = np.asarray(gs).T[:, n_rel:]
    lnT = np.log(T)
    sc = s - s.mean(axis=1, keepdims=True)
    slope = -np.sum(sc * (lnT - lnT.mean(axis=1, keepdims=True)), axis=1) / np.sum(sc * sc, axis=1)
    rate, rate_err = obs.mean_err(slope)
    # per interval: (1 - alpha^2) sum (g.s)^2 / (4 d T_lm n_acc); n_acc = N ds / 2
    T0, T1 = T[:, :-1], T[:, 1:]
    with np.errstate(invalid="ignore", divide="ignore"):
        T_lm = np.where(T0 == T1, T0, (T0 - T1) / np.log(T0 / T1))
    n_int = np.diff(s, axis=1) * particles / 2
    per_real = (1 - alpha**2) * gs2.sum(axis=1) / (4 * dim) / np.sum(n_int * T_lm, axis=1)
    rc, rc_err = obs.mean_err(per_real)
    am, ae = obs.mean_err(a2.mean(axis=1))
    a2c = float(obs.bias_corrected_a2(am, dim, particles))
    a3m, a3e = obs.mean_err(a3.mean(axis=1))
    rate_son = float(lam * (1 + 3 * a2c / 16) / (1 - a2c / 16))
    return CoolingResult(
        a2=float(am),
        a2_err=float(ae),
        a3=float(a3m),
        a3_err=float(a3e),
        cooling_rate=float(rate),
        cooling_rate_err=float(rate_err),
        cooling_rate_collisions=float(rc),
        cooling_rate_collisions_err=float(rc_err),
        cooling_rate_sonine=rate_son,
        # the same with the finite-N factor: pairs about the centre of mass have <g^2> = 2 d T N/(N - 1)
        cooling_rate_sonine_finite_N=rate_son * particles / (particles - 1),
        a2_bias_corrected=a2c,
        a3_bias_corrected=float(obs.bias_corrected_a3(a3m, a2c, dim, particles)),
        a2_hcs_theory=float(theory.a2_hcs(alpha, dim)),
        energy_balance=float(np.max(np.abs((T0 - T1) - (1 - alpha**2) / 4 * gs2 * 2 / (dim * particles)) / T0)),
        alpha=alpha,
        dim=dim,
        particles=particles,
        realisations=realisations,
        seed=seed,
        dtype=dtype,
        s_relax=s_relax,
        s_measure=s_measure,
        candidates=r.candidates,
        majorant_violations=r.majorant_violations(),
        interrupted=bool(r.interrupted),
        wall_s=time.perf_counter() - t0,
    )
