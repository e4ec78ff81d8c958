"""Optimal driving by autodiff: the piecewise-constant xi(t) that reaches a new steady state soonest (issue 15).

The gas starts in the steady state of the drive of T0 and must end in the steady state of the drive of T1
(unit T_s(xi0) = 1; xi in the unit of the drive with T_s = 1, so the drive of T_s is xi = T_s^(3/4) by (1.9)).
A schedule is P pieces (xi_k, d_k) with 0 <= xi_k <= xi_max, then the final drive xi(T1) for ever. It has
reached the target at the first time after which, under the final drive,

    |T/T1 - 1| <= EPS   and   |a2 - a2_s| <= EPS |a2_s|     (a2_s of (1.10); EPS = `DEFAULT_TOLERANCE`)

hold for ever. `reach_time` computes that time t_reach(schedule) traced, so that `jax.grad` differentiates
it: the pieces by (1.7) + (1.14) in physical time, the final drive by (1.17) in its rescaled time (1.18) on a
grid long enough to end inside, the last exit from the tolerance box located by bisection on the dense
solution and differentiated by the implicit function theorem (dtau*/dp = -(dg/dp)/(dg/dtau) at the exit).

`optimise` minimises t_reach over the 2P numbers with optimistix's BFGS (xi_k = xi_max clip(p_k, 0, 1),
d_k = t_direct max(q_k, 0): the bounds and zero durations are reached exactly, where bang-bang optima sit),
from several starts: the best two-bang protocol, the direct quench and seeded random schedules; it keeps
the best and compares with `two_bang`: xi_max then 0 (or 0 then xi_max), each followed by the final
drive, both durations free. The direct quench's t_reach grows like ln(1/EPS) (the slow rate of (1.17)), so
EPS decides the gain: it is reported beside every gain.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx

from . import theory
from .precision import float64
from .programme import Drive, Duration, Programme, ProgrammeError, Stage, SteadyState, check_alpha, check_dim
from .result import to_json_value
from .sonine import SonineModel, Tolerances, _rescaled_dt0, physical_rhs, rescaled_rhs

__all__ = [
    "DEFAULT_TOLERANCE",
    "OptimalSchedule",
    "optimise",
    "two_bang",
    "reach_time",
    "schedule_programme",
    "check_problem",
    "whole_curve",
    "sonine_curves",
]

# 1%: the direct quench then takes ~1.5 units of the final drive's tau, and a DSMC run of 10^5-10^6
# particle-realisations resolves a 1% temperature criterion (a 1e-3 one would need 100x more)
DEFAULT_TOLERANCE = 1e-2
# rtol 1e-10 as elsewhere; few steps per piece, and reverse mode allocates max_steps checkpoints
_TOL = Tolerances(max_steps=4096)
_GRID = 513  # points of the final drive's tau grid on which the last exit is bracketed
_BISECT = 60  # bisection steps on the dense solution: the bracket / 2^60, below rounding
MAX_PIECES = 16
_MIN_TOLERANCE = 1e-9  # below it the criterion sits within the ODE's own error (rtol 1e-10)
_AFTER = (0.0, 0.05, 0.1, 0.2, 0.35, 0.5, 0.75, 1.0, 1.5, 2.0, 3.0)  # constraint points after t_f, tau of T1
_FAILED = 1e8  # the loss and constraint value of a failed solve: finite, so that a line search backs off


# --- the reach time, traced ---------------------------------------------------------------------------------


def _box(z, eps, a2_s):
    """max(|T/T1 - 1| / EPS, |a2 - a2_s| / (EPS |a2_s|)) of a rescaled state z = (beta - 1, a2 - a2_s):
    <= 1 inside the tolerance box. beta = sqrt(T_s/T) (1.13), so T/T1 - 1 = 1/beta^2 - 1 under the final drive."""
    x, u = z[..., 0], z[..., 1]
    return jnp.maximum(jnp.abs(x * (2 + x)) / ((1 + x) ** 2 * eps), jnp.abs(u) / (eps * jnp.abs(a2_s)))


def _slow_rate(model):
    """The slower decay rate in tau of (1.17) linearised at the steady state (x = u = 0)."""
    J = jax.jacfwd(lambda z: rescaled_rhs(0.0, z, model))(jnp.zeros(2, model.a2_s.dtype))
    return jnp.min(-jnp.real(jnp.linalg.eigvals(J)))


def _curve(model, xi2, y, ts, forward=False):
    """(T, a2) at times `ts` (>= 0, non-decreasing) under constant xi^2 from y: (1.7) + (1.14). NaN where the
    solve fails (an optimiser's trial of an absurd schedule): the losses turn that into a large finite value,
    so a line search backs off. `forward`: differentiable by JVP (Newton's Jacobian), not reverse mode."""
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(physical_rhs),
        _TOL.solver(),
        0.0,
        ts[-1],
        None,
        y,
        args=(model, xi2),
        saveat=diffrax.SaveAt(ts=ts),
        stepsize_controller=diffrax.PIDController(rtol=_TOL.rtol, atol=_TOL.atol),
        max_steps=_TOL.max_steps,
        adjoint=diffrax.ForwardMode() if forward else diffrax.RecursiveCheckpointAdjoint(),
        throw=False,
    )
    return jnp.where(sol.result == diffrax.RESULTS.successful, sol.ys, jnp.nan)


def _piece(model, xi2, y, dt, forward=False):
    """(T, a2) after `dt` under constant xi^2 (`_curve` at one time)."""
    return _curve(model, xi2, y, jnp.reshape(dt, (1,)), forward)[-1]


def _after_pieces(model, T0, xi2s, durations, forward=False):
    """(T, a2) at the end of the pieces, from the steady state of T0."""
    y = jnp.stack([jnp.asarray(T0, model.a2_s.dtype), model.a2_s])
    for k in range(xi2s.shape[0]):
        y = _piece(model, xi2s[k], y, durations[k], forward)
    return y


def _final_exit(model, z0, eps):
    """tau* of the last exit from the box under the final drive from z0 (0 if inside from the start), and
    whether the grid ended inside. Differentiable in z0 and the model by the implicit function theorem."""
    a2_s = model.a2_s
    g0 = jax.lax.stop_gradient(_box(z0, eps, a2_s))
    # long enough to end inside: ln(g0) e-folds of the slow mode, and 3 more for transients
    tau_end = jax.lax.stop_gradient((jnp.log(jnp.maximum(g0, 1.0)) + 3.0) / _slow_rate(model))
    taus = jnp.linspace(0.0, tau_end, _GRID)
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(rescaled_rhs),
        _TOL.solver(),
        0.0,
        tau_end,
        jax.lax.stop_gradient(_rescaled_dt0(z0)),  # a cold start (beta >> 1) needs a small first step
        z0,
        args=model,
        saveat=diffrax.SaveAt(ts=taus, dense=True),
        # the a2 half of the box is EPS |a2_s| wide: keep atol well below it near alpha_c
        stepsize_controller=diffrax.PIDController(rtol=_TOL.rtol, atol=jnp.minimum(1e-14, 1e-6 * eps * jnp.abs(a2_s))),
        max_steps=_TOL.max_steps,
        throw=False,
    )
    g = _box(sol.ys, eps, a2_s)
    outside = g > 1
    ok = (sol.result == diffrax.RESULTS.successful) & ~outside[-1]
    idx = jnp.arange(_GRID)
    k = jnp.max(jnp.where(outside, idx, -1))  # the last grid point outside (-1: none)
    frozen = jax.lax.stop_gradient(sol)

    def bisect(_, lohi):
        lo, hi = lohi
        mid = 0.5 * (lo + hi)
        out = _box(frozen.evaluate(mid), eps, a2_s) > 1
        return jnp.where(out, mid, lo), jnp.where(out, hi, mid)

    lo0 = taus[jnp.maximum(k, 0)]
    hi0 = taus[jnp.minimum(k + 1, _GRID - 1)]
    _, tau_sg = jax.lax.fori_loop(0, _BISECT, bisect, (lo0, hi0))
    # implicit function theorem at the exit: g(z(tau*; p); p) = 1, so dtau*/dp = -(dg/dp) / (dg/dtau)
    z_sg = frozen.evaluate(tau_sg)
    rate = rescaled_rhs(tau_sg, z_sg, jax.lax.stop_gradient(model))
    dg_dtau = jax.jvp(lambda z: _box(z, eps, a2_s), (z_sg,), (rate,))[1]
    dg_dtau = jax.lax.stop_gradient(jnp.where(dg_dtau < 0, dg_dtau, -1.0))  # leaving the box: g falls
    g_live = _box(sol.evaluate(tau_sg), eps, a2_s)
    tau_star = tau_sg - (g_live - jax.lax.stop_gradient(g_live)) / dg_dtau
    return jnp.where(k < 0, 0.0, tau_star), ok


