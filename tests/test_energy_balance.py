"""The control variates of dsmc/energy_balance.py: the heating's fluctuation (eb-y) and the collisions' own
noise (eb-m) have zero mean; with them the calibration's c and a Kovacs run's beta - 1 keep their value and
lose much of their error."""

import numpy as np
import pytest

from granular_jax import kovacs_programme
from granular_jax.dsmc import calibration as cal
from granular_jax.dsmc.energy_balance import (
    collision_fluctuation,
    controlled_mean,
    controlled_temperatures,
    heating_fluctuation,
    kick_start_mean,
    mean_cos2,
    variance_factor,
)
from granular_jax.dsmc.run import execute, finish
from granular_jax.dsmc.runner import Runner


def _series(scheme, R=256, N=64, tau=10.0, alpha=0.3, seed=3, dim=2):
    r = Runner(alpha=alpha, dim=dim, particles=N, realisations=R, seed=seed, scheme=scheme, progress=False)
    return cal.steady_series(r, tau=tau, relax_tau=2.0, dtau=0.25)


@pytest.mark.parametrize("scheme,dim", [("lazy", 2), ("kicks", 2), pytest.param("lazy", 3, marks=pytest.mark.slow)])
def test_the_window_noises_have_zero_mean(scheme, dim):
    # Y (eb-y) and M (eb-m) have mean exactly 0 whatever the state. Tolerance: 3.5 standard errors of the 256
    # realisations' mean. It could be false: without the centring's (1 - 1/N) Y's mean would be xi^2 W / N
    # (in units of Ts_th) at N = 64 over 10 tau, over 5 standard errors (asserted below); M with a wrong
    # <cos^2 theta> (1/2 for disks, 2/3 for spheres) would be off by 1/6 of the dissipation, ~N standard errors
    s = _series(scheme, dim=dim)
    assert s.control_names == ("collisions", "heating")
    for j in range(2):
        c = s.controls[:, j]
        se = c.std(ddof=1) / np.sqrt(c.size)
        assert abs(c.mean()) < 3.5 * se, (s.control_names[j], c.mean(), se)
    r = s.runner
    W = 10.0 * cal.time_unit(s.Ts_th, r.alpha, r.dim, r.thermostat)
    Y = s.controls[:, 1]
    assert W / r.N / s.Ts_th > 5 * Y.std(ddof=1) / np.sqrt(Y.size)


def test_controlled_estimate_is_consistent_and_smaller():
    # The controlled mean and the plain time average estimate the same <X>: their difference within 3
    # standard errors of the plain one (loose: they are correlated); the controlled error below 0.6 of the
    # plain one at alpha = 0.3 (measured 0.40 at N = 64 over 50 tau; over 10 tau the window's ends weigh
    # more; 256 realisations put ~9% statistical spread on an error ratio)
    s = _series("lazy", alpha=0.3)
    X = s.T.mean(axis=1)
    plain, plain_err = X.mean(), X.std(ddof=1) / np.sqrt(X.size)
    m, e, b, ratio = controlled_mean(X, s.controls)
    assert abs(m - plain) < 3 * plain_err
    assert e < 0.6 * plain_err, (e, plain_err)
    assert b[1] > 0 and b[0] < 0  # more heating: hotter; more dissipation than the pairs made likely: colder
    assert ratio == pytest.approx((e / plain_err) ** 2, rel=0.05)
    assert s.time_averaged_T()[:2] == (m, e) and s.time_averaged_T()[2] == "controlled"


def test_noise_formulas():
    # (eb-y) term by term: a state that lost exactly what it dissipated and gained exactly the mean heating
    N, d, alpha, xi2, dt = 100, 2, 0.5, 2.0, 0.1
    gs2 = np.array([3.0, 0.0])
    T1 = 1.0 - (1 - alpha**2) / (2 * d * N) * gs2 + (1 - 1 / N) * xi2 * dt
    assert heating_fluctuation(np.ones(2), T1, gs2, dt, xi2, alpha, d, N) == pytest.approx([0.0, 0.0], abs=1e-15)
    # (eb-m): the dissipation that the pairs made likely gives 0
    assert collision_fluctuation(np.array([2.0]), np.array([3.0]), alpha, 2, N) == pytest.approx([0.0], abs=1e-15)
    assert collision_fluctuation(np.array([1.5]), np.array([3.0]), alpha, 3, N) == pytest.approx([0.0], abs=1e-15)
    assert (mean_cos2(2), mean_cos2(3)) == (2 / 3, 0.5)


