"""Estimators on the ensemble: T, a2, beta - 1 and their errors across independent realisations.

**The a2 estimator** (NOTES.md): per realisation r, with velocities taken about
that realisation's centre of mass,

    a2_r = (d/(d+2)) m4_r / m2_r^2 - 1,   m_k = (1/N) sum_i |v_i - V|^k,

then averaged over realisations. It is scale-free, so it does not see the
spread of T across realisations and does not jump at a per-realisation
rescaling (t_w). Its O(1/N) bias is about -2/(dN) for Gaussian velocities
(-2/(d(N-1)+2) exactly in the elastic microcanonical state) and about
-(2 + (d + 12) a2)/(dN) in DSMC states; `a2_bias` returns that estimate and
`bias_corrected_a2` subtracts it. Reported `a2` curves are the raw estimator.
The bias does not cancel in a ratio such as A2 = a2/a2_s when A2 != 1 (the
raw ratio is (a2 + b(a2))/(a2_s + b(a2_s)), b of order 2/(dN), so it is off by
about b(a2_s)(A2 - 1)/a2_s relative: ~2% at N = 512, a2_s = 0.06, A2 = 2.3):
Kovacs results report A2_ini from the bias-corrected a2(t_w) and a2_s and keep
the raw ratio as meta `A2_ini_raw`.

T is (1/(dN)) sum_i |v_i - V|^2 per realisation; ensemble-mean T is the plain mean.
Errors are standard errors across realisations (independent), by jackknife
for nonlinear functions such as beta = sqrt(T_s / <T>).
"""

from __future__ import annotations

import numpy as np

__all__ = ["a2_bias", "bias_corrected_a2", "mean_err", "beta_minus_1", "jackknife_beta", "speed_distribution"]


def a2_bias(a2, dim, particles):
    """Estimated O(1/N) bias of the per-realisation a2 estimator: -(2 + (d + 12) a2)/(d N)."""
    return -(2 + (dim + 12) * np.asarray(a2)) / (dim * particles)


def bias_corrected_a2(a2, dim, particles):
    """a2 with the estimated bias removed (solving a2_raw = a2 + bias(a2) to first order)."""
    a2 = np.asarray(a2, float)
    return (a2 + 2 / (dim * particles)) / (1 - (dim + 12) / (dim * particles))


def mean_err(x, axis=0):
    x = np.asarray(x, float)
    n = x.shape[axis]
    return x.mean(axis=axis), (
        x.std(axis=axis, ddof=1) / np.sqrt(n) if n > 1 else np.full(np.mean(x, axis=axis).shape, np.nan)
    )


def beta_minus_1(T, T_s):
    """beta - 1 = sqrt(T_s / <T>) - 1 from ensemble-mean temperatures, Eq. (1.12). T: (R, K)."""
    return np.sqrt(T_s / np.mean(T, axis=0)) - 1


def jackknife_beta(T, T_s):
    """beta - 1 and its jackknife standard error over realisations. T: (R, K)."""
    T = np.asarray(T, float)
    R = T.shape[0]
    b = beta_minus_1(T, T_s)
    if R < 2:
        return b, np.full(b.shape, np.nan)
    S = T.sum(axis=0)
    loo = np.sqrt(T_s / ((S[None, :] - T) / (R - 1))) - 1
    err = np.sqrt((R - 1) / R * np.sum((loo - loo.mean(axis=0)) ** 2, axis=0))
    return b, err


def speed_distribution(v, *, bins=40, c_max=4.0, a2=None):
    """Distribution of the reduced speed c = |v - V| / v0 (v0^2 = 2T per realisation) against the
    first-Sonine form f(c) ~ c^(d-1) e^{-c^2} [1 + a2 S_2(c)], S_2 of Sec. II.

    `v`: (R, N, d) velocities (e.g. `Runner.velocities()` or a saved run's `final_velocities`).
    Returns {"c", "measured", "measured_err", "sonine", "maxwell", "a2"}: densities of c (normalised
    on [0, inf)), the error from the spread across realisations, and the two reference forms
    (`a2` defaults to the mean per-realisation estimator).
    """
    import math

    v = np.asarray(v, float)
    R, N, d = v.shape
    u = v - v.mean(axis=1, keepdims=True)
    c2 = np.sum(u * u, axis=-1)
    T = c2.mean(axis=1) / d
    c = np.sqrt(c2 / (2 * T[:, None]))
    if a2 is None:
        a2 = float(np.mean((d / (d + 2)) * np.mean(c2**2, axis=1) / np.mean(c2, axis=1) ** 2 - 1))
    edges = np.linspace(0, c_max, bins + 1)
    w = np.diff(edges)
    h = np.stack([np.histogram(c[r], edges)[0] / (N * w) for r in range(R)])
    mid = 0.5 * (edges[1:] + edges[:-1])
    norm = 2 / math.gamma(d / 2)
    maxwell = norm * mid ** (d - 1) * np.exp(-(mid**2))
    S2 = 0.5 * mid**4 - 0.5 * (d + 2) * mid**2 + d * (d + 2) / 8
    err = h.std(axis=0, ddof=1) / np.sqrt(R) if R > 1 else np.full(bins, np.nan)
    return {
        "c": mid,
        "measured": h.mean(axis=0),
        "measured_err": err,
        "sonine": maxwell * (1 + a2 * S2),
        "maxwell": maxwell,
        "a2": a2,
    }
