"""The jitted parts: the candidate loop (`advance`) and the synchronisation (`synchronise`).

One loop iteration processes one candidate pair in every active realisation
(exact one-pair-at-a-time Bird process per realisation, time counter). The
loop is written over the batch with an explicit `active` mask rather than as a
vmapped `while_loop`, whose batching rule would `select` the whole (R, N, d)
velocity array every iteration; only the two touched rows are written.

Majorant: a candidate with |g| > g_max is detected, g_max is raised to
1.1 |g| *before* the candidate's acceptance test and time increment (accepted
with probability |g|/g_max, time advanced by 2/(N beta1 g_max) from then on):
nothing is clipped, and the count of such events is kept in `n_viol`. Not
exact: the candidate was placed in time by the old rate, so such a pair is
under-sampled by about g_old/(1.1 |g|); violations are rare (docs/dsmc.md).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp

from . import rng, thermostat
from .collisions import beta1, collide, energy_loss, impact_direction
from .state import Config, Ensemble

__all__ = ["advance", "synchronise", "sharded", "TRACE_COUNT"]

# Incremented each time `advance` is traced: the compile-count test reads it.
TRACE_COUNT = {"advance": 0, "synchronise": 0}

_RAISE = 1.1


def n_words(d: int) -> int:
    """Random words per candidate: 2 (pair) + 2d (noise normals) + d - 1 (sigma_hat) + 1 (acceptance)."""
    return 2 + 3 * d


def _step(cfg: Config, state: Ensemble, alpha, xi2, target, T_cross, n_stop):
    R, N, d1 = state.vs.shape
    d = d1 - 1
    dt = state.vs.dtype.type
    ar = jnp.arange(R)
    active = (~state.done) & (state.t <= target)

    # This candidate's random words were made at the end of the previous iteration and carried:
    # computed here, XLA would duplicate the hash into every fusion that reads a word.
    w = state.w
    i = rng.mulhi(w[:, 0], N).astype(jnp.int32)
    j = rng.mulhi(w[:, 1], N - 1).astype(jnp.int32)
    j = j + (j >= i)
    ij = jnp.stack([i, j], axis=1)  # (R, 2)
    # one gather of velocity and noise level together (same cache line)
    rows = state.vs.at[ar[:, None], ij].get(mode="promise_in_bounds", unique_indices=True)  # (R, 2, d + 1)
    vij_old = rows[..., :d]
    s_old = rows[..., d]
    vij = vij_old

    if cfg.noise:
        level = thermostat.level_at(state, xi2, state.t, cfg.scheme)
        amp = jnp.sqrt(jnp.maximum(level[:, None] - s_old, 0))
        z0, z1 = rng.normal_pairs(w[:, 2 : 2 + d], w[:, 2 + d : 2 + 2 * d], dt)  # (R, d) each
        vij = vij + amp[..., None] * jnp.stack([z0, z1], axis=1)

    vi, vj = vij[:, 0], vij[:, 1]
    g = vi - vj
    gn = jnp.sqrt(jnp.sum(g * g, axis=-1))
    viol = gn > state.g_max
    g_max = jnp.where(viol, dt(_RAISE) * gn, state.g_max)
    safe = jnp.where(gn > 0, gn, dt(1))
    ghat = g / safe[:, None]
    o = 2 + 2 * d
    u_sig = rng.uniform(w[:, o : o + d - 1], dt)  # (R, d - 1)
    sig_hat, cos_t = jax.vmap(impact_direction)(ghat, u_sig)
    u_acc = rng.uniform(w[:, o + d - 1], dt)
    acc = active & (u_acc * g_max < gn)
    vi_new, vj_new = jax.vmap(collide, in_axes=(0, 0, 0, None))(vi, vj, sig_hat, alpha)
    vi_new = jnp.where(acc[:, None], vi_new, vi)
    vj_new = jnp.where(acc[:, None], vj_new, vj)
    new_pair = jnp.stack([vi_new, vj_new], axis=1)
    new_pair = jnp.where(active[:, None, None], new_pair, vij_old)
    if cfg.noise:
        new_s = jnp.where(active[:, None], jnp.broadcast_to(level[:, None], (R, 2)), s_old)
    else:
        new_s = s_old
    new_rows = jnp.concatenate([new_pair, new_s[..., None]], axis=-1)
    vs = state.vs.at[ar[:, None], ij].set(new_rows, unique_indices=True, mode="promise_in_bounds")

    changes = {}
    gsig = gn * cos_t
    t_c = state.t
    n_acc = state.n_acc + acc
    counter = state.counter + active.astype(jnp.uint32)
    # Clock: t = t_ref + k dt(g_max), k counted in integers since the last sync or majorant change (a
    # float32 running sum t += dt drifts systematically: ~1e-3 relative after 3e5 candidates).
    raised = active & viol
    t_ref = jnp.where(raised, t_c, state.t_ref)
    k_cand = jnp.where(active, jnp.where(raised, 1, state.k_cand + 1), state.k_cand)
    t_next = t_ref + k_cand.astype(dt) * (dt(2.0 / (N * beta1(d))) / g_max)
    changes.update(
        vs=vs,
        w=rng.words(state.key, counter, jnp.arange(n_words(d), dtype=jnp.uint32)),
        t=jnp.where(active, t_next, state.t),
        t_ref=t_ref,
        k_cand=k_cand,
        g_max=jnp.where(active, g_max, state.g_max),
        counter=counter,
        n_acc=n_acc,
        n_cand=state.n_cand + active,
        n_viol=state.n_viol + (active & viol),
        gs2=state.gs2 + jnp.where(acc, gsig * gsig, dt(0)),
    )

    if cfg.noise and cfg.scheme == "kicks":
        since = state.since_kick + acc
        kick = acc & (since >= cfg.kick_every)
        changes["sig_base"] = jnp.where(kick, state.sig_base + xi2 * (t_c - state.t_base), state.sig_base)
        changes["t_base"] = jnp.where(kick, t_c, state.t_base)
        changes["since_kick"] = jnp.where(kick, 0, since)

    if cfg.crossing:
        dkin = jnp.sum(new_pair**2 - vij_old**2, axis=(1, 2))
        kin = state.kin + dkin
        mom = state.mom + jnp.sum(new_pair - vij_old, axis=1)
        changes["kin"] = kin
        changes["mom"] = mom
        if cfg.noise:
            sig_sum = state.sig_sum + jnp.sum(new_s - s_old, axis=1)
            changes["sig_sum"] = sig_sum
            lev_after = thermostat.level_at(
                eqx_replace(state, **{k: changes[k] for k in ("sig_base", "t_base") if k in changes}), xi2, t_c, cfg.scheme
            )
            pending = N * lev_after - sig_sum
        else:
            pending = dt(0)
        T_est = (kin - jnp.sum(mom * mom, axis=-1) / N + d * (1 - 1 / N) * pending) / (d * N)
        crossed = active & ((T_est < T_cross) if cfg.crossing < 0 else (T_est > T_cross))
        changes["done"] = state.done | crossed
        changes["t_stop"] = jnp.where(crossed, t_c, state.t_stop)

    if cfg.count_stop:
        # an output on the grid of collisions per particle: stop right after the accepted collision that
        # brings the stage's count to n_stop, at that collision's time (the sync brings the noise there)
        reached = acc & (n_acc >= n_stop)
        changes["done"] = changes.get("done", state.done) | reached
        changes["t_stop"] = jnp.where(reached, t_c, changes.get("t_stop", state.t_stop))

    return eqx_replace(state, **changes)


def eqx_replace(state, **changes):
    import equinox as eqx

    names = list(changes)
    return eqx.tree_at(lambda s: [getattr(s, n) for n in names], state, [changes[n] for n in names])


def _advance(state: Ensemble, alpha, xi2, target, T_cross, n_stop, max_iter, cfg: Config):
    TRACE_COUNT["advance"] += 1
    dt = state.vs.dtype
    alpha = jnp.asarray(alpha, dt)

    def active_any(s):
        return jnp.any((~s.done) & (s.t <= target))

    def cond(carry):
        s, it = carry
        return (it < max_iter) & active_any(s)

    def body(carry):
        s, it = carry
        return _step(cfg, s, alpha, xi2, target, T_cross, n_stop), it + 1

    state, it = jax.lax.while_loop(cond, body, (state, jnp.asarray(0, jnp.int32)))
    return state, it, active_any(state)


@functools.partial(jax.jit, static_argnames=("cfg",))
def advance(state: Ensemble, alpha, xi2, target, T_cross, n_stop, max_iter, *, cfg: Config):
    """Run candidates until every realisation is past `target` (or crossed, or, with `cfg.count_stop`, has
    `n_stop` (R,) accepted collisions since the stage start), or `max_iter` iterations.

    A pause at `max_iter` leaves the state exactly as if the loop had gone on:
    chunking never changes a trajectory.
    """
    return _advance(state, alpha, xi2, target, T_cross, n_stop, max_iter, cfg)


@functools.partial(jax.jit, static_argnames=("cfg",))
def synchronise(state: Ensemble, xi2, t_sync, extra_var, *, cfg: Config):
    """Synchronise every realisation at internal `t_sync`: see `_synchronise`."""
    return _synchronise(state, xi2, t_sync, extra_var, cfg)


def _synchronise(state: Ensemble, xi2, t_sync, extra_var, cfg: Config):
    """Bring every particle to internal time `t_sync` (R,), remove the centre-of-mass velocity,
    and renormalise so that the internal temperature is 1; the clock restarts at t_sync = 0.

    `extra_var` (R,) adds an instantaneous Gaussian kick (internal variance per component).
    Returns (state, lam, T_int, m4_ratio) with lam the velocity factor applied
    (physical scale must be divided by lam) and T_int, a2 measured before renormalising.
    """
    TRACE_COUNT["synchronise"] += 1
    R, N, d1 = state.vs.shape
    d = d1 - 1
    if cfg.noise:
        # "kicks": the noise owed since the last kick is applied here, at this stage's xi (the drive may
        # change after the sync), and the kick clock restarts at t_sync (t_base = 0 below).
        level = thermostat.level_owed(state, xi2, t_sync) + extra_var
    else:
        level = state.sig_base + extra_var
    v = thermostat.flush(state.vs[..., :d], state.vs[..., d], level, state.key, state.counter)
    v = v - jnp.mean(v, axis=1, keepdims=True)
    c2 = jnp.sum(v * v, axis=-1)  # (R, N)
    m2 = jnp.mean(c2, axis=1)
    m4 = jnp.mean(c2 * c2, axis=1)
    T_int = m2 / d
    a2 = (d / (d + 2)) * m4 / (m2 * m2) - 1
    lam = 1 / jnp.sqrt(T_int)
    v = v * lam[:, None, None]
    z = jnp.zeros((R,), v.dtype)
    t_new = (state.t - t_sync) / lam
    extra = {"since_kick": jnp.zeros((R,), jnp.int32)} if cfg.scheme == "kicks" else {}
    state = eqx_replace(
        state,
        vs=jnp.concatenate([v, jnp.zeros((R, N, 1), v.dtype)], axis=-1),
        sig_base=z,
        t_base=z,  # both schemes: nothing is owed after the sync (kicks: also when the noise is off)
        t=t_new,
        t_ref=t_new,
        k_cand=jnp.zeros((R,), jnp.int32),
        # The internal temperature is 1 before (at the last sync) and after renormalising, so the
        # majorant keeps its value relative to sqrt(T). Scaling it with the velocities would leave it
        # 2x too small after a Gaussian kick to 4 T (and every candidate a violation).
        g_max=state.g_max,
        counter=state.counter + 1,
        w=rng.words(state.key, state.counter + 1, jnp.arange(n_words(d), dtype=jnp.uint32)),
        gs2=z,
        kin=jnp.sum(v * v, axis=(1, 2)),
        mom=jnp.sum(v, axis=1),
        sig_sum=z,
        t_stop=z,
        **extra,
    )
    return state, lam, T_int, a2


@functools.lru_cache(maxsize=None)
def sharded(mesh, axis: str = "r"):
    """`advance` and `synchronise` with the realisation axis split over `mesh`'s axis `axis` (shard_map).

    Every array of the state, and every per-realisation argument, is split along its axis 0; each
    device runs its own candidate loop on its block of realisations (no communication inside the
    loop). A realisation's trajectory depends only on (seed, r), never on how many realisations run
    beside it, so the results are bit-identical to one device. The sharded `advance` returns the
    iteration count and the `more` flag per device (shape (devices,)).
    """
    from jax.sharding import PartitionSpec as P

    r, s = P(axis), P()

    def adv(state, alpha, xi2, target, T_cross, n_stop, max_iter, *, cfg):
        def local(st, a, x, tg, tc, ns, mi):
            st, it, more = _advance(st, a, x, tg, tc, ns, mi, cfg)
            return st, it[None], more[None]

        f = jax.shard_map(local, mesh=mesh, in_specs=(r, s, r, r, r, r, s), out_specs=(r, r, r), check_vma=False)
        return f(state, alpha, xi2, target, T_cross, n_stop, max_iter)

    def syn(state, xi2, t_sync, extra_var, *, cfg):
        f = jax.shard_map(lambda st, x, ts, ev: _synchronise(st, x, ts, ev, cfg), mesh=mesh,
                          in_specs=(r, r, r, r), out_specs=(r, r, r, r), check_vma=False)
        return f(state, xi2, t_sync, extra_var)

    return (jax.jit(adv, static_argnames=("cfg",)), jax.jit(syn, static_argnames=("cfg",)))
