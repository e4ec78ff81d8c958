"""DSMC physics against exact identities and the first-Sonine theory.

Every stochastic tolerance is a multiple of the run's own standard error
(across independent realisations), plus, where a theory is compared, the
stated accuracy of that theory.
"""

import math

import numpy as np
import pytest

from granular_jax import theory
from granular_jax.dsmc import cool, steady
from granular_jax.dsmc.observables import bias_corrected_a2
from granular_jax.dsmc.runner import Runner


@pytest.mark.parametrize("d,a2_start", [(3, 0.4), (2, -0.2)])
def test_elastic_gas_keeps_T_and_relaxes_to_the_finite_N_equilibrium(d, a2_start):
    # alpha = 1, no drive: energy exactly conserved, and every start relaxes to the microcanonical
    # equilibrium (uniform on the shell of fixed energy and zero momentum, d(N - 1) degrees of freedom).
    # Estimator: per realisation a2_r = (d/(d+2)) m4_r / m2_r^2 - 1 of the velocities about that
    # realisation's centre of mass (engine.py::_synchronise), time-averaged per realisation over the
    # samples, then averaged over realisations (which are independent: se = std/sqrt(R)). Its mean there
    # is -2/(d(N - 1) + 2), not 0 and not the naive -2/(dN + 2). N = 8 makes the two forms differ by
    # 1.0e-2 (d = 3) and 1.4e-2 (d = 2), against a standard error of 0.75e-3 and 1.2e-3 at these sizes
    # (measured: -0.08709(75) and -0.1246(12), 0.2 and 0.4 se from the centre-of-mass form, 13.6 and
    # 11.2 se from the naive one). Starts on both sides: Gamma speed family, ensemble-mean estimator
    # +0.086 (d = 3) and -0.220 (d = 2) at N = 8.
    N, R = 8, 1024
    want, naive = -2 / (d * (N - 1) + 2), -2 / (d * N + 2)
    r = Runner(alpha=1.0, dim=d, particles=N, realisations=R, seed=11, progress=False)
    r.init_velocities("sonine", T=1.0, a2=a2_start)
    T0 = r.T.copy()
    se0 = r.a2.std(ddof=1) / math.sqrt(R)
    assert abs(r.a2.mean() - want) > 10 * se0  # the start is far from the equilibrium
    r.set_drive(0.0)
    r.start_stage()
    a2s, Ts = [], []
    for t in np.arange(4.0, 40.0, 0.5):  # 14 (d = 2) / 28 (d = 3) collisions per particle before the first sample
        r.run_until(t)
        m = r.sync(t)
        a2s.append(m["a2"])
        Ts.append(m["T"])
    # energy kept to float32 rounding (a random walk over 560 (d = 2) / 1100 (d = 3) collisions and 72
    # synchronisations per realisation: max 0.9e-5 relative observed over all samples)
    np.testing.assert_allclose(np.asarray(Ts), np.broadcast_to(T0, (len(Ts), R)), rtol=2e-5)
    per_r = np.asarray(a2s).mean(axis=0)  # (R,): independent across realisations
    mean, se = per_r.mean(), per_r.std(ddof=1) / math.sqrt(R)
    assert abs(mean - want) < 4 * se, (mean, se, want)  # the centre-of-mass form
    assert abs(mean - naive) > 4 * se, (mean, se, naive)  # distinguishably not the naive form
    assert abs(mean) > 4 * se  # nor 0


def _haff(alpha, d, N, R, *, seed, s_relax, s_measure, K=21):
    """Free cooling from a Maxwellian at T = 1 (Runner directly): after about `s_relax` collisions per
    particle, K outputs uniform in t over about `s_measure` more. Returns the times and the per-realisation
    T (R, K) and a2 (R, K). Output times from the first-Sonine Haff law (only to place them)."""
    z = float(theory.zeta0(alpha, d)) * (1 + 3 * float(theory.a2_hcs(alpha, d)) / 16)
    lam = (1 - alpha**2) / d  # ~ -dlnT/ds, so 1/sqrt(T) ~ exp(lam s / 2)
    t_of_s = lambda s: 2 * (math.exp(lam * s / 2) - 1) / z  # noqa: E731
    times = np.linspace(t_of_s(s_relax), t_of_s(s_relax + s_measure), K)
    r = Runner(alpha=alpha, dim=d, particles=N, realisations=R, seed=seed, progress=False)
    r.init_velocities("maxwellian", T=1.0)
    r.set_drive(0.0)
    r.start_stage()
    Ts, a2s = [], []
    for t in times:
        r.run_until(t)
        m = r.sync(t)
        Ts.append(m["T"])
        a2s.append(m["a2"])
    return times, np.asarray(Ts).T, np.asarray(a2s).T


