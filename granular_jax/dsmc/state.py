"""The ensemble state: `realisations` independent N-particle systems, in one pytree.

Velocities are stored in an internal unit: physical v = scale * v_internal, with
`scale` (per realisation) held by the host in float64 and reset at every
synchronisation so that the internal temperature is 1. Long free cooling then
never underflows float32, and a rescale "to exactly T" is exact (it only sets
`scale`). Times inside the jitted loop are internal too (dt_int = dt * scale)
and counted from the last synchronisation, so a float32 clock never adds tiny
increments to a large number.
"""

from __future__ import annotations

from dataclasses import dataclass

import equinox as eqx
import jax
import jax.numpy as jnp

__all__ = ["Config", "Ensemble", "SCHEMES"]

SCHEMES = ("lazy", "kicks")
THERMOSTATS = ("white", "drag", "gaussian")  # thermostats.THERMOSTATS (kernels import no description)


@dataclass(frozen=True)
class Config:
    """Static configuration of the jitted step (changing it recompiles; numbers never do).

    - `scheme`: "lazy" (exact white noise, O(1) per candidate) or "kicks" (the paper's
      kicks every `kick_every` accepted collisions).
    - `noise`: False compiles a step with no thermostat work at all (xi = 0).
    - `crossing`: 0, or -1 / +1 to stop each realisation when its T falls below / rises above
      its threshold (tracks the kinetic energy and momentum incrementally).
    - `count_stop`: stop each realisation after its accepted collision number `n_stop` of the stage
      (outputs on a grid of collisions per particle s = 2 n_acc / N).
    - `adapt_majorant`: in crossing stages, g_max follows the realisation's tracked T (engine.py);
      False keeps it fixed between synchronisations (the engine before issue 11, for comparison).
    - `thermostat` (issue 14, docs/thermostats.md): "white" (the paper's); "drag" (noise plus friction
      -gamma v, `rate` = gamma: each touched particle takes the exact Ornstein-Uhlenbeck step from its last
      touch, whose time column d of `vs` then holds); "gaussian" (force +gamma_G v, `rate` = gamma_G: the
      loop runs the co-moving velocities in the clock s = (e^{gamma_G t} - 1)/gamma_G, i.e. free cooling, and
      the host maps the times; only the crossing test needs the factor (1 + gamma_G s)^2).
    """

    particles: int
    dim: int
    scheme: str = "lazy"
    noise: bool = True
    crossing: int = 0
    count_stop: bool = False
    kick_every: int = 1
    dtype: str = "float32"
    adapt_majorant: bool = True
    thermostat: str = "white"

    def __post_init__(self):
        if self.dim not in (2, 3):
            raise ValueError(f"dim must be 2 or 3, got {self.dim}")
        if self.particles < 2:
            raise ValueError(f"particles must be >= 2, got {self.particles}")
        if self.scheme not in SCHEMES:
            raise ValueError(f"scheme must be one of {SCHEMES}, got {self.scheme!r}")
        if self.thermostat not in THERMOSTATS:
            raise ValueError(f"thermostat must be one of {THERMOSTATS}, got {self.thermostat!r}")
        if self.thermostat != "white" and self.scheme != "lazy":
            raise ValueError(f"thermostat {self.thermostat!r} needs scheme 'lazy', got {self.scheme!r}")
        if self.dtype not in ("float32", "float64"):
            raise ValueError(f"dtype must be float32 or float64, got {self.dtype!r}")


