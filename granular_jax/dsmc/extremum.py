"""The hump's extremum from a fit, with a bootstrap error over realisations.

The largest point of a noisy curve is biased by about +1 standard error, so
the extremum is taken from a fit of the shape of (eq:factorized3) with free
amplitude A and fast rate k2 = 4B, y(s) = A (e^{-3 s} - e^{-k2 s}) (k2 > 3; 3 is the
linear return rate of beta, (1.17a)), over the whole output grid:
s* = ln(k2/3)/(k2 - 3), y* = y(s*). Its error is the
spread (half the central 68% range) of the same fit over bootstrap resamplings of the realisations; the
error of the calibrated c, which shifts beta - 1 by c_err/(2c), is added in
quadrature by the caller.

The fit is only trusted inside the data: as dk = k2 - 3 -> 0 the model tends to A dk s e^{-3 s}, whose
maximum is at s = 1/3 whatever the data, so a fit that runs to that bound (dk < 1e-3 k1), or whose s*
lies outside the output grid [s_0, s_last], gives no extremum (`fit_extremum_status` says why).
"""

from __future__ import annotations

import warnings

import numpy as np

__all__ = ["fit_extremum", "fit_extremum_status", "bootstrap_extremum"]


K1 = 3.0  # the linear return rate of beta in tau, (1.17a)
DK_MIN = 1e-3 * K1  # below this the fit sits at its k2 -> 3 bound (s* -> 1/3 whatever the data)


def _model(s, A, dk):
    k2 = K1 + abs(dk)
    return A * (np.exp(-K1 * s) - np.exp(-k2 * s))


def fit_extremum(s, y, err=None):
    """(s*, y*) of a fit of A (e^{-3 s} - e^{-k2 s}) to y(s); (nan, nan) if the fit fails, hits its
    k2 -> 3 bound, or puts s* outside the output grid."""
    s_star, y_star, status = fit_extremum_status(s, y, err)
    return (s_star, y_star) if status == "ok" else (float("nan"), float("nan"))


def fit_extremum_status(s, y, err=None):
    """(s*, y*, status) of the fit: status "ok", "fit failed", "at bound" (dk < DK_MIN) or "outside grid"."""
    from scipy.optimize import curve_fit

    s = np.asarray(s, float)
    y = np.asarray(y, float)
    ok = np.isfinite(y)
    s, y = s[ok], y[ok]
    sigma = None if err is None else np.maximum(np.asarray(err, float)[ok], 1e-12)
    if s.size < 4:
        return float("nan"), float("nan"), "fit failed"
    i = int(np.argmax(np.abs(y)))
    sg = np.sign(y[i]) or 1.0
    best = None
    for dk in (4.0, 1.5, 10.0):
        k1 = K1
        s_p = np.log((k1 + dk) / k1) / dk
        h_p = np.exp(-k1 * s_p) - np.exp(-(k1 + dk) * s_p)
        p0 = (sg * abs(y[i]) / h_p, dk)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                p, _ = curve_fit(_model, s, y, p0=p0, sigma=sigma, maxfev=4000)
        except Exception:
            continue
        res = np.sum(((_model(s, *p) - y) / (1 if sigma is None else sigma)) ** 2)
        if best is None or res < best[0]:
            best = (res, p)
    if best is None or not np.all(np.isfinite(best[1])):
        return float("nan"), float("nan"), "fit failed"
    A, dk = best[1]
    dk = abs(dk)
    if dk < DK_MIN:
        return float("nan"), float("nan"), "at bound"
    s_star = float(np.log((K1 + dk) / K1) / dk)
    y_star = float(_model(s_star, A, dk))
    if not (s.min() <= s_star <= s.max()):
        return s_star, y_star, "outside grid"
    return s_star, y_star, "ok"


def bootstrap_extremum(s, T, T_s, *, n_boot=100, seed=0, err=None):
    """Fit extremum of beta - 1 from per-realisation T (R, K), and bootstrap errors of (s*, y*).

    (nan, nan, nan, nan) when the fit to the ensemble mean gives no extremum (see `fit_extremum`);
    bootstrap fits that give none are left out of the spread."""
    T = np.asarray(T, float)
    R = T.shape[0]
    y = np.sqrt(T_s / T.mean(axis=0)) - 1
    s_star, y_star = fit_extremum(s, y, err)
    if not np.isfinite(s_star):
        return float("nan"), float("nan"), float("nan"), float("nan")
    if R < 2:
        return s_star, y_star, float("nan"), float("nan")
    g = np.random.default_rng(seed)
    samples = []
    for _ in range(n_boot):
        w = g.multinomial(R, np.full(R, 1.0 / R)).astype(float)
        Tb = (w @ T) / R
        samples.append(fit_extremum(s, np.sqrt(T_s / Tb) - 1, err))
    samples = np.asarray(samples)
    good = np.all(np.isfinite(samples), axis=1)
    if good.sum() < 2:
        return s_star, y_star, float("nan"), float("nan")
    # Half the central 68% range: robust against the rare bootstrap fit that wanders off.
    lo, hi = np.percentile(samples[good], [15.865, 84.135], axis=0)
    half = 0.5 * (hi - lo)
    return s_star, y_star, float(half[0]), float(half[1])
