"""The paper's log-slope estimator of B (Fig. 4's inset, (2.8b)) and the local slope B_eff(tau).

(2.8b) says a2 - a2_s = (a2(t_w) - a2_s) e^{-4 B tau}, so

    y(tau) = ln[(a2(tau) - a2_s) / (a2(t_w) - a2_s)] = -4 B tau                      (2.8b)

and B is minus a quarter of the linear slope of y against tau. This module measures that slope on an
ensemble of per-realisation curves a2_r(tau), with what a quoted number needs beside it:

- a2_s is not fitted: it comes from elsewhere (the run's calibration, or (1.10)), and the fitted rate
  depends on it (NOTES.md). Its own error is propagated by the bootstrap (a fresh draw per resample).
- The difference may have either sign (a2 - a2_s < 0 at alpha = 0.8): y uses the sign of a2(t_w) - a2_s.
- Points are kept where the fitted |a2 - a2_s| exceeds `cut` standard errors of the mean curve and the
  measured difference has the decay's sign (a logarithm needs it).
- ln of a noisy mean is biased: E ln(mu + eps) = ln mu - s^2/(2 mu^2) + O(s^4/mu^4), -0.056 at a 3 sigma
  point, growing as the decay reaches the noise and so mimicking a rising local slope. The second-order
  term is added back (`bias_correction=True`), s^2 = SE^2 + a2_s's variance.
- Weights, cut and bias correction use the fitted line's mu, not the point's own noisy value (a few
  reweighting passes, the first from the data): a weight or a cut decided by the point's own noise
  would pick points that fluctuated away from a2_s and bias the slope.
- The error is a bootstrap over realisations (each resample's mean curve refitted), so the correlation
  between the tau points of one realisation is in it; the independent-points error is given beside it.

`fit.fit_exponential` (the `B_exponential` key of fit-b) is the same slope taken as this module's first,
data-decided pass alone (without tau = 0), without the bias correction, on the ODE fit's a2_s and with an
independent-points error: a cross-check of the ODE fit, kept as it was; `log_slope_B` is its successor.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from . import theory

__all__ = [
    "WEIGHTS",
    "DEFAULT_CUT",
    "LogSlopeFit",
    "LocalSlope",
    "log_slope_B",
    "local_slope_B",
    "log_slope_systematics",
    "resample_moments",
]

WEIGHTS = ("inverse-variance", "uniform")
DEFAULT_CUT = 3.0  # standard errors of |a2 - a2_s| a kept point needs (the and fit_exponential's cut)
_PASSES = 6  # reweighting passes: on the tests' synthetic data B is then within 2e-4 sigma of its 10-pass value


def in_window(tau, lo, hi):
    """Outputs in [lo, hi], the ends kept up to rounding: an output grid's 0.6000000000000001 is in a window
    ending at 0.6 (an exact comparison dropped it)."""
    tol = 1e-12 * max(1.0, abs(lo), abs(hi))
    return (tau >= lo - tol) & (tau <= hi + tol)


def _default_window(alpha, dim):
    # fit.default_window's [0, 3/(4B)]: three e-folds of (2.8b), B of (eq:B) (2.0 when alpha is not given)
    B0 = float(theory.B_explicit(alpha, dim)) if alpha is not None else 2.0
    return 0.0, 3.0 / (4.0 * B0)


def resample_moments(R, idx):
    """Mean and standard error of each bootstrap resample R[idx[b]] without building the
    (resamples, realisations, K) array: by the multiplicities of each realisation (a matrix product)."""
    M = R.shape[0]
    counts = np.stack([np.bincount(i, minlength=M) for i in idx]).astype(float)  # (n_bootstrap, M)
    Rc = R - R.mean(0)  # centred: the second moment below then loses no digits
    m1 = counts @ Rc / M
    m2 = counts @ (Rc * Rc) / M
    var = (m2 - m1**2) * M / (M - 1)
    return m1 + R.mean(0), np.sqrt(np.maximum(var, 0.0)) / math.sqrt(M)


def _slopes(tau, a2, err, a2s, a2s_var, sign, inside, weights, cut, bias_correction, mu=None):
    """The log-slope of each curve of a batch. a2, err: (n, K); a2s, a2s_var: (n,). Returns (B, intercept,
    n_points, B_err_independent, mu), the first four (n,), NaN where fewer than 3 points survive the cut;
    mu (n, K) the fitted line e^{intercept - 4 B tau}. A given `mu` (n, K), normalised by |a2(t_w) - a2_s|,
    decides the cut, weights and correction in one pass instead of the line's own passes."""
    d = sign * (a2 - a2s[:, None])  # > 0 along the decay, whichever side of a2_s it starts on
    d0 = np.abs(d[:, :1])  # |a2(t_w) - a2_s|: the normaliser of (2.8b), only moves the intercept
    d, e = d / d0, err / d0
    var = e**2 + a2s_var[:, None] / d0**2  # a2_s's draw shifts every point: it biases every log too
    passes = _PASSES if mu is None else 1
    mu = d if mu is None else mu  # first pass: the points' own values (fit_exponential's choice)
    for p in range(passes):
        keep = inside & (mu > cut * e) & (d > 0)
        m = np.where(keep, mu, 1.0)
        y = np.log(np.where(keep, d, 1.0))
        if bias_correction:  # E ln(mu + eps) = ln mu - s^2/(2 mu^2) + O(s^4/mu^4)
            y = y + var / (2 * m**2)
        if weights == "inverse-variance":  # Var ln d = s^2/mu^2 (the curve's own SE only: a2_s's is common)
            w = np.where(keep, (m / e) ** 2, 0.0)
        else:
            w = keep.astype(float)
        S0, Sx, Sxx = w.sum(1), w @ tau, w @ tau**2
        Sy, Sxy = (w * y).sum(1), (w * y) @ tau
        den = S0 * Sxx - Sx**2
        n = keep.sum(1)
        ok = (n >= 3) & (den > 0)
        den = np.where(ok, den, 1.0)
        slope = np.where(ok, (S0 * Sxy - Sx * Sy) / den, np.nan)
        icpt = np.where(ok, (Sy - slope * Sx) / np.where(ok, S0, 1.0), np.nan)
        line = np.where(ok[:, None], np.exp(icpt[:, None] + slope[:, None] * tau), mu)
        if p < passes - 1:
            mu = line  # later passes: the fitted line's
    # independent points: Var(slope) = sum_i (w_i (x_i - xbar))^2 var_i / (sum_i w_i (x_i - xbar)^2)^2
    xbar = Sx / np.where(ok, S0, 1.0)
    dx = tau - xbar[:, None]
    vy = e**2 / m**2
    se = np.sqrt(np.sum((w * dx) ** 2 * vy, 1)) / np.where(ok, np.sum(w * dx**2, 1), 1.0)
    return -slope / 4, icpt, n, np.where(ok, se / 4, np.nan), line


