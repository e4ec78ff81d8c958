"""Double precision where the package computes, and nowhere else: `float64` scopes JAX's x64 mode to a call.

The humps are 1e-3 to 1e-4 of T and the long-time tails reach 1e-7, so the theory, the Sonine ODEs, the fits
and float64 DSMC need float64; but a library must not change JAX's global configuration for the user's
session (their own float32 code would silently become float64). So each entry point a user calls with host
values (floats, numpy arrays) runs inside `jax.enable_x64(True)`, and what it returns is handed back as numpy
(a JAX float64 array used outside that scope would be cast to float32 by the next `jnp` operation).

Rules (tests/test_precision.py):
- already in x64 mode (an enclosing entry point, or a user who enabled it): the function is called as it is;
- called inside the user's own trace (`jit`, `grad`, `scan`..., with traced or constant arguments) while x64 is
  off: called as it is, in the user's precision (switching mode in the middle of a trace would mix dtypes);
- otherwise: called inside `jax.enable_x64(True)`; JAX arrays in the result become numpy arrays (other
  leaves, e.g. equinox modules' static fields, are kept).
DSMC's state keeps its own dtype (float32 by default) whatever the mode: the engine creates it explicitly.
"""

from __future__ import annotations

import functools

import jax
import numpy as np

__all__ = ["float64", "x64_enabled"]


def x64_enabled() -> bool:
    """Whether JAX's x64 mode is on in this thread (by the user, or inside a package entry point)."""
    return bool(jax.config.jax_enable_x64)


def _tracing(args, kwargs) -> bool:
    """Inside a trace (the user's jit/grad/scan, even with constant arguments), or given traced arguments."""
    try:  # JAX's own test for "no transformation is active"; private, hence the fallback to the arguments
        from jax._src.core import trace_state_clean

        if not trace_state_clean():
            return True
    except ImportError:  # pragma: no cover - a JAX without it
        pass
    return any(isinstance(x, jax.core.Tracer) for x in jax.tree_util.tree_leaves((args, kwargs)))


def _to_host(out):
    return jax.tree_util.tree_map(lambda x: np.asarray(x) if isinstance(x, jax.Array) else x, out)


def float64(fn):
    """Run `fn` in JAX's x64 mode (scoped, thread-local), returning JAX arrays as numpy: see the module doc."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        if x64_enabled() or _tracing(args, kwargs):
            return fn(*args, **kwargs)
        with jax.enable_x64(True):
            return _to_host(fn(*args, **kwargs))

    wrapper.__float64__ = True  # marks entry points (tests/test_precision.py checks the public API wears it)
    return wrapper
