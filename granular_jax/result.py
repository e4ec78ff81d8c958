"""The one result type every engine returns, and its standard-JSON form."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

__all__ = ["KovacsResult", "to_json_value"]


def to_json_value(x, nonfinite: str = "null"):
    """Standard JSON, the one encoder of every command and file: arrays become lists, numpy scalars Python ones.

    `nonfinite`: "null" (every command's output: NaN, +-inf and an undefined value are null, R = inf included)
    or "string" (sweep specs and point ids only: +-inf spelled "inf"/"-inf", NaN null, so that an R = inf
    point keeps its own id, stable across versions: existing sweep folders resume).
    An object with a `to_json()` method (the result types) is encoded as what that returns.
    """
    if nonfinite not in ("null", "string"):
        raise ValueError(f"nonfinite must be 'null' or 'string', got {nonfinite!r}")
    if isinstance(x, dict):
        return {k: to_json_value(v, nonfinite) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [to_json_value(v, nonfinite) for v in x]
    if isinstance(x, np.ndarray) or hasattr(x, "__array__") and not isinstance(x, (str, bytes)):
        arr = np.asarray(x)
        if arr.ndim == 0:
            return to_json_value(arr.item(), nonfinite)
        return [to_json_value(v, nonfinite) for v in arr.tolist()]
    if callable(getattr(x, "to_json", None)):  # a result type (measurements.py): its own JSON form
        return to_json_value(x.to_json(), nonfinite)
    if isinstance(x, (np.floating, float)):
        x = float(x)
        if math.isfinite(x):
            return x
        if nonfinite == "string" and math.isinf(x):
            return "inf" if x > 0 else "-inf"
        return None
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    return x


@dataclass(frozen=True)
class KovacsResult:
    """The state after t_w on the output grid, from any engine.

    **Fields:**

    - `tau`: rescaled time (1.18) after t_w, in the final drive's scale.
    - `beta_minus_1`: beta - 1 with beta = sqrt(T_s / T), Eq. (1.12).
    - `a2`: excess kurtosis (1.5) on the grid.
    - `A2_ini`: A2(t_w) = a2(t_w) / a2_s (None where a2_s = 0, i.e. alpha = alpha_c).
    - `extremum`: {"tau", "beta_minus_1"} of the hump (plus errors for DSMC).
    - `*_err`: standard errors (None for deterministic engines).
    - `meta`: engine, parameters, the programme, which limits were used.
    - `a3`, `a3_err`: third Sonine coefficient, <c^6>/<c^6>_M = 1 + 3 a2 - a3, on the grid, and its error
      (DSMC only; None, and absent from the JSON, for the other engines).

    Immutable (fields cannot be reassigned; the arrays and `meta` are the engine's own, not copies).
    """

    tau: np.ndarray
    beta_minus_1: np.ndarray
    a2: np.ndarray
    A2_ini: float | None
    extremum: dict
    engine: str
    beta_minus_1_err: np.ndarray | None = None
    a2_err: np.ndarray | None = None
    A2_ini_err: float | None = None
    T: np.ndarray | None = None
    meta: dict = field(default_factory=dict)
    a3: np.ndarray | None = None
    a3_err: np.ndarray | None = None

    def to_dict(self) -> dict:
        d = {
            "tau": self.tau,
            "beta_minus_1": self.beta_minus_1,
            "a2": self.a2,
            "A2_ini": self.A2_ini,
            "extremum": self.extremum,
            "engine": self.engine,
        }
        if self.beta_minus_1_err is not None:
            d["beta_minus_1_err"] = self.beta_minus_1_err
        if self.a2_err is not None:
            d["a2_err"] = self.a2_err
        if self.A2_ini_err is not None:
            d["A2_ini_err"] = self.A2_ini_err
        if self.a3 is not None:
            d["a3"] = self.a3
        if self.a3_err is not None:
            d["a3_err"] = self.a3_err
        d.update(self.meta)
        return to_json_value(d)

    def to_json(self) -> dict:
        """The JSON form every command prints (the same as `to_dict`)."""
        return self.to_dict()
