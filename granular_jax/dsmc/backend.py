"""The DSMC engine as an `Engine` of the one interpreter: an ensemble of realisations on a `Runner`.

Programme semantics for DSMC:

- Drives are steady temperatures; the engine maps T_s to xi with its calibrated T_s = c xi^(4/3)
  (`calibration`), never with (1.11).
- `SteadyState`: sampled, by a Maxwellian at T_s relaxed for the state's `relax_tau` (the interpreter inserts
  that stage).
- `TemperatureCrossing(T)`: each realisation stops at its own first crossing (the collision after which its
  T is past T; with noise the not-yet-applied noise enters as its expectation), is synchronised there, and
  its clock for the next stage starts at its own crossing.
- `RescaleTo(T)`: every realisation's velocities rescaled (about its centre of mass) to exactly T.
  `GaussianKick(T)`: every component of every velocity receives N(0, (T - T_s) N/(N-1)) with T_s the stage's
  drive (the R = inf window); the factor makes the mean peculiar T rise by exactly T - T_s once the centre
  of mass is removed.
- `MatchTemperature(None)` (the tau_w procedure) reads the ensemble-mean T at the stage start: such a
  programme is exempt from the reproducibility promise (realisation r's trajectory then depends on the others).
- Outputs: all particles brought to the output time exactly (the state after all candidates with time
  <= t_out); the noise is applied up to t_out (both schemes: under "kicks" a synchronisation kicks the noise
  owed since the last kick, at the current xi). Outputs in s (collisions per particle): each realisation
  stops right after its own accepted collision number n_k = s_k N / 2.
- Ctrl-C: the stage in progress is closed, the records so far are kept and the run is flagged interrupted.
"""

from __future__ import annotations

import numpy as np

from ..backend import Engine, Span
from ..programme import (
    Drive,
    GaussianKick,
    Maxwellian,
    ProgrammeError,
    RescaleTo,
    SavedState,
    SonineState,
)
from .calibration import progress_bar
from .runner import Runner

__all__ = ["DSMCEngine", "counts_for"]


def counts_for(s_values, N):
    """Accepted-collision counts n with 2 n / N = s, rounded to the nearest count."""
    return [int(round(x * N / 2)) for x in s_values]


def _check_counts(stage, N):
    outs = counts_for(stage.outputs, N)
    if len(set(outs)) < len(outs):
        raise ProgrammeError(
            f"outputs in s are closer than one collision (2/N = {2 / N:g} in s at particles = {N}): "
            "use fewer outputs or a longer s range"
        )
    return outs


def _xi2(T_s, c):
    return 0.0 if T_s == 0 else (T_s / c) ** 1.5  # T_s = c xi^(4/3)


def drive_of(T_s, c, runner, calibration_at=None):
    """The runner's drive parameter that sustains T_s in DSMC: xi^2 of T_s = c xi^(4/3) (white), gamma_G of
    T_s = c gamma_G^2 (gaussian), or (drag) xi^2 = drive_for(T_s / c(T_s)) of the first-Sonine theory with
    c(T_s) the engine's ratio to it calibrated at T_s (`calibration_at`, docs/thermostats.md)."""
    if T_s == 0:
        return 0.0  # free cooling (with drag: friction alone)
    kind = runner.thermostat.kind
    if kind == "white":
        return _xi2(T_s, c)
    if kind == "gaussian":
        return (T_s / c) ** 0.5
    from ..thermostat_theory import drive_for

    cal = calibration_at(T_s)
    return float(drive_for(T_s / cal["c"], runner.alpha, runner.dim, runner.thermostat))


