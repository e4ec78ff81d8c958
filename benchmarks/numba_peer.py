"""Numba peer for the speed benchmark (issues 5, 11): the same physics, written by hand.

Exact one-pair-at-a-time DSMC of the homogeneous Boltzmann-Fokker-Planck
equation (1.2) for inelastic hard disks (d = 2) or spheres (d = 3), units
m = sigma = n = 1, one realisation per `prange` iteration (realisations are
independent, so they run in parallel over the cores with no communication).
Two loops: `run_peer(..., loop="careful")` (the default, issue 11 item 6) and
`loop="reference"` (the earlier loop, kept so that both can be timed in one
invocation).

Loop "careful" (the default): the JAX engine's own process (granular_jax/dsmc/
engine.py, "equal scheme"), written the way a capable numba user would:

* Bird's candidates with a time counter: pair (i, j) uniform, accepted with
  probability |g|/g_max (test u^2 g_max^2 < |g|^2: a rejected candidate takes
  no square root), time advanced by the deterministic 2/(N beta1 g_max) per
  candidate, beta1 = 2 (disks) or pi (spheres); the first candidate at one step.
  Impact direction cosine-weighted on the hemisphere around g_hat: d = 2, the
  impact parameter b uniform on [-1, 1], sigma_hat = c g_hat + b g_hat_perp,
  c = sqrt(1 - b^2), and dv = (1+alpha)/2 c (c g + b g_perp) (no divide, no
  |g|); d = 3, sigma_hat = normalise(g_hat + n) with n uniform on the unit
  sphere (exactly cosine-weighted: the bisector's polar angle is half of n's),
  for which (g.sigma_hat) sigma_hat = (g + |g| n)/2 (one sqrt, no divide).
* Majorant g_max = 1.2 (s1 + s2), s1, s2 bounds on the two largest speeds of
  the realisation (|g| <= |v_i| + |v_j| for the stored velocities), kept as
  bounds after every candidate (a speed raised by noise or collision updates
  them and g_max; a lowered one leaves them stale, i.e. conservative) and
  recomputed exactly at every output, where the centre-of-mass velocity is
  also removed (a Galilean shift: the process sees relative velocities only).
  The noise a pair receives when touched is Gaussian, so |g| > g_max is
  possible: counted as `majorant_violations`.  Such a candidate was placed in
  time by the g_max in force when it was drawn, and is accepted (probability
  min(1, |g|/g_max) = 1, i.e. under-sampled by g_max/|g|); the pair's new
  speeds then update the bounds (so g_max >= 1.2 (|v_i| + |v_j|) again), and
  later candidates step by the raised g_max.  (Measured: none in 7e7
  candidates at d = 2, N = 1024, 1000 realisations; about 2 per 10^6 at
  `majorant_factor=1.0`, where g_max = s1 + s2 bounds every stored pair.)
* Exact lazy noise as below (Sigma = xi^2 t per realisation; a touched particle
  first receives N(0, Sigma - Sigma_i) per component); velocity and Sigma_i of
  a particle in one row of 4 doubles.
* Random numbers: one SplitMix64 state per realisation in a local variable
  (a register), seeded from (seed, r) only; normals from the 256-layer
  ziggurat (the tables of the reference loop, signed-abscissa form).
* Moments at fixed output times every `sample_every` collisions per particle,
  as below (all particles brought to the output time first).

Loop "reference" (the earlier peer), per realisation (N particles, velocities
v[N, d], float64):

* Collisions: the Kac/Bird master equation with per-pair rate
  beta1 |g| / (N - 1), beta1 = pi^((d-1)/2) / Gamma((d+1)/2), so that each
  particle collides at nu = beta1 <|g|>_pairs (the Boltzmann frequency) and
  a Maxwellian cools as dT/dt = -zeta0 T^(3/2).  Candidates arrive as a Poisson
  process (exponential waiting times: the exact continuous-time jump process,
  not a fixed time step) of total rate
      R = N S_d w_max / 4        (scheme "uniform", the default),
  S_d = 2 pi^(d/2) / Gamma(d/2) the area of the unit sphere.  A candidate is a
  uniform pair (i, j), a unit vector sigma_hat uniform on the whole sphere, and
  it is accepted with probability |g . sigma_hat| / w_max.  sigma_hat and
  -sigma_hat give the same collision, hence the 4 (not 2) in R.  The kernel
  samples each candidate's outcome from its exact law without a cosine:
  accept with E|cos| |g| / w_max (2/pi in d = 2, 1/2 in d = 3), then draw
  sigma_hat from its conditional density ~ |g . sigma_hat|; scheme
  "uniform-literal" draws sigma_hat first and tests (a check, slower).  Accepted:
      v_i' = v_i - (1+alpha)/2 (sigma_hat . g) sigma_hat,  v_j' = v_j + ...
  The majorant w_max starts at 4 sqrt(T_s) and is raised to |g| whenever a
  candidate's |g| exceeds it (never clipped); it is a running maximum.  (That
  candidate is tested against the raised w_max, Bird's usual practice: the
  only departure from the exact process, ~10 raises per realisation of
  ~10^6 candidates, nearly all in the relaxation.)
  Scheme "weighted" (an option, not the benchmark default) accepts with
  |g| / w_max and then draws sigma_hat with density proportional to
  |g . sigma_hat|: the same process with R = N beta1 w_max / 2, i.e. fewer
  candidates (by 2/pi in d = 2, 1/2 in d = 3) for the same collisions.

* Noise (the Fokker-Planck term xi^2/2 Laplacian): exact and lazy.  The
  realisation carries Sigma(t) = xi^2 t, each particle the Sigma_i at which it
  was last brought up to date.  A particle touched by a candidate (accepted or
  not) or by a measurement first receives N(0, Sigma - Sigma_i) per velocity
  component.  This is exact in distribution: between touches a particle's
  velocity is an independent Brownian motion.

* Measurement at fixed times (not at collision epochs, which would weight the
  sample by the collision rate): all particles are brought to the sample time,
  then, about the centre-of-mass velocity V (the noise moves the momentum),
      m2 = <|v-V|^2>, m4 = <|v-V|^4>   (1/N averages),
      T_r = N m2 / (d (N - 1)),          a2_r = d/(d+2) m4/m2^2 - 1   (1.5).
  T_r uses N - 1 (the pair relative velocities then have <g^2> = 2 d T_r
  exactly); a2_r is the per-realisation estimator of /work/shared/NOTES.md,
  bias about -2/(dN) for Gaussian velocities.  Each realisation time-averages
  its samples; errors are standard errors over the (independent) realisations.

Durations are given in collisions per particle at the theoretical steady state:
t = c / nu_s, nu_s = 2 pi^((d-1)/2) sqrt(T_s) / Gamma(d/2) (so a collision
count c per particle means about c N / 2 accepted collisions per realisation).

Run:  python benchmarks/numba_peer.py [--quick] [--dim 2] [--alpha 0.3] ...
      python benchmarks/numba_peer.py --loop both --scheme all --repeat 2   # careful vs reference, one invocation
"""

