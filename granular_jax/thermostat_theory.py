"""Closed forms of the first-Sonine theory under each bath of issue 14 (white noise, drag + noise, Gaussian).

The equations are derived in docs/thermostats.md, section "First-Sonine equations"; their labels (T1)-(T8)
are cited beside each formula. Units m = sigma = n = 1; time in the package's unit (that of zeta0 (1.8));
the drag rate gamma in the same unit. A drive is what the bath's engine holds: xi^2 for "white" and "drag"
(at the thermostat's fixed gamma), gamma_G for "gaussian".

The host functions (`drive_for`, `steady_a2`, `steady_temperature`, `rescaled_coefficients`, `hump_rates`)
take plain numbers and return Python floats (numpy arrays for array input); the formulas are written with
arithmetic operators only, so that they are float64 throughout and cheap inside a root find. B and a2_s may
be overridden as in `SonineModel.from_alpha` (the Sonine engine passes its own).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from .precision import float64
from .programme import check_alpha, check_dim
from .thermostats import WHITE, Thermostat, check_thermostat

__all__ = [
    "Coefficients",
    "drive_for",
    "steady_a2",
    "steady_temperature",
    "rescaled_coefficients",
    "hump_rates",
    "hump",
    "hump_extremum",
]


@dataclass(frozen=True)
class Coefficients:
    """The first-Sonine coefficients of one (alpha, d) as floats: zeta0 (1.8), zeta0 B (finite at alpha = 1),
    a2_s (1.10) and B (eq:B) (or the overrides a `SonineModel` was built with)."""

    zeta0: float
    zeta0_B: float
    a2_s: float
    B: float

    @property
    def kappa(self) -> float:
        """1 / (1 + 3 a2_s/16): the weight of the noise in the a2 equation, (T2)."""
        return 1.0 / (1.0 + 3.0 * self.a2_s / 16.0)

    @staticmethod
    def of_model(model) -> Coefficients:
        return Coefficients(float(model.zeta0), float(model.zeta0_B), float(model.a2_s), float(model.B))


@functools.lru_cache(maxsize=256)
def _coefficients(alpha: float, dim: int, B, a2_s) -> Coefficients:
    from .sonine import SonineModel

    return Coefficients.of_model(SonineModel.from_alpha(alpha, dim, B=B, a2_s=a2_s))


@float64
def _coefficients_of(alpha, dim, B="explicit", a2_s=None) -> Coefficients:
    B = B if isinstance(B, str) else float(B)
    return _coefficients(check_alpha(alpha), check_dim(dim), B, None if a2_s is None else float(a2_s))


# --- the formulas, on Coefficients and one T_s > 0 (floats) ---------------------------------------------


def _a2_hcs(c: Coefficients) -> float:
    """(T6): the root of the a2 equation without noise, B a2_s / (B - 1), written with zeta0 B."""
    return c.zeta0_B * c.a2_s / (c.zeta0_B - c.zeta0)


def _a2_drag(c: Coefficients, T_s, gamma):
    """(T5): the root, continuous with a2_s at gamma = 0, of q a2^2 + b a2 - zeta0 B a2_s = 0."""
    k = c.kappa
    q = 3.0 * k * c.zeta0 / 16.0
    b = c.zeta0_B - c.zeta0 + k * (c.zeta0 + 2.0 * gamma / T_s**0.5)
    cc = c.zeta0_B * c.a2_s
    return 2.0 * cc / (b + (b * b + 4.0 * q * cc) ** 0.5)  # no cancellation for either sign of a2_s


def _steady_a2(c: Coefficients, T_s, th: Thermostat):
    if th.kind == "white":
        return c.a2_s  # (1.10), T_s-independent (scale invariance)
    if th.kind == "gaussian":
        return _a2_hcs(c)  # (T6)
    return _a2_drag(c, T_s, th.drag) if T_s > 0 else 0.0  # (T5); T_s -> 0 is gamma / sqrt(T_s) -> inf


def _drive(c: Coefficients, T_s, th: Thermostat):
    if not T_s > 0:
        return 0.0
    if th.kind == "white":
        return c.zeta0 * (1 + 3 * c.a2_s / 16) * T_s**1.5  # (1.9), as SonineModel.drive_xi2
    a2 = _steady_a2(c, T_s, th)
    if th.kind == "gaussian":
        return 0.5 * c.zeta0 * T_s**0.5 * (1 + 3 * a2 / 16)  # (T4b): gamma_G
    return 2.0 * th.drag * T_s + c.zeta0 * (1 + 3 * a2 / 16) * T_s**1.5  # (T4a): xi^2


def _temperature(c: Coefficients, drive, th: Thermostat):
    if not drive > 0:
        return 0.0
    if th.kind == "white":
        return (drive / (c.zeta0 * (1 + 3 * c.a2_s / 16))) ** (2.0 / 3.0)  # (1.11)
    if th.kind == "gaussian":
        return (2.0 * drive / (c.zeta0 * (1 + 3 * _a2_hcs(c) / 16))) ** 2  # (T4b) inverted
    T_hi = drive / (2.0 * th.drag)  # (T4a) without collisions: an upper bound, exact at alpha = 1
    if c.zeta0 == 0.0:
        return T_hi

    def excess(lnT):  # (T4a) in ln T, relative: increasing, negative below the root
        return _drive(c, math.exp(lnT), th) / drive - 1.0

    lo = math.log(T_hi)
    while excess(lo) >= 0:  # collisions carry a fraction of the input: T_s lies below T_hi
        lo -= 2.0
    return math.exp(brentq(excess, lo, math.log(T_hi), xtol=1e-15, rtol=4 * np.finfo(float).eps, maxiter=400))


def _rescaled(c: Coefficients, T_s, th: Thermostat):
    """(n, h, a2_st) of (T7) for the drive with steady temperature T_s > 0 (alpha < 1)."""
    a2 = _steady_a2(c, T_s, th)
    if th.kind == "gaussian":
        return 0.0, -(1 + 3 * a2 / 16), a2  # n = 0; h = -g_G = -(1 + 3 a2_HCS/16), (T4b)
    g = 2.0 * th.drag / (c.zeta0 * T_s**0.5) if th.kind == "drag" else 0.0
    return 1.0 + g + 3 * a2 / 16, g, a2  # n = xi^2 / (zeta0 T_s^(3/2)) by (T4a); h = g


def _hump_rates(c: Coefficients, T_s, th: Thermostat):
    """(lambda, B') of (T8): beta's zeroth-order relaxation rate and a2's rate (per 4) of (T7) at beta = 1."""
    n, h, _ = _rescaled(c, T_s, th)
    if th.kind == "gaussian":
        return 1.0, c.B - 1.0
    return 3.0 + 2.0 * h, c.B - 1.0 + c.kappa * n  # white: (3, B) of (2.13)


# --- host entry points ----------------------------------------------------------------------------------


def _map(fn, x):
    one = lambda v: float(fn(float(v))) + 0.0  # noqa: E731 (+ 0.0: no -0.0 at alpha = 1)
    if np.ndim(x) == 0:
        return one(x)
    return np.vectorize(one, otypes=[float])(np.asarray(x, float))


def _nonneg(name, x):
    arr = np.asarray(x, float)
    if np.any(np.isnan(arr)) or np.any(arr < 0) or np.any(np.isinf(arr)):
        raise ValueError(f"{name} must be finite and >= 0, got {x}")


@float64
def drive_for(T_s, alpha, dim: int = 2, thermostat: Thermostat | str = WHITE, *, B="explicit", a2_s=None):
    """The drive that sustains the steady temperature `T_s` in the first-Sonine theory: xi^2 for "white" ((1.9),
    equal to `SonineModel.drive_xi2`) and "drag" ((T4a), at the thermostat's gamma), gamma_G for "gaussian"
    ((T4b)); 0 for T_s = 0."""
    th, c = check_thermostat(thermostat), _coefficients_of(alpha, dim, B, a2_s)
    _nonneg("T_s", T_s)
    return _map(lambda T: _drive(c, T, th), T_s)


@float64
def steady_a2(T_s, alpha, dim: int = 2, thermostat: Thermostat | str = WHITE, *, B="explicit", a2_s=None):
    """First-Sonine a2 of the steady state at `T_s`: (1.10) for "white", (T5) for "drag" (depends on
    gamma / sqrt(T_s); its T_s -> 0 limit, 0, at T_s = 0), (T6) B a2_s / (B - 1) for "gaussian"."""
    th, c = check_thermostat(thermostat), _coefficients_of(alpha, dim, B, a2_s)
    _nonneg("T_s", T_s)
    return _map(lambda T: _steady_a2(c, T, th), T_s)


@float64
def steady_temperature(drive, alpha, dim: int = 2, thermostat: Thermostat | str = WHITE, *, B="explicit", a2_s=None):
    """The inverse of `drive_for`: T_s of the drive (xi^2, or gamma_G for "gaussian"). Closed form for "white"
    (1.11) and "gaussian" (T4b), a root find of (T4a) for "drag" (xi^2 / (2 gamma) exactly at alpha = 1)."""
    th, c = check_thermostat(thermostat), _coefficients_of(alpha, dim, B, a2_s)
    _nonneg("drive", drive)
    return _map(lambda x: _temperature(c, x, th), drive)


@float64
def rescaled_coefficients(T_s, alpha, dim: int = 2, thermostat: Thermostat | str = WHITE, *, B="explicit", a2_s=None):
    """(n, h, a2_st) of the rescaled pair (T7) at the drive of steady temperature `T_s` > 0 (alpha < 1)."""
    th, c = check_thermostat(thermostat), _coefficients_of(alpha, dim, B, a2_s)
    if not (T_s > 0 and c.zeta0 > 0):
        raise ValueError("the rescaled time (1.18) needs T_s > 0 and alpha < 1")
    return tuple(float(v) for v in _rescaled(c, float(T_s), th))


@float64
def hump_rates(T_s, alpha, dim: int = 2, thermostat: Thermostat | str = WHITE, *, B="explicit", a2_s=None):
    """(lambda, B') of the first-order hump (T8) at the final drive's T_s: (3, B) for white noise (2.13),
    (3 + 2g, B - 1 + kappa n) with drag, (1, B - 1) for the Gaussian thermostat."""
    th, c = check_thermostat(thermostat), _coefficients_of(alpha, dim, B, a2_s)
    if not (T_s > 0 and c.zeta0 > 0):
        raise ValueError("the rescaled time (1.18) needs T_s > 0 and alpha < 1")
    return tuple(float(v) for v in _hump_rates(c, float(T_s), th))


def hump(s, u0, lam, B1):
    """beta - 1 to first order in a2, (T8): (3/16) u0 (e^{-lam s} - e^{-4 B' s}) / (4 B' - lam); u0 = a2(t_w) - a2_st.
    (2.13) for (lam, B') = (3, B)."""
    s = np.asarray(s, float)
    return 3.0 * u0 * (np.exp(-lam * s) - np.exp(-4.0 * B1 * s)) / (16.0 * (4.0 * B1 - lam))


def hump_extremum(u0, lam, B1):
    """(s*, beta(s*) - 1) of (T8): s* = ln(4 B'/lam) / (4 B' - lam)."""
    s_star = math.log(4.0 * B1 / lam) / (4.0 * B1 - lam)
    return s_star, float(hump(s_star, u0, lam, B1))
