"""The DSMC engine's commands: `steady`, `cool`, `bench`, and the glue that runs a programme with DSMC.

Options that mirror a parameter of the function they feed (steady's run lengths, every bench option)
take their defaults from that function's signature, so the function alone defines them.
"""

from __future__ import annotations

from .options import (
    CLIError,
    add_alpha_dim,
    add_control_variate_option,
    add_dsmc_options,
    add_thermostat_options,
    dask_from_args,
    parse_int,
    signature_defaults,
    thermostat_from_args,
)

__all__ = ["kovacs_from_args", "register"]

_ALPHA_HELP = "restitution coefficient in [0, 1)"


def _check_chunk(args):
    if args.chunk < 1:
        raise CLIError(f"--chunk must be >= 1, got {args.chunk}")


def kovacs_from_args(programme, args):
    """Run `programme` with DSMC and the options in `args` (add_alpha_dim, add_dsmc_options); honours --out,
    and with add_split_options --splits (parts, one after another or on a Dask cluster with --dask)."""
    from ..dsmc.run import run_programme

    _check_chunk(args)
    kw = dict(
        alpha=args.alpha,
        dim=args.dim,
        particles=args.particles,
        realisations=args.realisations,
        key_seed=args.seed,
        dtype=args.dtype,
        scheme=args.scheme,
        calibration_realisations=args.calibration_realisations,
        calibration_tau=args.calibration_tau,
        chunk=args.chunk,
        progress=args.progress,
        out=args.out,
        group_size=args.group_size,
        candidates_per_step=args.candidates_per_step,
        thermostat=thermostat_from_args(args),
        processes=args.processes,
        control_variates=getattr(args, "control_variates", True),  # (fit-b's runs: always)
    )
    # --splits / --dask (add_split_options; commands without them run in one process)
    splits, dask = getattr(args, "splits", None), getattr(args, "dask", None)
    if splits is None and dask is None:
        return run_programme(programme, **kw)
    from ..dsmc.split import run_split

    if kw.pop("processes") not in (None, 1):
        raise CLIError("--processes does not apply with --splits (each part runs in one process of its own)")
    if splits is None:
        raise CLIError("--dask needs --splits S (the number of parts to split the realisations into)")
    if args.out is None:
        raise CLIError("--splits needs --out FILE (the parts are saved beside it, in FILE.parts, for a rerun)")
    scheduler, address, workers = dask_from_args(args)
    return run_split(programme, splits=splits, scheduler=scheduler, dask_address=address, n_workers=workers, **kw)


def _run_options(args):
    return dict(
        alpha=args.alpha,
        dim=args.dim,
        particles=args.particles,
        realisations=args.realisations,
        seed=args.seed,
        dtype=args.dtype,
        progress=args.progress,
        chunk=args.chunk,
        processes=args.processes,
    )


def _steady(args):
    from ..dsmc.measure import steady
    from ..result import to_json_value

    _check_chunk(args)
    th = thermostat_from_args(args)
    res = steady(
        **_run_options(args),
        scheme=args.scheme,
        tau=args.tau,
        relax_tau=args.relax_tau,
        kick_every=args.kick_every,
        thermostat=th,
        temperature=args.temperature,
        control_variates=args.control_variates,
    )
    return to_json_value(res)


def _cool(args):
    from ..dsmc.measure import cool
    from ..result import to_json_value

    _check_chunk(args)
    return to_json_value(cool(**_run_options(args)))


def _bench(args):
    import jax

    from ..dsmc.bench import bench
    from ..result import to_json_value

    ndev = args.devices
    if ndev is not None and (ndev < 1 or ndev > len(jax.devices())):
        raise CLIError(f"--devices must be between 1 and {len(jax.devices())}, got {ndev}")
    res = bench(
        alpha=args.alpha,
        dim=args.dim,
        particles=args.particles,
        realisations=args.realisations,
        dtype=args.dtype,
        seed=args.seed,
        scheme=args.scheme,
        collisions=args.collisions,
        relax_collisions=args.relax_collisions,
        devices=None if ndev is None else jax.devices()[:ndev],
        group_size=args.group_size,
        candidates_per_step=args.candidates_per_step,
        processes=args.processes,
    )
    return to_json_value(res)


