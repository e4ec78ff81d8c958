"""The engine protocol: what an engine implements so that the one interpreter can run a programme on it.

`granular_jax.interpreter.run_stages` walks a `Programme`'s stages and, for each, settles its drive once,
converts its times between tau (1.18) and t through `theory`, checks its end condition and calls the
engine. An engine holds one state (a single (T, a2) for the theory and Sonine engines, an ensemble for
DSMC) and knows only how to evolve it under a constant drive; it maps a drive's steady temperature T_s to
its own xi (the closed form (1.11), or DSMC's calibrated c xi^(4/3)).

A new engine (or a new thermostat as an engine option) is one subclass of `Engine`: tests/test_interpreter.py
has a toy one. Records are dicts, one per stage, made by `begin_stage`: they hold at least `name`, `T_s` and
`inserted` (a stage the interpreter added, e.g. DSMC's relaxation into a `SteadyState`); the interpreter adds
`last` (the programme's final stage) and, after a Ctrl-C the engine kept, `interrupted`. A stage with outputs
records `t` (output times from the stage's start), `T` and `a2` there. `advance`, `cross` and
`advance_collisions` must set `t_end`, the stage's duration (per realisation for DSMC): t_w is summed from it,
and the interpreter stops with an error naming the engine where it is missing. Engines add their own keys.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass

from .programme import ProgrammeError

__all__ = ["Engine", "Span"]


@dataclass(frozen=True)
class Span:
    """The times of a stage that ends after a `Duration` in t or tau, as the interpreter hands them over.

    `t_end` and `t_outputs` are physical times from the stage's start; `outputs` and `unit` are the
    outputs as the programme gave them ("t" or "tau"), so an engine that works in tau uses them without a
    round trip; `tau_end` is the duration in tau of the stage's drive (None when T_s = 0 or the duration
    was given in t).
    """

    t_end: float
    t_outputs: tuple[float, ...]
    outputs: tuple[float, ...]
    unit: str
    tau_end: float | None


class Engine(abc.ABC):
    """One engine's state and its evolution under a constant drive. Subclasses set `name`, `alpha`, `dim`.

    `relaxes_into_steady_state`: True for an engine that samples a `SteadyState` (DSMC): the interpreter
    then starts it from a Maxwellian at T_s and inserts a relaxation stage of the state's `relax_tau`;
    False (default) for an engine that starts in the steady state exactly.
    """

    name: str = "engine"
    alpha: float
    dim: int
    relaxes_into_steady_state: bool = False

    def check(self, stages) -> None:
        """Refuse, before any work is done, stages this engine cannot run (default: none refused)."""
        return None

    @abc.abstractmethod
    def init(self, initial) -> None:
        """Set the state from a programme's initial state (Maxwellian, SonineState, SteadyState, SavedState)."""

    @abc.abstractmethod
    def temperature(self) -> float:
        """T now (DSMC: the ensemble mean), read by `MatchTemperature(None)` and by crossings."""

    @abc.abstractmethod
    def set_drive(self, T_s: float) -> None:
        """Drive with the xi whose steady temperature is T_s (0: xi = 0, free cooling, no thermostat work)."""

    @abc.abstractmethod
    def begin_stage(self, stage, T_s: float, *, inserted: bool, last: bool) -> dict:
        """Start a stage under the drive just set; return its record."""

    @abc.abstractmethod
    def advance(self, span: Span, record: dict) -> None:
        """Evolve for `span.t_end`, recording the state at the span's outputs; set `record["t_end"]`."""

    def advance_collisions(self, stage, record: dict) -> None:
        """A stage that ends after `Duration(s=...)` (collisions per particle): event-driven engines only."""
        raise ProgrammeError(
            f"a duration in collisions per particle (s) is supported by the dsmc engine only, not {self.name}"
        )

    @abc.abstractmethod
    def cross(self, T_cross: float, direction: int, record: dict) -> None:
        """Evolve until T crosses `T_cross` (direction -1: from above, +1: from below); set `record["t_end"]`."""

    @abc.abstractmethod
    def apply(self, action, T_s: float, record: dict) -> None:
        """Apply a stage's end action (`RescaleTo`, `GaussianKick`) to the state."""

    def end_stage(self, record: dict) -> None:
        """Close the stage's record (default: nothing to do)."""
        return None

    def interrupt(self, record: dict) -> bool:
        """Ctrl-C during a stage: True keeps what was done and stops the programme (DSMC), False re-raises."""
        return False
