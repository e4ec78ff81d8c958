"""The log-slope estimator of B (2.8b) and the local slope B_eff(tau) on synthetic curves with correlated noise.

Per-realisation curves a2_r(tau) = a2_s + (a2(t_w) - a2_s) e^{-4 B tau} + noise, the noise correlated along
tau within a realisation (AR(1) plus a per-realisation offset), as in DSMC where one realisation's a2 is
remembered from output to output. Statistical tolerances come from the scatter of the estimator over seeds
(its true standard error) and are derived in the comments. All numpy: the whole file runs in a few seconds.
"""

import math

import numpy as np
import pytest

from granular_jax import log_slope as ls

TAU = np.linspace(0.0, 1.0, 41)
B_TRUE, A2S, DA2 = 1.8, 0.065, 0.086  # a rate, a2_s and a2(t_w) - a2_s of the size of alpha = 0.3's
ALPHA = 0.3  # only for the default window [0, 3/(4B)] with B of (eq:B): [0, 0.43]


def synthetic(seed, M=400, sigma=0.03, rho=0.9, offset=0.3, da2=DA2):
    """M realisations: exponential decay plus sigma * (AR(1) along tau with neighbour correlation rho,
    mixed with a per-realisation constant, `offset` of the variance). SE of the mean curve: sigma/sqrt(M)
    = 0.0015, so |a2 - a2_s| reaches 3 SE at tau ~ 0.4, inside the default window: the cut bites."""
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(M, len(TAU)))
    z = np.empty_like(x)
    z[:, 0] = x[:, 0]
    for i in range(1, len(TAU)):
        z[:, i] = rho * z[:, i - 1] + math.sqrt(1 - rho**2) * x[:, i]
    noise = math.sqrt(1 - offset) * z + math.sqrt(offset) * rng.normal(size=(M, 1))
    return A2S + da2 * np.exp(-4 * B_TRUE * TAU) + sigma * noise


@pytest.mark.parametrize("weights", ls.WEIGHTS)
def test_log_slope_recovers_a_known_rate_from_correlated_noise(weights):
    # 200 seeds without bootstrap: the estimator's scatter (its true error) and its bias
    S = 200
    Bs = np.array(
        [
            ls.log_slope_B(TAU, synthetic(s), a2_steady=A2S, alpha=ALPHA, weights=weights, n_bootstrap=0).B
            for s in range(S)
        ]
    )
    scatter = Bs.std(ddof=1)
    bias = Bs.mean() - B_TRUE
    # Bias below a third of the error. The mean of 200 seeds has SE scatter/sqrt(200) = 0.07 scatter, so
    # the bound scatter/3 sits ~5 SE above zero: a bias this small passes, one at the bound fails.
    # (Measured: +0.003 scatter with inverse-variance weights, -0.04 uniform; scatter 0.085 and 0.16.)
    assert abs(bias) < scatter / 3, (bias, scatter)
    # 10 seeds with a bootstrap over realisations (200 resamples: 5% relative error on each B_err)
    fits = [
        ls.log_slope_B(TAU, synthetic(s), a2_steady=A2S, alpha=ALPHA, weights=weights, n_bootstrap=200, seed=s)
        for s in range(10)
    ]
    assert all(f.error_method.startswith("bootstrap") for f in fits)
    pulls = np.array([(f.B - B_TRUE) / f.B_err for f in fits])
    # Gaussian pulls exceed 3 with probability 0.3% each: none of 10 should (measured max 1.95 and 1.91)
    assert np.all(np.abs(pulls) < 3), pulls
    # The bootstrap error against the scatter over seeds: the scatter of 200 seeds is known to
    # 1/sqrt(2 * 199) = 5%, the mean of 10 bootstrap errors to ~5%; a factor 2 either way is the issue's
    # bound (measured ratio 0.97 inverse-variance, 1.04 uniform).
    ratio = np.mean([f.B_err for f in fits]) / scatter
    assert 0.5 < ratio < 2.0, ratio
    # the correlated noise is why the bootstrap is needed: the independent-points error understates it
    # (measured 0.43 and 0.54 of the scatter; 0.8 is 6 SE of the ratio above either)
    assert np.mean([f.B_err_independent for f in fits]) < 0.8 * scatter


