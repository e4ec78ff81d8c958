"""The deterministic engines, "sonine" and "theory", as `Engine`s of the one interpreter.

Both hold one state (T, a2) and map a drive's T_s to xi with the closed form (1.9)/(1.11). A stage without
outputs, or with outputs in t, is integrated with the physical-time Sonine ODEs (1.7) + (1.14) (so A2(t_w)
always comes from the window's ODE; a crossing is located with ln T as the clock). A stage with outputs in
tau of its own drive is reported:

- by `SonineEngine`: with the rescaled pair (1.17), from beta = sqrt(T_s/T), a2 (deviations, resolved to
  relative accuracy), and the first extremum of beta located as an event;
- by `TheoryEngine`: with the first-order closed form (2.13) for beta - 1 and (2.8b) for a2, the extremum in
  closed form.

`dense=n` (the figures' trajectories) records every stage at n points evenly spaced in t instead.

Other baths (issue 14, `thermostat=`; docs/thermostats.md): `set_drive` maps T_s to the bath's drive with
(T4) (xi^2 at the fixed gamma of drag, gamma_G of the Gaussian thermostat); the physical-time stages add the
bath's linear rate on T, (T3); a stage reported in tau uses the rescaled pair (T7) of its drive (the same
deviations, beta - 1 and a2 - a2_st about the drive's own steady a2 (T5)/(T6)), and the theory engine the
first-order hump (T8). Drag at alpha = 1 (zeta0 = 0) runs stages given in t only: tau (1.18) is undefined.

The R = infinity window (a `GaussianKick`) is instantaneous: these engines use the limit of the linearised
(1.14) under infinite drive, a2 -> a2 (T_before/T_after)^(2 / (1 + 3 a2_s/16)); the exact kinetic limit
(a2 T^2 conserved, A2 = 1/F^2) is the DSMC engine's.
"""

from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np

from . import theory
from . import thermostat_theory as tt
from .backend import Engine, Span
from .precision import float64
from .programme import (
    Duration,
    GaussianKick,
    Maxwellian,
    ProgrammeError,
    RescaleTo,
    SavedState,
    SonineState,
    SteadyState,
    check_alpha,
    check_dim,
)
from .sonine import (
    BathModel,
    SonineModel,
    Tolerances,
    rescaled_extremum,
    solve_physical,
    solve_rescaled,
    solve_to_temperature,
)
from .thermostats import check_thermostat

__all__ = ["SonineEngine", "TheoryEngine", "STIFF_B", "MAX_B_SONINE"]

STIFF_B = 20.0
MAX_B_SONINE = 3e5  # alpha ~ 1 - 1e-6 (d = 2): beyond it the event root-finds fail