@dataclass
class LogSlopeFit:
    """Result of `log_slope_B`: B = -slope/4 of (2.8b), its bootstrap error, and how it was taken."""

    B: float
    B_err: float
    window: tuple[float, float]
    a2_steady: float
    a2_steady_err: float
    weights: str
    cut: float
    bias_correction: bool
    n_points: int
    intercept: float
    B_err_independent: float
    error_method: str
    sign: int
    systematics: dict | None = None
    meta: dict = field(default_factory=dict)

    def to_dict(self):
        from .result import to_json_value

        return to_json_value(
            {
                "B": self.B,
                "B_err": self.B_err,
                "window": list(self.window),
                "a2_steady": self.a2_steady,
                "a2_steady_err": self.a2_steady_err,
                "weights": self.weights,
                "cut_sigma": self.cut,
                "bias_correction": self.bias_correction,
                "n_points": self.n_points,
                "intercept": self.intercept,
                "B_err_independent": self.B_err_independent,
                "error_method": self.error_method,
                "sign": self.sign,
                "systematics": self.systematics,
                **self.meta,
            }
        )


def _curve(tau, per_realisation, a2, a2_err):
    tau = np.asarray(tau, float)
    if tau.ndim != 1 or len(tau) < 3 or np.any(np.diff(tau) <= 0):
        raise ValueError("tau must be a strictly increasing 1-d array of at least 3 times")
    R = None
    if per_realisation is not None:
        R = np.asarray(per_realisation, float)
        if R.ndim != 2 or R.shape[1] != len(tau) or R.shape[0] < 4:
            raise ValueError("per_realisation must have shape (realisations >= 4, len(tau))")
        a2, a2_err = R.mean(0), R.std(0, ddof=1) / math.sqrt(R.shape[0])
    if a2 is None or a2_err is None:
        raise ValueError("give a2 and a2_err, or per_realisation")
    a2, a2_err = np.asarray(a2, float), np.asarray(a2_err, float)
    if a2.shape != tau.shape or a2_err.shape != tau.shape or np.any(~(a2_err > 0)):
        raise ValueError("a2 and a2_err must match tau in shape, with a2_err > 0")
    return tau, R, a2, a2_err


