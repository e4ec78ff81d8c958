"""Host-side bookkeeping around the jitted loop: clocks, scales, drives, outputs.

`Runner` holds one ensemble and advances it stage by stage. Physical times are
counted per realisation from the start of the current stage (float64 on the
host); inside the loop the clock is internal and restarts at every
synchronisation. A synchronisation happens only at programme-defined points
(outputs, stage ends, crossings), never at a chunk boundary: a chunk is a pure
pause, so the chunk size never changes a trajectory.
"""

from __future__ import annotations

import math
import sys

import jax
import jax.numpy as jnp
import numpy as np

from ..cores import default_devices
from ..precision import float64
from ..thermostats import check_thermostat
from . import engine, rng
from .collisions import beta1
from .engine import EngineGuardError as EngineGuardError  # re-exported: raised by Runner calls
from .initial import generator, maxwellian, sonine_or_gamma
from .observables import a3_of_moments
from .state import Config, new_ensemble
from .thermostat import kick_every as paper_kick_every
from .validate import check_settings

__all__ = ["Runner"]

_GAUSSIAN_PIECE = 5.0  # gamma_G t per piece of a long interval under the Gaussian thermostat (run_until)
_G_MAX0 = engine.G_MAX0  # initial majorant in units of sqrt(T), as at every synchronisation: violations are then
# rare (they are corrected, but each corrected candidate is tested against a majorant chosen after seeing it)


