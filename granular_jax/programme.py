"""The driving programme xi(t): one host-side description that every engine runs.

A `Programme` is an initial state and a tuple of `Stage`s. Each stage has a
drive, an end condition and an optional action at its end. Drives are given
by the steady temperature they sustain, T_s(xi) of (1.11), not by xi itself:
each engine maps T_s to xi with its *own* T_s(xi) (the closed form (1.11) for
the theory and Sonine engines, the calibrated c xi^(4/3) for DSMC), so one
programme means the same protocol in every engine. T_s = 0 is free cooling
(xi = 0, and no thermostat work is done).

Times may be given in physical units (`t`) or in the rescaled time (1.18) of
the stage's own drive (`tau`, tau = zeta_0 sqrt(T_s) t / 2), which needs
T_s > 0.

The Kovacs builders `kovacs_programme` (cooling R < 1, heating R > 1) express
the paper's Sec. III protocol in these terms, with T_s(xi0) = 1 setting the
temperature unit.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from .result import to_json_value

__all__ = [
    "Drive",
    "MatchTemperature",
    "Duration",
    "TemperatureCrossing",
    "RescaleTo",
    "GaussianKick",
    "Stage",
    "SteadyState",
    "Maxwellian",
    "SonineState",
    "SavedState",
    "Programme",
    "kovacs_programme",
    "default_temperature_ratio",
    "default_temperature_change",
    "ProgrammeError",
    "check_alpha",
    "check_dim",
    "SUPPORTED_DIMS",
]


class ProgrammeError(ValueError):
    """A programme that cannot be run; the message names the argument and the allowed range."""


SUPPORTED_DIMS = (2, 3)


def check_alpha(alpha) -> float:
    """The restitution coefficient as a float in [0, 1], or a one-line error naming it."""
    try:
        a = float(alpha)
    except (TypeError, ValueError):
        raise ProgrammeError(f"alpha must be a number in [0, 1], got {alpha!r}") from None
    if math.isnan(a) or not 0.0 <= a <= 1.0:
        raise ProgrammeError(f"alpha must be in [0, 1], got {alpha}")
    return a


def check_dim(dim) -> int:
    if dim not in SUPPORTED_DIMS:
        raise ProgrammeError(f"dim must be one of {SUPPORTED_DIMS}, got {dim}")
    return int(dim)


def _finite_nonneg(name, x, allow_inf=False):
    try:
        x = float(x)
    except (TypeError, ValueError):
        raise ProgrammeError(f"{name} must be a number, got {x!r}") from None
    if math.isnan(x) or x < 0 or (math.isinf(x) and not allow_inf):
        rng = "[0, inf]" if allow_inf else "[0, inf)"
        raise ProgrammeError(f"{name} must be in {rng}, got {x}")
    return x


# --- drives -----------------------------------------------------------------


@dataclass(frozen=True)
class Drive:
    """A constant drive, given by the steady temperature T_s(xi) it sustains (0: xi = 0)."""

    T_s: float

    def __post_init__(self):
        object.__setattr__(self, "T_s", _finite_nonneg("drive T_s", self.T_s))


@dataclass(frozen=True)
class MatchTemperature:
    """The Kovacs rule: xi chosen so that T_s(xi) equals the temperature at the stage's start.

    With `target` set, T_s(xi) = target (known beforehand: the F window of the
    Kovacs programme, where every realisation is rescaled to exactly that T).
    With `target=None` the engine reads the state: for DSMC that is the
    ensemble-mean T, so such a programme reads the ensemble (the paper's
    tau_w procedure) and a realisation's trajectory then depends on the others.
    """

    target: float | None = None

    def __post_init__(self):
        if self.target is not None:
            object.__setattr__(self, "target", _finite_nonneg("MatchTemperature target", self.target))

    @property
    def reads_ensemble(self) -> bool:
        return self.target is None


# --- end conditions ---------------------------------------------------------


@dataclass(frozen=True)
class Duration:
    """End after a fixed time: physical `t`, rescaled `tau` of the stage's drive (1.18), or (DSMC only)
    `s` collisions per particle, s = 2 x accepted collisions / N (each realisation at its own time)."""

    t: float | None = None
    tau: float | None = None
    s: float | None = None

    def __post_init__(self):
        given = [k for k in ("t", "tau", "s") if getattr(self, k) is not None]
        if len(given) != 1:
            raise ProgrammeError("Duration takes exactly one of t, tau or s")
        k = given[0]
        object.__setattr__(self, k, _finite_nonneg(f"duration {k}", getattr(self, k)))


@dataclass(frozen=True)
class TemperatureCrossing:
    """End when T first crosses `T` (from above while cooling, from below while heating).

    For DSMC each realisation ends its stage at its own crossing.
    """

    T: float

    def __post_init__(self):
        object.__setattr__(self, "T", _finite_nonneg("crossing temperature", self.T))
        if self.T == 0:
            raise ProgrammeError("crossing temperature must be > 0")


# --- actions at a stage's end -----------------------------------------------


@dataclass(frozen=True)
class RescaleTo:
    """Rescale velocities so that T is exactly `T` (a2 is unchanged by a rescaling)."""

    T: float

    def __post_init__(self):
        object.__setattr__(self, "T", _finite_nonneg("rescale temperature", self.T))


@dataclass(frozen=True)
class GaussianKick:
    """Instantaneous Gaussian heating to temperature `T`: the R = infinity window.

    Each velocity component receives N(0, T - T_before). The kinetic equation
    keeps the fourth cumulant, so a2 T^2 is unchanged (A2 -> A2 / F^2).
    """

    T: float

    def __post_init__(self):
        object.__setattr__(self, "T", _finite_nonneg("kick temperature", self.T))


@dataclass(frozen=True)
class Stage:
    """One stage: a drive, an end condition, an optional action, optional outputs.

    `outputs` are times (in the unit of `output_unit`: "tau" of this stage's drive, "t",
    or "s", collisions per particle, DSMC only) counted from the stage's start, at which engines
    record the state. Outputs in s go with a stage that ends after `Duration(s=...)`, and vice versa.
    """

    drive: Drive | MatchTemperature
    end: Duration | TemperatureCrossing
    action: RescaleTo | GaussianKick | None = None
    outputs: tuple[float, ...] = ()
    output_unit: str = "tau"
    name: str = ""

    def __post_init__(self):
        out = tuple(float(x) for x in np.atleast_1d(np.asarray(self.outputs, dtype=float))) if len(self.outputs) else ()
        if any(math.isnan(x) or x < 0 for x in out):
            raise ProgrammeError("outputs must be non-negative times")
        if any(b <= a for a, b in zip(out, out[1:])):
            raise ProgrammeError("outputs must be strictly increasing")
        if self.output_unit not in ("tau", "t", "s"):
            raise ProgrammeError(f"output_unit must be 'tau', 't' or 's', got {self.output_unit!r}")
        by_count = isinstance(self.end, Duration) and self.end.s is not None
        if by_count != (self.output_unit == "s") and (out or by_count):
            raise ProgrammeError(
                "outputs in s (collisions per particle) need a stage that ends after Duration(s=...), "
                "and such a stage needs its outputs in s"
            )
        if by_count and out and out[-1] > self.end.s * (1 + 1e-12):
            raise ProgrammeError(f"outputs go to s = {out[-1]}, past the stage's end at s = {self.end.s}")
        object.__setattr__(self, "outputs", out)


# --- initial states ---------------------------------------------------------


@dataclass(frozen=True)
class SteadyState:
    """The heated steady state at the drive with steady temperature `T_s`.

    Engines that sample it (DSMC) relax for `relax_tau` in the rescaled time (1.18) first.
    """

    T_s: float = 1.0
    relax_tau: float = 5.0


@dataclass(frozen=True)
class Maxwellian:
    T: float = 1.0


@dataclass(frozen=True)
class SonineState:
    """A state with given T and a2 (first-Sonine form where non-negative)."""

    T: float = 1.0
    a2: float = 0.0


@dataclass(frozen=True)
class SavedState:
    path: str


@dataclass(frozen=True)
class Programme:
    """An initial state and the stages that follow it. `meta` records how it was built."""

    initial: SteadyState | Maxwellian | SonineState | SavedState
    stages: tuple[Stage, ...]
    meta: dict = field(default_factory=dict, compare=False)

    def __post_init__(self):
        if not self.stages:
            raise ProgrammeError("a programme needs at least one stage")
        object.__setattr__(self, "stages", tuple(self.stages))

    @property
    def reads_ensemble(self) -> bool:
        return any(isinstance(s.drive, MatchTemperature) and s.drive.reads_ensemble for s in self.stages)

    def to_dict(self) -> dict:
        """A JSON-ready description (for saved runs and provenance)."""

        def enc(obj):
            if dataclasses.is_dataclass(obj):
                d = {k: enc(v) for k, v in dataclasses.asdict(obj).items()}
                return {"type": type(obj).__name__, **d}
            if isinstance(obj, (list, tuple)):
                return [enc(x) for x in obj]
            if isinstance(obj, float) and not math.isfinite(obj):
                return None
            return obj

        return {
            "initial": enc(self.initial),
            "stages": [
                {
                    "name": s.name,
                    "drive": enc(s.drive),
                    "end": enc(s.end),
                    "action": enc(s.action) if s.action is not None else None,
                    "outputs": list(s.outputs),
                    "output_unit": s.output_unit,
                }
                for s in self.stages
            ],
            "meta": to_json_value(self.meta),
        }


def default_output_grid(tau_max: float, n: int = 201) -> tuple[float, ...]:
    """Output times after t_w: uniform in tau from 0 to tau_max."""
    return tuple(np.linspace(0.0, tau_max, n).tolist())


def kovacs_programme(
    protocol: str,
    temperature_ratio: float,
    *,
    tau_w: float | None = None,
    temperature_change: float | None = None,
    tau_max: float = 5.0,
    outputs: tuple[float, ...] | None = None,
    n_outputs: int = 201,
    relax_tau: float = 5.0,
    s_max: float | None = None,
) -> Programme:
    """The Kovacs programme of Sec. III, cooling or heating.

    **Arguments:**

    - `protocol`: "cooling" (needs 0 <= R < 1) or "heating" (needs R > 1, inf allowed).
    - `temperature_ratio`: R = T_s(xi1) / T_s(xi0).
    - `tau_w`: the window's length in the rescaled time (1.18) of its drive xi1
      (Figs. 6-8); only for 0 < R < inf. The final drive then matches the
      temperature reached (for DSMC the ensemble mean: this reads the ensemble).
    - `temperature_change`: F = T(t_w) / T_s(xi0), strictly between R and 1.
      The window ends when T crosses F (each DSMC realisation at its own
      crossing, then rescaled to exactly F); the final drive has T_s = F.
      For R = inf the window is one Gaussian kick from 1 to F.
    - `tau_max`, `outputs`: the output grid after t_w, in the final drive's tau.
    - `s_max` (DSMC only): the output grid after t_w in collisions per particle instead, s from 0 to
      `s_max` (`n_outputs` points, or `outputs` in s); the final stage then ends at s = s_max.

    T_s(xi0) = 1 sets the temperature unit.
    """
    if protocol not in ("cooling", "heating"):
        raise ProgrammeError(f"protocol must be 'cooling' or 'heating', got {protocol!r}")
    R = _finite_nonneg("temperature-ratio", temperature_ratio, allow_inf=True)
    if R != 0 and not math.isinf(R) and not (1e-100 <= R <= 1e100):
        raise ProgrammeError(
            f"temperature-ratio must be 0, inf or within [1e-100, 1e100], got {R} (use 0 or inf for the limits)"
        )
    if protocol == "cooling" and not R < 1:
        raise ProgrammeError(f"temperature-ratio must be in [0, 1) for the cooling protocol, got {R}")
    if protocol == "heating" and not R > 1:
        raise ProgrammeError(f"temperature-ratio must be in (1, inf] for the heating protocol, got {R}")
    if (tau_w is None) == (temperature_change is None):
        raise ProgrammeError("give exactly one of tau-w or temperature-change")
    tau_max = float(tau_max)
    if not (0 < tau_max < math.inf):
        raise ProgrammeError(f"tau-max must be in (0, inf), got {tau_max}")
    if s_max is not None:
        s_max = _finite_nonneg("s-max", s_max)
        if s_max == 0:
            raise ProgrammeError("s-max must be > 0")
    if outputs is None:
        outputs = default_output_grid(tau_max if s_max is None else s_max, n_outputs)

    initial = SteadyState(T_s=1.0, relax_tau=relax_tau)
    meta = {"protocol": protocol, "temperature_ratio": R, "tau_max": tau_max}
    if s_max is not None:
        meta["s_max"] = s_max

    if tau_w is not None:
        tau_w = _finite_nonneg("tau-w", tau_w)
        if R == 0 or math.isinf(R):
            raise ProgrammeError(
                "tau-w needs 0 < temperature-ratio < inf (its scale is the window's drive); "
                "use temperature-change for R = 0 or R = inf"
            )
        meta["tau_w"] = tau_w
        window = Stage(Drive(T_s=R), Duration(tau=tau_w), name="window")
        final = _final_stage(MatchTemperature(None), tau_max, s_max, outputs)
        return Programme(initial, (window, final), meta)

    F = _finite_nonneg("temperature-change", temperature_change, allow_inf=False)
    lo, hi = sorted((R, 1.0))
    if not (lo < F < hi):
        names = "R and 1" if R < 1 else "1 and R"
        raise ProgrammeError(f"temperature-change must be strictly between {lo} and {hi} ({names}), got {F}")
    meta["temperature_change"] = F
    if math.isinf(R):
        window = Stage(Drive(T_s=1.0), Duration(t=0.0), action=GaussianKick(T=F), name="window")
    else:
        window = Stage(Drive(T_s=R), TemperatureCrossing(T=F), action=RescaleTo(T=F), name="window")
    final = _final_stage(MatchTemperature(target=F), tau_max, s_max, outputs)
    return Programme(initial, (window, final), meta)


def default_temperature_ratio(protocol: str) -> float:
    """R = T_s(xi1) / T_s(xi0) of a Kovacs programme when none is given: the protocol's limit,
    0 (the window cools freely) for "cooling" and inf (the window is one Gaussian kick) for "heating"."""
    if protocol not in ("cooling", "heating"):
        raise ProgrammeError(f"protocol must be 'cooling' or 'heating', got {protocol!r}")
    return 0.0 if protocol == "cooling" else math.inf


def default_temperature_change(protocol: str, temperature_ratio: float | None = None) -> float | None:
    """F = T(t_w) / T_s(xi0) of a Kovacs window when neither F nor tau_w is given.

    0.01 at R = 0 (free cooling down to 1% of the initial temperature), 2 at R = inf (a kick doubling it),
    sqrt(R) otherwise (half way between the two drives' temperatures on a log scale), so the default
    never contradicts the R given. `temperature_ratio=None` takes the protocol's default R
    (`default_temperature_ratio`). None for an R that is no temperature ratio (negative, NaN): then
    `kovacs_programme` names the bad R.
    """
    R_default = default_temperature_ratio(protocol)  # also checks the protocol
    R = R_default if temperature_ratio is None else temperature_ratio
    if R == 0:
        return 0.01
    if math.isinf(R) and R > 0:
        return 2.0
    if R > 0:
        return math.sqrt(R)
    return None


def _final_stage(drive, tau_max, s_max, outputs):
    if s_max is None:
        return Stage(drive, Duration(tau=tau_max), outputs=outputs, name="final")
    return Stage(drive, Duration(s=s_max), outputs=outputs, output_unit="s", name="final")
