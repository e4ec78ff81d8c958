"""The jitted parts: the candidate loop (`advance`) and the synchronisation (`synchronise`).

One loop iteration processes a block of up to K candidates of every active realisation's exact
one-pair-at-a-time Bird process (time counter; `_step`). The loop is written over the batch with
explicit masks rather than as a vmapped `while_loop`, whose batching rule would `select` the whole
(R, N, d) velocity array every iteration; only the touched rows are written.

Majorant: in a crossing stage (free cooling or heating to a temperature, with no synchronisation
inside) g_max follows the realisation's own tracked T, rescaled by sqrt(T / T_adapt) whenever sqrt(T)
has moved by 10% since the last adaptation (count `n_adapt`); the clock restarts at that candidate as
for a raise. Every synchronisation resets g_max to G_MAX0 sqrt(T) (the same in every realisation).

A candidate with |g| > g_max is detected, g_max is raised to
1.1 |g| *before* the candidate's acceptance test and time increment (accepted
with probability |g|/g_max, time advanced by 2/(N beta1 g_max) from then on):
nothing is clipped, and the count of such events is kept in `n_viol`. Not
exact: the candidate was placed in time by the old rate, so such a pair is
under-sampled by about g_old/(1.1 |g|); violations are rare (docs/dsmc.md).
"""

from __future__ import annotations

import functools

import equinox as eqx
import jax
import jax.numpy as jnp

from . import rng, thermostat
from .collisions import beta1, velocity_change
from .state import Config, Ensemble

__all__ = ["advance", "synchronise", "sharded", "trace_counts", "raise_fault", "EngineGuardError", "GUARD_MESSAGES"]

_WRAP_MESSAGE = (
    "a realisation's uint32 candidate counter wrapped past 2^32 (its random stream would repeat): "
    "run fewer candidates per realisation, e.g. shorter stages or more particles (dsmc/rng.py)"
)

_RAISE = 1.1
# The majorant at every synchronisation, in units of sqrt(T) (the internal T is 1 there): one value for
# every realisation, so the realisations of a group need the same number of candidates to reach an output
# (a group's loop runs until its slowest realisation is there) and the acceptance, on which the time
# counter's T_s depends at O(p/N) (docs/dsmc.md), is the same in every stage with outputs. Violations
# are then ~1e-6 per candidate (erfc-like tails of |g|; counted in `n_viol`).
G_MAX0 = 7.5
_ADAPT_BAND = 0.9  # crossing stages: g_max rescaled with sqrt(T) once sqrt(T) has moved by 10%


def n_words(d: int) -> int:
    """Random words per candidate: 2 (pair) + 2d (noise normals) + d - 1 (sigma_hat) + 1 (acceptance)."""
    return 2 + 3 * d


def block_words(key, counter, K: int, d: int):
    """(R, K, n_words) words of candidates counter, ..., counter + K - 1 (one stream for every K)."""
    c = counter.astype(jnp.uint32)[:, None] + jnp.arange(K, dtype=jnp.uint32)
    return rng.words(key[:, None, :], c, jnp.arange(n_words(d), dtype=jnp.uint32))


