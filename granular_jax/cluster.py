"""Shared by the sweep and the split DSMC run: files written atomically and Dask clients.

Below both (layer 2 of docs/architecture.md): it imports nothing from the package but the error type it raises.
"""

from __future__ import annotations

import contextlib
import os
import tempfile

__all__ = ["atomic_write", "dask_client", "ClusterError"]


class ClusterError(ValueError):
    """Dask is not installed (one line)."""


def atomic_write(path, data: bytes):
    d = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(dir=d, prefix=".tmp-", suffix=os.path.basename(path))
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


@contextlib.contextmanager
def dask_client(address=None, n_workers=2):
    """A `distributed.Client` of the scheduler at `address`, or of a `LocalCluster` of `n_workers`
    single-threaded processes when `address` is None; both closed on exit (sweeps, `granular_jax.dsmc.split`)."""
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise ClusterError("Dask is not installed: pip install 'granular-jax[dask]'") from None

    cluster = None
    if address is None:
        # each worker is one single-threaded process: the workers fill the cores, no hint to give
        os.environ.setdefault("GRANULAR_JAX_CORES_HINT", "0")
        # ... and each runs its DSMC in its own process (no worker processes of its own: cores x cores)
        os.environ.setdefault("GRANULAR_JAX_PROCESSES", "1")
        # ... and keeps its compiled programs where this process does (granular_jax.compile_cache)
        from .compile_cache import child_environment

        for name, value in child_environment().items():
            os.environ.setdefault(name, value)
        cluster = LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True, dashboard_address=None)
    client = Client(address or cluster)
    try:
        yield client
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
