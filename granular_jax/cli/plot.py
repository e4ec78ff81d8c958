"""`granular-jax plot`: figures of a saved sweep (granular_jax.plots draws; B is fitted by granular_jax.fit)."""

from __future__ import annotations

from .options import CLIError

__all__ = ["register"]

KINDS = ("humps", "extrema", "A2-map", "B")


def _plot(args):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .. import plots
    from ..sweep import load_sweep

    ds = load_sweep(args.file)
    if args.kind == "humps":
        fig = plots.plot_sweep_humps(ds)
    elif args.kind == "extrema":
        fig = plots.plot_sweep_extrema(ds)
    elif args.kind == "A2-map":
        fig = plots.plot_A2_map(ds)
    else:
        from ..fit import B_fits_of_sweep

        fits = B_fits_of_sweep(ds)  # the fitter fits; the plot draws
        if not fits:
            raise CLIError("no point of this sweep has a2 error bars to fit B to (B needs a dsmc sweep)")
        fig = plots.plot_B_vs_alpha(fits, dim=int(ds.attrs.get("dim", 2)))
    fig.savefig(args.out, dpi=130)
    plt.close(fig)
    return {"plot": args.out, "kind": args.kind, "points": int(ds.sizes["point"])}


def _plot_text(r):
    return [f"{r['kind']} plot of {r['points']} points written to {r['plot']}"]


def register(sub):
    pl = sub.add_parser("plot", help="plot a saved sweep: hump families, extrema, A2(t_w) map, B against alpha")
    pl.add_argument("file", help="a sweep folder or its sweep.nc")
    pl.add_argument("--kind", choices=KINDS, default="humps")
    pl.add_argument("--out", required=True, metavar="FILE", help="image file to write (png, pdf, svg)")
    pl.add_argument("--json", action="store_true")
    pl.set_defaults(func=_plot, text=_plot_text)
