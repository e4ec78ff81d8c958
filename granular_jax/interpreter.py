"""The one programme interpreter: a `Programme`'s stages walked over an `Engine` (granular_jax.backend).

For each stage it settles the drive once (`Drive` as given; `MatchTemperature` to its target, or to the
engine's T at the stage's start when the target is None: then a DSMC run reads the ensemble), converts the
stage's times between tau (1.18) and t (through `theory`, as every module does), checks the end
condition and calls the engine to advance, cross or count, then applies the stage's action. The theory,
Sonine and DSMC engines all run through here, and so do the figures' trajectories (a Sonine run with dense
outputs).
"""

from __future__ import annotations

from . import theory
from .backend import Engine, Span
from .precision import float64
from .programme import Drive, Duration, Maxwellian, Programme, ProgrammeError, Stage, SteadyState, TemperatureCrossing

__all__ = ["run_stages", "settle_drive", "span_of"]


def settle_drive(drive, engine: Engine) -> float:
    """The steady temperature T_s a stage's drive sustains, settled once at the stage's start."""
    if isinstance(drive, Drive):
        return drive.T_s
    if drive.target is not None:
        return drive.target
    return engine.temperature()


def span_of(stage: Stage, T_s: float, alpha: float, dim: int, *, last: bool = False) -> Span:
    """The physical (and, where defined, rescaled) times of a stage that ends after a Duration in t or tau."""
    end = stage.end

    def t_of(x, unit, what):
        if unit == "t":
            return x
        if T_s <= 0:
            raise ProgrammeError(
                f"{what} is given in tau, which needs a drive with T_s > 0 (tau of (1.18) is undefined at xi = 0)"
            )  # noqa: E501 (a message read whole)
        if float(theory.zeta0(alpha, dim)) == 0.0:
            raise ProgrammeError(f"{what} is given in tau, which is undefined at alpha = 1 (zeta0 = 0)")
        return float(theory.t_of_tau(x, T_s, alpha, dim))  # (1.18)

    unit_end = "t" if end.t is not None else "tau"
    x_end = end.t if end.t is not None else end.tau
    t_end = t_of(x_end, unit_end, "the duration")
    tau_end = end.tau
    if tau_end is None and T_s > 0 and float(theory.zeta0(alpha, dim)) > 0:
        tau_end = float(theory.tau_of_t(t_end, T_s, alpha, dim))  # (1.18)
    t_outs = tuple(t_of(x, stage.output_unit, "outputs") for x in stage.outputs)
    if t_outs and t_outs[-1] > t_end * (1 + 1e-12):
        where = "the final stage's" if last else "the stage's"
        u = stage.output_unit
        x_stop = x_end if u == unit_end else (float(theory.tau_of_t(t_end, T_s, alpha, dim)) if u == "tau" else t_end)
        raise ProgrammeError(f"outputs go to {u} = {stage.outputs[-1]}, past {where} end at {u} = {x_stop}")
    return Span(t_end=t_end, t_outputs=t_outs, outputs=stage.outputs, unit=stage.output_unit, tau_end=tau_end)


def crossing_direction(T_now: float, T_cross: float, T_s: float) -> int:
    """-1 (cooling through T_cross) or +1 (heating), refused where the drive never takes T across it."""
    if T_now == T_cross:
        raise ProgrammeError(f"the stage starts at T = {T_now}, its own crossing temperature: nothing to cross")
    direction = -1 if T_cross < T_now else 1
    if (direction < 0 and T_s >= T_cross) or (direction > 0 and T_s <= T_cross):
        way = "cooling" if direction < 0 else "heating"
        raise ProgrammeError(
            f"temperature {T_cross} is never crossed while {way} towards T_s = {T_s} (the stage's drive)"
        )
    return direction


@float64
def run_stages(programme: Programme, engine: Engine) -> list[dict]:
    """Run `programme` on `engine` (constructed, not yet initialised); one record per stage run.

    A `SteadyState` start is either exact (the theory and Sonine engines) or, for an engine that samples it
    (`relaxes_into_steady_state`), a Maxwellian at T_s followed by an inserted relaxation stage of the
    state's `relax_tau` under that drive (its record has `inserted` True; t_w counts from its end).
    Ctrl-C in a stage: the engine decides (`Engine.interrupt`) whether the records so far are kept.
    """
    if not isinstance(programme, Programme):
        raise ProgrammeError("programme must be a granular_jax.programme.Programme")
    stages = list(programme.stages)
    for stage in stages:  # refused before any work is done
        if isinstance(stage.end, TemperatureCrossing) and stage.outputs:
            raise ProgrammeError("outputs are not supported in a stage that ends at a temperature crossing")
    ini = programme.initial
    inserted = 0
    if isinstance(ini, SteadyState) and engine.relaxes_into_steady_state:
        if not ini.T_s > 0:
            raise ProgrammeError("steady state needs T_s > 0")
        stages.insert(0, Stage(Drive(ini.T_s), Duration(tau=ini.relax_tau), name="relax"))
        inserted = 1
        engine.check(stages)
        engine.init(Maxwellian(T=ini.T_s))
    else:
        engine.check(stages)
        engine.init(ini)
    records = []
    for i, stage in enumerate(stages):
        last = i == len(stages) - 1
        T_s = settle_drive(stage.drive, engine)
        engine.set_drive(T_s)
        rec = engine.begin_stage(stage, T_s, inserted=i < inserted, last=last)
        rec["last"] = last  # the programme's final stage (t_w ends at its start)
        records.append(rec)
        stop = False
        try:
            end = stage.end
            if isinstance(end, Duration) and end.s is not None:
                engine.advance_collisions(stage, rec)
            elif isinstance(end, Duration):
                engine.advance(span_of(stage, T_s, engine.alpha, engine.dim, last=last), rec)
            else:
                engine.cross(end.T, crossing_direction(engine.temperature(), end.T, T_s), rec)
            if stage.action is not None:
                engine.apply(stage.action, T_s, rec)
        except KeyboardInterrupt:
            if not engine.interrupt(rec):
                raise
            stop = rec["interrupted"] = True
        finally:
            engine.end_stage(rec)
        if stop:
            break
        if "t_end" not in rec:  # the protocol: advance, cross and advance_collisions record the stage's duration
            raise RuntimeError(f"engine {engine.name!r} did not record the duration t_end of stage {stage.name!r}")
    return records


def t_w_of(records):
    """t_w: the summed durations of the windows (the stages before the programme's final one, the inserted
    relaxation not counted); per realisation where the engine's durations are (DSMC's own crossing times).
    None if the run stopped (Ctrl-C) before its final stage began."""
    if not records or not records[-1].get("last"):
        return None
    win = [r for r in records[:-1] if not r.get("inserted")]
    if any("t_end" not in r for r in win):
        return None
    total = 0.0
    for r in win:
        total = total + r["t_end"]
    return total