def _reach(model, xi_unit2, T0, T1, eps, xis, durations):
    """t_reach of a schedule (xis in the unit of the drive of T_s = 1): sum of durations + the final exit.
    A trailing piece at the final drive counts whole (the clock starts with the final stage)."""
    return _reach_xi2(model, xi_unit2, T0, T1, eps, xis**2, durations)


def _reach_xi2(model, xi_unit2, T0, T1, eps, xi2s, durations):
    """`_reach` with xi^2 per piece (in the unit xi^2 of the drive of T_s = 1)."""
    y = _after_pieces(model, T0, xi_unit2 * xi2s, durations)
    z0 = jnp.stack([jnp.sqrt(T1 / y[0]) - 1.0, y[1] - model.a2_s])  # beta = sqrt(T_s/T) (1.13)
    tau_star, ok = _final_exit(model, z0, eps)
    ok &= jnp.all(jnp.isfinite(z0))  # a failed piece (NaN) is no arrival
    return jnp.sum(durations) + theory.t_of_tau_traced(tau_star, T1, model.zeta0), ok


_reach_jit = eqx.filter_jit(_reach)
_reach_batch = eqx.filter_jit(jax.vmap(_reach, in_axes=(None, None, None, None, None, 0, 0)))


# --- the problem and its checks -----------------------------------------------------------------------------


