"""Two zero-mean noises of a DSMC run, measured at every synchronisation, as control variates for T.

**The heating's fluctuation** (white thermostat). Per realisation, between two synchronisations
(physical duration dt), the centred kinetic energy E = (d N / 2) T changes by what the noise injects
minus what the collisions dissipate and what the centring removes (the noise moves the centre of mass;
collisions conserve momentum):

    E_k - E_{k-1} = Q_heat - (1 - alpha^2)/4 sum_coll (g . sigma_hat)^2 - |P_k|^2 / (2N).

Each particle receives N(0, xi^2 dt) per component over the interval (lazy or kicks: the owed noise is
flushed at the sync), so E[Q_heat] = N d xi^2 dt / 2 and E|P_k|^2 = N d xi^2 dt, whatever the state. In
temperature units the heating's fluctuation

    y_k = T_k - T_{k-1} + (1 - alpha^2)/(2 d N) gs2_k - (1 - 1/N) xi^2 dt                      (eb-y)

has mean exactly zero (gs2_k: the interval's sum of (g . sigma_hat)^2 over accepted collisions).

**The collisions' own noise** (any thermostat). A candidate pair with relative speed |g| is accepted
with probability |g|/g_max and then loses (g . sigma_hat)^2 = |g|^2 cos^2 theta with <cos^2 theta> = 2/3
(disks: impact parameter uniform on [-1, 1]) or 1/2 (spheres), so

    m_k = (1 - alpha^2)/(2 d N) (gs2_k - <cos^2 theta> gq_k),   gq_k = sum_cand |g|^3 / g_max       (eb-m)

(the engine's `gq`, summed over the interval's candidates) is a sum of martingale differences: zero mean.

Both sums over a window, Y and M, are correlated with the window's T: more heating, a hotter gas; more
dissipation than the pairs drawn made likely, a colder one. X - b_Y Y - b_M M (b fitted across
realisations) estimates <X> without bias (to O(1/R)) and with a smaller variance. In the steady state,
linearising dE/dt = -lambda dE + noise, Y alone leaves the collisional share (1 - alpha^2)/(2 - alpha^2)
of Var X (hard particles: Var_heat = zeta d T^2/N, Var_coll = (1 - alpha^2) Var_heat, the
collision-weighted (g . sigma_hat)^2 being exponential), and M removes the acceptance's and the angle's
part of the collisional noise, about 2/3 of it (at the default majorant 7.5 sqrt(T), Maxwellian g);
what is left is the randomness of the pairs drawn. Measured factors: docs/dsmc.md, "Control variates".

**The kick's spread of T(t_w)** (the R = infinity heating). A steady state kicked at once (`GaussianKick(F)`:
every realisation receives the variance F - T_s with T_s the calibrated steady T) starts the final stage at
T(t_w) = F only on average; the ensemble's own mean T(t_w) fluctuates and shifts the early curve. Where the
programme fixes that mean (`kick_start_mean`), T(t_w) - F is one more zero-mean control (to the
calibration's precision, an error beta - 1 already carries as c_err/(2c)), regressed out of each output with
its own coefficient: 1 at t_w, decaying as T relaxes (docs/dsmc.md).
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "heating_fluctuation",
    "collision_fluctuation",
    "mean_cos2",
    "controlled_mean",
    "variance_factor",
    "controlled_temperatures",
    "kick_start_mean",
]


def mean_cos2(dim: int) -> float:
    """<cos^2 theta> of the impact direction (density cos theta on the hemisphere): 2/3 (d = 2), 1/2 (d = 3)."""
    return {2: 2.0 / 3.0, 3: 0.5}[int(dim)]


def heating_fluctuation(T_prev, T, gs2, dt, xi2, alpha, dim, particles):
    """y_k of (eb-y), per realisation, in the units of T: the interval's heating minus its mean."""
    N = int(particles)
    return (
        np.asarray(T, float)
        - np.asarray(T_prev, float)
        + (1 - alpha**2) / (2 * dim * N) * np.asarray(gs2, float)
        - (1 - 1 / N) * xi2 * dt
    )