class SonineEngine(Engine):
    """The Sonine ODEs (1.7) + (1.14) in physical time, (1.17) in the rescaled time of a stage's drive.

    **Arguments:** `alpha` in [0, 1) (checked here, once), `dim` 2 or 3, `B` "explicit" (eq:B), "gmt12"
    (1.15) or a number, `a2_s` an override of (1.10), `dtype` float64 (default) or float32, `dense` None or
    the number of points per stage of a trajectory, `thermostat` a `Thermostat` (default white noise) or its
    name (with `drag`). Drag allows alpha = 1 for programmes given in t.
    """

    name = "sonine"

    @float64
    def __init__(
        self, *, alpha, dim=2, B="explicit", a2_s=None, dtype=jnp.float64, dense=None, thermostat=None, drag=None
    ):
        self.alpha = check_alpha(alpha)
        self.dim = check_dim(dim)
        self.thermostat = check_thermostat(thermostat, drag)
        self.white = self.thermostat.kind == "white"
        self.elastic = self.alpha == 1.0  # zeta0 = 0: only drag has a steady state there
        if self.elastic and self.white:
            raise ProgrammeError(
                "alpha = 1 (elastic): zeta0 = 0, so the gas does not cool and the final stage has no tau scale (1.18); use alpha < 1"  # noqa: E501 (a message or table row read whole)
            )
        if self.elastic and not self.thermostat.elastic_steady_state:
            raise ProgrammeError(
                f"alpha = 1 (elastic) with thermostat {self.thermostat.kind!r}: zeta0 = 0, so there is no steady state and no tau scale (1.18); use alpha < 1 or thermostat 'drag'"  # noqa: E501 (a message read whole)
            )
        self.dtype = dtype
        self.model = SonineModel.from_alpha(self.alpha, self.dim, B=B, a2_s=a2_s, dtype=dtype)
        self.B = float(self.model.B)
        self.a2_s = float(self.model.a2_s)
        # B > 20 (alpha > ~0.97): a2 relaxes 20x faster than T moves; use the implicit solver.
        # alpha = 1 (drag only): B = inf, but a2 relaxes at the finite rate 2 sqrt(T) zeta0 B + 2 xi^2 / T, (T2)
        self.stiff = bool(self.B > STIFF_B) and not self.elastic
        if self.stiff and jnp.dtype(dtype) == jnp.float32:
            raise ProgrammeError(
                f"dtype float32 cannot resolve the Sonine dynamics at alpha = {self.alpha} (B = {self.B:.3g} > {STIFF_B:g}: "  # noqa: E501 (a message or table row read whole)
                "stiff, and the hump is below float32 resolution); use dtype float64"
            )
        if self.B > MAX_B_SONINE and not self.elastic:
            raise ProgrammeError(
                f"alpha = {self.alpha} is too close to 1 for the ODE engines (B = {self.B:.3g} > {MAX_B_SONINE:g}: "
                "a2 relaxes that many times faster than T); use alpha <= 0.999999"
            )
        self.tol = Tolerances.for_dtype(dtype, stiff=self.stiff)
        self.dense = None if dense is None else int(dense)
        self.notes = []
        self.T = self.a2 = None
        self.xi2 = 0.0
        self.coef = tt.Coefficients.of_model(self.model)
        self.rate = None if self.white else 0.0  # the bath's linear rate on T, (T3)
        self.a2_st = self.a2_s  # the steady a2 of the current drive, (1.10) / (T5) / (T6)
        self.bath = None  # the current drive's BathModel (T7), alpha < 1 and T_s > 0 only

    # --- the protocol -------------------------------------------------------------------------------

    def check(self, stages):
        for stage in stages:
            if isinstance(stage.end, Duration) and stage.end.s is not None:
                self.advance_collisions(stage, None)  # refused: the message names the dsmc engine
            in_tau = (isinstance(stage.end, Duration) and stage.end.tau is not None) or (
                stage.outputs and stage.output_unit == "tau"
            )
            if self.elastic and in_tau:
                raise ProgrammeError(
                    f"alpha = 1 with drag: zeta0 = 0, so tau (1.18) is undefined; give stage {stage.name!r}'s duration and outputs in t"  # noqa: E501 (a message read whole)
                )

    def init(self, initial):
        self.notes = []
        if isinstance(initial, SteadyState):
            a2 = self.a2_s if self.white else tt._steady_a2(self.coef, float(initial.T_s), self.thermostat)
            self.T, self.a2 = float(initial.T_s), a2
        elif isinstance(initial, Maxwellian):
            self.T, self.a2 = float(initial.T), 0.0
        elif isinstance(initial, SonineState):
            self.T, self.a2 = float(initial.T), float(initial.a2)
        elif isinstance(initial, SavedState):
            raise ProgrammeError(
                "the theory and sonine engines start from SteadyState, Maxwellian or SonineState, not a saved DSMC state"  # noqa: E501 (a message read whole)
            )
        else:
            raise ProgrammeError(f"unknown initial state {initial!r}")

    def temperature(self):
        return self.T

    def set_drive(self, T_s):
        if self.white:
            self.xi2 = self.model.drive_xi2(T_s) if T_s > 0 else 0.0  # (1.9)
            return
        th, c = self.thermostat, self.coef
        drive = tt._drive(c, T_s, th)  # (T4): xi^2 at the fixed gamma, or gamma_G
        if th.kind == "gaussian":
            self.xi2, self.rate = 0.0, 2.0 * drive  # (T3): +2 gamma_G T
        else:
            self.xi2, self.rate = drive, -2.0 * th.drag  # (T3): -2 gamma T, friction on at xi = 0 too
        self.a2_st = tt._steady_a2(c, T_s, th)
        self.bath = None
        if T_s > 0 and not self.elastic:
            n, h, a2 = tt._rescaled(c, T_s, th)  # (T7)
            f = lambda v: jnp.asarray(v, self.dtype)  # noqa: E731
            self.bath = BathModel(B=f(c.B), a2_st=f(a2), noise=f(n), lin=f(h), kappa=f(c.kappa))

    def begin_stage(self, stage, T_s, *, inserted, last):
        rec = {
            "name": stage.name,
            "T_s": T_s,
            "inserted": inserted,
            "last": last,
            "T_start": self.T,
            "a2_start": self.a2,
        }
        if not self.white:  # the stage's own steady a2 and rescaled model (T7)
            rec["a2_steady"], rec["bath"] = self.a2_st, self.bath
        return rec

    def advance(self, span: Span, rec):
        if self.dense is not None:
            self._physical_grid(np.linspace(0.0, span.t_end, self.dense), rec)
        elif span.outputs and span.unit == "tau":
            self._rescaled(span, rec)
        elif span.outputs:
            self._physical_grid(np.asarray((0.0,) + span.t_outputs + (span.t_end,)), rec, keep=slice(1, -1))
        elif span.t_end > 0:
            _, y, _, _ = solve_physical(
                self.model, self._xi2(), self._y(), jnp.asarray(span.t_end, self.dtype), tol=self.tol, rate=self._rate()
            )
            self.T, self.a2 = float(y[0]), float(y[1])
        rec["t_end"] = span.t_end

    def cross(self, T_cross, direction, rec):
        y0 = self._y()
        t_end, a2_end, ok = solve_to_temperature(
            self.model, self._xi2(), y0, jnp.asarray(T_cross, self.dtype), tol=self.tol, rate=self._rate()
        )
        if not bool(ok):
            raise ProgrammeError(
                f"T does not reach {T_cross} monotonically under this drive (T_s = {rec['T_s']}); choose a crossing farther from T_s"  # noqa: E501 (a message or table row read whole)
            )
        if self.dense is not None:
            self._physical_grid(np.linspace(0.0, float(t_end), self.dense), rec)
        self.T, self.a2 = T_cross, float(a2_end)
        rec["t_end"] = float(t_end)

    def apply(self, action, T_s, rec):
        if isinstance(action, RescaleTo) or (isinstance(action, GaussianKick) and self.thermostat.kind == "gaussian"):
            # (under the Gaussian thermostat the R = inf window, an unbounded gamma_G for no time, multiplies
            # every velocity: a rescale, a2 unchanged; the DSMC engine does the same)
            self.T = action.T
        elif isinstance(action, GaussianKick):
            # Linearised (1.14) under infinite drive: d ln a2 / d ln T = -2 / (1 + 3 a2_s/16).
            self.a2 = self.a2 * (self.T / action.T) ** (2 / (1 + 3 * self.a2_s / 16))
            self.T = action.T
            self.notes.append("R = inf window: linearised (1.14) limit A2 = F^(-2/(1 + 3 a2_s/16))")
        else:
            raise ProgrammeError(f"unknown action {action!r}")

    # --- how a stage is integrated ------------------------------------------------------------------

    def _xi2(self):
        return jnp.asarray(self.xi2, self.dtype)

    def _rate(self):
        return None if self.rate is None else jnp.asarray(self.rate, self.dtype)

    def _stage_model(self, rec):
        # the rescaled model of the stage of `rec`: (1.17) for white noise, the bath's (T7) otherwise
        return self.model if self.white else rec["bath"]

    def _a2_steady(self, rec):
        return self.a2_s if self.white else rec["a2_steady"]

    def _y(self):
        return jnp.asarray([self.T, self.a2], dtype=self.dtype)

    def _physical_grid(self, ts, rec, keep=slice(None)):
        """The state at times `ts` (from 0) by consecutive solves of (1.7) + (1.14), each restarted from the
        previous point: one compiled solve, no output grid inside it."""
        ys = np.empty((ts.size, 2))
        ys[0] = self.T, self.a2
        y = self._y()
        for k in range(1, ts.size):
            if ts[k] > ts[k - 1]:
                _, y, _, _ = solve_physical(
                    self.model,
                    self._xi2(),
                    y,
                    jnp.asarray(ts[k] - ts[k - 1], self.dtype),
                    tol=self.tol,
                    rate=self._rate(),
                )
            ys[k] = np.asarray(y)
        rec["t"], rec["T"], rec["a2"] = ts[keep], ys[keep, 0], ys[keep, 1]
        self.T, self.a2 = float(ys[-1, 0]), float(ys[-1, 1])

    def _deviations(self, rec):
        # beta - 1 and a2 - a2_s about the stage's steady state, the variables of (1.17)
        T_s = rec["T_s"]
        x0 = math.sqrt(T_s / self.T) - 1.0
        u0 = self.a2 - self._a2_steady(rec)
        rec["x0"], rec["u0"] = x0, u0
        return x0, u0

    def _tol_for(self, x0, u0):
        if self.stiff:  # atol relative to this stage's deviations (they are tiny near alpha = 1)
            return Tolerances.for_dtype(self.dtype, stiff=True, scale=max(abs(x0), abs(u0), 1e-300))
        return self.tol

    def _rescaled(self, span, rec):
        x0, u0 = self._deviations(rec)
        taus = np.asarray(span.outputs)
        tol = self._tol_for(x0, u0)
        model, a2_st = self._stage_model(rec), self._a2_steady(rec)
        ys = solve_rescaled(model, jnp.asarray([x0, u0], self.dtype), jnp.asarray(taus, self.dtype), tol=tol)
        self._record_rescaled(rec, span, taus, np.asarray(ys[:, 0]), a2_st + np.asarray(ys[:, 1]))
        if span.tau_end is not None and span.tau_end > taus[-1]:  # a later stage starts from the end state
            ys = solve_rescaled(
                model,
                jnp.asarray([x0, u0], self.dtype),
                jnp.asarray([0.0, span.tau_end], self.dtype),
                tol=tol,
            )
            x, u = float(ys[-1, 0]), float(ys[-1, 1])
            self.T, self.a2 = rec["T_s"] / (1 + x) ** 2, a2_st + u

    def _record_rescaled(self, rec, span, taus, bm1, a2):
        rec["tau"], rec["beta_minus_1"], rec["a2"] = taus, bm1, a2
        rec["t"] = np.asarray(span.t_outputs)
        rec["T"] = rec["T_s"] / (1 + bm1) ** 2  # beta = sqrt(T_s / T), (1.12)
        self.T, self.a2 = float(rec["T"][-1]), float(a2[-1])

    @float64
    def extremum(self, rec):
        """The first extremum of beta - 1 in the stage of `rec` (a stage reported in tau)."""
        x0, u0 = rec["x0"], rec["u0"]
        tau_max = float(rec["tau"][-1])
        s_star, b_star, found = rescaled_extremum(
            self._stage_model(rec),
            jnp.asarray([x0, u0], self.dtype),
            jnp.asarray(max(tau_max, 10.0), self.dtype),
            tol=self._tol_for(x0, u0),
        )
        if not bool(found):
            return {"tau": None, "beta_minus_1": None}
        return {"tau": float(s_star), "beta_minus_1": float(b_star)}