def _check_bootstrap(n_bootstrap):
    if int(n_bootstrap) != n_bootstrap or n_bootstrap < 0:
        raise ValueError(f"n_bootstrap must be an integer >= 0 (0: no bootstrap), got {n_bootstrap}")


def _check_options(tau, window, a2_steady, a2_steady_err, weights, cut):
    if weights not in WEIGHTS:
        raise ValueError(f"weights must be one of {WEIGHTS}, got {weights!r}")
    if not (math.isfinite(cut) and cut >= 0):
        raise ValueError(f"cut must be finite and >= 0, got {cut}")
    if not (math.isfinite(float(a2_steady)) and math.isfinite(float(a2_steady_err)) and a2_steady_err >= 0):
        raise ValueError(
            f"a2_steady must be finite and a2_steady_err finite and >= 0, got {a2_steady}, {a2_steady_err}"
        )
    lo, hi = float(window[0]), float(window[1])
    if not lo < hi:
        raise ValueError(f"window must have tau_lo < tau_hi, got {window}")
    if hi < tau[0] or lo > tau[-1]:
        raise ValueError(f"window {window} lies outside the data (tau in [{tau[0]}, {tau[-1]}])")
    n_in = int(np.sum(in_window(tau, lo, hi)))
    if n_in < 3:  # a line needs 3 points to have an error: say it is the window, not the noise
        raise ValueError(f"window {window} holds {n_in} output time(s); the log-slope needs at least 3")
    return lo, hi


def log_slope_B(
    tau,
    per_realisation=None,
    a2=None,
    a2_err=None,
    *,
    a2_steady: float,
    a2_steady_err: float = 0.0,
    window=None,
    alpha=None,
    dim: int = 2,
    weights: str = "inverse-variance",
    cut: float = DEFAULT_CUT,
    bias_correction: bool = True,
    n_bootstrap: int = 200,
    seed: int = 0,
    systematics: bool = False,
) -> LogSlopeFit:
    """B from the linear slope of ln[(a2 - a2_s)/(a2(t_w) - a2_s)] against tau, Eq. (2.8b) (Fig. 4's inset).

    **Arguments:**

    - `tau`: times after t_w in the final drive's scale (1.18), increasing; tau[0] is t_w.
    - `per_realisation`: array (realisations, len(tau)) of per-realisation a2 (the error is then a
      bootstrap over realisations); or `a2`, `a2_err`: the mean curve and its standard errors (the
      independent-points error only).
    - `a2_steady`, `a2_steady_err`: the a2_s subtracted (measured elsewhere, e.g. the run's
      calibration) and its standard error, propagated by a fresh draw per resample.
    - `window`: (tau_lo, tau_hi) of the points fitted; default [0, 3/(4B)] with B of (eq:B) at
      `alpha`, `dim` (the ODE fit's `fit.default_window`).
    - `weights`: "inverse-variance" (Var ln(a2 - a2_s) = SE^2/(a2 - a2_s)^2, the default) or "uniform".
    - `cut`: keep points whose fitted |a2 - a2_s| exceeds `cut` standard errors (default 3).
    - `bias_correction`: add back the -s^2/(2 mu^2) bias of the log of a noisy mean (default on).
    - `n_bootstrap`, `seed`: resamples of the realisations for the error bar.
    - `systematics`: also report B's shift under the other choices of a2_s ((1.10) at `alpha`),
      window and weighting (`log_slope_systematics`), apart from the statistical error.
    """
    tau, R, a2, a2_err = _curve(tau, per_realisation, a2, a2_err)
    if window is None:
        window = _default_window(alpha, dim)
    _check_bootstrap(n_bootstrap)
    lo, hi = _check_options(tau, window, a2_steady, a2_steady_err, weights, cut)
    inside = in_window(tau, lo, hi)
    a2s, a2s_err = float(a2_steady), float(a2_steady_err)
    if a2[0] == a2s:  # no distance from a2_s at t_w: ln|a2 - a2_s| is -inf there, nothing decays
        raise ValueError(f"a2(t_w) equals a2_steady ({a2s}): there is no decay of a2 - a2_s to fit")
    sign = 1 if a2[0] >= a2s else -1  # the side of a2_s the decay starts on (a2 < a2_s at alpha = 0.8)
    opts = dict(weights=weights, cut=cut, bias_correction=bias_correction)

    def slopes(curves, errs, s):
        return _slopes(tau, curves, errs, s, np.full(len(s), a2s_err**2), sign, inside, **opts)

    B, icpt, n, B_ind = (float(x[0]) for x in slopes(a2[None], a2_err[None], np.array([a2s]))[:4])
    if not math.isfinite(B):
        raise ValueError(
            f"fewer than 3 points in the window {window} have |a2 - a2_s| above {cut} standard errors"
            " (a wider window, a smaller cut or more realisations)"
        )
    B_err, method = B_ind, "independent points"
    if R is not None and n_bootstrap > 0:
        rng = np.random.default_rng(seed)
        idx = rng.integers(0, R.shape[0], (n_bootstrap, R.shape[0]))
        mb, eb = resample_moments(R, idx)
        sb = a2s + a2s_err * rng.standard_normal(n_bootstrap)  # a2_s measured apart from these realisations
        Bb = slopes(mb, eb, sb)[0]
        Bb = Bb[np.isfinite(Bb)]
        if len(Bb) >= 10:
            B_err, method = float(Bb.std(ddof=1)), f"bootstrap over realisations ({len(Bb)} resamples)"
    out = LogSlopeFit(
        B=B,
        B_err=B_err,
        window=(lo, hi),
        a2_steady=a2s,
        a2_steady_err=a2s_err,
        weights=weights,
        cut=float(cut),
        bias_correction=bool(bias_correction),
        n_points=int(n),
        intercept=icpt,
        B_err_independent=B_ind,
        error_method=method,
        sign=sign,
    )
    if systematics:
        out.systematics = log_slope_systematics(
            tau, a2, a2_err, a2_steady=a2s, a2_steady_err=a2s_err, window=(lo, hi), alpha=alpha, dim=dim, **opts
        )
    return out


