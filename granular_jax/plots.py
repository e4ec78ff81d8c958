"""Plots of results from any engine (the paper's own figures live in `figures`)."""

from __future__ import annotations

__all__ = [
    "plot_hump",
    "save_hump_plot",
    "plot_sweep_humps",
    "plot_sweep_extrema",
    "plot_A2_map",
    "plot_B_vs_alpha",
    "plot_mpemba",
    "save_mpemba_plot",
]


def plot_hump(results, ax=None, labels=None):
    """beta - 1 against tau after t_w for one or more `KovacsResult`s (error bars where present)."""
    import matplotlib

    if ax is None:
        matplotlib.use("Agg", force=False)
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(6, 4), layout="constrained")
    else:
        fig = ax.figure
    if not isinstance(results, (list, tuple)):
        results = [results]
    for i, r in enumerate(results):
        label = labels[i] if labels else r.engine
        if r.beta_minus_1_err is not None:
            ax.errorbar(
                r.tau, r.beta_minus_1, yerr=r.beta_minus_1_err, fmt="o", ms=3, capsize=0, alpha=0.7, label=label
            )
        else:
            ax.plot(r.tau, r.beta_minus_1, "-", label=label)
        ex = r.extremum
        if ex.get("tau") is not None:
            ax.plot([ex["tau"]], [ex["beta_minus_1"]], "k+", ms=10)
    ax.axhline(0.0, color="0.6", lw=0.8)
    meta = results[0].meta
    ax.set_xlabel(r"$\tau - \tau_w$ (final drive, Eq. 1.18)")
    ax.set_ylabel(r"$\beta - 1$")
    title = f"Kovacs hump, alpha = {meta.get('alpha')}, d = {meta.get('dim')}"
    ax.set_title(title)
    ax.legend()
    ax.ticklabel_format(axis="y", style="sci", scilimits=(-2, 2))
    return fig


def save_hump_plot(results, path, labels=None):
    fig = plot_hump(results, labels=labels)
    fig.savefig(path, dpi=120)
    import matplotlib.pyplot as plt

    plt.close(fig)
    return path


# --- saved sweeps (granular_jax.sweep) -------------------------------------------


def _fig(ax, size=(6, 4)):
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    if ax is None:
        fig, ax = plt.subplots(figsize=size, layout="constrained")
    return ax.figure, ax


def _label(ds, i):
    parts = [
        f"alpha={float(ds['alpha'][i]):g}",
        f"R={float(ds['temperature_ratio'][i]):g}",
        f"{ds.attrs.get('window', 'window')}={float(ds['window_value'][i]):g}",
    ]
    if int(ds["particles"][i]):
        parts.append(f"N={int(ds['particles'][i])}, M={int(ds['realisations'][i])}")
    return ", ".join(parts)


def plot_sweep_humps(ds, ax=None):
    """The family of humps beta - 1 (tau) of a sweep, one curve per point that succeeded."""
    import numpy as np

    fig, ax = _fig(ax)
    tau = ds["tau"].values
    for i in range(ds.sizes["point"]):
        if str(ds["status"].values[i]) != "ok":
            continue
        y, e = ds["beta_minus_1"].values[i], ds["beta_minus_1_err"].values[i]
        if np.all(np.isnan(e)):
            ax.plot(tau, y, "-", label=_label(ds, i))
        else:
            ax.errorbar(tau, y, yerr=e, fmt="o-", ms=2, lw=0.8, label=_label(ds, i))
    ax.axhline(0, color="0.6", lw=0.8)
    ax.set_xlabel(r"$\tau - \tau_w$")
    ax.set_ylabel(r"$\beta - 1$")
    ax.set_title(f"{ds.attrs.get('engine')} sweep, {ds.attrs.get('protocol')} programme")
    ax.legend(fontsize=6)
    ax.ticklabel_format(axis="y", style="sci", scilimits=(-2, 2))
    return fig


def plot_sweep_extrema(ds, ax=None):
    """The hump's extremum against alpha (the sign flips at alpha_c, Table II)."""
    import numpy as np

    from .theory import ALPHA_C

    fig, ax = _fig(ax)
    ok = ds["status"].values.astype(str) == "ok"
    a, y, e = ds["alpha"].values[ok], ds["extremum_beta_minus_1"].values[ok], ds["extremum_beta_minus_1_err"].values[ok]
    if np.all(np.isnan(e)):
        ax.plot(a, y, "o")
    else:
        ax.errorbar(a, y, yerr=e, fmt="o")
    ax.axvline(ALPHA_C, ls=":", c="k", label=r"$\alpha_c$")
    ax.axhline(0, color="0.6", lw=0.8)
    ax.set_xlabel(r"$\alpha$")
    ax.set_ylabel(r"extremum of $\beta - 1$")
    ax.legend()
    return fig


def plot_A2_map(ds, ax=None):
    """A2(t_w) over alpha and the window parameter of a sweep (Figs. 6-8 as a map)."""
    import numpy as np

    fig, ax = _fig(ax)
    ok = ds["status"].values.astype(str) == "ok"
    sc = ax.scatter(
        ds["alpha"].values[ok], ds["window_value"].values[ok], c=ds["A2_ini"].values[ok], s=60, cmap="viridis"
    )
    fig.colorbar(sc, ax=ax, label=r"$A_2(t_w)$")
    ax.set_xlabel(r"$\alpha$")
    ax.set_ylabel(ds.attrs.get("window", "window"))
    if np.all(ds["window_value"].values[ok] > 0):
        ax.set_yscale("log")
    return fig