def check_problem(alpha, dim, T0, T1, xi_max, pieces, tolerance):
    """One-line refusals of a problem that has no answer (ProgrammeError, exit 2 on the command line)."""
    alpha, dim = check_alpha(alpha), check_dim(dim)
    if alpha == 1.0:
        raise ProgrammeError("alpha must be < 1 for a heated gas (an elastic driven gas has no steady state)")
    T0, T1 = float(T0), float(T1)
    for name, T in (("from-temperature", T0), ("to-temperature", T1)):
        if not (T > 0 and math.isfinite(T)):
            raise ProgrammeError(f"{name} must be in (0, inf), got {T}")
    if isinstance(pieces, bool) or int(pieces) != pieces or not 1 <= pieces <= MAX_PIECES:
        # each piece is one ODE solve unrolled in the compiled loss: more would compile for minutes
        raise ProgrammeError(f"pieces must be an integer in [1, {MAX_PIECES}], got {pieces}")
    eps = float(tolerance)
    if not (0 < eps < 1):
        raise ProgrammeError(f"tolerance must be in (0, 1), got {tolerance}")
    if eps < _MIN_TOLERANCE:
        raise ProgrammeError(f"tolerance must be >= {_MIN_TOLERANCE:g} (below it the target sits in the ODE's error)")
    if abs(T0 / T1 - 1) <= eps:  # a2 = a2_s already: the steady state of T0 is inside the target's box
        raise ProgrammeError(
            f"to-temperature {T1} is within the tolerance {eps:g} of from-temperature {T0}: the gas is already there"
        )
    xi_max = float(xi_max)
    need = max(T0, T1) ** 0.75  # the drive of T_s is xi = T_s^(3/4) in this unit (1.9)
    if not (xi_max > 0 and math.isfinite(xi_max)):
        raise ProgrammeError(f"xi-max must be in (0, inf), got {xi_max}")
    if xi_max < need:
        raise ProgrammeError(f"xi-max must be >= {need:.6g}, the drive of max(T0, T1) (T_s = xi^(4/3)), got {xi_max}")
    a2_s = float(theory.a2_steady(alpha, dim))
    if a2_s == 0:
        raise ProgrammeError(
            "the target is unreachable at alpha = alpha_c: a2_s = 0, so |a2 - a2_s| <= EPS |a2_s| is never met"
        )
    return alpha, dim, T0, T1, xi_max, int(pieces), eps


@dataclass(frozen=True)
class OptimalSchedule:
    """The optimised schedule and what it is compared with.

    **Fields:** `schedule` (P pairs (xi, duration), xi in the unit of the drive with T_s = 1, durations in t),
    `t_reach` (its reach time), `t_reach_direct` (the direct quench's), `gain` (their ratio), `two_bang`
    ({"max_then_zero", "zero_then_max"}: each {"schedule", "t_reach", "gain"}), `tolerance` (EPS),
    `converged` (the augmented-Lagrangian iteration from the best start met its constraints to 1e-6; the
    schedule reported may be its polished successor), `meta` (settings, starts, steps, wall time).
    """

    schedule: tuple
    t_reach: float
    t_reach_direct: float
    two_bang: dict
    tolerance: float
    converged: bool
    meta: dict = field(default_factory=dict)

    @property
    def gain(self) -> float:
        return self.t_reach_direct / self.t_reach

    def programme(self, *, t_after=None, n_outputs=201) -> Programme:
        """The schedule as a driving programme (any engine runs it): see `schedule_programme`."""
        m = self.meta
        return schedule_programme(
            m["from_temperature"], m["to_temperature"], self.schedule, t_after=t_after, n_outputs=n_outputs,
            alpha=m["alpha"], dim=m["dim"],
        )  # fmt: skip

    def to_json(self) -> dict:
        d = {
            "schedule": [{"xi": xi, "duration": dt} for xi, dt in self.schedule],
            "t_reach": self.t_reach,
            "t_reach_direct": self.t_reach_direct,
            "gain": self.gain,
            "tolerance": self.tolerance,
            "two_bang": self.two_bang,
            "converged": self.converged,
        }
        d.update(self.meta)
        return to_json_value(d)


