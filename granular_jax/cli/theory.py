"""`granular-jax theory`: the first-Sonine closed forms at one alpha (granular_jax.theory)."""

from __future__ import annotations

import math

from .options import add_alpha_dim

__all__ = ["register"]


def _theory(args):
    from .. import theory
    from ..programme import check_alpha, check_dim

    # theory's formulas check no input (layer 0): this command is the one place that does
    a = check_alpha(args.alpha)
    d = check_dim(args.dim)
    a2s, a2h = float(theory.a2_steady(a, d)), float(theory.a2_hcs(a, d))
    B = float(theory.B_explicit(a, d))  # inf at alpha = 1, and so gamma = 0 there
    return {
        "alpha": a,
        "dim": d,
        "a2_steady": a2s,
        "a2_hcs": a2h,
        "B": B,
        "B_gmt12": float(theory.B_gmt12(a, d)),
        "B_ratio": float(theory.B_ratio(a, d)),  # NaN (null) where a2_HCS = a2_s
        "gamma": float(theory.gamma(B)),
        "alpha_c": theory.ALPHA_C,
        "zeta0": float(theory.zeta0(a, d)),
        "a2_hcs_over_a2_steady": (a2h / a2s) if a2s != 0 else None,
        "hump_tau_extremum": float(theory.hump_extremum(a2h, a2s, B)[0]) if math.isfinite(B) else None,
        "kurtosis_rate_zeta0_B": float(theory.kurtosis_rate(a, d)),
    }


def _theory_text(r):
    def f(x):
        return "undefined" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f"{x:.6g}"

    return [
        f"first-Sonine theory, alpha = {r['alpha']}, d = {r['dim']}",
        f"  a2_s   (1.10)     = {f(r['a2_steady'])}",
        f"  a2_HCS (eq:a2hcs) = {f(r['a2_hcs'])}",
        f"  B      (eq:B)     = {f(r['B'])}",
        f"  B      (1.15)     = {f(r['B_gmt12'])}",
        f"  gamma  (2.12)     = {f(r['gamma'])}",
        f"  zeta0  (1.8)      = {f(r['zeta0'])}",
        f"  alpha_c           = {f(r['alpha_c'])}",
    ]


def register(sub):
    t = sub.add_parser("theory", help="closed-form first-Sonine coefficients at one alpha")
    add_alpha_dim(t)
    t.add_argument("--json", action="store_true", help="print standard JSON")
    t.set_defaults(func=_theory, text=_theory_text)
