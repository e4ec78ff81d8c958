"""Counter-based random numbers: realisation r's stream is a function of (seed, r, step).

Why not `jax.random` inside the collision loop: each realisation advances its
own step counter (a realisation that has reached an output time idles while
others catch up), so its random words must be indexed by *its* counter, and
threefry per candidate costs more than the collision itself on a CPU. The
words here are integer hashes (Wellons' `lowbias32` mixer, two rounds per
(key, counter), then one per word, SplitMix-style) of (per-realisation key, counter, lane); the
per-realisation key comes from
`jax.random.key(seed)` folded with r, so the stream of realisation r depends on
(seed, r) alone: not on the number of realisations, the chunk size or the device.

The counter is uint32: a realisation may draw 2^32 candidates (about 10^6
collisions per particle at N = 1000) before its stream repeats.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

__all__ = ["realisation_keys", "words", "uniform", "uniform_open", "normal_pairs", "mulhi"]

_GOLDEN = np.uint32(0x9E3779B9)


def _mix(x):
    # lowbias32 (hash-prospector): a bijection of uint32 with low avalanche bias.
    x = x ^ (x >> 16)
    x = x * jnp.uint32(0x7FEB352D)
    x = x ^ (x >> 15)
    x = x * jnp.uint32(0x846CA68B)
    return x ^ (x >> 16)


def realisation_keys(seed: int, first: int, count: int) -> jax.Array:
    """uint32 keys of shape (count, 2) for realisations first .. first+count-1 of `seed`."""
    base = jax.random.key(int(seed))
    idx = jnp.arange(first, first + count, dtype=jnp.uint32)
    return jax.vmap(lambda r: jax.random.bits(jax.random.fold_in(base, r), (2,), jnp.uint32))(idx)


def words(key, counter, lanes):
    """Random uint32 words for (key (..., 2), counter (...)) at `lanes` (L,): shape (..., L).

    A per-(key, counter) state h = mix(mix(counter ^ k0) + k1), then SplitMix-style outputs
    mix(h + lane * golden): one mixing round per word.
    """
    h = _mix(_mix(counter.astype(jnp.uint32) ^ key[..., 0]) + key[..., 1])
    lane_h = jnp.asarray(lanes, jnp.uint32) * _GOLDEN
    return _mix(h[..., None] + lane_h)


def uniform(w, dtype):
    """[0, 1) with 24 random bits."""
    return (w >> 8).astype(dtype) * dtype(2.0**-24)


def uniform_open(w, dtype):
    """(0, 1] with 24 random bits (safe under log)."""
    return ((w >> 8) + 1).astype(dtype) * dtype(2.0**-24)


def unit_circle(u, dtype):
    """(cos phi, sin phi) for phi = pi (2u - 1), uniform on the circle, without libm trig.

    XLA's CPU cos/sin cost ~20x a log; here sin and cos of phi/2 (|phi/2| <= pi/2) come from
    Taylor polynomials (error < 6e-8 in float32 with degree 11/12, < 5e-14 in float64 with 17/18)
    and the double-angle formulas.
    """
    h = dtype(np.pi / 2) * (2 * u - 1)
    h2 = h * h
    n = 6 if np.dtype(dtype) == np.float32 else 9
    s = dtype(1)
    c = dtype(1)
    for k in range(n, 0, -1):  # Horner: sin h / h = sum (-h2)^k/(2k+1)!, cos h = sum (-h2)^k/(2k)!
        s = 1 - h2 * s / dtype((2 * k) * (2 * k + 1))
        c = 1 - h2 * c / dtype((2 * k - 1) * (2 * k))
    s = s * h
    return c * c - s * s, 2 * s * c


def normal_pairs(w1, w2, dtype):
    """Box-Muller: two independent standard normals from two words each."""
    r = jnp.sqrt(-2 * jnp.log(uniform_open(w1, dtype)))
    c, s = unit_circle(uniform(w2, dtype), dtype)
    return r * c, r * s


def mulhi(a, b):
    """floor(a * b / 2^32) for uint32 a, b, exactly (16-bit limbs): an unbiased index in [0, b)."""
    a = a.astype(jnp.uint32)
    b = jnp.asarray(b, jnp.uint32)
    m = jnp.uint32(0xFFFF)
    a0, a1, b0, b1 = a & m, a >> 16, b & m, b >> 16
    p00, p01, p10, p11 = a0 * b0, a0 * b1, a1 * b0, a1 * b1
    mid = (p00 >> 16) + (p01 & m) + (p10 & m)
    return p11 + (p01 >> 16) + (p10 >> 16) + (mid >> 16)
