"""DSMC collision kernel, majorant, random streams and input checks (fast)."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from granular_jax.dsmc import collisions, rng
from granular_jax.dsmc.validate import check_settings


@pytest.mark.parametrize("d", [2, 3])
def test_one_collision_conserves_momentum_and_removes_the_energy(d):
    # float64 kernel arithmetic, requested as a user's own float64 JAX code would (no global switch)
    with jax.enable_x64(True):
        _one_collision(d)


def _one_collision(d):
    g = np.random.default_rng(3)
    for alpha in (0.0, 0.3, 0.8, 1.0):
        vi, vj = g.standard_normal(d), g.standard_normal(d)
        gh = (vi - vj) / np.linalg.norm(vi - vj)
        s, cos_t = collisions.impact_direction(jnp.asarray(gh), jnp.asarray(g.random(d - 1)))
        s = np.asarray(s)
        assert abs(np.linalg.norm(s) - 1) < 1e-6
        assert float(cos_t) >= 0 and abs(float(cos_t) - gh @ s) < 1e-6
        a, b = collisions.collide(jnp.asarray(vi), jnp.asarray(vj), jnp.asarray(s), alpha)
        a, b = np.asarray(a), np.asarray(b)
        np.testing.assert_allclose(a + b, vi + vj, atol=1e-12)
        lost = 0.5 * (vi @ vi + vj @ vj - a @ a - b @ b)
        gs = (vi - vj) @ s
        np.testing.assert_allclose(lost, (1 - alpha**2) / 4 * gs**2, rtol=1e-9, atol=1e-14)


@pytest.mark.parametrize("d", [2, 3])
def test_engine_velocity_change_is_collide_after_impact_direction(d):
    # the engine's per-component form (collisions.velocity_change) against the one-pair functions, float64
    with jax.enable_x64(True):
        g = np.random.default_rng(5)
        M = 64
        vi, vj = g.standard_normal((M, d)), g.standard_normal((M, d))
        u = g.random((M, d - 1))
        gv = vi - vj
        gn = np.linalg.norm(gv, axis=1)
        for alpha in (0.0, 0.3, 1.0):
            dv, cos_t = collisions.velocity_change(
                [jnp.asarray(gv[:, k]) for k in range(d)],
                jnp.asarray(gn),
                [jnp.asarray(u[:, k]) for k in range(d - 1)],
                alpha,
            )
            s, c = jax.vmap(collisions.impact_direction)(jnp.asarray(gv / gn[:, None]), jnp.asarray(u))
            a, _ = jax.vmap(collisions.collide, in_axes=(0, 0, 0, None))(jnp.asarray(vi), jnp.asarray(vj), s, alpha)
            np.testing.assert_allclose(np.stack([np.asarray(x) for x in dv], -1), vi - np.asarray(a), atol=1e-12)
            np.testing.assert_allclose(np.asarray(cos_t), np.asarray(c), atol=1e-12)


@pytest.mark.parametrize("d,mean_cos", [(2, math.pi / 4), (3, 2 / 3)])
def test_impact_direction_is_weighted_by_cos_theta(d, mean_cos):
    # density ~ cos(theta) on the hemisphere: <cos> = pi/4 (d = 2), 2/3 (d = 3)
    M = 200_000
    g = np.random.default_rng(0)
    gh = jnp.tile(jnp.eye(d)[:1], (M, 1))
    _, c = jax.vmap(collisions.impact_direction)(gh, jnp.asarray(g.random((M, d - 1))))
    c = np.asarray(c)
    se = c.std() / math.sqrt(M)
    assert abs(c.mean() - mean_cos) < 5 * se


def test_beta1():
    assert collisions.beta1(2) == pytest.approx(2.0)
    assert collisions.beta1(3) == pytest.approx(math.pi)


def test_mulhi_exact_and_words_uniform():
    a = np.random.default_rng(1).integers(0, 2**32, 10_000, dtype=np.uint64)
    for b in (2, 1023, 1024, 65537, 2**31 + 7):
        want = (a * np.uint64(b)) >> np.uint64(32)
        got = np.asarray(rng.mulhi(jnp.asarray(a.astype(np.uint32)), b))
        np.testing.assert_array_equal(got, want.astype(np.uint32))
    key = rng.realisation_keys(0, 0, 64)
    w = rng.words(key, jnp.arange(64, dtype=jnp.uint32), jnp.arange(64, dtype=jnp.uint32))
    u = np.asarray(rng.uniform(w, np.float32)).ravel()
    assert abs(u.mean() - 0.5) < 5 * math.sqrt(1 / 12 / u.size)
    assert abs(np.corrcoef(u[:-1], u[1:])[0, 1]) < 5 / math.sqrt(u.size)
    # keys: realisation r's key does not depend on how many are made
    np.testing.assert_array_equal(
        np.asarray(rng.realisation_keys(5, 0, 3)), np.asarray(rng.realisation_keys(5, 0, 12))[:3]
    )


@pytest.mark.parametrize(
    "kw",
    [
        dict(particles=1),
        dict(realisations=0),
        dict(alpha=float("nan")),
        dict(alpha=1.2),
        dict(alpha=-0.1),
        dict(dim=4),
        dict(dtype="float16"),
        dict(scheme="euler"),
    ],
)
def test_bad_settings_raise_one_line(kw):
    base = dict(alpha=0.3, dim=2, particles=16, realisations=4)
    base.update(kw)
    with pytest.raises(ValueError) as e:
        check_settings(**base)
    assert "\n" not in str(e.value)
    assert any(k.replace("_", "") in str(e.value).replace("_", "") for k in kw)


def test_float32_clock_is_k_times_dt_after_many_candidates():
    # The clock is t_ref + k dt with k an integer count (not a running float32 sum, which drifted by
    # 8.7e-4 relative after 3e5 candidates at N = 4096). A large majorant: no violations, so t_ref = 0.
    from granular_jax.dsmc import engine
    from granular_jax.dsmc.runner import Runner, time_per_candidate

    N, R, G = 4096, 2, 50.0
    r = Runner(alpha=0.3, dim=2, particles=N, realisations=R, seed=3, progress=False, chunk=100000)
    r.init_velocities("maxwellian", T=1.0)
    dt = time_per_candidate(np.float32(G), N, 2)
    Rp = r.Rp  # the state's rows, idle padding included
    r.state = engine.eqx_replace(
        r.state,
        g_max=jnp.full((Rp,), G, jnp.float32),
        t=jnp.full((Rp,), dt, jnp.float32),
        t_ref=jnp.zeros((Rp,), jnp.float32),
        k_cand=jnp.ones((Rp,), jnp.int32),
    )
    r.set_drive(0.0)
    r.start_stage()
    r.run_until(3e5 * dt)
    assert r.state.t.dtype == jnp.float32
    assert np.all(np.asarray(r.state.n_viol) == 0)
    k = np.asarray(r.state.n_cand)[:R] + 1  # the next candidate's index (real realisations, not the padding)
    assert np.all(k > 2.5e5)
    np.testing.assert_allclose(np.asarray(r.state.t, float)[:R], k * dt, rtol=1e-7)


@pytest.mark.parametrize("dim", [2, 3])
def test_sync_blocks_give_each_realisation_the_same_bits_whatever_r(dim):
    # the CPU synchronisation's blocks (engine._in_blocks): R a multiple of the block, not one (the last block
    # overlaps the one before), and below it (padded); every realisation's outputs must equal its own in the
    # largest ensemble, bit for bit (the Runner's N >= 1024 uses blocks of 16 rows: exercised here at N = 64)
    from functools import partial

    from granular_jax.dsmc import engine

    N, B, R = 64, 16, 70
    k = jax.random.split(jax.random.key(1), 3)
    v = jax.random.normal(k[0], (R, N, dim), jnp.float32)
    vs = jnp.concatenate([v, 0.01 * jax.random.uniform(k[1], (R, N, 1), jnp.float32)], axis=-1)
    level = 0.02 * jax.random.uniform(k[2], (R,), jnp.float32)  # some rows owe noise, some (level 0) not
    level = level.at[::3].set(0.0)
    key = rng.realisation_keys(7, 0, R)
    counter = jnp.arange(R, dtype=jnp.uint32)
    f = jax.jit(lambda *x: engine._in_blocks(partial(engine._sync_rows, drag=False), x, B))
    full = f(vs, level, key, counter)
    assert np.all(np.isfinite(np.asarray(full[1]))) and float(jnp.max(jnp.abs(full[2]))) > 0
    for lo, n in ((0, 5), (3, 16), (10, 17), (20, 32), (1, 47)):
        part = f(vs[lo : lo + n], level[lo : lo + n], key[lo : lo + n], counter[lo : lo + n])
        for a, b in zip(part, full):
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b)[lo : lo + n])
