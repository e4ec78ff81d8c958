"""`granular-jax sweep`: a resumable grid of Kovacs runs (granular_jax.sweep)."""

from __future__ import annotations

from .engines import ENGINES
from .options import (
    add_dask_options,
    add_thermostat_options,
    dask_from_args,
    parse_dim,
    parse_float,
    thermostat_from_args,
)

__all__ = ["register"]


def _sweep(args):
    th = thermostat_from_args(args)
    from ..programme import default_temperature_change, default_temperature_ratio
    from ..sweep import SweepSpec, run_sweep

    # One window for the whole grid: the default F is that of the protocol's default R, whatever R is given.
    if args.tau_w:
        windows = dict(tau_ws=tuple(args.tau_w), temperature_changes=None)
    elif args.temperature_change:
        windows = dict(tau_ws=None, temperature_changes=tuple(args.temperature_change))
    else:
        windows = dict(tau_ws=None, temperature_changes=(default_temperature_change(args.protocol),))
    spec = SweepSpec(
        engine=args.engine,
        alphas=tuple(args.alpha),
        protocol=args.protocol,
        temperature_ratios=tuple(args.temperature_ratio)
        if args.temperature_ratio
        else (default_temperature_ratio(args.protocol),),
        **windows,
        particles=tuple(args.particles),
        realisations=tuple(args.realisations),
        dim=args.dim,
        tau_max=args.tau_max,
        outputs=args.outputs,
        seed=args.seed,
        dtype=args.dtype,
        thermostat=th.kind,
        drag=th.drag,
    )
    scheduler, address, workers = dask_from_args(args)
    ds = run_sweep(spec, args.out, scheduler=scheduler, dask_address=address, n_workers=workers)
    ok = int((ds["status"] == "ok").sum())
    return {
        "out": args.out,
        "file": f"{args.out}/sweep.nc",
        "points": int(ds.sizes["point"]),
        "ok": ok,
        "failed": int(ds.sizes["point"]) - ok,
        "errors": [str(e) for e in ds["error"].values if str(e)],
    }


def _sweep_text(r):
    lines = [f"sweep: {r['ok']} of {r['points']} points ok, results in {r['file']}"]
    lines += [f"  failed: {e}" for e in r["errors"]]
    return lines


def register(sub):
    sw = sub.add_parser("sweep", help="a resumable grid of Kovacs runs, saved as netCDF")
    sw.add_argument("--engine", choices=tuple(ENGINES), default="sonine")
    sw.add_argument("--alpha", type=parse_float("alpha"), nargs="+", required=True)
    sw.add_argument("--dim", type=parse_dim, default=2)
    sw.add_argument("--protocol", choices=("cooling", "heating"), default="cooling")
    sw.add_argument(
        "--temperature-ratio",
        type=parse_float("temperature-ratio"),
        nargs="+",
        default=None,
        help="R values (default 0 for cooling, inf for heating)",
    )
    sww = sw.add_mutually_exclusive_group()
    sww.add_argument("--tau-w", type=parse_float("tau-w"), nargs="+", default=None)
    sww.add_argument("--temperature-change", type=parse_float("temperature-change"), nargs="+", default=None)
    sw.add_argument("--particles", type=int, nargs="+", default=[1024], help="DSMC: N values (default 1024)")
    sw.add_argument("--realisations", type=int, nargs="+", default=[100], help="DSMC: realisation counts (default 100)")
    sw.add_argument("--seed", type=int, default=0)
    sw.add_argument("--dtype", choices=("float32", "float64"), default="float32")
    sw.add_argument("--tau-max", type=parse_float("tau-max"), default=3.0)
    sw.add_argument("--outputs", type=int, default=61)
    sw.add_argument("--out", required=True, metavar="DIR", help="sweep folder (rerun the same command to resume)")
    add_dask_options(sw, what="points")
    sw.add_argument("--json", action="store_true")
    add_thermostat_options(sw)
    sw.set_defaults(func=_sweep, text=_sweep_text)
