"""What came out of a DSMC measurement that is not a programme: one immutable type per kind.

`SteadyResult` (`dsmc.steady`), `CoolingResult` (`dsmc.cool`), `Calibration` (`dsmc.calibrate`) and
`BenchResult` (`dsmc.bench.bench`). Each is a frozen dataclass whose fields are the keys of its JSON form, in
that order; `to_json()` is that form (through `result.to_json_value`: NaN and +-inf become null). Attribute
access (`res.a2`) is the preferred form; each is also a read-only mapping of its keys (`res["a2"]`, `dict(res)`,
`res.get(k)`), so code written for the dicts they replace keeps working, and it compares equal to a dict of
the same keys and values.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields

from .result import to_json_value

__all__ = ["SteadyResult", "CoolingResult", "Calibration", "BenchResult"]


class _Measurement(Mapping):
    """Read-only mapping of the dataclass fields (a subclass's fields are its keys), and their JSON form."""

    __slots__ = ()

    @classmethod
    def _keys(cls) -> tuple[str, ...]:
        return tuple(f.name for f in fields(cls))

    def __getitem__(self, key):
        if isinstance(key, str) and key in self._keys():
            return getattr(self, key)
        raise KeyError(key)

    def __iter__(self):
        return iter(self._keys())

    def __len__(self):
        return len(self._keys())

    def to_json(self) -> dict:
        """The JSON object of every command (standard JSON: NaN, +-inf and undefined values are null)."""
        return to_json_value({k: getattr(self, k) for k in self._keys()})


# eq=False: the mapping's equality (equal to a dict of the same items), as the dicts these replace had.


@dataclass(frozen=True, eq=False)
class SteadyResult(_Measurement):
    """The heated steady state at xi = 1 (`dsmc.steady`); attribute access is the preferred form.

    Means over the realisations of per-realisation time averages over the sampling window (outputs every
    0.25 tau); `*_err` are standard errors across the (independent) realisations.

    - `a2`, `a2_err`: excess kurtosis (1.5), the per-realisation estimator (its O(1/N) bias included).
    - `a3`, `a3_err`: third Sonine coefficient, <c^6>/<c^6>_M = 1 + 3 a2 - a3 (`dsmc.observables`, a3-def), the
      per-realisation estimator (its bias, Eq. a3-bias, included).
    - `T`, `T_err`: temperature in units of the first-Sonine T_s of (1.11) at xi = 1; `T_estimator`:
      "controlled" (the time average with the window's zero-mean noises as control variates,
      `dsmc.energy_balance`: 6-13x smaller variance with white noise, where the heating's is known) or
      "time_average" (`control_variates=False`).
    - `a2_bias_corrected`: `a2` with the estimator's O(1/N) bias removed, to compare with (1.10).
    - `a3_bias_corrected`: `a3` with the estimated bias (a3-bias) removed (a4 taken as 0).
    - `a2_theory`: first-Sonine a2_s, Eq. (1.10).
    - `c`, `c_err`: the measured T_s = c xi^(4/3), i.e. T_s at xi = 1 (physical temperature units).
    - `alpha`, `dim`, `particles`, `realisations`, `seed`, `dtype`, `scheme`: the run's settings.
    - `tau`: sampled length in the rescaled time (1.18) (what was sampled when interrupted);
      `relax_tau`: relaxation before sampling, in tau.
    - `kick_every`: N_c, accepted collisions between noise kicks, under `scheme="kicks"` (None otherwise).
    - `candidates`: candidate collisions over all realisations (relaxation included, idle slots not).
    - `majorant_violations`: candidates whose |g| exceeded the majorant g_max (detected and corrected).
    - `interrupted`: Ctrl-C during sampling: the outputs taken until then.
    - `wall_s`: wall-clock seconds of the measurement.
    - `thermostat`, `drag` (issue 14, docs/thermostats.md): the bath. Under "gaussian" the drive is gamma_G = 1,
      `c` is T_s = c gamma_G^2 and `T` is in units of the first-Sonine T_s at gamma_G = 1; under "drag" the
      drive is the first-Sonine drive of `T_s_theory` (the `temperature` asked for), `T` is in its units and
      `c` is the physical T_s; `a2_theory` is always the bath's first-Sonine a2_s.
    """

    a2: float
    a2_err: float
    a3: float
    a3_err: float
    T: float
    T_err: float
    a2_bias_corrected: float
    a3_bias_corrected: float
    a2_theory: float
    c: float
    c_err: float
    alpha: float
    dim: int
    particles: int
    realisations: int
    seed: int
    dtype: str
    scheme: str
    tau: float
    relax_tau: float
    kick_every: int | None
    candidates: int
    majorant_violations: int
    interrupted: bool
    wall_s: float
    thermostat: str = "white"
    drag: float = 0.0
    T_s_theory: float | None = None
    T_estimator: str = "time_average"


@dataclass(frozen=True, eq=False)
class CoolingResult(_Measurement):
    """Free cooling (xi = 0) from a Maxwellian at T = 1 into the homogeneous cooling state (`dsmc.cool`);
    attribute access is the preferred form.

    s = 2 x accepted collisions / N (collisions per particle); rates are per unit s. Means over the
    realisations; `*_err` are standard errors across them.

    - `a2`, `a2_err`: excess kurtosis (1.5) in the HCS, the per-realisation estimator, time-averaged.
    - `a3`, `a3_err`: third Sonine coefficient in the HCS (as in `SteadyResult`), time-averaged.
    - `cooling_rate`, `cooling_rate_err`: -d ln T / ds (Haff's law), least squares of ln T_r on s_r.
    - `cooling_rate_collisions`, `..._err`: (1 - alpha^2) <(g.sigma)^2> / (4 d T) over the accepted collisions.
    - `cooling_rate_sonine`: first-Sonine form (1 - alpha^2)/d (1 + 3 a2/16)/(1 - a2/16) at the bias-corrected a2;
      `cooling_rate_sonine_finite_N`: the same times N/(N - 1) (pairs about the centre of mass).
    - `a2_bias_corrected`: `a2` with the estimator's O(1/N) bias removed; `a2_hcs_theory`: Eq. (eq:a2hcs).
    - `a3_bias_corrected`: `a3` with the estimated bias (a3-bias) removed (a4 taken as 0).
    - `energy_balance`: largest relative mismatch between an output interval's drop of T and the counted
      collisional loss (a bookkeeping check: rounding level).
    - `alpha`, `dim`, `particles`, `realisations`, `seed`, `dtype`: the run's settings.
    - `s_relax`, `s_measure`: relaxation and measured lengths in s (`s_measure` shortened when interrupted).
    - `candidates`, `majorant_violations`, `interrupted`, `wall_s`: as in `SteadyResult`.
    """

    a2: float
    a2_err: float
    a3: float
    a3_err: float
    cooling_rate: float
    cooling_rate_err: float
    cooling_rate_collisions: float
    cooling_rate_collisions_err: float
    cooling_rate_sonine: float
    cooling_rate_sonine_finite_N: float
    a2_bias_corrected: float
    a3_bias_corrected: float
    a2_hcs_theory: float
    energy_balance: float
    alpha: float
    dim: int
    particles: int
    realisations: int
    seed: int
    dtype: str
    s_relax: float
    s_measure: float
    candidates: int
    majorant_violations: int
    interrupted: bool
    wall_s: float


@dataclass(frozen=True, eq=False)
class Calibration(_Measurement):
    """The engine's own T_s(xi) = c xi^(4/3) and a2_s for one set of settings (`dsmc.calibrate`); attribute
    access is the preferred form.

    Time averages over the sampling window per realisation at xi = 1, then means over realisations;
    `*_err` are standard errors across them.

    - `c`, `c_err`: T_s at xi = 1 (physical temperature units); the engine maps a drive's T_s to xi with it.
    - `a2_steady`, `a2_steady_err`: steady excess kurtosis (1.5), the per-realisation estimator at this N
      (its O(1/N) bias included).
    - `settings`: what it was measured with and is cached under (alpha, dim, particles, scheme, dtype,
      seed, version, realisations, tau, relax_tau, dtau, and kick_every where set).

    Wherever a calibration is accepted (`calibration=`), a plain dict with at least the four numbers serves too.
    """

    c: float
    c_err: float
    a2_steady: float
    a2_steady_err: float
    settings: dict

    @classmethod
    def from_mapping(cls, m: Mapping) -> Calibration:
        """From its JSON form (the disk cache, a saved run's header); `settings` copied, absent ones None.
        ValueError if one of the four numbers is missing (a damaged cache entry is then measured again)."""
        for k in ("c", "c_err", "a2_steady", "a2_steady_err"):
            if k not in m:
                raise ValueError(f"calibration must give {k}")
        s = m.get("settings")
        return cls(
            c=m["c"],
            c_err=m["c_err"],
            a2_steady=m["a2_steady"],
            a2_steady_err=m["a2_steady_err"],
            settings=None if s is None else dict(s),
        )


@dataclass(frozen=True, eq=False)
class BenchResult(_Measurement):
    """Throughput of the engine in the heated steady state after compilation (`dsmc.bench.bench`); attribute
    access is the preferred form. Times are wall-clock seconds unless named CPU; rates per wall second.

    - `candidates_per_s`, `collisions_per_s`: candidates and accepted collisions per second of the timed part.
    - `seconds`: timed wall (outputs every `dtau` included); `sync_seconds`: its synchronisations (flush,
      centring, moments, renormalisation); `sync_share`: their fraction (None when `seconds` is 0).
    - `compile_seconds`: tracing and compiling the loop and the sync (near 0 when already cached).
    - `peak_memory_bytes`, `peak_memory_kind`: the device's peak bytes in use, or the process's peak RSS on
      CPU (what `peak_memory_kind` says; None where unavailable); `state_bytes`: the ensemble's own arrays.
    - `cpu_seconds`: process CPU time of the timed part; `candidates_per_cpu_s`, `collisions_per_cpu_s`.
    - `candidates`, `collisions`: counted by the engine over the timed part (idle realisations not counted);
      `acceptance`: their ratio; `collisions_per_particle`: 2 x collisions / (N x realisations).
    - `setup_seconds`: building the runner and the initial state.
    - `a2`, `a2_err`: excess kurtosis (1.5), the per-realisation estimator time-averaged over the timed outputs,
      error across realisations (None for one realisation).
    - `T_over_Ts_theory`, `T_err`: mean temperature over T_s of (1.11), and its error.
    - `majorant_violations`: candidates whose |g| exceeded the majorant (detected and corrected).
    - `alpha`, `dim`, `particles`, `realisations`, `dtype`, `seed`, `scheme`: the run's settings.
    - `timed_collisions_per_particle`, `relax_collisions_per_particle`: requested timed and warm-up lengths;
      `dtau`: output interval in tau (1.18); `outputs`: timed outputs.
    - `devices`, `group_size`, `groups_per_device`, `candidates_per_step` (K), `backend`: how it ran;
      `processes`: worker processes (1: this process; `dsmc.processes`), whose CPU time `cpu_seconds` sums.
    """

    candidates_per_s: float
    collisions_per_s: float
    seconds: float
    sync_seconds: float
    sync_share: float | None
    compile_seconds: float
    peak_memory_bytes: int | None
    peak_memory_kind: str
    state_bytes: int
    cpu_seconds: float
    candidates_per_cpu_s: float | None
    collisions_per_cpu_s: float | None
    candidates: int
    collisions: int
    acceptance: float | None
    collisions_per_particle: float
    setup_seconds: float
    a2: float
    a2_err: float | None
    T_over_Ts_theory: float
    T_err: float | None
    majorant_violations: int
    alpha: float
    dim: int
    particles: int
    realisations: int
    dtype: str
    seed: int
    scheme: str
    timed_collisions_per_particle: float
    relax_collisions_per_particle: float
    dtau: float
    outputs: int
    devices: list
    group_size: int
    groups_per_device: int
    candidates_per_step: int
    backend: str
    processes: int = 1