def _quadratic_fit_stats(times, T):
    """Fit f(<T>(t)) = c0 + c1 x + c2 x^2, x = (t - t_mid)/L in [-1/2, 1/2], for f = T^(-1/2) (Haff) and
    f = ln T (exponential cooling, the alternative), on the ensemble-mean T. Returns, for each f,
    (slope at mid-window in 1/t, relative change of the slope across the window 2 c2/c1), with jackknife
    standard errors over the (independent) realisations: (values (2, 2), errors (2, 2))."""
    L = times[-1] - times[0]
    x = (times - 0.5 * (times[0] + times[-1])) / L
    P = np.linalg.pinv(np.vander(x, 3))  # rows: c2, c1, c0

    def stats(Tm):
        out = []
        for f in (1 / np.sqrt(Tm), np.log(Tm)):
            c2, c1, _ = P @ f
            out.append((c1 / L, 2 * c2 / c1))
        return np.asarray(out)

    R = T.shape[0]
    S = T.sum(axis=0)
    full = stats(S / R)
    loo = np.array([stats((S - T[r]) / (R - 1)) for r in range(R)])
    err = np.sqrt((R - 1) / R * np.sum((loo - loo.mean(axis=0)) ** 2, axis=0))
    return full, err


def _check_haff(alpha, d, N, times, T, a2_accuracy=0.1):
    """Haff's law T = T0/(1 + zeta sqrt(T0) t/2)^2: 1/sqrt(<T>) linear in t with slope zeta/2, zeta =
    zeta0 (1 + 3 a2/16) from dT/dt = -zeta0 T^(3/2)(1 + 3 a2/16) (paper (1.7) without drive), a2 = a2_HCS.

    Finite N: velocities about the centre of mass give pairs <g^2> = 2 d T N/(N - 1) exactly, so the
    loss rate, ~ <|g|^3>, carries (N/(N - 1))^(3/2) at leading order (+0.6% at N = 256: included).
    Tolerance on the slope, relative: 4 jackknife se + the accuracy of the first-Sonine a2_HCS
    (a2_accuracy |a2_HCS|, times 3/16) + 3e-3 for the neglected O(a2^2) and a3 terms of the rate (of
    order 1e-3 or less for |a2| <= 0.15, |a3| ~ 1e-2) + 1/N for the remaining O(1/N) effects (the spread
    of T_r across realisations, the pair distribution's shape; measured +0.25/N at N = 64). At N = 1024
    (slow test) slope and prediction agree to 3e-4 relative, so the allowances are not tuned to pass."""
    (haff, expo), (haff_e, expo_e) = _quadratic_fit_stats(times, T)
    slope, curv = haff
    # linear: the slope of 1/sqrt(<T>) changes by less than 4 se across the window (a decade in 1/sqrt(T))
    assert abs(curv) < 4 * haff_e[1], (curv, haff_e[1])
    # the same statistic has the power to see a curved law: ln<T> (exponential cooling) is far from linear
    assert abs(expo[1]) > 10 * expo_e[1], (expo, expo_e)
    a2h = float(theory.a2_hcs(alpha, d))
    n_fac = (N / (N - 1)) ** 1.5
    pred = float(theory.zeta0(alpha, d)) / 2 * (1 + 3 * a2h / 16) * n_fac
    tol = 4 * haff_e[0] + pred * (3 / 16 * a2_accuracy * abs(a2h) + 3e-3 + 1 / N)
    assert abs(slope - pred) < tol, (slope, haff_e[0], pred, tol)
    return slope, haff_e[0], pred, tol, curv, haff_e[1]