def log_slope_systematics(
    tau,
    a2,
    a2_err,
    *,
    a2_steady: float,
    a2_steady_err: float = 0.0,
    window,
    alpha=None,
    dim: int = 2,
    weights: str = "inverse-variance",
    cut: float = DEFAULT_CUT,
    bias_correction: bool = True,
) -> dict:
    """B's shift from the default choices, one axis at a time: a systematic spread, not a statistical error.

    - `a2_steady`: the a2_s given (measured) against (1.10)'s first-Sonine a2_s at `alpha` (when given);
    - `window`: the upper end at 2/3 and 4/3 of the window's (two and four e-folds of the default);
    - `weights`: the other weighting.

    Returns {axis: {"variants": {label: B}, "spread": max |B_variant - B|}} with "B" the default's
    value; a variant that keeps fewer than 3 points is None.
    """
    tau, a2, a2_err = (np.asarray(x, float) for x in (tau, a2, a2_err))
    lo, hi = float(window[0]), float(window[1])

    def B_of(a2s=a2_steady, w=(lo, hi), wt=weights):
        sign = 1 if a2[0] >= a2s else -1
        inw = in_window(tau, w[0], w[1])
        s_var = np.array([a2_steady_err**2])
        v = _slopes(tau, a2[None], a2_err[None], np.array([a2s]), s_var, sign, inw, wt, cut, bias_correction)[0][0]
        return float(v) if math.isfinite(v) else None

    B0 = B_of()
    axes = {
        "a2_steady": {"used": B0},
        "window": {f"[{lo:g}, {hi:g}]": B0},
        "weights": {weights: B0},
    }
    if alpha is not None:
        axes["a2_steady"]["(1.10)"] = B_of(a2s=float(theory.a2_steady(alpha, dim)))
    for f in (2 / 3, 4 / 3):  # the window's length in e-folds of the default, scaled
        w = (lo, lo + f * (hi - lo))
        axes["window"][f"[{w[0]:g}, {w[1]:g}]"] = B_of(w=w)
    other = [x for x in WEIGHTS if x != weights][0]
    axes["weights"][other] = B_of(wt=other)
    out = {"B": B0}
    for k, v in axes.items():
        shifts = [abs(b - B0) for b in v.values() if b is not None and B0 is not None]
        out[k] = {"variants": v, "spread": max(shifts) if shifts else None}
    return out


@dataclass
class LocalSlope:
    """The local slope B_eff(tau) of `local_slope_B`: the log-slope in sliding windows of one width."""

    tau: np.ndarray  # each window's centre
    lo: np.ndarray
    hi: np.ndarray
    B_eff: np.ndarray
    B_eff_err: np.ndarray  # bootstrap standard deviation
    band_lo: np.ndarray  # 16th and 84th percentiles of the bootstrap: the 68% band
    band_hi: np.ndarray
    n_points: np.ndarray  # points the cut kept in each window (of the full-sample curve)
    n_window: np.ndarray  # points in each window: where n_points < n_window the cut has thinned it
    width: float
    a2_steady: float
    weights: str
    cut: float
    bias_correction: bool

    def to_dict(self):
        from .result import to_json_value

        return to_json_value({k: getattr(self, k) for k in self.__dataclass_fields__})


