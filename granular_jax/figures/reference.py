"""Fig. 10 (fig:reference): the long-time tail of a2 - a2_s and the ratio (2.21) of the reference state (Sec. V)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from matplotlib.figure import Figure

from .. import theory
from ..kovacs import kovacs
from ..precision import float64
from ..sonine import SonineModel, Tolerances, rescaled_rhs, solve_rescaled
from ._style import _WIDTH

__all__ = ["reference_state_data", "fig_reference_state"]


@float64
def reference_state_data(
    alpha: float = 0.3, dim: int = 2, *, temperature_change: float = 0.01, tau_max: float = 10.0, n: int = 501
):
    """Fig. 10: a2 - a2_s and beta - 1 after t_w up to tau_max, with (2.17)/(2.15) and (2.21).

    The state at t_w is the sonine engine's (cooling, R = 0 free-cooling window
    to F = `temperature_change`, as in Figs. 3-4). The tail is integrated with
    `solve_rescaled` under a pure relative tolerance (rtol 1e-11, atol 1e-30)
    so that |a2 - a2_s| keeps its digits down to ~1e-17 at tau = 10; the
    engine's own output (default atol 1e-14) is kept as `engine_u` for tau <= 5.
    `slope_linear` is the exact slow-eigenvector slope (A2-1)/(beta-1) of the
    linearised (1.17), which differs from -64 gamma at O(a2_s).
    """
    res = kovacs(
        alpha=alpha,
        dim=dim,
        protocol="cooling",
        temperature_ratio=0.0,
        temperature_change=temperature_change,
        tau_max=5.0,
        engine="sonine",
    )
    model = SonineModel.from_alpha(alpha, dim)
    a2s, B = float(model.a2_s), float(model.B)
    u0 = res.meta["a2_ini"] - a2s
    dA2 = u0 / a2s
    ts = np.linspace(0.0, tau_max, n)
    ys = np.asarray(
        solve_rescaled(
            model, jnp.asarray([0.0, u0]), jnp.asarray(ts), tol=Tolerances(rtol=1e-11, atol=1e-30, max_steps=200000)
        )
    )
    x, u = ys[:, 0], ys[:, 1]
    asym_u = a2s * np.asarray(theory.A2_long_time(ts, dA2, a2s, B))  # a2 - a2_s = a2_s (A2 - 1), (2.17) with (2.15)
    zeroth_u = u0 * np.exp(-4 * B * ts)  # (2.8b)
    J = np.asarray(jax.jacfwd(lambda y: rescaled_rhs(0.0, y, model))(jnp.zeros(2)))
    w, V = np.linalg.eig(J)
    slow = V[:, int(np.argmax(w.real))].real
    slope_lin = (slow[1] / a2s) / slow[0]
    sign_change = np.nonzero(np.diff(np.sign(u)))[0]
    i_min = int(np.argmin(u)) if dA2 > 0 else int(np.argmax(u))
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = (u / a2s) / x
    return {
        "alpha": alpha,
        "dim": dim,
        "tau": ts,
        "beta_minus_1": x,
        "a2_minus_a2_s": u,
        "asymptote": asym_u,
        "zeroth_order": zeroth_u,
        "ratio": ratio,
        "minus_64_gamma": float(theory.universal_slope(B)),
        "slope_linear": float(slope_lin),
        "a2_s": a2s,
        "B": B,
        "a2_ini_minus_a2_s": u0,
        "tau_sign_change": float(ts[sign_change[0]]) if len(sign_change) else None,
        "tau_extreme": float(ts[i_min]),
        "u_extreme": float(u[i_min]),
        "engine_tau": res.tau,
        "engine_u": res.a2 - a2s,
    }


@float64
def fig_reference_state(data=None, **kw) -> Figure:
    """Fig. 10: (a) zoom of a2 - a2_s for tau >= 1, (b) |a2 - a2_s| on a log scale, (c) (A2-1)/(beta-1)."""
    d = reference_state_data(**kw) if data is None else data
    fig = Figure(figsize=(_WIDTH * 1.6, 3.8), layout="constrained")
    a, b, c = fig.subplots(1, 3)
    t, u, asym = d["tau"], d["a2_minus_a2_s"], d["asymptote"]
    z = (t >= 1) & (t <= 5)
    a.plot(t[z], u[z] * 1e5, "k-", label="Sonine ODE (1.17)")
    a.plot(t[z], asym[z] * 1e5, "C3--", label="asymptote (2.17), (2.15)")
    a.plot(t[z], d["zeroth_order"][z] * 1e5, "C0:", label="zeroth order (2.8b)")
    a.axhline(0, color="0.6", lw=0.6)
    a.set_ylim(min(u[z].min(), asym[z].min()) * 1e5 * 1.3, 2.0)
    a.set_xlabel(r"$\tau-\tau_w$")
    a.set_ylabel(r"$10^5\,(a_2-a_2^{s})$")
    a.legend(fontsize=7, frameon=False, loc="upper right")
    a.set_title(f"(a) zoom, $\\tau-\\tau_w\\geq1$; min {d['u_extreme']:.2e} at {d['tau_extreme']:.2f}", fontsize=9)
    b.semilogy(t, np.abs(u), "k-", label=r"$|a_2-a_2^s|$, ODE")
    b.semilogy(t, np.abs(asym), "C3--", label="(2.17)")
    b.semilogy(t, np.abs(d["zeroth_order"]), "C0:", label="(2.8b)")
    eng = d["engine_tau"] <= 5
    b.semilogy(d["engine_tau"][eng], np.abs(d["engine_u"][eng]), "C2-", lw=0.8, alpha=0.7, label="engine (default tol)")
    b.set_ylim(1e-18, 1)
    b.set_xlabel(r"$\tau-\tau_w$")
    b.legend(fontsize=7, frameon=False, loc="upper right")
    b.set_title(f"(b) $a_2^{{ini}}-a_2^s={d['a2_ini_minus_a2_s']:.4f}$, $\\alpha={d['alpha']:g}$", fontsize=9)
    ok = t >= 0.5
    c.plot(t[ok], d["ratio"][ok], "k-", label=r"$(A_2-1)/(\beta-1)$, ODE")
    c.axhline(d["minus_64_gamma"], color="C3", ls="--", label=f"$-64\\gamma={d['minus_64_gamma']:.4f}$ (2.21)")
    c.axhline(d["slope_linear"], color="C2", ls=":", label=f"slow mode of linearised (1.17): {d['slope_linear']:.4f}")
    c.set_ylim(d["minus_64_gamma"] - 1.5, d["minus_64_gamma"] + 1.5)
    c.set_xlabel(r"$\tau-\tau_w$")
    c.legend(fontsize=7, frameon=False, loc="lower right")
    c.set_title("(c) universal reference state", fontsize=9)
    return fig
