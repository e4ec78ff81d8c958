"""Option parsers and option groups shared by several commands.

Each parser turns one kind of text into a value or a one-line `ArgumentTypeError` naming the option;
range checks belong to the function that receives the value (it names the argument the same way).
"""

from __future__ import annotations

import argparse
import inspect

__all__ = [
    "CLIError",
    "parse_float",
    "parse_dim",
    "parse_int",
    "signature_defaults",
    "add_alpha_dim",
    "add_programme_options",
    "add_dsmc_options",
    "apply_window_defaults",
    "programme_from_args",
    "add_thermostat_options",
    "thermostat_from_args",
    "add_dask_options",
    "dask_from_args",
    "add_split_options",
]


class CLIError(ValueError):
    """Bad input that only the command line can see (a combination of options)."""


def parse_float(name):
    def parse(text):
        try:
            return float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number, got {text!r}") from None

    return parse


def parse_dim(text):
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"dim must be one of (2, 3), got {text!r}") from None


def parse_int(name):
    def parse(text):
        try:
            return int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be an integer, got {text!r}") from None

    return parse


def signature_defaults(fn):
    """{parameter: default} of `fn`: an option that mirrors a parameter takes its default from here,
    so the function is the one place that defines it."""
    return {k: p.default for k, p in inspect.signature(fn).parameters.items() if p.default is not p.empty}


def add_alpha_dim(parser, *, alpha_help="restitution coefficient in [0, 1]", required=True):
    parser.add_argument("--alpha", type=parse_float("alpha"), required=required, default=None, help=alpha_help)
    parser.add_argument("--dim", type=parse_dim, default=2, help="dimension, 2 or 3 (default 2)")


def add_programme_options(k):
    """The Kovacs programme's options (granular_jax.programme.kovacs_programme)."""
    k.add_argument("--protocol", choices=("cooling", "heating"), default="cooling")
    k.add_argument(
        "--temperature-ratio",
        type=parse_float("temperature-ratio"),
        default=None,
        help="R = T_s(xi1)/T_s(xi0): [0, 1) cooling, (1, inf] heating; 'inf' accepted (default 0 cooling, inf heating)",
    )
    w = k.add_mutually_exclusive_group()
    w.add_argument(
        "--tau-w", type=parse_float("tau-w"), default=None, help="window length in tau (1.18) of xi1 (0 < R < inf)"
    )
    w.add_argument(
        "--temperature-change",
        type=parse_float("temperature-change"),
        default=None,
        help="F = T(t_w)/T_s(xi0), strictly between R and 1 (default 0.01 if R = 0, 2 if R = inf, sqrt(R) otherwise)",
    )
    k.add_argument(
        "--tau-max", type=parse_float("tau-max"), default=5.0, help="output range after t_w in tau (default 5)"
    )
    k.add_argument("--outputs", type=int, default=201, help="number of output times (default 201)")
    k.add_argument(
        "--s-max",
        type=parse_float("s-max"),
        default=None,
        help="dsmc only: outputs after t_w on a grid of collisions per particle s = 2 n_acc/N from 0 to "
        "S (instead of tau; --tau-max is then unused); the final stage ends at s = S",
    )


def apply_window_defaults(args):
    """R from the protocol, F from R (granular_jax.programme's defaults), unless the user typed them."""
    from ..programme import default_temperature_change, default_temperature_ratio

    if args.temperature_ratio is None:
        args.temperature_ratio = default_temperature_ratio(args.protocol)
    if args.tau_w is None and args.temperature_change is None:
        args.temperature_change = default_temperature_change(args.protocol, args.temperature_ratio)


def programme_from_args(args):
    from ..programme import kovacs_programme

    return kovacs_programme(
        args.protocol,
        args.temperature_ratio,
        tau_w=args.tau_w,
        temperature_change=args.temperature_change,
        tau_max=args.tau_max,
        n_outputs=args.outputs,
        s_max=args.s_max,
    )


def add_dsmc_options(parser):
    """The DSMC run's options (granular_jax.dsmc.run_programme, steady, cool); None: the function's default."""
    g = parser.add_argument_group("DSMC")
    g.add_argument(
        "--particles",
        type=parse_int("--particles"),
        default=256,
        help="particles per realisation N >= 2 (default %(default)s)",
    )
    g.add_argument(
        "--realisations",
        type=parse_int("--realisations"),
        default=256,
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
        type=parse_int("--group-size"),
        default=None,
        help="realisations stepped together on one device (default: sized to the CPU's L2 cache; all of them on a GPU)",
    )
    g.add_argument(
        "--candidates-per-step",
        type=parse_int("--candidates-per-step"),
        default=None,
        metavar="K",
        help="candidates per realisation per loop iteration, the exact block scheme "
        "(default 8 at N >= 512, else 1; docs/performance.md)",
    )
    g.add_argument(
        "--processes",
        type=parse_int("--processes"),
        default=None,
        metavar="P",
        help="worker processes, each pinned to a core with its block of the realisations (default: one per core "
        "on a CPU for runs of >= 2^17 particle-realisations, else 1 = this process; results identical either way)",
    )
    g.add_argument(
        "--progress",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="tqdm progress bar (default: when stderr is a terminal)",
    )
    return parser