def test_controlled_mean_recovers_a_known_mean():
    # synthetic: X = mu + Y1 - 0.5 Y2 + e with Y of known zero mean: the controlled estimate's error is that of e
    rng = np.random.default_rng(0)
    Y, e = rng.normal(0, 3, (4000, 2)), rng.normal(0, 1, 4000)
    m, err, b, ratio = controlled_mean(2.0 + Y[:, 0] - 0.5 * Y[:, 1] + e, Y)
    assert abs(m - 2.0) < 3 * err
    assert err == pytest.approx(1 / np.sqrt(4000), rel=0.05)
    assert b == pytest.approx([1.0, -0.5], abs=0.02)
    assert ratio == pytest.approx(1 / (1 + 9 * 1.25), rel=0.1)
    # a control without spread is dropped (coefficient 0), a non-finite one too
    m1, err1, b1, _ = controlled_mean(2.0 + Y[:, 0] + e, np.stack([Y[:, 0], np.zeros(4000)], axis=1))
    assert b1[1] == 0 and abs(m1 - 2.0) < 3 * err1


def test_variance_factor_and_sizing():
    assert 0.1 < variance_factor(0.3) < 0.3 and variance_factor(0.8) < variance_factor(0.3)
    assert variance_factor(0.3, white=False) == 1.0
    # the calibration's realisations shrink (white) against the plain sizing
    full = cal.realisations_for_run(16384)
    cv = cal.realisations_for_run(16384, alpha=0.3)
    assert cv < full and cv % 64 == 0
    assert cal.realisations_for_run(100, alpha=0.3) == cal.DEFAULTS["realisations"]


def test_kovacs_run_with_control_variates():
    # A Kovacs cooling run (alpha = 0.3, N = 64, 512 realisations): the controlled beta - 1 has the plain
    # one's value within 3 of the plain errors at every output (loose: correlated) and a smaller error after
    # t_w; the result says which estimator it used; control_variates=False gives the plain statistics
    prog = kovacs_programme("cooling", 0.0, temperature_change=0.1, tau_max=0.5, n_outputs=6, relax_tau=1.0)
    c = {"c": 0.70, "c_err": 1e-4, "a2_steady": 0.06, "a2_steady_err": 1e-4}
    r = Runner(alpha=0.3, dim=2, particles=64, realisations=512, seed=4, progress=False)
    records = execute(prog, r, c["c"])
    final = records[-1]
    assert final["T_start"] == pytest.approx(np.full(512, 0.1))  # rescaled to F at the crossing
    assert final["gq"].shape == final["T"].shape and final["xi2"] > 0
    res, _ = finish(prog, r, records, c, n_boot=10)
    plain, _ = finish(prog, r, records, c, n_boot=10, control_variates=False)
    assert res.meta["T_estimator"] == "controlled" and res.meta["control_variates"] == ["collisions", "heating"]
    assert plain.meta["T_estimator"] == "ensemble_mean" and plain.meta["control_variates"] is None
    b, be = np.asarray(res.beta_minus_1), np.asarray(res.beta_minus_1_err)
    bp, bpe = np.asarray(plain.beta_minus_1), np.asarray(plain.beta_minus_1_err)
    assert np.all(np.abs(b - bp)[1:] < 3 * bpe[1:])
    assert np.all(be[1:] < 0.9 * bpe[1:]), (be, bpe)
    # the same columns through the function directly
    Z, ratio, names = controlled_temperatures(final, 0.3, 2, 64)
    assert np.all(ratio[1:] < 0.8) and ratio[0] == 1.0  # nothing to control at t_w itself
    # too few realisations: the plain mean
    small = {k: (v[:32] if isinstance(v, np.ndarray) and v.shape[:1] == (512,) else v) for k, v in final.items()}
    assert controlled_temperatures(small, 0.3, 2, 64) is None


def test_collision_noise_has_zero_mean_under_the_gaussian_thermostat():
    # Under the Gaussian thermostat the majorant follows a schedule between syncs (engine.py): a candidate at
    # which it adapts was accepted with the majorant before the adaptation, and gq must use that one (with the
    # adapted one M's mean was -3.0 standard errors at 512 realisations in the review of this change: about -6
    # at these 2048). Only the collisions' control exists there. Tolerance: 3.5 standard errors of the mean.
    r = Runner(alpha=0.3, dim=2, particles=16, realisations=2048, seed=1, progress=False, thermostat="gaussian")
    s = cal.steady_series(r, tau=20.0, relax_tau=1.0, dtau=0.125)
    assert s.control_names == ("collisions",) and r.majorant_adaptations() > 0
    M = s.controls[:, 0]
    assert abs(M.mean()) < 3.5 * M.std(ddof=1) / np.sqrt(M.size)