def test_haff_law_small():
    # alpha = 0.3, d = 2: a2 relaxes at ~1.6 per collision per particle (theory.kurtosis_rate), so 5
    # collisions per particle reach the HCS (e^-8); 10 more span a decade in 1/sqrt(T). Measured
    # (seed 3, ~4 s): slope/(zeta0/2) = 1.0339(16) against 1.0346 predicted (tolerance 0.016), relative
    # change of the slope across the window 0.004(6); ln<T> gives -2.06(5e-3).
    alpha, d, N, R = 0.3, 2, 256, 1024
    times, T, _ = _haff(alpha, d, N, R, seed=3, s_relax=5.0, s_measure=10.0)
    slope, se, pred, tol, _, _ = _check_haff(alpha, d, N, times, T)
    # and the non-Gaussian correction 3 a2_HCS/16 (2.9%) is resolved: the Maxwellian Haff rate is out
    maxwell = float(theory.zeta0(alpha, d)) / 2 * (N / (N - 1)) ** 1.5
    assert abs(slope - maxwell) > tol, (slope, maxwell, tol)


@pytest.mark.slow
@pytest.mark.parametrize("alpha,d,s_relax,s_measure", [(0.3, 2, 5.0, 10.0), (0.5, 3, 8.0, 20.0)])
def test_haff_law_large(alpha, d, s_relax, s_measure):
    # N = 1024: the finite-N allowance is 1e-3; s_relax ~ 8 a2 relaxation times (1.6 and 1.0 per
    # collision per particle), s_measure a decade in 1/sqrt(T).
    N, R = 1024, 1024
    times, T, _ = _haff(alpha, d, N, R, seed=13, s_relax=s_relax, s_measure=s_measure, K=31)
    print("haff", alpha, d, _check_haff(alpha, d, N, times, T))


def _check_cool(out, tol_a2_rel):
    """Checks on `cool`'s output; returns the first-Sonine rate with its finite-N factor."""
    alpha, d, N = out["alpha"], out["dim"], out["particles"]
    # Energy bookkeeping (exact up to rounding): each output interval's temperature drop equals the counted
    # loss (1 - alpha^2)/4 sum (g.sigma_hat)^2 x 2/(dN); float32 (eps 1.2e-7), ~2.3 eps observed.
    assert out["energy_balance"] < 10 * np.finfo(np.float32).eps, out["energy_balance"]
    # -dlnT/ds (least squares of ln T_r on s_r) against the per-collision form (1 - alpha^2)<(g.sigma)^2>/(4dT)
    # over accepted collisions. Interval by interval the two are the same number (by the balance above:
    # (T0 - T1)/(T_lm ds) = ln(T0/T1)/ds with T_lm the logarithmic mean), so this is a bookkeeping identity;
    # the aggregates differ only in how they weight the intervals (least squares over outputs against a
    # T-weighted ratio of sums), i.e. by the interval-to-interval spread of the rate (measured 0.5-1.2%
    # apart, ~1.5 se), not by rounding. The two are positively correlated, so 4 x the hypot of their se
    # bounds the se of the difference from above.
    tol = 4 * math.hypot(out["cooling_rate_err"], out["cooling_rate_collisions_err"])
    assert abs(out["cooling_rate"] - out["cooling_rate_collisions"]) < tol
    # First-Sonine form (1 - alpha^2)/d (1 + 3 a2/16)/(1 - a2/16) at the measured (bias-corrected) a2, times
    # N/(N - 1): pairs about the centre of mass have <g^2> = 2 d T N/(N - 1) exactly, and the loss per
    # collision ~ <|g|^3>/<|g|>. Allowance: 3e-3 for the neglected a2^2 and a3 terms, 1/N for the other
    # O(1/N) effects (measured ~0.4/N at N = 64), plus 4 se of the rate and of the form through a2
    # (d ln(form)/d a2 = 1/4, times the slope of the bias correction).
    son = out["cooling_rate_sonine_finite_N"]
    g = 1 / (1 - (d + 12) / (d * N))
    for key in ("cooling_rate", "cooling_rate_collisions"):
        err = math.hypot(out[key + "_err"], son * g * out["a2_err"] / 4)
        assert abs(out[key] - son) < 4 * err + (3e-3 + 1 / N) * son, (key, out[key], err, son)
    # a2 reaches a2_HCS (eq:a2hcs) within the accuracy of that first-Sonine value (tol_a2_rel) and 4 se
    a2_th = float(theory.a2_hcs(alpha, d))
    assert abs(out["a2_bias_corrected"] - a2_th) < tol_a2_rel * abs(a2_th) + 4 * g * out["a2_err"]
    return son


