"""The Sonine ODEs integrated with diffrax.

Two forms of the same linearised first-Sonine dynamics:

- physical time, state (T, a2): Eq. (1.7) with (1.14), valid for any xi >= 0
  (xi = 0 is free cooling: a2 then relaxes to B a2_s / (B - 1)). Written with
  zeta_0 B (finite at alpha = 1) and zeta_0 T_s^(3/2) = xi^2 / (1 + 3 a2_s/16),
  so neither T_s nor beta is needed and xi = 0 is regular.
- rescaled time tau (1.18) of one drive, state (beta - 1, a2 - a2_s): the pair
  (1.17) multiplied through by a2_s, so that it stays regular at alpha_c
  (where A2 = a2/a2_s is undefined) and deviations of 1e-10 keep their digits.

`SonineModel` holds the coefficients as array leaves (changing alpha, B or
a2_s never recompiles); the solves are jitted functions of it.
"""

from __future__ import annotations

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import optimistix as optx

from . import theory

__all__ = [
    "SonineModel",
    "physical_rhs",
    "rescaled_rhs",
    "solve_physical",
    "solve_rescaled",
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

    @staticmethod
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


class Tolerances(eqx.Module):
    rtol: float = eqx.field(static=True, default=1e-10)
    atol: float = eqx.field(static=True, default=1e-14)
    max_steps: int = eqx.field(static=True, default=16384)

    @staticmethod
    def for_dtype(dtype):
        if jnp.dtype(dtype) == jnp.float32:
            return Tolerances(rtol=1e-6, atol=1e-9)
        return Tolerances()


def physical_rhs(t, y, args):
    """d(T, a2)/dt, Eqs. (1.7) and (1.14) in physical time (m = sigma = n = 1)."""
    T, a2 = y
    model, xi2 = args
    T = jnp.maximum(T, 0.0)
    sqrtT = jnp.sqrt(T)
    dT = xi2 - model.zeta0 * T * sqrtT * (1 + 3 * a2 / 16)  # (1.7)
    # (1.14) divided by beta: 2 zeta0 sqrt(T) [(1 - beta^3) a2 + B (a2_s - a2)],
    # with zeta0 beta^3 = xi^2 / ((1 + 3 a2_s/16) T^(3/2)) from (1.9).
    drive_term = xi2 / ((1 + 3 * model.a2_s / 16) * T * sqrtT)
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


def _controller(tol):
    return diffrax.PIDController(rtol=tol.rtol, atol=tol.atol)


def _rescaled_dt0(y0):
    # The rates of (1.17) grow like beta^2 for beta >> 1 and like 1/beta for
    # beta << 1 (the R -> inf and R -> 0 windows): start below both, or the
    # automatic first step overflows and every retry is rejected.
    beta0 = 1 + y0[0]
    return 1e-2 * jnp.minimum(jnp.minimum(beta0, 1 / beta0**2), 1.0)


@eqx.filter_jit
def solve_physical(model, xi2, y0, t1, *, ts=None, T_cross=None, tol=Tolerances()):
    """Integrate (T, a2) from t = 0 under constant xi^2 = `xi2`.

    Ends at `t1`, or earlier where T crosses `T_cross` (located by Newton on the
    dense solution). Returns (t_end, y_end, ys at `ts` or None, crossed flag).
    """
    y0 = jnp.asarray(y0)
    term = diffrax.ODETerm(physical_rhs)
    event = None
    if T_cross is not None:
        event = diffrax.Event(
            lambda t, y, args, **kw: y[0] - T_cross,
            root_finder=optx.Newton(rtol=1e-12, atol=1e-14 * jnp.abs(T_cross)),
        )
    saveat = diffrax.SaveAt(t1=True) if ts is None else diffrax.SaveAt(ts=ts, t1=True)
    sol = diffrax.diffeqsolve(
        term,
        diffrax.Tsit5(),
        0.0,
        t1,
        None,
        y0,
        args=(model, xi2),
        saveat=saveat,
        stepsize_controller=_controller(tol),
        event=event,
        max_steps=tol.max_steps,
        throw=True,
    )
    crossed = sol.event_mask if T_cross is not None else jnp.asarray(False)
    return sol.ts[-1], sol.ys[-1], (None if ts is None else sol.ys[:-1]), crossed


@eqx.filter_jit
def solve_rescaled(model, y0, ts, *, tol=Tolerances()):
    """Integrate (beta - 1, a2 - a2_s) of (1.17) from tau = 0 to ts[-1]; returns ys at ts."""
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(rescaled_rhs),
        diffrax.Tsit5(),
        0.0,
        ts[-1],
        _rescaled_dt0(jnp.asarray(y0)),
        jnp.asarray(y0),
        args=model,
        saveat=diffrax.SaveAt(ts=ts),
        stepsize_controller=_controller(tol),
        max_steps=tol.max_steps,
    )
    return sol.ys


@eqx.filter_jit
def rescaled_extremum(model, y0, tau_max, *, component: int = 0, tol=Tolerances()):
    """The first extremum of beta (component 0) or of a2 (component 1) under (1.17).

    The first zero of that component's derivative, located as a diffrax event
    with a Newton root find on the dense solution; differentiable in the
    model's coefficients. Returns (tau*, y_component(tau*), found): for
    component 0, beta(tau*) - 1 (the hump); for 1, a2 - a2_s.
    """
    event = diffrax.Event(
        lambda t, y, args, **kw: rescaled_rhs(t, y, args)[component],
        root_finder=optx.Newton(rtol=1e-12, atol=1e-14),
    )
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(rescaled_rhs),
        diffrax.Tsit5(),
        0.0,
        tau_max,
        _rescaled_dt0(jnp.asarray(y0)),
        jnp.asarray(y0),
        args=model,
        saveat=diffrax.SaveAt(t1=True),
        stepsize_controller=_controller(tol),
        event=event,
        max_steps=tol.max_steps,
    )
    return sol.ts[-1], sol.ys[-1, component], sol.event_mask
