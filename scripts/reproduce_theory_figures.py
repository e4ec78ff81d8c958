"""Write the first-Sonine theory figures of Trizac & Prados (2014) and Table II.

Usage:
    python scripts/reproduce_theory_figures.py [--outdir docs/figures] [--quick] [--dpi N]

Writes fig01_protocol.png, fig02_a2_ratio.png, fig03_05_kovacs_humps.png,
fig06_waiting_cooling.png, fig07_waiting_heating.png, fig08_waiting_alphas.png,
fig_optimal_waiting_time.png, fig09_phase_diagram.png, fig10_reference_state.png,
table2.md and summary.json (the key numbers) into --outdir. Every number comes
from `granular_jax` (see `granular_jax.figures`); --quick uses coarse grids.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("MPLBACKEND", "Agg")

from granular_jax import figures as F  # noqa: E402
from granular_jax.result import to_json_value  # noqa: E402


def build(quick: bool = False) -> dict:
    """Compute the data behind every figure; coarse grids with `quick`."""
    n_tw = 41 if quick else 201
    data = {
        "protocol": F.protocol_data(n=60 if quick else 300),
        "a2_ratio": F.a2_ratio_data(n=100 if quick else 600),
        "humps": F.kovacs_humps_data(n=201 if quick else 301),
        "waiting_cooling": F.waiting_data(0.3, 2, "cooling", n=n_tw),
        "waiting_heating": F.waiting_data(0.3, 2, "heating", n=n_tw),
        "waiting_alphas": F.waiting_alphas_data(n=n_tw),
        "optimal": F.optimal_waiting_time_data(n=6 if quick else 30),
        "phase": F.phase_diagram_data(n_alpha=12 if quick else 50, n_xi=8 if quick else 40, n_tau=n_tw),
        "reference": F.reference_state_data(n=1001),
        "table2": F.table2_rows(),
    }
    return data


FIGURES = (
    ("fig01_protocol.png", F.fig_protocol, "protocol"),
    ("fig02_a2_ratio.png", F.fig_a2_ratio, "a2_ratio"),
    ("fig03_05_kovacs_humps.png", F.fig_kovacs_humps, "humps"),
    ("fig06_waiting_cooling.png", F.fig_waiting_cooling, "waiting_cooling"),
    ("fig07_waiting_heating.png", F.fig_waiting_heating, "waiting_heating"),
    ("fig08_waiting_alphas.png", F.fig_waiting_alphas, "waiting_alphas"),
    ("fig_optimal_waiting_time.png", F.fig_optimal_waiting_time, "optimal"),
    ("fig09_phase_diagram.png", F.fig_phase_diagram, "phase"),
    ("fig10_reference_state.png", F.fig_reference_state, "reference"),
)


def summary(data: dict) -> dict:
    """The key numbers of the figures (also written as summary.json)."""
    wc, wh, wa, ref = data["waiting_cooling"], data["waiting_heating"], data["waiting_alphas"], data["reference"]
    return {
        "fig6_tau_w_star": {f"{1 / c['R']:g}": c["tau_w_star"] for c in wc["curves"]},
        "fig6_A2_star": {f"{1 / c['R']:g}": c["A2_star"] for c in wc["curves"]},
        "fig6_limit_max_A2": wc["limit"]["A2_extreme"],
        "fig6_limit_R_used": wc["limit"]["R_used"],
        "a2_hcs_over_a2_s_alpha0.3": wc["a2_hcs_over_a2_s"],
        "B_over_B_minus_1_alpha0.3": wc["B_over_B_minus_1"],
        "fig7_tau_w_star": {f"{c['R']:g}": c["tau_w_star"] for c in wh["curves"]},
        "fig7_A2_star": {f"{c['R']:g}": c["A2_star"] for c in wh["curves"]},
        "fig7_limit_min_A2": wh["limit"]["A2_extreme"],
        "fig8_tau_w_star": {f"{c['alpha']:g}": c["tau_w_star"] for c in wa["curves"]},
        "fig8_A2_star": {f"{c['alpha']:g}": c["A2_star"] for c in wa["curves"]},
        "humps": {
            f"{c['alpha']:g}": {"A2_ini": c["A2_ini"], "sonine": c["extremum_sonine"], "theory": c["extremum_theory"]}
            for c in data["humps"]["curves"]
        },
        "fig10": {
            "a2_ini_minus_a2_s": ref["a2_ini_minus_a2_s"],
            "tau_sign_change": ref["tau_sign_change"],
            "tau_extreme": ref["tau_extreme"],
            "a2_minus_a2_s_extreme": ref["u_extreme"],
            "ratio_at_tau_max": float(ref["ratio"][-1]),
            "minus_64_gamma": ref["minus_64_gamma"],
            "slope_linearised": ref["slope_linear"],
        },
    }


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--outdir", default="docs/figures", help="folder to write into (created if missing)")
    p.add_argument("--quick", action="store_true", help="coarse grids (seconds, for tests)")
    p.add_argument("--dpi", type=int, default=None, help="resolution (default 150, 72 with --quick)")
    args = p.parse_args(argv)
    dpi = args.dpi if args.dpi is not None else (72 if args.quick else 150)
    out = Path(args.outdir)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    data = build(quick=args.quick)
    for fname, fn, key in FIGURES:
        fig = fn(data[key])
        fig.savefig(out / fname, dpi=dpi)
        print(f"wrote {out / fname}")
    (out / "table2.md").write_text("# Table II (computed)\n\n" + F.table2_markdown(data["table2"]))
    print(f"wrote {out / 'table2.md'}")
    s = summary(data)
    (out / "summary.json").write_text(json.dumps(to_json_value(s), indent=2))
    print(f"wrote {out / 'summary.json'} ({time.perf_counter() - t0:.1f} s)")
    return data


if __name__ == "__main__":
    main(sys.argv[1:])
