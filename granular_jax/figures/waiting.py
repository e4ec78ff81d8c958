"""Figs. 6-8 (fig:waiting_*): A2(tau_w) after the window, and the optimal waiting time tau_w*, t_w* (Sec. IV.B)."""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from .. import theory
from ..kovacs import optimal_waiting_time, window_A2_curve, window_A2_limit
from ..precision import float64
from ._style import _WIDTH

__all__ = [
    "waiting_data",
    "fig_waiting_cooling",
    "fig_waiting_heating",
    "waiting_alphas_data",
    "fig_waiting_alphas",
    "optimal_waiting_time_data",
    "fig_optimal_waiting_time",
]


def _tau_w_grid(tau_w_max: float, n: int) -> np.ndarray:
    return np.linspace(0.0, tau_w_max, n)


# --- Figs. 6-8: A2(tau_w) -------------------------------------------------------


@float64
def waiting_data(
    alpha: float = 0.3, dim: int = 2, protocol: str = "cooling", ratios=None, *, tau_w_max: float = 2.0, n: int = 201
):
    """A2(tau_w) for several R = T_s(xi1)/T_s(xi0), the converged limit, and the optimal tau_w*.

    Cooling (Fig. 6): T_s(xi0)/T_s(xi1) = 2, 4, 9, 25, 200 and the limit R -> 0.
    Heating (Fig. 7): R = 2, 4, 9, 25 and the limit R -> inf.
    """
    if ratios is None:
        ratios = (1 / 2, 1 / 4, 1 / 9, 1 / 25, 1 / 200) if protocol == "cooling" else (2.0, 4.0, 9.0, 25.0)
    tw = _tau_w_grid(tau_w_max, n)
    curves = []
    for R in ratios:
        A2 = window_A2_curve(alpha, dim, R, tw)
        tau_s, t_s, A2_s = optimal_waiting_time(alpha, dim, R)
        curves.append({"R": float(R), "A2": np.asarray(A2), "tau_w_star": tau_s, "t_w_star": t_s, "A2_star": A2_s})
    A2_lim, R_used = window_A2_limit(alpha, dim, protocol, tw)
    i = int(np.argmax(np.abs(np.asarray(A2_lim) - 1)))
    return {
        "alpha": alpha,
        "dim": dim,
        "protocol": protocol,
        "tau_w": tw,
        "curves": curves,
        "limit": {
            "A2": np.asarray(A2_lim),
            "R_used": R_used,
            "A2_extreme": float(A2_lim[i]),
            "tau_w_extreme": float(tw[i]),
        },
        "a2_hcs_over_a2_s": float(theory.a2_hcs(alpha, dim) / theory.a2_steady(alpha, dim)),
        "B_over_B_minus_1": float(theory.B_explicit(alpha, dim) / (theory.B_explicit(alpha, dim) - 1)),
    }


def _draw_waiting(ax, d, label_fmt, limit_label):
    tw = d["tau_w"]
    for k, c in enumerate(d["curves"]):
        col = f"C{k}"
        ax.plot(tw, c["A2"], "-", color=col, label=label_fmt(c["R"]))
        if c["tau_w_star"] is not None:
            ax.plot(c["tau_w_star"], c["A2_star"], "o", color=col, ms=5, mec="k", mew=0.5)
    ax.plot(tw, d["limit"]["A2"], "k--", lw=1.3, label=limit_label)
    ax.axhline(1, color="0.6", lw=0.6)
    ax.set_xlabel(r"$\tau_w$ (rescaled time (1.18) of $\xi_1$)")
    ax.set_ylabel(r"$A_2(\tau_w)=a_2(\tau_w)/a_2^{s}$")
    ax.set_xlim(0, tw[-1])


