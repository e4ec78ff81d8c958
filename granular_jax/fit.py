"""Fitting the kurtosis relaxation rate B (and a2_s) to a measured a2(tau) decay.

The model is the Sonine pair (1.17) from beta(t_w) = 1, a2(t_w) = a2_ini,
integrated with diffrax; residuals are weighted by the standard errors of the
curve, and optimistix's Levenberg-Marquardt minimises them with Jacobians from
autodiff through the ODE solve. The points of one curve come from the same
realisations and are correlated, so:

- with per-realisation data the primary error bar is a bootstrap over
  realisations (each resample is refitted); the Jacobian error is also given,
  propagated with the full covariance of the curve (sandwich form);
- with a curve alone (tau, a2, a2_err) only the Jacobian error under the
  independent-points assumption is available, and it says so.

a2_s is fitted with B by default. It can instead be fixed to a value measured
elsewhere (`a2_steady=`), typically the steady state of the same N, alpha and
noise scheme that the run's calibration measured: the decay then only carries
B, and where a2(t_w) - a2_s is small (alpha = 0.8) that shrinks B's error by
about 1.6x. The error of the fixed value is propagated (bootstrap: a fresh draw
of a2_s per resample; Jacobian: the sensitivity dB/da2_s).

Several saved runs of the same settings (different seeds) can be pooled into
one ensemble (`decay_from_saved_runs`): the fit then sees all realisations.

The exponential (2.8b), a2 - a2_s = (a2_ini - a2_s) e^{-4 B tau}, is fitted as
a cross-check (`B_exponential`, `fit_exponential`: points cut on their own value,
weights from them, independent-points error; unchanged).

Two estimators of B (`method=`), side by side:

- "ode" (the default): the B parameter of (1.17) fitted as above. Weighted by
  1/SE^2 it is dominated by the early points, so it is an early-time rate.
- "log-slope": the paper's B_DSMC, -1/4 of the linear slope of
  ln[(a2 - a2_s)/(a2(t_w) - a2_s)] over the window (Fig. 4's inset, (2.8b);
  `granular_jax.log_slope`): `fit_exponential` done properly (bias-corrected
  logarithm, cut and weights from the fitted line, bootstrap error, either sign
  of a2 - a2_s). It needs a measured a2_s; where ln|a2 - a2_s| is curved (the
  coupling of Sec. V) it differs from the ODE's B and depends on a2_s, the
  window and the weighting: its `systematics` say by how much.

`B`, `B_err` are the chosen method's; `B_ode`, `B_ode_err` the ODE fit's always;
the ODE fit's other outputs (a2_steady_fit, chi2_dof, ...) keep their meaning.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx

from . import log_slope as _ls
from . import theory
from .dsmc import io as _io
from .precision import float64
from .sonine import SonineModel, Tolerances, solve_rescaled

__all__ = [
    "METHODS",
    "BFit",
    "fit_B",
    "fit_B_saved_run",
    "decay_from_saved_run",
    "decay_from_saved_runs",
    "default_window",
    "model_a2",
    "fit_exponential",
    "loss",
    "B_fits_of_sweep",
]


def default_window(B_guess: float) -> tuple[float, float]:
    """[0, 3/(4B)]: three e-folds of the decay (2.8b).

    Beyond it |a2 - a2_s| has fallen below 5% of its start and the points
    carry noise and the slow e^{-3 tau} tail of (2.17), not B.
    """
    return 0.0, 3.0 / (4.0 * B_guess)


FIT_TOL = Tolerances(rtol=1e-9, atol=1e-13)
METHODS = ("ode", "log-slope")


@float64
def model_a2(params, tau, a2_ini, *, fit_a2_ini=False, tol=FIT_TOL, forward_mode=False, throw=True):
    """a2(tau) of (1.17) for params = (B, a2_s[, a2_ini]) from beta = 1 at tau = 0."""
    B, a2s = params[0], params[1]
    a0 = params[2] if fit_a2_ini else a2_ini
    m = SonineModel(zeta0=jnp.ones_like(B), a2_s=a2s, B=B, zeta0_B=B)  # zeta0 is unused by (1.17)
    ys = solve_rescaled(
        m, jnp.stack([jnp.zeros_like(B), a0 - a2s]), tau, tol=tol, forward_mode=forward_mode, throw=throw
    )
    ys = jnp.where(jnp.isfinite(ys), ys, 1e10)  # a trial that blew up: a huge residual, not a NaN
    return a2s + ys[:, 1]


def _full(params, a2s_fixed):
    # (B, a2_s[, a2_ini]) of the model from the free parameters: a fixed a2_s is slotted in second.
    if a2s_fixed is None:
        return params
    return jnp.concatenate([params[:1], jnp.reshape(a2s_fixed, (1,)).astype(params.dtype), params[1:]])


def _residuals(params, args):
    tau, a2, err, a2_ini, fit_a2_ini, a2s_fixed = args
    full = _full(params, a2s_fixed)
    return (model_a2(full, tau, a2_ini, fit_a2_ini=fit_a2_ini, forward_mode=True, throw=False) - a2) / err


@float64
def loss(params, tau, a2, a2_err, a2_ini, fit_a2_ini=False):
    """Half the weighted sum of squares: what the fit minimises (for gradient checks)."""
    r = (model_a2(params, tau, a2_ini, fit_a2_ini=fit_a2_ini) - a2) / a2_err
    return 0.5 * jnp.sum(r**2)


def _solve_one(params0, tau, a2, err, a2_ini, fit_a2_ini: bool, a2s_fixed=None):
    # B to 1e-6 relative is far below any statistical error; tighter stalls on the ODE's own rounding.
    solver = optx.LevenbergMarquardt(rtol=1e-6, atol=1e-9)
    sol = optx.least_squares(
        _residuals,
        solver,
        params0,
        args=(tau, a2, err, a2_ini, fit_a2_ini, a2s_fixed),
        max_steps=256,
        throw=False,
        # Jacobians by JVP (diffrax.ForwardMode): 2-3 parameters, tens of points.
    )
    return sol.value, sol.result == optx.RESULTS.successful


_solve = eqx.filter_jit(_solve_one)


@eqx.filter_jit
def _solve_batch(params0, tau, a2, err, a2_ini, fit_a2_ini: bool, a2s_fixed=None):
    # One compiled solve for all bootstrap resamples (a fixed a2_s: one draw per resample).
    solve = lambda p, c, e, a, s: _solve_one(p, tau, c, e, a, fit_a2_ini, s)  # noqa: E731
    return jax.vmap(solve, in_axes=(0, 0, 0, 0, None if a2s_fixed is None else 0))(params0, a2, err, a2_ini, a2s_fixed)


@dataclass
class BFit:
    """Result of `fit_B`. `B`, `B_err`, `error_method` are the chosen `method`'s (`B_ode`, `B_ode_err`,
    `B_ode_error_method` the ODE fit's); `B_err` is the bootstrap error where per-realisation data were
    given. `a2_steady_used`: the a2_s the reported B used. `log_slope`, `local_slope`: the log-slope's
    details (method "log-slope"). The other fields are the ODE fit's."""

    B: float
    B_err: float
    a2_steady_fit: float
    a2_steady_fit_err: float
    chi2_dof: float
    window: tuple[float, float]
    a2_steady_fixed: bool = False
    A2_ini_fit: float | None = None
    B_err_jacobian: float | None = None
    error_method: str = "jacobian (independent points)"
    B_exponential: float | None = None
    B_exponential_err: float | None = None
    n_points: int = 0
    method: str = "ode"
    B_ode: float | None = None
    B_ode_err: float | None = None
    B_ode_error_method: str | None = None
    a2_steady_used: float | None = None
    log_slope: _ls.LogSlopeFit | None = None
    local_slope: _ls.LocalSlope | None = None
    meta: dict = field(default_factory=dict)

    def to_dict(self):
        from .result import to_json_value

        return to_json_value(
            {
                "B": self.B,
                "B_err": self.B_err,
                "a2_steady_fit": self.a2_steady_fit,
                "a2_steady_fit_err": self.a2_steady_fit_err,
                "chi2_dof": self.chi2_dof,
                "window": list(self.window),
                "a2_steady_fixed": self.a2_steady_fixed,
                "A2_ini_fit": self.A2_ini_fit,
                "B_err_jacobian": self.B_err_jacobian,
                "error_method": self.error_method,
                "B_exponential": self.B_exponential,
                "B_exponential_err": self.B_exponential_err,
                "n_points": self.n_points,
                "method": self.method,
                "a2_steady_used": self.a2_steady_used,
                "B_ode": self.B_ode,
                "B_ode_err": self.B_ode_err,
                "B_ode_error_method": self.B_ode_error_method,
                "log_slope": None if self.log_slope is None else self.log_slope.to_dict(),
                "local_slope": None if self.local_slope is None else self.local_slope.to_dict(),
                **self.meta,
            }
        )