from __future__ import annotations

import argparse
import math
import os
import time

import numpy as np
from numba import get_num_threads, njit, prange

__all__ = ["run_peer", "theory_steady_state", "collide_inplace", "careful_collide"]


# ----------------------------------------------------------------------------
# Theory (first Sonine, paper (1.8)-(1.11)), m = sigma = n = 1
# ----------------------------------------------------------------------------
def zeta0(alpha: float, dim: int) -> float:
    return 2.0 * (1.0 - alpha**2) * math.pi ** ((dim - 1) / 2) / (dim * math.gamma(dim / 2))


def a2_steady(alpha: float, dim: int) -> float:
    a, d = alpha, dim
    return 16 * (1 - a) * (1 - 2 * a**2) / (73 + 56 * d - 24 * d * a - 105 * a + 30 * (1 - a) * a**2)


def theory_steady_state(alpha: float, dim: int, xi: float) -> tuple[float, float]:
    """(T_s(xi), a2_s) of the first Sonine approximation, (1.10)-(1.11)."""
    a2s = a2_steady(alpha, dim)
    Ts = (xi**2 / (zeta0(alpha, dim) * (1 + 3 * a2s / 16))) ** (2.0 / 3.0)
    return Ts, a2s


def collision_frequency(T: float, dim: int) -> float:
    """nu = beta1 <|g|> of a Maxwellian at temperature T."""
    return 2.0 * math.pi ** ((dim - 1) / 2) * math.sqrt(T) / math.gamma(dim / 2)


# ----------------------------------------------------------------------------
# Random numbers: xoshiro256++ (one stream per realisation, seeded by
# splitmix64 from (seed, realisation)) and the 256-layer ziggurat normal of
# numpy's Generator.  (numba's own np.random, MT19937 with one state per
# thread, ran the whole kernel about 2x slower.)
# ----------------------------------------------------------------------------
def _ziggurat_tables(n=256, r=3.6541528853610088, v=4.92867323399e-3):
    m1 = 2.0**52
    dn = tn = r
    q = v / math.exp(-0.5 * dn * dn)
    ki = np.zeros(n, np.int64)
    wi = np.zeros(n)
    fi = np.zeros(n)
    ki[0] = int((dn / q) * m1)
    wi[0] = q / m1
    wi[n - 1] = dn / m1
    fi[0] = 1.0
    fi[n - 1] = math.exp(-0.5 * dn * dn)
    for i in range(n - 2, 0, -1):
        dn = math.sqrt(-2.0 * math.log(v / dn + math.exp(-0.5 * dn * dn)))
        ki[i + 1] = int((dn / tn) * m1)
        tn = dn
        fi[i] = math.exp(-0.5 * dn * dn)
        wi[i] = dn / m1
    return ki, wi, fi


_KI, _WI, _FI = _ziggurat_tables()
_ZIG_R = 3.6541528853610088

_U1 = np.uint64(1)
_U8 = np.uint64(8)
_U11 = np.uint64(11)
_U17 = np.uint64(17)
_MASK8 = np.uint64(0xFF)
_MASK52 = np.uint64(0x000FFFFFFFFFFFFF)


@njit(inline="always")
def _rotl(x, k):
    return (x << np.uint64(k)) | (x >> np.uint64(64 - k))


