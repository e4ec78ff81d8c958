"""The table of steady (white noise) and HCS a3 against alpha in docs/results.md (issue 14, item 3).

Runs `granular_jax.dsmc.steady` and `granular_jax.dsmc.cool` at N = 1024 for d = 2, 3 and
alpha in ALPHAS, plus a check of the a3 estimator's finite-N bias (a3-bias, `dsmc.observables`):
the same states at N = 64. Writes docs/results/a3/a3_table.json (one entry per run: the result's
JSON, the equivalent command and its wall time); entries already there are kept (rerun with
--force to measure them again).

    PYTHONPATH=. nice -n 10 python scripts/a3_table.py            # about 15 minutes on one core
    PYTHONPATH=. nice -n 10 python scripts/a3_table.py --bias-check   # sampling check of (a3-bias), ~1 minute

`--bias-check` samples 10^5 sets of N independent velocities (Gaussian, and a Gaussian scale mixture
with a2 = 0.25, a3 = -0.1875) at N = 16..512 and writes the estimator's mean bias against the exact
Gaussian -16/((n+2)(n+4)) and the delta-method `a3_bias_iid` to docs/results/a3/a3_bias_check.json.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "docs" / "results" / "a3" / "a3_table.json"

ALPHAS = (0.0, 0.3, 0.5, 0.7, 0.8, 0.9)
N = 1024
STEADY = dict(particles=N, realisations=256, tau=20.0, relax_tau=5.0, seed=1)
COOL = dict(particles=N, realisations=512, seed=1)
# the bias check: a3 at N = 64 against N = 1024 (predicted shift from (a3-bias) ~ 1e-2 at N = 64)
CHECK = [
    ("steady", dict(alpha=0.0, dim=2, particles=64, realisations=4096, tau=20.0, relax_tau=5.0, seed=2)),
    ("steady", dict(alpha=0.0, dim=3, particles=64, realisations=4096, tau=20.0, relax_tau=5.0, seed=2)),
    ("cool", dict(alpha=0.0, dim=2, particles=64, realisations=8192, seed=2)),
    ("cool", dict(alpha=0.5, dim=2, particles=64, realisations=8192, seed=2)),
]


def _runs():
    for d in (2, 3):
        for a in ALPHAS:
            yield "steady", dict(alpha=a, dim=d, **STEADY)
            yield "cool", dict(alpha=a, dim=d, **COOL)
    yield from CHECK


def _key(kind, kw):
    return f"{kind} " + " ".join(f"{k}={kw[k]}" for k in sorted(kw))


def _command(kind, kw):
    opts = " ".join(f"--{k.replace('_', '-')} {v}" for k, v in kw.items())
    return f"granular-jax {kind} {opts} --json"


def bias_check(sets=100_000, seed=0):
    import numpy as np

    from granular_jax.dsmc import observables as obs

    rng = np.random.default_rng(seed)
    s, w = np.array([0.75, 2.0]), np.array([0.8, 0.2])  # scale mixture: a2 = <(s-1)^2>, a3 = -<(s-1)^3>
    a3_mix = -float(np.sum(w * (s - 1) ** 3))
    rows = []
    for d in (2, 3):
        mu = [float(np.sum(w * s**k) * np.prod([d + 2 * j for j in range(k)])) for k in range(1, 5)]
        for N in (16, 64, 256, 512):
            g, m = [], []
            for _ in range(20):  # in chunks: memory
                n = sets // 20
                g.append(obs.sonine_coefficients(rng.standard_normal((n, N, d)))[1])
                sc = np.where(rng.random((n, N)) < w[0], s[0], s[1])
                m.append(obs.sonine_coefficients(rng.standard_normal((n, N, d)) * np.sqrt(sc)[..., None])[1])
            g, m = np.concatenate(g), np.concatenate(m)
            rows.append(
                {
                    "dim": d,
                    "particles": N,
                    "sets": sets,
                    "gaussian_bias": float(g.mean()),
                    "gaussian_bias_err": float(g.std(ddof=1) / np.sqrt(sets)),
                    "gaussian_exact": float(obs.a3_bias_gaussian(d, N)),
                    "mixture_bias": float(m.mean() - a3_mix),
                    "mixture_bias_err": float(m.std(ddof=1) / np.sqrt(sets)),
                    "mixture_delta_method": float(obs.a3_bias_iid(mu, d, N)),
                }
            )
            print(rows[-1])
    out = OUT.parent / "a3_bias_check.json"
    out.write_text(
        json.dumps({"mixture": {"s": s.tolist(), "w": w.tolist(), "a2": 0.25, "a3": a3_mix}, "rows": rows}, indent=1)
        + "\n"
    )


def _fmt(x, e=None, nd=4):
    return f"{x:.{nd}f}" if e is None else f"{x:.{nd}f} ± {e:.{nd}f}"


def markdown(table):
    """The tables of docs/results.md from the stored runs."""
    from granular_jax.dsmc import observables as obs

    runs = {k: v for k, v in table["runs"].items()}

    def get(kind, **kw):
        base = dict(STEADY if kind == "steady" else COOL)
        base.update(kw)
        return runs.get(_key(kind, base))

    lines = [
        "| d | α | steady a3 (raw) | steady a3 (corrected) | bias (a3-bias) | HCS a3 (raw) | HCS a3 (corrected) "
        "| bias (a3-bias) | wall s (steady, HCS) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for d in (2, 3):
        for a in ALPHAS:
            st, co = get("steady", alpha=a, dim=d), get("cool", alpha=a, dim=d)
            if st is None or co is None:
                continue
            cells = [str(d), f"{a:g}"]
            for run in (st, co):
                r = run["result"]
                b = float(obs.a3_bias(r["a2_bias_corrected"], r["a3_bias_corrected"], d, N))
                cells += [_fmt(r["a3"], r["a3_err"]), _fmt(r["a3_bias_corrected"]), f"{b:+.4f}"]
            cells.append(f"{st['wall_s']:.0f}, {co['wall_s']:.0f}")
            lines.append("| " + " | ".join(cells) + " |")
    lines += [
        "",
        "| state | d | α | a3 raw at N = 64 | a3 raw at N = 1024 | difference | predicted by (a3-bias) "
        "| wall s (N = 64) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for kind, kw in CHECK:
        small = runs.get(_key(kind, kw))
        big = get(kind, alpha=kw["alpha"], dim=kw["dim"])
        if small is None or big is None:
            continue
        rs, rb = small["result"], big["result"]
        d = kw["dim"]
        a2c, a3c = rb["a2_bias_corrected"], rb["a3_bias_corrected"]
        pred = float(obs.a3_bias(a2c, a3c, d, 64) - obs.a3_bias(a2c, a3c, d, N))
        diff, err = rs["a3"] - rb["a3"], (rs["a3_err"] ** 2 + rb["a3_err"] ** 2) ** 0.5
        name = "steady (white noise)" if kind == "steady" else "HCS"
        lines.append(
            f"| {name} | {d} | {kw['alpha']:g} | {_fmt(rs['a3'], rs['a3_err'])} | {_fmt(rb['a3'], rb['a3_err'])} "
            f"| {_fmt(diff, err)} | {pred:+.4f} | {small['wall_s']:.0f} |"
        )
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--force", action="store_true", help="measure every entry again")
    ap.add_argument("--bias-check", action="store_true", help="only the sampling check of the bias formula")
    ap.add_argument("--markdown", action="store_true", help="print the tables of docs/results.md from the stored runs")
    args = ap.parse_args(argv)
    if args.markdown:
        print(markdown(json.loads(OUT.read_text())))
        return
    if args.bias_check:
        OUT.parent.mkdir(parents=True, exist_ok=True)
        t0 = time.perf_counter()
        bias_check()
        print(f"bias check: {time.perf_counter() - t0:.0f} s")
        return
    from granular_jax.dsmc import cool, steady

    table = json.loads(OUT.read_text()) if OUT.exists() and not args.force else {"runs": {}}
    OUT.parent.mkdir(parents=True, exist_ok=True)
    for kind, kw in _runs():
        key = _key(kind, kw)
        if key in table["runs"]:
            continue
        t0 = time.perf_counter()
        res = (steady if kind == "steady" else cool)(**kw, progress=False)
        wall = time.perf_counter() - t0
        table["runs"][key] = {"kind": kind, "command": _command(kind, kw), "wall_s": wall, "result": res.to_json()}
        OUT.write_text(json.dumps(table, indent=1) + "\n")  # after every run: an interrupted table keeps its runs
        print(f"{key}: a2 = {res.a2:.5f} +- {res.a2_err:.5f}, a3 = {res.a3:.5f} +- {res.a3_err:.5f} ({wall:.0f} s)")


if __name__ == "__main__":
    main()
