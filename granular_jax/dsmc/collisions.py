"""The binary collision of inelastic smooth hard particles, rule (1.1), for one pair.

Written for one pair (vectors of shape (d,)) and lifted over realisations with
`jax.vmap` by the engine, so the physics can be checked on the scalar version.

Bird's selection for the homogeneous equation (1.2) with m = sigma = n = 1:
pair (i, j) collides at rate beta1 |g| / N with beta1 = pi^((d-1)/2) /
Gamma((d+1)/2) (2 for disks, pi for spheres), i.e. the per-particle frequency
is beta1 <|g|>. Candidates are drawn uniformly at the majorant rate
N beta1 g_max / 2 and accepted with probability |g| / g_max; the impact
direction sigma_hat of an accepted pair has density proportional to
(g_hat . sigma_hat) on the hemisphere g_hat . sigma_hat > 0, which is the
impact parameter b drawn uniformly on the unit (d-1)-ball.
"""

from __future__ import annotations

import math

import jax.numpy as jnp

from .rng import unit_circle

__all__ = ["beta1", "collide", "impact_direction", "velocity_change", "majorant_time_step", "energy_loss"]


def beta1(dim: int) -> float:
    """Total cross-section factor: int d sigma Theta(g.sigma)(g_hat.sigma) = pi^((d-1)/2)/Gamma((d+1)/2)."""
    return math.pi ** ((dim - 1) / 2) / math.gamma((dim + 1) / 2)


def majorant_time_step(g_max, particles: int, dim: int):
    """Time-counter increment per candidate: 2 / (N beta1 g_max)."""
    return 2.0 / (particles * beta1(dim) * g_max)


def _perp_basis(n):
    # Duff et al. (2017), branchless orthonormal basis around the unit vector n (d = 3).
    x, y, z = n[0], n[1], n[2]
    s = jnp.where(z >= 0, 1.0, -1.0).astype(x.dtype)
    a = -1.0 / (s + z)
    b = x * y * a
    e1 = jnp.stack([1.0 + s * x * x * a, s * b, -s * x])
    e2 = jnp.stack([b, s + y * y * a, -y])
    return e1, e2


def impact_direction(g_hat, u):
    """sigma_hat for unit relative velocity `g_hat` (d,) and uniforms `u` (d - 1,).

    Returns (sigma_hat, cos_theta) with cos_theta = g_hat . sigma_hat >= 0 distributed
    with density proportional to cos_theta over the hemisphere.
    """
    d = g_hat.shape[-1]
    if d == 2:
        b = 2.0 * u[0] - 1.0  # impact parameter, uniform on [-1, 1]
        c = jnp.sqrt(jnp.maximum(1.0 - b * b, 0.0))
        perp = jnp.stack([-g_hat[1], g_hat[0]])
        return c * g_hat + b * perp, c
    if d == 3:
        b2 = u[0]  # |b|^2 uniform on [0, 1): b uniform on the unit disk
        c = jnp.sqrt(1.0 - b2)
        sn = jnp.sqrt(b2)
        cp, sp = unit_circle(u[1], g_hat.dtype.type)  # azimuth uniform on the circle
        e1, e2 = _perp_basis(g_hat)
        return c * g_hat + sn * (cp * e1 + sp * e2), c
    raise ValueError(f"dim must be 2 or 3, got {d}")


def collide(vi, vj, sigma_hat, alpha):
    """Rule (1.1): v_i' = v_i - (1+alpha)/2 (sigma.v_ij) sigma, v_j' = v_j + (same).

    Conserves momentum exactly; removes (1 - alpha^2)/4 (g.sigma)^2 of kinetic energy.
    """
    gs = jnp.dot(vi - vj, sigma_hat)
    dv = (0.5 * (1.0 + alpha) * gs) * sigma_hat
    return vi - dv, vj + dv


def velocity_change(g, gn, u, alpha):
    """`collide` after `impact_direction`, written per component for the engine's (R, K) lanes.

    `g`: the d components of v_i - v_j, `gn` = |g|, `u`: the d - 1 uniforms of `impact_direction`.
    Returns (dv, cos_theta) with dv the d components of (1+alpha)/2 (g.sigma_hat) sigma_hat, so that
    v_i' = v_i - dv, v_j' = v_j + dv (rule (1.1)). Elementwise on each component, so XLA fuses it into one
    loop (a vmapped `collide` on (d,) vectors costs a dot product and a stack per pair).
    """
    d = len(g)
    h = 0.5 * (1.0 + alpha)
    safe = jnp.where(gn > 0, gn, 1.0).astype(gn.dtype)
    g_hat = [x / safe for x in g]
    if d == 2:
        # sigma_hat = c g_hat + b g_hat_perp, then (g . sigma_hat) sigma_hat, as `collide`. (The same vector as
        # (c g + b g_perp) c / |g| without the divide, but XLA contracted that form into FMAs differently in
        # different group sizes, which changed a realisation's last bits with the realisations beside it.)
        b = 2.0 * u[0] - 1.0  # impact parameter, as impact_direction
        c = jnp.sqrt(jnp.maximum(1.0 - b * b, 0.0))
        sig = [c * g_hat[0] - b * g_hat[1], c * g_hat[1] + b * g_hat[0]]
        f = h * (g[0] * sig[0] + g[1] * sig[1])
        return [f * sig[0], f * sig[1]], c
    if d == 3:
        b2 = u[0]
        c = jnp.sqrt(1.0 - b2)
        sn = jnp.sqrt(b2)
        cp, sp = unit_circle(u[1], gn.dtype.type)
        e1, e2 = _perp_basis(g_hat)
        sig = [c * g_hat[k] + sn * (cp * e1[k] + sp * e2[k]) for k in range(3)]
        f = h * (g[0] * sig[0] + g[1] * sig[1] + g[2] * sig[2])
        return [f * x for x in sig], c
    raise ValueError(f"dim must be 2 or 3, got {d}")


def energy_loss(g_dot_sigma, alpha):
    """Kinetic energy removed by one collision: (1 - alpha^2)/4 (g.sigma_hat)^2 (m = 1)."""
    return 0.25 * (1.0 - alpha**2) * g_dot_sigma**2