@float64
def fit_exponential(tau, a2, a2_err, a2_s, a2_ini):
    """Cross-check (2.8b): weighted linear fit of ln((a2 - a2_s)/(a2_ini - a2_s)) = -4 B tau.

    Uses the points where a2 - a2_s exceeds 3 standard errors. Returns (B, err).
    """
    d = (np.asarray(a2) - a2_s) / (a2_ini - a2_s)
    e = np.asarray(a2_err) / abs(a2_ini - a2_s)
    ok = (d > 3 * e) & (np.asarray(tau) > 0)
    if ok.sum() < 3:
        return None, None
    x, y, w = np.asarray(tau)[ok], np.log(d[ok]), (d[ok] / e[ok]) ** 2
    A = np.stack([x, np.ones_like(x)], 1)
    cov = np.linalg.inv(A.T @ (A * w[:, None]))
    slope = cov @ (A.T @ (w * y))
    return float(-slope[0] / 4), float(math.sqrt(cov[0, 0]) / 4)


def _jacobian_errors(params, tau, a2, err, a2_ini, fit_a2_ini, curve_cov=None, a2s_fixed=None, a2s_fixed_err=0.0):
    J = jax.jacfwd(lambda p: _residuals(p, (tau, a2, err, a2_ini, fit_a2_ini, a2s_fixed)))(params)
    J = np.asarray(J)
    H_inv = np.linalg.pinv(J.T @ J)
    if curve_cov is None:
        cov = H_inv
    else:
        # Sandwich: residual covariance is D^-1 C D^-1 with D = diag(err).
        e = np.asarray(err)
        Cr = curve_cov / np.outer(e, e)  # points outside the window have err = inf: weight 0
        cov = H_inv @ J.T @ Cr @ J @ H_inv
    if a2s_fixed is not None and a2s_fixed_err > 0:
        # The fixed a2_s's own error (an independent measurement): d(params)/d(a2_s) = -H^-1 J^T dr/d(a2_s).
        g = np.asarray(
            jax.jacfwd(lambda s: _residuals(params, (tau, a2, err, a2_ini, fit_a2_ini, s)))(jnp.asarray(a2s_fixed))
        )
        sens = -H_inv @ J.T @ g
        cov = cov + np.outer(sens, sens) * a2s_fixed_err**2
    return np.sqrt(np.diag(cov))


