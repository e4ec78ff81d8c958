"""One pinned single-device worker process per CPU core behind the `Runner`'s interface (issue 11).

Why: JAX runs every CPU device of a process on one shared XLA:CPU intra-op thread pool, and its compiler
splits the candidate loop's gather and scatter (which touch the whole 2 MB state of a realisation group)
into tasks for that pool. Two devices in one process therefore interleave on both cores and read each
other's caches: measured 1.5-1.6x slower than one single-device process per core, each pinned to its core
before JAX starts, with the same loop (docs/performance.md, `benchmarks/pinned_processes.py`). So a large
DSMC run on a multi-core CPU runs in P worker processes by default.

How: `ProcessRunner(processes=P, **runner_kw)` gives each worker a contiguous block of the realisations
(`first_realisation` offsets; a realisation's random stream depends on (seed, r) only, so every trajectory is
bit-identical to a one-process run, tests/test_processes.py) and forwards every `Runner` method the engines
call to all workers, splitting per-realisation arguments and concatenating per-realisation results in
realisation order. Host-side means are then the one-process run's, to the last bit. The workers are kept
for the session (a module-level pool, one per process count): a second run reuses their compiled loops.

- Ctrl-C: the workers ignore the terminal's SIGINT; the parent asks each to stop (SIGUSR1) at its next
  chunk boundary, exactly where a one-process run stops, then raises KeyboardInterrupt as `Runner` does.
- A worker's error comes back as the same exception type (ValueError, `EngineGuardError`, ...), one line.
- Progress: the workers count loop iterations in shared memory and the parent's bar shows their mean.
- `default_processes(...)`: when the pool is used (CPU backend, >= 2 cores, no explicit `devices`, and a run of
  at least `MIN_WORK` particle-realisations: small runs stay in-process, where a worker's start costs more
  than it saves). `GRANULAR_JAX_PROCESSES` (an integer; 1 = never) overrides the choice.
"""

from __future__ import annotations

import atexit
import os
import signal
import sys
import threading
import time
from multiprocessing.connection import wait

import numpy as np

__all__ = ["ProcessRunner", "default_processes", "make_runner", "shutdown", "MIN_WORK"]

# Worker processes need per-core pinning and the SIGUSR1 stop request: Linux (elsewhere runs stay in-process)
_SUPPORTED = hasattr(os, "sched_setaffinity") and hasattr(signal, "SIGUSR1")
MIN_WORK = 1 << 17  # realisations x particles below which a run stays in this process (e.g. 128 x 1024)

# Per-realisation state the engines read from a Runner after each call (concatenated over the workers).
_PER_REALISATION = ("T", "a2", "a3", "scale", "t0")
# Static attributes copied from worker 0 (identical in every worker).
_STATIC = ("alpha", "dim", "N", "seed", "dtype", "np_dtype", "scheme", "chunk", "thermostat", "base_cfg")
_STATIC += ("block", "group_size", "groups")


class WorkerError(RuntimeError):
    """A worker process failed in a way that has no better type (it died, or raised an unexpected error)."""


def _errors():
    from ..programme import ProgrammeError
    from .runner import EngineGuardError

    return {
        c.__name__: c for c in (ValueError, TypeError, EngineGuardError, ProgrammeError, FloatingPointError, OSError)
    }


# ------------------------------------------------------------------------------------------- the workers


class _Counter:
    """The `bar` a worker's `Runner.run_until` updates: its loop iterations go to the parent as progress
    messages; it also raises KeyboardInterrupt at the next chunk once the parent has asked this worker to
    stop (SIGUSR1), which is where a one-process run stops on Ctrl-C."""

    def __init__(self, conn, stop):
        self.conn, self.stop = conn, stop

    def update(self, n):
        self.conn.send(("progress", int(n), None))
        if self.stop["asked"]:
            self.stop["asked"] = False
            raise KeyboardInterrupt


def _snapshot(r):
    return {
        **{k: None if getattr(r, k) is None else np.asarray(getattr(r, k)) for k in _PER_REALISATION},
        "candidates": int(r.candidates),
    }


def _peak_rss():
    import resource

    return int(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * (1 if sys.platform == "darwin" else 1024))


def _state_bytes(r):
    import jax

    return int(sum(np.asarray(x).nbytes for x in jax.tree_util.tree_leaves(r.state)))