def add_control_variate_option(parser):
    """--control-variates / --no-control-variates (kovacs, steady): <T> with the run's zero-mean noises as
    control variates (granular_jax.dsmc.energy_balance) or the plain mean."""
    parser.add_argument(
        "--control-variates",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="estimate <T> (kovacs: of every output after t_w, hence beta - 1; steady: T_s) with the heating's "
        "and the collisions' zero-mean noises as control variates: the same mean, a 2-13x smaller variance "
        "(measured: docs/dsmc.md, 'Control variates'; default on)",
    )
    return parser


def add_ensemble_options(g, *, particles, realisations, seed=0, seed_help=None, dtype="float32"):
    """--particles, --realisations, --seed, --dtype, --progress of a command that runs a small DSMC ensemble
    beside its main (deterministic) job (mpemba, optimise)."""
    g.add_argument("--particles", type=parse_int("particles"), default=particles, help="default %(default)s")
    g.add_argument("--realisations", type=parse_int("realisations"), default=realisations, help="default %(default)s")
    g.add_argument("--seed", type=int, default=seed, help=seed_help or "default %(default)s")
    g.add_argument("--dtype", choices=("float32", "float64"), default=dtype, help="default %(default)s")
    g.add_argument("--progress", action="store_true", default=None, help="progress bars (default: on a terminal)")


def add_thermostat_options(parser, *, temperature=False):
    """--thermostat white|drag|gaussian and --drag GAMMA (issue 14, docs/thermostats.md); with `temperature`,
    also --temperature T (the steady temperature a drag measurement runs at)."""
    from ..thermostats import THERMOSTATS

    g = parser.add_argument_group("thermostat (docs/thermostats.md)")
    g.add_argument(
        "--thermostat",
        choices=THERMOSTATS,
        default="white",
        help="the bath: white (default, the paper's noise), drag (noise and friction -gamma v), gaussian (gamma_G v)",
    )
    g.add_argument(
        "--drag",
        type=parse_float("drag"),
        default=None,
        metavar="GAMMA",
        help="friction rate gamma > 0 of --thermostat drag (units of docs/thermostats.md)",
    )
    if temperature:
        g.add_argument(
            "--temperature",
            type=parse_float("temperature"),
            default=None,
            help="--thermostat drag: the first-Sonine steady temperature to run at (default 1)",
        )


def thermostat_from_args(args):
    """The `Thermostat` of --thermostat / --drag, or a one-line error naming the option."""
    from ..thermostats import check_thermostat

    kind, drag = getattr(args, "thermostat", "white"), getattr(args, "drag", None)
    if drag is not None and kind != "drag":
        raise CLIError(f"--drag needs --thermostat drag (got --thermostat {kind})")
    if kind == "drag" and drag is None:
        raise CLIError("--thermostat drag needs --drag GAMMA (a friction rate > 0)")
    if getattr(args, "temperature", None) is not None and kind != "drag":
        raise CLIError("--temperature is the drag thermostat's (white and gaussian run at xi = 1, gamma_G = 1)")
    return check_thermostat(kind, drag)


def add_dask_options(parser, *, what):
    """--dask [ADDRESS] and --workers W (sweep, kovacs --splits): `what` runs on a Dask cluster, at a scheduler's
    address, or on a local cluster of W single-threaded processes when the address is omitted."""
    parser.add_argument(
        "--dask",
        nargs="?",
        const="local",
        default=None,
        metavar="ADDRESS",
        help=f"run {what} on a Dask cluster: a scheduler address, or a local cluster if omitted",
    )
    parser.add_argument("--workers", type=int, default=2, help="local Dask cluster size (default 2)")


def dask_from_args(args):
    """run_sweep's and run_split's (scheduler, dask_address, n_workers) of --dask and --workers."""
    if args.dask is not None and args.workers < 1:
        raise CLIError(f"--workers must be >= 1, got {args.workers}")
    address = None if args.dask in (None, "local") else args.dask
    return ("dask" if args.dask else "serial"), address, args.workers


def add_split_options(parser):
    """--splits S with --dask [ADDRESS] and --workers W: one DSMC run as parts of disjoint realisations
    (granular_jax.dsmc.split, docs/dsmc.md)."""
    g = parser.add_argument_group("split (dsmc; docs/dsmc.md)")
    g.add_argument(
        "--splits",
        type=parse_int("--splits"),
        default=None,
        metavar="S",
        help="run the realisations as S parts of disjoint realisations, each saved in FILE.parts beside --out "
        "FILE and pooled into FILE (a rerun computes only the missing parts); one after another, or with --dask",
    )
    add_dask_options(g, what="the parts")
