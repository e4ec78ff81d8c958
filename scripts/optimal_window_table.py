"""The window that maximises the hump (issue 15, item 3) beside the one that maximises A2(t_w), as a table.

python scripts/optimal_window_table.py            # markdown table for docs/results.md (~1 min)
"""

from __future__ import annotations

import time

ROWS = [(0.0, 0.04), (0.3, 0.04), (0.3, 0.25), (0.8, 0.04), (0.3, 4.0), (0.8, 4.0), (0.3, 1.0e-3)]


def main():
    from granular_jax.optimal_window import optimal_hump_window

    print(
        "| alpha | R | tau_w* of A2 | beta*-1 there | tau_w* of the hump | beta*-1 there | gain | grid best | wall s |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for alpha, R in ROWS:
        t0 = time.perf_counter()
        r = optimal_hump_window(alpha, 2, R)
        s = r["start"]
        gain = r["beta_minus_1"] / s["beta_minus_1"] - 1
        print(
            f"| {alpha} | {R:g} | {s['tau_w']:.4f} | {s['beta_minus_1']:.5e} | {r['tau_w']:.4f} | "
            f"{r['beta_minus_1']:.5e} | {gain:.2e} | {r['grid_best_tau_w']:.4f} | {time.perf_counter() - t0:.1f} |"
        )


if __name__ == "__main__":
    main()