def schedule_programme(T0, T1, schedule, *, t_after=None, n_outputs=201, alpha=None, dim=2, per_piece=21):
    """From the steady state of T0: one stage per piece (xi, duration) of the drive T_s = xi^(4/3), then the
    final drive of T1 for `t_after` (default: 4 in its tau (1.18), `alpha` needed). Outputs in t from each
    stage's start: `per_piece` in each piece, `n_outputs` in the final stage."""
    if t_after is None:
        if alpha is None:
            raise ProgrammeError("schedule_programme needs t_after, or alpha to set it (4 in tau of T1)")
        t_after = float(theory.t_of_tau(4.0, T1, alpha, dim))
    _check_schedule(schedule)
    stages = []
    for k, (xi, dt) in enumerate(schedule):
        if dt <= 0:
            continue  # a piece of zero length is no stage
        stages.append(
            Stage(Drive(float(xi) ** (4 / 3)), Duration(t=float(dt)), outputs=tuple(np.linspace(0, dt, per_piece)),
                  output_unit="t", name=f"piece {k}")
        )  # fmt: skip
    outs = tuple(np.linspace(0.0, t_after, n_outputs))
    stages.append(Stage(Drive(T1), Duration(t=t_after), outputs=outs, output_unit="t", name="final"))
    return Programme(SteadyState(T_s=T0), tuple(stages), meta={"optimal_driving": True})


# --- the optimisers -----------------------------------------------------------------------------------------


class _Problem(eqx.Module):
    """One (alpha, d, T0, T1, EPS, xi_max). theta = {"p", "q", "r"}: xi_k^2 = xi_max^2 clip(p_k, 0, 1) (or a
    held value: `fixed_xis` = (held mask, xi values), one compiled function for free and held pieces),
    d_k = t_direct max(q_k, 0), and t_f = t_direct max(r, 0), a time under the final drive. xi enters the
    equations as xi^2, so this parameter keeps a gradient at xi = 0 (with xi itself it would vanish there)."""

    model: SonineModel
    xi_unit2: jax.Array
    T0: jax.Array
    T1: jax.Array
    eps: jax.Array
    xi_max: jax.Array
    t_scale: jax.Array

    def schedule_xi2(self, theta, fixed_xis):
        held, values = fixed_xis
        xi2s = jnp.where(held, values**2, self.xi_max**2 * jnp.clip(theta["p"], 0.0, 1.0))
        return xi2s, self.t_scale * jnp.maximum(theta["q"], 0.0)

    def schedule(self, theta, fixed_xis):
        """(xi_k, d_k) of theta."""
        xi2s, ds = self.schedule_xi2(theta, fixed_xis)
        return jnp.sqrt(xi2s), ds

    def loss(self, theta, fixed_xis):
        """The true t_reach (last exit) / t_direct."""
        xi2s, ds = self.schedule_xi2(theta, fixed_xis)
        t, ok = _reach_xi2(self.model, self.xi_unit2, self.T0, self.T1, self.eps, xi2s, ds)
        # a schedule whose final stage does not end inside the box (never seen): worse than any that does
        return jnp.where(ok & jnp.isfinite(t), t / self.t_scale, _FAILED)

    def objective(self, theta, fixed_xis):
        """(sum d_k + t_f) / t_direct: the time at which the constraints are imposed."""
        return (
            jnp.sum(self.schedule(theta, fixed_xis)[1]) + self.t_scale * jnp.maximum(theta["r"], 0.0)
        ) / self.t_scale

    def constraints(self, theta, fixed_xis):
        """((T/T1 - 1)/EPS)^2 - 1 and ((a2 - a2_s)/(EPS a2_s))^2 - 1 under the final drive at t_f and at
        `_AFTER` later (tau of T1): <= 0 inside. The later points hold the state inside "from then on"; at
        t_f alone a trajectory that enters the box and leaves it again would count as arrived."""
        xi2s, ds = self.schedule_xi2(theta, fixed_xis)
        y = _after_pieces(self.model, self.T0, self.xi_unit2 * xi2s, ds)
        t_f = self.t_scale * jnp.maximum(theta["r"], 0.0)
        ts = t_f + theory.t_of_tau_traced(jnp.asarray(_AFTER), self.T1, self.model.zeta0)
        ys = _curve(self.model, self.model.drive_xi2(self.T1), y, ts)
        a2_s = self.model.a2_s
        h = jnp.stack([((ys[:, 0] / self.T1 - 1) / self.eps) ** 2, ((ys[:, 1] - a2_s) / (self.eps * a2_s)) ** 2])
        return jnp.where(jnp.isfinite(h), h - 1, _FAILED).ravel()