def plot_B_vs_alpha(fits, ax=None, dim=2):
    """Fitted B (dicts or BFit with alpha, B, B_err) beside (eq:B) and (1.15)."""
    import numpy as np

    from . import theory

    fig, ax = _fig(ax)
    rows = [f if isinstance(f, dict) else {**f.meta, "B": f.B, "B_err": f.B_err} for f in fits]
    a = np.asarray([r["alpha"] for r in rows])
    ax.errorbar(a, [r["B"] for r in rows], yerr=[r["B_err"] for r in rows], fmt="o", label="fitted (DSMC)")
    grid = np.linspace(0, 0.95, 200)
    ax.plot(grid, theory.B_explicit(grid, dim), "-", label="(eq:B)")
    ax.plot(grid, theory.B_gmt12(grid, dim), "--", label="(1.15)")
    ax.set_ylim(0, max(6, 1.2 * max(r["B"] for r in rows)))
    ax.set_xlabel(r"$\alpha$")
    ax.set_ylabel("B")
    ax.legend()
    return fig


def plot_mpemba(result, reference=None):
    """T(t) (top) and a2(t) (bottom) of the hot and cold states of an `MpembaResult`, the crossing marked;
    `reference`: another result (e.g. the Sonine engine's beside DSMC) drawn as lines."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(2, 1, figsize=(6, 6), sharex=True, layout="constrained")
    for r, style in ((result, "o" if result.engine == "dsmc" else "-"), (reference, "-")):
        if r is None:
            continue
        for name, col in (("hot", "C3"), ("cold", "C0")):
            T, a2 = getattr(r, f"T_{name}"), getattr(r, f"a2_{name}")
            Te, ae = getattr(r, f"T_{name}_err"), getattr(r, f"a2_{name}_err")
            lab = f"{name} ({r.engine})"
            if Te is not None:
                a.errorbar(r.t, T, yerr=Te, fmt=style, ms=2, color=col, alpha=0.6, label=lab)
                b.errorbar(r.t, a2, yerr=ae, fmt=style, ms=2, color=col, alpha=0.6, label=lab)
            else:
                a.plot(r.t, T, style, color=col, label=lab)
                b.plot(r.t, a2, style, color=col, label=lab)
    m = result.meta
    a.axhline(m["target_temperature"], color="0.5", ls="--", lw=0.8)
    if result.crossing_time is not None:
        for ax in (a, b):
            ax.axvline(result.crossing_time, color="k", ls=":", lw=0.8)
    a.set_ylabel("T (unit $T_s(\\xi_0)$)")
    b.set_ylabel("$a_2$")
    b.set_xlabel("t")
    a.set_title(f"Mpemba test ({m['effect']}), alpha = {m['alpha']}, d = {m['dim']}, T1 = {m['target_temperature']}")
    a.legend(fontsize=8)
    return fig


def save_mpemba_plot(result, path, reference=None):
    fig = plot_mpemba(result, reference=reference)
    fig.savefig(path, dpi=120)
    import matplotlib.pyplot as plt

    plt.close(fig)


def plot_optimal(result, curves, dsmc=None):
    """|T/T1 - 1| (top) and |a2 - a2_s| / |a2_s| (bottom) against t for the optimised schedule, the
    two-bangs and the direct quench (`curves`: `optimal_driving.sonine_curves`), the tolerance EPS dashed
    and each reach time dotted; `dsmc` (`optimal_dsmc.confirm_with_dsmc`'s dict): its T points with errors."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    import numpy as np

    m, eps = result.meta, result.tolerance
    T1, a2s = m["to_temperature"], m["a2_steady"]
    fig, (a, b) = plt.subplots(2, 1, figsize=(6.5, 6.5), sharex=True, layout="constrained")
    reach = {"optimised": result.t_reach, "direct": result.t_reach_direct}
    reach.update({k: v["t_reach"] for k, v in result.two_bang.items() if isinstance(v, dict)})
    for i, (name, (t, T, a2)) in enumerate(curves.items()):
        col = f"C{i}"
        lab = f"{name}: t_reach = {reach.get(name, float('nan')):.4g}"
        a.semilogy(t, np.maximum(np.abs(T / T1 - 1), 1e-12), "-", color=col, label=lab)
        b.semilogy(t, np.maximum(np.abs(a2 - a2s) / abs(a2s), 1e-12), "-", color=col)
        if name in reach:
            for ax in (a, b):
                ax.axvline(reach[name], color=col, ls=":", lw=0.8)
    if dsmc is not None:
        for i, name in enumerate(("optimised", "direct")):
            d = dsmc[name]
            col = f"C{list(curves).index(name)}" if name in curves else f"C{i}"
            a.errorbar(d["t"], np.abs(d["T"] / T1 - 1), yerr=d["T_err"] / T1, fmt="o", ms=2, alpha=0.5, color=col,
                       label=f"{name} (DSMC)")  # fmt: skip
    for ax in (a, b):
        ax.axhline(eps, color="0.4", ls="--", lw=0.8)
        ax.set_ylim(eps * 1e-2, None)
    a.set_ylabel("$|T/T_1 - 1|$")
    b.set_ylabel("$|a_2 - a_{2s}| / |a_{2s}|$")
    b.set_xlabel("t (from the start of the schedule)")
    a.set_title(
        f"alpha = {m['alpha']}, d = {m['dim']}: T = {m['from_temperature']} -> {T1}, xi_max = {m['xi_max']:.4g}, "
        f"EPS = {eps:g}, gain {result.gain:.3g}",
        fontsize=9,
    )
    a.legend(fontsize=7)
    return fig


def save_optimal_plot(result, curves, path, dsmc=None):
    fig = plot_optimal(result, curves, dsmc=dsmc)
    fig.savefig(path, dpi=120)
    import matplotlib.pyplot as plt

    plt.close(fig)