@njit
def _seed_state(s, seed):
    """splitmix64 fill of the 4-word xoshiro256++ state."""
    z = np.uint64(seed)
    for k in range(4):
        z = z + np.uint64(0x9E3779B97F4A7C15)
        x = z
        x = (x ^ (x >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
        x = (x ^ (x >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
        s[k] = x ^ (x >> np.uint64(31))


@njit(inline="always")
def _next_u64(s):
    result, s0, s1, s2, s3 = _next_sc(s[0], s[1], s[2], s[3])
    s[0] = s0
    s[1] = s1
    s[2] = s2
    s[3] = s3
    return result


@njit(inline="always")
def _uniform(s):
    """Uniform on [0, 1), 53 bits."""
    return float(_next_u64(s) >> _U11) * (1.0 / 9007199254740992.0)


@njit(inline="always")
def _next_sc(s0, s1, s2, s3):
    """xoshiro256++ step on the state held in scalars."""
    result = _rotl(s0 + s3, 23) + s0
    t = s1 << _U17
    s2 ^= s0
    s3 ^= s1
    s1 ^= s2
    s0 ^= s3
    s2 ^= t
    s3 = _rotl(s3, 45)
    return result, s0, s1, s2, s3


@njit
def _normal_slow(s0, s1, s2, s3, idx, rabs, x):
    """The 1.5% of draws that miss the ziggurat's boxes: wedge or tail test,
    then fresh draws until one is accepted.  Kept out of line, with the tables
    as compile-time globals and the state passed as scalars (passing the state
    array to an out-of-line call cost ~20 ns on every draw, taken or not)."""
    k = 1.0 / 9007199254740992.0
    while True:
        if idx == 0:
            while True:
                u, s0, s1, s2, s3 = _next_sc(s0, s1, s2, s3)
                xx = -math.log1p(-float(u >> _U11) * k) / _ZIG_R
                u, s0, s1, s2, s3 = _next_sc(s0, s1, s2, s3)
                yy = -math.log1p(-float(u >> _U11) * k)
                if yy + yy > xx * xx:
                    if rabs & 256:
                        return -(_ZIG_R + xx), s0, s1, s2, s3
                    return _ZIG_R + xx, s0, s1, s2, s3
        u, s0, s1, s2, s3 = _next_sc(s0, s1, s2, s3)
        if (_FI[idx - 1] - _FI[idx]) * (float(u >> _U11) * k) + _FI[idx] < math.exp(-0.5 * x * x):
            return x, s0, s1, s2, s3
        r, s0, s1, s2, s3 = _next_sc(s0, s1, s2, s3)
        idx = np.int64(r & _MASK8)
        r = r >> _U8
        rabs = np.int64((r >> _U1) & _MASK52)
        x = float(rabs) * _WI[idx]
        if r & _U1:
            x = -x
        if rabs < _KI[idx]:
            return x, s0, s1, s2, s3


_NBUF = 256  # normals drawn per refill of a realisation's buffer


@njit
def _fill_normals(s, buf):
    """Refill buf with standard normals: numpy Generator's 256-layer ziggurat
    on xoshiro256++ (state kept in scalars inside the loop).  Out of line and batched: drawing one normal
    per call inside the collision loop ran 3-4x slower."""
    n = buf.shape[0]
    s0, s1, s2, s3 = s[0], s[1], s[2], s[3]
    for k in range(n):
        r, s0, s1, s2, s3 = _next_sc(s0, s1, s2, s3)
        idx = np.int64(r & _MASK8)
        r = r >> _U8
        rabs = np.int64((r >> _U1) & _MASK52)  # 52 bits: exact in int64 and float64
        x = float(rabs) * _WI[idx]
        if r & _U1:
            x = -x
        if rabs >= _KI[idx]:
            x, s0, s1, s2, s3 = _normal_slow(s0, s1, s2, s3, idx, rabs, x)
        buf[k] = x
    s[0] = s0
    s[1] = s1
    s[2] = s2
    s[3] = s3


# ----------------------------------------------------------------------------
# Kernels
# ----------------------------------------------------------------------------
@njit(inline="always")
def collide_inplace(v, i, j, s0, s1, s2, alpha):
    """Inelastic hard-sphere collision of particles i, j along the unit vector
    (s0, s1[, s2]) (s2 unused in d = 2).  Returns g . sigma_hat (pre-collision).
    Energy lost: (1 - alpha^2)/4 (g . sigma_hat)^2; momentum conserved."""
    d = v.shape[1]
    if d == 2:
        gs = (v[i, 0] - v[j, 0]) * s0 + (v[i, 1] - v[j, 1]) * s1
        c = 0.5 * (1.0 + alpha) * gs
        v[i, 0] -= c * s0
        v[i, 1] -= c * s1
        v[j, 0] += c * s0
        v[j, 1] += c * s1
    else:
        gs = (v[i, 0] - v[j, 0]) * s0 + (v[i, 1] - v[j, 1]) * s1 + (v[i, 2] - v[j, 2]) * s2
        c = 0.5 * (1.0 + alpha) * gs
        v[i, 0] -= c * s0
        v[i, 1] -= c * s1
        v[i, 2] -= c * s2
        v[j, 0] += c * s0
        v[j, 1] += c * s1
        v[j, 2] += c * s2
    return gs


@njit(inline="always")
def _touch(v, sig, i, S, rs, buf, pos):
    """Bring particle i up to accumulated noise variance S (exact lazy noise).
    Normals come from buf; pos is the next unused one (returned updated)."""
    var = S - sig[i]
    if var > 0.0:
        s = math.sqrt(var)
        for k in range(v.shape[1]):
            if pos == buf.shape[0]:
                _fill_normals(rs, buf)
                pos = 0
            v[i, k] += s * buf[pos]
            pos += 1
    sig[i] = S
    return pos


@njit
def _sample(v, sig, S, rs, buf, pos):
    """Bring every particle to S; return (T_r, a2_r, pos) about the centre of mass."""
    N, d = v.shape
    for i in range(N):
        pos = _touch(v, sig, i, S, rs, buf, pos)
    V0 = 0.0
    V1 = 0.0
    V2 = 0.0
    for i in range(N):
        V0 += v[i, 0]
        V1 += v[i, 1]
        if d == 3:
            V2 += v[i, 2]
    V0 /= N
    V1 /= N
    V2 /= N
    m2 = 0.0
    m4 = 0.0
    for i in range(N):
        c2 = (v[i, 0] - V0) ** 2 + (v[i, 1] - V1) ** 2
        if d == 3:
            c2 += (v[i, 2] - V2) ** 2
        m2 += c2
        m4 += c2 * c2
    m2 /= N
    m4 /= N
    T = N * m2 / (d * (N - 1.0))
    a2 = d / (d + 2.0) * m4 / (m2 * m2) - 1.0
    return T, a2, pos


@njit
def _realisation(N, d, alpha, xi2, T0, w0, t_relax, dt_sample, n_samples, scheme, seed, out):
    """One realisation: Maxwellian at T0, relax for t_relax, then n_samples
    samples spaced dt_sample.  out = [T_mean, a2_mean, candidates, accepted,
    final w_max, raises]."""
    rs = np.empty(4, np.uint64)
    _seed_state(rs, seed)
    v = np.empty((N, d))
    sig = np.zeros(N)
    buf = np.empty(_NBUF)
    pos = _NBUF
    v[:, :] = 0.0
    for i in range(N):  # Maxwellian at T0: the lazy noise with variance T0
        pos = _touch(v, sig, i, T0, rs, buf, pos)
    sig[:] = 0.0

    # scheme 0: sigma_hat uniform, accept |g.sigma_hat|/w_max, sampled in its
    #   marginal form: accept with E|cos| |g|/w_max (E|cos| = 2/pi in d = 2,
    #   1/2 in d = 3), then sigma_hat from its conditional law (density
    #   ~ |g.sigma_hat|): every candidate's outcome has exactly the law of the
    #   literal draw, without the cosine.
    # scheme 2: the same, literally (draw sigma_hat, then test): a check.
    # scheme 1 ("weighted"): accept |g|/w_max, candidate rate N beta1 w_max / 2.
    if scheme == 1:
        beta1 = 2.0 if d == 2 else math.pi
        rate_coef = 0.5 * N * beta1
        acc_fac = 1.0
    else:
        S_d = 2.0 * math.pi if d == 2 else 4.0 * math.pi
        rate_coef = 0.25 * N * S_d
        acc_fac = 2.0 / math.pi if d == 2 else 0.5
    literal = scheme == 2
    w = w0
    R = rate_coef * w
    twopi = 2.0 * math.pi
    t = 0.0
    t_next = t_relax + dt_sample
    t_end = t_relax + n_samples * dt_sample
    k_s = 0
    T_acc = 0.0
    a2_acc = 0.0
    n_cand = 0
    n_acc = 0
    n_raise = 0
    Nm1 = N - 1
    while True:
        t_new = t - math.log(1.0 - _uniform(rs)) / R
        while t_new > t_next and k_s < n_samples:
            Tr, a2r, pos = _sample(v, sig, xi2 * t_next, rs, buf, pos)
            T_acc += Tr
            a2_acc += a2r
            k_s += 1
            t_next += dt_sample
        if t_new > t_end:
            break
        t = t_new
        S = xi2 * t
        n_cand += 1
        i = int(_uniform(rs) * N)
        j = int(_uniform(rs) * Nm1)
        if j >= i:
            j += 1
        pos = _touch(v, sig, i, S, rs, buf, pos)
        pos = _touch(v, sig, j, S, rs, buf, pos)
        if d == 2:
            g0 = v[i, 0] - v[j, 0]
            g1 = v[i, 1] - v[j, 1]
            gm = math.sqrt(g0 * g0 + g1 * g1)
            if gm > w:  # raise the majorant, never clip
                w = gm
                R = rate_coef * w
                n_raise += 1
            if literal:
                th = twopi * _uniform(rs)
                cs = math.cos(th)  # cos of the angle between sigma_hat and g
                if _uniform(rs) * w >= gm * abs(cs):
                    continue
                sn = math.sin(th)
            else:
                if _uniform(rs) * w >= acc_fac * gm:
                    continue
                sn = 2.0 * _uniform(rs) - 1.0  # angle density ~ |cos|: sin uniform
                cs = math.sqrt(1.0 - sn * sn)  # (sigma_hat and -sigma_hat: same collision)
            n_acc += 1
            e0 = g0 / gm
            e1 = g1 / gm
            collide_inplace(v, i, j, cs * e0 - sn * e1, cs * e1 + sn * e0, 0.0, alpha)
        else:
            g0 = v[i, 0] - v[j, 0]
            g1 = v[i, 1] - v[j, 1]
            g2 = v[i, 2] - v[j, 2]
            gm = math.sqrt(g0 * g0 + g1 * g1 + g2 * g2)
            if gm > w:
                w = gm
                R = rate_coef * w
                n_raise += 1
            if literal:
                z = 2.0 * _uniform(rs) - 1.0  # cos uniform on the sphere
                if _uniform(rs) * w >= gm * abs(z):
                    continue
            else:
                if _uniform(rs) * w >= acc_fac * gm:
                    continue
                z = math.sqrt(_uniform(rs))  # density of cos ~ |cos|
            n_acc += 1
            e0 = g0 / gm
            e1 = g1 / gm
            e2 = g2 / gm
            # orthonormal (p, q) perpendicular to e
            if abs(e0) < 0.9:
                p0, p1, p2 = 0.0, -e2, e1  # e x x_hat
            else:
                p0, p1, p2 = e2, 0.0, -e0  # e x y_hat
            pn = math.sqrt(p0 * p0 + p1 * p1 + p2 * p2)
            p0 /= pn
            p1 /= pn
            p2 /= pn
            q0 = e1 * p2 - e2 * p1
            q1 = e2 * p0 - e0 * p2
            q2 = e0 * p1 - e1 * p0
            phi = twopi * _uniform(rs)
            r = math.sqrt(max(0.0, 1.0 - z * z))
            cp = r * math.cos(phi)
            sp = r * math.sin(phi)
            collide_inplace(
                v,
                i,
                j,
                z * e0 + cp * p0 + sp * q0,
                z * e1 + cp * p1 + sp * q1,
                z * e2 + cp * p2 + sp * q2,
                alpha,
            )
    out[0] = T_acc / max(k_s, 1)
    out[1] = a2_acc / max(k_s, 1)
    out[2] = n_cand
    out[3] = n_acc
    out[4] = w
    out[5] = n_raise


@njit(parallel=True)
def _ensemble(M, N, d, alpha, xi2, T0, w0, t_relax, dt_sample, n_samples, scheme, seed):
    res = np.empty((M, 6))
    for r in prange(M):
        # one stream per realisation, seeded from (seed, r) inside its own
        # thread: results do not depend on the thread count or scheduling
        s = (seed << 32) + r
        _realisation(N, d, alpha, xi2, T0, w0, t_relax, dt_sample, n_samples, scheme, s, res[r])
    return res


# ----------------------------------------------------------------------------
# The careful loop (issue 11, item 6): the engine's own process, written the
# way a capable numba user would write it.  See "loop careful" in the module
# docstring for the process; the code choices:
#   * SplitMix64, one 64-bit state per realisation held in a local variable
#     (a register), no array, no per-thread generator;
#   * normals from numpy's 256-layer ziggurat (the tables above), the fast
#     path inline (98.8% of draws), the wedge / tail out of line;
#   * rejection by squares: accept if u^2 g_max^2 < |g|^2 (no sqrt for a
#     rejected candidate);
#   * the majorant g_max = 1.2 (s1 + s2) from the two largest speeds, kept as
#     an upper bound as speeds change (squares compared; the sqrt only when the
#     top two change), recomputed exactly at every output;
#   * the collision with no divide: d = 2, dv = (1+alpha)/2 c (c g + b g_perp);
#     d = 3, dv = (1+alpha)/4 (g + |g| n) with n uniform on the unit sphere
#     (sigma_hat = normalise(g_hat + n) is cosine-weighted on the hemisphere);
#   * velocity and noise level of a particle in one row of 4 doubles (one
#     cache access per touch), the dimension a compile-time constant.
# ----------------------------------------------------------------------------
_GOLD = np.uint64(0x9E3779B97F4A7C15)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)
_U27 = np.uint64(27)
_U30 = np.uint64(30)
_U31 = np.uint64(31)
_U32 = np.uint64(32)
_MASK32 = np.uint64(0xFFFFFFFF)
_I11 = np.int64(11)
_INV53 = 1.0 / 9007199254740992.0
_INV32 = 1.0 / 4294967296.0


@njit(inline="always")
def _sm64(x):
    """SplitMix64: (output word, next state)."""
    x = x + _GOLD
    z = x
    z = (z ^ (z >> _U30)) * _MIX1
    z = (z ^ (z >> _U27)) * _MIX2
    return z ^ (z >> _U31), x


@njit
def _stream_start(seed, r):
    """Start of realisation r's SplitMix64 stream: a hash of (seed, r).  (SplitMix64 streams are
    windows on one cycle of 2^64 states, stepped by the same constant: starts r * const would be
    the same stream shifted by one draw per realisation; hashed starts are 2^64-random apart, so
    realisations of ~1e8 draws overlap with probability ~ M^2 1e8 / 2^64.)"""
    z, _ = _sm64(np.uint64(seed) ^ np.uint64(0x6A09E667F3BCC909))
    z, _ = _sm64(z + np.uint64(r))
    return z


@njit(inline="always")
def _sm_uniform(x):
    r, x = _sm64(x)
    return float(r >> _U11) * _INV53, x


@njit
def _sm_normal_slow(x, idx, y):
    """The ziggurat's wedge and tail (about 1.2% of draws), out of line, as in
    numpy's random_standard_normal, on the SplitMix64 stream; `y` is the
    rejected draw of layer `idx`."""
    while True:
        if idx == 0:
            neg = y < 0.0
            while True:
                r, x = _sm64(x)
                xx = -math.log1p(-float(r >> _U11) * _INV53) / _ZIG_R
                r, x = _sm64(x)
                yy = -math.log1p(-float(r >> _U11) * _INV53)
                if yy + yy > xx * xx:
                    if neg:
                        return -(_ZIG_R + xx), x
                    return _ZIG_R + xx, x
        r, x = _sm64(x)
        if (_FI[idx - 1] - _FI[idx]) * (float(r >> _U11) * _INV53) + _FI[idx] < math.exp(-0.5 * y * y):
            return y, x
        r, x = _sm64(x)
        idx = r & _MASK8
        jj = np.int64(r) >> _I11
        y = float(jj) * _WI[idx]
        if abs(jj) < _KI[idx]:
            return y, x


@njit(inline="always")
def _sm_normal(x):
    """Standard normal from one 64-bit word (256-layer ziggurat, Marsaglia & Tsang):
    the low 8 bits pick the layer, the top 53 bits, as a signed integer j, the
    abscissa j w_idx; accepted at once when |j| < k_idx (98.8%).  (The signed
    form saves numpy's separate sign bit and branch.)  Returns (value, next state)."""
    r, x = _sm64(x)
    idx = r & _MASK8
    jj = np.int64(r) >> _I11  # arithmetic shift: uniform on [-2^52, 2^52)
    y = float(jj) * _WI[idx]
    if abs(jj) >= _KI[idx]:
        y, x = _sm_normal_slow(x, idx, y)
    return y, x


@njit
def sm_normals(seed, n):
    """n normals of the careful loop's generator from state `seed` (for tests)."""
    out = np.empty(n)
    x = np.uint64(seed)
    for k in range(n):
        out[k], x = _sm_normal(x)
    return out


@njit(inline="always")
def _unit_sphere(x):
    """Uniform unit vector in R^3 (Marsaglia 1972: a point uniform in the unit
    disk by rejection from one 64-bit word, two 32-bit halves)."""
    while True:
        r, x = _sm64(x)
        a = 2.0 * float(r >> _U32) * _INV32 - 1.0
        b = 2.0 * float(r & _MASK32) * _INV32 - 1.0
        s = a * a + b * b
        if s < 1.0:
            f = 2.0 * math.sqrt(1.0 - s)
            return a * f, b * f, 1.0 - 2.0 * s, x


@njit
def unit_sphere_vectors(seed, n):
    """n unit vectors from `_unit_sphere` (for tests)."""
    out = np.empty((n, 3))
    x = np.uint64(seed)
    for k in range(n):
        out[k, 0], out[k, 1], out[k, 2], x = _unit_sphere(x)
    return out


@njit(inline="always")
def _dv2(g0, g1, b, h):
    """d = 2: (1+alpha)/2 (g.sigma_hat) sigma_hat for sigma_hat = c g_hat + b g_hat_perp,
    c = sqrt(1 - b^2), g_hat_perp = (-g_hat_1, g_hat_0); h = (1+alpha)/2.
    (g.sigma_hat) sigma_hat = |g| c (c g_hat + b g_hat_perp) = c (c g + b g_perp): no |g|, no divide."""
    c = math.sqrt(1.0 - b * b)
    f = h * c
    return f * (c * g0 - b * g1), f * (c * g1 + b * g0)


@njit(inline="always")
def _dv3(g0, g1, g2, n0, n1, n2, h):
    """d = 3: (1+alpha)/2 (g.sigma_hat) sigma_hat for sigma_hat = normalise(g_hat + n), n a unit vector.
    With m = g_hat + n, |m|^2 = 2 (1 + g_hat.n) and g.m = |g| (1 + g_hat.n), so
    (g.sigma_hat) sigma_hat = (g.m) m / |m|^2 = |g| m / 2 = (g + |g| n) / 2: one sqrt, no divide."""
    L = math.sqrt(g0 * g0 + g1 * g1 + g2 * g2)
    f = 0.5 * h
    return f * (g0 + L * n0), f * (g1 + L * n1), f * (g2 + L * n2)


@njit
def careful_collide(v, i, j, r, alpha):
    """The careful loop's collision of particles i, j of v (N, d), in place: r = (b,) the impact
    parameter (d = 2) or r = n (3,) the unit vector (d = 3).  Returns the dv applied (v_i -= dv,
    v_j += dv).  For tests; the kernel inlines `_dv2` / `_dv3`."""
    h = 0.5 * (1.0 + alpha)
    d = v.shape[1]
    out = np.zeros(d)
    if d == 2:
        out[0], out[1] = _dv2(v[i, 0] - v[j, 0], v[i, 1] - v[j, 1], r[0], h)
    else:
        out[0], out[1], out[2] = _dv3(v[i, 0] - v[j, 0], v[i, 1] - v[j, 1], v[i, 2] - v[j, 2], r[0], r[1], r[2], h)
    for k in range(d):
        v[i, k] -= out[k]
        v[j, k] += out[k]
    return out


@njit(inline="always")
def _top2(k, q, q1, i1, q2, i2):
    """Particle k's squared speed is now q: update (q1, i1) >= (q2, i2), kept so that
    q1 >= |v_i1|^2, q2 >= |v_i2|^2 and q2 >= |v_m|^2 for every other m (then every pair's
    |v_a| + |v_b| <= sqrt(q1) + sqrt(q2)).  Decreases are not followed (a stale bound)."""
    if k == i1:
        if q > q1:
            q1 = q
    elif k == i2:
        if q > q1:
            q2, i2 = q1, i1
            q1, i1 = q, k
        elif q > q2:
            q2 = q
    elif q > q1:
        q2, i2 = q1, i1
        q1, i1 = q, k
    elif q > q2:
        q2, i2 = q, k
    return q1, i1, q2, i2


_CAREFUL = {}


def _careful_kernel(D):
    """The careful ensemble kernel for dimension D (a compile-time constant)."""
    if D in _CAREFUL:
        return _CAREFUL[D]
    W = 4  # row: v_0 .. v_{D-1}, the noise level Sigma_i, (padding in d = 2)

    @njit(inline="always")
    def touch(V, i, S, x):
        o = W * i
        a = math.sqrt(S - V[o + D])
        for k in range(D):
            z, x = _sm_normal(x)
            V[o + k] += a * z
        V[o + D] = S
        return x

    @njit(inline="always")
    def speed2(V, i):
        o = W * i
        q = 0.0
        for k in range(D):
            q += V[o + k] * V[o + k]
        return q

    @njit
    def sample(V, N, S, x, out):
        """Bring every particle to S, remove the centre-of-mass velocity (a Galilean shift:
        the process sees only relative velocities), out = (m2, m4, q1, i1, q2, i2)."""
        for i in range(N):
            x = touch(V, i, S, x)
        c = np.zeros(D)
        for i in range(N):
            for k in range(D):
                c[k] += V[W * i + k]
        for k in range(D):
            c[k] /= N
        m2 = 0.0
        m4 = 0.0
        q1, i1, q2, i2 = -1.0, -1, -1.0, -1
        for i in range(N):
            q = 0.0
            for k in range(D):
                V[W * i + k] -= c[k]
                q += V[W * i + k] * V[W * i + k]
            m2 += q
            m4 += q * q
            q1, i1, q2, i2 = _top2(i, q, q1, i1, q2, i2)
        out[0] = m2 / N
        out[1] = m4 / N
        out[2] = q1
        out[3] = i1
        out[4] = q2
        out[5] = i2
        return x

    @njit
    def realisation(N, alpha, xi2, T0, t_relax, dt_sample, n_samples, fac, seed, out):
        """One realisation: Maxwellian at T0 (centre of mass removed), then Bird's candidates
        with the time counter until t_relax + n_samples dt_sample, sampled every dt_sample
        after t_relax.  out = [T_mean, a2_mean, candidates, accepted, final g_max,
        majorant raises, violations]."""
        x = seed
        V = np.zeros(W * N)
        for i in range(N):
            x = touch(V, i, T0, x)
            V[W * i + D] = 0.0
        mom = np.empty(6)
        x = sample(V, N, 0.0, x, mom)
        q1, i1, q2, i2 = mom[2], int(mom[3]), mom[4], int(mom[5])
        h = 0.5 * (1.0 + alpha)
        beta1 = 2.0 if D == 2 else math.pi
        dtc = 2.0 / (N * beta1)  # time per candidate = dtc / g_max
        gm = fac * (math.sqrt(q1) + math.sqrt(q2))
        gm2 = gm * gm
        dt = dtc / gm
        t = dt  # candidate k at time k dt: the first at dt
        t_out = t_relax + dt_sample
        k_s = 0
        T_acc = 0.0
        a2_acc = 0.0
        n_cand = 0
        n_acc = 0
        n_raise = 0
        n_viol = 0
        Nm1 = np.uint64(N - 1)
        NU = np.uint64(N)
        while k_s < n_samples:
            if t > t_out:  # the next candidate is past the output: measure at t_out
                x = sample(V, N, xi2 * t_out, x, mom)
                m2, m4 = mom[0], mom[1]
                T_acc += N * m2 / (D * (N - 1.0))
                a2_acc += D / (D + 2.0) * m4 / (m2 * m2) - 1.0
                k_s += 1
                t_out += dt_sample
                q1, i1, q2, i2 = mom[2], int(mom[3]), mom[4], int(mom[5])
                gm = fac * (math.sqrt(q1) + math.sqrt(q2))
                gm2 = gm * gm
                dt = dtc / gm
                continue
            S = xi2 * t
            r, x = _sm64(x)
            i = np.int64(((r >> _U32) * NU) >> _U32)
            j = np.int64(((r & _MASK32) * Nm1) >> _U32)
            if j >= i:
                j += 1
            x = touch(V, i, S, x)
            x = touch(V, j, S, x)
            oi = W * i
            oj = W * j
            n_cand += 1
            u, x = _sm_uniform(x)
            if D == 2:
                g0 = V[oi] - V[oj]
                g1 = V[oi + 1] - V[oj + 1]
                g2 = g0 * g0 + g1 * g1
                if u * u * gm2 < g2:
                    n_acc += 1
                    if g2 > gm2:
                        n_viol += 1
                    b, x = _sm_uniform(x)
                    d0, d1 = _dv2(g0, g1, 2.0 * b - 1.0, h)
                    V[oi] -= d0
                    V[oi + 1] -= d1
                    V[oj] += d0
                    V[oj + 1] += d1
            else:
                g0 = V[oi] - V[oj]
                g1 = V[oi + 1] - V[oj + 1]
                g2_ = V[oi + 2] - V[oj + 2]
                g2 = g0 * g0 + g1 * g1 + g2_ * g2_
                if u * u * gm2 < g2:
                    n_acc += 1
                    if g2 > gm2:
                        n_viol += 1
                    n0, n1, n2, x = _unit_sphere(x)
                    d0, d1, d2 = _dv3(g0, g1, g2_, n0, n1, n2, h)
                    V[oi] -= d0
                    V[oi + 1] -= d1
                    V[oi + 2] -= d2
                    V[oj] += d0
                    V[oj + 1] += d1
                    V[oj + 2] += d2
            # the majorant follows the speeds up (noise or collision): later candidates only
            qi = speed2(V, i)
            qj = speed2(V, j)
            if qi > q2 or qj > q2:
                q1o, q2o = q1, q2
                q1, i1, q2, i2 = _top2(i, qi, q1, i1, q2, i2)
                q1, i1, q2, i2 = _top2(j, qj, q1, i1, q2, i2)
                if q1 != q1o or q2 != q2o:
                    n_raise += 1
                    gm = fac * (math.sqrt(q1) + math.sqrt(q2))
                    gm2 = gm * gm
                    dt = dtc / gm
            t += dt
        out[0] = T_acc / max(k_s, 1)
        out[1] = a2_acc / max(k_s, 1)
        out[2] = n_cand
        out[3] = n_acc
        out[4] = gm
        out[5] = n_raise
        out[6] = n_viol

    @njit(parallel=True)
    def ensemble(M, N, alpha, xi2, T0, t_relax, dt_sample, n_samples, fac, seed):
        res = np.empty((M, 7))
        for r in prange(M):
            # one stream per realisation, from (seed, r) only: independent of threads and scheduling
            realisation(N, alpha, xi2, T0, t_relax, dt_sample, n_samples, fac, _stream_start(seed, r), res[r])
        return res

    _CAREFUL[D] = ensemble
    return ensemble


# ----------------------------------------------------------------------------
# Public entry point
# ----------------------------------------------------------------------------
def run_peer(
    alpha: float,
    dim: int,
    particles: int,
    realisations: int,
    xi: float,
    n_collisions_per_particle: float,
    seed: int = 0,
    relax_collisions_per_particle: float = 10.0,
    *,
    sample_every: float = 2.0,
    scheme: str | None = None,
    w_max_init: float = 4.0,
    compile_first: bool = True,
    loop: str = "careful",
    majorant_factor: float = 1.2,
) -> dict:
    """Heated steady state of the numba peer.

    Starts every realisation from a Maxwellian at the first-Sonine T_s(xi),
    relaxes for `relax_collisions_per_particle`, then measures for
    `n_collisions_per_particle` (both in collisions per particle at the
    theoretical collision frequency nu_s), sampling every `sample_every`
    collisions per particle.  `compile_first` runs a tiny call first so that
    `seconds` is wall time after compilation.

    `loop`: "careful" (the default; the engine's process, see the module
    docstring: Bird's time counter, accept |g|/g_max, impact parameter uniform,
    majorant `majorant_factor` x (sum of the two largest speeds); `scheme` must
    be None or "weighted", `w_max_init` is unused) or "reference" (the earlier
    loop: exponential waiting times, a running-maximum majorant started at
    w_max_init * sqrt(T_s); `scheme` "uniform" (its default: sigma_hat uniform,
    accept |g.sigma_hat|/w_max), "uniform-literal" or "weighted").

    Returns a dict: T_mean, T_err, a2 (mean of the per-realisation
    time-averaged estimator), a2_err, candidates, accepted (whole run, relaxation
    included), seconds, candidates_per_s, collisions_per_s, and for reference
    T_theory, a2_theory, collisions_per_particle (measured), acceptance,
    w_max_mean (final majorant / sqrt(T_s)), raises, threads, cpu_seconds
    (process CPU time of the run, all threads) and the rates per CPU second
    (robust when other work shares the cores); loop, scheme;
    majorant_violations (candidates with |g| > g_max: the careful loop's
    noise-made ones, or the reference loop's raises) and, careful loop,
    majorant_raises (times the top-two speeds raised g_max between outputs).
    """
    if dim not in (2, 3):
        raise ValueError("dim must be 2 or 3")
    if loop not in ("careful", "reference"):
        raise ValueError('loop must be "careful" or "reference"')
    schemes = {"uniform": 0, "weighted": 1, "uniform-literal": 2}
    if loop == "careful":
        if scheme not in (None, "weighted"):
            raise ValueError(
                f'the careful loop runs the engine\'s scheme ("weighted"); scheme {scheme!r} needs loop="reference"'
            )
        scheme = "weighted"
        if not majorant_factor >= 1.0:
            raise ValueError("majorant_factor must be >= 1")
    else:
        scheme = "uniform" if scheme is None else scheme
        if scheme not in schemes:
            raise ValueError(f"scheme must be one of {sorted(schemes)}")
    if particles < 2 or realisations < 1:
        raise ValueError("need particles >= 2 and realisations >= 1")
    N, M, d = int(particles), int(realisations), int(dim)
    Ts, a2s = theory_steady_state(alpha, d, xi)
    tau = 1.0 / collision_frequency(Ts, d)
    n_samples = max(1, int(round(n_collisions_per_particle / sample_every)))
    dt_sample = n_collisions_per_particle * tau / n_samples
    t_relax = relax_collisions_per_particle * tau
    if loop == "careful":
        kern = _careful_kernel(d)
        args = (float(alpha), float(xi) ** 2, Ts, t_relax, dt_sample, n_samples, float(majorant_factor), int(seed))
        if compile_first:
            kern(2, 8, args[0], args[1], args[2], 0.1 * tau, 0.1 * tau, 2, args[6], 0)
        t0, c0 = time.perf_counter(), time.process_time()
        res = kern(M, N, *args)
    else:
        w0 = w_max_init * math.sqrt(Ts)
        code = schemes[scheme]
        args = (float(alpha), float(xi) ** 2, Ts, w0, t_relax, dt_sample, n_samples, code, int(seed))
        if compile_first:
            _ensemble(2, 8, d, args[0], args[1], args[2], args[3], 0.1 * tau, 0.1 * tau, 2, code, 0)
        t0, c0 = time.perf_counter(), time.process_time()
        res = _ensemble(M, N, d, *args)
    seconds = time.perf_counter() - t0
    cpu_seconds = time.process_time() - c0
    Tr, a2r = res[:, 0], res[:, 1]
    cand, acc = float(res[:, 2].sum()), float(res[:, 3].sum())
    err = lambda x: float(x.std(ddof=1) / math.sqrt(M)) if M > 1 else float("nan")  # noqa: E731
    return dict(
        T_mean=float(Tr.mean()),
        T_err=err(Tr),
        a2=float(a2r.mean()),
        a2_err=err(a2r),
        candidates=cand,
        accepted=acc,
        seconds=seconds,
        candidates_per_s=cand / seconds,
        collisions_per_s=acc / seconds,
        T_theory=Ts,
        a2_theory=a2s,
        collisions_per_particle=2.0 * acc / (N * M),
        acceptance=acc / cand,
        w_max_mean=float(res[:, 4].mean() / math.sqrt(Ts)),
        raises=float(res[:, 5].sum()),
        threads=get_num_threads(),
        cpu_seconds=cpu_seconds,
        candidates_per_cpu_s=cand / cpu_seconds,
        collisions_per_cpu_s=acc / cpu_seconds,
        loop=loop,
        scheme=scheme,
        majorant_violations=float(res[:, 6].sum() if loop == "careful" else res[:, 5].sum()),
        majorant_raises=float(res[:, 5].sum()) if loop == "careful" else None,
        load_avg=os.getloadavg()[0],
    )


def _main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--alpha", type=float, default=0.3)
    p.add_argument("--dim", type=int, default=2)
    p.add_argument("--particles", type=int, default=1024)
    p.add_argument("--realisations", type=int, default=1000)
    p.add_argument("--xi", type=float, default=1.0)
    p.add_argument("--collisions", type=float, default=40.0, help="measured collisions per particle")
    p.add_argument("--relax", type=float, default=10.0, help="relaxation, collisions per particle")
    p.add_argument(
        "--loop",
        choices=["careful", "reference", "both"],
        default=None,
        help="careful (the default), reference (the earlier loop), or both in one invocation; "
        "with --scheme alone: reference",
    )
    p.add_argument(
        "--scheme",
        choices=["uniform", "weighted", "uniform-literal", "all"],
        default=None,
        help="the reference loop's scheme (default uniform; the careful loop runs the engine's, weighted)",
    )
    p.add_argument("--repeat", type=int, default=1, help="time every row this many times, interleaved")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--quick", action="store_true", help="N=256, M=32, 20+5 collisions per particle")
    a = p.parse_args(argv)
    if a.quick:
        a.particles, a.realisations, a.collisions, a.relax = 256, 32, 20.0, 5.0
    if a.loop is None:
        a.loop = "careful" if a.scheme is None else "reference"
    if a.loop == "careful" and a.scheme not in (None, "weighted"):
        p.error("the careful loop runs the engine's scheme (weighted); use --loop reference or both")
    scheme = a.scheme or "uniform"
    schemes = ["uniform", "uniform-literal", "weighted"] if scheme == "all" else [scheme]
    rows = [] if a.loop == "reference" else [("careful", None)]
    if a.loop != "careful":
        rows += [("reference", s) for s in schemes]

    print(
        f"numba peer: d={a.dim} alpha={a.alpha} N={a.particles} M={a.realisations} xi={a.xi} "
        f"relax={a.relax} + measure={a.collisions} coll/particle, float64, "
        f"{get_num_threads()} threads on {os.cpu_count()} CPUs"
    )
    hdr = (
        f"{'loop':>9} {'scheme':>15} {'seconds':>8} {'candidates/s':>13} {'collisions/s':>13} "
        f"{'cand/cpu-s':>11} {'coll/cpu-s':>11} {'accept':>6} {'viol':>5} "
        f"{'T/T_s-1':>16} {'a2':>18} {'a2_s(theory)':>12} {'load':>5}"
    )
    print(hdr)
    for _rep in range(max(1, a.repeat)):
        res = []
        for lp, s in rows:
            r = run_peer(
                a.alpha, a.dim, a.particles, a.realisations, a.xi, a.collisions, a.seed, a.relax, scheme=s, loop=lp
            )
            res.append(r)
            dT = f"{r['T_mean'] / r['T_theory'] - 1:+.5f}±{r['T_err'] / r['T_theory']:.5f}"
            da2 = f"{r['a2']:.5f}±{r['a2_err']:.5f}"
            print(
                f"{lp:>9} {r['scheme']:>15} {r['seconds']:8.2f} {r['candidates_per_s']:13.4g} "
                f"{r['collisions_per_s']:13.4g} {r['candidates_per_cpu_s']:11.4g} {r['collisions_per_cpu_s']:11.4g} "
                f"{r['acceptance']:6.3f} {r['majorant_violations']:5.0f} {dT:>16} {da2:>18} "
                f"{r['a2_theory']:12.5f} {r['load_avg']:5.2f}"
            )
        if len(res) > 1 and rows[0][0] == "careful":
            c = res[0]
            print(
                "   careful / reference, accepted collisions per s (wall, CPU): "
                + "; ".join(
                    f"{r['scheme']} {c['collisions_per_s'] / r['collisions_per_s']:.2f}, "
                    f"{c['collisions_per_cpu_s'] / r['collisions_per_cpu_s']:.2f}"
                    for r in res[1:]
                )
            )
    print("rates: whole run (relaxation included) after compilation; /s = wall clock, /cpu-s = process CPU time;")
    print("    load: os.getloadavg() 1-min after the row; viol: candidates with |g| > g_max")
    print("T: about the centre of mass, N-1 normalised; a2: per-realisation estimator (1.5), time-averaged,")
    print("    bias about -2/(dN) (NOTES.md); errors: standard errors over realisations")


if __name__ == "__main__":
    _main()
