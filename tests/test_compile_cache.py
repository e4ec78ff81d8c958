"""The per-host persistent compilation cache (granular_jax.compile_cache) and the engine's cacheable programs."""

import re

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from granular_jax import compile_cache
from granular_jax.dsmc import engine
from granular_jax.dsmc.runner import Runner


def test_host_key_names_this_host_stably():
    k = compile_cache.host_key()
    assert re.fullmatch(r"[0-9a-f]{16}", k)
    assert compile_cache.host_key() == k


def test_cache_dir_under_the_package_cache_root_and_switched_off_by_the_environment(tmp_path, monkeypatch):
    monkeypatch.setenv("GRANULAR_JAX_CACHE", str(tmp_path))
    monkeypatch.delenv("GRANULAR_JAX_XLA_CACHE", raising=False)
    assert compile_cache.compile_cache_dir() == tmp_path / "xla" / compile_cache.host_key()
    monkeypatch.setenv("GRANULAR_JAX_XLA_CACHE", "0")
    assert compile_cache.compile_cache_dir() is None
    monkeypatch.setenv("GRANULAR_JAX_XLA_CACHE", "1")
    monkeypatch.setenv("GRANULAR_JAX_CACHE", "")
    assert compile_cache.compile_cache_dir() is None


def test_a_cache_directory_the_user_set_is_left_alone(tmp_path):
    # conftest.py sets JAX_COMPILATION_CACHE_DIR for the test session: that is the user's choice here
    user = jax.config.jax_compilation_cache_dir
    assert user
    assert compile_cache.use_compile_cache(tmp_path / "ours") == str(user)
    assert jax.config.jax_compilation_cache_dir == user
    assert not (tmp_path / "ours").exists()


@pytest.mark.parametrize("crossing", [0, -1])
def test_the_engine_programs_have_no_host_callbacks_so_jax_can_store_them(crossing):
    """JAX refuses to store a program with a host callback (an `eqx.error_if` guard was one): the guards are
    bits of a returned fault word instead, and the lowered loop and synchronisation call nothing on the host."""
    r = Runner(alpha=0.3, dim=2, particles=16, realisations=3, seed=0, progress=False, devices=jax.devices()[:1])
    r.init_velocities()
    r.set_drive(1.0)
    cfg = r._cfg(crossing)
    z = np.zeros(r.Rp, np.float32)
    args = (r.state, np.float32(0.3), z, z, z, z, np.zeros(r.Rp, np.int32), np.int32(1))
    texts = [
        engine.advance.lower(*args, cfg=cfg, groups=r.groups).as_text(),
        engine.synchronise.lower(r.state, z, z, z, z, cfg=cfg).as_text(),
    ]
    for text in texts:
        assert "callback" not in text.lower()


def test_a_guard_fires_through_the_fault_word_with_its_message():
    """The counter-wrap guard as the Runner sees it: one line naming the cause, the state left as it was."""
    import equinox as eqx

    r = Runner(alpha=0.3, dim=2, particles=16, realisations=3, seed=0, progress=False, devices=jax.devices()[:1])
    r.init_velocities()
    r.set_drive(1.0)
    r.start_stage()
    r.state = eqx.tree_at(lambda s: s.counter, r.state, jnp.full_like(r.state.counter, 2**32 - 5))
    before = np.asarray(r.state.vs).copy()
    with pytest.raises(ValueError, match=re.escape(engine.GUARD_MESSAGES[1])):
        r.run_until(0.5)
    np.testing.assert_array_equal(np.asarray(r.state.vs), before)