def _al_inner(problem, theta, lam, rho, fixed_xis):
    """One augmented-Lagrangian subproblem (C^1 in theta): BFGS on objective + rho/2 sum max(0, h + lam/rho)^2."""

    def L(th, _):
        h = problem.constraints(th, fixed_xis)
        return problem.objective(th, fixed_xis) + 0.5 * rho * jnp.sum(jnp.maximum(0.0, h + lam / rho) ** 2)

    sol = optx.minimise(L, optx.BFGS(rtol=1e-9, atol=1e-9), theta, max_steps=200, throw=False)
    ok = sol.result == optx.RESULTS.successful
    return sol.value, problem.constraints(sol.value, fixed_xis), sol.stats["num_steps"], ok


_al_step = eqx.filter_jit(jax.vmap(_al_inner, in_axes=(None, 0, 0, 0, None)))
_loss_batch = eqx.filter_jit(jax.vmap(lambda problem, th, fx: problem.loss(th, fx), in_axes=(None, 0, None)))


def _polish_one(problem, theta, fixed_xis):
    sol = optx.minimise(
        lambda t, _: problem.loss(t, fixed_xis), optx.BFGS(rtol=1e-9, atol=1e-9), theta, max_steps=200, throw=False
    )
    return sol.value, sol.stats["num_steps"]


_polish = eqx.filter_jit(jax.vmap(_polish_one, in_axes=(None, 0, None)))


def _minimise(problem, theta, fixed_xis, outer=6, tol=1e-6):
    """From each start (stacked): min sum d_k + t_f subject to the box at t_f and after it, by the augmented
    Lagrangian (the minimum-time optimum sits on a corner of the box, a kink of t_reach that BFGS alone does
    not settle), then BFGS on the true t_reach itself (last exit, gradient by the implicit function theorem),
    keeping for each start the best of the start, the constrained optimum and the polished one. Returns the
    optima, their t_reach / t_direct, the steps taken and whether the constraints held to `tol`."""
    n = theta["r"].shape[0]
    start_loss = np.asarray(_loss_batch(problem, theta, fixed_xis))
    th = theta
    lam, rho = jnp.zeros((n, 2 * len(_AFTER))), jnp.ones(n)
    viol_prev, steps = np.full(n, np.inf), np.zeros(n, int)
    viol = viol_prev
    for _ in range(outer):
        th, h, k, _ = _al_step(problem, th, lam, rho, fixed_xis)
        steps += np.asarray(k)
        lam = jnp.maximum(0.0, lam + rho[:, None] * h)  # the multiplier update of the method of multipliers
        viol = np.asarray(jnp.max(jnp.maximum(h, 0.0), axis=1))
        rho = jnp.where(jnp.asarray(viol > 0.25 * viol_prev), 4 * rho, rho)
        viol_prev = viol
        if np.all(viol < tol):
            break
    al_loss = np.asarray(_loss_batch(problem, th, fixed_xis))
    th_p, k = _polish(problem, th, fixed_xis)
    steps += np.asarray(k)
    p_loss = np.asarray(_loss_batch(problem, th_p, fixed_xis))
    losses = np.stack([start_loss, al_loss, p_loss])
    pick = np.argmin(np.where(np.isfinite(losses), losses, np.inf), axis=0)
    cands = (theta, th, th_p)
    best = jax.tree_util.tree_map(lambda *xs: jnp.stack(xs)[pick, jnp.arange(n)], *cands)
    return best, losses[pick, np.arange(n)], steps, viol < tol


def _scan(pr, pq, fixed_xis, keep, chunk=512):
    """The `keep` best rows of candidate (p, q) schedules (shape (K, 2, P)) by their true t_reach, as thetas."""
    losses = np.concatenate(
        [np.asarray(_thetas(pr, pq[i : i + chunk], fixed_xis)[1]) for i in range(0, len(pq), chunk)]
    )
    order = np.argsort(np.where(np.isfinite(losses), losses, np.inf))[:keep]
    return _thetas(pr, pq[order], fixed_xis)[0], losses[order]


