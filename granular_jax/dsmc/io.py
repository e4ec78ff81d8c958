"""Save and load a DSMC run: one self-describing `.npz` file.

Layout (numpy `.npz`, readable with `numpy.load(path, allow_pickle=False)`):

- `header`: a 0-d unicode array holding JSON: {"format": "granular-jax-dsmc-run", "version": 1,
  "programme": Programme.to_dict(), "settings": {alpha, dim, particles, realisations, seed, dtype,
  scheme}, "calibration": {...}, "stages": [{"name", "T_s", "outputs"}], "result": KovacsResult.to_dict(),
  "arrays": {name: description}}.
- per stage k with outputs: `stage{k}_t` (K,) physical time from the stage start per output
  ((R, K), each realisation's own time, for a grid in collisions per particle s),
  `stage{k}_T` (R, K) per-realisation temperature, `stage{k}_a2` (R, K) per-realisation a2
  estimator, `stage{k}_s` (R, K) collisions per particle since the stage start.
- `final_velocities` (R, N, d) physical velocities at the end of the run (float32 or float64):
  read back by `SavedState(path)` as an initial state (absent when the run was interrupted).
"""

from __future__ import annotations

import json

import numpy as np

from ..result import to_json_value

__all__ = ["save_run", "load_run", "load_state", "FORMAT"]

FORMAT = "granular-jax-dsmc-run"


def save_run(path, *, programme, runner, records, calibration, result=None):
    arrays = {}
    desc = {}
    stages = []
    for k, rec in enumerate(records):
        stages.append({"name": rec["name"], "T_s": rec["T_s"], "outputs": int(np.size(rec["t"]))})
        if np.size(rec["t"]):
            for name in ("t", "T", "a2", "s"):
                arrays[f"stage{k}_{name}"] = np.asarray(rec[name])
            desc[f"stage{k}_t"] = ("per-realisation physical time from the stage start (R, K), grid in s"
                                   if np.ndim(rec["t"]) == 2 else "physical time from the stage start, per output")
            desc[f"stage{k}_T"] = "per-realisation temperature (R, K)"
            desc[f"stage{k}_a2"] = "per-realisation a2 estimator (R, K)"
            desc[f"stage{k}_s"] = "collisions per particle since the stage start (R, K)"
    if not runner.interrupted:  # an interrupted run stopped between outputs: its particles are at no common time
        arrays["final_velocities"] = runner.velocities().astype(runner.np_dtype)
        desc["final_velocities"] = "physical velocities at the end of the run (R, N, d)"
    header = {
        "format": FORMAT,
        "version": 1,
        "programme": programme.to_dict(),
        "settings": {"alpha": runner.alpha, "dim": runner.dim, "particles": runner.N, "realisations": runner.R,
                     "seed": runner.seed, "dtype": runner.dtype, "scheme": runner.scheme},
        "calibration": None if calibration is None else {k: calibration[k] for k in
                                                          ("c", "c_err", "a2_steady", "a2_steady_err")},
        "stages": stages,
        "result": None if result is None else result.to_dict(),
        "arrays": desc,
    }
    with open(path, "wb") as f:
        np.savez_compressed(f, header=np.array(json.dumps(to_json_value(header))), **arrays)


def load_run(path) -> dict:
    """{"header": dict, name: array, ...} of a file written by `save_run`."""
    with np.load(path, allow_pickle=False) as z:
        header = json.loads(str(z["header"]))
        if header.get("format") != FORMAT:
            raise ValueError(f"{path} is not a {FORMAT} file")
        out = {"header": header}
        for k in z.files:
            if k != "header":
                out[k] = z[k]
    return out


def load_state(path, runner=None):
    """Final velocities (R, N, d) of a saved run, checked against `runner`'s sizes."""
    run = load_run(path)
    if "final_velocities" not in run:
        raise ValueError(f"saved run {path} was interrupted and holds no final state to start from")
    v = run["final_velocities"]
    if runner is not None and v.shape != (runner.R, runner.N, runner.dim):
        raise ValueError(f"saved state {path} has shape {v.shape}; this run needs "
                         f"{(runner.R, runner.N, runner.dim)} (realisations, particles, dim)")
    return v
