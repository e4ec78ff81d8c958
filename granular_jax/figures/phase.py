"""Fig. 9 (phase_diag): the sign of the T hump in (alpha, xi1/xi0), as `granular_jax.phase_diagram` computes it."""

from __future__ import annotations

import math

import numpy as np
from matplotlib.figure import Figure

from .. import theory
from ..phase_diagram import hump_sign_grid, sign_flip_alpha
from ..precision import float64
from ._style import _WIDTH

__all__ = ["phase_diagram_data", "fig_phase_diagram"]


@float64
def phase_diagram_data(
    dim: int = 2,
    *,
    n_alpha: int = 49,
    n_xi: int = 40,
    xi_min: float = 0.1,
    xi_max: float = 10.0,
    tau_w: float = 0.5,
    n_tau: int = 201,
    n_bisect: int = 20,
):
    """Fig. 9: the sign of the T hump on a grid of alpha in [0, 0.98] and xi1/xi0 (log grid, 1 excluded).

    The signs are `phase_diagram.hump_sign_grid`'s; `alpha_flip[j]`: the alpha where the sign flips at
    xi_ratio[j] (`phase_diagram.sign_flip_alpha`), bisected to ~1e-7.
    """
    alphas = np.linspace(0.0, 0.98, n_alpha)
    half = n_xi // 2
    xr = np.concatenate([np.geomspace(xi_min, 1.0, half + 1)[:-1], np.geomspace(1.0, xi_max, half + 1)[1:]])
    sign, b_ext, du = hump_sign_grid(alphas, xr, dim, tau_w=tau_w, n_tau=n_tau)
    flips = sign_flip_alpha(alphas, xr, sign, dim, tau_w=tau_w, n_tau=n_tau, n_bisect=n_bisect)
    return {
        "dim": dim,
        "alpha": alphas,
        "xi_ratio": xr,
        "T_hump_sign": sign,
        "beta_extreme": b_ext,
        "a2_ini_minus_a2_s": du,
        "alpha_c": theory.ALPHA_C,
        "tau_w": tau_w,
        "alpha_flip": flips,
    }


@float64
def fig_phase_diagram(data=None, **kw) -> Figure:
    """Fig. 9: computed sign of the T hump in (alpha, xi1/xi0); alpha_c dashed, xi1 = xi0 solid."""
    from matplotlib.colors import ListedColormap

    d = phase_diagram_data(**kw) if data is None else data
    fig = Figure(figsize=(_WIDTH, 4.6), layout="constrained")
    ax = fig.subplots()
    al, xr, s = d["alpha"], d["xi_ratio"], d["T_hump_sign"]
    cmap = ListedColormap(["#9ecae1", "#fcae91"])  # -1: T minimum (blue), +1: T maximum (red)
    ax.pcolormesh(al, xr, s.T, cmap=cmap, vmin=-1, vmax=1, shading="nearest")
    ax.set_yscale("log")
    ok = np.isfinite(d["alpha_flip"])
    ax.plot(d["alpha_flip"][ok], xr[ok], "kx", ms=5, label=r"computed sign flip (bisection)")
    ax.legend(loc="lower left", fontsize=8, framealpha=0.8)
    ax.axhline(1.0, color="k", lw=1.5)
    ax.axvline(d["alpha_c"], color="k", ls="--", lw=1.5)
    ax.set_xlabel(r"$\alpha$")
    ax.set_ylabel(r"$\xi_1/\xi_0$")
    kw_t = dict(ha="center", va="center", fontsize=9)
    ac = d["alpha_c"]
    lo, hi = xr[0], xr[-1]
    ymid_c, ymid_h = math.sqrt(lo), math.sqrt(hi)
    for x, y in ((ac / 2, ymid_c), ((1 + ac) / 2, ymid_c), (ac / 2, ymid_h), ((1 + ac) / 2, ymid_h)):
        # Label each quadrant from the sign computed nearest to its centre.
        i = int(np.argmin(np.abs(al - x)))
        j = int(np.argmin(np.abs(np.log(xr / y))))
        protocol = "cooling" if xr[j] < 1 else "heating"
        hump = "maximum" if s[i, j] > 0 else "minimum"
        normal = (protocol == "cooling") == (hump == "maximum")
        inel = "high" if al[i] < ac else "low"
        ax.text(x, y, f"{protocol}, {inel}\ninelasticity:\nT {hump},\n{'normal' if normal else 'anomalous'}", **kw_t)
    ax.set_title(
        f"Fig. 9: sign of the T hump (Sonine ODE, $\\tau_w={d['tau_w']:g}$); red: max, blue: min;\n"
        r"dashed: $\alpha_c=1/\sqrt{2}$, solid: $\xi_1=\xi_0$",
        fontsize=9,
    )
    return fig