# what a worker answers about itself (not Runner methods)
_QUERIES = {
    "state_bytes": _state_bytes,
    "cpu_seconds": lambda r: time.process_time(),
    "peak_rss": lambda r: _peak_rss(),
}


def _serve():
    """A worker's main loop (`python -c`, started by `_Pool`): pinned to its core before JAX starts, one CPU
    device, Runners by id; messages on stdin/stdout (stray prints go to stderr)."""
    from multiprocessing.connection import Connection

    out_fd = os.dup(1)
    os.dup2(2, 1)
    sys.stdout = sys.stderr
    conn_in, conn_out = Connection(os.dup(0), writable=False), Connection(out_fd, readable=False)
    cpu = os.environ.get("GRANULAR_JAX_WORKER_CPU")
    if cpu:
        try:
            os.sched_setaffinity(0, {int(cpu)})  # every thread JAX makes inherits the mask
        except (AttributeError, OSError):
            pass
    stop = {"asked": False}
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the terminal's Ctrl-C is the parent's to handle

    def ask(*_):
        stop["asked"] = True

    signal.signal(signal.SIGUSR1, ask)
    import jax

    from .runner import Runner

    runners = {}
    device = jax.devices()[0]
    while True:
        try:
            msg = conn_in.recv()
        except (EOFError, OSError):  # the parent is gone
            return
        if msg is None:
            return
        op, rid, payload = msg
        stop["asked"] = False
        try:
            snap = None
            if op == "new":
                r = runners[rid] = Runner(**payload, devices=[device])
                out = {k: getattr(r, k) for k in _STATIC}
                out["devices"] = [f"{device} (process {os.getpid()}, core {cpu})"]
            elif op == "del":  # no reply: the parent sends it on its way to the next call
                runners.pop(rid, None)
                continue
            else:
                r = runners[rid]
                name, args, kwargs = payload
                if name in _QUERIES:
                    out = _QUERIES[name](r)
                else:
                    if name == "run_until":
                        kwargs = {**kwargs, "bar": _Counter(conn_out, stop)}
                    out = getattr(r, name)(*args, **kwargs)
                snap = _snapshot(r)
            conn_out.send(("ok", out, snap))
        except KeyboardInterrupt:
            conn_out.send(("interrupt", None, _snapshot(runners[rid])))
        except Exception as e:  # noqa: BLE001 - every failure goes back to the parent, typed
            conn_out.send(("error", type(e).__name__, str(e).splitlines()[0] if str(e) else type(e).__name__))


class _Pool:
    """P live worker processes (started once, reused by every ProcessRunner of this size). Plain subprocesses
    rather than multiprocessing's spawn, which re-imports the user's main script in every child (a script
    without an `if __name__ == "__main__"` guard would then start its run again)."""

    def __init__(self, processes: int):
        import subprocess
        from multiprocessing.connection import Connection

        try:
            cpus = sorted(os.sched_getaffinity(0))
        except (AttributeError, OSError):
            cpus = [None]
        flags = " ".join(f for f in os.environ.get("XLA_FLAGS", "").split() if "host_platform_device_count" not in f)
        from ..compile_cache import child_environment

        cache_env = child_environment()  # the workers keep their compiled programs where this process does
        self.procs, self.sends, self.recvs = [], [], []
        for k in range(processes):
            cpu = cpus[k % len(cpus)]
            env = dict(
                os.environ,
                XLA_FLAGS=flags,
                JAX_NUM_CPU_DEVICES="1",
                GRANULAR_JAX_CORES_HINT="0",
                GRANULAR_JAX_PROCESSES="1",  # a worker never starts workers of its own
                GRANULAR_JAX_WORKER_CPU="" if cpu is None else str(cpu),
                JAX_PLATFORMS="cpu",
                OPENBLAS_NUM_THREADS="1",  # threads started before the pinning stay where the parent's are
                # the package as this process imports it (a notebook's sys.path.insert, a checkout)
                PYTHONPATH=os.pathsep.join([_PACKAGE_ROOT] + [x for x in [os.environ.get("PYTHONPATH")] if x]),
                **cache_env,
            )
            p = subprocess.Popen(
                [sys.executable, "-c", "from granular_jax.dsmc.processes import _serve; _serve()"],
                stdin=subprocess.PIPE,
                stdout=subprocess.PIPE,
                env=env,
                start_new_session=True,  # the terminal's Ctrl-C reaches the parent only
            )
            self.procs.append(p)
            self.sends.append(Connection(os.dup(p.stdin.fileno()), readable=False))
            self.recvs.append(Connection(os.dup(p.stdout.fileno()), writable=False))
            p.stdin.close()
            p.stdout.close()
        self.next_id = 0
        self.lock = threading.Lock()
        self.freed = []  # ids of ProcessRunners gone, to free in the workers before the next call

    def alive(self):
        return all(p.poll() is None for p in self.procs)

    def close(self):
        for c in self.sends:
            try:
                c.send(None)
            except OSError:
                pass
        for p in self.procs:
            try:
                p.wait(timeout=5)
            except Exception:  # noqa: BLE001 - subprocess.TimeoutExpired
                p.kill()