@pytest.mark.slow  # 400 bootstraps of 200 resamples: ~10 s
@pytest.mark.parametrize("weights", ls.WEIGHTS)
def test_log_slope_pulls_over_many_seeds(weights):
    fits = [
        ls.log_slope_B(TAU, synthetic(s), a2_steady=A2S, alpha=ALPHA, weights=weights, n_bootstrap=200, seed=s)
        for s in range(200)
    ]
    pulls = np.array([(f.B - B_TRUE) / f.B_err for f in fits])
    # Gaussian pulls of 200 seeds: mean 0 +- 0.07, sd 1 +- 0.05, 9.1 +- 3 beyond 2. Bounds at ~3.5 of those
    # errors (measured: mean -0.04 / -0.15, sd 1.03 / 1.08, 9 / 13 beyond 2, inverse-variance / uniform)
    assert abs(pulls.mean()) < 0.25 and abs(pulls.std(ddof=1) - 1) < 0.2, (pulls.mean(), pulls.std(ddof=1))
    assert np.sum(np.abs(pulls) > 2) <= 20


def _local(seeds, bias_correction, M=100, sigma=0.015):
    # M = 100 with sigma halved keeps the SE of the mean curve (0.0015) at a quarter of the cost per seed
    return np.array(
        [
            ls.local_slope_B(
                TAU,
                synthetic(s, M=M, sigma=sigma),
                a2_steady=A2S,
                width=0.15,
                tau_max=0.5,
                bias_correction=bias_correction,
                n_bootstrap=0,
            ).B_eff
            for s in seeds
        ]
    )


@pytest.mark.slow  # 1000 seeds (~10 s): the default suite's time budget
def test_log_bias_mimics_a_rising_local_slope_and_the_correction_removes_it():
    """E ln(mu + eps) = ln mu - s^2/(2 mu^2): -0.056 at a 3 SE point, falling to -0.014 at 6 SE, so without
    the correction the local slope of a pure exponential rises where the decay nears the noise."""
    seeds = range(1000)
    raw, corrected = _local(seeds, False), _local(seeds, True)
    # the late windows every seed keeps (centres 0.30-0.35: |a2 - a2_s| from ~6 SE down to ~2.5 SE across them)
    tau = ls.local_slope_B(TAU, synthetic(0, M=100, sigma=0.015), a2_steady=A2S, width=0.15, tau_max=0.5).tau
    late = (tau >= 0.3 - 1e-9) & (tau <= 0.35 + 1e-9)
    assert late.sum() == 3 and np.all(np.isfinite(raw[:, late])) and np.all(np.isfinite(corrected[:, late]))
    # per seed, the mean B_eff over those windows; its mean over 1000 seeds has SE sd/sqrt(1000)
    r, c = raw[:, late].mean(1), corrected[:, late].mean(1)
    se_r, se_c = r.std(ddof=1) / math.sqrt(len(r)), c.std(ddof=1) / math.sqrt(len(c))
    # uncorrected: biased upwards, a 3 SE detection at least (measured +0.057, 4.5 SE); corrected: within
    # 3 SE of the true rate (measured +0.003, 0.3 SE). The correction, not a stricter cut, is the default.
    assert r.mean() - B_TRUE > 3 * se_r, (r.mean() - B_TRUE, se_r)
    assert abs(c.mean() - B_TRUE) < 3 * se_c, (c.mean() - B_TRUE, se_c)
    # early windows (S/N > 15) carry no bias to speak of either way: the correction matters only late
    early = tau <= 0.1
    assert abs(corrected[:, early].mean() - B_TRUE) < 3 * corrected[:, early].mean(1).std(ddof=1) / math.sqrt(1000)


@pytest.mark.parametrize("weights", ls.WEIGHTS)
def test_bias_correction_is_the_default_and_adds_back_s2_over_2mu2(weights):
    """The default suite's guard of the correction (the slow test above shows why it is needed): on an
    exact exponential given a large stated SE, the uncorrected fit is exact and the default one is the
    corrected one, shifted by the weighted slope of the added s^2/(2 mu^2) -- the line's own passes take mu
    from the fitted line, not the exact curve, a second-order difference (measured 0.6% and 3% of the shift)."""
    a2 = A2S + DA2 * np.exp(-4 * B_TRUE * TAU)
    err = np.full_like(TAU, DA2 * np.exp(-4 * B_TRUE * 0.4) / 4)  # |a2 - a2_s| = 4 SE at tau = 0.4: the cut keeps all
    kw = dict(a2=a2, a2_err=err, a2_steady=A2S, window=(0.0, 0.4), weights=weights)
    default, off = ls.log_slope_B(TAU, **kw), ls.log_slope_B(TAU, bias_correction=False, **kw)
    assert default.bias_correction and default.n_points == 17
    assert off.B == pytest.approx(B_TRUE, rel=1e-9)
    keep = TAU <= 0.4 + 1e-12
    mu = (a2 - A2S)[keep]
    w = (mu / err[keep]) ** 2 if weights == "inverse-variance" else np.ones(keep.sum())
    added_slope = np.polyfit(TAU[keep], err[keep] ** 2 / (2 * mu**2), 1, w=np.sqrt(w))[0]
    predicted = -added_slope / 4  # B = -slope/4; the added term rises with tau, so B falls
    assert predicted < -3e-3  # 0.004 / 0.014: far beyond rounding
    assert default.B - off.B == pytest.approx(predicted, rel=0.1)


