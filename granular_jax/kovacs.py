"""The deterministic engines ("theory" and "sonine") running a driving programme.

Both integrate every stage before the last with the physical-time Sonine ODEs
(1.7) + (1.14), so A2(t_w) always comes from the window's ODE. After t_w:

- engine "sonine": the rescaled pair (1.17), from beta = sqrt(T_s/T), a2(t_w);
- engine "theory": the first-order closed form (2.13) for beta - 1 and
  (2.8b) for a2, with the extremum in closed form.

The R = infinity window (a `GaussianKick`) is instantaneous: these engines use
the limit of the linearised (1.14) under infinite drive,
a2 -> a2 (T_before/T_after)^(2 / (1 + 3 a2_s/16)); the exact kinetic limit
(a2 T^2 conserved, A2 = 1/F^2) is the DSMC engine's.
"""

from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np

from . import theory
from .precision import float64
from .programme import (
    SUPPORTED_DIMS,
    Drive,
    Duration,
    GaussianKick,
    MatchTemperature,
    Maxwellian,
    Programme,
    ProgrammeError,
    RescaleTo,
    SavedState,
    SonineState,
    SteadyState,
    TemperatureCrossing,
    check_alpha,
    check_dim,
    kovacs_programme,
)
from .result import KovacsResult
from .sonine import SonineModel, Tolerances, rescaled_extremum, solve_physical, solve_rescaled, solve_to_temperature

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

STIFF_B = 20.0
MAX_B_SONINE = 3e5  # alpha ~ 1 - 1e-6 (d = 2): beyond it the event root-finds fail


def _xi2(model: SonineModel, T_s: float):
    # xi^2 = zeta0 (1 + 3 a2_s/16) T_s^(3/2), Eq. (1.9).
    return model.zeta0 * (1 + 3 * model.a2_s / 16) * T_s**1.5


def _stage_time(model, end: Duration, T_s, alpha):
    if end.s is not None:
        raise ProgrammeError("a duration in collisions per particle (s) is supported by the dsmc engine only")
    if end.t is not None:
        return end.t
    if T_s <= 0:
        raise ProgrammeError("a duration in tau needs a drive with T_s > 0 (tau of (1.18) is undefined at xi = 0)")
    if alpha == 1.0:
        raise ProgrammeError("a duration in tau is undefined at alpha = 1 (zeta0 = 0)")
    return 2 * end.tau / (float(model.zeta0) * math.sqrt(T_s))  # (1.18)


def _check_crossable(T0, T_c, T_s):
    if T_c < T0 and T_s >= T_c:
        raise ProgrammeError(f"temperature {T_c} is never crossed while cooling towards T_s = {T_s}")
    if T_c > T0 and T_s <= T_c:
        raise ProgrammeError(f"temperature {T_c} is never crossed while heating towards T_s = {T_s}")


