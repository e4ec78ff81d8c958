"""Argument checks: bad input raises ValueError with one line naming the argument and its range."""

from __future__ import annotations

from ..programme import check_alpha, check_dim
from .state import SCHEMES

__all__ = ["check_settings"]


def check_settings(*, alpha, dim, particles, realisations, dtype="float32", scheme="lazy"):
    a = check_alpha(alpha)  # ProgrammeError is a ValueError
    check_dim(dim)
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