_PACKAGE_ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
_POOLS: dict[int, _Pool] = {}


def _pool(processes: int) -> _Pool:
    pool = _POOLS.get(processes)
    if pool is None or not pool.alive():
        if pool is not None:
            pool.close()
        pool = _POOLS[processes] = _Pool(processes)
    return pool


def _discard(pool):
    """A pool that may be out of step: stop its workers and forget it."""
    for k, p in list(_POOLS.items()):
        if p is pool:
            del _POOLS[k]
    for proc in pool.procs:
        try:
            proc.kill()
        except OSError:
            pass


def shutdown():
    """Stop every worker process of this session (they are also stopped at exit)."""
    while _POOLS:
        _POOLS.popitem()[1].close()


atexit.register(shutdown)


# ------------------------------------------------------------------------------------------- the parent


def default_processes(realisations, particles, devices=None) -> int:
    """Worker processes a run uses by default: one per core on a CPU for a run of at least `MIN_WORK`
    particle-realisations with no explicit `devices`, else 1 (this process). `GRANULAR_JAX_PROCESSES`
    overrides (an integer >= 1)."""
    if devices is not None or not _SUPPORTED:
        return 1
    import jax

    if jax.default_backend() != "cpu":
        return 1  # an accelerator runs every realisation in one group, in this process
    env = os.environ.get("GRANULAR_JAX_PROCESSES")
    if env:
        try:
            n = int(env)
        except ValueError:
            raise ValueError(f"GRANULAR_JAX_PROCESSES must be an integer >= 1, got {env!r}") from None
        if n < 1:
            raise ValueError(f"GRANULAR_JAX_PROCESSES must be an integer >= 1, got {env!r}")
        return max(1, min(n, int(realisations)))
    if int(realisations) * int(particles) < MIN_WORK:
        return 1
    from ..cores import available_cores

    return max(1, min(available_cores(), int(realisations) // 2))


def make_runner(*, processes=None, devices=None, **kw):
    """A `Runner`, or a `ProcessRunner` over `processes` workers (None: `default_processes`)."""
    from .runner import Runner

    if processes is not None and (isinstance(processes, bool) or int(processes) != processes or processes < 1):
        raise ValueError(f"processes must be an integer >= 1 (1: this process only), got {processes!r}")
    n = default_processes(kw["realisations"], kw["particles"], devices) if processes is None else int(processes)
    if n > 1 and devices is not None:
        raise ValueError("devices and processes > 1 exclude each other: each worker process uses its own core")
    if n > 1 and not _SUPPORTED:
        raise ValueError("processes > 1 needs a POSIX system with os.sched_setaffinity and SIGUSR1 (Linux); use 1")
    if n <= 1:
        return Runner(devices=devices, **kw)
    return ProcessRunner(processes=n, **kw)


class ProcessRunner:
    """`Runner`'s interface over worker processes, each holding a contiguous block of the realisations."""

    def __init__(self, *, processes: int, realisations, first_realisation=0, progress=None, **kw):
        from .validate import check_settings  # the settings are checked here once, as Runner does

        check_settings(
            alpha=kw.get("alpha"),
            dim=kw.get("dim"),
            particles=kw.get("particles"),
            realisations=realisations,
            dtype=kw.get("dtype", "float32"),
            scheme=kw.get("scheme", "lazy"),
        )
        from .split import part_ranges

        self.R = int(realisations)
        self.first = int(first_realisation)
        self.progress = sys.stderr.isatty() if progress is None else bool(progress)
        self.parts = [(f, n) for f, n in part_ranges(self.R, min(int(processes), self.R)) if n > 0]
        self.pool = _pool(len(self.parts))
        with self.pool.lock:
            self.id = self.pool.next_id
            self.pool.next_id += 1
        self.interrupted = False
        self.lost = None  # "interrupted" (a second Ctrl-C killed the workers) or "failed": no worker to ask
        self.T = self.a2 = self.a3 = None
        self.xi2 = 0.0
        self.scale = np.ones(self.R)
        self.t0 = np.zeros(self.R)
        self.candidates = 0
        replies = self._all(
            "new",
            [{**kw, "realisations": n, "first_realisation": self.first + f, "progress": False} for f, n in self.parts],
        )
        static = replies[0]
        for k in _STATIC:
            setattr(self, k, static[k])
        self.devices = [d for rep in replies for d in rep["devices"]]
        self.processes = len(self.parts)
        self.mesh = None

    # --- messaging

    def _all(self, op, payloads, bar=None):
        """Send one message per worker, wait for every reply; per-worker results in order.

        Ctrl-C while a call is in flight must not leave a message half sent or half read (the pool would be
        out of step for every later run): a SIGINT handler of our own only notes it and asks every worker to
        stop at its next chunk; KeyboardInterrupt is raised once all replies are in. Any other failure before
        that (a dead worker, an error while sending) discards the pool, so the next run starts fresh ones."""
        if self.lost:  # the workers of this runner were killed (a second Ctrl-C) or failed: nothing to ask
            if self.lost == "interrupted":
                raise KeyboardInterrupt
            raise WorkerError("this run's worker processes were stopped by an earlier failure; the run is lost")
        n = len(self.parts)
        pool = self.pool
        note = {"interrupted": False, "in_flight": True}

        def on_sigint(*_):
            if note["interrupted"] and note["in_flight"]:
                raise KeyboardInterrupt  # a second Ctrl-C: stop now (the workers are killed, the run is lost)
            note["interrupted"] = True
            for p in pool.procs[:n] if note["in_flight"] else ():
                try:
                    os.kill(p.pid, signal.SIGUSR1)
                except OSError:
                    pass

        main = threading.current_thread() is threading.main_thread()
        previous = signal.signal(signal.SIGINT, on_sigint) if main else None
        try:
            replies = self._exchange(op, payloads, bar)
            note["in_flight"] = False  # every reply is in: a Ctrl-C from here on is the first path's
        except BaseException as e:
            self.lost = "interrupted" if isinstance(e, KeyboardInterrupt) else "failed"
            _discard(pool)
            raise
        finally:
            if main:
                signal.signal(signal.SIGINT, previous)
        out = []
        interrupted = note["interrupted"]
        for rep in replies:
            if rep[0] == "error":
                raise _errors().get(rep[1], WorkerError)(rep[2])
            interrupted = interrupted or rep[0] == "interrupt"
            out.append(rep[1])
        snaps = [rep[2] for rep in replies]
        if all(s is not None for s in snaps):
            for k in _PER_REALISATION:
                vals = [s[k] for s in snaps]
                setattr(self, k, None if any(v is None for v in vals) else np.concatenate(vals))
            self.candidates = sum(s["candidates"] for s in snaps)
        if interrupted:
            raise KeyboardInterrupt
        return out

    def _exchange(self, op, payloads, bar):
        n = len(self.parts)
        sends, recvs = self.pool.sends[:n], self.pool.recvs[:n]
        while self.pool.freed:  # (a runner's __del__ may run inside another's call: it only queues its id)
            rid = self.pool.freed.pop()
            for c in self.pool.sends:
                c.send(("del", rid, None))
        for c, pl in zip(sends, payloads):
            c.send((op, self.id, pl))
        replies, pending = [None] * n, set(range(n))
        done_iter, shown = [0] * n, 0  # the bar shows the workers' mean loop iterations
        while pending:
            ready = wait([recvs[k] for k in pending], timeout=0.2)  # (wakes at once when one is ready)
            for k in [k for k in pending if recvs[k] in ready]:
                try:
                    msg = recvs[k].recv()
                except (EOFError, OSError):
                    raise WorkerError("a DSMC worker process died (out of memory?); this run is lost") from None
                if msg[0] == "progress":
                    done_iter[k] += msg[1]
                    mean = sum(done_iter) // n
                    if bar is not None and mean > shown:
                        bar.update(mean - shown)
                        shown = mean
                    continue
                replies[k] = msg
                pending.discard(k)
        return replies

    def _split(self, x, what):
        """Per-worker pieces of an argument: an array over the realisations (NumPy, JAX, a list) is cut into the
        workers' blocks; a scalar goes to every worker. An array of another length is refused here, in the
        run's terms (a worker would name its own block's size)."""
        array_like = isinstance(x, (np.ndarray, list, tuple)) or (hasattr(x, "shape") and hasattr(x, "__array__"))
        a = np.asarray(x) if array_like else None
        if a is None or a.ndim == 0 or (a.shape[0] == 1 and self.R != 1):  # (shape (1,): broadcast, as Runner)
            return [x] * len(self.parts)
        if a.shape[0] != self.R:
            raise ValueError(
                f"{what} has {a.shape[0]} entries along its first axis; expected {self.R} (one per realisation) "
                "or a scalar"
            )
        return [a[f : f + n] for f, n in self.parts]

    def _call(self, name, *args, bar=None, **kwargs):
        pieces = [self._split(a, f"{name}'s argument {k + 1}") for k, a in enumerate(args)]
        kpieces = {k: self._split(v, f"{name}'s {k}") for k, v in kwargs.items()}
        payloads = [
            (name, tuple(p[w] for p in pieces), {k: v[w] for k, v in kpieces.items()}) for w in range(len(self.parts))
        ]
        return self._all("call", payloads, bar=bar)

    @staticmethod
    def _concat(parts):
        if parts and isinstance(parts[0], dict):
            return {k: ProcessRunner._concat([p[k] for p in parts]) for k in parts[0]}
        if parts and parts[0] is None:
            return None
        return np.concatenate([np.atleast_1d(p) for p in parts])

    # --- the Runner interface the engines use

    def init_velocities(self, kind="maxwellian", T=1.0, a2=0.0, velocities=None):
        want = (self.R, self.N, self.dim)  # the run's shape, not a worker's block's
        if velocities is not None and np.shape(velocities) != want:
            raise ValueError(f"saved velocities have shape {np.shape(velocities)}, expected {want}")
        self._call("init_velocities", kind, T, a2, velocities=velocities)

    def set_drive(self, x):
        self._call("set_drive", x)
        if self.thermostat.kind != "gaussian":  # the physical xi^2, as `Runner.xi2` (the energy balance reads it)
            self.xi2 = float(x)

    def start_stage(self):
        self._call("start_stage")

    def run_until(self, t_target, *, crossing=0, T_cross=None, n_stop=None, bar=None):
        self._call("run_until", t_target, crossing=crossing, T_cross=T_cross, n_stop=n_stop, bar=bar)

    def sync(self, t_sync=None, extra_var=None, crossing=0):
        return self._concat(self._call("sync", t_sync, extra_var=extra_var, crossing=crossing))

    def accepted(self):
        return self._concat(self._call("accepted"))

    def clear_stops(self):
        self._call("clear_stops")

    def rescale_to(self, T):
        self._call("rescale_to", T)

    def majorant_adaptations(self):
        return int(sum(self._call("majorant_adaptations")))

    def majorant_violations(self):
        return int(sum(self._call("majorant_violations")))

    def counts(self):
        c = self._call("counts")
        return int(sum(x[0] for x in c)), int(sum(x[1] for x in c))

    def velocities(self):
        return self._concat(self._call("velocities"))

    def state_bytes(self):
        return int(sum(self._call("state_bytes")))

    def cpu_seconds(self):
        """CPU seconds the workers have used so far, summed."""
        return float(sum(self._call("cpu_seconds")))

    def peak_rss(self):
        """(the workers' peak resident sets summed, its kind), as `bench` reports memory."""
        return int(sum(self._call("peak_rss"))), "worker processes' peak RSS (ru_maxrss), summed"

    def close(self):
        """Free this run's state in the workers, at the pool's next call (the workers stay for the next run)."""
        pool = getattr(self, "pool", None)
        if pool is not None and getattr(self, "id", None) is not None:
            pool.freed.append(self.id)
        self.pool = None

    def __del__(self):
        self.close()
