"""One DSMC run split into parts of disjoint realisations (granular_jax.dsmc.split, issue 12 item 4): on a
local Dask cluster of 2 workers it equals the one-process run realisation by realisation, a rerun after a
lost part computes only that part, and the runs it cannot split are refused in one line."""

import json
import os
import sys

import numpy as np
import pytest

from granular_jax import kovacs_programme
from granular_jax.cli import main
from granular_jax.dsmc import split
from granular_jax.dsmc.io import load_run
from granular_jax.dsmc.run import run_programme
from granular_jax.dsmc.split import part_ranges, run_split

TIMING_KEYS = {"wall_s"}  # tests/data/make_golden_cli.py: the only timing key of a kovacs result
CAL = {"c": 0.72, "c_err": 1e-3, "a2_steady": 0.06, "a2_steady_err": 1e-3}  # fixed: no calibration run
PROG = kovacs_programme("cooling", 0.0, temperature_change=0.5, tau_max=0.2, n_outputs=5, relax_tau=0.5)
RUN = dict(alpha=0.3, dim=2, particles=16, realisations=6, calibration=CAL, progress=False, n_boot=20)
# the same run through the command line (its calibration measured, tiny and uncached)
ARGV = (
    "kovacs --engine dsmc --alpha 0.3 --temperature-change 0.5 --tau-max 0.2 --outputs 5 --particles 16 "
    "--realisations 6 --calibration-realisations 4 --calibration-tau 1 --no-progress --json"
).split()


@pytest.fixture(scope="module")
def cluster():
    distributed = pytest.importorskip("distributed")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("GRANULAR_JAX_CORES_HINT", "0")  # single-threaded workers, as granular_jax.sweep.dask_client's
        # one cluster for the module: starting one costs ~10 s
        with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as c:
            yield c


def _untimed(d):
    return {k: v for k, v in d.items() if k not in TIMING_KEYS}


def _same_saved_runs(a, b):
    ra, rb = load_run(a), load_run(b)
    assert set(ra) == set(rb)
    for k in ra:
        if k != "header":  # every per-realisation array, bit for bit
            assert ra[k].dtype == rb[k].dtype and np.array_equal(ra[k], rb[k]), k
    ha, hb = ra["header"], rb["header"]
    ha["result"], hb["result"] = _untimed(ha["result"]), _untimed(hb["result"])
    assert ha == hb


def _count_parts(monkeypatch):
    """Let `run_split` record the (first, n) of every part it computes in this process: the list returned."""
    ran, real = [], split._run_part

    def counted(programme, kw, f, n, c):
        ran.append((f, n))
        return real(programme, kw, f, n, c)

    monkeypatch.setattr(split, "_run_part", counted)
    return ran


def test_part_ranges_tile_the_realisations():
    assert part_ranges(6, 3) == [(0, 2), (2, 2), (4, 2)]
    assert part_ranges(7, 3) == [(0, 3), (3, 2), (5, 2)]
    assert part_ranges(5, 5) == [(k, 1) for k in range(5)]


def test_dask_split_equals_the_one_process_run(cluster, tmp_path, monkeypatch, capsys):
    """Through the command line, on a given cluster's address and on the bare --dask's own local cluster:
    the JSON equal except timing, the saved runs equal array by array."""
    monkeypatch.setenv("GRANULAR_JAX_CACHE", "")  # the calibration is measured by each command, not cached
    one, parts = tmp_path / "one.npz", tmp_path / "split.npz"
    assert main([*ARGV, "--out", str(one)]) == 0
    d_one = json.loads(capsys.readouterr().out)
    argv = [*ARGV, "--out", str(parts), "--dask", cluster.scheduler_address, "--splits", "3"]
    assert main(argv) == 0
    d_split = json.loads(capsys.readouterr().out)
    assert _untimed(d_split) == _untimed(d_one)
    assert len(d_one["beta_minus_1"]) == 5 and d_one["complete"]  # a real curve, not an empty one
    _same_saved_runs(one, parts)
    assert len(os.listdir(f"{parts}.parts")) == 3
    # bare --dask: the command starts its own local cluster of --workers processes (~10 s more)
    bare = tmp_path / "bare.npz"
    assert main([*ARGV, "--out", str(bare), "--dask", "--workers", "2", "--splits", "3"]) == 0
    assert _untimed(json.loads(capsys.readouterr().out)) == _untimed(d_one)
    _same_saved_runs(one, bare)