def _initial_state(initial, model):
    if isinstance(initial, SteadyState):
        return float(initial.T_s), float(model.a2_s)
    if isinstance(initial, Maxwellian):
        return float(initial.T), 0.0
    if isinstance(initial, SonineState):
        return float(initial.T), float(initial.a2)
    if isinstance(initial, SavedState):
        raise ProgrammeError(
            "the theory and sonine engines start from SteadyState, Maxwellian or SonineState, not a saved DSMC state"
        )
    raise ProgrammeError(f"unknown initial state {initial!r}")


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
) -> KovacsResult:
    """Run a programme with the theory or Sonine engine; outputs of its last stage.

    **Arguments:**

    - `programme`: a `Programme` (see `kovacs_programme`).
    - `alpha`, `dim`: restitution coefficient in [0, 1], dimension 2 or 3.
    - `engine`: "sonine" (ODE (1.17) after t_w) or "theory" ((2.13) after t_w).
    - `B`: "explicit" (eq:B), "gmt12" (1.15) or a number; `a2_s`: override (1.10).
    - `dtype`: float64 (default) or float32.
    """
    alpha = check_alpha(alpha)
    dim = check_dim(dim)
    if engine not in ("sonine", "theory"):
        raise ProgrammeError(f"engine must be 'theory' or 'sonine' here, got {engine!r}")
    if alpha == 1.0:
        raise ProgrammeError(
            "alpha = 1 (elastic): zeta0 = 0, so the gas does not cool and the final stage has no tau scale (1.18); use alpha < 1"  # noqa: E501 (a message or table row read whole)
        )
    model = SonineModel.from_alpha(alpha, dim, B=B, a2_s=a2_s, dtype=dtype)
    # B > 20 (alpha > ~0.97): a2 relaxes 20x faster than T moves; use the implicit solver.
    stiff = bool(float(model.B) > STIFF_B)
    if stiff and jnp.dtype(dtype) == jnp.float32:
        raise ProgrammeError(
            f"dtype float32 cannot resolve the Sonine dynamics at alpha = {alpha} (B = {float(model.B):.3g} > {STIFF_B:g}: "  # noqa: E501 (a message or table row read whole)
            "stiff, and the hump is below float32 resolution); use dtype float64"
        )
    if float(model.B) > MAX_B_SONINE:
        raise ProgrammeError(
            f"alpha = {alpha} is too close to 1 for the ODE engines (B = {float(model.B):.3g} > {MAX_B_SONINE:g}: "
            "a2 relaxes that many times faster than T); use alpha <= 0.999999"
        )
    tol = Tolerances.for_dtype(dtype, stiff=stiff)
    T, a2 = _initial_state(programme.initial, model)
    *windows, final = programme.stages
    t_w = 0.0
    notes = []
    for stage in windows:
        T_s = (
            stage.drive.T_s
            if isinstance(stage.drive, Drive)
            else (stage.drive.target if stage.drive.target is not None else T)
        )
        if alpha == 1.0 and T_s > 0:
            raise ProgrammeError("alpha = 1 with xi > 0 has no steady state (zeta0 = 0); use alpha < 1")
        xi2 = _xi2(model, T_s) if T_s > 0 else 0.0
        y0 = jnp.asarray([T, a2], dtype=dtype)
        if isinstance(stage.end, Duration):
            t1 = _stage_time(model, stage.end, T_s, alpha)
            if t1 > 0:
                t_end, y, _, _ = solve_physical(model, jnp.asarray(xi2, dtype), y0, jnp.asarray(t1, dtype), tol=tol)
                T, a2 = float(y[0]), float(y[1])
            t_w += t1
        elif isinstance(stage.end, TemperatureCrossing):
            T_c = stage.end.T
            _check_crossable(T, T_c, T_s)
            t_end, a2_end, ok = solve_to_temperature(
                model, jnp.asarray(xi2, dtype), y0, jnp.asarray(T_c, dtype), tol=tol
            )
            if not bool(ok):
                raise ProgrammeError(
                    f"T does not reach {T_c} monotonically under this drive (T_s = {T_s}); choose a crossing farther from T_s"  # noqa: E501 (a message or table row read whole)
                )
            T, a2 = T_c, float(a2_end)
            t_w += float(t_end)
        if isinstance(stage.action, RescaleTo):
            T = stage.action.T
        elif isinstance(stage.action, GaussianKick):
            T_new = stage.action.T
            # Linearised (1.14) under infinite drive: d ln a2 / d ln T = -2 / (1 + 3 a2_s/16).
            a2 = a2 * (T / T_new) ** (2 / (1 + 3 * float(model.a2_s) / 16))
            T = T_new
            notes.append("R = inf window: linearised (1.14) limit A2 = F^(-2/(1 + 3 a2_s/16))")

    if isinstance(final.drive, MatchTemperature):
        T_s = final.drive.target if final.drive.target is not None else T
    else:
        T_s = final.drive.T_s
    if T_s <= 0 or alpha == 1.0:
        raise ProgrammeError(
            "the final stage needs a drive with T_s > 0 and alpha < 1 (its outputs are in tau of (1.18))"
        )
    if final.output_unit != "tau":
        raise ProgrammeError(
            "the theory and sonine engines report the final stage in tau (outputs in t or s need the dsmc engine)"
        )
    if not (isinstance(final.end, Duration) and final.end.tau is not None):
        raise ProgrammeError("the final stage must end after a Duration(tau=...) for the theory and sonine engines")
    taus = np.asarray(final.outputs if final.outputs else np.linspace(0, final.end.tau, 201))
    if taus[-1] > final.end.tau * (1 + 1e-12):
        raise ProgrammeError(f"outputs go to tau = {taus[-1]}, past the final stage's end at tau = {final.end.tau}")
    a2s = float(model.a2_s)
    x0 = math.sqrt(T_s / T) - 1.0
    u0 = a2 - a2s
    A2_ini = (a2 / a2s) if a2s != 0.0 else None
    tau_max = float(taus[-1])
    if stiff:  # atol relative to this stage's deviations (they are tiny near alpha = 1)
        tol = Tolerances.for_dtype(dtype, stiff=True, scale=max(abs(x0), abs(u0), 1e-300))
    if engine == "sonine":
        ys = solve_rescaled(model, jnp.asarray([x0, u0], dtype), jnp.asarray(taus, dtype), tol=tol)
        bm1 = np.asarray(ys[:, 0])
        a2_out = a2s + np.asarray(ys[:, 1])
        s_star, b_star, found = rescaled_extremum(
            model, jnp.asarray([x0, u0], dtype), jnp.asarray(max(tau_max, 10.0), dtype), tol=tol
        )
        extremum = (
            {"tau": float(s_star), "beta_minus_1": float(b_star)}
            if bool(found)
            else {"tau": None, "beta_minus_1": None}
        )
    else:
        if abs(x0) > 1e-12:
            notes.append("theory engine: (2.13) assumes beta(t_w) = 1; the state was not at T_s of the final drive")
        bm1 = np.asarray(theory.hump(jnp.asarray(taus, dtype), a2, a2s, model.B))
        a2_out = a2s + u0 * np.exp(-4 * float(model.B) * taus)  # (2.8b)
        s_star, b_star = theory.hump_extremum(a2, a2s, model.B)
        extremum = (
            {"tau": float(s_star), "beta_minus_1": float(b_star)} if u0 != 0 else {"tau": None, "beta_minus_1": None}
        )
    meta = {
        "alpha": alpha,
        "dim": dim,
        "a2_steady": a2s,
        "B": float(model.B),
        "a2_ini": a2,
        "t_w": t_w,
        "T_final_drive": T_s,
        "programme": programme.to_dict(),
    }
    if notes:
        meta["notes"] = notes
    return KovacsResult(
        tau=taus,
        beta_minus_1=bm1,
        a2=a2_out,
        A2_ini=A2_ini,
        extremum=extremum,
        engine=engine,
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
    """The Kovacs hump: build `kovacs_programme(...)` and run it with `engine`."""
    alpha = check_alpha(alpha)
    check_dim(dim)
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
    z = float(theory.zeta0(alpha, dim))
    tau = float(tau)
    return tau, 2 * tau / (z * math.sqrt(R)), 1 + float(u) / float(model.a2_s)
