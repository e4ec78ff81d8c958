"""Worker processes behind the Runner's interface (issue 11, `granular_jax.dsmc.processes`).

A run split over pinned single-device worker processes must be bit-identical, realisation by realisation and in
its ensemble means, to the one-process run; errors come back with their type and one line; Ctrl-C stops every
worker at its next chunk and raises KeyboardInterrupt, after which the runner still answers.
"""

import _thread
import threading
import time

import jax
import numpy as np
import pytest
from test_sharding import CAL, ONE, _programme  # noqa: I001 - the programme with every engine path

from granular_jax.cores import available_cores
from granular_jax.dsmc import run_programme
from granular_jax.dsmc.processes import MIN_WORK, ProcessRunner, default_processes, make_runner
from granular_jax.dsmc.run import execute
from granular_jax.dsmc.runner import Runner
from granular_jax.programme import Drive, Duration, Programme, Stage, SteadyState

KW = dict(alpha=0.3, dim=2, particles=32, seed=3, chunk=41, progress=False)


# kicks over workers in the slow suite (~12 s); the sharded loop's kicks stay in tests/test_sharding.py
@pytest.mark.parametrize("scheme", ["lazy", pytest.param("kicks", marks=pytest.mark.slow)])
def test_workers_bit_identical_to_one_process(scheme):
    # 7 realisations over 2 workers (4 + 3): a crossing, a rescale, outputs and a Gaussian kick
    one = Runner(devices=ONE, realisations=7, scheme=scheme, **KW)
    rec1 = execute(_programme(), one, 0.72)
    pool = ProcessRunner(processes=2, realisations=7, scheme=scheme, **KW)
    rec2 = execute(_programme(), pool, 0.72)
    assert pool.processes == 2 and len(pool.devices) == 2
    for a, b in zip(rec1, rec2):
        for k in ("T", "a2", "a3", "s", "gs2", "t_end", "a2_start"):
            np.testing.assert_array_equal(a[k], b[k], err_msg=f"{a['name']} {k}")
    np.testing.assert_array_equal(one.velocities(), pool.velocities())
    assert one.counts() == pool.counts() and one.candidates == pool.candidates
    assert one.majorant_violations() == pool.majorant_violations()
    np.testing.assert_array_equal(one.T, pool.T)
    np.testing.assert_array_equal(one.t0, pool.t0)


def test_run_programme_with_workers_equals_one_process():
    p = Programme(
        SteadyState(T_s=1.0, relax_tau=0.2),
        (Stage(Drive(0.5), Duration(tau=0.3), outputs=(0.1, 0.2, 0.3), name="final"),),
    )
    kw = dict(alpha=0.3, dim=2, particles=16, realisations=6, key_seed=5, calibration=CAL, progress=False, n_boot=5)
    a = run_programme(p, processes=1, **kw)
    b = run_programme(p, processes=2, **kw)
    for k in ("beta_minus_1", "beta_minus_1_err", "a2", "T"):
        np.testing.assert_array_equal(getattr(a, k), getattr(b, k), err_msg=k)
    assert a.meta["candidates"] == b.meta["candidates"]


def test_worker_errors_come_back_typed_and_the_runner_goes_on():
    pool = ProcessRunner(processes=2, realisations=4, **KW)
    with pytest.raises(ValueError, match=r"saved velocities have shape \(4, 5, 2\), expected \(4, 32, 2\)"):
        pool.init_velocities(velocities=np.zeros((4, 5, 2)))  # the run's shapes, not a worker's block's
    pool.init_velocities("maxwellian", T=1.0)  # the workers are still there
    pool.set_drive(1.0)
    pool.start_stage()
    with pytest.raises(ValueError, match="run_until's argument 1 has 3 entries along its first axis; expected 4"):
        pool.run_until(np.full(3, 0.1))
    pool.run_until(jax.numpy.full(4, 0.05))  # a JAX array over the realisations is split like a NumPy one
    pool.run_until(0.1)
    assert pool.sync(0.1)["T"].shape == (4,)


def test_second_ctrl_c_kills_the_workers_at_once():
    from granular_jax.dsmc import processes

    # chunks of 10^7 iterations: the first Ctrl-C's stop (at the next chunk) cannot come before the second
    pool = ProcessRunner(processes=2, realisations=4, **{**KW, "chunk": 10**7})
    pool.init_velocities("maxwellian", T=1.0)
    pool.set_drive(1.0)
    pool.start_stage()
    pool.run_until(0.01)
    procs = list(pool.pool.procs)
    threading.Timer(1.0, _thread.interrupt_main).start()
    threading.Timer(1.5, _thread.interrupt_main).start()
    with pytest.raises(KeyboardInterrupt):
        pool.run_until(1e9)
    for p in procs:  # the pool was discarded and its workers killed
        assert p.wait(timeout=10) is not None
    assert all(p is not pool.pool for p in processes._POOLS.values())
    with pytest.raises(KeyboardInterrupt):  # the lost runner answers nothing more (no "worker died" error)
        pool.majorant_violations()
    # the interpreter then re-raises instead of keeping the run (whose finishing queries would reach dead workers):
    # the CLI says "interrupted", exit 130, rather than a false "worker died" error
    from types import SimpleNamespace

    from granular_jax.dsmc.backend import DSMCEngine

    assert DSMCEngine.interrupt(SimpleNamespace(runner=pool), {}) is False
    fresh = ProcessRunner(processes=2, realisations=4, **KW)  # the next run starts new workers
    fresh.init_velocities("maxwellian", T=1.0)
    assert fresh.counts() == (0, 0)


