"""Fig. 1 (fig:protocol): the cooling and heating Kovacs programmes drawn in physical time (Sec. III)."""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from .. import theory
from ..interpreter import run_stages
from ..kovacs import run_programme
from ..precision import float64
from ..programme import (
    Programme,
    SteadyState,
    kovacs_programme,
)
from ..sonine_engine import SonineEngine
from ._style import _WIDTH

__all__ = ["programme_trajectory", "protocol_data", "fig_protocol"]


@float64
def programme_trajectory(programme: Programme, *, alpha: float, dim: int = 2, n: int = 200, t_before: float = 1.0):
    """T(t), a2(t) and xi(t) of a programme in physical time: a Sonine run with dense outputs.

    The programme runs through the one interpreter on `SonineEngine(dense=n)`: every stage is integrated
    with the physical-time ODEs (1.7) + (1.14) under its own drive and recorded at `n` times evenly spread
    over it (a `TemperatureCrossing` end located first, with ln T as the clock); drives, actions and
    `MatchTemperature` are the interpreter's, exactly as in `kovacs.run_programme`. The initial steady
    state is drawn for `t_before` before t = 0. Returns a dict with `t`, `T`, `a2`, `xi` (arrays, NaN-free,
    one block per stage of non-zero duration), `stage_bounds` (the times at which stages end), `T_s` (the
    steady temperature of each stage's drive) and `xi0`.
    """
    if not isinstance(programme.initial, SteadyState):
        raise ValueError("programme_trajectory draws programmes that start from a SteadyState")
    eng = SonineEngine(alpha=alpha, dim=dim, dense=n)
    records = run_stages(programme, eng)

    def xi_of(T_s):  # the drive of steady temperature T_s, (1.11)
        return float(theory.drive_for_temperature(T_s, alpha, dim)) if T_s > 0 else 0.0

    T, a2 = float(programme.initial.T_s), eng.a2_s
    xi0 = xi_of(T)
    ts_all, T_all, a2_all, xi_all = (
        [np.array([-t_before, 0.0])],
        [np.array([T, T])],
        [np.array([a2, a2])],
        [np.array([xi0, xi0])],
    )
    bounds, T_s_list = [], []
    t0 = 0.0
    for rec in records:
        if rec["t_end"] > 0:  # an instantaneous stage (the R = inf kick) draws no block
            ts_all.append(t0 + rec["t"])
            T_all.append(rec["T"])
            a2_all.append(rec["a2"])
            xi_all.append(np.full(len(rec["t"]), xi_of(rec["T_s"])))
        t0 += rec["t_end"]
        bounds.append(t0)
        T_s_list.append(rec["T_s"])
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