def _bench_text(d):
    return [
        f"DSMC heated steady state, alpha={d['alpha']}, d={d['dim']}, N={d['particles']}, "
        f"realisations={d['realisations']}, {d['dtype']}, {d['scheme']} noise, {d['backend']}",
        f"  candidates/s        {d['candidates_per_s']:.3e}",
        f"  collisions/s        {d['collisions_per_s']:.3e}   (acceptance {d['acceptance']:.3f})",
        f"  timed wall          {d['seconds']:.3f} s   (CPU {d['cpu_seconds']:.3f} s; "
        f"synchronisations {100 * d['sync_share']:.1f}% of it)",
        f"  compile             {d['compile_seconds']:.3f} s",
        f"  devices             {len(d['devices'])} ({', '.join(d['devices'])}), groups of {d['group_size']} "
        f"realisations ({d['groups_per_device']} per device), K = {d['candidates_per_step']} candidates per step",
        f"  peak memory         {(d['peak_memory_bytes'] or 0) / 2**20:.1f} MiB ({d['peak_memory_kind']}); "
        f"state {d['state_bytes'] / 2**20:.1f} MiB",
    ]


def _register_steady_cool(sub):
    from ..dsmc.measure import steady

    run_length = signature_defaults(steady)
    p = sub.add_parser("steady", help="DSMC heated steady state: a2 and T / T_s(1.11)")
    add_alpha_dim(p, alpha_help=_ALPHA_HELP)
    p.add_argument(
        "--tau",
        type=float,
        default=run_length["tau"],
        help="measured length in tau (1.18) after relaxation (default %(default)s)",
    )
    p.add_argument(
        "--relax-tau",
        type=float,
        default=run_length["relax_tau"],
        help="relaxation before measuring, in tau (default %(default)s)",
    )
    p.add_argument(
        "--kick-every",
        type=parse_int("kick-every"),
        default=None,
        help="--scheme kicks: accepted collisions between kicks N_c (default max(1, round(N/1000)))",
    )
    p.add_argument("--json", action="store_true", help="print JSON")
    add_dsmc_options(p)
    add_control_variate_option(p)
    add_thermostat_options(p, temperature=True)
    p.set_defaults(func=_steady)

    q = sub.add_parser("cool", help="DSMC free cooling: Haff's law, cooling rate and a2 of the HCS")
    add_alpha_dim(q, alpha_help=_ALPHA_HELP)
    q.add_argument("--json", action="store_true", help="print JSON")
    add_dsmc_options(q)
    q.set_defaults(func=_cool)


def _register_bench(sub):
    from ..dsmc.bench import bench

    d = signature_defaults(bench)
    p = sub.add_parser("bench", help="DSMC throughput in the heated steady state (after compilation)")
    add_alpha_dim(p, alpha_help=_ALPHA_HELP)
    p.add_argument(
        "--particles", type=int, default=d["particles"], help="particles per realisation (default %(default)s)"
    )
    p.add_argument("--realisations", type=int, default=d["realisations"], help="realisations (default %(default)s)")
    p.add_argument("--dtype", choices=("float32", "float64"), default=d["dtype"], help="default %(default)s")
    p.add_argument("--seed", type=int, default=d["seed"], help="random seed (default %(default)s)")
    p.add_argument(
        "--scheme", choices=("lazy", "kicks"), default=d["scheme"], help="noise scheme (default %(default)s)"
    )
    p.add_argument(
        "--collisions",
        type=float,
        default=d["collisions"],
        help="timed collisions per particle (default %(default)s)",
    )
    p.add_argument(
        "--relax-collisions",
        type=float,
        default=d["relax_collisions"],
        help="warm-up collisions per particle before timing (default %(default)s)",
    )
    p.add_argument(
        "--devices",
        type=int,
        default=None,
        help="shard the realisations over the first D devices (default: all of them; on a CPU one per core)",
    )
    p.add_argument(
        "--group-size",
        type=int,
        default=None,
        help="realisations stepped together on one device (default: sized to the L2 cache on a CPU)",
    )
    p.add_argument(
        "--candidates-per-step",
        type=int,
        default=None,
        metavar="K",
        help="candidates per realisation per loop iteration (default from N)",
    )
    p.add_argument(
        "--processes",
        type=int,
        default=None,
        metavar="P",
        help="worker processes, one per core (default: one per core on a CPU for >= 2^17 particle-realisations)",
    )
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=_bench, text=_bench_text)


def register(sub):
    """Add `steady`, `cool` and `bench` to an argparse subparsers object (each sets `func(args) -> dict`)."""
    _register_steady_cool(sub)
    _register_bench(sub)
