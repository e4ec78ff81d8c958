"""White-noise thermostat: the term (xi^2/2) d^2 f/dv^2 of (1.2), two schemes.

Each velocity component diffuses with variance xi^2 per unit time (so
dT/dt = xi^2, Eq. (1.7)). Both schemes keep an accumulated variance *level*
per realisation and, per particle, the level it has already received; a
particle is brought up to date (receives N(0, level - sig_i) per component)
only when it is touched: chosen as a collision candidate, or at a
synchronisation (output, rescale, stage end). A particle that is not touched
does not interact, so delaying its kicks to its next touch changes nothing in
distribution: the cost is O(1) per candidate, and nothing at all when xi = 0
(the engine then compiles a step without noise).

- "lazy" (default, exact for piecewise-constant xi): level(t) = int_0^t xi^2 dt'
  at the candidate's time.
- "kicks" (the paper's, Sec. III.B): the level rises by xi^2 Delta t only every
  N_c = max(1, round(N/1000)) accepted collisions, Delta t the time since the last
  kick: every particle is kicked by N(0, xi^2 Delta t). Between kicks T falls by
  about 2 (N_c/N)(1 - alpha^2)/d (the sawtooth). A synchronisation (output, stage
  end, crossing) also kicks: it applies the noise owed since the last kick at the
  xi of that interval and restarts the kick clock (t_base) at the synchronisation,
  with or without noise, so a drive change never charges old time at the new xi.
  Outputs are therefore at the top of the sawtooth (all noise up to t_out applied).

The paper also removes the centre-of-mass velocity every N/100 collisions.
Collisions depend on relative velocities only and kicks add, so relative
velocities at every time are the same with or without that removal: the
engine removes it at every synchronisation (and moments are taken about the
centre of mass), which is the same dynamics.
"""

from __future__ import annotations

import jax.numpy as jnp

from . import rng

__all__ = ["level_at", "level_owed", "kick_every", "kicks_T_s_shift", "flush", "flush_drag"]

# Lanes 0..15 of a counter belong to the collision step; a flush uses 16 + (particle, component).
FLUSH_LANE0 = 16


def kick_every(particles: int) -> int:
    """N_c = max(1, round(N / 1000)) of the paper."""
    return max(1, int(round(particles / 1000)))


def kicks_T_s_shift(particles: int, n_c: int, alpha: float, dim: int) -> float:
    """First-order relative rise of T_s (of c) under "kicks" against the exact lazy noise:
    (N_c + 1)(1 - alpha^2)/(d N).

    A touched pair has received the noise only up to the last kick, on average (N_c + 1)/2
    inter-collision intervals 2/(N nu) old, so collisions see T lower by that much heating,
    (N_c + 1)(1 - alpha^2)/(d N) relative; the dissipation (~ T^(3/2)) balances the same injection at
    a T higher by as much. Outputs carry all the noise owed (no sawtooth in them).
    """
    return (n_c + 1) * (1 - alpha**2) / (dim * particles)


def level_at(state, xi2, t, scheme: str):
    """Noise level that applies at internal time t (per realisation)."""
    if scheme == "lazy":
        return state.sig_base + xi2 * (t - state.t_base)
    return state.sig_base


def level_owed(state, xi2, t):
    """Level at a synchronisation at internal time t, both schemes: everything owed up to t.

    "lazy": the same as `level_at`. "kicks": sig_base + xi2 (t - t_base), i.e. a kick at t of the noise
    owed since the last kick, at the xi of the interval it is owed for (the caller's, before any drive
    change), so the synchronisation leaves nothing owed and the next stage starts its kick clock at t.
    """
    return state.sig_base + xi2 * (t - state.t_base)


def _flush_normals(v, key, counter):
    """(R, N, d) standard normals of a synchronisation's flush (lanes FLUSH_LANE0 + ...)."""
    R, N, d = v.shape
    n = N * d
    npair = (n + 1) // 2
    lanes = FLUSH_LANE0 + jnp.arange(2 * npair, dtype=jnp.uint32)
    w = rng.words(key, counter, lanes)  # (R, 2 npair)
    z0, z1 = rng.normal_pairs(w[:, :npair], w[:, npair:], v.dtype.type)
    return jnp.concatenate([z0, z1], axis=1)[:, :n].reshape(R, N, d)


def flush(v, sig_i, level, key, counter):
    """Bring every particle to `level` (R,): v += sqrt(level - sig_i) N(0, 1) per component."""
    amp = jnp.sqrt(jnp.maximum(level[:, None] - sig_i, 0))
    return v + amp[..., None] * _flush_normals(v, key, counter)


def flush_drag(v, t_i, t_sync, xi2, rate, extra_var, key, counter):
    """Friction + noise ("drag"): bring every particle from its last touch `t_i` (R, N) to `t_sync` (R,) by the
    exact Ornstein-Uhlenbeck transition, v -> e^{-g lag} v + sqrt(xi^2 (1 - e^{-2 g lag}) / (2 g)) N(0, 1)
    (docs/thermostats.md), plus an instantaneous kick of variance `extra_var` (R,)."""
    lag = jnp.maximum(t_sync[:, None] - t_i, 0)
    g = rate[:, None]
    var = xi2[:, None] * (-jnp.expm1(-2 * g * lag)) / (2 * g) + extra_var[:, None]
    return v * jnp.exp(-g * lag)[..., None] + jnp.sqrt(var)[..., None] * _flush_normals(v, key, counter)
