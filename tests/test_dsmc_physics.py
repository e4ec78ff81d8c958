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


def test_elastic_gas_keeps_T_and_relaxes_to_the_finite_N_equilibrium():
    # alpha = 1, no drive: energy exactly conserved; per-realisation a2 (about the centre of mass)
    # -> -2/(d(N-1)+2), not 0, from a strongly non-Gaussian start (Gamma speed family, a2 = 0.4).
    N, R, d = 16, 256, 2
    r = Runner(alpha=1.0, dim=d, particles=N, realisations=R, seed=11, progress=False)
    r.init_velocities("sonine", T=1.0, a2=0.4)
    T0 = r.T.copy()
    r.set_drive(0.0)
    r.start_stage()
    a2s, Ts = [], []
    for t in np.arange(4.0, 24.0, 0.5):  # ~14 collisions per particle before the first sample
        r.run_until(t)
        m = r.sync(t)
        a2s.append(m["a2"])
        Ts.append(m["T"])
    np.testing.assert_allclose(np.asarray(Ts), np.broadcast_to(T0, (len(Ts), R)), rtol=2e-5)
    per_r = np.asarray(a2s).mean(axis=0)
    se = per_r.std(ddof=1) / math.sqrt(R)
    want = -2 / (d * (N - 1) + 2)
    assert abs(per_r.mean() - want) < 4 * se, (per_r.mean(), se, want)
    assert abs(per_r.mean()) > 4 * se  # and distinguishably not 0


def test_free_cooling_haff_rate_and_hcs():
    alpha, d, N = 0.3, 2, 128
    out = cool(alpha=alpha, dim=d, particles=N, realisations=64, seed=3, progress=False)
    # energy bookkeeping: the temperature drop equals the counted loss (rounding only)
    assert out["energy_balance"] < 2e-5
    # -dlnT/ds agrees with the exact per-collision form (same data; ds is counted, energy loss exact)
    tol = 4 * math.hypot(out["cooling_rate_err"], out["cooling_rate_collisions_err"])
    assert abs(out["cooling_rate"] - out["cooling_rate_collisions"]) < tol
    # ... and with the first-Sonine form, known to a few 1e-3 relative at alpha = 0.3 (2%)
    assert abs(out["cooling_rate"] - out["cooling_rate_sonine"]) < 4 * out["cooling_rate_err"] + 0.02 * out["cooling_rate_sonine"]
    # a2 reaches a2_HCS (eq:a2hcs) within the first-Sonine accuracy (10%) and 4 standard errors
    a2_th = float(theory.a2_hcs(alpha, d))
    assert abs(out["a2_bias_corrected"] - a2_th) < 4 * out["a2_err"] + 0.1 * a2_th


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
    print("steady", alpha, d, {k: out[k] for k in ("T", "T_err", "a2", "a2_err", "a2_bias_corrected", "a2_theory",
                                                   "c", "c_err", "wall_s")})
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
    print("cool", alpha, d, {k: out[k] for k in ("a2", "a2_err", "a2_bias_corrected", "a2_hcs_theory", "cooling_rate",
                                                 "cooling_rate_err", "cooling_rate_collisions", "cooling_rate_sonine")})
    a2_th = float(theory.a2_hcs(alpha, d))
    assert abs(out["a2_bias_corrected"] - a2_th) < rel * abs(a2_th) + 3 * out["a2_err"]
    assert abs(out["cooling_rate"] - out["cooling_rate_sonine"]) < 3 * out["cooling_rate_err"] + 0.01 * out["cooling_rate_sonine"]


@pytest.mark.slow
def test_noise_schemes_agree():
    # a2_s and c of the exact lazy noise and of the paper's kicks (N_c = 1 at N = 1024)
    outs = {sch: steady(alpha=0.3, dim=2, particles=1024, realisations=64, seed=21, tau=40.0, scheme=sch,
                        progress=False) for sch in ("lazy", "kicks")}
    for sch, o in outs.items():
        print("scheme", sch, {k: o[k] for k in ("a2", "a2_err", "c", "c_err")})
    la, ki = outs["lazy"], outs["kicks"]
    assert abs(la["a2"] - ki["a2"]) < 4 * math.hypot(la["a2_err"], ki["a2_err"])
    assert abs(la["c"] - ki["c"]) < 4 * math.hypot(la["c_err"], ki["c_err"])


@pytest.mark.slow
def test_calibration_reaches_1e_minus_4():
    from granular_jax.dsmc import calibrate

    cal = calibrate(alpha=0.3, dim=2, particles=256, realisations=8192, tau=50.0, cache=False)
    print("calibration", cal)
    assert cal["c_err"] / cal["c"] < 1.2e-4, cal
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
