"""The Kovacs programme on the deterministic engines ("theory" and "sonine"), and the window's A2(tau_w).

`run_programme` runs a programme through the one interpreter (`granular_jax.interpreter`) on a
`SonineEngine` or `TheoryEngine` (`granular_jax.sonine_engine`: how each integrates a stage) and reports its
last stage as a `KovacsResult`. `window_A2_curve`, `window_A2_limit` and `optimal_waiting_time` are the
window's own curves (Figs. 6-8, Sec. IV.B), solved directly with (1.17).
"""

from __future__ import annotations

import dataclasses
import math

import jax.numpy as jnp
import numpy as np

from . import theory
from .interpreter import run_stages, t_w_of
from .precision import float64
from .programme import (
    SUPPORTED_DIMS,
    Duration,
    Programme,
    ProgrammeError,
    check_alpha,
    check_dim,
    kovacs_programme,
)
from .result import KovacsResult
from .sonine import SonineModel, Tolerances, rescaled_extremum, solve_rescaled
from .sonine_engine import SonineEngine, TheoryEngine

__all__ = [
    "run_programme",
    "kovacs",
    "check_alpha",
    "check_dim",
    "SUPPORTED_DIMS",
    "window_A2_curve",
    "window_A2_limit",
    "optimal_waiting_time",
]

ENGINES = {"sonine": SonineEngine, "theory": TheoryEngine}


@float64
def run_programme(
    programme: Programme,
    *,
    alpha: float,
    dim: int = 2,
    engine: str = "sonine",
    B="explicit",
    a2_s=None,
    dtype=jnp.float64,
    thermostat=None,
    drag=None,
) -> KovacsResult:
    """Run a programme with the theory or Sonine engine; outputs of its last stage.

    **Arguments:**

    - `programme`: a `Programme` (see `kovacs_programme`); its last stage is reported in tau of its drive
      (201 points from 0 to its end where it names no outputs).
    - `alpha`, `dim`: restitution coefficient in [0, 1), dimension 2 or 3.
    - `engine`: "sonine" (ODE (1.17) after t_w) or "theory" ((2.13) after t_w).
    - `B`: "explicit" (eq:B), "gmt12" (1.15) or a number; `a2_s`: override (1.10).
    - `dtype`: float64 (default) or float32.
    - `thermostat`: a `granular_jax.thermostats.Thermostat` or its name ("white", default; "drag" with
      `drag` = gamma > 0; "gaussian"): the bath, docs/thermostats.md. The result's meta echoes `thermostat`
      and `drag`; its `a2_steady` is the final drive's steady a2 ((1.10), (T5) or (T6)).
    """
    if engine not in ENGINES:
        raise ProgrammeError(f"engine must be 'theory' or 'sonine' here, got {engine!r}")
    eng = ENGINES[engine](alpha=alpha, dim=dim, B=B, a2_s=a2_s, dtype=dtype, thermostat=thermostat, drag=drag)
    if eng.elastic:  # only drag gets here (the engine refuses the others)
        raise ProgrammeError(
            "alpha = 1 with drag: zeta0 = 0, so the Kovacs result's tau (1.18) is undefined; run a programme given in t with interpreter.run_stages on a SonineEngine"  # noqa: E501 (a message read whole)
        )
    if not isinstance(programme, Programme):
        raise ProgrammeError("programme must be a granular_jax.programme.Programme")
    final = programme.stages[-1]
    # the Kovacs result is the final stage in tau of its drive (1.18): refused otherwise, before any work
    if final.output_unit != "tau":
        raise ProgrammeError(
            "the theory and sonine engines report the final stage in tau (outputs in t or s need the dsmc engine)"
        )
    if not (isinstance(final.end, Duration) and final.end.tau is not None):
        raise ProgrammeError("the final stage must end after a Duration(tau=...) for the theory and sonine engines")
    run = programme
    if not final.outputs and isinstance(final.end, Duration) and final.end.tau is not None:
        grid = dataclasses.replace(final, outputs=tuple(np.linspace(0, final.end.tau, 201)))
        run = dataclasses.replace(programme, stages=programme.stages[:-1] + (grid,))
    records = run_stages(run, eng)
    return _kovacs_result(eng, records, programme)


def _kovacs_result(eng, records, programme):
    rec = records[-1]
    a2_ini, a2s = rec["a2_start"], rec.get("a2_steady", eng.a2_s)  # the final drive's steady a2
    meta = {
        "alpha": eng.alpha,
        "dim": eng.dim,
        "a2_steady": a2s,
        "B": eng.B,
        "a2_ini": a2_ini,
        "t_w": t_w_of(records),
        "T_final_drive": rec["T_s"],
        "programme": programme.to_dict(),
        **eng.thermostat.settings(),
    }
    if eng.notes:
        meta["notes"] = list(eng.notes)
    return KovacsResult(
        tau=rec["tau"],
        beta_minus_1=rec["beta_minus_1"],
        a2=rec["a2"],
        A2_ini=(a2_ini / a2s) if a2s != 0.0 else None,
        extremum=eng.extremum(rec),
        engine=eng.name,
        meta=meta,
    )