def test_free_cooling_haff_rate_and_hcs():
    # alpha = 0.3, d = 2, N = 256, 256 realisations (~3 s). Measured (seed 3): -dlnT/ds = 0.47271(78),
    # per-collision form 0.47495(121), first-Sonine x N/(N-1) 0.47378 (tolerance 0.0069); a2 (corrected)
    # 0.1475(36) against a2_HCS = 0.1524 (10% of a2_HCS allowed: docs/dsmc.md measures -3% to -8% here).
    out = cool(alpha=0.3, dim=2, particles=256, realisations=256, seed=3, progress=False)
    _check_cool(out, 0.1)


def test_heated_steady_state_small():
    alpha, d, N = 0.3, 2, 512
    out = steady(alpha=alpha, dim=d, particles=N, realisations=32, seed=5, tau=10.0, progress=False)
    # T within 1% of (1.11) (O(1/N) finite-size shift ~ -0.3% at N = 512)
    assert abs(out["T"] - 1) < 0.01 + 4 * out["T_err"]
    a2_th = float(theory.a2_steady(alpha, d))
    assert abs(out["a2_bias_corrected"] - a2_th) < max(0.1 * abs(a2_th), 0.002) + 4 * out["a2_err"]


@pytest.mark.parametrize("alpha,d", [(0.0, 2), (0.3, 2), (0.8, 2), (0.5, 3)])
@pytest.mark.slow
def test_heated_steady_state_against_theory(alpha, d):
    N = 1024
    out = steady(alpha=alpha, dim=d, particles=N, realisations=64, seed=7, tau=40.0, progress=False)
    print(
        "steady",
        alpha,
        d,
        {k: out[k] for k in ("T", "T_err", "a2", "a2_err", "a2_bias_corrected", "a2_theory", "c", "c_err", "wall_s")},
    )
    assert abs(out["T"] - 1) < 0.01
    a2_th = float(theory.a2_steady(alpha, d))
    assert abs(out["a2_bias_corrected"] - a2_th) < max(0.1 * abs(a2_th), 0.002) + 3 * out["a2_err"]


@pytest.mark.slow
@pytest.mark.parametrize("alpha,d,rel", [(0.3, 2, 0.1), (0.8, 3, 0.1), (0.8, 2, 0.25)])
def test_free_cooling_large(alpha, d, rel):
    # rel: accuracy allowed to (eq:a2hcs). At alpha = 0.8, d = 2 the DSMC a2_HCS is -0.0266(7), 18% below
    # the first-Sonine -0.0225, independent of N (256, 1024, 4096 agree); d = 3 agrees with its formula,
    # and the cooling rate agrees with the first-Sonine rate form evaluated at the measured a2 to 1e-3.
    # See docs/dsmc.md ("Free cooling at alpha = 0.8, d = 2").
    out = cool(alpha=alpha, dim=d, particles=1024, realisations=64, seed=9, progress=False)
    print(
        "cool",
        alpha,
        d,
        {
            k: out[k]
            for k in (
                "a2",
                "a2_err",
                "a2_bias_corrected",
                "a2_hcs_theory",
                "cooling_rate",
                "cooling_rate_err",
                "cooling_rate_collisions",
                "cooling_rate_sonine",
                "wall_s",
            )
        },
    )
    _check_cool(out, rel)


@pytest.mark.slow
def test_noise_schemes_agree():
    # a2_s and c of the exact lazy noise and of the paper's kicks (N_c = 1 at N = 1024)
    outs = {
        sch: steady(alpha=0.3, dim=2, particles=1024, realisations=64, seed=21, tau=40.0, scheme=sch, progress=False)
        for sch in ("lazy", "kicks")
    }
    for sch, o in outs.items():
        print("scheme", sch, {k: o[k] for k in ("a2", "a2_err", "c", "c_err")})
    la, ki = outs["lazy"], outs["kicks"]
    assert abs(la["a2"] - ki["a2"]) < 4 * math.hypot(la["a2_err"], ki["a2_err"])
    assert abs(la["c"] - ki["c"]) < 4 * math.hypot(la["c_err"], ki["c_err"])


