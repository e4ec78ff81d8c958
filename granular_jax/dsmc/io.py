"""Save and load a DSMC run: one self-describing `.npz` file.

Layout (numpy `.npz`, readable with `numpy.load(path, allow_pickle=False)`):

- `header`: a 0-d unicode array holding JSON: {"format": "granular-jax-dsmc-run", "version": 1,
  "programme": Programme.to_dict(), "settings": {alpha, dim, particles, realisations, seed, dtype,
  scheme}, "calibration": {...}, "stages": [{"name", "T_s", "outputs"}], "result": KovacsResult.to_dict(),
  "arrays": {name: description}}.
- per stage k with outputs: `stage{k}_t` (K,) physical time from the stage start per output
  ((R, K), each realisation's own time, for a grid in collisions per particle s),
  `stage{k}_T` (R, K) per-realisation temperature, `stage{k}_a2` (R, K) per-realisation a2
  estimator, `stage{k}_a3` (R, K) per-realisation a3 estimator (`observables`, a3-def; absent from
  files written before it was measured: those still load, without a3), `stage{k}_s` (R, K) collisions
  per particle since the stage start.
- `final_velocities` (R, N, d) physical velocities at the end of the run (float32 or float64):
  read back by `SavedState(path)` as an initial state (absent when the run was interrupted).
"""

from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np

from .. import theory
from ..result import to_json_value

__all__ = [
    "save_run",
    "run_settings",
    "load_run",
    "load_runs_pooled",
    "experiment_key",
    "load_state",
    "FORMAT",
    "KurtosisDecay",
    "kurtosis_decay",
    "decay_from_saved_run",
    "decay_from_saved_runs",
]

FORMAT = "granular-jax-dsmc-run"


def save_run(path, *, programme, runner, records, calibration, result=None):
    arrays = {}
    desc = {}
    stages = []
    for k, rec in enumerate(records):
        stages.append(
            {"name": rec["name"], "T_s": rec["T_s"], "outputs": int(np.size(rec["t"])), "xi2": rec.get("xi2")}
        )
        if np.size(rec["t"]):
            for name in ("t", "T", "a2", "a3", "s", "gs2", "gq", "T_start"):
                if rec.get(name) is not None:  # a3: records of engines that measure it; gs2 ...: the DSMC's
                    arrays[f"stage{k}_{name}"] = np.asarray(rec[name])
            if rec.get("gq") is not None:
                desc[f"stage{k}_gs2"] = (
                    "per-realisation sum of (g.sigma_hat)^2 over each output interval's collisions (R, K)"
                )
                desc[f"stage{k}_gq"] = (
                    "per-realisation sum of |g|^3/g_max over each output interval's candidates (R, K)"
                )
                desc[f"stage{k}_T_start"] = "per-realisation T at the stage start (R,)"
            desc[f"stage{k}_t"] = (
                "per-realisation physical time from the stage start (R, K), grid in s"
                if np.ndim(rec["t"]) == 2
                else "physical time from the stage start, per output"
            )
            desc[f"stage{k}_T"] = "per-realisation temperature (R, K)"
            desc[f"stage{k}_a2"] = "per-realisation a2 estimator (R, K)"
            if "a3" in rec:
                desc[f"stage{k}_a3"] = "per-realisation a3 estimator (R, K), <c^6>/<c^6>_M = 1 + 3 a2 - a3"
            desc[f"stage{k}_s"] = "collisions per particle since the stage start (R, K)"
    if not runner.interrupted:  # an interrupted run stopped between outputs: its particles are at no common time
        arrays["final_velocities"] = runner.velocities().astype(runner.np_dtype)
        desc["final_velocities"] = "physical velocities at the end of the run (R, N, d)"
    header = {
        "format": FORMAT,
        "version": 1,
        "programme": programme.to_dict(),
        "settings": run_settings(runner),
        "calibration": None
        if calibration is None
        else {k: calibration[k] for k in ("c", "c_err", "a2_steady", "a2_steady_err")},
        "stages": stages,
        "result": None if result is None else result.to_dict(),
        "arrays": desc,
    }
    with open(path, "wb") as f:
        np.savez_compressed(f, header=np.array(json.dumps(to_json_value(header))), **arrays)


def run_settings(runner) -> dict:
    """The header's "settings" of a run on `runner` (`save_run`; `granular_jax.dsmc.split` keys its parts by it)."""
    return {
        "alpha": runner.alpha,
        "dim": runner.dim,
        "particles": runner.N,
        "realisations": runner.R,
        "seed": runner.seed,
        "dtype": runner.dtype,
        "scheme": runner.scheme,
        "first_realisation": runner.first,
        "candidates_per_step": runner.block,
        # the majorant rule changes a crossing window at O(p/N): runs of two rules are not pooled
        "majorant": "follows T in crossing stages" if runner.base_cfg.adapt_majorant else "fixed",
        # the bath (issue 14) where it is not white: white runs keep the experiment key of older files
        **({} if runner.thermostat.kind == "white" else runner.thermostat.settings()),
    }