def _problem(alpha, dim, T0, T1, eps, xi_max, B):
    model = SonineModel.from_alpha(alpha, dim, B=B)
    pr = _Problem(model, model.drive_xi2(1.0), *(jnp.asarray(x) for x in (T0, T1, eps, xi_max)), jnp.asarray(1.0))
    t_direct, ok = _reach_jit(model, pr.xi_unit2, pr.T0, pr.T1, pr.eps, jnp.zeros(0), jnp.zeros(0))
    if not bool(ok):
        raise ProgrammeError(f"the direct quench does not settle within its grid at alpha = {alpha}")
    return eqx.tree_at(lambda p: p.t_scale, pr, t_direct), float(t_direct)


def _thetas(pr, pq, fixed_xis):
    """Stacked thetas from rows (p, q) (shape (S, 2, P)), with r = the final stage's time of each (true reach)."""
    pq = jnp.asarray(pq)
    th = {"p": pq[:, 0], "q": pq[:, 1], "r": jnp.zeros(pq.shape[0])}
    total = _loss_batch(pr, th, fixed_xis)
    return {**th, "r": jnp.maximum(total - jnp.sum(jnp.maximum(pq[:, 1], 0.0), axis=1), 0.0)}, np.asarray(total)


def _corner_residual(q, args):
    """The end of two pieces (durations t_direct q) on the corner (s_T EPS, s_a EPS |a2_s|) of the box."""
    pr, values, signs = args
    y = _after_pieces(pr.model, pr.T0, pr.xi_unit2 * values**2, pr.t_scale * q, forward=True)
    return jnp.stack(
        [(y[0] / pr.T1 - 1) / pr.eps - signs[0], (y[1] - pr.model.a2_s) / (pr.eps * jnp.abs(pr.model.a2_s)) - signs[1]]
    )


@eqx.filter_jit
def _corners(pr, values, q0):
    """Newton from each start in q0 (S, 2) onto each of the box's four corners: minimum-time two-bangs end
    there, with both criteria just met as the final drive takes over (the bang-bang of a 2-d state with two
    switching times). Returns the S x 4 solutions (NaN where Newton fails)."""
    signs = jnp.asarray([[1.0, 1.0], [1.0, -1.0], [-1.0, 1.0], [-1.0, -1.0]])

    def one(q, sg):
        sol = optx.root_find(_corner_residual, optx.Newton(rtol=1e-12, atol=1e-12), q, (pr, values, sg), throw=False)
        good = (sol.result == optx.RESULTS.successful) & jnp.all(sol.value >= 0)
        return jnp.where(good, sol.value, jnp.nan)

    return jax.vmap(lambda q: jax.vmap(lambda sg: one(q, sg))(signs))(q0).reshape(-1, 2)


def _two_bang(pr, t_direct, first, second, grid):
    """Both durations free for the pieces (first, second): the 3 best of a grid on [0, t_direct]^2 (spaced
    quadratically: the optimal bangs are short), each refined by `_minimise`, and the box's corners reached
    exactly by Newton from them; the best by the true t_reach."""
    fixed = (jnp.asarray([True, True]), jnp.asarray([first, second]))
    d = np.linspace(0.0, 1.0, grid) ** 2  # in units of t_direct
    q = np.stack(np.meshgrid(d, d, indexing="ij"), -1).reshape(-1, 2)
    th0, _ = _scan(pr, np.stack([np.zeros_like(q), q], 1), fixed, keep=3)
    theta, loss, _, _ = _minimise(pr, th0, fixed)
    qs, losses = [np.asarray(theta["q"])], [loss]
    qc = np.asarray(_corners(pr, fixed[1], th0["q"]))
    qc = qc[np.all(np.isfinite(qc), axis=1)]
    if len(qc):
        qs.append(qc)
        losses.append(_thetas(pr, np.stack([np.zeros_like(qc), qc], 1), fixed)[1])
    qs, losses = np.concatenate(qs), np.concatenate(losses)
    i = int(np.argmin(losses))
    ds = t_direct * np.maximum(qs[i], 0.0)
    return {
        "schedule": [(float(first), float(ds[0])), (float(second), float(ds[1]))],
        "t_reach": float(losses[i]) * t_direct,
    }


