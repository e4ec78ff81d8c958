"""The window that maximises the hump itself, found by gradient through diffrax (issue 15, item 3).

For given alpha and R = T_s(xi1)/T_s(xi0), the tau_w programme (Figs. 6-8): from the steady state at xi0, a
window of tau_w (rescaled time (1.18) of xi1) under xi1, then the drive xi with T_s(xi) = T(t_w) (beta(t_w) = 1).
The hump's extremum beta* - 1 is a function of tau_w alone; `optimal_hump_window` maximises |beta* - 1| with
`jax.grad` through the window's ODE (1.7) + (1.14) and the event that locates the extremum of (1.17), by
optimistix's BFGS on ln tau_w from half of `kovacs.optimal_waiting_time`'s tau_w, and checks it against a grid
search. R stays fixed: with R free the hump grows without bound as R -> 0 (Sec. IV.C).

What it finds: the optimum is `optimal_waiting_time`'s, the maximum of |A2(t_w) - 1|, to the optimiser's
tolerance. Not by accident: the final stage starts at beta = 1 whatever tau_w is, so the window reaches the
hump only through u0 = a2(t_w) - a2_s, and the extremum of (1.17) from (0, u0) grows monotonically with |u0|
(linearly to first order, (2.13)). Maximising the hump and maximising |A2(t_w) - 1| are one problem here; they
differ only for a final drive that does not match T(t_w).
"""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx

from . import theory
from .kovacs import optimal_waiting_time
from .precision import float64
from .programme import ProgrammeError, check_alpha, check_dim
from .sonine import SonineModel, Tolerances, rescaled_extremum, solve_physical

__all__ = ["hump_of_window", "optimal_hump_window"]

_TOL = Tolerances(max_steps=100000)


def _hump(model, R, tau_w, tau_max):
    """beta* - 1 after a window tau_w under the drive of T_s = R (traced: differentiable in tau_w)."""
    xi2 = model.drive_xi2(R)  # (1.9)
    t_w = theory.t_of_tau_traced(tau_w, R, model.zeta0)  # (1.18)
    _, y, _, _ = solve_physical(model, xi2, jnp.stack([jnp.ones_like(tau_w), model.a2_s]), t_w, tol=_TOL)
    # the final drive matches T(t_w): beta(t_w) = 1, a2(t_w) - a2_s from the window
    y0 = jnp.stack([jnp.zeros_like(tau_w), y[1] - model.a2_s])
    _, b_star, found = rescaled_extremum(model, y0, tau_max, tol=_TOL)
    return jnp.where(found, b_star, jnp.nan)


# compiled once per shape, not per call: the model, R and tau_max are arguments, not closed-over constants
_hump_jit = eqx.filter_jit(_hump)
_hump_grid = eqx.filter_jit(jax.vmap(_hump, in_axes=(None, None, 0, None)))
_hump_grad = eqx.filter_jit(jax.grad(_hump, argnums=2))


@eqx.filter_jit
def _maximise(model, R, u0, scale, tau_max):
    """BFGS on u = ln tau_w (tau_w > 0) of -scale (beta* - 1), scale = sign / |hump at the start|."""

    def loss(u, args):
        return -scale * _hump(model, R, jnp.exp(u), tau_max)

    sol = optx.minimise(loss, optx.BFGS(rtol=1e-10, atol=1e-12), u0, max_steps=200, throw=False)
    return sol.value, sol.stats["num_steps"], sol.result == optx.RESULTS.successful


def _setup(alpha, dim, temperature_ratio, B):
    alpha, dim = check_alpha(alpha), check_dim(dim)
    R = float(temperature_ratio)
    if not (0 < R < math.inf) or R == 1:
        raise ProgrammeError(f"temperature-ratio must be in (0, 1) or (1, inf) here, got {R}")
    if alpha == 1.0:
        raise ProgrammeError("alpha = 1 has no tau scale (zeta0 = 0); use alpha < 1")
    return alpha, dim, R, SonineModel.from_alpha(alpha, dim, B=B)


@float64
def hump_of_window(alpha, dim, temperature_ratio, tau_w, *, tau_max=10.0, B="explicit"):
    """beta* - 1 (the hump's extremum) after windows `tau_w` (array) under R; NaN where there is none."""
    alpha, dim, R, model = _setup(alpha, dim, temperature_ratio, B)
    taus = jnp.asarray(np.atleast_1d(np.asarray(tau_w, float)))
    return np.asarray(_hump_grid(model, jnp.asarray(R), taus, jnp.asarray(float(tau_max))))


@float64
def optimal_hump_window(alpha, dim, temperature_ratio, *, tau_max=10.0, B="explicit", grid=201):
    """The tau_w that maximises |beta* - 1|, by BFGS on ln tau_w (from half the A2 optimum) with jax.grad
    through the solves.

    Returns a dict: `tau_w` and `beta_minus_1` (the optimum), `gradient` (d(beta* - 1)/d tau_w there, ~0),
    `converged`, `start` (the A2 optimum of `optimal_waiting_time`: tau_w, t_w, A2 and the hump after it),
    and the grid search over (0, 3 x start] (`grid_tau_w`, `grid_beta_minus_1`, its best point and spacing).
    """
    alpha, dim, R, model = _setup(alpha, dim, temperature_ratio, B)
    tau_A2, t_A2, A2_star = optimal_waiting_time(alpha, dim, R, B=B)
    if tau_A2 is None:
        raise ProgrammeError(f"A2(tau_w) has no extremum at alpha = {alpha}, R = {R}: no window to optimise")
    Rj, tm = jnp.asarray(R), jnp.asarray(float(tau_max))
    b_start = float(_hump_jit(model, Rj, jnp.asarray(tau_A2), tm))
    if not math.isfinite(b_start) or b_start == 0:
        raise ProgrammeError(f"no hump after the window at alpha = {alpha} (a2_s = 0 at alpha_c?)")
    scale = math.copysign(1.0, b_start) / abs(b_start)
    # started away from the A2 optimum (half of it), so that the gradient, not the start, finds the optimum
    u, steps, ok = _maximise(model, Rj, jnp.asarray(math.log(0.5 * tau_A2)), jnp.asarray(scale), tm)
    tau_opt = float(jnp.exp(u))
    b_opt = float(_hump_jit(model, Rj, jnp.asarray(tau_opt), tm))
    grad = float(_hump_grad(model, Rj, jnp.asarray(tau_opt), tm))
    taus = np.linspace(0.0, 3 * tau_A2, grid)[1:]
    bs = hump_of_window(alpha, dim, R, taus, tau_max=tau_max, B=B)
    k = int(np.nanargmax(math.copysign(1.0, b_start) * bs))
    return {
        "alpha": alpha,
        "dim": dim,
        "temperature_ratio": R,
        "tau_w": tau_opt,
        "t_w": float(theory.t_of_tau(tau_opt, R, alpha, dim)),
        "beta_minus_1": b_opt,
        "gradient": grad,
        "converged": bool(ok),
        "optimiser_steps": int(steps),
        "start": {"tau_w": tau_A2, "t_w": t_A2, "A2": A2_star, "beta_minus_1": b_start},
        "grid_tau_w": taus,
        "grid_beta_minus_1": bs,
        "grid_best_tau_w": float(taus[k]),
        "grid_best_beta_minus_1": float(bs[k]),
        "grid_spacing": float(taus[1] - taus[0]),
    }