class TheoryEngine(SonineEngine):
    """The Sonine engine with the final stage reported in tau by the closed forms (2.13) and (2.8b) instead
    of (1.17); the windows are the Sonine engine's ODEs (a window's outputs too).

    (2.13) assumes beta = 1 at the stage's start (a note says so where it is not). Under drag or the Gaussian
    thermostat the closed form is its generalisation (T8) (docs/thermostats.md)."""

    name = "theory"

    def _rescaled(self, span, rec):
        if not rec["last"]:
            return super()._rescaled(span, rec)
        x0, u0 = self._deviations(rec)
        if abs(x0) > 1e-12:
            self.notes.append(
                "theory engine: (2.13) assumes beta(t_w) = 1; the state was not at T_s of the final drive"
            )
        taus = np.asarray(span.outputs)
        a2_ini = self.a2
        if self.white:
            bm1 = np.asarray(theory.hump(jnp.asarray(taus, self.dtype), a2_ini, self.a2_s, self.model.B))  # (2.13)
            a2 = self.a2_s + u0 * np.exp(-4 * self.B * taus)  # (2.8b)
        else:
            lam, B1 = rec["hump_rates"] = tt._hump_rates(self.coef, rec["T_s"], self.thermostat)
            bm1 = tt.hump(taus, u0, lam, B1)  # (T8)
            a2 = rec["a2_steady"] + u0 * np.exp(-4 * B1 * taus)  # (T8), a2's zeroth order
        self._record_rescaled(rec, span, taus, bm1, a2)  # the last stage: no later stage needs its end state

    @float64
    def extremum(self, rec):
        if rec["u0"] == 0:
            return {"tau": None, "beta_minus_1": None}
        if not self.white:
            s_star, b_star = tt.hump_extremum(rec["u0"], *rec["hump_rates"])  # (T8)
            return {"tau": float(s_star), "beta_minus_1": float(b_star)}
        s_star, b_star = theory.hump_extremum(rec["a2_start"], self.a2_s, self.model.B)
        return {"tau": float(s_star), "beta_minus_1": float(b_star)}