def collision_fluctuation(gs2, gq, alpha, dim, particles):
    """m_k of (eb-m), per realisation, in units of T: the interval's dissipation minus its expectation
    given the pairs drawn."""
    return (
        (1 - alpha**2) / (2 * dim * int(particles)) * (np.asarray(gs2, float) - mean_cos2(dim) * np.asarray(gq, float))
    )


def controlled_mean(X, controls):
    """Mean of X (R,) with zero-mean control variates `controls` (R,) or (R, p): (mean, standard error,
    coefficients (p,), 1 - R^2 of the regression).

    The coefficients are fitted by least squares on the same realisations (their O(p/R) bias is negligible
    at R in the hundreds); the error is that of the residual, with R - 1 - p degrees of freedom. Controls
    without spread or with non-finite values are dropped (coefficient 0)."""
    X = np.asarray(X, float)
    C_all = np.asarray(controls, float).reshape(X.size, -1)
    R = X.size
    keep = [j for j in range(C_all.shape[1]) if np.all(np.isfinite(C_all[:, j])) and np.var(C_all[:, j]) > 0]
    C = C_all[:, keep]
    p = C.shape[1]
    b_all = np.zeros(C_all.shape[1])
    var_x = float(np.var(X, ddof=1)) if R > 1 else float("nan")
    if p == 0 or R < p + 3:
        return float(X.mean()), float(np.sqrt(var_x / R)) if R > 1 else float("nan"), b_all, 1.0
    Xc, Cc = X - X.mean(), C - C.mean(axis=0)
    b = np.linalg.lstsq(Cc, Xc, rcond=None)[0]
    b_all[keep] = b
    Z = X - C @ b  # the controls' own mean is 0: subtract them, not their sample mean
    res = Xc - Cc @ b
    err = np.sqrt(np.sum(res**2) / (R - 1 - p) / R)
    return float(Z.mean()), float(err), b_all, float(np.sum(res**2) / (R - 1) / var_x) if var_x > 0 else 1.0


# Fewer realisations than this: no control variates in a run's curves (the fitted coefficients' O(p/R) noise
# and the residual's R - 1 - p degrees of freedom would matter; tiny test runs keep the plain mean). The
# jackknife and bootstrap of Z treat b as fixed, which understates the variance by about 2p/R: with the p = 2
# noises 6% at R = 64, under 1% from R = 512; with the start's control too (p = 3) 9% and 1.2%.
MIN_REALISATIONS = 64

# 1 - R^2 of the calibration with both controls (steady state, 50 tau sampled every 0.125 tau; N = 1024,
# d = 2, 512 realisations unless said), measured (docs/dsmc.md, "Control variates"): alpha = 0: 0.165; 0.3: 0.130,
# 0.160 (N = 64), 0.163 (d = 3, 20 tau); 0.8: 0.097; 0.95: 0.077 (10 tau). Each is +-10% (R = 256-512); the
# sizing takes the largest near alpha, with a margin of 1.15
_MEASURED = ((0.0, 0.165), (0.3, 0.163), (0.8, 0.097), (0.95, 0.077))
_MARGIN = 1.15


def variance_factor(alpha, white: bool = True) -> float:
    """The controlled estimator's variance over the plain time average's, as the calibration is sized with:
    the measured factor (interpolated in alpha, `_MEASURED`) times a margin; without the heating's control
    (drag, Gaussian thermostat) 1 (not measured there: the calibration keeps the plain sizing)."""
    if not white:
        return 1.0
    a, f = zip(*_MEASURED)
    return min(1.0, _MARGIN * float(np.interp(float(alpha), a, f)))


# The initial steady state's relaxation (in tau of its drive) below which T_before's mean is not yet T_s: the
# Maxwellian start's a2 transient still moves T (not measured here); it decays as e^{-4 B tau}, e^{-21} after
# 3 tau at alpha = 0.3
MIN_RELAX_TAU = 3.0