def test_no_heating_control_without_heating():
    # a final stage with xi = 0 (free cooling): the heating's sum is float32 rounding, not a zero-mean noise,
    # so only the collisions' control is used
    rng = np.random.default_rng(1)
    R, K = 128, 4
    rec = {
        "T": 1 + 0.01 * rng.normal(size=(R, K)),
        "gs2": rng.uniform(1, 2, (R, K)),
        "gq": rng.uniform(1, 2, (R, K)),
        "t": np.arange(K, dtype=float),
        "T_start": np.ones(R),
        "xi2": 0.0,
    }
    assert controlled_temperatures(rec, 0.3, 2, 64)[2] == ["collisions"]
    assert controlled_temperatures(dict(rec, xi2=1.0), 0.3, 2, 64)[2] == ["collisions", "heating"]
    assert controlled_temperatures(dict(rec, T_start=None), 0.3, 2, 64) is None


def test_kick_start_mean_only_where_the_programme_fixes_it():
    import dataclasses

    heat = kovacs_programme("heating", float("inf"), temperature_change=2.0, tau_max=1, n_outputs=5)
    assert kick_start_mean(heat) == 2.0 and kick_start_mean(heat.to_dict()) == 2.0  # a saved run's header too
    # cooling (each realisation rescaled to F at its crossing) and a heating window of finite length: not fixed
    assert kick_start_mean(kovacs_programme("cooling", 0.0, temperature_change=0.01, tau_max=1)) is None
    assert kick_start_mean(kovacs_programme("heating", 3.0, temperature_change=2.0, tau_max=1)) is None
    # a kick after a window of nonzero length leaves T_before away from its drive's steady mean: not fixed
    w = heat.stages[0]
    later = dataclasses.replace(
        heat, stages=(dataclasses.replace(w, end=dataclasses.replace(w.end, t=0.5)), heat.stages[1])
    )
    assert kick_start_mean(later) is None
    # ... nor a kick from another drive's steady state, a Maxwellian start, a short relaxation, a tau_w
    # programme (no kick) or a third stage
    from granular_jax.programme import Maxwellian, SteadyState

    other = dataclasses.replace(heat, initial=SteadyState(T_s=0.5, relax_tau=5.0))
    assert kick_start_mean(other) is None
    assert kick_start_mean(dataclasses.replace(heat, initial=Maxwellian(T=1.0))) is None
    short = kovacs_programme("heating", float("inf"), temperature_change=2.0, tau_max=1, relax_tau=1.0)
    assert kick_start_mean(short) is None
    assert kick_start_mean(kovacs_programme("heating", 3.0, tau_w=0.5, tau_max=1)) is None
    assert kick_start_mean(dataclasses.replace(heat, stages=(*heat.stages, heat.stages[1]))) is None


def test_the_start_control_is_exact_at_t_w_and_unbiased():
    """Synthetic final stage: T_k = F + e^{-k} (T_start - F) + noise, T_start - F zero-mean. With the start
    as a control Z_0 = F exactly, and each Z_k keeps the mean of T_k (within 3 of its standard error) with a
    smaller spread where the start is remembered."""
    rng = np.random.default_rng(5)
    R, K, F = 4000, 6, 2.0
    t = np.arange(K, dtype=float) * 0.2
    T0 = F + 0.05 * rng.standard_normal(R)
    T = F + np.exp(-t)[None, :] * (T0 - F)[:, None] + 0.005 * rng.standard_normal((R, K)) * (t > 0)
    rec = {"T": T, "gs2": np.zeros((R, K)), "gq": np.zeros((R, K)), "t": t, "T_start": T0, "xi2": None}
    Z, left, names = controlled_temperatures(rec, 0.8, 2, 64, T_start_mean=F)
    assert names == ["collisions", "start"]  # (the zero collision noise has no spread: dropped, b = 0)
    assert np.all(Z[:, 0] == pytest.approx(F, abs=1e-12)) and left[0] < 1e-12
    se = Z.std(axis=0, ddof=1) / np.sqrt(R)
    assert np.all(np.abs(Z.mean(axis=0)[1:] - F) < 3 * se[1:])
    assert np.all(Z[:, 1:].std(axis=0) < 0.5 * T[:, 1:].std(axis=0))  # 0.05 e^{-t} against 0.005: most removed
    # without the mean the stage is as before: no start control
    assert controlled_temperatures(rec, 0.8, 2, 64)[2] == ["collisions"]
    # a start without spread (the Gaussian thermostat's kick is a rescale to F): nothing to regress
    exact = dict(rec, T_start=np.full(R, F))
    assert controlled_temperatures(exact, 0.8, 2, 64, T_start_mean=F)[2] == ["collisions"]
