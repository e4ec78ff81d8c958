"""Parameter sweeps of the Kovacs programme that survive interruptions and failures.

A sweep is a grid over alpha, R (temperature ratio), the window (tau_w or F),
N and realisations, run with one engine. Its folder holds:

- `sweep.json`: the definition (grid, engine, seed, package and JAX versions);
- `points/<id>.json`: one file per finished point, written atomically
  (temporary file + `os.replace`), holding its result or its error;
- `sweep.nc`: all points as an xarray Dataset (netCDF), rebuilt atomically
  after every run, with dimensions (point, tau) and the full programme of each
  point as JSON.

Rerunning the same command resumes: points already on disk are skipped, so an
interrupted sweep loses at most the points in flight and never duplicates one.
A point that raises is recorded with its error and the others go on. Points
are independent (each is a pure function of its spec and the seed), so a Dask
cluster gives the same numbers as the serial loop.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import os
import platform
import traceback
from dataclasses import dataclass

import numpy as np

from .cluster import atomic_write as _atomic_write
from .cluster import dask_client
from .precision import float64
from .programme import default_temperature_change, default_temperature_ratio
from .result import to_json_value

__all__ = ["SweepSpec", "run_sweep", "load_sweep", "evaluate_point", "SweepError", "point_id"]

FORMAT = "granular-jax-sweep"
FORMAT_VERSION = 1


class SweepError(ValueError):
    """A sweep folder or file that cannot be used; the message says why and what to do."""


@dataclass(frozen=True)
class SweepSpec:
    engine: str
    alphas: tuple[float, ...]
    protocol: str = "cooling"
    temperature_ratios: tuple[float, ...] = (default_temperature_ratio("cooling"),)
    tau_ws: tuple[float, ...] | None = None
    temperature_changes: tuple[float, ...] | None = (default_temperature_change("cooling"),)
    particles: tuple[int, ...] = (0,)
    realisations: tuple[int, ...] = (0,)
    dim: int = 2
    tau_max: float = 3.0
    outputs: int = 61
    seed: int = 0
    dtype: str = "float32"
    calibration_realisations: int | None = None  # DSMC: size of the T_s calibration run (engine default if None)
    calibration_tau: float | None = None
    thermostat: str = "white"  # issue 14: the bath; white points keep the ids they had before it existed
    drag: float = 0.0

    def __post_init__(self):
        if self.engine not in ENGINES:
            raise SweepError(f"engine must be {', '.join(ENGINES)}, got {self.engine!r}")
        from .thermostats import check_thermostat

        try:
            check_thermostat(self.thermostat, self.drag)
        except ValueError as e:
            raise SweepError(str(e)) from None
        if (self.tau_ws is None) == (self.temperature_changes is None):
            raise SweepError("give exactly one of tau-w or temperature-change values")
        if self.engine == "dsmc" and (min(self.particles) < 2 or min(self.realisations) < 1):
            raise SweepError("a dsmc sweep needs --particles >= 2 and --realisations >= 1")
        if self.outputs < 2:
            raise SweepError(f"outputs must be >= 2, got {self.outputs}")

    def to_dict(self):
        d = {k: (list(v) if isinstance(v, tuple) else v) for k, v in self.__dict__.items()}
        if self.thermostat == "white":  # a white sweep's manifest stays that of before issue 14 (resumable)
            d.pop("thermostat"), d.pop("drag")
        return _json_safe(d)

    @staticmethod
    def from_dict(d):
        d = dict(d)
        for k in ("alphas", "temperature_ratios", "tau_ws", "temperature_changes", "particles", "realisations"):
            if d.get(k) is not None:
                d[k] = tuple(math.inf if x is None else x for x in d[k])
        return SweepSpec(**d)

    def points(self):
        windows = (
            [("tau_w", w) for w in self.tau_ws]
            if self.tau_ws is not None
            else [("temperature_change", f) for f in self.temperature_changes]
        )
        Ns = self.particles if self.engine == "dsmc" else (0,)
        Ms = self.realisations if self.engine == "dsmc" else (0,)
        for a, R, (wk, wv), N, M in itertools.product(self.alphas, self.temperature_ratios, windows, Ns, Ms):
            yield {
                "engine": self.engine,
                "alpha": float(a),
                "dim": self.dim,
                "protocol": self.protocol,
                "temperature_ratio": float(R),
                "window": wk,
                "window_value": float(wv),
                "particles": int(N),
                "realisations": int(M),
                "tau_max": float(self.tau_max),
                "outputs": int(self.outputs),
                "seed": int(self.seed),
                "dtype": self.dtype,
                "calibration_realisations": self.calibration_realisations,
                "calibration_tau": self.calibration_tau,
                # the bath only where it is not white: white point ids stay those of before issue 14
                **({} if self.thermostat == "white" else {"thermostat": self.thermostat, "drag": float(self.drag)}),
            }


def _json_safe(x):
    # the one encoder, with the sweep's spelling of inf (point ids hash it: kept for stable ids)
    return to_json_value(x, nonfinite="string")


def _bath(point):
    from .thermostats import Thermostat

    return Thermostat(point.get("thermostat", "white"), point.get("drag", 0.0))


def _run_deterministic(prog, point):
    from .kovacs import run_programme

    return run_programme(prog, alpha=point["alpha"], dim=point["dim"], engine=point["engine"], thermostat=_bath(point))


def _run_dsmc(prog, point):
    from . import dsmc

    return dsmc.run_programme(
        prog,
        alpha=point["alpha"],
        dim=point["dim"],
        particles=point["particles"],
        realisations=point["realisations"],
        key_seed=point["seed"],
        dtype=point["dtype"],
        calibration_realisations=point.get("calibration_realisations"),
        calibration_tau=point.get("calibration_tau"),
        progress=False,
        thermostat=_bath(point),
    )


# the one place where a sweep's engine name picks how a point is run: (programme, point) -> KovacsResult
ENGINES = {"theory": _run_deterministic, "sonine": _run_deterministic, "dsmc": _run_dsmc}


def point_id(point: dict) -> str:
    return hashlib.sha1(json.dumps(_json_safe(point), sort_keys=True).encode()).hexdigest()[:16]


@float64
def evaluate_point(point: dict) -> dict:
    """Run one point; never raises: an error is returned as {"status": "error", ...}."""
    try:
        from .programme import kovacs_programme

        kw = (
            {"tau_w": point["window_value"]}
            if point["window"] == "tau_w"
            else {"temperature_change": point["window_value"]}
        )
        prog = kovacs_programme(
            point["protocol"], point["temperature_ratio"], tau_max=point["tau_max"], n_outputs=point["outputs"], **kw
        )
        res = ENGINES[point["engine"]](prog, point)
        out = {"status": "ok", "result": res.to_dict(), "programme": prog.to_dict()}
    except Exception as e:  # recorded, not raised: one bad point must not stop the sweep
        out = {
            "status": "error",
            "error": f"{type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''}",
            "traceback": traceback.format_exc(limit=5),
        }
    out["point"] = _json_safe(point)
    return out


def _versions():
    import jax

    from . import __version__

    return {"granular_jax": __version__, "jax": jax.__version__, "python": platform.python_version()}


def _read_point(path):
    try:
        with open(path) as f:
            rec = json.load(f)
        if rec.get("status") not in ("ok", "error") or "point" not in rec:
            raise ValueError("missing fields")
        return rec
    except (ValueError, OSError) as e:
        raise SweepError(f"corrupted point file {path} ({e}); delete it and rerun to recompute that point") from None


def _open_folder(folder, spec: SweepSpec):
    os.makedirs(os.path.join(folder, "points"), exist_ok=True)
    # Temporary files of writes cut short by a kill: never results, safe to drop.
    for entry in os.scandir(os.path.join(folder, "points")):
        if entry.name.startswith(".tmp-"):
            os.unlink(entry.path)
    manifest = os.path.join(folder, "sweep.json")
    want = {"format": FORMAT, "format_version": FORMAT_VERSION, "spec": spec.to_dict()}
    if os.path.exists(manifest):
        try:
            with open(manifest) as f:
                have = json.load(f)
        except ValueError:
            raise SweepError(f"{manifest} is not a granular-jax sweep manifest (unreadable JSON)") from None
        if have.get("format") != FORMAT:
            raise SweepError(f"{manifest} is not a granular-jax sweep manifest")
        if have.get("spec") != want["spec"]:
            raise SweepError(
                f"{folder} holds a different sweep; use a new --out folder or the same parameters to resume"
            )
    else:
        want["versions"] = _versions()
        _atomic_write(manifest, json.dumps(want, indent=1).encode())


@float64
def run_sweep(
    spec: SweepSpec,
    folder: str,
    *,
    scheduler: str = "serial",
    dask_address: str | None = None,
    n_workers: int = 2,
    progress: bool = True,
):
    """Run (or resume) a sweep into `folder`; returns the xarray Dataset of all points.

    `scheduler`: "serial", or "dask" (a `distributed.Client` at `dask_address`,
    or a `LocalCluster` of `n_workers` processes when no address is given).
    """
    _open_folder(folder, spec)
    todo = []
    for p in spec.points():
        path = os.path.join(folder, "points", point_id(p) + ".json")
        if os.path.exists(path):
            _read_point(path)  # fail loudly on a corrupted file rather than silently recompute
            continue
        todo.append(p)

    def store(rec):
        path = os.path.join(folder, "points", point_id(rec["point_raw"]) + ".json")
        rec = {k: v for k, v in rec.items() if k != "point_raw"}
        _atomic_write(path, json.dumps(rec).encode())

    def run_one(p):
        rec = evaluate_point(p)
        rec["point_raw"] = p
        return rec

    try:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(todo), desc="sweep", disable=not progress or not todo)
        if scheduler == "serial":
            for p in todo:
                store(run_one(p))
                bar.update()
        elif scheduler == "dask":
            with dask_client(dask_address, n_workers) as client:  # (a one-line error without Dask)
                from distributed import as_completed

                futures = client.map(evaluate_point, todo, pure=False)
                for fut, p in zip(futures, todo):
                    fut.point = p
                for fut in as_completed(futures):
                    rec = fut.result()
                    rec["point_raw"] = fut.point
                    store(rec)
                    bar.update()
        else:
            raise SweepError(f"scheduler must be serial or dask, got {scheduler!r}")
        bar.close()
    finally:
        # Whatever finished is on disk; the combined file reflects it even after an interrupt.
        if any(not e.name.startswith(".tmp-") for e in os.scandir(os.path.join(folder, "points"))):
            ds = _combine(folder, spec)
            _write_dataset(ds, os.path.join(folder, "sweep.nc"))
    return load_sweep(os.path.join(folder, "sweep.nc"))


def _combine(folder, spec):
    import xarray as xr

    recs = []
    for p in spec.points():
        path = os.path.join(folder, "points", point_id(p) + ".json")
        if os.path.exists(path):
            recs.append((p, _read_point(path)))
    n_tau = spec.outputs
    tau = np.linspace(0.0, spec.tau_max, n_tau)
    P = len(recs)

    def col(key, dtype=float):
        return np.asarray([r[0][key] for r in recs], dtype=dtype)

    bm1 = np.full((P, n_tau), np.nan)
    bm1e = np.full((P, n_tau), np.nan)
    a2 = np.full((P, n_tau), np.nan)
    a2e = np.full((P, n_tau), np.nan)
    ext_tau, ext_val, ext_err, A2i, A2ie = (np.full(P, np.nan) for _ in range(5))
    status, error, programme = [], [], []
    for i, (_p, rec) in enumerate(recs):
        status.append(rec["status"])
        error.append(rec.get("error", ""))
        programme.append(json.dumps(rec.get("programme")))
        if rec["status"] != "ok":
            continue
        r = rec["result"]
        nan = lambda v: np.nan if v is None else v  # noqa: E731
        bm1[i] = [nan(v) for v in r["beta_minus_1"]]
        a2[i] = [nan(v) for v in r["a2"]]
        if "beta_minus_1_err" in r:
            bm1e[i] = [nan(v) for v in r["beta_minus_1_err"]]
        if "a2_err" in r:
            a2e[i] = [nan(v) for v in r["a2_err"]]
        ex = r["extremum"]
        ext_tau[i], ext_val[i] = nan(ex.get("tau")), nan(ex.get("beta_minus_1"))
        ext_err[i] = nan(ex.get("beta_minus_1_err"))
        A2i[i], A2ie[i] = nan(r.get("A2_ini")), nan(r.get("A2_ini_err"))
    man = json.load(open(os.path.join(folder, "sweep.json")))
    ds = xr.Dataset(
        {
            "beta_minus_1": (("point", "tau"), bm1),
            "beta_minus_1_err": (("point", "tau"), bm1e),
            "a2": (("point", "tau"), a2),
            "a2_err": (("point", "tau"), a2e),
            "extremum_tau": ("point", ext_tau),
            "extremum_beta_minus_1": ("point", ext_val),
            "extremum_beta_minus_1_err": ("point", ext_err),
            "A2_ini": ("point", A2i),
            "A2_ini_err": ("point", A2ie),
            "status": ("point", np.asarray(status, dtype=object).astype(str)),
            "error": ("point", np.asarray(error, dtype=object).astype(str)),
            "programme": ("point", np.asarray(programme, dtype=object).astype(str)),
        },
        coords={
            "tau": tau,
            "point": np.arange(P),
            "alpha": ("point", col("alpha")),
            "temperature_ratio": ("point", col("temperature_ratio")),
            "window_value": ("point", col("window_value")),
            "particles": ("point", col("particles", int)),
            "realisations": ("point", col("realisations", int)),
        },
        attrs={
            "format": FORMAT,
            "format_version": FORMAT_VERSION,
            "engine": spec.engine,
            "protocol": spec.protocol,
            "window": "tau_w" if spec.tau_ws is not None else "temperature_change",
            "dim": spec.dim,
            "seed": spec.seed,
            "thermostat": spec.thermostat,
            "drag": spec.drag,
            "spec": json.dumps(spec.to_dict()),
            "versions": json.dumps(man.get("versions", {})),
            "n_points_planned": len(list(spec.points())),
        },
    )
    return ds


def _write_dataset(ds, path):
    data = ds.to_netcdf(engine="scipy")  # netCDF3 bytes: standard, readable by any netCDF tool
    _atomic_write(path, bytes(data))


def load_sweep(path):
    """Open a sweep's `sweep.nc` (or its folder) as an xarray Dataset; clear error if it is not one."""
    import xarray as xr

    if os.path.isdir(path):
        path = os.path.join(path, "sweep.nc")
    if not os.path.exists(path):
        raise SweepError(f"{path} does not exist")
    try:
        ds = xr.open_dataset(path, engine="scipy").load()
    except Exception as e:
        raise SweepError(
            f"{path} is not a readable netCDF file ({type(e).__name__}); is it a granular-jax sweep.nc?"
        ) from None
    if ds.attrs.get("format") != FORMAT:
        raise SweepError(f"{path} is a netCDF file but not a granular-jax sweep (attribute format != {FORMAT!r})")
    return ds