def _step(cfg: Config, state: Ensemble, alpha, xi2, rate, target, T_cross, n_stop):
    """One loop iteration: a block of up to K candidates (K = state.w.shape[1]) of each realisation's one-pair
    process.

    The block's K candidates are the next K of the realisation's stream (words made at the end of the
    previous iteration). Disjoint pairs commute, so the longest prefix in which no particle repeats is
    processed together; the prefix is also cut right after any candidate that changes the rule for the
    next ones (a majorant raise or adaptation, a kick, a crossing, a count stop) and before the first
    candidate past `target`. The counter then advances by the prefix length L: the sequence of
    candidates, their times and their outcomes are those of K = 1 (up to rounding: the tracked kinetic
    energy is summed over the block, so a T within rounding of a threshold could, rarely, flip an event).
    """
    R, N, d1 = state.vs.shape
    K = state.w.shape[1]
    d = d1 - 1
    dt = state.vs.dtype.type
    ar = jnp.arange(R)
    kk = jnp.arange(K)
    w = state.w  # (R, K, n_words)
    i = rng.mulhi(w[..., 0], N).astype(jnp.int32)
    j = rng.mulhi(w[..., 1], N - 1).astype(jnp.int32)
    j = j + (j >= i)
    ij = jnp.stack([i, j], axis=-1)  # (R, K, 2)

    # candidate k's time, as the one-pair clock has it: t_ref + (k_cand + k) dt(g_max)
    step = dt(2.0 / (N * beta1(d))) / state.g_max
    t_k = state.t_ref[:, None] + (state.k_cand[:, None] + kk).astype(dt) * step[:, None]  # (R, K)
    base = (~state.done)[:, None] & (t_k <= target[:, None])
    if K > 1:  # a particle already in an earlier pair of the block ends the prefix before it
        base = base & ~_cum_or(_repeats(i, j))

    rows = state.vs.at[ar[:, None, None], ij].get(mode="promise_in_bounds")  # (R, K, 2, d + 1)
    s_old = rows[..., d]
    # the pair's components as (R, K) lanes: every formula below is elementwise (fused loops)
    vi = [rows[..., 0, c] for c in range(d)]
    vj = [rows[..., 1, c] for c in range(d)]
    drag = cfg.thermostat == "drag"
    if drag:
        # friction + noise: each touched particle is brought from its last touch t_i (column d) to t_k by the
        # exact Ornstein-Uhlenbeck transition (docs/thermostats.md), lazily as the white noise is
        r2 = rate[:, None]
        lag_i, lag_j = (jnp.maximum(t_k - s_old[..., p], 0) for p in (0, 1))
        fi, fj = jnp.exp(-r2 * lag_i), jnp.exp(-r2 * lag_j)
        vi, vj = [x * fi for x in vi], [x * fj for x in vj]
        if cfg.noise:
            ai, aj = (jnp.sqrt(xi2[:, None] * (-jnp.expm1(-2 * r2 * lag)) / (2 * r2)) for lag in (lag_i, lag_j))
    elif cfg.noise:
        level = thermostat.level_at(_per_candidate(state), xi2[:, None], t_k, cfg.scheme)  # (R, K) or (R, 1)
        level = jnp.broadcast_to(level, (R, K))
        ai, aj = (jnp.sqrt(jnp.maximum(level - s_old[..., p], 0)) for p in (0, 1))
    if cfg.noise:
        # the normals on (R, K, d) arrays, as before the per-component step: their log and polynomials are
        # then evaluated by the same (vector) code whatever R and K, which keeps every realisation's bits
        # independent of the group size (on (R, K) lanes, R = K = 1 took a scalar path with other rounding)
        z0, z1 = rng.normal_pairs(w[..., 2 : 2 + d], w[..., 2 + d : 2 + 2 * d], dt)  # particle i's, j's
        vi = [x + ai * z0[..., c] for c, x in enumerate(vi)]
        vj = [x + aj * z1[..., c] for c, x in enumerate(vj)]

    g = [x - y for x, y in zip(vi, vj)]
    gn2 = sum(x * x for x in g)
    gn = jnp.sqrt(gn2)  # (R, K)
    viol = gn > state.g_max[:, None]
    g_max_k = jnp.where(viol, dt(_RAISE) * gn, state.g_max[:, None])
    o = 2 + 2 * d
    u_acc = rng.uniform(w[..., o + d - 1], dt)
    acc_raw = u_acc * g_max_k < gn  # before the prefix cut
    g_acc = g_max_k  # the acceptance's majorant (adaptations below change g_max_k for the next candidates only)
    dv, cos_t = velocity_change(g, gn, [rng.uniform(w[..., o + k], dt) for k in range(d - 1)], alpha)
    vi_new = [jnp.where(acc_raw, x - y, x) for x, y in zip(vi, dv)]
    vj_new = [jnp.where(acc_raw, x + y, x) for x, y in zip(vj, dv)]
    if drag:
        new_s = (t_k, t_k)  # the touch time
    else:
        new_s = (level, level) if cfg.noise else (s_old[..., 0], s_old[..., 1])
    if cfg.crossing:  # (R, K, 2, d) pairs before and after, for the tracked sums
        vij_old = rows[..., :d]
        new_pair = jnp.stack([jnp.stack(vi_new, axis=-1), jnp.stack(vj_new, axis=-1)], axis=-2)

    # Events after which the next candidate follows another rule: the block ends right after the first.
    event = viol
    n_acc_k = state.n_acc[:, None] + _cumsum(acc_raw.astype(jnp.int32))
    if cfg.noise and cfg.scheme == "kicks":
        since_k = state.since_kick[:, None] + _cumsum(acc_raw.astype(jnp.int32))
        kick = acc_raw & (since_k >= cfg.kick_every)
        event = event | kick
    if cfg.count_stop:
        # an output on the grid of collisions per particle: stop right after the accepted collision that
        # brings the stage's count to n_stop, at that collision's time (the sync brings the noise there)
        reached = acc_raw & (n_acc_k >= n_stop[:, None])
        event = event | reached
    if cfg.crossing and drag:
        # tracked as if every particle sat at t = 0: kin = sum |v_i|^2 e^{2 r t_i}, mom = sum v_i e^{r t_i},
        # sig_sum = sum (e^{2 r t_i} - 1); at t_k each decays by e^{-2 r t_k} (e^{-r t_k}) and owes the noise
        # variance xi^2 (1 - e^{-2 r (t_k - t_i)}) / (2 r) per component
        h_old, h_new = jnp.exp(rate[:, None, None] * s_old), jnp.exp(rate[:, None] * t_k)[..., None]  # (R, K, 2)
        kin_k = state.kin[:, None] + _cumsum(
            jnp.sum(new_pair**2 * (h_new**2)[..., None] - vij_old**2 * (h_old**2)[..., None], axis=(-1, -2))
        )
        mom_k = state.mom[:, None] + _cumsum(jnp.sum(new_pair * h_new[..., None] - vij_old * h_old[..., None], axis=-2))
        sig_k = state.sig_sum[:, None] + _cumsum(jnp.sum(h_new**2 - h_old**2, axis=-1))
        D = jnp.exp(-2 * rate[:, None] * t_k)  # (R, K)
        pending = xi2[:, None] * (N - D * (N + sig_k)) / (2 * rate[:, None]) if cfg.noise else dt(0)
        T_est = (D * kin_k - D * jnp.sum(mom_k * mom_k, axis=-1) / N + d * (1 - 1 / N) * pending) / (d * N)
    elif cfg.crossing:
        kin_k = state.kin[:, None] + _cumsum(jnp.sum(new_pair**2 - vij_old**2, axis=(-1, -2)))
        mom_k = state.mom[:, None] + _cumsum(jnp.sum(new_pair - vij_old, axis=-2))
        if cfg.noise:
            sig_k = state.sig_sum[:, None] + _cumsum(new_s[0] + new_s[1] - s_old[..., 0] - s_old[..., 1])
            if cfg.scheme == "kicks":  # a kick at k raises the level owed to every particle from then on
                lev_after = jnp.where(
                    kick,
                    state.sig_base[:, None] + xi2[:, None] * (t_k - state.t_base[:, None]),
                    state.sig_base[:, None],
                )
            else:
                lev_after = level
            pending = N * lev_after - sig_k
        else:
            pending = dt(0)
        T_est = (kin_k - jnp.sum(mom_k * mom_k, axis=-1) / N + d * (1 - 1 / N) * pending) / (d * N)
    if cfg.crossing:
        # Gaussian thermostat: the loop runs the co-moving velocities u = v e^{-gamma_G t} in the clock
        # s = (e^{gamma_G t} - 1)/gamma_G (free cooling); the physical T is T_u (1 + gamma_G s)^2
        T_phys = T_est * (1 + rate[:, None] * t_k) ** 2 if cfg.thermostat == "gaussian" else T_est
        crossed = (T_phys < T_cross[:, None]) if cfg.crossing < 0 else (T_phys > T_cross[:, None])
        event = event | crossed
        if cfg.adapt_majorant:
            # Majorant re-adapted to the realisation's own T (a crossing stage has no synchronisation to do
            # it): kept proportional to sqrt(T) within 10% in speed, so free cooling keeps its acceptance.
            Ta = state.T_adapt[:, None]
            adapt = (T_est < _ADAPT_BAND**2 * Ta) | (T_est > Ta / _ADAPT_BAND**2)
            g_max_k = jnp.where(adapt, g_max_k * jnp.sqrt(jnp.maximum(T_est, 0) / Ta), g_max_k)
            event = event | adapt
    schedule = cfg.thermostat == "gaussian" and not cfg.crossing
    if schedule:
        # Gaussian thermostat outside crossing stages: in a steady state the co-moving T_u falls as
        # (1 + gamma_G s)^-2 between synchronisations, so g_max follows that schedule (same 10% band and
        # bookkeeping as above) and the acceptance stays that of a steady state
        T_est = 1 / (1 + rate[:, None] * t_k) ** 2
        Ta = state.T_adapt[:, None]
        adapt = T_est < _ADAPT_BAND**2 * Ta
        g_max_k = jnp.where(adapt, g_max_k * jnp.sqrt(T_est / Ta), g_max_k)
        event = event | adapt
    adapting = (cfg.crossing and cfg.adapt_majorant) or schedule

    valid = base & ~_cum_or(event, exclusive=True)  # a prefix: (R, K)
    L = jnp.sum(valid, axis=1, dtype=jnp.int32)
    last = jnp.maximum(L - 1, 0)
    any_ = L > 0
    if K == 1:  # no gather needed: the block is the candidate
        at_last = lambda x: x[:, 0]  # noqa: E731
    else:
        at_last = lambda x: jnp.take_along_axis(x, last[:, None], axis=1)[:, 0]  # noqa: E731
    acc = valid & acc_raw

    # write the prefix's pairs back; the rest go out of bounds (distinct indices) and are dropped
    new_rows = jnp.stack(
        [jnp.stack(vi_new + [new_s[0]], axis=-1), jnp.stack(vj_new + [new_s[1]], axis=-1)], axis=-2
    )  # (R, K, 2, d + 1)
    if K == 1:  # one pair: write it back unchanged where the candidate is not taken (no bounds checks)
        new_rows = jnp.where(valid[..., None, None], new_rows, rows)
        vs = state.vs.at[ar[:, None, None], ij].set(new_rows, mode="promise_in_bounds", unique_indices=True)
    else:
        oob = N + 2 * kk[None, :, None] + jnp.arange(2)[None, None, :]
        idx = jnp.where(valid[..., None], ij, oob)
        vs = state.vs.at[ar[:, None, None], idx].set(new_rows, mode="drop", unique_indices=True)

    gsig2 = gn2 * (cos_t * cos_t)  # (g . sigma_hat)^2
    counter = state.counter + L.astype(jnp.uint32)
    changed = any_ & at_last(viol)
    if adapting:
        adapt_last = any_ & at_last(adapt)
        changed = changed | adapt_last
    g_max = jnp.where(changed, at_last(g_max_k), state.g_max)
    t_last = at_last(t_k)
    # Clock: t = t_ref + k dt(g_max), k counted in integers since the last sync or majorant change (a
    # float32 running sum t += dt drifts systematically: ~1e-3 relative after 3e5 candidates). A change
    # of the majorant at a candidate (time t_last) restarts the count there with the new step.
    t_ref = jnp.where(changed, t_last, state.t_ref)
    k_cand = jnp.where(changed, 1, state.k_cand + L)
    t_next = t_ref + k_cand.astype(dt) * (dt(2.0 / (N * beta1(d))) / g_max)
    changes = dict(
        vs=vs,
        w=block_words(state.key, counter, K, d),
        t=jnp.where(any_, t_next, state.t),
        t_ref=t_ref,
        k_cand=k_cand,
        g_max=g_max,
        counter=counter,
        n_acc=state.n_acc + jnp.sum(acc, axis=1, dtype=jnp.int32),
        n_cand=state.n_cand + L,
        n_viol=state.n_viol + jnp.sum(valid & viol, axis=1, dtype=jnp.int32),
        gs2=state.gs2 + jnp.sum(jnp.where(acc, gsig2, dt(0)), axis=1),
        # the expected gs2 of the same candidates given their pairs, / <cos^2 theta>: accepted with p = |g|/g_max
        gq=state.gq + jnp.sum(jnp.where(valid, gn2 * gn / g_acc, dt(0)), axis=1),
    )
    done, t_stop = state.done, state.t_stop
    if cfg.noise and cfg.scheme == "kicks":
        kick_last = any_ & at_last(kick)
        changes["sig_base"] = jnp.where(kick_last, state.sig_base + xi2 * (t_last - state.t_base), state.sig_base)
        changes["t_base"] = jnp.where(kick_last, t_last, state.t_base)
        changes["since_kick"] = jnp.where(kick_last, 0, state.since_kick + jnp.sum(acc, axis=1, dtype=jnp.int32))
    if cfg.crossing:
        changes["kin"] = jnp.where(any_, at_last(kin_k), state.kin)
        changes["mom"] = jnp.where(
            any_[:, None], jnp.take_along_axis(mom_k, last[:, None, None], axis=1)[:, 0], state.mom
        )
        if cfg.noise or drag:
            changes["sig_sum"] = jnp.where(any_, at_last(sig_k), state.sig_sum)
        cr = any_ & at_last(crossed)
        done, t_stop = done | cr, jnp.where(cr, t_last, t_stop)
    if adapting:
        changes["T_adapt"] = jnp.where(adapt_last, at_last(T_est), state.T_adapt)
        changes["n_adapt"] = state.n_adapt + adapt_last
    if cfg.count_stop:
        rc = any_ & at_last(reached)
        done, t_stop = done | rc, jnp.where(rc, t_last, t_stop)
    changes.update(done=done, t_stop=t_stop)
    return eqx_replace(state, **changes)


