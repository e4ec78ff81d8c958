"""The `granular-jax` parser (one subcommand per module of this package) and `main`'s error handling.

Bad input becomes one line on stderr and exit status 2; a traceback means a bug.
`--json` prints standard JSON (no NaN or Infinity: undefined values are null).
"""

from __future__ import annotations

import argparse
import json
import sys

from . import dsmc, fit, kovacs, mpemba, optimise, plot, sweep, theory
from .options import CLIError

__all__ = ["main", "build_parser"]


class _Parser(argparse.ArgumentParser):
    """argparse, but a usage error is one line on stderr and exit status 2."""

    def error(self, message):
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        sys.exit(2)


def build_parser():
    p = _Parser(
        prog="granular-jax", description="Memory effect in uniformly heated granular gases (Trizac & Prados 2014)."
    )
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for command in (theory, kovacs, dsmc, mpemba, optimise, fit, sweep, plot):  # the order of `granular-jax --help`
        command.register(sub)
    return p


def _emit(obj, as_json, text_lines):
    from ..result import to_json_value

    if as_json:
        sys.stdout.write(json.dumps(to_json_value(obj), allow_nan=False) + "\n")
    else:
        sys.stdout.write("\n".join(text_lines(obj)) + "\n")


def _was_interrupted(result):
    meta = getattr(result, "meta", None)
    if isinstance(meta, dict) and meta.get("interrupted"):
        return True
    return isinstance(result, dict) and bool(result.get("interrupted"))


def main(argv=None):
    parser = build_parser()
    args = parser.parse_args(argv)
    from ..cores import use_all_cores

    use_all_cores()  # one CPU device per core, before JAX starts (granular_jax.cores)
    from ..compile_cache import use_compile_cache

    use_compile_cache()  # compiled programs kept per host between runs (granular_jax.compile_cache)
    import equinox as eqx

    from ..programme import ProgrammeError

    try:
        result = args.func(args)
        _emit(result, getattr(args, "json", False), getattr(args, "text", lambda r: [json.dumps(r)]))
        if _was_interrupted(result):  # what was computed is printed (and saved); the exit says it is partial
            sys.stderr.write(f"granular-jax {args.command}: interrupted; partial results above\n")
            return 130
    except (ProgrammeError, CLIError, ValueError, OSError) as e:
        msg = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        sys.stderr.write(f"granular-jax {args.command}: error: {msg}\n")
        return 2
    except eqx.EquinoxRuntimeError as e:
        # A solver that gave up (e.g. max_steps at an extreme input): say which, in one line.
        lines = [
            ln.strip()
            for ln in str(e).splitlines()
            if ln.strip() and not ln.strip().startswith(("File", "Above", "Below", "-"))
        ]
        msg = next((ln for ln in lines if "equinox.EquinoxRuntimeError" in ln), lines[0] if lines else "solver failure")
        msg = msg.replace("equinox.EquinoxRuntimeError: ", "")
        sys.stderr.write(f"granular-jax {args.command}: error: the numerical solver failed for these inputs: {msg}\n")
        return 2
    except ArithmeticError as e:
        sys.stderr.write(
            f"granular-jax {args.command}: error: arithmetic failure for these inputs ({type(e).__name__}: {e})\n"
        )
        return 2
    except KeyboardInterrupt:
        sys.stderr.write(f"granular-jax {args.command}: interrupted\n")
        return 130
    return 0
