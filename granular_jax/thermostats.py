"""Which bath drives the gas between collisions (issue 14): one description that every engine reads.

- `white` (the paper's): each velocity component diffuses with variance xi^2 per unit time, (1.2).
- `drag` (ref. CVyG13 of the paper): the same white noise plus a friction force -gamma v on every
  particle, gamma = `drag` > 0 in the package's units (m = sigma = n = 1, time in the unit set by the
  temperature unit T_s(xi0) = 1). The Kovacs programme steps xi at fixed gamma; T_s(xi, gamma) is no
  longer c xi^(4/3) and a2_s depends on gamma / sqrt(T_s). With drag, alpha = 1 has a steady state (the
  Maxwellian at T = xi^2 / (2 gamma)).
- `gaussian` (end of Sec. III.A): a force +gamma_G v on every particle, gamma_G >= 0 set by the drive
  (injected power 2 gamma_G T per unit mass, T_s proportional to gamma_G^2). It rescales all velocities
  alike, so a2 evolves as in free cooling and no Kovacs hump is expected. The programme steps gamma_G as
  it steps xi for white noise.

A programme's drives stay steady temperatures T_s (programme.py): each engine maps T_s to its own drive
parameter (xi^2 at fixed gamma, or gamma_G). The units and the equations are in docs/thermostats.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .programme import ProgrammeError

__all__ = ["THERMOSTATS", "Thermostat", "WHITE", "check_thermostat"]

THERMOSTATS = ("white", "drag", "gaussian")


@dataclass(frozen=True)
class Thermostat:
    """The bath: `kind` one of THERMOSTATS; `drag` the friction rate gamma (only, and required, for "drag")."""

    kind: str = "white"
    drag: float = 0.0

    def __post_init__(self):
        if self.kind not in THERMOSTATS:
            raise ProgrammeError(f"thermostat must be one of {', '.join(THERMOSTATS)}, got {self.kind!r}")
        try:
            g = float(self.drag)
        except (TypeError, ValueError):
            raise ProgrammeError(f"drag must be a number >= 0, got {self.drag!r}") from None
        if math.isnan(g) or g < 0 or math.isinf(g):
            raise ProgrammeError(f"drag must be finite and >= 0, got {self.drag}")
        if self.kind != "drag" and g != 0:
            raise ProgrammeError(f"drag needs thermostat 'drag' (got thermostat {self.kind!r} with drag = {g})")
        if self.kind == "drag" and g == 0:
            raise ProgrammeError("thermostat 'drag' needs drag > 0 (drag = 0 is the 'white' thermostat)")
        object.__setattr__(self, "drag", g)

    @property
    def elastic_steady_state(self) -> bool:
        """Whether alpha = 1 has a steady state under this bath (only with friction)."""
        return self.kind == "drag"

    def settings(self) -> dict:
        """The keys the results echo: `thermostat` and `drag`."""
        return {"thermostat": self.kind, "drag": self.drag}


WHITE = Thermostat()


def check_thermostat(thermostat=None, drag=None) -> Thermostat:
    """A `Thermostat` from user input: None or a name (with `drag`), or a `Thermostat`; one-line errors."""
    if isinstance(thermostat, Thermostat):
        if drag is not None and float(drag) != thermostat.drag:
            raise ProgrammeError("give drag either in the Thermostat or as drag, not both")
        return thermostat
    kind = "white" if thermostat is None else thermostat
    return Thermostat(kind, 0.0 if drag is None else drag)