def local_slope_B(
    tau,
    per_realisation,
    *,
    a2_steady: float,
    a2_steady_err: float = 0.0,
    width: float | None = None,
    tau_max: float | None = None,
    alpha=None,
    dim: int = 2,
    weights: str = "inverse-variance",
    cut: float = DEFAULT_CUT,
    bias_correction: bool = True,
    n_bootstrap: int = 200,
    seed: int = 0,
) -> LocalSlope:
    """The local slope B_eff(tau) = -(1/4) d/dtau ln|a2 - a2_s| of (2.8b), as a curve with a bootstrap band.

    The log-slope (`log_slope_B`, same a2_s, weights, cut and bias correction) in a window of `width`
    (default 1/(4B), one e-fold of (2.8b) with B of (eq:B)) slid one output at a time from tau[0] to
    `tau_max` (default the end of the data). Constant for a pure exponential; a trend says
    ln|a2 - a2_s| is curved (the coupling of Sec. V) and that a log-slope depends on its window.
    Windows where fewer than 3 points pass the cut are NaN. The last windows before that, where the cut
    has thinned them (`n_points < n_window`), exist only where the noise lifted |a2 - a2_s|: read them
    as biased low (on synthetic data by 0.2 of its error where 30% of the seeds had lost the window).
    """
    tau, R, a2, a2_err = _curve(tau, per_realisation, None, None)
    if width is None:
        width = 1.0 / (4.0 * (float(theory.B_explicit(alpha, dim)) if alpha is not None else 2.0))
    tau_max = float(tau[-1]) if tau_max is None else float(tau_max)
    _check_bootstrap(n_bootstrap)
    _check_options(tau, (tau[0], tau_max), a2_steady, a2_steady_err, weights, cut)
    if not (width > 0 and tau[0] + width <= tau_max):
        raise ValueError(f"width must be > 0 and fit in the data up to tau_max, got {width}")
    starts = tau[tau + width <= tau_max * (1 + 1e-12)]
    lo, hi = starts, starts + width
    a2s, a2s_err = float(a2_steady), float(a2_steady_err)
    sign = 1 if a2[0] >= a2s else -1
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, R.shape[0], (n_bootstrap, R.shape[0]))
    mb, eb = resample_moments(R, idx) if n_bootstrap > 0 else (np.empty((0, len(tau))),) * 2
    sb = a2s + a2s_err * rng.standard_normal(n_bootstrap)
    curves, errs = np.vstack([a2[None], mb]), np.vstack([a2_err[None], eb])
    s = np.concatenate([[a2s], sb])
    opts = dict(weights=weights, cut=cut, bias_correction=bias_correction)
    s_var = np.full(len(s), a2s_err**2)
    # One line through all the data decides every window's cut, weights and correction: a window's own
    # line would keep its late points only where they fluctuated away from a2_s (a strong selection
    # where |a2 - a2_s| nears the cut, measured on synthetic data: tests/test_log_slope.py).
    mu = _slopes(tau, curves, errs, s, s_var, sign, tau <= tau_max * (1 + 1e-12), **opts)[4]
    B, n, nw = np.empty(len(lo)), np.empty(len(lo), int), np.empty(len(lo), int)
    err, bl, bh = (np.full(len(lo), np.nan) for _ in range(3))
    for j, (a, b) in enumerate(zip(lo, hi)):
        inw = in_window(tau, a, b)
        Bj, _, nj, _, _ = _slopes(tau, curves, errs, s, s_var, sign, inw, **opts, mu=mu)
        B[j], n[j], nw[j] = Bj[0], nj[0], inw.sum()
        boot = Bj[1:][np.isfinite(Bj[1:])]
        if len(boot) >= 10:
            err[j] = boot.std(ddof=1)
            bl[j], bh[j] = np.percentile(boot, [16, 84])
    return LocalSlope(
        tau=(lo + hi) / 2,
        lo=lo,
        hi=hi,
        B_eff=B,
        B_eff_err=err,
        band_lo=bl,
        band_hi=bh,
        n_points=n,
        n_window=nw,
        width=float(width),
        a2_steady=a2s,
        weights=weights,
        cut=float(cut),
        bias_correction=bool(bias_correction),
    )