def two_bang(
    alpha, dim, from_temperature, to_temperature, xi_max, *, tolerance=DEFAULT_TOLERANCE, B="explicit", grid=25
):
    """The two-bang protocols, xi_max then 0 and 0 then xi_max (each then the final drive), durations free:
    {"max_then_zero": {"schedule", "t_reach", "gain"}, "zero_then_max": ..., "t_reach_direct"}."""
    alpha, dim, T0, T1, xi_max, _, eps = check_problem(
        alpha, dim, from_temperature, to_temperature, xi_max, 1, tolerance
    )
    pr, t_direct = _problem(alpha, dim, T0, T1, eps, xi_max, B)
    return _two_bangs(pr, t_direct, xi_max, grid)


def _two_bangs(pr, t_direct, xi_max, grid):
    out = {}
    for name, (a, b) in (("max_then_zero", (xi_max, 0.0)), ("zero_then_max", (0.0, xi_max))):
        r = _two_bang(pr, t_direct, a, b, grid)
        out[name] = {**r, "gain": t_direct / r["t_reach"]}
    out["t_reach_direct"] = t_direct
    return out


def _candidates(pieces, xi_final, bangs, n_random, seed):
    """Candidate rows (p = (xi / xi_max)^2, q = d / t_direct) of P pieces, xi values given over xi_max: the
    two-bang optima (their first piece alone for P = 1; zero-length pieces of the final drive after them for
    P > 2), the direct quench, and seeded random schedules (each xi at 0, at xi_max or with xi^2 uniform
    between, with equal odds; durations quadratic in a uniform number, up to t_direct / P)."""
    rows = []
    for (x1, d1), (x2, d2) in bangs:
        if pieces == 1:
            rows += [([x1], [d1]), ([x2], [d2])]
        else:
            rows.append(([x1, x2] + [xi_final] * (pieces - 2), [d1, d2] + [0.0] * (pieces - 2)))
    rows.append(([xi_final] * pieces, [0.25 / pieces] * pieces))
    pq = [np.array([np.square(xs), ds], float) for xs, ds in rows]
    g = np.random.default_rng(seed)
    kind = g.integers(0, 3, (n_random, pieces))
    p = np.where(kind == 0, 0.0, np.where(kind == 1, 1.0, g.uniform(0, 1, (n_random, pieces))))
    q = g.uniform(0, 1, (n_random, pieces)) ** 2 / pieces
    return np.concatenate([np.asarray(pq), np.stack([p, q], 1)])


@float64
def optimise(
    *,
    alpha,
    dim=2,
    from_temperature=1.0,
    to_temperature,
    pieces=2,
    xi_max,
    tolerance=DEFAULT_TOLERANCE,
    B="explicit",
    n_random=2048,
    n_starts=4,
    seed=0,
    grid=41,
) -> OptimalSchedule:
    """The piecewise-constant xi(t) in [0, xi_max] of `pieces` pieces, then the final drive, that reaches the
    steady state of `to_temperature` soonest from that of `from_temperature` (module docstring: criterion,
    units, method). `n_random` seeded random schedules join the two-bang and direct ones as candidates, and
    the `n_starts` best of all are optimised; `grid` points per duration in the two-bang search."""
    wall = time.perf_counter()
    alpha, dim, T0, T1, xi_max, pieces, eps = check_problem(
        alpha, dim, from_temperature, to_temperature, xi_max, pieces, tolerance
    )
    pr, t_direct = _problem(alpha, dim, T0, T1, eps, xi_max, B)
    bangs = _two_bangs(pr, t_direct, xi_max, grid)
    bangs_xd = [
        [(x / xi_max, d / t_direct) for x, d in bangs[k]["schedule"]] for k in ("max_then_zero", "zero_then_max")
    ]
    cands = _candidates(pieces, T1**0.75 / xi_max, bangs_xd, n_random, seed)
    free = (jnp.zeros(pieces, bool), jnp.zeros(pieces))
    th0, start_loss = _scan(pr, cands, free, keep=n_starts)
    theta, loss, steps, ok = _minimise(pr, th0, free)
    i = int(np.nanargmin(loss))
    xis, ds = (np.asarray(a) for a in pr.schedule(jax.tree_util.tree_map(lambda x: x[i], theta), free))
    # the multiplier method leaves bang values a rounding away from their bound: onto it (xi = 0 then runs
    # no thermostat), kept where the reach time does not grow by more than the solver's tolerance
    snapped = np.where(xis < 1e-8 * xi_max, 0.0, np.where(xis > (1 - 1e-8) * xi_max, xi_max, xis))
    t_snap, ok_snap = _reach_jit(pr.model, pr.xi_unit2, pr.T0, pr.T1, pr.eps, jnp.asarray(snapped), jnp.asarray(ds))
    if bool(ok_snap) and float(t_snap) <= float(loss[i]) * t_direct * (1 + 1e-9):
        xis, loss[i] = snapped, float(t_snap) / t_direct
    meta = {
        "alpha": alpha,
        "dim": dim,
        "from_temperature": T0,
        "to_temperature": T1,
        "xi_max": xi_max,
        "pieces": pieces,
        "xi_final": T1**0.75,
        "a2_steady": float(pr.model.a2_s),
        "B": float(pr.model.B),
        "candidates": len(cands),
        "starts": len(start_loss),
        "start_t_reach": [float(x) * t_direct for x in start_loss],
        "optimised_t_reach": [float(x) * t_direct for x in loss],
        "optimiser_steps": int(steps[i]),
        "criterion": "|T/T1 - 1| <= tolerance and |a2 - a2_s| <= tolerance |a2_s| from then on under the final "
        "drive (a2_s of (1.10))",
        "units": "T in T_s(xi0) = 1; xi in the unit of the drive with T_s = 1 (T_s = xi^(4/3)); t physical",
        "wall_time_s": time.perf_counter() - wall,
    }
    return OptimalSchedule(
        schedule=tuple((float(x), float(d)) for x, d in zip(xis, ds)),
        t_reach=float(loss[i]) * t_direct,
        t_reach_direct=t_direct,
        two_bang=bangs,
        tolerance=eps,
        converged=bool(ok[i]),
        meta=meta,
    )