class DSMCEngine(Engine):
    """The interpreter's view of a `Runner` (constructed, and its arguments checked, by the caller) and the
    calibration constant `c` of T_s = c xi^(4/3) (None at alpha = 1: then only xi = 0 stages run), or of
    T_s = c gamma_G^2 under the Gaussian thermostat; with drag, `calibration_at(T_s)` gives the calibration
    at each drive's T_s instead (`drive_of`)."""

    name = "dsmc"
    relaxes_into_steady_state = True

    def __init__(self, runner: Runner, c: float | None, calibration_at=None):
        self.runner = runner
        self.alpha, self.dim = runner.alpha, runner.dim
        self.c = c
        self.calibration_at = calibration_at
        if runner.thermostat.kind == "drag" and calibration_at is None:
            raise ProgrammeError("the DSMC engine with drag needs calibration_at (one calibration per T_s)")

    def _driven(self):
        return self.c is not None or self.calibration_at is not None

    def check(self, stages):
        if not self._driven() and any(not (isinstance(s.drive, Drive) and s.drive.T_s == 0) for s in stages):
            raise ProgrammeError("a programme with a drive needs alpha < 1 (no steady state at alpha = 1)")
        for stage in stages:  # refuse an s grid finer than one collision before any work is done
            if stage.output_unit == "s":
                _check_counts(stage, self.runner.N)

    def init(self, initial):
        r = self.runner
        if isinstance(initial, Maxwellian):
            r.init_velocities("maxwellian", T=initial.T)
        elif isinstance(initial, SonineState):
            r.init_velocities("sonine", T=initial.T, a2=initial.a2)
        elif isinstance(initial, SavedState):
            from .io import load_state

            r.init_velocities(velocities=load_state(initial.path, r))
        else:
            raise ProgrammeError(f"unknown initial state {initial!r}")

    def temperature(self):
        return float(np.mean(self.runner.T))

    def set_drive(self, T_s):
        if T_s > 0 and not self._driven():
            raise ProgrammeError("a programme with a drive needs alpha < 1 (no steady state at alpha = 1)")
        self.runner.set_drive(drive_of(T_s, self.c, self.runner, self.calibration_at))

    def begin_stage(self, stage, T_s, *, inserted, last):
        r = self.runner
        r.start_stage()
        rec = {
            "name": stage.name,
            "T_s": T_s,
            "t": [],
            "T": [],
            "a2": [],
            "a3": [],
            "s": [],
            "gs2": [],
            "gq": [],
            "inserted": inserted,
            "a2_start": np.asarray(r.a2, float).copy(),
            "a3_start": np.asarray(r.a3, float).copy(),
            # after a rescale or kick at t_w: the energy balance's T_0
            "T_start": None if r.T is None else np.asarray(r.T, float).copy(),
        }
        self._bar = progress_bar(r.progress, stage.name or "stage")
        return rec

    def advance(self, span: Span, rec):
        r = self.runner
        targets = sorted(set(list(span.t_outputs) + [span.t_end]))
        out_set = set(span.t_outputs)
        for tt in targets:
            r.run_until(tt, bar=self._bar)
            m = r.sync(tt)
            if tt in out_set:
                self._record(rec, tt, m)
        rec["t_end"] = r.t0.copy()  # per-realisation stage-relative physical end time

    def advance_collisions(self, stage, rec):
        """Every realisation stops right after its accepted collision number n_k = s_k N / 2 of the stage (at
        its own time), is synchronised there and recorded; the stage ends at Duration(s) the same way."""
        r, N = self.runner, self.runner.N
        outs = counts_for(stage.outputs, N)  # distinct: `check` refused them otherwise
        n_end = counts_for([stage.end.s], N)[0]
        out_set = set(outs)
        rec["by_count"] = True
        rec["s_grid"] = np.asarray(stage.outputs, float)
        for n in sorted(set(outs + [n_end])):
            if np.all(r.accepted() >= n):  # already there: an output at s = 0
                m = r.sync(r.t0)
            else:
                r.run_until(np.inf, n_stop=n, bar=self._bar)
                m = r.sync(None)
                r.clear_stops()
            if n in out_set:
                self._record(rec, m["t"], m)
        rec["t_end"] = r.t0.copy()

    def cross(self, T_cross, direction, rec):
        r = self.runner
        r.run_until(np.inf, crossing=direction, T_cross=T_cross, bar=self._bar)
        r.sync(None, crossing=direction)
        rec["t_end"] = r.t0.copy()  # each realisation's own crossing time

    def apply(self, action, T_s, rec):
        r = self.runner
        if isinstance(action, RescaleTo) or (isinstance(action, GaussianKick) and r.thermostat.kind == "gaussian"):
            # (the Gaussian thermostat's R = inf window, an unbounded gamma_G for no time, multiplies every
            # velocity: its "kick" to T is a rescale, which leaves a2 as it was)
            r.rescale_to(action.T)
        elif isinstance(action, GaussianKick):
            var = action.T - (T_s if T_s > 0 else float(np.mean(r.T)))
            if var < 0:
                raise ProgrammeError(f"GaussianKick to T = {action.T} would need a negative variance")
            # N/(N-1): the kick's centre-of-mass part is removed, so the peculiar T rises by exactly var
            r.sync(0.0, extra_var=np.full(r.R, var * r.N / (r.N - 1)))
        else:
            raise ProgrammeError(f"unknown action {action!r}")

    def interrupt(self, rec):
        if getattr(self.runner, "lost", None):  # a second Ctrl-C killed the worker processes: nothing to keep
            return False
        self.runner.interrupted = True  # the state is now between outputs: not saved as a state (io.save_run)
        return True

    def end_stage(self, rec):
        r = self.runner
        if self._bar is not None:
            self._bar.close()
        for k in ("T", "a2", "a3", "s", "gs2", "gq"):
            rec[k] = np.asarray(rec[k]).T.reshape(r.R, -1) if rec[k] else np.zeros((r.R, 0))
        rec["xi2"] = float(r.xi2) if r.thermostat.kind == "white" else None  # the stage's drive (physical)
        # (K,) on a time grid; (R, K) on a grid in s (each realisation reaches s_k at its own time)
        rec["t"] = np.asarray(rec["t"]).T.reshape(r.R, -1) if rec.get("by_count") else np.asarray(rec["t"])

    def _record(self, rec, t, m):
        """Append one output, all keys at once (an interrupt cannot leave the lists of unequal length)."""
        row = {
            "t": t,
            "T": m["T"],
            "a2": m["a2"],
            "a3": m["a3"],
            "gs2": m["gs2"],
            "gq": m["gq"],
            "s": 2.0 * m["n_acc"] / self.runner.N,
        }
        for k, v in row.items():
            rec[k].append(v)