_resample_moments = _ls.resample_moments  # one bootstrap for both estimators


@float64
def fit_B(
    tau,
    a2=None,
    a2_err=None,
    *,
    per_realisation=None,
    alpha=None,
    dim: int = 2,
    window=None,
    fit_a2_ini: bool = False,
    n_bootstrap: int = 200,
    seed: int = 0,
    a2_steady: float | None = None,
    a2_steady_err: float = 0.0,
    method: str = "ode",
) -> BFit:
    """Fit B and a2_s (or B alone, with a2_s fixed) to an a2(tau) decay after t_w: Eq. (1.17), or the
    log-slope of (2.8b) beside it.

    **Arguments:**

    - `tau`: times after t_w in the final drive's scale (1.18), increasing, tau[0] = 0.
    - `a2`, `a2_err`: the mean curve and its standard errors; or
    - `per_realisation`: array (realisations, len(tau)) of per-realisation a2;
      the mean and errors are taken from it and the error bar is a bootstrap.
    - `alpha`, `dim`: only for the starting guess ((eq:B), (1.10)) and the default window.
    - `window`: (tau_lo, tau_hi) of the points fitted; default `default_window`.
    - `fit_a2_ini`: also fit a2(t_w) (default: the measured a2 at tau = 0).
    - `n_bootstrap`, `seed`: resamples of the realisations for the error bar.
    - `a2_steady`, `a2_steady_err`: fix a2_s to this measured value (default: fit it) and
      propagate its standard error; the result's `a2_steady_fit` is then this value.
    - `method`: "ode" (B of (1.17), the default) or "log-slope" (`log_slope.log_slope_B` at its
      defaults on the same window, with its systematics and the local slope B_eff(tau); needs
      `a2_steady`). The ODE fit runs in both cases (`B_ode`).
    """
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    if method == "log-slope" and a2_steady is None:
        raise ValueError("method='log-slope' needs a measured a2_steady (the log-slope does not fit a2_s)")
    tau = np.asarray(tau, float)
    if tau.ndim != 1 or len(tau) < 4 or np.any(np.diff(tau) <= 0):
        raise ValueError("tau must be a strictly increasing 1-d array of at least 4 times")
    if tau[0] != 0.0:
        raise ValueError("tau must start at 0 (t_w), where beta = 1 and a2 = a2_ini")
    _ls._check_bootstrap(n_bootstrap)
    R = None
    if per_realisation is not None:
        R = np.asarray(per_realisation, float)
        if R.ndim != 2 or R.shape[1] != len(tau) or R.shape[0] < 4:
            raise ValueError("per_realisation must have shape (realisations >= 4, len(tau))")
        a2 = R.mean(0)
        a2_err = R.std(0, ddof=1) / math.sqrt(R.shape[0])
    if a2 is None or a2_err is None:
        raise ValueError("give a2 and a2_err, or per_realisation")
    a2, a2_err = np.asarray(a2, float), np.asarray(a2_err, float)
    fixed = a2_steady is not None
    if not fixed and a2_steady_err:
        raise ValueError(
            "a2_steady_err is only used with a fixed a2_steady (a fitted a2_s gets its error from the fit)"
        )
    if fixed and not (math.isfinite(float(a2_steady)) and math.isfinite(float(a2_steady_err)) and a2_steady_err >= 0):
        raise ValueError(
            f"a2_steady must be finite and a2_steady_err finite and >= 0, got {a2_steady}, {a2_steady_err}"
        )
    a2s_fixed = jnp.asarray(float(a2_steady)) if fixed else None
    if a2.shape != tau.shape or a2_err.shape != tau.shape or np.any(~(a2_err > 0)):
        raise ValueError("a2 and a2_err must match tau in shape, with a2_err > 0")

    B0 = float(theory.B_explicit(alpha, dim)) if alpha is not None else 2.0
    a2s0 = float(theory.a2_steady(alpha, dim)) if alpha is not None else float(a2[-1])
    if window is None:
        window = default_window(B0)
    lo, hi = float(window[0]), float(window[1])
    if not lo < hi:
        raise ValueError(f"window must have tau_lo < tau_hi, got {tuple(window)}")
    if lo > tau[-1] or hi < tau[0]:
        raise ValueError(f"window {tuple(window)} lies outside the data (tau in [{tau[0]:g}, {tau[-1]:g}])")
    sel = _ls.in_window(tau, lo, hi)  # the ends kept up to the output grid's rounding
    if sel.sum() < 4:
        raise ValueError(f"window {window} holds fewer than 4 points")
    # The ODE starts at tau = 0: integrate over the whole prefix, fit the window's points.
    n_hi = int(np.nonzero(sel)[0][-1]) + 1
    tau_j = jnp.asarray(tau[:n_hi])
    w = sel[:n_hi]
    a2_ini = float(a2[0])

    def make_args(curve, err):
        # Points outside the window get infinite error: zero weight, same shapes (one compile).
        e = np.where(w, err[:n_hi], np.inf)
        return jnp.asarray(curve[:n_hi]), jnp.asarray(e)

    p0 = [B0] + ([] if fixed else [a2s0]) + ([a2_ini] if fit_a2_ini else [])
    p0 = jnp.asarray(p0)
    i_a0 = len(p0) - 1  # index of a2_ini among the free parameters, when fitted

    c, e = make_args(a2, a2_err)
    params, ok = _solve(p0, tau_j, c, e, a2_ini, fit_a2_ini, a2s_fixed)
    if not bool(ok):
        raise ValueError("the fit of B did not converge; try a wider window or more data")
    params = np.asarray(params)
    res = np.asarray(_residuals(jnp.asarray(params), (tau_j, c, e, a2_ini, fit_a2_ini, a2s_fixed)))
    n_pts = int(w.sum())
    chi2_dof = float(np.sum(res[w] ** 2) / max(n_pts - len(p0), 1))

    curve_cov = None
    if R is not None:
        Rw = R[:, :n_hi]
        curve_cov = np.cov(Rw, rowvar=False) / R.shape[0]
        curve_cov = np.where(np.outer(w, w), curve_cov, 0.0)
    jac_err = _jacobian_errors(
        jnp.asarray(params),
        tau_j,
        c,
        e,
        a2_ini,
        fit_a2_ini,
        curve_cov,
        a2s_fixed,
        float(a2_steady_err) if fixed else 0.0,
    )
    a2s_val = float(a2_steady) if fixed else float(params[1])

    B_err, err_method = float(jac_err[0]), "jacobian (independent points)"
    a2s_err = float(a2_steady_err) if fixed else float(jac_err[1])
    if R is not None:
        err_method = "jacobian (full covariance)"
    if R is not None and n_bootstrap > 0:
        rng = np.random.default_rng(seed)
        M = R.shape[0]
        idx = rng.integers(0, M, (n_bootstrap, M))
        mb, eb = _resample_moments(R, idx)
        cb = jnp.asarray(mb[:, :n_hi])
        ebj = jnp.asarray(np.where(w, eb[:, :n_hi], np.inf))
        pb = jnp.tile(p0, (n_bootstrap, 1))
        if fit_a2_ini:
            pb = pb.at[:, i_a0].set(jnp.asarray(mb[:, 0]))
        # the fixed a2_s was measured independently of these realisations: a fresh draw per resample
        sb = jnp.asarray(float(a2_steady) + float(a2_steady_err) * rng.standard_normal(n_bootstrap)) if fixed else None
        vb, okb = _solve_batch(pb, tau_j, cb, ebj, jnp.asarray(mb[:, 0]), fit_a2_ini, sb)
        boots = np.asarray(vb)[np.asarray(okb)]
        if len(boots) >= 10:
            B_err = float(boots[:, 0].std(ddof=1))
            if not fixed:
                a2s_err = float(boots[:, 1].std(ddof=1))
            err_method = f"bootstrap over realisations ({len(boots)} resamples)"

    Bx, Bx_err = fit_exponential(tau[sel], a2[sel], a2_err[sel], a2s_val, a2_ini)
    B_out, B_out_err, out_method, ls_fit, local = float(params[0]), B_err, err_method, None, None
    if method == "log-slope":
        common = dict(a2_steady=a2s_val, a2_steady_err=float(a2_steady_err), alpha=alpha, dim=dim, seed=seed)
        ls_fit = _ls.log_slope_B(
            tau,
            per_realisation=R,
            a2=None if R is not None else a2,
            a2_err=None if R is not None else a2_err,
            window=(lo, hi),
            n_bootstrap=n_bootstrap,
            systematics=True,
            **common,
        )
        B_out, B_out_err, out_method = ls_fit.B, ls_fit.B_err, ls_fit.error_method
        if R is not None:
            try:
                local = _ls.local_slope_B(tau, R, n_bootstrap=n_bootstrap, **common)
            except ValueError:  # a decay shorter than one window of the local slope: B stands without it
                local = None
    return BFit(
        B=B_out,
        B_err=B_out_err,
        a2_steady_fit=a2s_val,
        a2_steady_fit_err=a2s_err,
        chi2_dof=chi2_dof,
        window=(lo, hi),
        a2_steady_fixed=fixed,
        A2_ini_fit=(float(params[i_a0]) / a2s_val) if fit_a2_ini and a2s_val != 0 else None,
        B_err_jacobian=float(jac_err[0]),
        error_method=out_method,
        B_exponential=Bx,
        B_exponential_err=Bx_err,
        n_points=n_pts,
        method=method,
        B_ode=float(params[0]),
        B_ode_err=B_err,
        B_ode_error_method=err_method,
        a2_steady_used=a2s_val,
        log_slope=ls_fit,
        local_slope=local,
    )


