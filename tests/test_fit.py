"""Fitting B: recovery from synthetic ODE data with correlated noise, and the gradient of the loss."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from granular_jax import fit

TAU = np.linspace(0, 1.0, 41)
B_TRUE, A2S_TRUE, A2_INI = 1.92, 0.066, 0.152


def synthetic(seed, M=200, sigma=0.03, rho=0.9):
    """ODE curve plus per-realisation AR(1) noise along tau (correlation rho between neighbours)."""
    true = np.asarray(fit.model_a2(np.array([B_TRUE, A2S_TRUE]), TAU, A2_INI))
    rng = np.random.default_rng(seed)
    z = np.zeros((M, len(TAU)))
    z[:, 0] = rng.normal(size=M)
    for i in range(1, len(TAU)):
        z[:, i] = rho * z[:, i - 1] + math.sqrt(1 - rho**2) * rng.normal(size=M)
    # a2_ini is measured too: the first point carries its noise (as in DSMC).
    return true + sigma * z


def _fits(seeds):
    return [
        fit.fit_B(TAU, per_realisation=synthetic(s), alpha=0.3, window=(0.0, 0.5), n_bootstrap=60, seed=s)
        for s in seeds
    ]


def test_recovers_B_within_3_sigma():
    # two seeds in the default suite (its time budget); the bootstrap against the seed-to-seed scatter is
    # checked over 40 seeds in the slow test below, where the ratio is known to ~11% instead of ~35%
    fits = _fits(range(2))
    pulls = [(f.B - B_TRUE) / f.B_err for f in fits]
    assert all(abs(p) < 3 for p in pulls), pulls
    assert all("bootstrap" in f.error_method for f in fits)
    # a2_s too
    assert all(abs(f.a2_steady_fit - A2S_TRUE) < 3 * f.a2_steady_fit_err for f in fits)


@pytest.mark.slow
def test_recovers_B_over_many_seeds_and_bootstrap_covers_scatter():
    fits = _fits(range(40))
    pulls = np.array([(f.B - B_TRUE) / f.B_err for f in fits])
    # Gaussian pulls: |pull| < 2 for ~95%; allow 4 of 40 outside (binomial tail ~10%).
    assert np.sum(np.abs(pulls) > 2) <= 5
    assert abs(np.mean(pulls)) < 3 / math.sqrt(40) + 0.2
    # The bootstrap error must describe the seed-to-seed scatter: with 40 seeds the sample std of B has a
    # relative uncertainty of ~1/sqrt(2*39) = 11%, so a factor 1.5 either way is a > 3-sigma failure.
    scatter = np.std([f.B for f in fits], ddof=1)
    mean_err = np.mean([f.B_err for f in fits])
    assert 1 / 1.5 < scatter / mean_err < 1.5, (scatter, mean_err)


def test_noise_free_curve_is_recovered_exactly():
    true = np.asarray(fit.model_a2(np.array([B_TRUE, A2S_TRUE]), TAU, A2_INI))
    f = fit.fit_B(TAU, true, np.full_like(TAU, 1e-4), alpha=0.3, window=(0.0, 0.5))
    # the optimiser stops at 1e-6 relative (LM tolerance); allow 1e-5
    assert f.B == pytest.approx(B_TRUE, rel=1e-5)
    assert f.a2_steady_fit == pytest.approx(A2S_TRUE, rel=1e-5)
    # the exponential cross-check (2.8b) agrees to first order in a2_s
    assert f.B_exponential == pytest.approx(B_TRUE, rel=0.05)


def test_grad_of_loss_matches_float64_finite_difference():
    # our own jax.grad and jnp arrays: float64 requested for them as a user would (no global switch)
    with jax.enable_x64(True):
        _grad_of_loss()


def _grad_of_loss():
    R = synthetic(0)
    a2, err = R.mean(0), R.std(0, ddof=1) / math.sqrt(R.shape[0])
    args = (jnp.asarray(TAU), jnp.asarray(a2), jnp.asarray(err), float(a2[0]))
    p = jnp.array([1.8, 0.07])
    g = np.asarray(jax.grad(lambda q: fit.loss(q, *args))(p))
    for i in range(2):
        h = 1e-6 * float(p[i])
        e = jnp.zeros(2).at[i].set(h)
        fd = (float(fit.loss(p + e, *args)) - float(fit.loss(p - e, *args))) / (2 * h)
        assert g[i] == pytest.approx(fd, rel=1e-5)


def test_bad_input():
    with pytest.raises(ValueError, match="tau must start at 0"):
        fit.fit_B(TAU + 0.1, np.ones_like(TAU), np.ones_like(TAU))
    with pytest.raises(ValueError, match="a2_err > 0"):
        fit.fit_B(TAU, np.ones_like(TAU), np.zeros_like(TAU))
    with pytest.raises(ValueError, match="fewer than 4 points"):
        fit.fit_B(TAU, np.ones_like(TAU), np.ones_like(TAU), window=(0.9, 0.95))


def test_fixed_a2s_recovers_B_and_shrinks_its_error():
    # a2_s known exactly: B alone is fitted, within 3 of its (bootstrap) sigma. With independent points
    # (rho = 0, so the weights are right) fixing a parameter B correlates with can only shrink B's error.
    # (With strongly correlated points it need not: a common offset is then absorbed by a free a2_s.)
    for s in range(1):  # one seed in the default suite (margins 1.7x in the error, pull ~1)
        R = synthetic(s, rho=0.0)
        # same shapes as _fits (n_bootstrap=60): the free fit reuses that compilation
        free = fit.fit_B(TAU, per_realisation=R, alpha=0.3, window=(0.0, 0.5), n_bootstrap=60, seed=s)
        fixed = fit.fit_B(
            TAU, per_realisation=R, alpha=0.3, window=(0.0, 0.5), n_bootstrap=60, seed=s, a2_steady=A2S_TRUE
        )
        assert fixed.a2_steady_fixed and not free.a2_steady_fixed
        assert fixed.a2_steady_fit == A2S_TRUE and fixed.a2_steady_fit_err == 0.0
        assert abs(fixed.B - B_TRUE) < 3 * fixed.B_err, (fixed.B, fixed.B_err)
        assert fixed.B_err < free.B_err, (fixed.B_err, free.B_err)


def test_fixed_a2s_error_is_propagated_with_its_sensitivity():
    # Noise-free curve: B(a2_s) by central finite difference gives dB/da2_s; the Jacobian error with
    # a2_steady_err = e must equal sqrt(base^2 + (dB/da2_s e)^2), and the bootstrap error must grow.
    true = np.asarray(fit.model_a2(np.array([B_TRUE, A2S_TRUE]), TAU, A2_INI))
    err = np.full_like(TAU, 1e-3)
    h, e = 1e-4, 2e-3
    Bp = fit.fit_B(TAU, true, err, alpha=0.3, window=(0.0, 0.5), a2_steady=A2S_TRUE + h).B
    Bm = fit.fit_B(TAU, true, err, alpha=0.3, window=(0.0, 0.5), a2_steady=A2S_TRUE - h).B
    dB = (Bp - Bm) / (2 * h)
    base = fit.fit_B(TAU, true, err, alpha=0.3, window=(0.0, 0.5), a2_steady=A2S_TRUE)
    withe = fit.fit_B(TAU, true, err, alpha=0.3, window=(0.0, 0.5), a2_steady=A2S_TRUE, a2_steady_err=e)
    assert base.B == pytest.approx(B_TRUE, rel=1e-5)
    assert abs(dB) > 1.0  # B does depend on a2_s: the check below is not 0 = 0
    # on a noise-free curve the fit converges to ~1e-12 in B, so the central difference carries only its
    # O(h^2) truncation: measured 4e-7 relative here; 1e-4 allows for other platforms' rounding
    assert withe.B_err_jacobian == pytest.approx(math.hypot(base.B_err_jacobian, dB * e), rel=1e-4)
    R = synthetic(0)
    b0 = fit.fit_B(TAU, per_realisation=R, alpha=0.3, window=(0.0, 0.5), n_bootstrap=60, a2_steady=A2S_TRUE)
    b1 = fit.fit_B(
        TAU, per_realisation=R, alpha=0.3, window=(0.0, 0.5), n_bootstrap=60, a2_steady=A2S_TRUE, a2_steady_err=e
    )
    assert b1.B_err > b0.B_err


def test_log_slope_method_reports_the_log_slope_beside_the_ode_fit():
    from granular_jax.log_slope import log_slope_B

    R = synthetic(0, rho=0.0)
    # the shapes of test_fixed_a2s_recovers_B_and_shrinks_its_error: its compiled fit is reused
    kw = dict(per_realisation=R, alpha=0.3, window=(0.0, 0.5), n_bootstrap=60, seed=0, a2_steady=A2S_TRUE)
    f = fit.fit_B(TAU, **kw, method="log-slope")
    ode = fit.fit_B(TAU, **{**kw, "n_bootstrap": 0})  # the same ODE fit, without its bootstrap (cheaper)
    direct = log_slope_B(TAU, R, a2_steady=A2S_TRUE, alpha=0.3, window=(0.0, 0.5), n_bootstrap=60, seed=0)
    assert (ode.method, f.method) == ("ode", "log-slope")
    # B, B_err (and their error method) are the chosen method's; the ODE fit's stay beside them
    assert (f.B, f.B_err, f.error_method) == (direct.B, direct.B_err, direct.error_method)
    assert (ode.B_ode, ode.B_ode_err) == (ode.B, ode.B_err) and f.B_ode == ode.B
    assert f.B_ode_error_method.startswith("bootstrap") and f.B_ode_err > 0
    assert f.a2_steady_used == ode.a2_steady_used == A2S_TRUE
    # the old keys keep their meaning: the ODE fit's chi2, a2_s, Jacobian error; B_exponential the (2.8b) check
    for k in ("chi2_dof", "a2_steady_fit", "B_err_jacobian", "B_exponential", "B_exponential_err", "n_points"):
        assert getattr(f, k) == getattr(ode, k), k
    d = f.to_dict()
    assert d["log_slope"]["B"] == f.B and set(d["log_slope"]["systematics"]) == {"B", "a2_steady", "window", "weights"}
    assert len(d["local_slope"]["B_eff"]) == len(d["local_slope"]["tau"]) > 0
    assert ode.to_dict()["log_slope"] is None and ode.to_dict()["local_slope"] is None


def test_method_bad_input():
    with pytest.raises(ValueError, match="method must be one of"):
        fit.fit_B(TAU, np.ones_like(TAU), np.ones_like(TAU), method="slope")
    with pytest.raises(ValueError, match="needs a measured a2_steady"):
        fit.fit_B(TAU, np.ones_like(TAU), np.ones_like(TAU), method="log-slope")
    with pytest.raises(ValueError, match="tau_lo < tau_hi"):
        fit.fit_B(TAU, np.ones_like(TAU), np.ones_like(TAU), window=(0.5, 0.5))
    with pytest.raises(ValueError, match="outside the data"):
        fit.fit_B(TAU, np.ones_like(TAU), np.ones_like(TAU), window=(1.5, 2.0))


@pytest.mark.slow  # its own compilation (a2_ini free with a2_s fixed): ~10 s
def test_fixed_a2s_with_fitted_a2_ini_is_exact_on_a_noise_free_curve():
    true = np.asarray(fit.model_a2(np.array([B_TRUE, A2S_TRUE]), TAU, A2_INI))
    f = fit.fit_B(TAU, true, np.full_like(TAU, 1e-4), alpha=0.3, window=(0.0, 0.5), a2_steady=A2S_TRUE, fit_a2_ini=True)
    assert f.B == pytest.approx(B_TRUE, rel=1e-5)
    assert f.A2_ini_fit == pytest.approx(A2_INI / A2S_TRUE, rel=1e-5)
    assert f.n_points == int(np.sum(TAU <= 0.5))  # chi2/dof counts two free parameters: B and a2_ini


def test_fixed_a2s_bad_input():
    with pytest.raises(ValueError, match="a2_steady_err finite and >= 0"):
        fit.fit_B(TAU, np.ones_like(TAU), np.ones_like(TAU), a2_steady=0.1, a2_steady_err=-1.0)
    with pytest.raises(ValueError, match="a2_steady must be finite"):
        fit.fit_B(TAU, np.ones_like(TAU), np.ones_like(TAU), a2_steady=float("nan"))
    with pytest.raises(ValueError, match="only used with a fixed a2_steady"):
        fit.fit_B(TAU, np.ones_like(TAU), np.ones_like(TAU), a2_steady_err=0.01)
