"""The Sonine ODEs integrated with diffrax.

Two forms of the same linearised first-Sonine dynamics:

- physical time, state (T, a2): Eq. (1.7) with (1.14), valid for any xi >= 0
  (xi = 0 is free cooling: a2 then relaxes to B a2_s / (B - 1)). Written with
  zeta_0 B (finite at alpha = 1) and zeta_0 T_s^(3/2) = xi^2 / (1 + 3 a2_s/16),
  so neither T_s nor beta is needed and xi = 0 is regular.
- rescaled time tau (1.18) of one drive, state (beta - 1, a2 - a2_s): the pair
  (1.17) multiplied through by a2_s, so that it stays regular at alpha_c
  (where A2 = a2/a2_s is undefined) and deviations of 1e-10 keep their digits.

The other baths of issue 14 (granular_jax/thermostats.py, docs/thermostats.md): the physical-time form takes
the bath's linear rate on T (-2 gamma for drag, +2 gamma_G for the Gaussian thermostat), (T3); the rescaled
form of one stage is `BathModel` with (T7), in the same deviations. The white-noise solves are unchanged.

`SonineModel` holds the coefficients as array leaves (changing alpha, B or
a2_s never recompiles); the solves are jitted functions of it.
"""

from __future__ import annotations

import math

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import optimistix as optx

from . import theory
from .precision import float64

__all__ = [
    "SonineModel",
    "BathModel",
    "physical_rhs",
    "bath_rescaled_rhs",
    "rescaled_rhs",
    "solve_physical",
    "solve_rescaled",
    "solve_to_temperature",
    "rescaled_extremum",
    "Tolerances",
]


class SonineModel(eqx.Module):
    """Coefficients of the Sonine ODEs at one (alpha, d).

    `B` defaults to the explicit (eq:B); `a2_s` to (1.10). Both may be
    overridden (the fit of B treats them as free parameters).
    """

    zeta0: jax.Array
    a2_s: jax.Array
    B: jax.Array
    zeta0_B: jax.Array

    def drive_xi2(self, T_s):
        """xi^2 of the drive with steady temperature T_s, Eq. (1.9): zeta0 (1 + 3 a2_s/16) T_s^(3/2)."""
        return self.zeta0 * (1 + 3 * self.a2_s / 16) * T_s**1.5

    @staticmethod
    @float64
    def from_alpha(alpha, dim: int = 2, *, B="explicit", a2_s=None, dtype=None):
        a = jnp.asarray(alpha, dtype=dtype if dtype is not None else jnp.result_type(float))
        z = theory.zeta0(a, dim)
        s = theory.a2_steady(a, dim) if a2_s is None else jnp.asarray(a2_s, a.dtype)
        if isinstance(B, str):
            b = theory.B_explicit(a, dim) if B == "explicit" else theory.B_gmt12(a, dim)
            zb = theory.kurtosis_rate(a, dim, which=B)
        else:
            b = jnp.asarray(B, a.dtype)
            zb = z * b
        return SonineModel(zeta0=z, a2_s=s, B=b, zeta0_B=zb)


class BathModel(eqx.Module):
    """Coefficients of the rescaled pair (T7) of one stage's drive under a bath other than white noise.

    `a2_st`: the stage's steady a2 (T5) or (T6); `noise`: n = xi^2 / (zeta0 T_s^(3/2)); `lin`: h = g - g_G,
    the bath's linear rate on T in units of zeta0 sqrt(T_s) / 2 (docs/thermostats.md); `kappa`:
    1 / (1 + 3 a2_s / 16) with a2_s of (1.10), the weight of the noise in the a2 equation, (T2).
    """

    B: jax.Array
    a2_st: jax.Array
    noise: jax.Array
    lin: jax.Array
    kappa: jax.Array


class Tolerances(eqx.Module):
    """Step-size control. `stiff` picks the implicit Kvaerno5 instead of Tsit5:
    needed near alpha = 1, where a2 relaxes at rate ~ zeta0 B while T moves at
    rate ~ zeta0, and B ~ 1/(1 - alpha)."""

    # The states are deviations (beta - 1, a2 - a2_s) or O(1) (T, a2): a tiny atol
    # keeps the step control relative down the e^{-3 tau} tails (Fig. 10).
    rtol: float = eqx.field(static=True, default=1e-10)
    atol: float = eqx.field(static=True, default=1e-20)
    max_steps: int = eqx.field(static=True, default=16384)
    root_rtol: float = eqx.field(static=True, default=1e-12)
    stiff: bool = eqx.field(static=True, default=False)

    @staticmethod
    def for_dtype(dtype, stiff=False, scale=1.0):
        """Tolerances for a dtype; `scale` is the size of the state (for the stiff solver).

        Kvaerno5's implicit stages converge against atol, so it cannot be tiny;
        it is set 12 decades below the state's size (rounded to a power of ten,
        so that few distinct values compile).
        """
        if jnp.dtype(dtype) == jnp.float32:
            return Tolerances(rtol=1e-6, atol=1e-9, root_rtol=1e-5, stiff=stiff)
        if stiff:
            decade = math.floor(math.log10(max(abs(scale), 1e-280)))
            return Tolerances(atol=10.0 ** (decade - 12), stiff=True)
        return Tolerances()

    def solver(self):
        return diffrax.Kvaerno5() if self.stiff else diffrax.Tsit5()