# Prefix operations along the block axis (axis 1, length K), written column by column: K elementwise
# steps on (R,) columns that XLA:CPU fuses into one loop, where `cumsum` (a reduce-window), shifted pads,
# or a (R, K, K) comparison reduced over two axes were separate, poorly vectorised kernels (~30% of a
# K = 8 step).
def _columns(x):
    return [x[:, k] for k in range(x.shape[1])]


def _cumsum(x):
    """Inclusive prefix sum along axis 1."""
    out = _columns(x)
    for k in range(1, len(out)):
        out[k] = out[k - 1] + out[k]
    return jnp.stack(out, axis=1)


def _cum_or(x, exclusive: bool = False):
    """Inclusive (or exclusive: entries before k only) prefix OR of a boolean (R, K) along axis 1."""
    cols = _columns(x)
    out, run = [], jnp.zeros_like(cols[0])
    for c in cols:
        if exclusive:
            out.append(run)
        run = run | c
        if not exclusive:
            out.append(run)
    return jnp.stack(out, axis=1)


_COLUMNS_UP_TO = 16  # the column form unrolls K (K - 1) / 2 comparisons: its compile time grows as K^2


def _repeats(i, j):
    """(R, K) bool: pair k shares a particle with an earlier pair m < k of its block (i, j: (R, K) indices)."""
    K = i.shape[1]
    if K > _COLUMNS_UP_TO:  # one (R, K, K) comparison (compiles in ~1 s at any K; slower to run per candidate)
        ij = jnp.stack([i, j], axis=-1)
        same = (ij[:, :, None, :, None] == ij[:, None, :, None, :]).any(axis=(-1, -2))
        kk = jnp.arange(K)
        return jnp.any(same & (kk[None, :] < kk[:, None]), axis=-1)
    ic, jc = _columns(i), _columns(j)
    out = [jnp.zeros(i.shape[:1], bool)]
    for k in range(1, len(ic)):
        hit = out[0]
        for m in range(k):
            hit = hit | (ic[k] == ic[m]) | (ic[k] == jc[m]) | (jc[k] == ic[m]) | (jc[k] == jc[m])
        out.append(hit)
    return jnp.stack(out, axis=1)


