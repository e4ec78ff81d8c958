"""granular-jax: the Kovacs-like memory effect of a uniformly heated granular gas.

Three engines run one driving programme (`granular_jax.programme`): the
closed-form first-Sonine theory (`theory`), the Sonine ODEs integrated with
diffrax (`sonine`), and ensemble DSMC (`granular_jax.dsmc`).
"""

# Importing the package changes no JAX configuration: the entry points that need float64 (the theory,
# the Sonine ODEs, the fits, the runs) switch x64 on for their own call only (granular_jax.precision).

from . import theory as theory
from .compile_cache import use_compile_cache as use_compile_cache
from .cores import use_all_cores as use_all_cores
from .precision import float64 as float64
from .programme import Drive as Drive
from .programme import Duration as Duration
from .programme import GaussianKick as GaussianKick
from .programme import MatchTemperature as MatchTemperature
from .programme import Maxwellian as Maxwellian
from .programme import Programme as Programme
from .programme import ProgrammeError as ProgrammeError
from .programme import RescaleTo as RescaleTo
from .programme import SavedState as SavedState
from .programme import SonineState as SonineState
from .programme import Stage as Stage
from .programme import SteadyState as SteadyState
from .programme import TemperatureCrossing as TemperatureCrossing
from .programme import kovacs_programme as kovacs_programme
from .result import KovacsResult as KovacsResult

__version__ = "0.1.0"