def test_a2_steady_error_is_propagated_into_B_err():
    """a2_s measured apart (a calibration) with SE 0.002: each seed subtracts its own draw. The scatter of B
    over seeds then holds the a2_s term (0.137 against 0.085 with a2_s exact), and so must the bootstrap error,
    which draws a2_s afresh per resample; given a2_steady_err = 0 it misses that term."""
    se = 0.002
    draws = A2S + se * np.random.default_rng(123).standard_normal(200)

    def fit(s, err, n_bootstrap):
        return ls.log_slope_B(
            TAU, synthetic(s), a2_steady=draws[s], a2_steady_err=err, alpha=ALPHA, n_bootstrap=n_bootstrap, seed=s
        )

    scatter = np.std([fit(s, se, 0).B for s in range(200)], ddof=1)  # known to 5% (200 seeds)
    with_err = np.mean([fit(s, se, 200).B_err for s in range(10)])
    without = np.mean([fit(s, 0.0, 200).B_err for s in range(10)])
    # measured 1.00 and 0.60 of the scatter; each mean of 10 bootstrap errors is known to ~5%, so the bounds
    # sit > 4 of those errors from either measured value
    assert 0.8 < with_err / scatter < 1.25, (with_err, scatter)
    assert without / scatter < 0.75, (without, scatter)


def test_local_slope_band_describes_the_scatter_over_seeds():
    seeds = range(200)
    Beff = _local(seeds, True)
    loc = [
        ls.local_slope_B(TAU, synthetic(s, M=100, sigma=0.015), a2_steady=A2S, width=0.15, tau_max=0.5, seed=s)
        for s in range(5)
    ]
    ok = np.all(np.isfinite(Beff), 0) & np.all([np.isfinite(x.B_eff_err) for x in loc], 0)
    assert ok.sum() >= 10  # windows that every seed keeps: the early part of the decay
    # bootstrap standard deviation against the scatter over 200 seeds (each known to ~5-10%): within 2x
    # (measured 0.88-1.19 over the 13 windows)
    ratio = np.mean([x.B_eff_err[ok] for x in loc], 0) / Beff[:, ok].std(0, ddof=1)
    assert np.all((ratio > 0.5) & (ratio < 2.0)), ratio
    # the 68% band brackets B_eff and is about 2 standard deviations wide (measured 0.82-1.03 of it; the
    # 16-84% width of 200 resamples is known to ~10%)
    x = loc[0]
    assert np.all(x.band_lo[ok] <= x.B_eff[ok] + x.B_eff_err[ok]) and np.all(
        x.band_hi[ok] >= x.B_eff[ok] - x.B_eff_err[ok]
    )
    width = (x.band_hi - x.band_lo)[ok] / (2 * x.B_eff_err[ok])
    assert np.all((width > 0.6) & (width < 1.4)), width


def test_either_sign_of_a2_minus_a2s():
    # a decay from below a2_s (as at alpha = 0.8): the mirror image of a curve about a2_s gives the same B
    R = synthetic(3)
    up = ls.log_slope_B(TAU, R, a2_steady=A2S, alpha=ALPHA, n_bootstrap=50, seed=1)
    down = ls.log_slope_B(TAU, 2 * A2S - R, a2_steady=A2S, alpha=ALPHA, n_bootstrap=50, seed=1)
    assert (up.sign, down.sign) == (1, -1)
    assert down.B == pytest.approx(up.B, rel=1e-12) and down.B_err == pytest.approx(up.B_err, rel=1e-12)
    loc = ls.local_slope_B(TAU, 2 * A2S - R, a2_steady=A2S, n_bootstrap=0)
    np.testing.assert_allclose(loc.B_eff, ls.local_slope_B(TAU, R, a2_steady=A2S, n_bootstrap=0).B_eff, rtol=1e-12)