def _per_candidate(state):
    """The state's per-realisation noise bookkeeping broadcast over the block axis (for `level_at`)."""
    return eqx_replace(state, sig_base=state.sig_base[:, None], t_base=state.t_base[:, None])


def eqx_replace(state, **changes):
    import equinox as eqx

    names = list(changes)
    return eqx.tree_at(lambda s: [getattr(s, n) for n in names], state, [changes[n] for n in names])


def _advance_group(state: Ensemble, alpha, xi2, rate, target, T_cross, n_stop, max_iter, cfg: Config):
    def active_any(s):
        return jnp.any((~s.done) & (s.t <= target))

    def cond(carry):
        s, it = carry
        return (it < max_iter) & active_any(s)

    def body(carry):
        s, it = carry
        return _step(cfg, s, alpha, xi2, rate, target, T_cross, n_stop), it + 1

    state, it = jax.lax.while_loop(cond, body, (state, jnp.asarray(0, jnp.int32)))
    return state, it, active_any(state)


def trace_counts() -> dict:
    """How many times the candidate loop and the synchronisation have been traced (compiled) in this process."""
    return {"advance": eqx.debug.get_num_traces(_advance), "synchronise": eqx.debug.get_num_traces(_synchronise)}


_LAG_LIMIT = 60.0  # 2 gamma t below this: e^{2 gamma t} of the drag bookkeeping stays finite in float32
_LAG_MESSAGE = (
    "a stage with drag that ends at a temperature crossing ran past 2 gamma t = 60 without crossing (the "
    "crossing bookkeeping would overflow): the crossing is probably unreachable; check the target temperature"
)


