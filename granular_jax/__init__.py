"""granular-jax: the Kovacs-like memory effect of a uniformly heated granular gas.

Three engines run one driving programme (`granular_jax.programme`): the
closed-form first-Sonine theory (`theory`), the Sonine ODEs integrated with
diffrax (`sonine`), and ensemble DSMC (`granular_jax.dsmc`).
"""

import jax as _jax

# The humps are 1e-3 to 1e-4 of T and the long-time tails reach 1e-7: the Sonine
# engine and float64 DSMC need double precision, so it is switched on here.
# Arrays keep the dtype they are created with (DSMC defaults to float32).
_jax.config.update("jax_enable_x64", True)

from . import theory as theory  # noqa: E402
from .cores import use_all_cores as use_all_cores  # noqa: E402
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
