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
user's choice and is left alone; `GRANULAR_JAX_XLA_CACHE=0` (or `GRANULAR_JAX_CACHE=""`) turns the
package's cache off. Worker processes (`granular_jax.dsmc.processes`) use the directory their parent uses.
"""

from __future__ import annotations

import hashlib
import os
import platform
from pathlib import Path

__all__ = ["host_key", "compile_cache_dir", "use_compile_cache"]

# only programs that take this long to compile are stored (the loop and the synchronisation take seconds;
# the many small eager operations would fill the directory for little)
MIN_COMPILE_SECONDS = 0.5


def host_key() -> str:
    """16 hex digits naming this host's compiled code: CPU model and flags, machine type, jaxlib version."""
    import jaxlib

    cpu = ""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith(("model name", "flags", "Features", "CPU part")):
                    cpu += line
                if line.strip() == "":  # the first processor's block is enough (all cores alike)
                    break
    except OSError:  # not Linux: the processor string is what there is
        cpu = platform.processor()
    text = "\n".join([platform.machine(), cpu, getattr(jaxlib, "__version__", "")])
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def compile_cache_dir() -> Path | None:
    """The directory `use_compile_cache()` would use (None: turned off by the environment)."""
    if os.environ.get("GRANULAR_JAX_XLA_CACHE", "1") == "0":
        return None
    root = os.environ.get("GRANULAR_JAX_CACHE", str(Path.home() / ".cache" / "granular_jax"))
    if root == "":
        return None
    return Path(root) / "xla" / host_key()


def use_compile_cache(directory: str | os.PathLike | None = None) -> str | None:
    """Keep compiled programs in `directory` (default `compile_cache_dir()`); returns the directory in use.

    Must run before the process's first JAX compilation to cover it. Leaves a cache directory the user
    set (environment or `jax.config`) alone and returns it; returns None when turned off.
    """
    import jax

    current = jax.config.jax_compilation_cache_dir
    if current:
        return str(current)
    path = Path(directory) if directory is not None else compile_cache_dir()
    if path is None:
        return None
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError:  # a read-only home: run without the cache rather than fail
        return None
    jax.config.update("jax_compilation_cache_dir", str(path))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", MIN_COMPILE_SECONDS)
    return str(path)
