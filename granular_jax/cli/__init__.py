"""The command line: `granular-jax <command> ...` (also `python -m granular_jax`).

One module per concept: `app` (parser, `main`, errors), `options` (shared option parsers and groups),
`engines` (the `--engine` table), and one per command family: `theory`, `kovacs`, `dsmc` (steady, cool,
bench, DSMC runs of a programme), `fit` (fit-b), `sweep`, `plot`.
"""

from .app import build_parser, main

__all__ = ["main", "build_parser"]