def load_run(path, names=None) -> dict:
    """{"header": dict, name: array, ...} of a file written by `save_run` (only `names`, if given:
    `names=()` reads the header alone, without decompressing the final state)."""
    with np.load(path, allow_pickle=False) as z:
        header = json.loads(str(z["header"]))
        if header.get("format") != FORMAT:
            raise ValueError(f"{path} is not a {FORMAT} file")
        out = {"header": header}
        for k in z.files:
            if k != "header" and (names is None or k in names):
                out[k] = z[k]
    return out


def _final_stage(header, path):
    ks = [k for k, st in enumerate(header["stages"]) if st["outputs"] > 0]
    stopped = bool((header.get("result") or {}).get("interrupted"))
    if not ks and not stopped:
        raise ValueError(f"{path} has no outputs")
    if not ks or ks[-1] != len(header["stages"]) - 1:
        raise ValueError(f"{path} stopped (interrupted) before its final stage: no decay after t_w to use")
    return ks[-1]


# what may differ between pooled runs (K changes rounding only: the same process)
_PER_RUN = ("seed", "realisations", "first_realisation", "candidates_per_step")


def _experiment_parts(header):
    # what must be equal for saved runs to be one experiment, by name (for the error message)
    return {
        "settings": {k: v for k, v in header["settings"].items() if k not in _PER_RUN},
        "programme": header["programme"],
        "calibration": header.get("calibration"),
        # (a stage's xi^2 follows from its T_s and the calibration's c; files saved before it was kept pool too)
        "stages (T_s or outputs)": [{k: v for k, v in st.items() if k != "xi2"} for st in header["stages"]],
    }


def experiment_key(header):
    """What must be equal for saved runs to be one experiment: settings other than the seed and the
    realisations, the programme, the calibration, the stages (their T_s and numbers of outputs)."""
    return json.dumps(_experiment_parts(header), sort_keys=True)


def _differs(h, ref):
    a, b = _experiment_parts(h), _experiment_parts(ref)
    return [name for name in a if json.dumps(a[name], sort_keys=True) != json.dumps(b[name], sort_keys=True)]


def load_runs_pooled(paths):
    """(headers, arrays, k): the final stage k's arrays of saved runs of one experiment, realisations
    concatenated in the order given (`stage{k}_a3` only where every run holds it: older files lack it).

    The runs must differ only in seed, number of realisations and first realisation (blocks of one seed
    run on several hosts, `first_realisation`): equal `experiment_key` otherwise, the same output times,
    and no realisation twice (the same (seed, realisation index) is a copy, not new data). Realisations
    are independent, so the pool is one larger ensemble. A programme that reads the ensemble (the
    tau_w procedure: T_s from each run's own ensemble) cannot be pooled. Per-realisation times (s
    grids) are concatenated like the rest.
    """
    paths = [paths] if isinstance(paths, (str, bytes)) or not hasattr(paths, "__iter__") else list(paths)
    if not paths:
        raise ValueError("no saved run given")
    headers, stages, arrays = [], [], {}
    for p in paths:
        try:
            h = load_run(p, names=())["header"]
            k = _final_stage(h, p)
            run = load_run(
                p, names=[f"stage{k}_{name}" for name in ("t", "T", "a2", "a3", "s", "gs2", "gq", "T_start")]
            )
        except (OSError, ValueError, KeyError) as e:
            raise ValueError(f"cannot use saved run: {e}") from None
        headers.append(h)
        stages.append(k)
        for name in ("t", "T", "a2", "s"):
            arrays.setdefault(f"stage{k}_{name}", []).append(run[f"stage{k}_{name}"])
        arrays.setdefault(f"stage{k}_a3", []).append(run.get(f"stage{k}_a3"))  # None: saved before a3
        for name in ("gs2", "gq", "T_start"):  # the control variates' (None: saved before them)
            arrays.setdefault(f"stage{k}_{name}", []).append(run.get(f"stage{k}_{name}"))
    if len(paths) > 1:
        for p, h in zip(paths, headers):
            if (h.get("result") or {}).get("reads_ensemble"):
                raise ValueError(
                    f"saved run {p} reads its ensemble (T_s from its own mean T, the tau_w "
                    "procedure): runs of it are not one experiment and cannot be pooled"
                )
        for p, h in zip(paths[1:], headers[1:]):
            diff = _differs(h, headers[0])
            if diff:
                raise ValueError(
                    f"saved run {p} is not the same experiment as {paths[0]} ({', '.join(diff)} differ): "
                    "only runs differing in seed and realisations can be pooled"
                )
        seen = {}
        for p, h in zip(paths, headers):
            st = h["settings"]
            lo = int(st.get("first_realisation", 0))
            for q, (qlo, qhi) in seen.get(st["seed"], []):
                if lo < qhi and qlo < lo + st["realisations"]:
                    raise ValueError(
                        f"saved runs {q} and {p} hold the same realisations (seed {st['seed']}, "
                        "overlapping realisation indices): copies, not new data"
                    )
            seen.setdefault(st["seed"], []).append((p, (lo, lo + st["realisations"])))
    k = stages[0]
    ts = arrays[f"stage{k}_t"]
    if ts[0].ndim == 1:  # a time grid: one set of output times for all
        for p, t, h in zip(paths[1:], ts[1:], headers[1:]):
            if t.shape != ts[0].shape or not np.allclose(t, ts[0], rtol=1e-9, atol=0):
                why = " (it was interrupted)" if (h.get("result") or {}).get("interrupted") else ""
                raise ValueError(f"saved run {p} has other output times than {paths[0]}{why}")
        arrays[f"stage{k}_t"] = ts[0]
    else:
        arrays[f"stage{k}_t"] = np.concatenate(ts, axis=0)
    if any(a is None for a in arrays[f"stage{k}_a3"]):  # a run saved before a3 was measured: pool without it
        del arrays[f"stage{k}_a3"]
    for name in ("gs2", "gq", "T_start"):  # likewise the control variates' records
        if any(a is None for a in arrays[f"stage{k}_{name}"]):
            del arrays[f"stage{k}_{name}"]
    for name in ("T", "a2", "a3", "s", "gs2", "gq", "T_start"):
        if f"stage{k}_{name}" in arrays:
            arrays[f"stage{k}_{name}"] = np.concatenate(arrays[f"stage{k}_{name}"], axis=0)
    return headers, arrays, k


