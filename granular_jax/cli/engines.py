"""The `--engine` table: the one place where an engine's name picks how a programme is run.

Each entry runs a programme with the options in `args` and returns a `KovacsResult`; alpha and dim go
to the engine's function unchecked (it checks them, once). `sampled` engines give error bars, and
`kovacs --plot` draws them beside the Sonine curve of the same programme.
"""

from __future__ import annotations

from typing import Callable, NamedTuple

__all__ = ["Engine", "ENGINES", "sonine_reference"]


class Engine(NamedTuple):
    run: Callable  # (programme, args) -> KovacsResult
    sampled: bool


def _deterministic(name):
    def run(programme, args):
        from ..kovacs import run_programme
        from .options import thermostat_from_args

        return run_programme(
            programme, alpha=args.alpha, dim=args.dim, engine=name, thermostat=thermostat_from_args(args)
        )

    return run


def _dsmc(programme, args):
    from .dsmc import kovacs_from_args

    return kovacs_from_args(programme, args)


ENGINES = {
    "theory": Engine(_deterministic("theory"), sampled=False),
    "sonine": Engine(_deterministic("sonine"), sampled=False),
    "dsmc": Engine(_dsmc, sampled=True),
}


def sonine_reference(programme, result):
    """The Sonine curve of `programme` at the alpha, dim and bath `result` was run with (its engine checked them)."""
    from ..kovacs import run_programme
    from ..thermostats import Thermostat

    th = Thermostat(result.meta.get("thermostat", "white"), result.meta.get("drag", 0.0))
    return run_programme(programme, alpha=result.meta["alpha"], dim=result.meta["dim"], engine="sonine", thermostat=th)
