"""Ensemble DSMC of the homogeneous Boltzmann-Fokker-Planck equation (1.2).

Realisations x N particles x d, one jit-compiled exact Bird step over the whole
batch, white noise applied lazily (exact) or by the paper's kicks. See
docs/dsmc.md for the schemes, the sampling phase and the estimators.
"""

from .calibration import calibrate as calibrate
from .collisions import beta1 as beta1
from .collisions import collide as collide
from .collisions import energy_loss as energy_loss
from .io import load_run as load_run
from .io import save_run as save_run
from .measure import cool as cool
from .measure import steady as steady
from .observables import a2_bias as a2_bias
from .observables import bias_corrected_a2 as bias_corrected_a2
from .observables import speed_distribution as speed_distribution
from .run import execute as execute
from .run import run_programme as run_programme
from .runner import Runner as Runner
from .split import run_split as run_split
from .state import Config as Config
from .state import Ensemble as Ensemble