@float64
def fig_waiting_cooling(data=None, **kw) -> Figure:
    """Fig. 6: A2(tau_w), cooling, alpha = 0.3; dots mark the optimal tau_w*."""
    d = waiting_data(**{"protocol": "cooling", **kw}) if data is None else data
    fig = Figure(figsize=(_WIDTH, 4.4), layout="constrained")
    ax = fig.subplots()
    _draw_waiting(
        ax,
        d,
        lambda R: f"$T_s(\\xi_0)/T_s(\\xi_1)={1 / R:.3g}$",
        f"$R\\to0$ (converged at $R={d['limit']['R_used']:.0e}$)",
    )
    ax.axhline(
        d["a2_hcs_over_a2_s"], color="C7", ls=":", lw=1, label=f"$a_2^{{HCS}}/a_2^s={d['a2_hcs_over_a2_s']:.3f}$"
    )
    ax.axhline(d["B_over_B_minus_1"], color="C8", ls="-.", lw=0.8, label=f"$B/(B-1)={d['B_over_B_minus_1']:.3f}$")
    ax.set_ylim(0.95, d["a2_hcs_over_a2_s"] * 1.03)
    ax.legend(
        fontsize=7.5, frameon=True, framealpha=0.9, edgecolor="none", loc="upper right", bbox_to_anchor=(1.0, 0.965)
    )
    ax.set_title(
        f"Fig. 6: cooling, $\\alpha={d['alpha']:g}$; dots: optimal $\\tau_w^*$; max of $R\\to0$ curve {d['limit']['A2_extreme']:.3f}",  # noqa: E501 (a message or table row read whole)
        fontsize=9,
    )
    return fig


@float64
def fig_waiting_heating(data=None, **kw) -> Figure:
    """Fig. 7: A2(tau_w), heating, alpha = 0.3; dots mark the optimal tau_w*."""
    d = waiting_data(**{"protocol": "heating", **kw}) if data is None else data
    fig = Figure(figsize=(_WIDTH, 4.4), layout="constrained")
    ax = fig.subplots()
    _draw_waiting(
        ax,
        d,
        lambda R: f"$T_s(\\xi_1)/T_s(\\xi_0)={R:.3g}$",
        f"$R\\to\\infty$ (converged at $R={d['limit']['R_used']:.0e}$)",
    )
    ax.set_ylim(-0.03, 1.05)
    ax.legend(fontsize=8, frameon=False, loc="lower right")
    ax.set_title(f"Fig. 7: heating, $\\alpha={d['alpha']:g}$; dots: optimal $\\tau_w^*$", fontsize=9)
    return fig


@float64
def waiting_alphas_data(
    alphas=(0.0, 0.3, 0.5, 0.8, 0.9), dim: int = 2, R: float = 1 / 25, *, tau_w_max: float = 2.0, n: int = 201
):
    """Fig. 8: A2(tau_w) for the cooling protocol at R = 1/25 and several alphas, with tau_w*."""
    tw = _tau_w_grid(tau_w_max, n)
    curves = []
    for a in alphas:
        A2 = window_A2_curve(a, dim, R, tw)
        tau_s, t_s, A2_s = optimal_waiting_time(a, dim, R)
        curves.append({"alpha": float(a), "A2": np.asarray(A2), "tau_w_star": tau_s, "t_w_star": t_s, "A2_star": A2_s})
    return {"dim": dim, "R": R, "tau_w": tw, "curves": curves}


@float64
def fig_waiting_alphas(data=None, **kw) -> Figure:
    """Fig. 8: A2(tau_w), cooling, T_s(xi1)/T_s(xi0) = 1/25, several alphas."""
    d = waiting_alphas_data(**kw) if data is None else data
    fig = Figure(figsize=(_WIDTH, 4.4), layout="constrained")
    ax = fig.subplots()
    tw = d["tau_w"]
    for k, c in enumerate(d["curves"]):
        col = f"C{k}"
        ax.plot(tw, c["A2"], "-", color=col, label=f"$\\alpha={c['alpha']:g}$ ($\\tau_w^*={c['tau_w_star']:.3f}$)")
        ax.plot(c["tau_w_star"], c["A2_star"], "o", color=col, ms=5, mec="k", mew=0.5)
    ax.axhline(1, color="0.6", lw=0.6)
    ax.set_xlabel(r"$\tau_w$ (rescaled time (1.18) of $\xi_1$)")
    ax.set_ylabel(r"$A_2(\tau_w)$")
    ax.set_xlim(0, tw[-1])
    ax.legend(fontsize=8, frameon=False, loc="upper right")
    ax.set_title(f"Fig. 8: cooling, $T_s(\\xi_1)/T_s(\\xi_0)={d['R']:.3g}$; dots: optimal $\\tau_w^*$", fontsize=9)
    return fig


