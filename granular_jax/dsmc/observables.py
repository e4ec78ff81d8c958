"""Estimators on the ensemble: T, a2, a3, beta - 1 and their errors across independent realisations.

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

**The a3 estimator.** The third Sonine coefficient a3 is defined by the sixth moment, in the
literature's convention (Santos & Montanero, Granular Matter 11, 157 (2009)), c = v/v0, v0^2 = 2T/m:

    <c^6>/<c^6>_M = 1 + 3 a2 - a3,   <|v|^6>_M = d(d+2)(d+4) T^3 (m = 1),          (a3-def)

so per realisation, with the same centred moments as a2,

    a3_r = 1 + 3 a2_r - (d^2/((d+2)(d+4))) m6_r / m2_r^3,                          (a3-est)

averaged over realisations (engine.py `_synchronise`; `sonine_coefficients` on velocities).
Its bias, from the delta method for N independent velocities of one isotropic law with the
centre of mass removed (derivation in docs/dsmc.md), is

    E[a3_r] - a3 = (24 a2 - 6(d+6) a3 + 3(d+6) a4)/(d N) + O(1/N^2),               (a3-bias)

(to first order in the a_k; `a3_bias`, `bias_corrected_a3`). For Gaussian velocities it is
O(1/N^2), exactly E[a3_r] = -16/((n+2)(n+4)), n = d(N-1) (`a3_bias_gaussian`; the norm of
the centred velocities is independent of their direction, so E[m6/m2^3] = E[m6]/E[m2^3]); the
same holds in the elastic microcanonical state. The same delta method gives for a2
-(2 + 3(d+4) a2 - 2(d+4) a3)/(d N): the measured DSMC bias above (-(2 + (d+12) a2)/(dN)) differs,
because a DSMC state is not N independent velocities (the spread of T_r across realisations is
not the independent one, NOTES.md): (a3-bias) is an estimate for DSMC states; measured there
(a3 at N = 64 against 1024, docs/results.md) the shift is 77-88% of its prediction. Reported `a3`
curves are the raw estimator; `steady`/`cool` also give `a3_bias_corrected`.

T is (1/(dN)) sum_i |v_i - V|^2 per realisation; ensemble-mean T is the plain mean.
Errors are standard errors across realisations (independent), by jackknife
for nonlinear functions such as beta = sqrt(T_s / <T>).
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "a2_bias",
    "bias_corrected_a2",
    "a3_of_moments",
    "sonine_coefficients",
    "a3_bias",
    "a3_bias_gaussian",
    "a3_bias_iid",
    "bias_corrected_a3",
    "mean_err",
    "beta_minus_1",
    "jackknife_beta",
    "speed_distribution",
]


def a2_bias(a2, dim, particles):
    """Estimated O(1/N) bias of the per-realisation a2 estimator: -(2 + (d + 12) a2)/(d N)."""
    return -(2 + (dim + 12) * np.asarray(a2)) / (dim * particles)


def bias_corrected_a2(a2, dim, particles):
    """a2 with the estimated bias removed (solving a2_raw = a2 + bias(a2) to first order)."""
    a2 = np.asarray(a2, float)
    return (a2 + 2 / (dim * particles)) / (1 - (dim + 12) / (dim * particles))


def a3_of_moments(m2, m6, a2, dim):
    """a3 from the centred moments m2 = <|v|^2>, m6 = <|v|^6> and a2, Eq. (a3-est)."""
    d = dim
    return 1 + 3 * np.asarray(a2) - (d * d / ((d + 2) * (d + 4))) * np.asarray(m6) / np.asarray(m2) ** 3


def sonine_coefficients(v):
    """Per-realisation (a2, a3) of velocities `v` (R, N, d) about each realisation's centre of mass, the
    engine's estimators (a2 of NOTES.md, a3 of Eq. (a3-est)); (R,) each, in float64."""
    v = np.asarray(v, float)
    d = v.shape[-1]
    u = v - v.mean(axis=1, keepdims=True)
    c2 = np.sum(u * u, axis=-1)
    m2 = c2.mean(axis=1)
    a2 = (d / (d + 2)) * np.mean(c2 * c2, axis=1) / m2**2 - 1
    return a2, a3_of_moments(m2, np.mean(c2**3, axis=1), a2, d)


def a3_bias_gaussian(dim, particles):
    """Exact bias of the per-realisation a3 for Gaussian velocities, centre of mass removed: -16/((n+2)(n+4)),
    n = d(N - 1) (also the elastic microcanonical state)."""
    n = dim * (np.asarray(particles, float) - 1)
    return -16 / ((n + 2) * (n + 4))


def a3_bias(a2, a3, dim, particles, a4=0.0):
    """Estimated bias of the per-realisation a3, Eq. (a3-bias): (24 a2 - 6(d+6) a3 + 3(d+6) a4)/(d N), plus the
    exact Gaussian O(1/N^2) term. `a2`, `a3`, `a4`: the state's (bias-free) coefficients; a4 unmeasured: 0."""
    d, N = dim, particles
    lin = (24 * np.asarray(a2) - 6 * (d + 6) * np.asarray(a3) + 3 * (d + 6) * np.asarray(a4)) / (d * N)
    return lin + a3_bias_gaussian(d, N)


def a3_bias_iid(mu, dim, particles):
    """O(1/N) bias of the per-realisation a3 for N independent velocities of an isotropic law with
    mu = (<|v|^2>, <|v|^4>, <|v|^6>, <|v|^8>), centre of mass removed (delta method, docs/dsmc.md); (a3-bias)
    is its linearisation in the Sonine coefficients."""
    m1, m2, m3, m4 = (float(x) for x in mu)
    d = dim
    num = (
        (2 * d * d + 12 * d + 16) * m1**5
        - (4 * d * d + 16 * d) * m1**3 * m2
        + (3 * d * d + 12 * d) * m1 * m2**2
        + d * d * m1 * m4
        - 2 * d * d * m2 * m3
        - 8 * d * m1**2 * m3
    )
    return 3 * num / (m1**5 * (d + 2) * (d + 4)) / particles


def bias_corrected_a3(a3, a2, dim, particles):
    """a3 with the estimated bias (a3-bias) removed, a4 taken as 0, solving a3_raw = a3 + bias(a2, a3) to first
    order; `a2`: the bias-corrected a2 (`bias_corrected_a2`)."""
    d, N = dim, particles
    a3 = np.asarray(a3, float)
    return (a3 - 24 * np.asarray(a2, float) / (d * N) - a3_bias_gaussian(d, N)) / (1 - 6 * (d + 6) / (d * N))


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