def kick_start_mean(programme) -> float | None:
    """The final stage's mean T(t_w) where the programme fixes it, else None. `programme`: a `Programme` or
    its `to_dict()` (a saved run's header). Fixed: a steady initial state kicked at once -- a first stage of
    zero length at the initial state's drive ending in `GaussianKick(F)`, then the final stage (the R =
    infinity heating of `kovacs_programme`): T(t_w) = T_before + F - T_s has mean F. A window of nonzero
    length, one that starts away from its drive's steady state, or an initial relaxation shorter than
    `MIN_RELAX_TAU` leaves the mean unknown."""
    d = programme.to_dict() if hasattr(programme, "to_dict") else programme
    stages, initial = d.get("stages") or [], d.get("initial") or {}
    if len(stages) != 2:
        return None
    window = stages[0]
    kick, end, drive = window.get("action") or {}, window.get("end") or {}, window.get("drive") or {}
    if kick.get("type") != "GaussianKick" or initial.get("type") != "SteadyState":
        return None
    if end.get("type") != "Duration" or any(end.get(k) not in (None, 0, 0.0) for k in ("t", "tau", "s")):
        return None
    if drive.get("type") != "Drive" or drive.get("T_s") != initial.get("T_s"):
        return None
    if (initial.get("relax_tau") or 0.0) < MIN_RELAX_TAU:  # T_before still relaxing from its Maxwellian start
        return None
    return float(kick["T"])


def controlled_temperatures(rec, alpha, dim, particles, T_start_mean=None):
    """A stage's per-realisation T (R, K) with the noises since the stage's start as control variates,
    column by column: Z_k = T_k - b_k . (Y_k, M_k), Y_k and M_k the sums of (eb-y) and (eb-m) over the
    stage's intervals up to output k (zero mean), b_k fitted across realisations. Z has the mean of T (to
    O(1/R)) and a smaller spread, so every ensemble statistic of T (beta - 1, its jackknife and bootstrap)
    can use it in place of T.

    `rec`: a stage record (`backend`: "T", "gs2", "gq", "t", "T_start", "xi2"), on a time grid with every
    sync an output (the record's sums then cover the whole stage). The heating's control needs "xi2" (white
    thermostat and xi > 0). `T_start_mean` (`kick_start_mean`): T_start - T_start_mean is one more control, at
    every output including t_w (where it makes Z = T_start_mean exactly); a T_start without spread (a rescale
    to F) is dropped by `controlled_mean`. Returns (Z, 1 - R_k^2 (K,), names of the controls used), or None
    where neither noise is known (no "gq": a saved run from before; an s grid; no T_start) or with fewer than
    `MIN_REALISATIONS`.
    """
    T, gs2, gq, t = rec.get("T"), rec.get("gs2"), rec.get("gq"), rec.get("t")
    xi2, T0 = rec.get("xi2"), rec.get("T_start")
    if T0 is None or T is None or gs2 is None or gq is None or np.ndim(t) != 1 or rec.get("by_count"):
        return None
    T = np.asarray(T, float)
    R, K = T.shape
    if K == 0 or R < MIN_REALISATIONS or np.shape(gs2) != (R, K) or np.shape(gq) != (R, K):
        return None
    controls, names = [np.cumsum(collision_fluctuation(gs2, gq, alpha, dim, particles), axis=1)], ["collisions"]
    if xi2 is not None and xi2 > 0:  # (xi = 0: no heating, Y would be float32 rounding, not zero-mean)
        dt = np.diff(np.concatenate([[0.0], np.asarray(t, float)]))
        prev = np.concatenate([np.asarray(T0, float)[:, None], T[:, :-1]], axis=1)
        controls.append(np.cumsum(heating_fluctuation(prev, T, gs2, dt[None, :], xi2, alpha, dim, particles), axis=1))
        names.append("heating")
    start = None
    if T_start_mean is not None:
        start = np.asarray(T0, float) - float(T_start_mean)
        if np.all(np.isfinite(start)) and np.var(start) > 0:
            names.append("start")
        else:  # (every realisation at exactly the mean: nothing to regress)
            start = None
    Z, ratio = T.copy(), np.ones(K)
    for k in range(K):
        cols = [c[:, k] for c in controls] if np.asarray(t, float)[k] > 0 else []  # (at t_w: rounding only)
        cols += [] if start is None else [start]
        if not cols:
            continue
        C = np.stack(cols, axis=1)
        _, _, b, ratio[k] = controlled_mean(T[:, k], C)
        Z[:, k] = T[:, k] - np.where(b != 0, C, 0.0) @ b  # (a dropped control has b = 0, maybe non-finite C)
    return Z, ratio, names
