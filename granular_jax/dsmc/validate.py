"""Argument checks: bad input raises ValueError with one line naming the argument and its range."""

from __future__ import annotations

import math

from .state import SCHEMES

__all__ = ["check_settings"]


def check_settings(*, alpha, dim, particles, realisations, dtype="float32", scheme="lazy"):
    try:
        a = float(alpha)
    except (TypeError, ValueError):
        raise ValueError(f"alpha must be a number in [0, 1], got {alpha!r}") from None
    if math.isnan(a) or not 0 <= a <= 1:
        raise ValueError(f"alpha must be in [0, 1], got {alpha}")
    if dim not in (2, 3):
        raise ValueError(f"dim must be 2 or 3, got {dim}")
    if int(particles) != particles or particles < 2:
        raise ValueError(f"particles must be an integer >= 2, got {particles}")
    if particles >= 2**31 // 4:
        raise ValueError(f"particles must be < {2**31 // 4}, got {particles}")
    if int(realisations) != realisations or realisations < 1:
        raise ValueError(f"realisations must be an integer >= 1, got {realisations}")
    if dtype not in ("float32", "float64"):
        raise ValueError(f"dtype must be float32 or float64, got {dtype!r}")
    if scheme not in SCHEMES:
        raise ValueError(f"scheme must be one of {', '.join(SCHEMES)}, got {scheme!r}")
    return a
