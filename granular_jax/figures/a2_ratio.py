"""Fig. 2 (fig:a2ratio): a2_HCS/a2_s against alpha, with insets a2_s (1.10) and B ((1.15), (eq:B))."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
from matplotlib.figure import Figure

from .. import theory
from ..precision import float64
from ._style import _WIDTH

__all__ = ["a2_ratio_data", "fig_a2_ratio"]


@float64
def a2_ratio_data(dim: int = 2, n: int = 400, alpha_max: float = 0.99):
    """a2_HCS/a2_s, a2_s (1.10), B from (1.15) and (eq:B), and B/(B-1) against alpha.

    B/(B-1) is where the Sonine ODE with the explicit B relaxes under free
    cooling (the R -> 0 limit of A2 in Figs. 6-8), within 0.6% of a2_HCS/a2_s.
    The ratio is 0/0 at alpha_c (both kurtoses carry 1 - 2 alpha^2); the grid
    avoids that point.
    """
    alpha = np.linspace(0.0, alpha_max, n)
    alpha = alpha[np.abs(alpha - theory.ALPHA_C) > 1e-9]
    a = jnp.asarray(alpha)
    a2s = np.asarray(theory.a2_steady(a, dim))
    a2h = np.asarray(theory.a2_hcs(a, dim))
    B_e = np.asarray(theory.B_explicit(a, dim))
    B_g = np.asarray(theory.B_gmt12(a, dim))
    return {
        "dim": dim,
        "alpha": alpha,
        "ratio": a2h / a2s,
        "a2_s": a2s,
        "a2_hcs": a2h,
        "B_explicit": B_e,
        "B_gmt12": B_g,
        "B_over_B_minus_1": B_e / (B_e - 1),
        "alpha_c": theory.ALPHA_C,
    }


@float64
def fig_a2_ratio(data=None, **kw) -> Figure:
    """Fig. 2: a2_HCS/a2_s vs alpha; insets a2_s (top) and B (bottom)."""
    d = a2_ratio_data(**kw) if data is None else data
    fig = Figure(figsize=(_WIDTH, 4.8), layout="constrained")
    ax = fig.subplots()
    al = d["alpha"]
    ax.plot(al, d["ratio"], "k-", lw=1.8, label=r"$a_2^{HCS}/a_2^{s}$, (eq:a2hcs)/(1.10)")
    ax.plot(al, d["B_over_B_minus_1"], "C1--", lw=1.2, label=r"$B/(B-1)$: free cooling under (1.14), (eq:B)")
    ax.axvline(d["alpha_c"], color="0.6", ls=":", lw=1)
    ax.text(d["alpha_c"], 1.02, r" $\alpha_c$", fontsize=9, color="0.4", transform=ax.get_xaxis_transform())
    ax.set_xlabel(r"$\alpha$")
    ax.set_ylabel(r"$a_2^{HCS}/a_2^{s}$")
    ax.set_xlim(0, 1)
    top_y = max(d["ratio"].max(), d["B_over_B_minus_1"].max())
    ax.set_ylim(0.9, 0.9 + (top_y - 0.9) * 1.5)
    ax.legend(loc="upper left", fontsize=8, frameon=False)
    ax.set_title(f"Fig. 2: kurtosis ratio, $d={d['dim']}$", fontsize=10)
    top = ax.inset_axes([0.6, 0.52, 0.37, 0.3])
    top.plot(al, d["a2_s"], "C0-")
    top.axhline(0, color="0.6", lw=0.6)
    top.axvline(d["alpha_c"], color="0.6", ls=":", lw=0.8)
    top.set_title(r"$a_2^{s}$, (1.10)", fontsize=8, pad=2)
    top.tick_params(labelsize=7)
    bot = ax.inset_axes([0.1, 0.1, 0.4, 0.3])
    keep = al <= 0.9
    bot.plot(al[keep], d["B_explicit"][keep], "C2-", label="(eq:B)")
    bot.plot(al[keep], d["B_gmt12"][keep], "C3--", label="(1.15)")
    bot.set_xlabel(r"$\alpha$", fontsize=8, labelpad=1)
    bot.set_title(r"$B$", fontsize=8, pad=2)
    bot.tick_params(labelsize=7)
    bot.legend(fontsize=7, frameon=False, loc="upper left")
    return fig