class Ensemble(eqx.Module):
    """Everything the collision loop carries, batched over realisations (leading axis R).

    Noise bookkeeping (both schemes): a touched particle first receives
    N(0, level - sig_i) per component, where `level` is the accumulated noise
    variance (internal units) that applies at the current candidate:
    lazy: level = sig_base + xi2 (t - t_base); kicks: level = sig_base, raised at each kick.
    """

    vs: jax.Array  # (R, N, d + 1): internal velocities [..., :d] and the noise level received [..., d]
    # (thermostat "drag": [..., d] is the internal time of the particle's last touch instead)
    sig_base: jax.Array  # (R,)
    t_base: jax.Array  # (R,)
    t: jax.Array  # (R,) internal time of the next candidate, from the last sync: t_ref + k_cand * dt(g_max)
    t_ref: jax.Array  # (R,) internal time from which the clock counts (last sync or majorant change)
    k_cand: jax.Array  # (R,) int32 candidates since t_ref (the clock is t_ref + k_cand * dt, not a running sum)
    g_max: jax.Array  # (R,) majorant of |g| (internal)
    counter: jax.Array  # (R,) uint32 random-stream counter
    key: jax.Array  # (R, 2) uint32 per-realisation key
    w: jax.Array  # (R, K, 2 + 3d) uint32 random words of the next K candidates: words(key, counter + k)
    n_acc: jax.Array  # (R,) int32 accepted collisions since the stage start
    n_cand: jax.Array  # (R,) int32 candidates since the stage start
    n_viol: jax.Array  # (R,) int32 majorant violations (detected and corrected)
    since_kick: jax.Array  # (R,) int32 accepted collisions since the last kick ("kicks")
    gs2: jax.Array  # (R,) sum of (g.sigma)^2 over accepted collisions since the last sync
    # (R,) sum over the candidates since the last sync of |g|^3 / g_max: <cos^2 theta> times it is the expected
    # gs2 given the pairs drawn, so gs2 minus that is a zero-mean martingale (dsmc/energy_balance.py)
    gq: jax.Array
    kin: jax.Array  # (R,) sum |v|^2 (tracked only in crossing stages)
    mom: jax.Array  # (R, d) sum v (tracked only in crossing stages)
    sig_sum: jax.Array  # (R,) sum_i sig_i (tracked only in crossing stages; "drag": sum_i (e^{2 gamma t_i} - 1))
    done: jax.Array  # (R,) bool: crossed (or reached its collision count)
    t_stop: jax.Array  # (R,) internal time of the crossing (or of the collision that reached the count)
    T_adapt: jax.Array  # (R,) tracked internal T at the last majorant adaptation (crossing stages)
    n_adapt: jax.Array  # (R,) int32 majorant adaptations to the tracked T (crossing stages)

    @property
    def realisations(self) -> int:
        return self.vs.shape[0]

    @property
    def v(self):
        """(R, N, d) internal velocities."""
        return self.vs[..., :-1]

    @property
    def sig_i(self):
        """(R, N) noise level each particle has received."""
        return self.vs[..., -1]


def new_ensemble(v, key, g_max, block: int = 1) -> Ensemble:
    """A fresh ensemble; `block`: candidates per loop iteration K (the words of the next K are carried)."""
    from .engine import block_words

    R, N, d = v.shape
    dt = v.dtype
    z = jnp.zeros((R,), dt)
    zi = jnp.zeros((R,), jnp.int32)
    return Ensemble(
        vs=jnp.concatenate([v, jnp.zeros((R, N, 1), dt)], axis=-1),
        sig_base=z,
        t_base=z,
        t=z,
        t_ref=z,
        k_cand=jnp.ones((R,), jnp.int32),  # the first candidate is at t_ref + 1 * dt (the Runner sets t = dt)
        g_max=jnp.asarray(g_max, dt),
        counter=jnp.zeros((R,), jnp.uint32),
        key=key,
        w=block_words(key, jnp.zeros((R,), jnp.uint32), int(block), d),
        n_acc=zi,
        n_cand=zi,
        n_viol=zi,
        since_kick=zi,
        gs2=z,
        gq=z,
        kin=jnp.sum(v * v, axis=(1, 2)),
        mom=jnp.sum(v, axis=1),
        sig_sum=z,
        done=jnp.zeros((R,), bool),
        t_stop=z,
        T_adapt=jnp.ones((R,), dt),  # internal T is 1 (the Runner's scale)
        n_adapt=zi,
    )