def _check_schedule(schedule):
    for k, piece in enumerate(schedule):
        xi, d = (float(v) for v in piece)
        if not (xi >= 0 and math.isfinite(xi)) or not (d >= 0 and math.isfinite(d)):
            raise ProgrammeError(f"schedule piece {k} must be (xi >= 0, duration >= 0), finite, got {tuple(piece)}")


@float64
def reach_time(alpha, dim, from_temperature, to_temperature, schedule, *, tolerance=DEFAULT_TOLERANCE, B="explicit"):
    """t_reach of a given schedule [(xi, duration), ...] (may be empty: the direct quench), by the Sonine ODEs;
    inf where the solves fail. A trailing piece at the final drive counts whole: the clock of "from then on"
    starts with the final stage."""
    alpha, dim = check_alpha(alpha), check_dim(dim)
    _check_schedule(schedule)
    model = SonineModel.from_alpha(alpha, dim, B=B)
    xs = jnp.asarray([float(x) for x, _ in schedule]).reshape(-1)
    ds = jnp.asarray([float(d) for _, d in schedule]).reshape(-1)
    t, ok = _reach_jit(
        model,
        model.drive_xi2(1.0),
        *(jnp.asarray(float(v)) for v in (from_temperature, to_temperature, tolerance)),
        xs,
        ds,
    )
    return float(t) if bool(ok) else math.inf


def whole_curve(records):
    """From a schedule programme's records (`run_stages`): t from the start of the first piece (the steady
    state before it, and an engine's inserted relaxation, excluded), and T and a2 of every stage joined
    along the last axis (per realisation for DSMC, curves for the Sonine engine)."""
    t0, ts, Ts, a2s = 0.0, [], [], []
    for rec in records:
        if rec.get("inserted"):
            continue
        ts.append(t0 + np.asarray(rec["t"], float))
        Ts.append(np.asarray(rec["T"], float))
        a2s.append(np.asarray(rec["a2"], float))
        t0 += float(np.mean(rec["t_end"]))
    return np.concatenate(ts), np.concatenate(Ts, axis=-1), np.concatenate(a2s, axis=-1)


@float64
def sonine_curves(result, schedules=None, *, t_after=None, n_outputs=201):
    """T(t) and a2(t) by the Sonine engine for the optimised schedule, the two-bangs and the direct quench
    (or `schedules`: name -> [(xi, d), ...]): name -> (t, T, a2), t from the first piece's start."""
    from .interpreter import run_stages
    from .sonine_engine import SonineEngine

    m = result.meta
    if schedules is None:
        schedules = {"optimised": result.schedule, "direct": ()}
        schedules.update({k: v["schedule"] for k, v in result.two_bang.items() if isinstance(v, dict)})
    t_after = 1.5 * result.t_reach_direct if t_after is None else t_after
    eng = SonineEngine(alpha=m["alpha"], dim=m["dim"])
    out = {}
    for name, sched in schedules.items():
        prog = schedule_programme(
            m["from_temperature"], m["to_temperature"], sched, t_after=t_after, n_outputs=n_outputs
        )
        out[name] = whole_curve(run_stages(prog, eng))
    return out