class Runner:
    """An ensemble of `realisations` systems of `particles` particles, stepped on the host's command."""

    @float64
    def __init__(
        self,
        *,
        alpha,
        dim,
        particles,
        realisations,
        seed=0,
        dtype="float32",
        scheme="lazy",
        chunk=20000,
        progress=None,
        first_realisation=0,
        devices=None,
        kick_every=None,
        group_size=None,
        adapt_majorant=True,
        candidates_per_step=None,
        thermostat=None,
    ):
        """`kick_every`: the "kicks" scheme's interval N_c in accepted collisions (default the paper's
        max(1, round(N/1000))); ignored by "lazy".

        `devices`: None (default) uses every local device of JAX's default backend (on a CPU one device per
        core once `granular_jax.use_all_cores()` has run); a list of devices splits the realisation axis
        over them (`engine.sharded`). `group_size`: realisations stepped together on one device (default:
        `default_group_size`, sized to the core's cache on a CPU, all of them on a GPU). Any realisation
        count works: the ensemble is padded to a multiple of devices x groups with idle realisations that
        never take a step and are never reported. Every realisation's trajectory is bit-identical whatever
        the devices, the group size or the number of realisations beside it. `adapt_majorant`: in a
        stage that ends at a temperature crossing, g_max follows each realisation's own T (default; False
        keeps it fixed until the next synchronisation). `candidates_per_step`: K, the block of candidates
        each realisation draws per loop iteration (default `default_block(N, d)`); every K gives the same
        candidate sequence and outcomes as K = 1 (engine._step). `thermostat`: a `Thermostat` (default white
        noise; "drag" and "gaussian" need scheme "lazy"); `set_drive` then takes its drive parameter."""
        # the engine's construction is where its parameters are checked, once, and converted
        self.alpha = check_settings(
            alpha=alpha, dim=dim, particles=particles, realisations=realisations, dtype=dtype, scheme=scheme
        )
        self.thermostat = check_thermostat(thermostat)
        if self.thermostat.kind != "white" and scheme != "lazy":
            raise ValueError(
                f"scheme {scheme!r} is the white-noise thermostat's (the paper's kicks); "
                f"thermostat {self.thermostat.kind!r} needs scheme 'lazy'"
            )
        self.dim = int(dim)
        self.N = int(particles)
        self.R = int(realisations)
        self.seed = int(seed)
        self.dtype = dtype
        self.np_dtype = np.dtype(dtype)
        self.scheme = scheme
        self.chunk = int(chunk)
        self.progress = sys.stderr.isatty() if progress is None else bool(progress)
        self.first = int(first_realisation)
        self.base_cfg = Config(
            particles=self.N,
            dim=self.dim,
            scheme=scheme,
            noise=True,
            crossing=0,
            kick_every=_kick_every(kick_every, self.N),
            dtype=dtype,
            adapt_majorant=bool(adapt_majorant),
            thermostat=self.thermostat.kind,
        )
        self._setup_devices(devices)
        self._setup_groups(group_size)
        K = default_block(self.N, self.dim) if candidates_per_step is None else candidates_per_step
        if isinstance(K, bool) or int(K) != K or K < 1:
            raise ValueError(f"candidates-per-step must be an integer >= 1, got {K}")
        self.block = int(K)
        self.state = None
        self.scale = np.ones(self.R)  # physical v = scale * internal v
        self.t0 = np.zeros(self.R)  # stage-relative physical time of the internal clock's zero
        self.xi2 = 0.0  # physical drive xi^2 (thermostats white and drag)
        self.gamma_G = 0.0  # physical drive gamma_G (thermostat gaussian)
        self.T = None  # last measured physical T per realisation
        self.a2 = None
        self.a3 = None
        self.candidates = 0
        self.interrupted = False

    def _setup_devices(self, devices):
        self.mesh = None
        self._advance, self._synchronise = engine.advance, engine.synchronise
        devices = default_devices() if devices is None else list(devices)
        if not devices:
            raise ValueError("devices must be a non-empty list of JAX devices")
        self.devices = devices
        if len(devices) == 1:
            self._place = lambda s: jax.device_put(s, devices[0])
            return
        from jax.sharding import Mesh, NamedSharding, PartitionSpec

        self.mesh = Mesh(np.asarray(devices), ("r",))
        self._sharding = NamedSharding(self.mesh, PartitionSpec("r"))
        self._advance, self._synchronise = engine.sharded(self.mesh, "r")

    def _setup_groups(self, group_size):
        ndev = len(self.devices)
        per_device = -(-self.R // ndev)
        if group_size is None:
            group_size = default_group_size(self.N, self.dim, self.np_dtype, self.devices[0].platform)
        if isinstance(group_size, bool) or int(group_size) != group_size or group_size < 1:
            raise ValueError(f"group-size must be an integer >= 1 (realisations stepped together), got {group_size}")
        # Never fewer than _MIN_LANES realisations in a group (idle padding): XLA:CPU compiles small arrays to
        # other code (scalar or narrower vector loops) whose rounding differs (FMA contraction), so a
        # realisation in a small group was not bit-identical to itself in a large one (R = 1 at d = 3, K = 1;
        # groups of <= 16 at d = 3, K = 8, which larger groups do not cure: spheres default to K = 1, default_block);
        # groups as even as possible otherwise (the least padding)
        size = max(_MIN_LANES, min(int(group_size), per_device))
        self.groups = max(1, -(-per_device // size))  # groups per device
        self.group_size = max(_MIN_LANES, -(-per_device // self.groups))
        self.Rp = ndev * self.groups * self.group_size  # realisations in the state, idle padding included

    def _pad(self, x):
        """(R, ...) host array -> (Rp, ...), the padding rows copies of the last realisation's."""
        x = np.asarray(x)
        if self.Rp == self.R:
            return x
        return np.concatenate([x, np.repeat(x[-1:], self.Rp - self.R, axis=0)])

    def _idle(self):
        """`done` for a new stage: True on the padding only (it never takes a step)."""
        return jnp.asarray(np.arange(self.Rp) >= self.R)

    def _place(self, state):
        """The state on its device(s): axis 0 of every array split over the mesh when sharded."""
        if self.mesh is None:
            return state
        return jax.device_put(state, self._sharding)

    # --- initial states -------------------------------------------------------------

    @float64
    def init_velocities(self, kind="maxwellian", T=1.0, a2=0.0, velocities=None):
        N, d = self.N, self.dim
        if velocities is not None:
            v = np.asarray(velocities, dtype=float)
            if v.shape != (self.R, N, d):
                raise ValueError(f"saved velocities have shape {v.shape}, expected {(self.R, N, d)}")
        else:
            v = np.empty((self.R, N, d))
            for r in range(self.R):
                g = generator(self.seed, self.first + r)
                v[r] = maxwellian(g, N, d, T) if kind == "maxwellian" else sonine_or_gamma(g, N, d, T, a2)
        v -= v.mean(axis=1, keepdims=True)
        Tr = np.sum(v * v, axis=(1, 2)) / (N * d)
        self.scale = np.sqrt(Tr)
        vint = self._pad((v / self.scale[:, None, None]).astype(self.np_dtype))
        key = rng.realisation_keys(self.seed, self.first, self.Rp)
        self.state = new_ensemble(jnp.asarray(vint), key, jnp.full((self.Rp,), _G_MAX0, self.np_dtype), self.block)
        # candidate k happens at internal time k * dt: the first one at dt, not at 0
        self.state = engine.eqx_replace(
            self.state, t=jnp.full((self.Rp,), time_per_candidate(_G_MAX0, N, d), self.np_dtype), done=self._idle()
        )
        self.state = self._place(self.state)
        c2 = np.sum(v * v, axis=-1)
        self.T = Tr
        self.a2 = (d / (d + 2)) * np.mean(c2 * c2, axis=1) / np.mean(c2, axis=1) ** 2 - 1
        self.a3 = a3_of_moments(np.mean(c2, axis=1), np.mean(c2**3, axis=1), self.a2, d)
        self.t0 = np.zeros(self.R)

    # --- drive and clocks ------------------------------------------------------------

    @float64
    def set_drive(self, xi2):
        """The drive parameter of the thermostat: xi^2 ("white", "drag": the friction is the thermostat's) or
        gamma_G ("gaussian")."""
        name = "gamma_G" if self.thermostat.kind == "gaussian" else "xi^2"
        if not (xi2 >= 0 and math.isfinite(xi2)):
            raise ValueError(f"drive {name} must be finite and >= 0, got {xi2}")
        if self.thermostat.kind == "gaussian":
            self.gamma_G = float(xi2)
        else:
            self.xi2 = float(xi2)

    def _rate_int(self):
        """gamma (drag) or gamma_G (gaussian) in internal units (a rate: internal time is t x scale)."""
        g = {"white": 0.0, "drag": self.thermostat.drag, "gaussian": self.gamma_G}[self.thermostat.kind]
        return np.asarray(self._pad(g / self.scale), self.np_dtype)

    def _clock(self, dt_phys):
        """Internal loop clock of a stage-relative physical interval: t x scale, or under the Gaussian
        thermostat the co-moving clock s = (e^{gamma_G t} - 1)/gamma_G x scale (engine: free cooling in s)."""
        g = self.gamma_G if self.thermostat.kind == "gaussian" else 0.0
        dt_phys = np.asarray(dt_phys, float)
        s = dt_phys if g == 0 else np.where(np.isinf(dt_phys), np.inf, np.expm1(g * dt_phys) / g)
        return s * self.scale

    def _cfg(self, crossing=0, count_stop=False):
        import dataclasses

        return dataclasses.replace(
            self.base_cfg, noise=self.xi2 > 0, crossing=int(crossing), count_stop=bool(count_stop)
        )

    def _xi2_int(self):
        return np.asarray(self._pad(self.xi2 / self.scale**3), self.np_dtype)

    @float64
    def start_stage(self):
        self.t0 = np.zeros(self.R)
        s = self.state
        zi = jnp.zeros((self.Rp,), jnp.int32)
        self.state = self._place(engine.eqx_replace(s, n_acc=zi, n_cand=zi, done=self._idle()))

    @float64
    def run_until(self, t_target, *, crossing=0, T_cross=None, n_stop=None, bar=None):
        """Advance every realisation to stage-relative physical time `t_target` (scalar or (R,)),
        or, with crossing = -1/+1, until its T falls below / rises above `T_cross`, or, with `n_stop`
        (int), until its count of accepted collisions since the stage start reaches `n_stop`
        (each realisation then stops right after that collision: `sync(None)` synchronises there)."""
        g = self.gamma_G if self.thermostat.kind == "gaussian" else 0.0
        if g > 0 and not crossing and n_stop is None:
            # Gaussian thermostat: the co-moving velocities shrink as e^{-gamma_G t} between synchronisations
            # (float32 underflows near gamma_G t = 40), so a long interval is run in pieces of gamma_G t <= 5
            # with a synchronisation between them, at times fixed by the stage (never by the chunking)
            tt = np.broadcast_to(np.asarray(t_target, float), (self.R,))
            while np.any(tt > self.t0 + _GAUSSIAN_PIECE / g):
                piece = np.minimum(tt, self.t0 + _GAUSSIAN_PIECE / g)
                self._run_until(piece, crossing=0, T_cross=None, n_stop=None, bar=bar)
                self.sync(piece)
        # (crossings and count stops end at a realisation's own event: no piece boundary to place there, so
        # the engine's guard, engine._fault_lag, stops such a stage that runs past gamma_G t = 27 instead)
        self._run_until(t_target, crossing=crossing, T_cross=T_cross, n_stop=n_stop, bar=bar)

    def _run_until(self, t_target, *, crossing, T_cross, n_stop, bar):
        cfg = self._cfg(crossing, count_stop=n_stop is not None)
        tt = np.broadcast_to(np.asarray(t_target, float), (self.R,))
        target = np.where(np.isinf(tt), np.inf, self._clock(tt - self.t0))
        # host arrays go to the jitted calls as they are: jit places them straight into the state's sharding
        # (a jnp array would first land on one device and be resharded: ~0.3 ms each per call on a CPU)
        target = np.asarray(self._pad(target), self.np_dtype)
        Tc = np.zeros(self.R) if T_cross is None else np.asarray(T_cross, float) / self.scale**2
        Tc = np.asarray(self._pad(np.broadcast_to(Tc, (self.R,))), self.np_dtype)
        alpha = np.asarray(self.alpha, self.np_dtype)
        xi2, rate = self._xi2_int(), self._rate_int()
        max_iter = np.asarray(max(1, self.chunk // self.groups), np.int32)  # `chunk` iterations per call
        ns = np.full((self.Rp,), np.iinfo(np.int32).max if n_stop is None else int(n_stop), np.int32)
        c0 = self.counts()[0]
        try:
            while True:
                state, it, more, fault = _call(
                    self._advance, self.state, alpha, xi2, rate, target, Tc, ns, max_iter, cfg=cfg, groups=self.groups
                )
                it, more, fault = jax.device_get((it, more, fault))  # one host transfer for all three
                engine.raise_fault(fault)  # (before the state is kept: a guard's call leaves the state as it was)
                self.state = state
                it = np.asarray(it).reshape(-1)  # loop iterations of each group (devices x groups)
                if bar is not None:
                    bar.update(int(np.sum(it)) // it.size)
                if not bool(np.any(np.asarray(more))):
                    return
        finally:
            self.candidates += self.counts()[0] - c0  # real candidates (idle slots and padding not counted)

    @float64
    def sync(self, t_sync=None, extra_var=None, crossing=0):
        """Synchronise at stage-relative physical `t_sync` (None: at each realisation's crossing).

        Returns per-realisation dict of physical T, a2, a3, accepted collisions, sum (g.sigma)^2 (physical) and
        its expectation given the pairs drawn over <cos^2 theta> ("gq", `energy_balance`).
        """
        cfg = self._cfg(0)  # the synchronisation does not depend on the crossing flag
        s = self.state
        R = self.R
        # the tallies (and the stop times) read back in one transfer: a read per array costs a host round trip
        gs2, gq, n_acc, t_stop = jax.device_get((s.gs2, s.gq, s.n_acc, s.t_stop if t_sync is None else None))
        if t_sync is None:
            t_int = np.asarray(t_stop, float)[:R]
        else:
            t_int = self._clock(np.broadcast_to(np.asarray(t_sync, float), (self.R,)) - self.t0)
        gs2 = np.asarray(gs2, float)[:R] * self.scale**2
        gq = np.asarray(gq, float)[:R] * self.scale**2
        n_acc = np.asarray(n_acc)[:R]
        ev = np.zeros(self.R) if extra_var is None else np.asarray(extra_var, float) / self.scale**2
        # Gaussian thermostat: the loop's velocities are v e^{-gamma_G t}, its clock s; at the sync
        # e^{gamma_G t} = 1 + gamma_G s and t = ln(1 + gamma_G s)/gamma_G (1 and s elsewhere)
        g = self.gamma_G if self.thermostat.kind == "gaussian" else 0.0
        s_phys = t_int / self.scale
        grow = 1 + g * s_phys
        dt_phys = s_phys if g == 0 else np.log1p(g * s_phys) / g
        gs2 = gs2 * grow**2  # (approximate under "gaussian": every collision counted at the sync's factor)
        gq = gq * grow**2
        state, lam, T_int, a2, a3, fault = _call(
            self._synchronise,
            s,
            self._xi2_int(),
            self._rate_int(),
            np.asarray(self._pad(t_int), self.np_dtype),
            np.asarray(self._pad(ev), self.np_dtype),
            cfg=cfg,
        )
        T_int, a2, a3, fault = jax.device_get((T_int, a2, a3, fault))
        engine.raise_fault(fault)
        self.state = state
        T_int = np.asarray(T_int, float)[:R]
        T = T_int * (self.scale * grow) ** 2
        self.t0 = self.t0 + dt_phys
        self.scale = self.scale * grow * np.sqrt(T_int)
        self.T = T
        self.a2 = np.asarray(a2, float)[:R]
        self.a3 = np.asarray(a3, float)[:R]
        return {"T": T, "a2": self.a2, "a3": self.a3, "n_acc": n_acc, "gs2": gs2, "gq": gq, "t": self.t0.copy()}

    @float64
    def accepted(self):
        """(R,) accepted collisions since the stage start."""
        return np.asarray(self.state.n_acc)[: self.R]

    @float64
    def clear_stops(self):
        """Let realisations stopped at a collision count (`run_until(n_stop=...)`) run on."""
        self.state = self._place(engine.eqx_replace(self.state, done=self._idle()))

    @float64
    def rescale_to(self, T):
        """Velocities rescaled so that every realisation's T is exactly `T` (right after a sync)."""
        self.scale = self.scale * np.sqrt(T / self.T)
        self.T = np.full(self.R, float(T))

    @float64
    def majorant_adaptations(self):
        """Adaptations of the majorant to the tracked T in crossing stages, summed over realisations."""
        return int(np.sum(np.asarray(self.state.n_adapt)[: self.R]))

    @float64
    def majorant_violations(self):
        return int(np.sum(np.asarray(self.state.n_viol)[: self.R]))

    @float64
    def counts(self):
        """(candidates, accepted collisions) since the stage start, summed over the realisations (int)."""
        s = self.state
        n_cand, n_acc = jax.device_get((s.n_cand, s.n_acc))
        return (
            int(np.sum(np.asarray(n_cand, np.int64)[: self.R])),
            int(np.sum(np.asarray(n_acc, np.int64)[: self.R])),
        )

    @float64
    def velocities(self):
        return np.asarray(self.state.v, float)[: self.R] * self.scale[:, None, None]


def _call(fn, *args, **kwargs):
    """Call a jitted engine function and wait for it (dispatch is asynchronous; its guards come back in a
    `fault` word, engine.raise_fault)."""
    return jax.block_until_ready(fn(*args, **kwargs))


def _kick_every(value, N):
    if value is None:
        return paper_kick_every(N)
    if isinstance(value, bool) or int(value) != value or value < 1:
        raise ValueError(f"kick-every must be an integer >= 1 (accepted collisions between kicks), got {value}")
    return int(value)


# A group whose state fills about a core's L2 cache is stepped fastest (measured, docs/performance.md).
_CACHE_FALLBACK = 2 * 2**20  # bytes of L2 assumed where the OS does not tell


def l2_cache_bytes() -> int:
    """Per-core L2 cache size (Linux sysfs), or a 2 MiB guess elsewhere."""
    import glob

    for f in sorted(glob.glob("/sys/devices/system/cpu/cpu0/cache/index*/level")):
        try:
            if open(f).read().strip() == "2":
                txt = open(f.replace("level", "size")).read().strip().upper()
                mult = {"K": 2**10, "M": 2**20}.get(txt[-1], 1)
                return int(txt.rstrip("KM")) * mult
        except (OSError, ValueError):
            continue
    return _CACHE_FALLBACK


def default_group_size(N, dim, dtype, platform="cpu") -> int:
    """Realisations stepped together on one device: on a CPU as many as fill the L2 cache (at least
    `_MIN_GROUP`, so the loop's fixed cost per iteration stays small); on an accelerator all of them."""
    if platform != "cpu":
        return 2**31 - 1
    per = N * (dim + 1) * np.dtype(dtype).itemsize
    return max(_MIN_GROUP, l2_cache_bytes() // per)


_MIN_GROUP = 64
_MIN_LANES = 32  # realisations per group at least, idle padding included (bit-identity: _setup_groups)


def default_block(N, dim=2) -> int:
    """Candidates per loop iteration K for N particles: 8 at N >= 512 for disks (mean prefix 7.7 at N = 1024),
    else 1. Spheres: 1, because at d = 3 and K > 1 XLA:CPU compiles the step into shape-dependent fusions whose
    rounding differs with the group size, so a realisation's last bits would depend on the realisations beside
    it (found in review, 2026-12-16; K = 1 is bit-identical, tests/test_sharding.py).

    Measured (docs/performance.md): K = 8 is 1.65x K = 1 at N = 10^4 with 32 realisations per device and
    neutral at N = 1024 with ~170 per group; at N = 256 no K > 1 was faster than K = 1 (a repeat among K
    pairs, chance ~2K^2/N, cuts blocks short), and K = 1 compiles a smaller loop."""
    return 8 if N >= 512 and dim == 2 else 1


def time_per_candidate(g_max, N, d):
    return 2.0 / (N * beta1(d) * g_max)
