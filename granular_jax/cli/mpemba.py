"""`granular-jax mpemba`: two initial states relaxing under one drive, and when their temperatures cross."""

from __future__ import annotations

from .options import add_alpha_dim, add_ensemble_options, parse_float, parse_int, signature_defaults

__all__ = ["register"]


def _mpemba(args):
    import os

    from ..mpemba import mpemba
    from .options import CLIError

    if args.plot and not os.path.isdir(os.path.dirname(os.path.abspath(args.plot))):
        raise CLIError(f"--plot: no directory for {args.plot}")  # said before a DSMC run, not after it
    res = mpemba(
        alpha=args.alpha,
        dim=args.dim,
        hot=args.hot,
        cold=args.cold,
        target_temperature=args.target_temperature,
        engine=args.engine,
        t_max=args.t_max,
        n_outputs=args.outputs,
        particles=args.particles,
        realisations=args.realisations,
        seed=args.seed,
        dtype=args.dtype,
        progress=args.progress,
    )
    out = res.to_json()
    if args.plot:
        from ..plots import save_mpemba_plot

        reference = None
        if res.engine == "dsmc":  # the Sonine curves of the same two states beside the DSMC points
            reference = mpemba(
                alpha=args.alpha, dim=args.dim, hot=args.hot, cold=args.cold,
                target_temperature=args.target_temperature, t_max=res.meta["t_max"], n_outputs=args.outputs,
            )  # fmt: skip
        save_mpemba_plot(res, args.plot, reference=reference)
        out["plot"] = args.plot
    return out


def _mpemba_text(r):
    tc = r["crossing_time"]
    err = f" +- {r['crossing_time_err']:.2g}" if r.get("crossing_time_err") is not None else ""
    lines = [
        f"Mpemba test, engine {r['engine']}, alpha = {r['alpha']}, d = {r['dim']}: hot (T, a2) = {tuple(r['hot'])}, "
        f"cold = {tuple(r['cold'])}, drive with T_s = {r['target_temperature']} ({r['effect']})",
        "  the curves do not cross before t = {:.4g}".format(r["t_max"])
        if tc is None
        else f"  T_hot = T_cold at t = {tc:.6g}{err}",
    ]
    if r.get("plot"):
        lines.append(f"  plot written to {r['plot']}")
    return lines


def register(sub):
    from ..mpemba import mpemba

    d = signature_defaults(mpemba)
    p = sub.add_parser("mpemba", help="Mpemba effect: do two initial states' temperatures cross under one drive?")
    add_alpha_dim(p, alpha_help="restitution coefficient in [0, 1)")
    for name, what in (("hot", "the hotter"), ("cold", "the colder")):
        p.add_argument(
            f"--{name}",
            nargs=2,
            type=parse_float(name),
            required=True,
            metavar=("T", "A2"),
            help=f"{what} initial state: temperature (unit T_s(xi0) = 1) and raw excess kurtosis a2",
        )
    p.add_argument(
        "--target-temperature",
        type=parse_float("target-temperature"),
        required=True,
        help="T1, the steady temperature of the common drive",
    )
    p.add_argument("--engine", choices=("sonine", "dsmc"), default=d["engine"])
    p.add_argument(
        "--t-max", type=parse_float("t-max"), default=None, help="end of the curves (default 4 in tau (1.18) of T1)"
    )
    p.add_argument("--outputs", type=parse_int("outputs"), default=d["n_outputs"], help="points (default %(default)s)")
    g = p.add_argument_group("DSMC")
    add_ensemble_options(
        g, particles=d["particles"], realisations=d["realisations"], seed=d["seed"], dtype=d["dtype"],
        seed_help="seed of the hot ensemble; cold: seed + 1 (default 0)",
    )  # fmt: skip
    p.add_argument("--json", action="store_true", help="print standard JSON")
    p.add_argument("--plot", metavar="FILE", default=None, help="write T(t) and a2(t) of both states to FILE")
    p.set_defaults(func=_mpemba, text=_mpemba_text)