def test_noise_free_exponential_is_exact_and_systematics_are_reported():
    a2 = A2S + DA2 * np.exp(-4 * B_TRUE * TAU)
    err = np.full_like(TAU, 1e-5)
    for weights in ls.WEIGHTS:
        f = ls.log_slope_B(TAU, a2=a2, a2_err=err, a2_steady=A2S, alpha=ALPHA, weights=weights, systematics=True)
        # the bias correction is s^2/(2 mu^2) <= 1e-5 here: B to 1e-4 relative
        assert f.B == pytest.approx(B_TRUE, rel=1e-4) and f.error_method == "independent points"
        assert f.intercept == pytest.approx(0.0, abs=1e-4)  # ln[(a2 - a2_s)/(a2(t_w) - a2_s)] = 0 at t_w
    sy = f.systematics
    assert set(sy) == {"B", "a2_steady", "window", "weights"}
    # on an exact exponential only a wrong a2_s moves B: window and weighting spreads are rounding
    assert sy["window"]["spread"] < 1e-3 and sy["weights"]["spread"] < 1e-3
    assert "(1.10)" in sy["a2_steady"]["variants"] and sy["a2_steady"]["spread"] > 1e-3
    # each variant is the estimator itself at that choice
    lo, hi = f.window
    w = (lo, lo + 2 / 3 * (hi - lo))
    label = f"[{w[0]:g}, {w[1]:g}]"
    direct = ls.log_slope_B(TAU, a2=a2, a2_err=err, a2_steady=A2S, window=w, weights=f.weights).B
    assert sy["window"]["variants"][label] == pytest.approx(direct, rel=1e-12)


def test_bad_input():
    R = synthetic(0, M=20)
    with pytest.raises(ValueError, match="tau_lo < tau_hi"):
        ls.log_slope_B(TAU, R, a2_steady=A2S, window=(0.5, 0.2))
    with pytest.raises(ValueError, match="outside the data"):
        ls.log_slope_B(TAU, R, a2_steady=A2S, window=(2.0, 3.0))
    with pytest.raises(ValueError, match="weights must be"):
        ls.log_slope_B(TAU, R, a2_steady=A2S, weights="some")
    with pytest.raises(ValueError, match="fewer than 3 points"):
        ls.log_slope_B(TAU, R, a2_steady=A2S, window=(0.9, 1.0))
    with pytest.raises(ValueError, match="a2_steady must be finite"):
        ls.log_slope_B(TAU, R, a2_steady=float("nan"))
    # the two ways to have nothing to fit, each named: a window between the outputs, no distance at t_w
    with pytest.raises(ValueError, match="holds 1 output time"):
        ls.log_slope_B(TAU, R, a2_steady=A2S, window=(0.51, 0.54))
    with pytest.raises(ValueError, match="a2\\(t_w\\) equals a2_steady"):
        ls.log_slope_B(TAU, R, a2_steady=float(R.mean(0)[0]))
    with pytest.raises(ValueError, match="n_bootstrap must be an integer >= 0"):
        ls.log_slope_B(TAU, R, a2_steady=A2S, n_bootstrap=-1)
    with pytest.raises(ValueError, match="n_bootstrap must be an integer >= 0"):
        ls.local_slope_B(TAU, R, a2_steady=A2S, n_bootstrap=-1)
    with pytest.raises(ValueError, match="width"):
        ls.local_slope_B(TAU, R, a2_steady=A2S, width=2.0)


def test_a_window_end_on_the_output_grid_keeps_that_output():
    # np.linspace(0, 1.5, 61)[24] is 0.6000000000000001: a window ending at 0.6 keeps it (25 points, not 24)
    tau = np.linspace(0.0, 1.5, 61)
    assert tau[24] > 0.6 and ls.in_window(tau, 0.0, 0.6).sum() == 25
    a2 = A2S + DA2 * np.exp(-4 * B_TRUE * tau)
    f = ls.log_slope_B(tau, a2=a2, a2_err=np.full_like(tau, 1e-6), a2_steady=A2S, window=(0.0, 0.6))
    assert f.n_points == 25
    assert ls.in_window(tau, 0.025, 0.6)[1]  # the lower end alike