_GROW_LIMIT = 5e11  # gamma_G s below this: the co-moving velocities (factor 1/(1 + gamma_G s)) stay normal
_GROW_MESSAGE = (
    "a stage under the Gaussian thermostat ran past gamma_G t = 27 without a synchronisation (its co-moving "
    "velocities would underflow): a crossing or collision count that is not reached; check the target"
)


# A guard's message by its bit in the `fault` word that `advance` and `synchronise` return (0: none). A flag
# read by the host rather than `eqx.error_if`, whose host callback keeps JAX from storing the compiled program
# in its persistent cache (granular_jax.compile_cache); `raise_fault` raises the message (the Runner calls it).
GUARD_MESSAGES = {1: _WRAP_MESSAGE, 2: _LAG_MESSAGE, 4: _GROW_MESSAGE}


class EngineGuardError(ValueError):
    """A guard inside the jitted loop fired (counter wrap, drag or Gaussian-thermostat range): one line."""


def raise_fault(fault):
    """Raise the first guard set in a `fault` word of `advance` or `synchronise` (one per device when sharded)
    as an `EngineGuardError` with its one-line message; nothing when every word is 0."""
    import numpy as np

    word = int(np.bitwise_or.reduce(np.asarray(fault, np.int32).reshape(-1)))
    for bit, message in GUARD_MESSAGES.items():
        if word & bit:
            raise EngineGuardError(message)


