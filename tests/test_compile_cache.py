"""The per-host persistent compilation cache (granular_jax.compile_cache) and the engine's cacheable programs."""

import os
import re
import subprocess
import sys

import jax
import numpy as np
import pytest

from granular_jax import compile_cache
from granular_jax.dsmc import engine
from granular_jax.dsmc.runner import EngineGuardError, Runner
from granular_jax.thermostats import Thermostat


def test_host_key_names_this_host_stably():
    k = compile_cache.host_key()
    assert re.fullmatch(r"[0-9a-f]{16}", k)
    assert compile_cache.host_key() == k


def test_cache_dir_under_the_package_cache_root_and_switched_off_by_the_environment(tmp_path, monkeypatch):
    monkeypatch.setenv("GRANULAR_JAX_CACHE", str(tmp_path))
    monkeypatch.delenv("GRANULAR_JAX_XLA_CACHE", raising=False)
    assert compile_cache.compile_cache_dir() == tmp_path.resolve() / "xla" / compile_cache.host_key()
    for off in ("0", "off", "False"):
        monkeypatch.setenv("GRANULAR_JAX_XLA_CACHE", off)
        assert compile_cache.compile_cache_dir() is None
    monkeypatch.setenv("GRANULAR_JAX_XLA_CACHE", "1")
    monkeypatch.setenv("GRANULAR_JAX_CACHE", "")
    assert compile_cache.compile_cache_dir() is None
    # a relative root is made absolute (JAX's keys hold a path under the directory)
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("GRANULAR_JAX_CACHE", "rel")
    assert compile_cache.compile_cache_dir() == (tmp_path / "rel").resolve() / "xla" / compile_cache.host_key()


def test_a_cache_directory_the_user_set_is_left_alone(tmp_path):
    user = jax.config.jax_compilation_cache_dir
    if not user:  # conftest.py sets JAX_COMPILATION_CACHE_DIR unless the developer's environment emptied it
        pytest.skip("no user cache directory in this session")
    assert compile_cache.use_compile_cache(tmp_path / "ours") == str(user)
    assert jax.config.jax_compilation_cache_dir == user
    assert not (tmp_path / "ours").exists()


THERMOSTATS = {
    "white": (None, 0),
    "drag crossing": (Thermostat("drag", drag=0.5), -1),
    "gaussian": (Thermostat("gaussian"), 0),
}


@pytest.mark.parametrize("devices", [1, 2])
@pytest.mark.parametrize("case", sorted(THERMOSTATS))
def test_the_engine_programs_have_no_host_callbacks_so_jax_can_store_them(case, devices):
    """JAX refuses to store a program with a host callback (an `eqx.error_if` guard was one): the guards are
    bits of a returned fault word instead, and the lowered loop and synchronisation call nothing on the host
    (one device and sharded; traced under x64 as the Runner's calls are)."""
    if len(jax.devices()) < devices:
        pytest.skip("needs two host devices")
    thermostat, crossing = THERMOSTATS[case]
    r = Runner(
        alpha=0.3,
        dim=2,
        particles=16,
        realisations=3,
        seed=0,
        progress=False,
        devices=jax.devices()[:devices],
        thermostat=thermostat,
    )
    r.init_velocities()
    r.set_drive(1.0)
    cfg = r._cfg(crossing)
    z = np.zeros(r.Rp, np.float32)
    args = (r.state, np.float32(0.3), z, z, z, z, np.zeros(r.Rp, np.int32), np.int32(1))
    with jax.enable_x64(True):
        texts = [
            jax.jit(r._advance, static_argnames=("cfg", "groups")).lower(*args, cfg=cfg, groups=r.groups).as_text(),
            jax.jit(r._synchronise, static_argnames=("cfg",)).lower(r.state, z, z, z, z, cfg=cfg).as_text(),
        ]
    for text in texts:
        assert "callback" not in text.lower()


def test_raise_fault_reads_every_device_word_and_names_the_first_guard():
    """`engine.raise_fault` on the per-device words of a sharded call: nothing for zeros, else the first set
    guard's one-line message (the Runner's use, a wrapped counter with the state not kept, is
    tests/test_dsmc_programme.py::test_a_wrapping_candidate_counter_is_an_error_not_a_repeated_stream)."""
    engine.raise_fault(np.zeros(2, np.int32))  # no fault: nothing raised
    with pytest.raises(EngineGuardError, match=re.escape(engine.GUARD_MESSAGES[4])):
        engine.raise_fault(np.array([0, 4], np.int32))
    with pytest.raises(EngineGuardError, match=re.escape(engine.GUARD_MESSAGES[1])):
        engine.raise_fault(np.array([5, 0], np.int32))  # two bits: the lowest, the counter wrap


def test_the_command_line_stores_the_engine_programs_in_the_host_directory(tmp_path):
    """End to end: a fresh `granular-jax bench` with a fresh GRANULAR_JAX_CACHE and no cache of the user's writes
    the loop and the synchronisation under xla/<host key> (~10 s: one small compile)."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("JAX_COMPILATION_CACHE")}
    env.update(GRANULAR_JAX_CACHE=str(tmp_path), GRANULAR_JAX_PROCESSES="1")
    env.pop("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", None)
    cmd = [sys.executable, "-m", "granular_jax", "bench", "--alpha", "0.3", "--particles", "16", "--realisations", "4"]
    cmd += ["--collisions", "0.5", "--relax-collisions", "0", "--json"]
    out = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    names = os.listdir(tmp_path / "xla" / compile_cache.host_key())
    # (jit_advance / jit_synchronise on one device, jit_adv / jit_syn sharded over the CLI's one device per core)
    assert any(n.startswith("jit_adv") for n in names), names
    assert any(n.startswith("jit_syn") for n in names), names


def test_child_processes_are_given_this_process_cache_directory():
    env = compile_cache.child_environment()
    if not jax.config.jax_compilation_cache_dir:
        assert env == {}
        return
    assert env["JAX_COMPILATION_CACHE_DIR"] == str(jax.config.jax_compilation_cache_dir)
    assert (
        float(env["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"])
        == jax.config.jax_persistent_cache_min_compile_time_secs
    )
