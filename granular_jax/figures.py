"""The figures of the first-Sonine theory (paper Secs. II-V), from the package's own numbers.

Every figure has a `*_data` function that computes the numbers behind it with
the package (`theory`, `kovacs`, `sonine`, `programme`) and returns a dict of
numpy arrays and floats, and a figure function that draws that dict (computing
it first when `data` is None) and returns a `matplotlib.figure.Figure`. Nothing
here is typed in from the paper: the curves, the optimal waiting times, the
phase diagram's signs and Table II's entries are all computed.

Figures are built with `matplotlib.figure.Figure` directly (no pyplot state, no
GUI backend needed); save them with `fig.savefig(path)`.

| function | paper |
|---|---|
| `fig_protocol` | Fig. 1 (fig:protocol), drawn from `kovacs_programme`s run in physical time |
| `fig_a2_ratio` | Fig. 2 (fig:a2ratio) with its insets a2_s and B ((1.15) and (eq:B)) |
| `fig_kovacs_humps` | the theory analogue of Figs. 3 and 5: (2.13) beside the Sonine ODE |
| `fig_waiting_cooling` | Fig. 6 (fig:waiting_cool_alpha0.3) |
| `fig_waiting_heating` | Fig. 7 (fig:waiting_heat_alpha0.3) |
| `fig_waiting_alphas` | Fig. 8 (fig:waiting_cool_alpha_all) |
| `fig_optimal_waiting_time` | tau_w* and t_w* vs R: t_w* diverges as R -> 0 (Sec. IV.B) |
| `fig_phase_diagram` | Fig. 9 (phase_diag), signs computed on a grid |
| `fig_reference_state` | Fig. 10 (fig:reference) with the ratio (2.21) |
| `table2_rows`, `table2_markdown` | Table II (table:summary) |
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
from matplotlib.figure import Figure

from . import theory
from .kovacs import kovacs, optimal_waiting_time, run_programme, window_A2_curve, window_A2_limit
from .precision import float64
from .programme import (
    Drive,
    Duration,
    GaussianKick,
    Programme,
    RescaleTo,
    SteadyState,
    TemperatureCrossing,
    kovacs_programme,
)
from .sonine import SonineModel, Tolerances, rescaled_rhs, solve_physical, solve_rescaled, solve_to_temperature

__all__ = [
    "programme_trajectory",
    "protocol_data",
    "fig_protocol",
    "a2_ratio_data",
    "fig_a2_ratio",
    "kovacs_humps_data",
    "fig_kovacs_humps",
    "waiting_data",
    "fig_waiting_cooling",
    "fig_waiting_heating",
    "waiting_alphas_data",
    "fig_waiting_alphas",
    "optimal_waiting_time_data",
    "fig_optimal_waiting_time",
    "hump_sign_grid",
    "phase_diagram_data",
    "fig_phase_diagram",
    "reference_state_data",
    "fig_reference_state",
    "table2_rows",
    "table2_markdown",
]

_WIDTH = 6.4  # inches: one figure per printed column pair, readable at 100 dpi


def _tau_w_grid(tau_w_max: float, n: int) -> np.ndarray:
    return np.linspace(0.0, tau_w_max, n)


# --- Fig. 1: the protocol, from actual programmes --------------------------------


def _stage_T_s(stage, T_now):
    if isinstance(stage.drive, Drive):
        return float(stage.drive.T_s)
    return float(stage.drive.target) if stage.drive.target is not None else T_now


@float64
def programme_trajectory(programme: Programme, *, alpha: float, dim: int = 2, n: int = 200, t_before: float = 1.0):
    """T(t), a2(t) and xi(t) of a programme in physical time, from the Sonine ODEs (1.7) + (1.14).

    Each stage is integrated with `sonine.solve_physical` under its own drive
    (a `TemperatureCrossing` end is located with `sonine.solve_to_temperature`)
    (a `MatchTemperature(None)` drive reads T at the stage's start, as the
    engines do); `RescaleTo` and `GaussianKick` jump T at the stage's end (the
    kick changes a2 as the theory/sonine engines do). The initial steady state
    is drawn for `t_before` before t = 0. Returns a dict with `t`, `T`, `a2`,
    `xi` (arrays, NaN-free, one block per stage), `stage_bounds` (the times at
    which stages end) and `T_s` (the steady temperature of each stage's drive).
    """
    if not isinstance(programme.initial, SteadyState):
        raise ValueError("programme_trajectory draws programmes that start from a SteadyState")
    model = SonineModel.from_alpha(alpha, dim)
    z = float(model.zeta0)
    T = float(programme.initial.T_s)
    a2 = float(model.a2_s)
    xi0 = float(theory.drive_for_temperature(T, alpha, dim))
    ts_all, T_all, a2_all, xi_all = (
        [np.array([-t_before, 0.0])],
        [np.array([T, T])],
        [np.array([a2, a2])],
        [np.array([xi0, xi0])],
    )
    bounds, T_s_list = [], []
    t0 = 0.0
    for stage in programme.stages:
        T_s = _stage_T_s(stage, T)
        xi = float(theory.drive_for_temperature(T_s, alpha, dim)) if T_s > 0 else 0.0
        xi2 = jnp.asarray(xi**2)
        y0 = jnp.asarray([T, a2])
        if isinstance(stage.end, Duration):
            t1 = stage.end.t if stage.end.t is not None else 2 * stage.end.tau / (z * math.sqrt(T_s))  # (1.18)
        elif isinstance(stage.end, TemperatureCrossing):
            t1, _, ok = solve_to_temperature(model, xi2, y0, jnp.asarray(stage.end.T))
            if not bool(ok):
                raise ValueError(f"T never crosses {stage.end.T} in stage {stage.name!r}")
            t1 = float(t1)
        else:
            raise ValueError(f"unsupported end condition {stage.end!r}")
        if t1 > 0:
            # n - 1 consecutive solves of one step each: the same compiled solve the
            # engines use (no output grid), restarted from the previous end point.
            ts = np.linspace(0.0, t1, n)
            ys = np.empty((n, 2))
            ys[0] = T, a2
            y = y0
            for k in range(1, n):
                _, y, _, _ = solve_physical(model, xi2, y, jnp.asarray(ts[k] - ts[k - 1]))
                ys[k] = np.asarray(y)
            ts_all.append(t0 + ts)
            T_all.append(ys[:, 0])
            a2_all.append(ys[:, 1])
            xi_all.append(np.full(n, xi))
            T, a2 = float(ys[-1, 0]), float(ys[-1, 1])
        if isinstance(stage.action, RescaleTo):
            T = float(stage.action.T)
        elif isinstance(stage.action, GaussianKick):
            a2 = a2 * (T / stage.action.T) ** (2 / (1 + 3 * float(model.a2_s) / 16))
            T = float(stage.action.T)
        t0 += t1
        bounds.append(t0)
        T_s_list.append(T_s)
    return {
        "t": np.concatenate(ts_all),
        "T": np.concatenate(T_all),
        "a2": np.concatenate(a2_all),
        "xi": np.concatenate(xi_all),
        "stage_bounds": np.asarray(bounds),
        "T_s": np.asarray(T_s_list),
        "xi0": xi0,
    }


@float64
def protocol_data(
    alpha: float = 0.8,
    dim: int = 2,
    *,
    R_cool: float = 0.25,
    R_heat: float = 4.0,
    tau_w: float = 0.5,
    tau_max: float = 3.0,
    n: int = 200,
):
    """The cooling and heating Kovacs programmes of Fig. 1, in physical time.

    Default alpha = 0.8 > alpha_c: the 'normal' behaviour that the paper's
    sketch depicts (T maximum after cooling, minimum after heating). Each
    protocol also carries the sonine engine's own run of the same programme
    (`engine`: t_w, T(t_w), a2(t_w), the hump extremum) as a cross-check.
    """
    out = {"alpha": alpha, "dim": dim}
    for name, R in (("cooling", R_cool), ("heating", R_heat)):
        prog = kovacs_programme(name, R, tau_w=tau_w, tau_max=tau_max)
        traj = programme_trajectory(prog, alpha=alpha, dim=dim, n=n)
        res = run_programme(prog, alpha=alpha, dim=dim, engine="sonine")
        traj.update(
            R=R,
            tau_w=tau_w,
            engine={
                "t_w": res.meta["t_w"],
                "T_final_drive": res.meta["T_final_drive"],
                "a2_ini": res.meta["a2_ini"],
                "extremum": res.extremum,
            },
        )
        out[name] = traj
    return out


@float64
def fig_protocol(data=None, **kw) -> Figure:
    """Fig. 1: xi(t) (top) and T(t) (bottom) for the cooling (a) and heating (b) programmes.

    The insets zoom on T(t)/T_s(xi) - 1 after t_w: the hump that the main
    panels cannot show (it is ~1e-4 of T).
    """
    d = protocol_data(**kw) if data is None else data
    fig = Figure(figsize=(_WIDTH * 1.3, 6.0), layout="constrained")
    axs = fig.subplots(2, 2, sharex="col")
    for j, name in enumerate(("cooling", "heating")):
        tr = d[name]
        t, T, xi = tr["t"], tr["T"], tr["xi"]
        t_w = tr["stage_bounds"][0]
        xi0 = tr["xi0"]
        ax = axs[0, j]
        ax.plot(t, xi / xi0, "k-", drawstyle="steps-post")
        ax.axvline(t_w, color="0.6", ls=":")
        xi_vals = [1.0, tr["xi"][np.searchsorted(t, 0.5 * t_w)] / xi0, tr["xi"][-1] / xi0]
        for v, lab in zip(xi_vals, (r"$\xi_0$", r"$\xi_1$", r"$\xi$")):
            ax.annotate(lab, (t[-1], v), xytext=(4, 0), textcoords="offset points", va="center", fontsize=11)
        ax.set_ylabel(r"$\xi(t)/\xi_0$")
        ax.set_title(
            f"({'ab'[j]}) {name}: $T_s(\\xi_1)/T_s(\\xi_0)={tr['R']:g}$, $\\tau_w={tr['tau_w']:g}$",
            fontsize=10,
        )
        ax = axs[1, j]
        ax.plot(t, T, "C0-", lw=1.8)
        for level, lab, col in (
            (1.0, r"$T_s(\xi_0)$", "0.5"),
            (tr["T_s"][0], r"$T_s(\xi_1)$", "0.5"),
            (tr["T_s"][1], r"$T_s(\xi)=T(t_w)$", "C3"),
        ):
            ax.axhline(level, color=col, ls="--", lw=0.8)
            ax.text(t[-1], level, lab, ha="right", va="bottom", fontsize=8, color=col)
        ax.axvline(t_w, color="0.6", ls=":")
        ax.set_xlabel(r"$t$ (units $m=\sigma=n=1$)")
        ax.set_ylabel(r"$T(t)/T_s(\xi_0)$")
        ax.text(t_w, 0.02, r" $t_w$", va="bottom", ha="left", fontsize=10, transform=ax.get_xaxis_transform())
        # inset: the hump after t_w
        after = t >= t_w
        ins = ax.inset_axes([0.42, 0.3, 0.52, 0.4] if name == "cooling" else [0.42, 0.2, 0.52, 0.4])
        rel = T[after] / tr["T_s"][1] - 1
        ins.plot(t[after] - t_w, rel * 1e4, "C0-")
        ins.axhline(0, color="C3", ls="--", lw=0.8)
        ins.set_title(r"zoom: $10^4\,[T/T_s(\xi)-1]$ vs $t-t_w$", fontsize=7, pad=2)
        ins.tick_params(labelsize=7)
    fig.suptitle(
        f"Kovacs programmes, $\\alpha={d['alpha']:g}$, $d={d['dim']}$ (first-Sonine ODEs (1.7)+(1.14))", fontsize=11
    )
    return fig


# --- Fig. 2 ---------------------------------------------------------------------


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


# --- Kovacs humps: theory analogue of Figs. 3 and 5 ------------------------------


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


# --- Fig. 9: phase diagram ----------------------------------------------------------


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

    `alpha_flip[j]`: the alpha where the sign flips at xi_ratio[j], bisected to ~1e-7.
    """
    alphas = np.linspace(0.0, 0.98, n_alpha)
    half = n_xi // 2
    xr = np.concatenate([np.geomspace(xi_min, 1.0, half + 1)[:-1], np.geomspace(1.0, xi_max, half + 1)[1:]])
    sign, b_ext, du = hump_sign_grid(alphas, xr, dim, tau_w=tau_w, n_tau=n_tau)
    # Where the sign flips along alpha, bisect (on the same computation) to locate the boundary.
    flips = np.full(xr.size, np.nan)
    for j in range(xr.size):
        ch = np.nonzero(np.diff(sign[:, j]))[0]
        if len(ch) != 1:
            continue
        lo, hi = alphas[ch[0]], alphas[ch[0] + 1]
        s_lo = sign[ch[0], j]
        for _ in range(n_bisect):
            mid = 0.5 * (lo + hi)
            s_mid = hump_sign_grid([mid], [xr[j]], dim, tau_w=tau_w, n_tau=n_tau)[0][0, 0]
            lo, hi = (mid, hi) if s_mid == s_lo else (lo, mid)
        flips[j] = 0.5 * (lo + hi)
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


# --- Fig. 10: long times -------------------------------------------------------------


@float64
def reference_state_data(
    alpha: float = 0.3, dim: int = 2, *, temperature_change: float = 0.01, tau_max: float = 10.0, n: int = 501
):
    """Fig. 10: a2 - a2_s and beta - 1 after t_w up to tau_max, with (2.17)/(2.15) and (2.21).

    The state at t_w is the sonine engine's (cooling, R = 0 free-cooling window
    to F = `temperature_change`, as in Figs. 3-4). The tail is integrated with
    `solve_rescaled` under a pure relative tolerance (rtol 1e-11, atol 1e-30)
    so that |a2 - a2_s| keeps its digits down to ~1e-17 at tau = 10; the
    engine's own output (default atol 1e-14) is kept as `engine_u` for tau <= 5.
    `slope_linear` is the exact slow-eigenvector slope (A2-1)/(beta-1) of the
    linearised (1.17), which differs from -64 gamma at O(a2_s).
    """
    res = kovacs(
        alpha=alpha,
        dim=dim,
        protocol="cooling",
        temperature_ratio=0.0,
        temperature_change=temperature_change,
        tau_max=5.0,
        engine="sonine",
    )
    model = SonineModel.from_alpha(alpha, dim)
    a2s, B = float(model.a2_s), float(model.B)
    u0 = res.meta["a2_ini"] - a2s
    dA2 = u0 / a2s
    ts = np.linspace(0.0, tau_max, n)
    ys = np.asarray(
        solve_rescaled(
            model, jnp.asarray([0.0, u0]), jnp.asarray(ts), tol=Tolerances(rtol=1e-11, atol=1e-30, max_steps=200000)
        )
    )
    x, u = ys[:, 0], ys[:, 1]
    asym_u = a2s * np.asarray(theory.A2_long_time(ts, dA2, a2s, B))  # a2 - a2_s = a2_s (A2 - 1), (2.17) with (2.15)
    zeroth_u = u0 * np.exp(-4 * B * ts)  # (2.8b)
    J = np.asarray(jax.jacfwd(lambda y: rescaled_rhs(0.0, y, model))(jnp.zeros(2)))
    w, V = np.linalg.eig(J)
    slow = V[:, int(np.argmax(w.real))].real
    slope_lin = (slow[1] / a2s) / slow[0]
    sign_change = np.nonzero(np.diff(np.sign(u)))[0]
    i_min = int(np.argmin(u)) if dA2 > 0 else int(np.argmax(u))
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = (u / a2s) / x
    return {
        "alpha": alpha,
        "dim": dim,
        "tau": ts,
        "beta_minus_1": x,
        "a2_minus_a2_s": u,
        "asymptote": asym_u,
        "zeroth_order": zeroth_u,
        "ratio": ratio,
        "minus_64_gamma": float(theory.universal_slope(B)),
        "slope_linear": float(slope_lin),
        "a2_s": a2s,
        "B": B,
        "a2_ini_minus_a2_s": u0,
        "tau_sign_change": float(ts[sign_change[0]]) if len(sign_change) else None,
        "tau_extreme": float(ts[i_min]),
        "u_extreme": float(u[i_min]),
        "engine_tau": res.tau,
        "engine_u": res.a2 - a2s,
    }


@float64
def fig_reference_state(data=None, **kw) -> Figure:
    """Fig. 10: (a) zoom of a2 - a2_s for tau >= 1, (b) |a2 - a2_s| on a log scale, (c) (A2-1)/(beta-1)."""
    d = reference_state_data(**kw) if data is None else data
    fig = Figure(figsize=(_WIDTH * 1.6, 3.8), layout="constrained")
    a, b, c = fig.subplots(1, 3)
    t, u, asym = d["tau"], d["a2_minus_a2_s"], d["asymptote"]
    z = (t >= 1) & (t <= 5)
    a.plot(t[z], u[z] * 1e5, "k-", label="Sonine ODE (1.17)")
    a.plot(t[z], asym[z] * 1e5, "C3--", label="asymptote (2.17), (2.15)")
    a.plot(t[z], d["zeroth_order"][z] * 1e5, "C0:", label="zeroth order (2.8b)")
    a.axhline(0, color="0.6", lw=0.6)
    a.set_ylim(min(u[z].min(), asym[z].min()) * 1e5 * 1.3, 2.0)
    a.set_xlabel(r"$\tau-\tau_w$")
    a.set_ylabel(r"$10^5\,(a_2-a_2^{s})$")
    a.legend(fontsize=7, frameon=False, loc="upper right")
    a.set_title(f"(a) zoom, $\\tau-\\tau_w\\geq1$; min {d['u_extreme']:.2e} at {d['tau_extreme']:.2f}", fontsize=9)
    b.semilogy(t, np.abs(u), "k-", label=r"$|a_2-a_2^s|$, ODE")
    b.semilogy(t, np.abs(asym), "C3--", label="(2.17)")
    b.semilogy(t, np.abs(d["zeroth_order"]), "C0:", label="(2.8b)")
    eng = d["engine_tau"] <= 5
    b.semilogy(d["engine_tau"][eng], np.abs(d["engine_u"][eng]), "C2-", lw=0.8, alpha=0.7, label="engine (default tol)")
    b.set_ylim(1e-18, 1)
    b.set_xlabel(r"$\tau-\tau_w$")
    b.legend(fontsize=7, frameon=False, loc="upper right")
    b.set_title(f"(b) $a_2^{{ini}}-a_2^s={d['a2_ini_minus_a2_s']:.4f}$, $\\alpha={d['alpha']:g}$", fontsize=9)
    ok = t >= 0.5
    c.plot(t[ok], d["ratio"][ok], "k-", label=r"$(A_2-1)/(\beta-1)$, ODE")
    c.axhline(d["minus_64_gamma"], color="C3", ls="--", label=f"$-64\\gamma={d['minus_64_gamma']:.4f}$ (2.21)")
    c.axhline(d["slope_linear"], color="C2", ls=":", label=f"slow mode of linearised (1.17): {d['slope_linear']:.4f}")
    c.set_ylim(d["minus_64_gamma"] - 1.5, d["minus_64_gamma"] + 1.5)
    c.set_xlabel(r"$\tau-\tau_w$")
    c.legend(fontsize=7, frameon=False, loc="lower right")
    c.set_title("(c) universal reference state", fontsize=9)
    return fig


# --- Table II -----------------------------------------------------------------------


@float64
def table2_rows(
    alphas=(0.9, 0.3),
    dim: int = 2,
    *,
    R_cool: float = 1 / 25,
    R_heat: float = 25.0,
    tau_w: float = 0.25,
    engine: str = "sonine",
):
    """Table II's rows, every entry from a computed Kovacs run (`kovacs`, engine `engine`).

    For each protocol and alpha: the inelasticity ("low" if alpha > alpha_c),
    the sign of a2(t_w) - a2_s, the dissipation at t_w against the stationary
    one (the n = 3 moment (eq:moment), 1 + 3 a2/16, at equal T), the T hump
    (maximum where the computed beta - 1 extremum is negative: T = T_s/beta^2)
    and 'normal' where it is the molecular one (maximum after cooling, minimum
    after heating), 'anomalous' otherwise.
    """
    rows = []
    for protocol, R in (("cooling", R_cool), ("heating", R_heat)):
        for a in alphas:
            r = kovacs(
                alpha=a, dim=dim, protocol=protocol, temperature_ratio=R, tau_w=tau_w, engine=engine, tau_max=3.0
            )
            a2_ini, a2_s = r.meta["a2_ini"], r.meta["a2_steady"]
            diss_ini = float(theory.relative_velocity_moment(3, a2_ini))
            diss_s = float(theory.relative_velocity_moment(3, a2_s))
            b = r.extremum["beta_minus_1"]
            hump = "maximum" if b < 0 else "minimum"
            normal = (protocol == "cooling" and hump == "maximum") or (protocol == "heating" and hump == "minimum")
            rows.append(
                {
                    "protocol": protocol,
                    "R": R,
                    "tau_w": tau_w,
                    "alpha": float(a),
                    "inelasticity": "low" if a > theory.ALPHA_C else "high",
                    "alpha_vs_alpha_c": ">alpha_c" if a > theory.ALPHA_C else "<alpha_c",
                    "a2_ini_minus_a2_s": a2_ini - a2_s,
                    "sign_a2_ini_minus_a2_s": ">0" if a2_ini > a2_s else "<0",
                    "dissipation": "larger than stationary" if diss_ini > diss_s else "smaller than stationary",
                    "beta_minus_1_extremum": b,
                    "tau_extremum": r.extremum["tau"],
                    "T_hump": hump,
                    "kovacs_effect": "normal" if normal else "anomalous",
                }
            )
    return rows


@float64
def table2_markdown(rows=None, **kw) -> str:
    """Table II as a Markdown table (the paper's columns, plus the computed numbers behind them)."""
    rows = table2_rows(**kw) if rows is None else rows
    head = (
        "| protocol | inelasticity | alpha | a2_ini - a2_s | dissipation | T hump | Kovacs effect |"
        " computed at | value of a2_ini - a2_s | beta - 1 at its extremum (tau - tau_w) |\n"
        "|---|---|---|---|---|---|---|---|---|---|\n"
    )
    lines = []
    for r in rows:
        Rtxt = f"{r['R']:g}" if r["R"] >= 1 else f"1/{1 / r['R']:g}"
        lines.append(
            f'| {r["protocol"]} | "{r["inelasticity"]}" | {r["alpha_vs_alpha_c"].replace("alpha_c", " α_c")} |'
            f" {r['sign_a2_ini_minus_a2_s']} | {r['dissipation']} | {r['T_hump']} | {r['kovacs_effect']} |"
            f" α = {r['alpha']:g}, R = {Rtxt} | {r['a2_ini_minus_a2_s']:+.3e} |"
            f" {r['beta_minus_1_extremum']:+.3e} ({r['tau_extremum']:.3f}) |"
        )
    note = (
        "\n\nGenerated by `scripts/reproduce_theory_figures.py` from `granular_jax.figures.table2_rows`: "
        "each entry comes from a sonine-engine Kovacs run (window of tau_w = "
        f"{rows[0].get('tau_w', 0.25) if rows else ''} in the scale of xi1); alpha_c = 1/sqrt(2) = {theory.ALPHA_C:.4f}.\n"  # noqa: E501 (a message or table row read whole)
    )
    return head + "\n".join(lines) + note