# --- optimal waiting time vs R ----------------------------------------------------


@float64
def optimal_waiting_time_data(
    alpha: float = 0.3, dim: int = 2, *, n: int = 25, R_min: float = 1e-6, R_max: float = 1e4
):
    """tau_w*(R) and t_w*(R) for cooling (R_min..0.8) and heating (1.25..R_max).

    t_w* = 2 tau_w* / (zeta0 sqrt(R)) with T_s(xi0) = 1: as R -> 0 tau_w* -> 0
    but t_w* diverges (Sec. IV.B).
    """
    out = {"alpha": alpha, "dim": dim}
    for name, Rs in (("cooling", np.geomspace(R_min, 0.8, n)), ("heating", np.geomspace(1.25, R_max, n))):
        res = [optimal_waiting_time(alpha, dim, R) for R in Rs]
        out[name] = {
            "R": Rs,
            "tau_w_star": np.array([np.nan if r[0] is None else r[0] for r in res]),
            "t_w_star": np.array([np.nan if r[1] is None else r[1] for r in res]),
            "A2_star": np.array([np.nan if r[2] is None else r[2] for r in res]),
        }
    c = out["cooling"]
    # Local power law of t_w* over the smallest two decades of R (negative: t_w* diverges as R -> 0).
    k = max(2, int(np.sum(c["R"] <= 100 * c["R"][0])))
    out["cooling_small_R_exponent"] = float(np.polyfit(np.log(c["R"][:k]), np.log(c["t_w_star"][:k]), 1)[0])
    out["cooling_fit_points"] = k
    return out


@float64
def fig_optimal_waiting_time(data=None, **kw) -> Figure:
    """tau_w* (left) and t_w* (right) vs R = T_s(xi1)/T_s(xi0): t_w* diverges as R -> 0."""
    d = optimal_waiting_time_data(**kw) if data is None else data
    fig = Figure(figsize=(_WIDTH * 1.3, 3.6), layout="constrained")
    a1, a2 = fig.subplots(1, 2)
    for name, col in (("cooling", "C0"), ("heating", "C3")):
        c = d[name]
        a1.semilogx(c["R"], c["tau_w_star"], "o-", color=col, ms=3, label=name)
        a2.loglog(c["R"], c["t_w_star"], "o-", color=col, ms=3, label=name)
    c = d["cooling"]
    p = d["cooling_small_R_exponent"]
    Rf = np.geomspace(c["R"][0], c["R"][d["cooling_fit_points"] - 1] * 100, 20)
    a2.loglog(
        Rf,
        3 * c["t_w_star"][0] * (Rf / c["R"][0]) ** p,
        "k--",
        lw=1,
        label=f"fit over smallest $R$: $\\propto R^{{{p:.2f}}}$ (shifted)",
    )
    for ax in (a1, a2):
        ax.axvline(1, color="0.6", lw=0.6)
        ax.set_xlabel(r"$R=T_s(\xi_1)/T_s(\xi_0)$")
        ax.legend(fontsize=8, frameon=False)
    a1.set_ylabel(r"optimal $\tau_w^*$ (scale of $\xi_1$)")
    a2.set_ylabel(r"optimal $t_w^*$ (physical, $T_s(\xi_0)=1$)")
    fig.suptitle(f"Optimal waiting time, $\\alpha={d['alpha']:g}$, $d={d['dim']}$", fontsize=10)
    return fig
