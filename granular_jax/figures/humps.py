"""The theory analogue of Figs. 3 and 5: the Kovacs hump beta - 1 from (2.13) beside the Sonine ODE (1.17)."""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from ..kovacs import run_programme
from ..precision import float64
from ..programme import kovacs_programme
from ._style import _WIDTH

__all__ = ["kovacs_humps_data", "fig_kovacs_humps"]


@float64
def kovacs_humps_data(
    alphas=(0.0, 0.3, 0.8), dim: int = 2, *, temperature_change: float = 0.01, tau_max: float = 2.0, n: int = 201
):
    """beta - 1 after t_w from the theory ((2.13)) and sonine ((1.17)) engines.

    The window is the paper's simulation protocol: free cooling (R = 0) until
    T = F T_s(xi0) with F = `temperature_change` (small: A2(t_w) is then close
    to its free-cooling value), then the drive with T_s(xi) = F.
    """
    out = {"dim": dim, "temperature_change": temperature_change, "curves": []}
    outputs = tuple(np.linspace(0.0, tau_max, n).tolist())
    for a in alphas:
        prog = kovacs_programme("cooling", 0.0, temperature_change=temperature_change, tau_max=tau_max, outputs=outputs)
        th = run_programme(prog, alpha=a, dim=dim, engine="theory")
        so = run_programme(prog, alpha=a, dim=dim, engine="sonine")
        out["curves"].append(
            {
                "alpha": float(a),
                "tau": so.tau,
                "theory": th.beta_minus_1,
                "sonine": so.beta_minus_1,
                "extremum_theory": th.extremum,
                "extremum_sonine": so.extremum,
                "A2_ini": so.A2_ini,
                "a2_ini": so.meta["a2_ini"],
                "a2_s": so.meta["a2_steady"],
                "B": so.meta["B"],
            }
        )
    return out


@float64
def fig_kovacs_humps(data=None, **kw) -> Figure:
    """beta(tau) - 1 at alpha = 0, 0.3, 0.8: (2.13) dashed, Sonine ODE (1.17) solid."""
    d = kovacs_humps_data(**kw) if data is None else data
    k = len(d["curves"])
    fig = Figure(figsize=(_WIDTH * 1.35, 3.4), layout="constrained")
    axs = np.atleast_1d(fig.subplots(1, k))
    for ax, c in zip(axs, d["curves"]):
        ax.plot(c["tau"], c["sonine"] * 1e3, "C0-", label="sonine (1.17)")
        ax.plot(c["tau"], c["theory"] * 1e3, "C3--", label="theory (2.13)")
        for key, col, m in (("extremum_sonine", "C0", "o"), ("extremum_theory", "C3", "x")):
            e = c[key]
            if e["tau"] is not None:
                ax.plot(e["tau"], e["beta_minus_1"] * 1e3, m, color=col, ms=6)
        ax.axhline(0, color="0.6", lw=0.6)
        es = c["extremum_sonine"]
        ax.set_title(
            f"$\\alpha={c['alpha']:g}$: $A_2^{{ini}}={c['A2_ini']:.3f}$\n"
            f"sonine: $\\tau^*={es['tau']:.3f}$, $\\beta-1={es['beta_minus_1']:.2e}$",
            fontsize=9,
        )
        ax.set_xlabel(r"$\tau-\tau_w$")
        ax.tick_params(labelsize=8)
    axs[0].set_ylabel(r"$10^3\,(\beta-1)$")
    axs[0].legend(fontsize=8, frameon=False)
    fig.suptitle(
        f"Kovacs humps (cooling, free-cooling window to $T(t_w)={d['temperature_change']:g}\\,T_s(\\xi_0)$, $d={d['dim']}$)",  # noqa: E501 (a message or table row read whole)
        fontsize=10,
    )
    return fig
