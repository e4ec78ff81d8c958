"""Plots of results from any engine (the paper's own figures live in `figures`)."""

from __future__ import annotations

__all__ = ["plot_hump", "save_hump_plot"]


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
            ax.errorbar(r.tau, r.beta_minus_1, yerr=r.beta_minus_1_err, fmt="o", ms=3, capsize=0, alpha=0.7, label=label)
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