def load_state(path, runner=None):
    """Final velocities (R, N, d) of a saved run, checked against `runner`'s sizes."""
    run = load_run(path)
    if "final_velocities" not in run:
        raise ValueError(f"saved run {path} was interrupted and holds no final state to start from")
    v = run["final_velocities"]
    if runner is not None and v.shape != (runner.R, runner.N, runner.dim):
        raise ValueError(
            f"saved state {path} has shape {v.shape}; this run needs "
            f"{(runner.R, runner.N, runner.dim)} (realisations, particles, dim)"
        )
    return v


@dataclass(frozen=True)
class KurtosisDecay:
    """The final stage's a2 after t_w of one saved run, or of several pooled (`load_runs_pooled`): the curve
    the fitter (`granular_jax.fit.fit_B`) takes, with what a fit needs to know about where it came from.

    `tau` (K,): (1.18) of the final drive, tau = zeta0 sqrt(T_s) t / 2 with the engine's T_s (for a grid in
    collisions per particle, each realisation's own times averaged); `a2` (realisations, K): the
    per-realisation estimator; `output_grid`: "tau" or "s"; `calibration`: the runs' calibration record
    (c, a2_steady, a2_steady_err, ...) or None; `paths`, `seeds`: the runs pooled, in order.
    """

    tau: np.ndarray
    a2: np.ndarray
    alpha: float
    dim: int
    particles: int
    output_grid: str | None
    calibration: dict | None
    paths: tuple
    seeds: tuple
    headers: tuple


def kurtosis_decay(paths) -> KurtosisDecay:
    """The `KurtosisDecay` of saved run(s): a path, or a list of runs of one experiment (pooled)."""
    paths = [paths] if isinstance(paths, (str, bytes)) or not hasattr(paths, "__iter__") else list(paths)
    headers, arrays, k = load_runs_pooled(paths)
    header = headers[0]
    st = header["settings"]
    tau = np.asarray(theory.tau_of_t(arrays[f"stage{k}_t"], header["stages"][k]["T_s"], st["alpha"], st["dim"]))
    if tau.ndim == 2:  # a grid in collisions per particle: each realisation's own times; fit at their mean
        tau = tau.mean(axis=0)
    a2 = np.asarray(arrays[f"stage{k}_a2"], float)  # (realisations, K), as save_run writes it
    if a2.ndim != 2 or a2.shape[1] != len(tau):
        raise ValueError(
            f"saved run {paths}: per-realisation a2 has shape {a2.shape}, expected (realisations, {len(tau)})"
        )
    return KurtosisDecay(
        tau=tau,
        a2=a2,
        alpha=st["alpha"],
        dim=st["dim"],
        particles=st["particles"],
        output_grid=(header.get("result") or {}).get("output_grid"),
        calibration=header.get("calibration"),
        paths=tuple(str(p) for p in paths),
        seeds=tuple(h["settings"]["seed"] for h in headers),
        headers=tuple(headers),
    )


def decay_from_saved_runs(paths):
    """(tau, per-realisation a2 (sum of realisations, K), headers) of pooled saved runs: `kurtosis_decay`."""
    d = kurtosis_decay(paths)
    return d.tau, d.a2, list(d.headers)


def decay_from_saved_run(path):
    """(tau, per-realisation a2 (realisations, K), header) of the final stage of one saved run."""
    tau, a2, headers = decay_from_saved_runs([path])
    return tau, a2, headers[0]
