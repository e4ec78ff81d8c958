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

from . import engine, rng
from .collisions import beta1
from .initial import generator, maxwellian, sonine_or_gamma
from .state import Config, new_ensemble
from .thermostat import kick_every as paper_kick_every

__all__ = ["Runner"]

_G_MAX0 = 7.0  # initial majorant in units of sqrt(T): violations are then rare (they are corrected, but each
# corrected candidate is tested against a majorant chosen after seeing it, a small bias when frequent)




class Runner:
    """An ensemble of `realisations` systems of `particles` particles, stepped on the host's command."""

    def __init__(self, *, alpha, dim, particles, realisations, seed=0, dtype="float32", scheme="lazy",
                 chunk=20000, progress=None, first_realisation=0, devices=None, kick_every=None):
        """`kick_every`: the "kicks" scheme's interval N_c in accepted collisions (default the paper's
        max(1, round(N/1000))); ignored by "lazy". `devices`: None (default) runs on JAX's default device; a list of devices (e.g. `jax.devices()`)
        splits the realisation axis over them (`engine.sharded`): `realisations` must be a multiple of
        their number, and every realisation's trajectory is bit-identical to a one-device run."""
        if dtype == "float64" and not jax.config.jax_enable_x64:
            jax.config.update("jax_enable_x64", True)
        self.alpha = float(alpha)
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
        self.base_cfg = Config(particles=self.N, dim=self.dim, scheme=scheme, noise=True, crossing=0,
                               kick_every=_kick_every(kick_every, self.N), dtype=dtype)
        self._setup_devices(devices)
        self.state = None
        self.scale = np.ones(self.R)  # physical v = scale * internal v
        self.t0 = np.zeros(self.R)  # stage-relative physical time of the internal clock's zero
        self.xi2 = 0.0  # physical drive xi^2
        self.T = None  # last measured physical T per realisation
        self.a2 = None
        self.candidates = 0
        self.interrupted = False

    def _setup_devices(self, devices):
        self.mesh = None
        self._advance, self._synchronise = engine.advance, engine.synchronise
        if devices is None:
            self.devices = [jax.devices()[0]]
            return
        devices = list(devices)
        if not devices:
            raise ValueError("devices must be a non-empty list of JAX devices")
        if self.R % len(devices):
            raise ValueError(f"realisations ({self.R}) must be a multiple of the number of devices ({len(devices)})")
        self.devices = devices
        if len(devices) == 1:
            self._place = lambda s: jax.device_put(s, devices[0])
            return
        from jax.sharding import Mesh, NamedSharding, PartitionSpec

        self.mesh = Mesh(np.asarray(devices), ("r",))
        self._sharding = NamedSharding(self.mesh, PartitionSpec("r"))
        self._advance, self._synchronise = engine.sharded(self.mesh, "r")

    def _place(self, state):
        """The state on its device(s): axis 0 of every array split over the mesh when sharded."""
        if self.mesh is None:
            return state
        return jax.device_put(state, self._sharding)

    # --- initial states -------------------------------------------------------------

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
        vint = (v / self.scale[:, None, None]).astype(self.np_dtype)
        key = rng.realisation_keys(self.seed, self.first, self.R)
        self.state = new_ensemble(jnp.asarray(vint), key, jnp.full((self.R,), _G_MAX0, self.np_dtype))
        # candidate k happens at internal time k * dt: the first one at dt, not at 0
        self.state = engine.eqx_replace(self.state, t=jnp.full((self.R,), time_per_candidate(_G_MAX0, N, d),
                                                                self.np_dtype))
        self.state = self._place(self.state)
        c2 = np.sum(v * v, axis=-1)
        self.T = Tr
        self.a2 = (d / (d + 2)) * np.mean(c2 * c2, axis=1) / np.mean(c2, axis=1) ** 2 - 1
        self.t0 = np.zeros(self.R)

    # --- drive and clocks ------------------------------------------------------------

    def set_drive(self, xi2):
        if not (xi2 >= 0 and math.isfinite(xi2)):
            raise ValueError(f"drive xi^2 must be finite and >= 0, got {xi2}")
        self.xi2 = float(xi2)

    def _cfg(self, crossing=0, count_stop=False):
        import dataclasses

        return dataclasses.replace(self.base_cfg, noise=self.xi2 > 0, crossing=int(crossing),
                                   count_stop=bool(count_stop))

    def _xi2_int(self):
        return jnp.asarray(self.xi2 / self.scale**3, self.np_dtype)

    def start_stage(self):
        self.t0 = np.zeros(self.R)
        s = self.state
        zi = jnp.zeros((self.R,), jnp.int32)
        self.state = self._place(engine.eqx_replace(s, n_acc=zi, n_cand=zi, done=jnp.zeros((self.R,), bool)))

    def run_until(self, t_target, *, crossing=0, T_cross=None, n_stop=None, bar=None):
        """Advance every realisation to stage-relative physical time `t_target` (scalar or (R,)),
        or, with crossing = -1/+1, until its T falls below / rises above `T_cross`, or, with `n_stop`
        (int), until its count of accepted collisions since the stage start reaches `n_stop`
        (each realisation then stops right after that collision: `sync(None)` synchronises there)."""
        cfg = self._cfg(crossing, count_stop=n_stop is not None)
        tt = np.broadcast_to(np.asarray(t_target, float), (self.R,))
        target = np.where(np.isinf(tt), np.inf, (tt - self.t0) * self.scale)
        target = jnp.asarray(target, self.np_dtype)
        Tc = np.zeros(self.R) if T_cross is None else np.asarray(T_cross, float) / self.scale**2
        Tc = jnp.asarray(np.broadcast_to(Tc, (self.R,)), self.np_dtype)
        alpha = jnp.asarray(self.alpha, self.np_dtype)
        xi2 = self._xi2_int()
        max_iter = jnp.asarray(self.chunk, jnp.int32)
        ns = jnp.full((self.R,), np.iinfo(np.int32).max if n_stop is None else int(n_stop), jnp.int32)
        while True:
            self.state, it, more = self._advance(self.state, alpha, xi2, target, Tc, ns, max_iter, cfg=cfg)
            it = np.asarray(it).reshape(-1)  # one count per device when sharded
            self.candidates += int(np.sum(it)) * (self.R // it.size)
            if bar is not None:
                bar.update(int(np.max(it)))
            if not bool(np.any(np.asarray(more))):
                return

    def sync(self, t_sync=None, extra_var=None, crossing=0):
        """Synchronise at stage-relative physical `t_sync` (None: at each realisation's crossing).

        Returns per-realisation dict of physical T, a2, accepted collisions, sum (g.sigma)^2 (physical).
        """
        cfg = self._cfg(0)  # the synchronisation does not depend on the crossing flag
        s = self.state
        if t_sync is None:
            t_int = np.asarray(s.t_stop, float)
        else:
            t_int = (np.broadcast_to(np.asarray(t_sync, float), (self.R,)) - self.t0) * self.scale
        gs2 = np.asarray(s.gs2, float) * self.scale**2
        n_acc = np.asarray(s.n_acc)
        ev = np.zeros(self.R) if extra_var is None else np.asarray(extra_var, float) / self.scale**2
        self.state, lam, T_int, a2 = self._synchronise(
            s, self._xi2_int(), jnp.asarray(t_int, self.np_dtype), jnp.asarray(ev, self.np_dtype), cfg=cfg)
        T_int = np.asarray(T_int, float)
        T = T_int * self.scale**2
        self.t0 = self.t0 + t_int / self.scale
        self.scale = self.scale * np.sqrt(T_int)
        self.T = T
        self.a2 = np.asarray(a2, float)
        return {"T": T, "a2": self.a2, "n_acc": n_acc, "gs2": gs2, "t": self.t0.copy()}

    def accepted(self):
        """(R,) accepted collisions since the stage start."""
        return np.asarray(self.state.n_acc)

    def clear_stops(self):
        """Let realisations stopped at a collision count (`run_until(n_stop=...)`) run on."""
        self.state = self._place(engine.eqx_replace(self.state, done=jnp.zeros((self.R,), bool)))

    def rescale_to(self, T):
        """Velocities rescaled so that every realisation's T is exactly `T` (right after a sync)."""
        self.scale = self.scale * np.sqrt(T / self.T)
        self.T = np.full(self.R, float(T))

    def majorant_violations(self):
        return int(np.sum(np.asarray(self.state.n_viol)))

    def velocities(self):
        return np.asarray(self.state.v, float) * self.scale[:, None, None]


def _kick_every(value, N):
    if value is None:
        return paper_kick_every(N)
    if isinstance(value, bool) or int(value) != value or value < 1:
        raise ValueError(f"kick-every must be an integer >= 1 (accepted collisions between kicks), got {value}")
    return int(value)


def time_per_candidate(g_max, N, d):
    return 2.0 / (N * beta1(d) * g_max)
