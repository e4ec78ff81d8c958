"""The log-slope's scatter over disjoint subsets of saved runs: a check of its bootstrap error.

Each run's realisations are cut into disjoint blocks of --size; B by the log-slope at its defaults (the
run's calibrated a2_s, its error left out: it is common to every block) is taken on each block alone. The
blocks' standard deviation is then the error of one block measured directly, to set beside the bootstrap
error of a run of that size (docs/results.md, Table I at N = 10^4, alpha = 0.8).

    python scripts/log_slope_subsets.py RUN.npz [RUN2.npz ...] --alpha 0.8 --size 4096 --out FILE.json
"""

from __future__ import annotations

import argparse
import json

import numpy as np


def main(argv=None):
    from granular_jax.dsmc.io import kurtosis_decay
    from granular_jax.log_slope import log_slope_B

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", help="saved Kovacs runs (--out of granular-jax kovacs)")
    ap.add_argument("--alpha", type=float, required=True, help="the runs' alpha (for the default window)")
    ap.add_argument("--size", type=int, default=4096, help="realisations per block (default 4096)")
    ap.add_argument("--out", help="write the blocks' B to this JSON file")
    args = ap.parse_args(argv)
    if args.size < 4:
        raise SystemExit(f"--size must be at least 4 realisations, got {args.size}")
    blocks = {}
    for path in args.runs:
        d = kurtosis_decay(path)
        R = np.asarray(d.a2)
        if R.shape[0] < args.size:
            raise SystemExit(
                f"--size {args.size} is more than {path}'s {R.shape[0]} realisations: choose a smaller --size"
            )
        cal = d.calibration
        Bs = []
        for k in range(R.shape[0] // args.size):
            part = R[k * args.size : (k + 1) * args.size]
            try:
                f = log_slope_B(
                    d.tau, per_realisation=part, a2_steady=cal["a2_steady"], alpha=args.alpha, dim=d.dim, n_bootstrap=0
                )
            except ValueError as e:  # too few resolved points in a block: say which, in one line
                msg = f"block {k} of {path} (--size {args.size}): {e}; a larger --size resolves more"
                raise SystemExit(msg) from None
            Bs.append(float(f.B))
        blocks[path] = Bs
        v = np.array(Bs)
        sd = v.std(ddof=1) if len(v) > 1 else float("nan")
        print(
            f"{path}: {len(v)} blocks of {args.size}, B = {np.round(v, 3).tolist()}, mean {v.mean():.4f}, sd {sd:.4f}"
        )
    v = np.concatenate([np.array(b) for b in blocks.values()])
    if len(v) < 2:
        raise SystemExit(f"only {len(v)} block of --size {args.size}: a scatter needs at least 2 (a smaller --size)")
    sd = float(v.std(ddof=1))
    print(
        f"all: {len(v)} blocks, mean {v.mean():.4f}, sd {sd:.4f}"
        f" (one block's error; sd/sqrt(n) {sd / np.sqrt(len(v)):.4f})"
    )
    if args.out:
        with open(args.out, "w") as f:
            json.dump(
                {"size": args.size, "alpha": args.alpha, "blocks": blocks, "sd": sd, "mean": float(v.mean())},
                f,
                indent=1,
            )


if __name__ == "__main__":
    main()
