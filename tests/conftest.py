import os

# Two host devices so sharding code paths run on a laptop (must precede importing jax).
os.environ.setdefault("XLA_FLAGS", "--xla_force_host_platform_device_count=2")
os.environ.setdefault("MPLBACKEND", "Agg")
# One persistent XLA compilation cache for the session: the notebook kernels and CLI
# subprocesses the tests start reuse what the others compiled (compiles dominate their time).
import tempfile  # noqa: E402

os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", os.path.join(tempfile.gettempdir(), "granular_jax_test_xla_cache"))
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0.2")

# No global x64 switch here: the package scopes float64 to its own entry points (granular_jax.precision),
# and the tests run the way a user's process does. A test that builds its own float64 JAX arrays says so
# with `jax.enable_x64(True)`.