@pytest.mark.slow
def test_calibration_reaches_1e_minus_4():
    from granular_jax.dsmc import calibrate

    # Spec: c to 1e-4 relative. Sized by c_err ~ 1/sqrt(realisations x tau) (time averages per realisation,
    # se across the independent realisations): realisations 0..1023 of this run (same seed and N) with
    # tau = 64 give c_err/c = 2.26e-4, so 8192 give 7.98e-5 (the se itself known to 2%), and 512 x 50 tau
    # predict 8.0e-5 too. ~5 minutes on the 2 shared cores.
    cal = calibrate(alpha=0.3, dim=2, particles=256, realisations=8192, tau=64.0, cache=False)
    print("calibration", cal)
    assert cal["c_err"] / cal["c"] < 1e-4, cal
    # T_s(xi) = c xi^(4/3) against (1.11) at xi = 1 (finite N: within 1%)
    assert abs(cal["c"] / float(theory.steady_temperature(1.0, 0.3, 2)) - 1) < 0.01


def test_sonine_initial_state_has_the_requested_a2():
    N, R, d = 400, 200, 2
    for a2 in (0.2, -0.15, 0.9):  # first-Sonine form, Gamma family below 0 and above 4/(d+2)
        r = Runner(alpha=0.5, dim=d, particles=N, realisations=R, seed=1, progress=False)
        r.init_velocities("sonine", T=2.0, a2=a2)
        se = r.a2.std(ddof=1) / math.sqrt(R)
        assert abs(bias_corrected_a2(r.a2.mean(), d, N) - a2) < 4 * se + 0.01, (a2, r.a2.mean(), se)
        assert abs(r.T.mean() / 2 - 1) < 4 * r.T.std(ddof=1) / math.sqrt(R) / 2 + 0.01


def test_speed_distribution_of_a_first_sonine_state():
    from granular_jax.dsmc import speed_distribution

    r = Runner(alpha=0.5, dim=2, particles=500, realisations=40, seed=2, progress=False)
    r.init_velocities("sonine", T=1.0, a2=0.3)
    out = speed_distribution(r.velocities(), a2=0.3, bins=20, c_max=3.0)
    ok = out["measured_err"] > 0
    z = (out["measured"][ok] - out["sonine"][ok]) / out["measured_err"][ok]
    assert np.mean(z**2) < 3  # consistent with the first-Sonine form it was drawn from
    z0 = (out["measured"][ok] - out["maxwell"][ok]) / out["measured_err"][ok]
    assert np.mean(z0**2) > 10  # and distinguishable from the Maxwellian


def test_kicks_raise_T_s_by_the_owed_noise():
    # Under the paper's kicks a colliding pair carries its noise only up to the last kick, so collisions see
    # a gas colder than the mean by the owed heating: T_s (c) rises by ~(N_c + 1)(1 - alpha^2)/(d N) relative
    # to the exact lazy noise (first order in N_c/N). Here N = 1024, N_c = 64 (N_c/N = 1/16): +2.9%.
    # Tolerance: 4 combined standard errors (~1.1e-3) plus 5% of the prediction for its higher orders
    # (at N_c/N = 1/8, N = 256, the measured shift is 9% below first order: 0.0533 +- 0.0024 against 0.0587).
    from granular_jax.dsmc.thermostat import kicks_T_s_shift

    kw = dict(alpha=0.3, dim=2, particles=1024, realisations=64, seed=4, tau=20.0, progress=False)
    la = steady(scheme="lazy", **kw)
    ki = steady(scheme="kicks", kick_every=64, **kw)
    shift = ki["c"] / la["c"] - 1
    err = math.hypot(ki["c_err"] / ki["c"], la["c_err"] / la["c"])
    want = kicks_T_s_shift(1024, 64, 0.3, 2)
    assert abs(shift - want) < 4 * err + 0.05 * want, (shift, err, want)
    assert shift > 10 * err  # resolved: the test could fail if the scheme were the lazy one
