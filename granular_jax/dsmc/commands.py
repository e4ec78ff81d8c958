"""Command-line glue for the DSMC engine (the CLI itself lives in `granular_jax.cli`).

- `add_dsmc_options(parser)`: --particles, --realisations, --seed, --dtype, --out, --scheme,
  --calibration-realisations, --calibration-tau, --chunk, --progress/--no-progress.
- `register(subparsers)`: the `steady` and `cool` subcommands; each sets `func(args) -> dict`.
- `kovacs_from_args(programme, args)`: runs a programme with those options (honours --out).

Bad input raises ValueError / ProgrammeError with a one-line message.
"""

from __future__ import annotations

import argparse

from ..result import to_json_value
from .measure import cool, steady
from .run import run_programme

__all__ = ["add_dsmc_options", "register", "kovacs_from_args"]


def _positive_int(name):
    def parse(s):
        try:
            v = int(s)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be an integer, got {s!r}") from None
        return v

    return parse


def add_dsmc_options(parser, *, defaults=None):
    d = {"particles": 256, "realisations": 256}
    d.update(defaults or {})
    g = parser.add_argument_group("DSMC")
    g.add_argument(
        "--particles",
        type=_positive_int("--particles"),
        default=d["particles"],
        help="particles per realisation N >= 2 (default %(default)s)",
    )
    g.add_argument(
        "--realisations",
        type=_positive_int("--realisations"),
        default=d["realisations"],
        help="independent realisations >= 1 (default %(default)s)",
    )
    g.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    g.add_argument("--dtype", choices=("float32", "float64"), default="float32", help="default float32")
    g.add_argument(
        "--scheme",
        choices=("lazy", "kicks"),
        default="lazy",
        help="noise scheme: lazy (exact, default) or kicks (the paper's)",
    )
    g.add_argument("--out", default=None, metavar="FILE", help="save the run (.npz with a JSON header)")
    g.add_argument(
        "--calibration-realisations",
        type=int,
        default=None,
        help="realisations of the calibration run of c and a2_s (default: sized from --realisations, "
        "at least 256, so that its error is under ~0.4 of the run's at a hump's extremum)",
    )
    g.add_argument(
        "--calibration-tau", type=float, default=None, help="sampling length (tau) of the calibration run (default 50)"
    )
    g.add_argument("--chunk", type=int, default=20000, help="loop iterations between progress updates")
    g.add_argument(
        "--group-size",
        type=_positive_int("--group-size"),
        default=None,
        help="realisations stepped together on one device (default: sized to the CPU's L2 cache; all of them on a GPU)",
    )
    g.add_argument(
        "--candidates-per-step",
        type=_positive_int("--candidates-per-step"),
        default=None,
        metavar="K",
        help="candidates per realisation per loop iteration, the exact block scheme "
        "(default 8 at N >= 512, else 1; docs/performance.md)",
    )
    g.add_argument(
        "--progress",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="tqdm progress bar (default: when stderr is a terminal)",
    )
    return parser


def _check_chunk(args):
    if args.chunk < 1:
        raise ValueError(f"--chunk must be >= 1, got {args.chunk}")


def kovacs_from_args(programme, args):
    """Run `programme` with the DSMC options in `args` (needs args.alpha, args.dim)."""
    _check_chunk(args)
    return run_programme(
        programme,
        alpha=args.alpha,
        dim=getattr(args, "dim", 2),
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
    )


def _steady(args):
    _check_chunk(args)
    d = steady(
        alpha=args.alpha,
        dim=args.dim,
        particles=args.particles,
        realisations=args.realisations,
        seed=args.seed,
        dtype=args.dtype,
        scheme=args.scheme,
        tau=args.tau,
        relax_tau=args.relax_tau,
        progress=args.progress,
        chunk=args.chunk,
        kick_every=args.kick_every,
    )
    return to_json_value(d)


def _cool(args):
    _check_chunk(args)
    d = cool(
        alpha=args.alpha,
        dim=args.dim,
        particles=args.particles,
        realisations=args.realisations,
        seed=args.seed,
        dtype=args.dtype,
        progress=args.progress,
        chunk=args.chunk,
    )
    return to_json_value(d)


def register(subparsers):
    """Add `steady` and `cool` to an argparse subparsers object."""
    p = subparsers.add_parser("steady", help="DSMC heated steady state: a2 and T / T_s(1.11)")
    p.add_argument("--alpha", type=float, required=True, help="restitution coefficient in [0, 1)")
    p.add_argument("--dim", type=int, default=2, help="2 or 3 (default 2)")
    p.add_argument("--tau", type=float, default=20.0, help="measured length in tau (1.18) after relaxation")
    p.add_argument("--relax-tau", type=float, default=5.0, help="relaxation before measuring, in tau")
    p.add_argument(
        "--kick-every",
        type=_positive_int("kick-every"),
        default=None,
        help="--scheme kicks: accepted collisions between kicks N_c (default max(1, round(N/1000)))",
    )
    p.add_argument("--json", action="store_true", help="print JSON")
    add_dsmc_options(p)
    p.set_defaults(func=_steady)

    q = subparsers.add_parser("cool", help="DSMC free cooling: Haff's law, cooling rate and a2 of the HCS")
    q.add_argument("--alpha", type=float, required=True, help="restitution coefficient in [0, 1)")
    q.add_argument("--dim", type=int, default=2, help="2 or 3 (default 2)")
    q.add_argument("--json", action="store_true", help="print JSON")
    add_dsmc_options(q)
    q.set_defaults(func=_cool)
    return subparsers
