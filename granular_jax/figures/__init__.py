"""The figures of the first-Sonine theory (paper Secs. II-V), from the package's own numbers.

Every figure has a `*_data` function that computes the numbers behind it with
the package (`theory`, `kovacs`, `sonine`, `programme`, `phase_diagram`) and
returns a dict of numpy arrays and floats, and a figure function that draws that
dict (computing it first when `data` is None) and returns a
`matplotlib.figure.Figure`. Nothing here is typed in from the paper: the curves,
the optimal waiting times, the phase diagram's signs and Table II's entries are
all computed.

Figures are built with `matplotlib.figure.Figure` directly (no pyplot state, no
GUI backend needed); save them with `fig.savefig(path)`.

| function | paper | module |
|---|---|---|
| `fig_protocol` | Fig. 1 (fig:protocol), drawn from `kovacs_programme`s run in physical time | `protocol` |
| `fig_a2_ratio` | Fig. 2 (fig:a2ratio) with its insets a2_s and B ((1.15) and (eq:B)) | `a2_ratio` |
| `fig_kovacs_humps` | the theory analogue of Figs. 3 and 5: (2.13) beside the Sonine ODE | `humps` |
| `fig_waiting_cooling` | Fig. 6 (fig:waiting_cool_alpha0.3) | `waiting` |
| `fig_waiting_heating` | Fig. 7 (fig:waiting_heat_alpha0.3) | `waiting` |
| `fig_waiting_alphas` | Fig. 8 (fig:waiting_cool_alpha_all) | `waiting` |
| `fig_optimal_waiting_time` | tau_w* and t_w* vs R: t_w* diverges as R -> 0 (Sec. IV.B) | `waiting` |
| `fig_phase_diagram` | Fig. 9 (phase_diag), signs from `granular_jax.phase_diagram` | `phase` |
| `fig_reference_state` | Fig. 10 (fig:reference) with the ratio (2.21) | `reference` |
| `table2_rows`, `table2_markdown` | Table II (table:summary) | `table2` |
"""

from ..phase_diagram import hump_sign_grid
from .a2_ratio import a2_ratio_data, fig_a2_ratio
from .humps import fig_kovacs_humps, kovacs_humps_data
from .phase import fig_phase_diagram, phase_diagram_data
from .protocol import fig_protocol, programme_trajectory, protocol_data
from .reference import fig_reference_state, reference_state_data
from .table2 import table2_markdown, table2_rows
from .waiting import (
    fig_optimal_waiting_time,
    fig_waiting_alphas,
    fig_waiting_cooling,
    fig_waiting_heating,
    optimal_waiting_time_data,
    waiting_alphas_data,
    waiting_data,
)

__all__ = [
    "programme_trajectory",
    "protocol_data",
    "fig_protocol",
    "a2_ratio_data",
    "fig_a2_ratio",
    "kovacs_humps_data",
    "fig_kovacs_humps",
    "waiting_data",
    "fig_waiting_cooling",
    "fig_waiting_heating",
    "waiting_alphas_data",
    "fig_waiting_alphas",
    "optimal_waiting_time_data",
    "fig_optimal_waiting_time",
    "hump_sign_grid",
    "phase_diagram_data",
    "fig_phase_diagram",
    "reference_state_data",
    "fig_reference_state",
    "table2_rows",
    "table2_markdown",
]
