"""Closed forms of the first-Sonine theory (paper Secs. II-V).

Units m = sigma = n = 1 throughout. Every function is a pure jax.numpy
expression: it is differentiable in `alpha`, vmaps, and keeps the dtype of its
inputs (float32 in, float32 out). `dim` is a static Python int.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp

from .precision import float64

__all__ = [
    "ALPHA_C",
    "zeta0",
    "tau_of_t",
    "t_of_tau",
    "t_of_tau_traced",
    "a2_steady",
    "a2_hcs",
    "steady_temperature",
    "drive_for_temperature",
    "B_explicit",
    "B_gmt12",
    "B_ratio",
    "kurtosis_rate",
    "gamma",
    "hump_shape",
    "hump",
    "hump_extremum",
    "relative_velocity_moment",
    "long_time_source",
    "A21_long_time",
    "A2_long_time",
    "universal_slope",
    "beta_long_time",
]

# Sign change of a2_s, (1.10): the factor (1 - 2 alpha^2). sqrt(0.5) is the double
# nearest 1/sqrt(2) (1/math.sqrt(2) is one ulp below it).
ALPHA_C = math.sqrt(0.5)


def _f(alpha):
    """Promote to an inexact array, keeping float32 inputs float32."""
    a = jnp.asarray(alpha)
    if not jnp.issubdtype(a.dtype, jnp.inexact):
        a = a.astype(jnp.result_type(float))
    return a


def _solid_angle_factor(dim: int) -> float:
    """2 pi^((d-1)/2) / (d Gamma(d/2)), the alpha-free part of (1.8)."""
    return 2.0 * math.pi ** ((dim - 1) / 2) / (dim * math.gamma(dim / 2))


@float64
def zeta0(alpha, dim: int = 2):
    """Cooling coefficient zeta_0, Eq. (1.8), with m = sigma = n = 1."""
    a = _f(alpha)
    return (1 - a**2) * _solid_angle_factor(dim)


@float64
def tau_of_t(t, T_s, alpha, dim: int = 2):
    """Rescaled time (1.18) of a drive with steady temperature T_s: tau = zeta_0 sqrt(T_s) t / 2."""
    import numpy as np

    return np.asarray(t) * float(zeta0(alpha, dim)) * np.sqrt(T_s) / 2


def t_of_tau_traced(tau, T_s, zeta0):
    """`t_of_tau` for traced values (inside jit or grad), given zeta_0 (e.g. a SonineModel's): (1.18)."""
    return 2.0 * tau / (zeta0 * jnp.sqrt(T_s))


@float64
def t_of_tau(tau, T_s, alpha, dim: int = 2):
    """Physical time of a rescaled time (1.18), the inverse of `tau_of_t`: t = 2 tau / (zeta_0 sqrt(T_s))."""
    import numpy as np

    return np.asarray(tau) * 2.0 / (float(zeta0(alpha, dim)) * np.sqrt(T_s))


def _one_minus_2a2(a):
    """1 - 2 alpha^2, exactly 0 within two ulps of alpha_c (in the input's dtype).

    Without the snap, the doubles next to 1/sqrt(2) give a2_s ~ 1e-17 and a
    spurious finite A2 = a2/a2_s; the gradient (-4 alpha) is kept there.
    """
    r2 = math.sqrt(2.0)
    val = (1 - r2 * a) * (1 + r2 * a)
    snap = jnp.abs(a - ALPHA_C) <= 2 * jnp.finfo(a.dtype).eps
    return jnp.where(snap, -4 * a * (a - jax.lax.stop_gradient(a)) + 0.0, val)  # + 0.0: no -0.0


def _a2s_denominator(a, d):
    return 73 + 56 * d - 24 * d * a - 105 * a + 30 * (1 - a) * a**2


@float64
def a2_steady(alpha, dim: int = 2):
    """Steady excess kurtosis of the white-noise-heated gas, Eq. (1.10)."""
    a = _f(alpha)
    return 16 * (1 - a) * _one_minus_2a2(a) / _a2s_denominator(a, dim)


@float64
def a2_hcs(alpha, dim: int = 2):
    """Excess kurtosis of the homogeneous cooling state, Eq. (eq:a2hcs)."""
    a = _f(alpha)
    den = 25 + 2 * a * (a - 1) + 24 * dim + a * (8 * dim - 57)
    return 16 * (1 - a) * _one_minus_2a2(a) / den


@float64
def steady_temperature(xi, alpha, dim: int = 2):
    """Steady granular temperature T_s(xi), Eq. (1.11) (equivalently (1.9)).

    Diverges at alpha = 1 for xi > 0: an elastic heated gas has no steady state.
    """
    a = _f(alpha)
    xi = jnp.asarray(xi, dtype=a.dtype)
    return (xi**2 / (zeta0(a, dim) * (1 + 3 * a2_steady(a, dim) / 16))) ** (2.0 / 3.0)


@float64
def drive_for_temperature(T_s, alpha, dim: int = 2):
    """Inverse of (1.11): the drive xi whose steady temperature is `T_s`."""
    a = _f(alpha)
    T_s = jnp.asarray(T_s, dtype=a.dtype)
    return jnp.sqrt(zeta0(a, dim) * (1 + 3 * a2_steady(a, dim) / 16) * T_s**1.5)


def _B_numerator(a, d):
    return 73 + 8 * d * (7 - 3 * a) + 15 * a * (2 * a * (1 - a) - 7)


def _B_explicit_den_reduced(a, d):
    # Denominator of (eq:B) divided by 16 (1 - alpha).
    return 3 + 2 * d + 2 * a**2


def _B_gmt12_den_reduced(a, d):
    # Denominator of (1.15) divided by 16 (1 - alpha); a2_s carries (1 - alpha).
    extra = 85 + d * (62 - 30 * a) + 3 * a * (10 * a * (1 - a) - 39)
    return _B_explicit_den_reduced(a, d) + _one_minus_2a2(a) * extra / _a2s_denominator(a, d)


@float64
def B_explicit(alpha, dim: int = 2):
    """Kurtosis relaxation rate B, explicit rational form of Eq. (eq:B), second line.

    This is the B of Table I's third row and the default B of the package.
    Diverges like 1/(1 - alpha) as alpha -> 1.
    """
    a = _f(alpha)
    return _B_numerator(a, dim) / (16 * (1 - a) * _B_explicit_den_reduced(a, dim))


@float64
def B_gmt12(alpha, dim: int = 2):
    """Kurtosis relaxation rate B of Ref. [GMyT12], Eq. (1.15) (Table I, second row)."""
    a = _f(alpha)
    return _B_numerator(a, dim) / (16 * (1 - a) * _B_gmt12_den_reduced(a, dim))


@float64
def B_ratio(alpha, dim: int = 2):
    """First line of (eq:B): a2_HCS / (a2_HCS - a2_s). 0/0 at alpha_c (NaN there)."""
    h, s = a2_hcs(alpha, dim), a2_steady(alpha, dim)
    return h / (h - s)


@float64
def kurtosis_rate(alpha, dim: int = 2, which: str = "explicit"):
    """zeta_0 * B, finite at alpha = 1 (the elastic relaxation rate of a2).

    (1.14) relaxes a2 at rate 2 zeta_0 sqrt(T) B; zeta_0 ~ (1 - alpha) and
    B ~ 1/(1 - alpha), so the product is formed with the factor cancelled.
    """
    if which not in ("explicit", "gmt12"):
        raise ValueError(f"which must be 'explicit' or 'gmt12', got {which!r}")
    a = _f(alpha)
    den = _B_explicit_den_reduced(a, dim) if which == "explicit" else _B_gmt12_den_reduced(a, dim)
    return _B_numerator(a, dim) * (1 + a) * _solid_angle_factor(dim) / (16 * den)


@float64
def gamma(B):
    """gamma = 3 / (16 (4B - 3)), Eq. (2.12); positive since B > 3/4."""
    B = _f(B)
    return 3 / (16 * (4 * B - 3))


@float64
def hump_shape(s, B):
    """Shape of the hump h(s) = gamma (e^{-3s} - e^{-4Bs}), Eq. (eq:factorized3).

    `s` is tau - tau_w, the rescaled time (1.18) counted from t_w.
    """
    B = _f(B)
    s = jnp.asarray(s, dtype=B.dtype)
    return gamma(B) * (jnp.exp(-3 * s) - jnp.exp(-4 * B * s))


@float64
def hump(s, a2_ini, a2_s, B):
    """beta(tau) - 1 to first order in a2_s, Eq. (2.13): (a2_ini - a2_s) h(s)."""
    return (a2_ini - a2_s) * hump_shape(s, B)


@float64
def hump_extremum(a2_ini, a2_s, B):
    """Time and value of the extremum of (2.13).

    dh/ds = 0 gives s* = ln(4B/3) / (4B - 3); returns (s*, beta(s*) - 1).
    """
    B = _f(B)
    s_star = jnp.log(4 * B / 3) / (4 * B - 3)
    return s_star, hump(s_star, a2_ini, a2_s, B)


@float64
def relative_velocity_moment(n, a2):
    """<v12^n> / <v12^n>_0 = 1 + a2 n (n - 2) / 16, Eq. (eq:moment)."""
    return 1 + a2 * n * (n - 2) / 16


@float64
def long_time_source(s, delta_A2_ini, B):
    """Dominant long-time right-hand side of (2.14): -12 gamma dA2 e^{-3s}, Eq. (2.14bis)."""
    return -12 * gamma(B) * delta_A2_ini * jnp.exp(-3 * jnp.asarray(s))


@float64
def A21_long_time(s, delta_A2_ini, B):
    """A21^h(s) = -64 gamma^2 dA2 e^{-3s}, Eq. (2.15)."""
    return -64 * gamma(B) ** 2 * delta_A2_ini * jnp.exp(-3 * jnp.asarray(s))


@float64
def A2_long_time(s, delta_A2_ini, a2_s, B):
    """A2(s) - 1 ~ a2_s A21^h(s) for s >> 1, Eqs. (2.16)-(2.17)."""
    return a2_s * A21_long_time(s, delta_A2_ini, B)


@float64
def beta_long_time(s, delta_A2_ini, a2_s, B):
    """beta(s) - 1 ~ a2_s gamma dA2 e^{-3s} for s >> 1, Eq. (2.20)."""
    return a2_s * gamma(B) * delta_A2_ini * jnp.exp(-3 * jnp.asarray(s))


@float64
def universal_slope(B):
    """dA2/dbeta at beta = 1 on the universal reference state: -12/(4B-3) = -64 gamma.

    Eqs. (2.18) and (2.21); the zeroth-order ratio (2.19) tends to 0 instead.
    """
    return -64 * gamma(B)