def physical_rhs(t, y, args):
    """d(T, a2)/dt, Eqs. (1.7) and (1.14) in physical time (m = sigma = n = 1).

    `args` is (model, xi2) for white noise, or (model, xi2, rate) with the bath's linear rate on T:
    dT/dt gains rate * T, (T3); the a2 equation is unchanged (a friction or Gaussian force rescales
    every velocity alike, so it leaves a2 alone, (T2)).
    """
    T, a2 = y
    model, xi2 = args[:2]
    T = jnp.maximum(T, 0.0)
    sqrtT = jnp.sqrt(T)
    dT = xi2 - model.zeta0 * T * sqrtT * (1 + 3 * a2 / 16)  # (1.7)
    if len(args) > 2:  # (T3): -2 gamma T (drag) or +2 gamma_G T (Gaussian thermostat)
        dT = dT + args[2] * T
    # (1.14) divided by beta: 2 zeta0 sqrt(T) [(1 - beta^3) a2 + B (a2_s - a2)],
    # with zeta0 beta^3 = xi^2 / ((1 + 3 a2_s/16) T^(3/2)) from (1.9).
    # xi = 0 exactly (free cooling) must stay 0 even where T^(3/2) underflows.
    drive_term = jnp.where(xi2 == 0, 0.0, xi2 / ((1 + 3 * model.a2_s / 16) * T * sqrtT))
    da2 = 2 * sqrtT * (model.zeta0 * a2 - drive_term * a2 + model.zeta0_B * (model.a2_s - a2))
    return jnp.stack([dT, da2])


def rescaled_rhs(tau, y, args):
    """d(beta - 1, a2 - a2_s)/dtau: the pair (1.17) multiplied by a2_s."""
    x, u = y
    model = args
    beta = 1 + x
    one_minus_b3 = -x * (3 + 3 * x + x * x)  # 1 - beta^3 without cancellation
    dbeta = one_minus_b3 * (1 + 3 * model.a2_s / 16) + 3 * u / 16  # (1.17a)
    du = 4 * (one_minus_b3 * (model.a2_s + u) - model.B * u) / beta  # (1.17b) times a2_s
    return jnp.stack([dbeta, du])


def bath_rescaled_rhs(tau, y, args):
    """d(beta - 1, a2 - a2_st)/dtau of one stage under a `BathModel`, (T7): (1.17) times a2_s for white."""
    x, u = y
    m = args
    beta = 1 + x
    one_minus_b3 = -x * (3 + 3 * x + x * x)  # 1 - beta^3 without cancellation
    dbeta = m.noise * one_minus_b3 + m.lin * x + 3 * u / 16  # (T7a)
    kn = m.kappa * m.noise
    du = 4 * (kn * one_minus_b3 * (m.a2_st + u) - (m.B - 1 + kn) * u) / beta  # (T7b)
    return jnp.stack([dbeta, du])


def _rescaled_fn(model):
    # the white-noise pair (1.17) for a SonineModel, the bath's (T7) for a BathModel (a trace-time choice)
    return bath_rescaled_rhs if isinstance(model, BathModel) else rescaled_rhs


def _physical_args(model, xi2, rate):
    return (model, xi2) if rate is None else (model, xi2, rate)


def _controller(tol):
    return diffrax.PIDController(rtol=tol.rtol, atol=tol.atol)


def _event_value(v):
    # diffrax pads untriggered events with a Python 0.0 inside a lax.cond; under
    # x64 that is float64, so a float32 event value would not type-match.
    return v.astype(jnp.result_type(float))


def _rescaled_dt0(y0):
    # The rates of (1.17) grow like beta^2 for beta >> 1 and like 1/beta for
    # beta << 1 (the R -> inf and R -> 0 windows): start below both, or the
    # automatic first step overflows and every retry is rejected.
    beta0 = 1 + y0[0]
    return 1e-2 * jnp.minimum(jnp.minimum(beta0, 1 / beta0**2), 1.0)


@float64
@eqx.filter_jit
def solve_physical(model, xi2, y0, t1, *, ts=None, T_cross=None, tol=Tolerances(), rate=None):
    """Integrate (T, a2) from t = 0 under constant xi^2 = `xi2` (and the bath's linear `rate` on T, (T3)).

    Ends at `t1`, or earlier where T crosses `T_cross` (located by Newton on the
    dense solution). Returns (t_end, y_end, ys at `ts` or None, crossed flag).
    """
    y0 = jnp.asarray(y0)
    term = diffrax.ODETerm(physical_rhs)
    event = None
    if T_cross is not None:
        event = diffrax.Event(
            lambda t, y, args, **kw: _event_value(y[0] - jnp.asarray(T_cross, y.dtype)),
            root_finder=optx.Newton(rtol=tol.root_rtol, atol=tol.root_rtol * jnp.abs(T_cross)),
        )
    saveat = diffrax.SaveAt(t1=True) if ts is None else diffrax.SaveAt(ts=ts, t1=True)
    sol = diffrax.diffeqsolve(
        term,
        tol.solver(),
        jnp.zeros((), y0.dtype),
        jnp.asarray(t1, y0.dtype),
        None,
        y0,
        args=_physical_args(model, xi2, rate),
        saveat=saveat,
        stepsize_controller=_controller(tol),
        event=event,
        max_steps=tol.max_steps,
        throw=True,
    )
    crossed = sol.event_mask if T_cross is not None else jnp.asarray(False)
    return sol.ts[-1], sol.ys[-1], (None if ts is None else sol.ys[:-1]), crossed