def test_ctrl_c_stops_every_worker_and_raises():
    pool = ProcessRunner(processes=2, realisations=4, **{**KW, "chunk": 200})
    pool.init_velocities("maxwellian", T=1.0)
    pool.set_drive(1.0)
    pool.start_stage()
    pool.run_until(0.01)  # compiles the loop in the workers first
    threading.Timer(1.5, _thread.interrupt_main).start()
    t0 = time.perf_counter()
    with pytest.raises(KeyboardInterrupt):
        pool.run_until(1e9)  # would run for hours
    assert time.perf_counter() - t0 < 30
    cand, acc = pool.counts()  # every worker answers again, stopped between chunks
    assert cand > 0 and acc > 0
    assert np.all(pool.sync(None)["T"] > 0)


def test_default_processes_and_refusals(monkeypatch):
    monkeypatch.delenv("GRANULAR_JAX_PROCESSES", raising=False)
    assert default_processes(4, 32) == 1  # a small run stays in this process
    assert default_processes(1000, 1024, devices=ONE) == 1  # explicit devices: this process
    if jax.default_backend() == "cpu":  # a large run: one worker per core
        assert default_processes(1000, 1024) == min(available_cores(), 500)
    assert default_processes(MIN_WORK // 1024 - 1, 1024) == 1
    monkeypatch.setenv("GRANULAR_JAX_PROCESSES", "1")
    assert default_processes(10**4, 10**4) == 1
    monkeypatch.setenv("GRANULAR_JAX_PROCESSES", "two")
    with pytest.raises(ValueError, match="GRANULAR_JAX_PROCESSES must be an integer"):
        default_processes(10, 10)
    monkeypatch.delenv("GRANULAR_JAX_PROCESSES")
    with pytest.raises(ValueError, match="processes must be an integer >= 1"):
        make_runner(processes=0, realisations=4, **KW)
    with pytest.raises(ValueError, match="devices and processes"):
        make_runner(processes=2, devices=ONE, realisations=4, **KW)
    assert isinstance(make_runner(processes=1, realisations=4, **KW), Runner)


@pytest.mark.parametrize("dim,N", [(3, 64), pytest.param(2, 64, marks=pytest.mark.slow)])  # disks: slow suite (~19 s)
def test_default_block_bit_identical_over_workers_and_realisation_counts(dim, N):
    # at the default K (spheres K = 1, disks K = 8 from N = 512): one device, two workers, and the same
    # realisations among more, with a synchronisation between (its moments must not depend on R either)
    def go(r):
        r.init_velocities("maxwellian", T=1.0)
        r.set_drive(1.0)
        r.start_stage()
        T = []
        for k in (1, 2):
            r.run_until(0.2 * k)
            T.append(r.sync(0.2 * k)["T"])
        return np.array(T), r.velocities()

    kw = dict(alpha=0.3, dim=dim, particles=N, realisations=40, seed=2, progress=False)
    (a, va), (b, vb) = go(Runner(devices=ONE, **kw)), go(ProcessRunner(processes=2, **kw))
    c, vc = go(Runner(devices=ONE, **{**kw, "realisations": 70}))
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(va, vb)
    np.testing.assert_array_equal(a, c[:, :40])
    np.testing.assert_array_equal(va, vc[:40])


def test_a_run_on_explicit_devices_calibrates_on_them(monkeypatch, tmp_path):
    # GRANULAR_JAX_PROCESSES=2 makes worker processes the automatic choice even for this small run; a run given
    # devices= must not start them, neither for itself nor for its calibration
    from granular_jax.dsmc import calibration

    monkeypatch.setenv("GRANULAR_JAX_PROCESSES", "2")
    monkeypatch.setenv("GRANULAR_JAX_CACHE", str(tmp_path))
    made = []
    real = calibration.make_runner

    def spy(**kw):
        r = real(**kw)
        made.append(type(r).__name__)
        return r

    monkeypatch.setattr(calibration, "make_runner", spy)
    p = Programme(SteadyState(T_s=1.0, relax_tau=0.1), (Stage(Drive(0.5), Duration(tau=0.2), outputs=(0.1, 0.2)),))
    kw = dict(alpha=0.3, dim=2, particles=16, realisations=4, progress=False, n_boot=5)
    run_programme(p, devices=ONE, calibration_realisations=4, calibration_tau=0.5, **kw)
    assert made == ["Runner"]
