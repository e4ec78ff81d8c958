"""One DSMC run split into parts of disjoint realisations, run one after another or on a Dask cluster, pooled.

A realisation's trajectory depends only on (seed, r) (`first_realisation` offsets r; tests/test_sharding.py),
so parts [f_k, f_k + R_k) that tile [0, R) reproduce the one-process run realisation by realisation, and the
pooled result and saved run equal `run_programme`'s (timing aside) when the parts use its calibration: it is
measured once here, sized from the whole run, and shipped to every part.

Each finished part is written atomically to `<out>.parts/<key>-<k>.npz` (`key`: a hash of the run's settings,
seed, realisations, number of parts, programme and calibration), so rerunning the same command after a killed
worker or parent computes only the parts that are missing. A programme that reads its ensemble (the tau_w
window: T_s from the run's own mean T) is refused: each part would read its own ensemble.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import time
import zipfile

import numpy as np

from ..cluster import atomic_write as _atomic_write
from ..cluster import dask_client
from ..precision import float64
from ..programme import Programme, ProgrammeError, SavedState
from ..result import KovacsResult, to_json_value
from .io import run_settings, save_run
from .run import calibration_of, execute, finish
from .runner import Runner

__all__ = ["run_split", "part_ranges", "SplitError", "SCHEDULERS"]

SCHEDULERS = ("serial", "dask")
PART_FORMAT = "granular-jax-dsmc-part"
# record entries with one row per realisation (the rest, e.g. a time grid's output times, are shared by all)
_PER_REALISATION = ("T", "a2", "a3", "s", "gs2", "gq", "a2_start", "a3_start", "T_start", "t_end")


class SplitError(ValueError):
    """A part that failed or a part file that cannot be used; the message says what to do."""


def part_ranges(realisations: int, splits: int) -> list[tuple[int, int]]:
    """(first_realisation, realisations) of each part: `splits` blocks tiling [0, realisations), as even as
    possible (the first `realisations % splits` one larger)."""
    q, extra = divmod(int(realisations), int(splits))
    out, first = [], 0
    for k in range(int(splits)):
        n = q + (k < extra)
        out.append((first, n))
        first += n
    return out


@float64
def _run_part(programme, runner_kw, first, count, c):
    """One part on this process (a Dask worker's, or the parent's): its records, counts and final state."""
    runner = Runner(**runner_kw, realisations=count, first_realisation=first)
    t0 = time.perf_counter()
    records = execute(programme, runner, c)
    return {
        "records": records,
        "candidates": int(runner.candidates),
        "majorant_violations": runner.majorant_violations(),
        "majorant_adaptations": runner.majorant_adaptations(),
        "interrupted": bool(runner.interrupted),
        # in the run's dtype, as save_run writes it: the cast is the one-process run's
        "final_velocities": None if runner.interrupted else runner.velocities().astype(runner.np_dtype),
        "wall_s": time.perf_counter() - t0,
    }


def _part_bytes(part, key_doc, k, first, count) -> bytes:
    arrays, stages = {}, []
    for i, rec in enumerate(part["records"]):
        scalars = {}
        for name, v in rec.items():
            if isinstance(v, np.ndarray):
                arrays[f"stage{i}_{name}"] = v
            else:
                scalars[name] = v
        stages.append(scalars)
    if part["final_velocities"] is not None:
        arrays["final_velocities"] = part["final_velocities"]
    header = {
        "format": PART_FORMAT,
        "version": 1,
        "key": key_doc,
        "part": k,
        "first_realisation": first,
        "realisations": count,
        "stages": stages,
        **{n: part[n] for n in ("candidates", "majorant_violations", "majorant_adaptations", "interrupted", "wall_s")},
    }
    buf = io.BytesIO()
    np.savez(buf, header=np.array(json.dumps(to_json_value(header, nonfinite="string"))), **arrays)
    return buf.getvalue()


def _load_part(path, key_doc, k, first, count):
    try:
        with np.load(path, allow_pickle=False) as z:
            header = json.loads(str(z["header"]))
            arrays = {name: z[name] for name in z.files if name != "header"}
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as e:
        raise SplitError(
            f"corrupted part file {path} ({type(e).__name__}); delete it and rerun to recompute it"
        ) from None
    want = (PART_FORMAT, key_doc, k, first, count)
    have = tuple(header.get(n) for n in ("format", "key", "part", "first_realisation", "realisations"))
    if have != want:
        raise SplitError(f"part file {path} is not part {k} of this run; delete it and rerun to recompute it")
    records = []
    for i, scalars in enumerate(header["stages"]):
        rec = dict(scalars, T_s=float(scalars["T_s"]))  # (an infinite T_s is spelled "inf" in the header)
        prefix = f"stage{i}_"
        rec.update({n[len(prefix) :]: v for n, v in arrays.items() if n.startswith(prefix)})
        records.append(rec)
    part = {n: header[n] for n in ("candidates", "majorant_violations", "majorant_adaptations", "interrupted")}
    return dict(part, records=records, final_velocities=arrays.get("final_velocities"))


def _same(a, b):
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return np.array_equal(a, b, equal_nan=True)
    return json.dumps(to_json_value(a, nonfinite="string")) == json.dumps(to_json_value(b, nonfinite="string"))


def _pool_records(parts):
    """The one-process run's records from the parts' (in realisation order): per-realisation entries
    concatenated, the shared ones (names, T_s, a time grid's output times) checked equal."""
    if len({len(p["records"]) for p in parts}) != 1:
        raise ValueError("the parts ran different numbers of stages: not parts of one run")
    pooled = []
    for i, recs in enumerate(zip(*(p["records"] for p in parts))):
        rec = {}
        for name, v in recs[0].items():
            vals = [r.get(name) for r in recs]
            if name in _PER_REALISATION or (name == "t" and np.ndim(v) == 2):  # an s grid: per-realisation times
                rec[name] = None if any(x is None for x in vals) else np.concatenate(vals, axis=0)
            elif all(_same(v, w) for w in vals[1:]):
                rec[name] = v
            else:
                raise ValueError(f"the parts differ in {name!r} of stage {i}: not parts of one run")
        pooled.append(rec)
    return pooled


class _PooledRunner:
    """The parent's `Runner` (the run's settings, checked once; R the whole run's) with the parts' counts and
    final state: what `kovacs_result` and `save_run` read of a runner."""

    def __init__(self, runner, parts):
        self._runner = runner
        self.candidates = sum(int(p["candidates"]) for p in parts)
        self.interrupted = any(bool(p["interrupted"]) for p in parts)
        self._violations = sum(int(p["majorant_violations"]) for p in parts)
        self._adaptations = sum(int(p["majorant_adaptations"]) for p in parts)
        v = [p["final_velocities"] for p in parts]
        self._velocities = None if any(x is None for x in v) else np.concatenate(v, axis=0)

    def __getattr__(self, name):
        return getattr(self._runner, name)

    def majorant_violations(self):
        return self._violations

    def majorant_adaptations(self):
        return self._adaptations

    def velocities(self):
        return self._velocities


def _check_split(programme, splits, scheduler, realisations, thermostat, out):
    if not isinstance(programme, Programme):
        raise ProgrammeError("programme must be a granular_jax.programme.Programme")
    if scheduler not in SCHEDULERS:
        raise ValueError(f"scheduler must be one of {', '.join(SCHEDULERS)}, got {scheduler!r}")
    if out is None:
        raise ValueError("a split run needs --out FILE (its parts are saved beside it, in FILE.parts)")
    if isinstance(splits, bool) or int(splits) != splits or not 1 <= splits <= int(realisations):
        raise ValueError(f"splits must be an integer between 1 and the realisations ({realisations}), got {splits}")
    if programme.reads_ensemble:
        raise ProgrammeError(
            "this programme reads its ensemble (the tau_w window sets T_s from the run's own mean T), so each "
            "part would read only its own realisations: run it in one process, or use --temperature-change"
        )
    if isinstance(programme.initial, SavedState):
        raise ProgrammeError("a run that starts from a saved state cannot be split (the parts would each need a slice)")
    if thermostat is not None and getattr(thermostat, "kind", "white") == "drag":
        raise ProgrammeError(
            "a run with --thermostat drag cannot be split (it calibrates each drive's T_s during the run)"
        )


@float64
def run_split(
    programme: Programme,
    *,
    splits,
    out,
    scheduler="serial",
    dask_address=None,
    n_workers=2,
    alpha,
    dim,
    particles,
    realisations,
    key_seed=0,
    dtype="float32",
    scheme="lazy",
    calibration=None,
    calibration_realisations=None,
    calibration_tau=None,
    chunk=20000,
    progress=None,
    n_boot=100,
    group_size=None,
    candidates_per_step=None,
    thermostat=None,
    control_variates=True,
    start_control=True,
) -> KovacsResult:
    """`run_programme(programme, ...)` run as `splits` parts of disjoint realisations, pooled; saved to `out`.

    `scheduler`: "serial" (the parts one after another in this process) or "dask" (a `distributed.Client`
    at `dask_address`, or a `LocalCluster` of `n_workers` single-threaded processes when it is None). The
    other arguments are `run_programme`'s. The calibration is measured (or taken from `calibration`) once,
    here, for the whole run. Finished parts are kept in `<out>.parts/` and reused by a rerun of the same
    run; the pooled result and `out` equal `run_programme`'s, realisation by realisation (timing aside).
    Refused: a programme that reads its ensemble, a saved initial state, the drag thermostat.
    """
    _check_split(programme, splits, scheduler, realisations, thermostat, out)
    splits = int(splits)
    runner_kw = dict(
        alpha=alpha,
        dim=dim,
        particles=particles,
        seed=key_seed,
        dtype=dtype,
        scheme=scheme,
        chunk=chunk,
        group_size=group_size,
        candidates_per_step=candidates_per_step,
        thermostat=thermostat,
    )
    # the whole run's runner: checks every setting once, before any work, and sizes the calibration
    runner = Runner(**runner_kw, realisations=realisations, progress=progress)
    runner_kw.update(alpha=runner.alpha, thermostat=runner.thermostat, candidates_per_step=runner.block)
    cal, c, _ = calibration_of(runner, calibration, calibration_realisations, calibration_tau)
    key_doc = {
        "settings": run_settings(runner),
        "splits": splits,
        "programme": programme.to_dict(),
        "calibration": None if cal is None else {k: cal[k] for k in ("c", "c_err", "a2_steady", "a2_steady_err")},
    }
    key_doc = to_json_value(key_doc, nonfinite="string")  # as it reads back from a part file
    key = hashlib.sha1(json.dumps(key_doc, sort_keys=True).encode()).hexdigest()[:16]
    folder = f"{out}.parts"
    os.makedirs(folder, exist_ok=True)
    for entry in os.scandir(folder):  # temporary files of writes cut short by a kill: never parts
        if entry.name.startswith(".tmp-"):
            os.unlink(entry.path)
    ranges = part_ranges(runner.R, splits)
    paths = [os.path.join(folder, f"{key}-{k}.npz") for k in range(splits)]
    parts = [_load_part(p, key_doc, k, *ranges[k]) if os.path.exists(p) else None for k, p in enumerate(paths)]
    todo = [k for k in range(splits) if parts[k] is None]

    def store(k, part):
        if part["interrupted"]:  # stopped between outputs (Ctrl-C): not a finished part, recomputed next time
            raise KeyboardInterrupt
        _atomic_write(paths[k], _part_bytes(part, key_doc, k, *ranges[k]))
        parts[k] = part

    t_start = time.perf_counter()
    if scheduler == "serial":
        for k in todo:
            store(k, _run_part(programme, dict(runner_kw, progress=progress), *ranges[k], c))
    elif todo:
        with dask_client(dask_address, n_workers) as client:
            from distributed import as_completed

            kw = dict(runner_kw, progress=False)  # no bars from the workers
            futures = {client.submit(_run_part, programme, kw, *ranges[k], c, pure=False): k for k in todo}
            failed = None
            for fut in as_completed(futures):
                try:
                    store(futures[fut], fut.result())
                except Exception as e:  # the other parts are still stored; the first failure is raised after
                    failed = failed or (futures[fut], e)
            if failed is not None:
                k, e = failed
                if isinstance(e, ValueError):  # bad input, found by the part (e.g. the programme's checks)
                    raise e
                # a lost worker (KilledWorker) or a crash: one line, and what to do
                msg = str(e).strip().splitlines()[0] if str(e).strip() else ""
                raise SplitError(
                    f"part {k} failed ({type(e).__name__}: {msg}); the finished parts are saved in {folder}: "
                    "rerun the same command to compute the rest"
                ) from e
    wall = time.perf_counter() - t_start
    pooled = _PooledRunner(runner, parts)
    records = _pool_records(parts)
    result, cal = finish(
        programme,
        pooled,
        records,
        cal,
        n_boot=n_boot,
        wall=wall,
        control_variates=control_variates,
        start_control=start_control,
    )
    save_run(out, programme=programme, runner=pooled, records=records, calibration=cal, result=result)
    return result
