"""granular-jax: the Kovacs-like memory effect of a uniformly heated granular gas.

Three engines run one driving programme (`granular_jax.programme`): the
closed-form first-Sonine theory (`theory`), the Sonine ODEs integrated with
diffrax (`sonine`), and ensemble DSMC (`granular_jax.dsmc`).
"""

# Importing the package changes no JAX configuration: the entry points that need float64 (the theory,
# the Sonine ODEs, the fits, the runs) switch x64 on for their own call only (granular_jax.precision).

from . import theory as theory
from .cores import use_all_cores as use_all_cores
from .precision import float64 as float64
from .programme import (
    Drive as Drive,
    Duration as Duration,
    GaussianKick as GaussianKick,
    MatchTemperature as MatchTemperature,
    Maxwellian as Maxwellian,
    Programme as Programme,
    ProgrammeError as ProgrammeError,
    RescaleTo as RescaleTo,
    SavedState as SavedState,
    SonineState as SonineState,
    Stage as Stage,
    SteadyState as SteadyState,
    TemperatureCrossing as TemperatureCrossing,
    kovacs_programme as kovacs_programme,
)
from .result import KovacsResult as KovacsResult

__version__ = "0.1.0"
