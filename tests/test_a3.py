"""The sixth cumulant a3 (issue 14, item 3): its estimator on samples of known a3, its finite-N bias against
sampling, and a3, a3_err in every DSMC measurement's JSON.

a3 is defined by <c^6>/<c^6>_M = 1 + 3 a2 - a3 (observables.py, Eq. a3-def). Statistical checks use fixed
seeds and a tolerance of 4 standard errors of the sample (the spread of the per-set estimator over the
sets, divided by sqrt(sets)), stated at each check.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from granular_jax.dsmc import cool, io, run_programme, steady
from granular_jax.dsmc import observables as obs
from granular_jax.dsmc.ensemble import pooled_statistics
from granular_jax.dsmc.runner import Runner
from granular_jax.programme import Drive, Duration, Maxwellian, Programme, Stage

CAL = {"c": 0.72, "c_err": 0.0, "a2_steady": 0.06, "a2_steady_err": 0.0}


def _ball(rng, sets, N, d):
    """Uniform in the unit d-ball: <|v|^2k> = d/(d+2k), so a2 = -2/(d+4) and a3 = -16/((d+4)(d+6)) exactly."""
    g = rng.standard_normal((sets, N, d))
    g /= np.linalg.norm(g, axis=-1, keepdims=True)
    return g * rng.random((sets, N, 1)) ** (1 / d)


def _ball_moments(d):
    return [d / (d + 2 * k) for k in range(1, 5)]


def _mixture(rng, sets, N, d, s=(0.75, 2.0), w=0.8):
    """Gaussian scale mixture, variance s_j with weights (w, 1-w), <s> = 1: a2 = <(s-1)^2>, a3 = -<(s-1)^3>."""
    sc = np.where(rng.random((sets, N)) < w, s[0], s[1])
    return rng.standard_normal((sets, N, d)) * np.sqrt(sc)[..., None]


def _mixture_exact(d, s=(0.75, 2.0), w=0.8):
    s, p = np.asarray(s), np.array([w, 1 - w])
    mu = [np.sum(p * s**k) * np.prod([d + 2 * j for j in range(k)]) for k in range(1, 5)]
    return np.sum(p * (s - 1) ** 2), -np.sum(p * (s - 1) ** 3), mu


@pytest.mark.parametrize("d", [2, 3])
def test_estimator_on_samples_of_known_a3(d):
    rng = np.random.default_rng(10 + d)
    # the unit ball: exact a3 = -16/((d+4)(d+6)) (-1/3 at d = 2); the estimator's mean is a3 + its bias
    sets, N = 200, 2048
    a2, a3 = obs.sonine_coefficients(_ball(rng, sets, N, d))
    a3_exact, a2_exact = -16 / ((d + 4) * (d + 6)), -2 / (d + 4)
    se = a3.std(ddof=1) / np.sqrt(sets)
    expected = a3_exact + obs.a3_bias_iid(_ball_moments(d), d, N)
    assert abs(a3.mean() - expected) < 4 * se, (a3.mean(), expected, se)  # tolerance: 4 standard errors
    assert abs(a2.mean() - a2_exact) < 4 * a2.std(ddof=1) / np.sqrt(sets) + 4 / (d * N)
    # a Gaussian scale mixture: a2 = 0.25, a3 = -0.1875 (heavier tails: a looser test, same rule)
    sets = 200
    a2m, a3m, mu = _mixture_exact(d)
    _, a3 = obs.sonine_coefficients(_mixture(rng, sets, N, d))
    se = a3.std(ddof=1) / np.sqrt(sets)
    assert abs(a3.mean() - (a3m + obs.a3_bias_iid(mu, d, N))) < 4 * se, (a3.mean(), a3m, se)


def test_engine_estimator_equals_the_numpy_one():
    # the jitted _synchronise's a3 (float32) on given velocities equals sonine_coefficients (float64)
    rng = np.random.default_rng(5)
    v = _ball(rng, 6, 256, 2)
    r = Runner(alpha=0.5, dim=2, particles=256, realisations=6, seed=0, progress=False)
    r.init_velocities(velocities=v)
    a2, a3 = obs.sonine_coefficients(v)
    np.testing.assert_allclose(r.a3, a3, rtol=0, atol=1e-12)  # host moments at the start (float64)
    m = r.sync(0.0)  # no drive: nothing changes the velocities; moments in float32
    np.testing.assert_allclose(m["a2"], a2, rtol=0, atol=2e-5)
    np.testing.assert_allclose(m["a3"], a3, rtol=0, atol=2e-5)
    assert np.all(np.abs(a3 + 1 / 3) < 0.1)


@pytest.mark.parametrize("d, N", [(2, 16), (3, 16), (2, 64)])
def test_gaussian_bias_is_exact(d, N):
    # E[a3_r] = -16/((n+2)(n+4)), n = d(N-1), for Gaussian velocities about their centre of mass;
    # 10^5 sets at N = 16: the bias (-0.0147 at d = 2) is about 25 standard errors
    rng = np.random.default_rng(100 * d + N)
    sets = 100_000 if N == 16 else 40_000
    _, a3 = obs.sonine_coefficients(rng.standard_normal((sets, N, d)))
    se = a3.std(ddof=1) / np.sqrt(sets)
    assert abs(a3.mean() - obs.a3_bias_gaussian(d, N)) < 4 * se, (a3.mean(), obs.a3_bias_gaussian(d, N), se)


@pytest.mark.parametrize("d", [2, 3])
def test_iid_bias_formula_against_sampling(d):
    # the O(1/N) delta-method bias for independent non-Gaussian velocities (a2 = 0.25, a3 = -0.1875): at
    # N = 256 it is ~0.03 (15 standard errors of 40000 sets); the O(1/N^2) rest (~0.002 there, measured at
    # N = 16..256 in docs/dsmc.md) is inside the tolerance of 4 standard errors
    rng = np.random.default_rng(7 + d)
    sets, N = 40_000, 256
    a2m, a3m, mu = _mixture_exact(d)
    _, a3 = obs.sonine_coefficients(_mixture(rng, sets, N, d))
    se = a3.std(ddof=1) / np.sqrt(sets)
    bias = a3.mean() - a3m
    assert abs(bias - obs.a3_bias_iid(mu, d, N)) < 4 * se, (bias, obs.a3_bias_iid(mu, d, N), se)
    assert bias > 8 * se  # the bias is resolved, not a null result


def test_sonine_bias_is_the_linearised_moment_one():
    # (a3-bias) is a3_bias_iid at the moments of a2, a3, a4 (first order): equal for small coefficients
    for d in (2, 3):
        a2, a3, mu = _mixture_exact(d, s=(0.98, 1.08), w=0.8)
        a4 = mu[3] / (d * (d + 2) * (d + 4) * (d + 6)) - 1 - 6 * a2 + 4 * a3
        lin = obs.a3_bias(a2, a3, d, 1000, a4=a4) - obs.a3_bias_gaussian(d, 1000)
        assert lin == pytest.approx(obs.a3_bias_iid(mu, d, 1000), rel=0.02)
        assert obs.a3_bias_iid([d, d * (d + 2), d * (d + 2) * (d + 4), d * (d + 2) * (d + 4) * (d + 6)], d, 100) == (
            pytest.approx(0, abs=1e-12)
        )
    # bias_corrected_a3 inverts a3_raw = a3 + bias(a2, a3) (a4 = 0)
    a3c = obs.bias_corrected_a3(-0.01 + obs.a3_bias(0.08, -0.01, 2, 128), 0.08, 2, 128)
    assert a3c == pytest.approx(-0.01, abs=1e-12)


def test_steady_and_cool_report_a3():
    for res in (
        steady(alpha=0.3, dim=2, particles=16, realisations=4, tau=0.5, relax_tau=0.5, seed=1, progress=False),
        cool(alpha=0.5, dim=2, particles=16, realisations=4, s_relax=2.0, s_measure=2.0, seed=1, progress=False),
    ):
        j = json.loads(json.dumps(res.to_json()))
        for k in ("a3", "a3_err", "a3_bias_corrected", "a2", "a2_err"):
            assert isinstance(j[k], float), k
        assert res.a3_err > 0 and abs(res.a3) < 1


def test_kovacs_curves_and_saved_runs_carry_a3(tmp_path):
    prog = Programme(Maxwellian(1.0), (Stage(Drive(1.0), Duration(t=0.2), outputs=(0.0, 0.1, 0.2), output_unit="t"),))
    f = tmp_path / "run.npz"
    res = run_programme(prog, alpha=0.5, dim=2, particles=16, realisations=6, key_seed=2, calibration=CAL, out=f)
    j = res.to_json()
    assert len(j["a3"]) == len(j["a3_err"]) == len(j["a2"]) == 3
    assert j["a3_estimator"].startswith("per-realisation") and isinstance(j["a3_bias_estimate"], float)
    run = io.load_run(f)
    assert run["stage0_a3"].shape == (6, 3)
    np.testing.assert_allclose(run["stage0_a3"].mean(axis=0), res.a3, rtol=1e-12)
    _, st, _ = pooled_statistics([f])
    np.testing.assert_allclose(st["a3"], res.a3, rtol=1e-12)
    # a file saved before a3 was measured (no stage0_a3) still loads and pools, without a3
    old = tmp_path / "old.npz"
    with np.load(f, allow_pickle=False) as z:
        np.savez_compressed(old, **{k: z[k] for k in z.files if k != "stage0_a3"})
    _, st_old, _ = pooled_statistics([old])
    assert st_old["a3"] is None and st_old["a3_err"] is None
    np.testing.assert_allclose(st_old["a2"], st["a2"], rtol=1e-12)
    assert io.kurtosis_decay(old).a2.shape == (6, 3)