# Reading a saved DSMC run into a curve is the DSMC io module's job; these names stay here for old scripts.
decay_from_saved_run = float64(_io.decay_from_saved_run)
decay_from_saved_runs = float64(_io.decay_from_saved_runs)


@float64
def fit_B_saved_run(path, *, a2_steady=None, a2_steady_err=None, **kw) -> BFit:
    """`fit_B` on the final stage of a run saved by `kovacs --engine dsmc --out FILE`.

    `path` may be a list of runs of the same experiment with different seeds (pooled, see
    `decay_from_saved_runs`). `a2_steady`: None (fit it), "calibration" (fix it to the steady a2
    that the run's calibration measured, with its error), or a number (with `a2_steady_err`, default 0).
    With `method="log-slope"` None means "calibration" (the log-slope's default a2_s, used by the ODE
    fit beside it too, so that both estimators see one a2_s).
    """
    if kw.get("method") == "log-slope" and a2_steady is None:
        a2_steady = "calibration"
    d = _io.kurtosis_decay(path)
    source = "fitted"
    if isinstance(a2_steady, str):
        if a2_steady != "calibration":
            raise ValueError(f"a2_steady must be None, 'calibration' or a number, got {a2_steady!r}")
        if a2_steady_err:
            raise ValueError("a2_steady_err is not used with a2_steady='calibration' (the calibration's own error is)")
        if d.output_grid == "s":
            # an s output is the state right after a collision (event-sampled): its a2 is not the
            # time-averaged steady a2 of the calibration (an O(1/N) offset, docs/dsmc.md)
            raise ValueError(
                "a2_steady='calibration' needs a run on a time grid: this run's outputs are in "
                "collisions per particle (s), whose steady a2 sits O(1/N) off the calibration's"
            )
        cal = d.calibration
        if not cal or cal.get("a2_steady") is None:
            raise ValueError(f"saved run {path} holds no calibration with a measured a2_s to fix a2_s to")
        a2_steady, a2_steady_err, source = float(cal["a2_steady"]), float(cal["a2_steady_err"]), "calibration"
    elif a2_steady is not None:
        a2_steady, a2_steady_err, source = float(a2_steady), float(a2_steady_err or 0.0), "given"
    f = fit_B(
        d.tau,
        per_realisation=d.a2,
        alpha=d.alpha,
        dim=d.dim,
        a2_steady=a2_steady,
        a2_steady_err=a2_steady_err or 0.0,
        **kw,
    )
    f.meta.update(
        {
            "from": d.paths[0] if len(d.paths) == 1 else list(d.paths),
            "alpha": d.alpha,
            "dim": d.dim,
            "particles": d.particles,
            "realisations": int(d.a2.shape[0]),
            "seed": d.seeds[0] if len(d.seeds) == 1 else list(d.seeds),
            "runs_pooled": len(d.paths),
            "a2_steady_source": source,
            "calibration": d.calibration,
        }
    )
    return f


@float64
def B_fits_of_sweep(ds, window=None):
    """Fit B to each DSMC point's mean a2 decay of a loaded sweep (`sweep.load_sweep`): [{alpha, B, B_err, point}].

    Jacobian errors (points taken as independent); points that failed, or whose fit fails, are left out.
    (Moved here from plots.py: plots draw, the fitter fits.)
    """

    out = []
    for i in range(ds.sizes["point"]):
        e = ds["a2_err"].values[i]
        if str(ds["status"].values[i]) != "ok" or np.any(~np.isfinite(e)) or np.any(e <= 0):
            continue
        try:
            f = fit_B(
                ds["tau"].values,
                ds["a2"].values[i],
                e,
                alpha=float(ds["alpha"][i]),
                dim=int(ds.attrs.get("dim", 2)),
                window=window,
            )
        except ValueError:
            continue
        out.append({"alpha": float(ds["alpha"][i]), "B": f.B, "B_err": f.B_err, "point": i})
    return out