def _log_temperature_rhs(x, y, args):
    # (t, a2) as functions of x = ln T: dt/dx = T / (dT/dt), da2/dx = T (da2/dt) / (dT/dt).
    t, a2 = y
    T = jnp.exp(x)
    dT, da2 = physical_rhs(t, jnp.stack([T, a2]), args)
    return jnp.stack([T / dT, T * da2 / dT])


@float64
@eqx.filter_jit
def solve_to_temperature(model, xi2, y0, T_cross, *, tol=Tolerances(), rate=None):
    """Integrate (1.7) + (1.14) under constant xi^2 (and the bath's `rate`, (T3)) until T = `T_cross` exactly.

    ln T is the independent variable (T moves monotonically within a window at
    fixed drive), so the end point needs no root find and t_w comes out as a
    state: robust from alpha = 0 to alpha -> 1 in float32 and float64, and
    differentiable. Returns (t_w, a2(t_w), ok): ok is False if dT/dt changed
    sign before T_cross (T never crosses it).
    """
    y0 = jnp.asarray(y0)
    x0, x1 = jnp.log(y0[0]), jnp.log(jnp.asarray(T_cross, y0.dtype))
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(_log_temperature_rhs),
        tol.solver(),
        x0,
        x1,
        None,
        jnp.stack([jnp.zeros((), y0.dtype), y0[1]]),
        args=_physical_args(model, xi2, rate),
        saveat=diffrax.SaveAt(t1=True),
        stepsize_controller=_controller(tol),
        max_steps=tol.max_steps,
        throw=False,
    )
    t_w, a2 = sol.ys[-1, 0], sol.ys[-1, 1]
    ok = (sol.result == diffrax.RESULTS.successful) & jnp.isfinite(t_w) & (t_w >= 0) & jnp.isfinite(a2)
    return t_w, a2, ok


@float64
@eqx.filter_jit
def solve_rescaled(model, y0, ts, *, tol=Tolerances(), forward_mode: bool = False, throw: bool = True):
    """Integrate (beta - 1, a2 - a2_s) of (1.17) from tau = 0 to ts[-1]; returns ys at ts.

    A `BathModel` integrates (T7) instead, in (beta - 1, a2 - a2_st).

    `forward_mode=True` differentiates by JVP (diffrax.ForwardMode): cheaper for
    Jacobians with few parameters and many outputs, as in the fit of B.
    `throw=False` returns non-finite values instead of raising (an optimiser's
    trial parameters may make the ODE blow up).
    """
    y0 = jnp.asarray(y0)
    ts = jnp.asarray(ts, y0.dtype)
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(_rescaled_fn(model)),
        tol.solver(),
        jnp.zeros((), y0.dtype),
        ts[-1],
        _rescaled_dt0(jnp.asarray(y0)),
        jnp.asarray(y0),
        args=model,
        saveat=diffrax.SaveAt(ts=ts),
        stepsize_controller=_controller(tol),
        max_steps=tol.max_steps,
        adjoint=diffrax.ForwardMode() if forward_mode else diffrax.RecursiveCheckpointAdjoint(),
        throw=throw,
    )
    return sol.ys


@float64
@eqx.filter_jit
def rescaled_extremum(model, y0, tau_max, *, component: int = 0, tol=Tolerances()):
    """The first extremum of beta (component 0) or of a2 (component 1) under (1.17).

    The first zero of that component's derivative, located as a diffrax event
    with a Newton root find on the dense solution; differentiable in the
    model's coefficients. Returns (tau*, y_component(tau*), found): for
    component 0, beta(tau*) - 1 (the hump); for 1, a2 - a2_s.
    """
    y0 = jnp.asarray(y0)
    event = diffrax.Event(
        lambda t, y, args, **kw: _event_value(_rescaled_fn(model)(t, y, args)[component]),
        root_finder=optx.Newton(rtol=tol.root_rtol, atol=tol.root_rtol),
    )
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(_rescaled_fn(model)),
        tol.solver(),
        jnp.zeros((), y0.dtype),
        jnp.asarray(tau_max, y0.dtype),
        _rescaled_dt0(jnp.asarray(y0)),
        jnp.asarray(y0),
        args=model,
        saveat=diffrax.SaveAt(t1=True),
        stepsize_controller=_controller(tol),
        event=event,
        max_steps=tol.max_steps,
    )
    return sol.ts[-1], sol.ys[-1, component], sol.event_mask