@float64
def kovacs(
    *,
    alpha: float,
    dim: int = 2,
    protocol: str = "cooling",
    temperature_ratio: float = 0.0,
    tau_w: float | None = None,
    temperature_change: float | None = None,
    tau_max: float = 5.0,
    engine: str = "sonine",
    **kw,
) -> KovacsResult:
    """The Kovacs hump: build `kovacs_programme(...)` and run it with `engine` (which checks alpha and dim)."""
    prog = kovacs_programme(
        protocol, temperature_ratio, tau_w=tau_w, temperature_change=temperature_change, tau_max=tau_max
    )
    return run_programme(prog, alpha=alpha, dim=dim, engine=engine, **kw)


# --- the window: A2(tau_w), Figs. 6-8 -------------------------------------------


@float64
def window_A2_curve(alpha, dim, temperature_ratio, tau_w, *, dtype=jnp.float64, B="explicit"):
    """A2(tau_w) after a window under xi1 from the steady state at xi0, Figs. 6-8.

    `tau_w` (array) is the rescaled time (1.18) of the window's drive; R =
    T_s(xi1)/T_s(xi0) in (0, inf). In that scale the window starts at
    beta = sqrt(R), A2 = 1 and obeys (1.17).
    """
    alpha, dim = check_alpha(alpha), check_dim(dim)
    R = float(temperature_ratio)
    if not (0 < R < math.inf) or R == 1:
        raise ProgrammeError(f"temperature-ratio must be in (0, 1) or (1, inf) here, got {R}")
    model = SonineModel.from_alpha(alpha, dim, B=B, dtype=dtype)
    ts = jnp.asarray(np.concatenate([[0.0], np.asarray(tau_w, float)]), dtype)
    # Strictly increasing grid: drop a duplicate 0.
    if float(ts[1]) == 0.0:
        ts = ts[1:]
    ys = solve_rescaled(model, jnp.asarray([math.sqrt(R) - 1.0, 0.0], dtype), ts, tol=Tolerances(max_steps=100000))
    A2 = 1 + np.asarray(ys[:, 1]) / float(model.a2_s)
    return A2[-len(np.atleast_1d(tau_w)) :]


@float64
def window_A2_limit(alpha, dim, protocol, tau_w, *, tol=1e-4, B="explicit"):
    """The converged limit R -> 0 (cooling) or R -> inf (heating) of `window_A2_curve`.

    R is taken 10^-2, 10^-4, ... (or 10^2, 10^4, ...) until successive curves
    agree within `tol` everywhere; returns (A2, R_used).
    """
    sign = -1 if protocol == "cooling" else 1
    prev = None
    for k in range(1, 12):
        R = 10.0 ** (sign * 2 * k)
        cur = window_A2_curve(alpha, dim, R, tau_w, B=B)
        if prev is not None and np.max(np.abs(cur - prev)) < tol:
            return cur, R
        prev = cur
    return prev, R


@float64
def optimal_waiting_time(alpha, dim, temperature_ratio, *, tau_max=10.0, B="explicit"):
    """The waiting time that maximises |A2(tau_w) - 1|: (tau_w*, t_w*, A2(tau_w*)).

    The first zero of dA2/dtau in the window (1.17b), located as an event.
    t_w* = 2 tau_w* / (zeta0 sqrt(T_s(xi1))) with T_s(xi0) = 1; it diverges
    as xi1 -> 0 although tau_w* -> 0 (Sec. IV.B). Returns Nones if A2 is monotone.
    """
    alpha, dim = check_alpha(alpha), check_dim(dim)
    R = float(temperature_ratio)
    if not (0 < R < math.inf) or R == 1:
        raise ProgrammeError(f"temperature-ratio must be in (0, 1) or (1, inf) here, got {R}")
    model = SonineModel.from_alpha(alpha, dim, B=B)
    tau, u, found = rescaled_extremum(
        model,
        jnp.asarray([math.sqrt(R) - 1.0, 0.0]),
        jnp.asarray(tau_max),
        component=1,
        tol=Tolerances(max_steps=100000),
    )
    if not bool(found):
        return None, None, None
    tau = float(tau)
    return tau, float(theory.t_of_tau(tau, R, alpha, dim)), 1 + float(u) / float(model.a2_s)
