"""Every CPU core at work: one JAX CPU device per core (issue 11).

Why: the DSMC candidate loop is a long chain of small dependent steps. XLA:CPU
splits each step's few hundred lanes over its intra-op threads, which costs more
in hand-offs than it gains (measured: about 2x slower than one single-threaded
loop per core). With one CPU device per core the engine gives each device its
own block of realisations (`granular_jax.dsmc.engine.sharded`), and each runs its
loop on one core with no communication.

JAX fixes the number of CPU devices when its backend starts, i.e. at the first
JAX computation of the process, so the choice must be made before that:

- the command line (`granular-jax ...`) calls `use_all_cores()` itself;
- from Python or a notebook, call `granular_jax.use_all_cores()` right after the
  import, before any JAX computation. Nothing is changed at import (a library
  does not reconfigure its user's JAX behind their back); a DSMC run that finds
  fewer CPU devices than cores says so once, with this remedy.

An explicit `--xla_force_host_platform_device_count` in `XLA_FLAGS`, or
`JAX_NUM_CPU_DEVICES` in the environment, is the user's choice and is left
alone. `GRANULAR_JAX_CORES_HINT=0` silences the hint (dask sweeps set it for
their single-threaded workers).
"""

from __future__ import annotations

import os
import sys

__all__ = ["available_cores", "use_all_cores", "backend_started", "default_devices"]

_ADVISED = {"done": False}


def available_cores() -> int:
    """CPU cores this process may run on (its affinity mask where the OS has one)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # not Linux
        return max(1, os.cpu_count() or 1)


def backend_started() -> bool:
    """Whether JAX's backends are already initialised (the device count is then fixed)."""
    from jax._src import xla_bridge

    return bool(xla_bridge.backends_are_initialized())


def use_all_cores(cores: int | None = None) -> int:
    """Ask JAX for one CPU device per core (`cores`, default all available); returns the CPU device count.

    Must run before the process's first JAX computation; afterwards it changes nothing and returns the
    count JAX already has. Leaves an explicit `--xla_force_host_platform_device_count` in `XLA_FLAGS`
    alone. Harmless on a GPU machine (the GPU stays the default device).
    """
    if cores is not None and (isinstance(cores, bool) or int(cores) != cores or cores < 1):
        raise ValueError(f"cores must be an integer >= 1, got {cores!r}")
    import jax

    n = available_cores() if cores is None else int(cores)
    user_set = "xla_force_host_platform_device_count" in os.environ.get("XLA_FLAGS", "") or (
        cores is None and "JAX_NUM_CPU_DEVICES" in os.environ
    )
    if not backend_started() and not user_set:
        jax.config.update("jax_num_cpu_devices", n)
    try:
        return len(jax.devices("cpu"))
    except RuntimeError:  # no CPU backend (unusual)
        return 0


def default_devices() -> list:
    """The devices a DSMC run uses by default: every local device of JAX's default backend.

    On a CPU with fewer devices than cores (`use_all_cores()` not called before JAX started), says once
    on stderr how to use the rest.
    """
    import jax

    devs = list(jax.local_devices())
    quiet = os.environ.get("GRANULAR_JAX_CORES_HINT") == "0"  # e.g. one single-threaded worker per core
    if devs and devs[0].platform == "cpu" and len(devs) < available_cores() and not _ADVISED["done"] and not quiet:
        _ADVISED["done"] = True
        sys.stderr.write(
            f"granular-jax: DSMC on {len(devs)} CPU device(s) of {available_cores()} cores; for all cores call "
            "granular_jax.use_all_cores() right after importing granular_jax, before any JAX computation\n"
        )
    return devs
