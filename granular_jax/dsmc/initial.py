"""Initial velocities, per realisation from its own generator (seed, r): independent of how many run.

- Maxwellian at T.
- Given T and a2: the first-Sonine form f = phi(v)[1 + a2 S_2(v/v0)] where it is
  non-negative (0 <= a2 <= 4/(d+2)), sampled exactly by rejection from a Gamma
  mixture; otherwise the *Gamma speed family*: direction uniform and v^2/(2T)
  Gamma-distributed with shape kappa, a2 = (d/(d+2))(1 + 1/kappa) - 1, any
  a2 > -2/(d+2) (kappa = d/2 is the Maxwellian), always positive.
Total momentum is removed afterwards (a2 and T then shift by O(1/N)).
"""

from __future__ import annotations

import math

import numpy as np

from ..programme import ProgrammeError

__all__ = ["generator", "maxwellian", "sonine_or_gamma"]

_PURPOSE_INIT = 0x1A17


def generator(seed: int, r: int, purpose: int = _PURPOSE_INIT) -> np.random.Generator:
    return np.random.Generator(np.random.Philox(np.random.SeedSequence([int(seed) & 0xFFFFFFFF, int(r), purpose])))


def _directions(g, n, d):
    x = g.standard_normal((n, d))
    return x / np.linalg.norm(x, axis=1, keepdims=True)


def maxwellian(g, N, d, T):
    return math.sqrt(T) * g.standard_normal((N, d))


def _first_sonine(g, N, d, T, a2):
    # y = v^2/(2T) has density ~ y^(d/2-1) e^-y [1 + a2 S2(sqrt y)];
    # 1 + a2 S2 <= A + (a2/2) y^2 with A = 1 + a2 d (d+2)/8: propose from that Gamma mixture.
    A = 1 + a2 * d * (d + 2) / 8
    w0 = A * math.gamma(d / 2)
    w2 = 0.5 * a2 * math.gamma(d / 2 + 2)
    p2 = w2 / (w0 + w2)
    out = np.empty(0)
    while out.size < N:
        m = 2 * (N - out.size) + 16
        shape = np.where(g.random(m) < p2, d / 2 + 2, d / 2)
        y = g.gamma(shape)
        S2 = 0.5 * y * y - 0.5 * (d + 2) * y + d * (d + 2) / 8
        keep = g.random(m) * (A + 0.5 * a2 * y * y) < 1 + a2 * S2
        out = np.concatenate([out, y[keep]])
    return np.sqrt(2 * T * out[:N])[:, None] * _directions(g, N, d)


def sonine_or_gamma(g, N, d, T, a2):
    if 0 <= a2 <= 4 / (d + 2):
        return _first_sonine(g, N, d, T, a2)
    if not a2 > -2 / (d + 2):
        raise ProgrammeError(f"initial a2 must be > -2/(d+2) = {-2 / (d + 2):.4g}, got {a2}")
    kappa = 1 / ((1 + a2) * (d + 2) / d - 1)
    theta = d * T / kappa  # <v^2> = kappa theta = d T
    y = g.gamma(kappa, size=N) * theta
    return np.sqrt(y)[:, None] * _directions(g, N, d)
