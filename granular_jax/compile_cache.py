"""XLA's compiled programs kept on disk between runs, per host (issue 11).

Why: every new process compiles the DSMC loop and synchronisation again (`granular-jax bench`: 8-9 s of
a 20 s command on the project's 2-core VM; the Fig. 3(b) command: ~27 s of its 312 s). JAX's persistent
compilation cache removes that from the second run on. Its key holds the program, the jaxlib version,
the XLA flags and the device kind, but not the CPU's instruction set, and XLA:CPU compiles for the
compiling host's: a cache in a home directory shared by machines with different CPUs could hand one a
program it cannot run. So the directory is keyed by the host here (its CPU model and feature flags,
the machine type and the jaxlib version): `<cache root>/xla/<host key>`, the cache root being
`$GRANULAR_JAX_CACHE` (default ~/.cache/granular_jax), as for the DSMC calibrations.

- the command line (`granular-jax ...`) calls `use_compile_cache()` itself, as it calls `use_all_cores()`;
- from Python or a notebook, call `granular_jax.use_compile_cache()` before the first JAX computation.
  Nothing is changed at import.

`JAX_COMPILATION_CACHE_DIR` in the environment (or `jax_compilation_cache_dir` set by the user) is the
user's choice and is left alone; `GRANULAR_JAX_XLA_CACHE=0` turns the package's XLA cache off,
`GRANULAR_JAX_CACHE=""` both of its caches (calibrations and XLA). Worker processes
(`granular_jax.dsmc.processes`) and a local Dask cluster's workers (`granular_jax.cluster`) use the directory
their parent uses.

What is stored: the DSMC engine's loop and synchronisation (seconds to compile each; programs under
`MIN_COMPILE_SECONDS` are not kept); not the Sonine ODE solves, whose diffrax error check is a host callback,
which JAX does not store. The directory grows by ~50-250 kB per program and shape, with a new subdirectory
per jaxlib version or CPU: delete `~/.cache/granular_jax/xla` at any time. Worker processes may compile and
write the same program at the same moment; JAX writes entries without a lock, which on a local disk costs
at worst a warning and a recompilation (on a network file system a torn entry could stay: delete it).
"""

from __future__ import annotations

import hashlib
import os
import platform
import subprocess
import sys
from pathlib import Path

__all__ = ["host_key", "compile_cache_dir", "use_compile_cache", "child_environment"]

# only programs that take this long to compile are stored (the loop and the synchronisation take seconds;
# the many small eager operations would fill the directory for little)
MIN_COMPILE_SECONDS = 0.5


_CPU_KEYS = ("model name", "flags", "features", "cpu part", "cpu", "isa", "uarch", "vendor_id")


def _cpu_description() -> str:
    """The first processor's description lines of /proc/cpuinfo (x86: model name, flags; ARM: Features, CPU part;
    POWER: cpu; s390x: features; RISC-V: isa, uarch), sysctl's on macOS, else the processor string."""
    cpu = ""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.split(":")[0].strip().lower() in _CPU_KEYS:
                    cpu += line
                if line.strip() == "" and cpu:  # the first processor's block is enough (all cores alike)
                    break
    except OSError:  # not Linux
        pass
    if not cpu and sys.platform == "darwin":
        try:
            out = subprocess.run(
                ["sysctl", "-n", "machdep.cpu.brand_string", "machdep.cpu.features"],
                capture_output=True,
                text=True,
                timeout=5,
            )
            cpu = out.stdout
        except (OSError, subprocess.SubprocessError):
            pass
    return cpu or platform.processor()


def host_key() -> str:
    """16 hex digits naming this host's compiled code: CPU model and features, machine type, jaxlib version."""
    import jaxlib

    text = "\n".join([platform.machine(), _cpu_description(), getattr(jaxlib, "__version__", "")])
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _off() -> bool:
    return os.environ.get("GRANULAR_JAX_XLA_CACHE", "1").strip().lower() in ("0", "false", "off", "no")


def compile_cache_dir() -> Path | None:
    """The directory `use_compile_cache()` would use (None: turned off by the environment, or no home)."""
    if _off():
        return None
    root = os.environ.get("GRANULAR_JAX_CACHE")
    if root is None:
        try:
            root = str(Path.home() / ".cache" / "granular_jax")
        except RuntimeError:  # no home directory to be found
            return None
    if root == "":
        return None
    # absolute: JAX's cache key holds a path under the directory, so a relative root would move the keys too
    return Path(root).expanduser().resolve() / "xla" / host_key()


def use_compile_cache(directory: str | os.PathLike | None = None) -> str | None:
    """Keep compiled programs in `directory` (default `compile_cache_dir()`); returns the directory in use.

    Call it before the process's first JAX compilation (the command line does): programs compiled before
    it are not stored. Leaves a cache directory the user set (environment or `jax.config`) alone and
    returns it; returns None when turned off or when the directory cannot be written (then nothing is
    cached and nothing fails).
    """
    import jax

    current = jax.config.jax_compilation_cache_dir
    if current:
        return str(current)
    path = Path(directory).expanduser().resolve() if directory is not None else compile_cache_dir()
    if path is None:
        return None
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError:  # a read-only home: run without the cache rather than fail
        return None
    if not os.access(path, os.W_OK):
        return None
    jax.config.update("jax_compilation_cache_dir", str(path))
    if "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS" not in os.environ:  # the user's threshold stays
        jax.config.update("jax_persistent_cache_min_compile_time_secs", MIN_COMPILE_SECONDS)
    _reset_if_initialised()
    return str(path)


def _reset_if_initialised():
    """A JAX process that compiled before the directory was set has initialised its cache as "none": some JAX
    versions keep it off for good then, so it is reset to read the directory at the next compilation."""
    try:
        from jax._src import compilation_cache as cc
    except ImportError:  # a JAX without that module: nothing to reset
        return
    if getattr(cc, "_cache_initialized", False) and getattr(cc, "_cache", None) is None and hasattr(cc, "reset_cache"):
        cc.reset_cache()


def child_environment() -> dict:
    """The environment variables that give a child process (a worker, a Dask worker) the cache directory and
    threshold this process uses; empty when it uses none."""
    import jax

    cache = jax.config.jax_compilation_cache_dir
    if not cache:
        return {}
    return {
        "JAX_COMPILATION_CACHE_DIR": str(cache),
        "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": str(jax.config.jax_persistent_cache_min_compile_time_secs),
    }