def test_a_rerun_computes_only_the_missing_part(cluster, tmp_path, monkeypatch):
    """A killed worker leaves its part missing (or a temporary file cut short): the rerun computes that part
    alone, on the cluster and in this process, and pools the same run."""
    out = tmp_path / "run.npz"
    first = run_split(PROG, splits=3, out=str(out), scheduler="dask", dask_address=cluster.scheduler_address, **RUN)
    # the one-process run's result, its bootstrap errors of the extremum included (seeded: equal too)
    assert first.extremum["fit_status"] == "ok"
    assert _untimed(first.to_dict()) == _untimed(run_programme(PROG, **RUN).to_dict())
    folder = f"{out}.parts"
    names = sorted(os.listdir(folder))
    assert len(names) == 3
    stamp = {n: os.stat(os.path.join(folder, n)).st_mtime_ns for n in names}
    os.unlink(os.path.join(folder, names[1]))
    with open(os.path.join(folder, ".tmp-" + names[1]), "wb") as f:  # a write cut short by the kill
        f.write(b"PK\x03\x04 truncated")
    again = run_split(PROG, splits=3, out=str(out), scheduler="dask", dask_address=cluster.scheduler_address, **RUN)
    assert sorted(os.listdir(folder)) == names  # the temporary file dropped, the part back
    for n in (names[0], names[2]):
        assert os.stat(os.path.join(folder, n)).st_mtime_ns == stamp[n]  # not rewritten: not recomputed
    assert _untimed(again.to_dict()) == _untimed(first.to_dict())

    # the same in this process, counted: only the missing part runs
    ran = _count_parts(monkeypatch)
    os.unlink(os.path.join(folder, names[2]))
    serial = run_split(PROG, splits=3, out=str(out), **RUN)
    assert ran == [part_ranges(6, 3)[int(names[2].rsplit("-", 1)[1].split(".")[0])]]
    assert _untimed(serial.to_dict()) == _untimed(first.to_dict())
    # every part on disk: nothing runs
    run_split(PROG, splits=3, out=str(out), **RUN)
    assert len(ran) == 1


def _dies_on_part_two(programme, kw, first, n, c):
    """A part whose worker process dies (as under the OOM killer), the others as usual: sent to the workers
    by value (cloudpickle), since they cannot import this test module."""
    if first == part_ranges(6, 3)[1][0]:
        os._exit(1)
    return split._run_part(programme, kw, first, n, c)


def test_a_killed_worker_keeps_the_other_parts_and_the_rerun_computes_only_its_part(tmp_path, monkeypatch):
    """A real worker death, not a deleted file: the scheduler gives up on the part at once
    (allowed-failures 0, so no retries that would die too), the run fails with one line naming the part and
    what to do, the other parts are on disk, and the same call afterwards computes only the lost part."""
    distributed = pytest.importorskip("distributed")
    import cloudpickle
    import dask

    monkeypatch.setenv("GRANULAR_JAX_CORES_HINT", "0")
    cloudpickle.register_pickle_by_value(sys.modules[__name__])
    out = tmp_path / "run.npz"
    try:
        with dask.config.set({"distributed.scheduler.allowed-failures": 0}):
            with distributed.LocalCluster(
                n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
            ) as c:
                monkeypatch.setattr(split, "_run_part", _dies_on_part_two)
                with pytest.raises(split.SplitError, match=r"part 1 failed \(KilledWorker.*rerun the same command"):
                    run_split(PROG, splits=3, out=str(out), scheduler="dask", dask_address=c.scheduler_address, **RUN)
    finally:
        cloudpickle.unregister_pickle_by_value(sys.modules[__name__])
    monkeypatch.undo()  # the real part function again
    folder = f"{out}.parts"
    kept = sorted(os.listdir(folder))
    assert [n.rsplit("-", 1)[1] for n in kept] == ["0.npz", "2.npz"]  # part 1 lost, parts 0 and 2 stored
    ran = _count_parts(monkeypatch)
    again = run_split(PROG, splits=3, out=str(out), **RUN)
    assert ran == [part_ranges(6, 3)[1]]
    assert _untimed(again.to_dict()) == _untimed(run_programme(PROG, **RUN).to_dict())


def test_a_corrupted_part_file_is_refused_not_silently_recomputed(tmp_path):
    out = tmp_path / "run.npz"
    run_split(PROG, splits=2, out=str(out), **RUN)
    folder = f"{out}.parts"
    victim = os.path.join(folder, sorted(os.listdir(folder))[0])
    with open(victim, "r+b") as f:
        f.truncate(100)
    with pytest.raises(split.SplitError, match="corrupted part file .* delete it and rerun"):
        run_split(PROG, splits=2, out=str(out), **RUN)


@pytest.mark.parametrize(
    "extra, why",
    [
        ("--splits 3 --tau-w 0.5 --temperature-ratio 0.5", "reads its ensemble"),
        ("--splits 0", "splits must be an integer between 1 and the realisations (6)"),
        ("--splits 7", "splits must be an integer between 1 and the realisations (6)"),
        ("--dask --splits 3 --no-out", "--splits needs --out FILE"),
        ("--dask", "--dask needs --splits S"),
        ("--splits 3 --thermostat drag --drag 1", "--thermostat drag cannot be split"),
        ("--splits 3 --engine sonine", "need --engine dsmc"),
        ("--dask --workers 0 --splits 3", "--workers must be >= 1"),
    ],
)
def test_refusals_are_one_line_with_exit_2(tmp_path, capsys, extra, why):
    argv = [a for a in ARGV if a != "--temperature-change" and a != "0.5"]  # the window is the case's own
    extra = extra.split()
    if "--tau-w" not in extra:
        extra += ["--temperature-change", "0.5"]
    if "--no-out" in extra:
        extra.remove("--no-out")
    else:
        extra += ["--out", str(tmp_path / "x.npz")]
    assert main([*argv, *extra]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and why in err, err
    assert not os.path.exists(tmp_path / "x.npz.parts")  # refused before any work