def _fault_lag(state, rate, cfg):
    """Drag crossing stages track e^{2 gamma t_i} (engine._step), the Gaussian thermostat's co-moving
    velocities fall as 1/(1 + gamma_G s): bit 2 / 4 before either leaves float32's range."""
    if cfg.thermostat == "drag" and cfg.crossing:
        return jnp.where(jnp.any((~state.done) & (2 * rate * state.t > _LAG_LIMIT)), 2, 0).astype(jnp.int32)
    if cfg.thermostat == "gaussian":
        return jnp.where(jnp.any((~state.done) & (rate * state.t > _GROW_LIMIT)), 4, 0).astype(jnp.int32)
    return jnp.zeros((), jnp.int32)


def _fault_counter(state, before):
    """Bit 1 if the uint32 counter wrapped since `before` (a call draws far fewer than 2^32 candidates)."""
    return jnp.where(jnp.any(state.counter < before), 1, 0).astype(jnp.int32)


@eqx.debug.assert_max_traces(max_traces=None)  # counts traces only: trace_counts()
def _advance(state: Ensemble, alpha, xi2, rate, target, T_cross, n_stop, max_iter, cfg: Config, groups: int = 1):
    """The candidate loop over `groups` consecutive blocks of realisations, one block after the other.

    Each block runs its own loop to completion (or `max_iter`), so its state stays in the core's cache
    while it is stepped (a loop over all realisations at once streams the whole ensemble from memory
    every iteration). Realisations never interact, so the blocking changes no trajectory.
    Returns (state, iterations per group (groups,), any realisation still active, fault (GUARD_MESSAGES)).
    """
    dt = state.vs.dtype
    alpha = jnp.asarray(alpha, dt)
    counter0 = state.counter
    if groups == 1:
        state, it, more = _advance_group(state, alpha, xi2, rate, target, T_cross, n_stop, max_iter, cfg)
        return state, it[None], more, _fault_counter(state, counter0) | _fault_lag(state, rate, cfg)

    def split(x):
        return x.reshape((groups, x.shape[0] // groups) + x.shape[1:])

    def one(args):
        st, x, rt, tg, tc, ns = args
        return _advance_group(st, alpha, x, rt, tg, tc, ns, max_iter, cfg)

    per = (state, xi2, rate, target, T_cross, n_stop)
    state, it, more = jax.lax.map(one, jax.tree_util.tree_map(split, per))
    state = jax.tree_util.tree_map(lambda x: x.reshape((-1,) + x.shape[2:]), state)
    return state, it, jnp.any(more), _fault_counter(state, counter0) | _fault_lag(state, rate, cfg)


@functools.partial(jax.jit, static_argnames=("cfg", "groups"))
def advance(state: Ensemble, alpha, xi2, rate, target, T_cross, n_stop, max_iter, *, cfg: Config, groups: int = 1):
    """Run candidates until every realisation is past `target` (or crossed, or, with `cfg.count_stop`, has
    `n_stop` (R,) accepted collisions since the stage start), or `max_iter` iterations (per group of
    realisations: `groups` blocks of R / groups realisations, stepped one block after the other).

    A pause at `max_iter` leaves the state exactly as if the loop had gone on:
    chunking never changes a trajectory. Returns (state, iterations per group (groups,), more, fault), `fault`
    an int32 word of the guards that fired (GUARD_MESSAGES; 0: none), which the caller must check
    (`raise_fault(fault)`): the function itself raises nothing.
    """
    return _advance(state, alpha, xi2, rate, target, T_cross, n_stop, max_iter, cfg, groups)


@functools.partial(jax.jit, static_argnames=("cfg",))
def synchronise(state: Ensemble, xi2, rate, t_sync, extra_var, *, cfg: Config):
    """Synchronise every realisation at internal `t_sync`: see `_synchronise` (its `fault` word, like
    `advance`'s, is the caller's to check: `raise_fault`)."""
    return _synchronise(state, xi2, rate, t_sync, extra_var, cfg)


@eqx.debug.assert_max_traces(max_traces=None)  # counts traces only: trace_counts()
def _synchronise(state: Ensemble, xi2, rate, t_sync, extra_var, cfg: Config):
    """Bring every particle to internal time `t_sync` (R,), remove the centre-of-mass velocity,
    and renormalise so that the internal temperature is 1; the clock restarts at t_sync = 0.

    `extra_var` (R,) adds an instantaneous Gaussian kick (internal variance per component).
    Returns (state, lam, T_int, a2, a3, fault) with lam the velocity factor applied
    (physical scale must be divided by lam) and T_int, a2, a3 measured before renormalising.
    """
    counter0 = state.counter
    R, N, d1 = state.vs.shape
    if cfg.thermostat == "drag":  # every particle brought from its last touch to t_sync (Ornstein-Uhlenbeck)
        x2 = xi2 if cfg.noise else jnp.zeros_like(xi2)
        rows = (state.vs, t_sync, x2, rate, extra_var, state.key, state.counter)
    else:
        if cfg.noise:
            # "kicks": the noise owed since the last kick is applied here, at this stage's xi (the drive may
            # change after the sync), and the kick clock restarts at t_sync (t_base = 0 below).
            level = thermostat.level_owed(state, xi2, t_sync) + extra_var
        else:
            level = state.sig_base + extra_var
        rows = (state.vs, level, state.key, state.counter)
    f = functools.partial(_sync_rows, drag=cfg.thermostat == "drag")
    # CPU: in blocks of one shape (bit-identity whatever R); elsewhere (a GPU runs every realisation in one
    # group) all rows at once: a loop of R / B sequential trips would cost a device step each
    vs, T_int, a2, a3, lam, kin, mom = jax.lax.platform_dependent(
        *rows, cpu=lambda *x: _in_blocks(f, x, _sync_rows_per_block(N)), default=f
    )
    z = jnp.zeros((R,), T_int.dtype)
    t_new = (state.t - t_sync) / lam
    extra = {"since_kick": jnp.zeros((R,), jnp.int32)} if cfg.scheme == "kicks" else {}
    state = eqx_replace(
        state,
        vs=vs,
        sig_base=z,
        t_base=z,  # both schemes: nothing is owed after the sync (kicks: also when the noise is off)
        t=t_new,
        t_ref=t_new,
        k_cand=jnp.zeros((R,), jnp.int32),
        # The majorant restarts at G_MAX0 sqrt(T) (internal T = 1 after renormalising): raises and crossing
        # adaptations last until the next synchronisation only. Scaling the old g_max with the velocities
        # instead would leave it 2x too small after a Gaussian kick to 4 T (every candidate a violation).
        g_max=jnp.full((R,), G_MAX0, T_int.dtype),
        counter=state.counter + 1,
        w=block_words(state.key, state.counter + 1, state.w.shape[1], d1 - 1),
        gs2=z,
        gq=z,
        kin=kin,
        mom=mom,
        sig_sum=z,
        t_stop=z,
        T_adapt=jnp.ones((R,), T_int.dtype),  # the internal T after renormalising
        **extra,
    )
    return state, lam, T_int, a2, a3, _fault_counter(state, counter0)


_SYNC_PARTICLES = 2**14  # particles per block of the synchronisation (below), in blocks of at least 16 rows


def _sync_rows_per_block(N: int) -> int:
    """Realisations per block of the CPU synchronisation: 16, more at small N (~2^14 particles per block, so
    the loop's trips stay few: 512 trips of 16 x 16 particles cost more than the moments). A function of N
    alone, so a realisation's block has the same shape whatever R."""
    return max(16, _SYNC_PARTICLES // int(N))


def _in_blocks(f, rows, B: int):
    """f applied to blocks of B realisations (rows: arrays with leading axis R), results stacked.

    Every block has the same shape, whatever R, and runs as the body of one loop: XLA:CPU compiles the
    moments' reductions to shape-dependent code (at small N it vectorised them across realisations for
    some R and not others), so a realisation's bits would depend on R. R not a multiple of the block: the
    last block overlaps the one before (its rows are computed twice, identically); R below it: padded
    with copies of the last realisation. At least two trips, so the loop is never inlined.
    """
    R = rows[0].shape[0]
    if R < B:
        rows = tuple(jnp.concatenate([x, jnp.repeat(x[-1:], B - R, axis=0)]) for x in rows)
    Rb = max(R, B)
    nb = max(2, -(-Rb // B))
    shapes = jax.eval_shape(f, *(jax.ShapeDtypeStruct((B,) + x.shape[1:], x.dtype) for x in rows))
    out0 = tuple(jnp.zeros((Rb,) + o.shape[1:], o.dtype) for o in shapes)

    def body(k, out):
        start = jnp.minimum(k * B, Rb - B)
        blk = f(*(jax.lax.dynamic_slice_in_dim(x, start, B) for x in rows))
        return tuple(jax.lax.dynamic_update_slice_in_dim(o, b, start, 0) for o, b in zip(out, blk))

    out = jax.lax.fori_loop(0, nb, body, out0)
    return tuple(o[:R] for o in out) if R < B else out


def _sync_rows(vs, *args, drag: bool):
    """One block's synchronisation: every particle's owed noise applied (drag: its Ornstein-Uhlenbeck
    transition), the centre-of-mass velocity removed, the moments taken and the velocities renormalised
    to internal T = 1. Returns (vs, T_int, a2, a3, lam, kin, mom)."""
    B, N, d1 = vs.shape
    d = d1 - 1
    if drag:
        t_sync, x2, rate, extra_var, key, counter = args
        v = thermostat.flush_drag(vs[..., :d], vs[..., d], t_sync, x2, rate, extra_var, key, counter)
    else:
        level, key, counter = args
        owed = jnp.any(level[:, None] > vs[..., d])
        # no noise owed anywhere in the block (free cooling): no normals to draw (v + 0 z is v)
        v = jax.lax.cond(
            owed, lambda: thermostat.flush(vs[..., :d], vs[..., d], level, key, counter), lambda: vs[..., :d]
        )
    # Moments one velocity component at a time: reductions along the minor axis of (B, N) arrays, which
    # XLA:CPU vectorises (over (B, N, d) with d minor they cost ~3x as much)
    comps = [v[..., k] for k in range(d)]
    comps = [c - jnp.mean(c, axis=1, keepdims=True) for c in comps]  # centre-of-mass velocity removed
    c2 = sum(c * c for c in comps)  # (B, N)
    m2 = jnp.mean(c2, axis=1)
    m4 = jnp.mean(c2 * c2, axis=1)
    m6 = jnp.mean(c2 * c2 * c2, axis=1)
    T_int = m2 / d
    a2 = (d / (d + 2)) * m4 / (m2 * m2) - 1
    # a3 from <c^6>/<c^6>_M = 1 + 3 a2 - a3 (observables.py, Eq. a3-def), <|v|^6>_M = d(d+2)(d+4) T^3
    a3 = 1 + 3 * a2 - (d * d / ((d + 2) * (d + 4))) * m6 / (m2 * m2 * m2)
    lam = 1 / jnp.sqrt(T_int)
    comps = [c * lam[:, None] for c in comps]
    vs = jnp.stack(comps + [jnp.zeros((B, N), v.dtype)], axis=-1)
    kin = jnp.sum(c2, axis=1) * (lam * lam)
    mom = jnp.stack([jnp.sum(c, axis=1) for c in comps], axis=-1)
    return vs, T_int, a2, a3, lam, kin, mom


@functools.lru_cache(maxsize=None)
def sharded(mesh, axis: str = "r"):
    """`advance` and `synchronise` with the realisation axis split over `mesh`'s axis `axis` (shard_map).

    Every array of the state, and every per-realisation argument, is split along its axis 0; each
    device runs its own candidate loop on its block of realisations (no communication inside the
    loop). A realisation's trajectory depends only on (seed, r), never on how many realisations run
    beside it, so the results are bit-identical to one device. The sharded `advance` returns the
    iteration counts per group (shape (devices * groups,), `groups` per device) and the `more` flag and the
    `fault` word per device (shape (devices,)); the sharded `synchronise` its `fault` word per device.
    """
    from jax.sharding import PartitionSpec as P

    r, s = P(axis), P()

    def adv(state, alpha, xi2, rate, target, T_cross, n_stop, max_iter, *, cfg, groups=1):
        def local(st, a, x, rt, tg, tc, ns, mi):
            st, it, more, fault = _advance(st, a, x, rt, tg, tc, ns, mi, cfg, groups)
            return st, it, more[None], fault[None]

        f = jax.shard_map(local, mesh=mesh, in_specs=(r, s, r, r, r, r, r, s), out_specs=(r, r, r, r), check_vma=False)
        return f(state, alpha, xi2, rate, target, T_cross, n_stop, max_iter)

    def syn(state, xi2, rate, t_sync, extra_var, *, cfg):
        def local(st, x, rt, ts, ev):
            *out, fault = _synchronise(st, x, rt, ts, ev, cfg)
            return *out, fault[None]

        f = jax.shard_map(local, mesh=mesh, in_specs=(r, r, r, r, r), out_specs=(r,) * 6, check_vma=False)
        return f(state, xi2, rate, t_sync, extra_var)

    return (jax.jit(adv, static_argnames=("cfg", "groups")), jax.jit(syn, static_argnames=("cfg",)))
