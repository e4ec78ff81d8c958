"""Where the Kovacs hump changes sign: the phase diagram of Sec. IV (Fig. 9, phase_diag), from the ODE (1.17).

The sign of the T hump after a Kovacs programme is set by alpha and xi1/xi0 alone (tau_w changes only its
size, Sec. IV); the first-Sonine theory puts the boundary at alpha_c = 1/sqrt(2), where a2_s (1.10)
changes sign, for cooling and heating alike, besides the trivial line xi1 = xi0. `hump_sign_grid` computes
the sign on a grid; `sign_flip_alpha` locates, by bisection on the same computation, the alpha where it flips.
"""

from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np

from . import theory
from .precision import float64
from .sonine import SonineModel, Tolerances, solve_rescaled

__all__ = ["hump_sign_grid", "sign_flip_alpha"]


@float64
def hump_sign_grid(alphas, xi_ratios, dim: int = 2, *, tau_w: float = 0.5, tau_max: float = 2.0, n_tau: int = 201):
    """Sign of the T hump after a Kovacs programme, on an (alpha, xi1/xi0) grid.

    For each point: R = T_s(xi1)/T_s(xi0) from (1.11); the window (1.17) under
    xi1 for `tau_w` (its own scale) from beta = sqrt(R), a2 = a2_s; then the
    final stage (1.17) from beta = 1 and a2(t_w), integrated to `tau_max`; the
    hump is the beta - 1 of largest modulus. Returns (T_hump_sign,
    beta_extreme, a2_ini - a2_s), arrays of shape (len(alphas),
    len(xi_ratios)); T_hump_sign is +1 for a T maximum (beta < 1) and -1 for a
    T minimum.

    Both stages are solved on grids of `n_tau` points with the tolerances of
    `kovacs.window_A2_curve`, so with n_tau = len(tau_w grid) of Figs. 6-8 one
    compiled solve serves all of them.
    """
    alphas = np.asarray(alphas, float)
    xr = np.asarray(xi_ratios, float)
    tol = Tolerances(max_steps=100000)
    ts_w = jnp.linspace(0.0, tau_w, n_tau)
    ts_f = jnp.linspace(0.0, tau_max, n_tau)
    sign = np.empty((alphas.size, xr.size))
    b_ext = np.empty_like(sign)
    du = np.empty_like(sign)
    for i, a in enumerate(alphas):
        model = SonineModel.from_alpha(a, dim, dtype=jnp.float64)
        xi0 = theory.drive_for_temperature(1.0, a, dim)  # T_s(xi0) = 1
        R = np.asarray(theory.steady_temperature(xi0 * jnp.asarray(xr), a, dim))
        for j, Rj in enumerate(R):
            yw = solve_rescaled(model, jnp.asarray([math.sqrt(Rj) - 1.0, 0.0]), ts_w, tol=tol)
            u = float(yw[-1, 1])
            x = np.asarray(solve_rescaled(model, jnp.asarray([0.0, u]), ts_f, tol=tol)[:, 0])
            b = x[int(np.argmax(np.abs(x)))]
            sign[i, j], b_ext[i, j], du[i, j] = -np.sign(b), b, u
    return sign, b_ext, du


@float64
def sign_flip_alpha(
    alphas,
    xi_ratios,
    sign,
    dim: int = 2,
    *,
    tau_w: float = 0.5,
    tau_max: float = 2.0,
    n_tau: int = 201,
    n_bisect: int = 20,
):
    """The alpha where the sign of the T hump flips, at each xi1/xi0: the dashed line of Fig. 9.

    `sign` is `hump_sign_grid(alphas, xi_ratios, dim, ...)[0]` with the same `tau_w`, `tau_max` and
    `n_tau`. Where column j changes sign exactly once along `alphas`, that step is halved `n_bisect` times
    (each midpoint's sign from `hump_sign_grid`) and its midpoint returned, to the alpha step / 2^(n_bisect + 1);
    NaN where the column changes sign never or more than once. Returns an array of len(xi_ratios).
    """
    alphas = np.asarray(alphas, float)
    xr = np.asarray(xi_ratios, float)
    flips = np.full(xr.size, np.nan)
    for j in range(xr.size):
        ch = np.nonzero(np.diff(sign[:, j]))[0]
        if len(ch) != 1:
            continue
        lo, hi = alphas[ch[0]], alphas[ch[0] + 1]
        s_lo = sign[ch[0], j]
        for _ in range(n_bisect):
            mid = 0.5 * (lo + hi)
            s_mid = hump_sign_grid([mid], [xr[j]], dim, tau_w=tau_w, tau_max=tau_max, n_tau=n_tau)[0][0, 0]
            lo, hi = (mid, hi) if s_mid == s_lo else (lo, mid)
        flips[j] = 0.5 * (lo + hi)
    return flips
