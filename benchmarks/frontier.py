"""Speed against accuracy (issue 5): the error each knob causes against what it costs.

    python benchmarks/frontier.py                   # measure (~8 min on 2 cores), tables, docs/figures/frontier_*.png
    python benchmarks/frontier.py --quick           # tiny sizes, ~20 s; no figures unless --plots DIR
    python benchmarks/frontier.py --json FILE       # also keep every number (default: benchmarks/results/frontier.json)
    python benchmarks/frontier.py --from-json FILE  # redraw the figures and tables from a saved run, no measurement
    python benchmarks/frontier.py --sections N,ode  # only some knobs (N, R, dtype, scheme, dtau, ode)
    python benchmarks/frontier.py --sections N,R,dtype,scheme,dtau --update benchmarks/results/frontier.json

DSMC knobs (heated steady state, alpha = 0.3, d = 2, around the package defaults N = 256, R = 256, float32,
lazy noise, outputs every 0.25 tau): every point is one call of `granular_jax.dsmc.bench.bench`, which
reports a2_s (the per-realisation estimator (1.5), time-averaged) and T_s / T_s^(1.11), i.e. c of
T_s = c xi^(4/3) at xi = 1, each with its standard error across the independent realisations, and the wall
time of the measured part after compilation. Cost = that wall time x (warm-up + measured outputs) / measured
outputs: the warm-up (10 collisions per particle, ~2.3 tau) runs at the same rate, so this is the wall time of
the whole estimate without compilation. Every point is timed `--repeat` times (default 2), round-robin over
all points, and the fastest repeat is kept (equal seed: the physics of every repeat is the same). The lines:

- `N`: N = 64 ... 2048 at fixed work N x R = 65536 (the default ensemble): the systematic O(1/N) error of
  a2_s and c against the statistical one. Reference: the weighted fit x(N) = x_inf + b / N.
- `R`: realisations 16 ... 2048 at N = 256, and the measured length 10 ... 160 collisions per particle at
  R = 64: the statistical error against cost; plus the package's default calibration (`calibrate`,
  R = 256, 50 tau after 5 tau), timed.
- `dtype`: float32 against float64 at equal seed and settings: difference of a2_s and c with its error,
  and the cost ratio.
- `scheme`: lazy against the paper's kicks (every N_c = kick_every(N) = max(1, round(N/1000)) accepted
  collisions) at N = 256 and 1024. The kick interval itself is not settable through any public API
  (`bench`, `steady`, `calibrate`, `run_programme`, `Runner` take none; the Runner fixes N_c from N), so
  only the scheme is covered. Expected offset of c under kicks, first order (`kicks_offset`):
  (N_c + 1)(1 - alpha^2)/(d N), since colliding pairs carry the noise only up to the last kick.
- `dtau`: the output interval (a synchronisation, which brings every particle to the output time, per
  output). The output *phase* is not a knob: the engine always brings all particles to t_out and applies
  the noise owed up to t_out (under kicks too: a sync applies the noise owed since the last kick).

ODE knob (the Sonine engine, `granular_jax.sonine`): the Kovacs programme of Figs. 3-4 (alpha = 0.3,
d = 2, free-cooling window from the steady state to T = 0.01 T_s, then T_s = 0.01): A2 = a2(t_w)/a2_s from
`solve_to_temperature` and the hump extremum (tau*, beta* - 1) from `rescaled_extremum`, composed as
`granular_jax.kovacs.run_programme` does, for solvers Tsit5 (the package's), Dopri5, Dopri8, Bosh3,
Kvaerno5 (the package's stiff one) and tolerances rtol 1e-3 ... 1e-12 (atol = 1e-10 rtol, root rtol =
1e-2 rtol, as the package's defaults), float64 and float32, against Dopri8 at rtol 1e-13 in float64.
Cost: the median wall time of one (window + extremum) evaluation after compilation, the wall time per
evaluation inside one `vmap` over 256 (the integration work, without the per-call dispatch), and the compilation.
The package's defaults are run with the package's own `Tolerances` objects, and `kovacs(...)` itself too.

Absolute times are noisy on a shared machine: only points of one invocation compare; CPU seconds are kept.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
ALPHA, DIM = 0.3, 2
SECTIONS = ("N", "R", "dtype", "scheme", "dtau", "ode")

DEFAULT = {
    "base": {
        "particles": 256,
        "realisations": 256,
        "dtype": "float32",
        "scheme": "lazy",
        "collisions": 40.0,
        "relax": 10.0,
        "dtau": 0.25,
    },
    "N_work": 65536,
    "N_values": [64, 128, 256, 512, 1024, 2048],
    "R_values": [16, 64, 256, 1024, 2048],
    "M_realisations": 64,
    "M_values": [10.0, 40.0, 160.0],
    "default_calibration": True,
    "scheme_sizes": [[256, 2048], [1024, 512]],
    "dtau_values": [0.05, 0.25, 1.0],
    "ode_grid": {
        "Tsit5": [1e-3, 1e-4, 1e-6, 1e-8, 1e-10, 1e-12],
        "Dopri5": [1e-4, 1e-7, 1e-10],
        "Dopri8": [1e-4, 1e-7, 1e-10],
        "Bosh3": [1e-4, 1e-7, 1e-10],
        "Kvaerno5": [1e-4, 1e-7, 1e-10],
    },
    "ode_grid32": [1e-3, 1e-4, 1e-6],
    "ode_repeats": 30,
    "ode_batch": 256,
}
QUICK = {
    "base": {
        "particles": 32,
        "realisations": 32,
        "dtype": "float32",
        "scheme": "lazy",
        "collisions": 8.0,
        "relax": 4.0,
        "dtau": 0.25,
    },
    "N_work": 1024,
    "N_values": [32, 64],
    "R_values": [8, 32],
    "M_realisations": 8,
    "M_values": [4.0, 8.0],
    "default_calibration": False,
    "scheme_sizes": [[32, 32]],
    "dtau_values": [0.25, 1.0],
    "ode_grid": {"Tsit5": [1e-10]},
    "ode_grid32": [],
    "ode_repeats": 3,
    "ode_batch": 0,
}
ODE_CASE = {"alpha": ALPHA, "dim": DIM, "F": 0.01, "tau_max": 10.0}
ODE_REFERENCE = {"solver": "Dopri8", "rtol": 1e-13, "atol": 1e-24, "root_rtol": 1e-14, "dtype": "float64"}


# --- DSMC ----------------------------------------------------------------------------------------


class _Planned(dict):
    """What `Points.get` returns while planning: every number is 1."""

    def __missing__(self, key):
        return 1.0


def _bench_counts(collisions, relax, dtau):
    """(warm-up outputs, timed outputs) as `bench` takes them: the cost counts both at the measured rate."""
    from granular_jax import theory
    from granular_jax.dsmc import beta1

    Ts = float(theory.steady_temperature(1.0, ALPHA, DIM))
    nu = beta1(DIM) * 2 * math.sqrt(Ts) * math.gamma((DIM + 1) / 2) / math.gamma(DIM / 2)
    dt_out = dtau * float(theory.t_of_tau(1.0, Ts, ALPHA, DIM))
    k = 0
    while (k + 1) * dt_out <= relax / nu * (1 + 1e-12):
        k += 1
    return k, max(1, int(math.ceil(collisions / nu / dt_out)))


class Points:
    """bench() calls shared by the lines (points with equal settings are measured once).

    Two passes: the sections first run against a planning `Points` (`planning=True`: `get` records the
    settings and returns placeholders), then `measure()` times every planned point `repeat` times in
    round-robin order (so load bursts hit all points alike; the fastest repeat's time is kept, the physics
    is the same in every repeat at equal seed), then the sections run again on the measured values.
    """

    def __init__(self, seed=0, repeat=1, log=sys.stderr):
        self.seed, self.repeat, self.log = seed, max(1, int(repeat)), log
        self.planning, self.planned, self.runs, self.cache = True, {}, {}, {}

    @staticmethod
    def _settings(particles, realisations, dtype, scheme, collisions, relax, dtau):
        return {
            "particles": int(particles),
            "realisations": int(realisations),
            "dtype": dtype,
            "scheme": scheme,
            "collisions": float(collisions),
            "relax": float(relax),
            "dtau": float(dtau),
        }

    def get(self, **kw):
        s = self._settings(**kw)
        key = json.dumps(s, sort_keys=True)
        if self.planning:
            self.planned.setdefault(key, s)
            return _Planned(s)
        if key not in self.cache:
            if key not in self.runs:  # not planned: measure now
                self.planned[key] = s
                self._run(key, s)
            self.cache[key] = self._summary(s, self.runs[key])
        return self.cache[key]

    def _run(self, key, s):
        from granular_jax.dsmc.bench import bench

        load = os.getloadavg()[0]
        b = bench(
            alpha=ALPHA,
            dim=DIM,
            particles=s["particles"],
            realisations=s["realisations"],
            dtype=s["dtype"],
            seed=self.seed,
            scheme=s["scheme"],
            collisions=s["collisions"],
            relax_collisions=s["relax"],
            dtau=s["dtau"],
        )
        b = {**b, "load": load}  # results are immutable: a dict with the load added
        self.runs.setdefault(key, []).append(b)
        print(
            f"  N={s['particles']} R={s['realisations']} {s['dtype']} {s['scheme']} M={s['collisions']:g} "
            f"dtau={s['dtau']:g}: a2 {b['a2']:.5f} +- {b['a2_err']:.5f}, T/Ts {b['T_over_Ts_theory']:.5f}, "
            f"timed {b['seconds']:.2f} s (load {load:.1f})",
            file=self.log,
            flush=True,
        )

    def measure(self):
        self.planning = False
        for _ in range(self.repeat):
            for key, s in self.planned.items():
                self._run(key, s)

    def _summary(self, s, runs):
        from granular_jax import theory
        from granular_jax.dsmc import bias_corrected_a2

        b = runs[0]
        same = all(r["a2"] == b["a2"] and r["collisions"] == b["collisions"] for r in runs)
        fastest = min(runs, key=lambda r: r["seconds"])
        Ts = float(theory.steady_temperature(1.0, ALPHA, DIM))
        N = s["particles"]
        g = 1.0 / (1 - (DIM + 12) / (DIM * N))  # d(corrected)/d(raw)
        k, n_out = _bench_counts(s["collisions"], s["relax"], s["dtau"])
        return dict(
            s,
            a2=b["a2"],
            a2_err=b["a2_err"],
            a2_corrected=float(bias_corrected_a2(b["a2"], DIM, N)),
            a2_corrected_err=g * b["a2_err"],
            c=b["T_over_Ts_theory"] * Ts,
            c_err=b["T_err"] * Ts,
            seconds=fastest["seconds"],
            cpu_s=fastest["cpu_seconds"],
            compile_s=b["compile_seconds"],
            cost_s=fastest["seconds"] * (k + n_out) / n_out,
            outputs=n_out,
            warmup_outputs=k,
            seconds_all=[r["seconds"] for r in runs],
            cpu_s_all=[r["cpu_seconds"] for r in runs],
            load_all=[r["load"] for r in runs],
            repeats_identical=same,
            collisions_per_s=fastest["collisions_per_s"],
            majorant_violations=b["majorant_violations"],
        )


def wfit(x, y, e):
    """Weighted least squares y = a + b x; returns a, b, their errors, chi2/dof."""
    import numpy as np

    x, y, w = np.asarray(x, float), np.asarray(y, float), 1 / np.asarray(e, float) ** 2
    A = np.stack([np.ones_like(x), x], axis=1)
    cov = np.linalg.inv(A.T @ (A * w[:, None]))
    a, b = cov @ (A.T @ (w * y))
    chi2 = float(np.sum(w * (y - a - b * x) ** 2))
    return {
        "a": float(a),
        "b": float(b),
        "a_err": float(math.sqrt(cov[0, 0])),
        "b_err": float(math.sqrt(cov[1, 1])),
        "chi2_dof": chi2 / max(1, x.size - 2),
    }


def section_N(P, cfg):
    base = cfg["base"]
    rows = [P.get(**dict(base, particles=N, realisations=max(1, cfg["N_work"] // N))) for N in cfg["N_values"]]
    if P.planning:
        return None
    inv = [1.0 / r["particles"] for r in rows]
    fits = {k: wfit(inv, [r[k] for r in rows], [r[k + "_err"] for r in rows]) for k in ("a2", "a2_corrected", "c")}
    for r in rows:
        for k in ("a2", "c"):
            r[f"{k}_sys"] = r[k] - fits[k]["a"]  # measured error against the N -> inf extrapolation
            r[f"{k}_sys_fit"] = fits[k]["b"] / r["particles"]
    return {"rows": rows, "fits": fits}


def section_R(P, cfg):
    base = cfg["base"]
    R_rows = [P.get(**dict(base, realisations=R)) for R in cfg["R_values"]]
    M_rows = [P.get(**dict(base, realisations=cfg["M_realisations"], collisions=M)) for M in cfg["M_values"]]
    if P.planning:
        return None
    out = {"R_rows": R_rows, "M_rows": M_rows}
    import numpy as np

    for name, rows in (("R", R_rows), ("M", M_rows)):
        cost = np.log([r["cost_s"] for r in rows])
        for k in ("a2_err", "c_err"):
            if len(rows) >= 2:
                out[f"{name}_slope_{k}"] = float(np.polyfit(cost, np.log([r[k] for r in rows]), 1)[0])
    if cfg["default_calibration"] and not P.planning:
        out["default_calibration"] = default_calibration(base["particles"])
    return out


def default_calibration(particles):
    """The package's calibration at its defaults (R = 256, tau = 50 after 5 tau), timed after compilation."""
    from granular_jax.dsmc import calibrate
    from granular_jax.dsmc.calibration import DEFAULTS

    calibrate(alpha=ALPHA, dim=DIM, particles=particles, cache=False, tau=0.25, relax_tau=0.25, progress=False)
    t0, c0 = time.perf_counter(), time.process_time()
    cal = calibrate(alpha=ALPHA, dim=DIM, particles=particles, cache=False, progress=False)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    out = {
        "particles": particles,
        **{k: DEFAULTS[k] for k in ("realisations", "tau", "relax_tau", "dtau")},
        "c": cal["c"],
        "c_err": cal["c_err"],
        "a2": cal["a2_steady"],
        "a2_err": cal["a2_steady_err"],
        "cost_s": wall,
        "cpu_s": cpu,
    }
    print(
        f"  default calibration N={particles}: c {out['c']:.5f} +- {out['c_err']:.5f}, a2 {out['a2']:.5f} +- "
        f"{out['a2_err']:.5f}, {wall:.1f} s",
        file=sys.stderr,
        flush=True,
    )
    return out


def section_dtype(P, cfg):
    base = cfg["base"]
    r32 = P.get(**dict(base, dtype="float32"))
    r64 = P.get(**dict(base, dtype="float64"))
    diff = {}
    for k in ("a2", "c"):
        d = r64[k] - r32[k]
        e = math.hypot(r64[k + "_err"], r32[k + "_err"])
        diff[k] = {"diff": d, "err": e, "sigmas": d / e if e else None}
    return {
        "float32": r32,
        "float64": r64,
        "diff": diff,
        "cost_ratio": r64["cost_s"] / r32["cost_s"],
        "cpu_ratio": r64["cpu_s"] / r32["cpu_s"],
    }


def section_scheme(P, cfg):
    from granular_jax.dsmc.thermostat import kick_every

    base = cfg["base"]
    out = []
    for N, R in cfg["scheme_sizes"]:
        lazy = P.get(**dict(base, particles=N, realisations=R, scheme="lazy"))
        kicks = P.get(**dict(base, particles=N, realisations=R, scheme="kicks"))
        Nc = kick_every(N)
        row = {
            "particles": N,
            "realisations": R,
            "kick_every": Nc,
            "lazy": lazy,
            "kicks": kicks,
            "c_rel_expected": kicks_offset(N, Nc),
            "cost_ratio": kicks["cost_s"] / lazy["cost_s"],
        }
        for k in ("a2", "c"):
            d = kicks[k] - lazy[k]
            e = math.hypot(kicks[k + "_err"], lazy[k + "_err"])
            row[k] = {"diff": d, "err": e, "sigmas": d / e if e else None}
        row["c_rel"] = row["c"]["diff"] / lazy["c"]
        row["c_rel_err"] = row["c"]["err"] / lazy["c"]
        out.append(row)
    return {"rows": out}


def kicks_offset(N, Nc, alpha=ALPHA, dim=DIM):
    """First-order offset of c under the engine's kicks, relative to lazy noise (`thermostat.kicks_T_s_shift`)."""
    from granular_jax.dsmc.thermostat import kicks_T_s_shift

    return kicks_T_s_shift(N, Nc, alpha, dim)


def section_dtau(P, cfg):
    return {"rows": [P.get(**dict(cfg["base"], dtau=x)) for x in cfg["dtau_values"]]}


# --- ODE -----------------------------------------------------------------------------------------


def _tol_class():
    import diffrax
    import equinox as eqx

    class BenchTolerances(eqx.Module):
        """Same fields as `granular_jax.sonine.Tolerances`, with the solver chosen by name."""

        rtol: float = eqx.field(static=True)
        atol: float = eqx.field(static=True)
        max_steps: int = eqx.field(static=True, default=100000)
        root_rtol: float = eqx.field(static=True, default=1e-12)
        solver_name: str = eqx.field(static=True, default="Tsit5")

        def solver(self):
            return getattr(diffrax, self.solver_name)()

    return BenchTolerances


def ode_eval(tol, dtype, case=ODE_CASE):
    """(t_w, A2, tau*, beta* - 1) of the Kovacs programme of `case`, as kovacs.run_programme composes it."""
    import jax.numpy as jnp

    from granular_jax.sonine import SonineModel, rescaled_extremum, solve_to_temperature

    dt = jnp.dtype(dtype)
    m = SonineModel.from_alpha(case["alpha"], case["dim"], dtype=dt)
    a2s = m.a2_s
    t_w, a2w, ok = solve_to_temperature(
        m, jnp.asarray(0.0, dt), jnp.stack([jnp.asarray(1.0, dt), a2s]), jnp.asarray(case["F"], dt), tol=tol
    )
    s, b, found = rescaled_extremum(
        m, jnp.stack([jnp.asarray(0.0, dt), a2w - a2s]), jnp.asarray(case["tau_max"], dt), tol=tol
    )
    return {
        "t_w": float(t_w),
        "A2": float(a2w / a2s),
        "tau_star": float(s),
        "hump": float(b),
        "ok": bool(ok) and bool(found),
    }


def ode_batch_seconds(tol, dtype, n, repeats=3, case=ODE_CASE):
    """Wall seconds per evaluation of `ode_eval`'s work in one vmapped call over `n` values of F near case["F"]
    (the integration itself, without the per-call dispatch): (seconds per evaluation, compile seconds)."""
    import equinox as eqx
    import jax
    import jax.numpy as jnp

    from granular_jax.sonine import SonineModel, rescaled_extremum, solve_to_temperature

    dt = jnp.dtype(dtype)

    @eqx.filter_jit
    def batch(Fs):
        def one(F):
            m = SonineModel.from_alpha(case["alpha"], case["dim"], dtype=dt)
            a2s = m.a2_s
            _, a2w, _ = solve_to_temperature(
                m, jnp.asarray(0.0, dt), jnp.stack([jnp.asarray(1.0, dt), a2s]), F, tol=tol
            )
            s, b, _ = rescaled_extremum(
                m, jnp.stack([jnp.asarray(0.0, dt), a2w - a2s]), jnp.asarray(case["tau_max"], dt), tol=tol
            )
            return s, b

        return jax.vmap(one)(Fs)

    Fs = jnp.asarray(case["F"] * (1 + 1e-3 * jnp.linspace(-1, 1, n)), dt)
    t0 = time.perf_counter()
    jax.block_until_ready(batch(Fs))
    comp = time.perf_counter() - t0
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(batch(Fs))
        ts.append(time.perf_counter() - t0)
    return min(ts) / n, comp


def _timed(f, repeats):
    t0 = time.perf_counter()
    first = f()
    compile_s = time.perf_counter() - t0
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        f()
        ts.append(time.perf_counter() - t0)
    return first, compile_s, statistics.median(ts)


def section_ode(cfg):
    import jax

    jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp

    from granular_jax.kovacs import kovacs
    from granular_jax.sonine import Tolerances

    T = _tol_class()
    rep = cfg["ode_repeats"]
    ref_tol = T(
        rtol=ODE_REFERENCE["rtol"],
        atol=ODE_REFERENCE["atol"],
        root_rtol=ODE_REFERENCE["root_rtol"],
        solver_name=ODE_REFERENCE["solver"],
    )
    ref, ref_compile, ref_s = _timed(lambda: ode_eval(ref_tol, jnp.float64), rep)
    nb = cfg.get("ode_batch", 0)
    ref_batch = ode_batch_seconds(ref_tol, jnp.float64, nb)[0] if nb else None
    keys = ("A2", "tau_star", "hump", "t_w")

    def row(label, solver, rtol, atol, root, dtype, tol, default=False):
        r, comp, per = _timed(lambda: ode_eval(tol, dtype), rep)
        out = {
            "label": label,
            "solver": solver,
            "rtol": rtol,
            "atol": atol,
            "root_rtol": root,
            "dtype": jnp.dtype(dtype).name,
            "default": default,
            "compile_s": comp,
            "seconds": per,
            **r,
        }
        for k in keys:
            out[k + "_rel_err"] = abs(r[k] - ref[k]) / abs(ref[k])
        if nb:
            out["batch_seconds"], out["batch_compile_s"] = ode_batch_seconds(tol, dtype, nb)
        print(
            f"  ode {label}: per call {per * 1e3:.2f} ms"
            + (f", batched {out['batch_seconds'] * 1e6:.1f} us/eval" if nb else "")
            + f", hump rel err {out['hump_rel_err']:.1e}, A2 {out['A2_rel_err']:.1e}",
            file=sys.stderr,
            flush=True,
        )
        return out

    rows = []
    for solver, rtols in cfg["ode_grid"].items():
        for rtol in rtols:
            if solver == "Tsit5" and rtol == 1e-10:
                tol, default = Tolerances(), True  # the package's float64 default object itself
            elif solver == "Kvaerno5":
                tol, default = T(rtol=rtol, atol=1e-14, root_rtol=max(1e-2 * rtol, 1e-14), solver_name=solver), False
            else:
                tol, default = (
                    T(rtol=rtol, atol=1e-10 * rtol, root_rtol=max(1e-2 * rtol, 1e-14), solver_name=solver),
                    False,
                )
            rows.append(
                row(
                    f"{solver} rtol={rtol:g}" + (" (package default)" if default else ""),
                    solver,
                    tol.rtol,
                    tol.atol,
                    tol.root_rtol,
                    jnp.float64,
                    tol,
                    default,
                )
            )
    for rtol in cfg["ode_grid32"]:
        if rtol == 1e-6:
            tol, default = Tolerances.for_dtype(jnp.float32), True
        else:
            tol, default = T(rtol=rtol, atol=1e-9, root_rtol=max(1e-2 * rtol, 1e-5)), False
        rows.append(
            row(
                f"Tsit5 float32 rtol={rtol:g}" + (" (package default)" if default else ""),
                "Tsit5",
                tol.rtol,
                tol.atol,
                tol.root_rtol,
                jnp.float32,
                tol,
                default,
            )
        )

    def kov():
        return kovacs(
            alpha=ODE_CASE["alpha"],
            dim=ODE_CASE["dim"],
            protocol="cooling",
            temperature_ratio=0.0,
            temperature_change=ODE_CASE["F"],
            tau_max=2.0,
            engine="sonine",
        )

    k, k_compile, k_s = _timed(kov, max(3, rep // 3))
    kres = {
        "compile_s": k_compile,
        "seconds": k_s,
        "A2": float(k.A2_ini),
        "tau_star": k.extremum["tau"],
        "hump": k.extremum["beta_minus_1"],
    }
    for kk in ("A2", "tau_star", "hump"):
        kres[kk + "_rel_err"] = abs(kres[kk] - ref[kk]) / abs(ref[kk])
    return {
        "case": ODE_CASE,
        "batch": nb,
        "reference": dict(ODE_REFERENCE, **ref, compile_s=ref_compile, seconds=ref_s, batch_seconds=ref_batch),
        "rows": rows,
        "kovacs_default": kres,
    }


# --- output --------------------------------------------------------------------------------------


def _md(header, rows):
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(str(x) for x in r) + " |" for r in rows]
    return "\n".join(out)


def _pm(x, e, nd=5):
    return f"{x:.{nd}f} ± {e:.{nd}f}"


def tables(res):
    """Markdown tables, one per section present in `res`."""
    out = {}
    if "N" in res:
        hdr = ["N", "R", "cost s", "a2_s (raw)", "a2_s (bias-corrected)", "c", "a2 - a2_inf", "c - c_inf"]
        out["N"] = _md(
            hdr,
            [
                [
                    r["particles"],
                    r["realisations"],
                    f"{r['cost_s']:.2f}",
                    _pm(r["a2"], r["a2_err"]),
                    _pm(r["a2_corrected"], r["a2_corrected_err"]),
                    _pm(r["c"], r["c_err"]),
                    f"{r['a2_sys']:+.5f}",
                    f"{r['c_sys']:+.5f}",
                ]
                for r in res["N"]["rows"]
            ],
        )
        f = res["N"]["fits"]
        out["N_fit"] = _md(
            ["quantity", "x_inf (N -> inf)", "b (x = x_inf + b/N)", "chi2/dof"],
            [
                [k, _pm(f[k]["a"], f[k]["a_err"]), f"{f[k]['b']:.3f} ± {f[k]['b_err']:.3f}", f"{f[k]['chi2_dof']:.2f}"]
                for k in ("a2", "a2_corrected", "c")
            ],
        )
    if "R" in res:
        hdr = ["line", "N", "R", "coll/particle", "cost s", "a2_s", "c", "c_err/(2c)"]
        rows = [
            [
                "R",
                r["particles"],
                r["realisations"],
                f"{r['collisions']:g}",
                f"{r['cost_s']:.2f}",
                _pm(r["a2"], r["a2_err"]),
                _pm(r["c"], r["c_err"]),
                f"{r['c_err'] / (2 * r['c']):.1e}",
            ]
            for r in res["R"]["R_rows"]
        ]
        rows += [
            [
                "M",
                r["particles"],
                r["realisations"],
                f"{r['collisions']:g}",
                f"{r['cost_s']:.2f}",
                _pm(r["a2"], r["a2_err"]),
                _pm(r["c"], r["c_err"]),
                f"{r['c_err'] / (2 * r['c']):.1e}",
            ]
            for r in res["R"]["M_rows"]
        ]
        dc = res["R"].get("default_calibration")
        if dc:
            rows.append(
                [
                    "calibrate() default",
                    dc["particles"],
                    dc["realisations"],
                    f"{dc['tau']:g} tau + {dc['relax_tau']:g}",
                    f"{dc['cost_s']:.2f}",
                    _pm(dc["a2"], dc["a2_err"]),
                    _pm(dc["c"], dc["c_err"]),
                    f"{dc['c_err'] / (2 * dc['c']):.1e}",
                ]
            )
        out["R"] = _md(hdr, rows)
    if "dtype" in res:
        d = res["dtype"]
        rows = [
            [
                k,
                f"{d[k]['cost_s']:.2f}",
                f"{d[k]['cpu_s']:.2f}",
                _pm(d[k]["a2"], d[k]["a2_err"]),
                _pm(d[k]["c"], d[k]["c_err"]),
            ]
            for k in ("float32", "float64")
        ]
        rows.append(
            [
                "float64 - float32",
                f"x{d['cost_ratio']:.2f}",
                f"x{d['cpu_ratio']:.2f}",
                f"{d['diff']['a2']['diff']:+.1e} ± {d['diff']['a2']['err']:.1e} ({d['diff']['a2']['sigmas']:+.1f} σ)",
                f"{d['diff']['c']['diff']:+.1e} ± {d['diff']['c']['err']:.1e} ({d['diff']['c']['sigmas']:+.1f} σ)",
            ]
        )
        out["dtype"] = _md(["dtype", "cost s", "CPU s", "a2_s", "c"], rows)
    if "scheme" in res:
        rows = []
        for r in res["scheme"]["rows"]:
            for k in ("lazy", "kicks"):
                p = r[k]
                rows.append(
                    [
                        r["particles"],
                        r["realisations"],
                        k + (f" (N_c = {r['kick_every']})" if k == "kicks" else ""),
                        f"{p['cost_s']:.2f}",
                        _pm(p["a2"], p["a2_err"]),
                        _pm(p["c"], p["c_err"]),
                        "",
                        "",
                    ]
                )
            rows.append(
                [
                    r["particles"],
                    r["realisations"],
                    "kicks - lazy",
                    f"x{r['cost_ratio']:.2f}",
                    f"{r['a2']['diff']:+.5f} ± {r['a2']['err']:.5f}",
                    f"{r['c']['diff']:+.5f} ± {r['c']['err']:.5f}",
                    f"{r['c_rel']:+.1e} ± {r['c_rel_err']:.1e}",
                    f"{kicks_offset(r['particles'], r['kick_every']):+.1e}",
                ]
            )
        out["scheme"] = _md(["N", "R", "scheme", "cost s", "a2_s", "c", "Δc/c", "Δc/c expected"], rows)
    if "ode" in res:
        o = res["ode"]

        def us(x):
            return "-" if not x else f"{x * 1e6:.1f}"

        rows = [
            [
                r["label"],
                r["dtype"],
                f"{r['seconds'] * 1e3:.2f}",
                us(r.get("batch_seconds")),
                f"{r['compile_s']:.2f}",
                f"{r['hump_rel_err']:.1e}",
                f"{r['tau_star_rel_err']:.1e}",
                f"{r['A2_rel_err']:.1e}",
            ]
            for r in o["rows"]
        ]
        k = o["kovacs_default"]
        rows.append(
            [
                "`kovacs(...)` (package default, 201 outputs too)",
                "float64",
                f"{k['seconds'] * 1e3:.2f}",
                "-",
                f"{k['compile_s']:.2f}",
                f"{k['hump_rel_err']:.1e}",
                f"{k['tau_star_rel_err']:.1e}",
                f"{k['A2_rel_err']:.1e}",
            ]
        )
        ref = o["reference"]
        rows.append(
            [
                f"reference: {ref['solver']} rtol={ref['rtol']:g}",
                "float64",
                f"{ref['seconds'] * 1e3:.2f}",
                us(ref.get("batch_seconds")),
                f"{ref['compile_s']:.2f}",
                f"(β*-1 = {ref['hump']:.10e})",
                f"(τ* = {ref['tau_star']:.10f})",
                f"(A2 = {ref['A2']:.10f})",
            ]
        )
        out["ode"] = _md(
            [
                "solver / tolerance",
                "dtype",
                "ms per call",
                f"µs per eval (vmap {o.get('batch', 0)})",
                "compile s",
                "rel err β*-1",
                "rel err τ*",
                "rel err A2",
            ],
            rows,
        )
    if "dtau" in res:
        rs = res["dtau"]["rows"]
        out["dtau"] = _md(
            ["dtau", "outputs", "cost s", "a2_s", "c"],
            [
                [
                    f"{r['dtau']:g}",
                    _n_outputs(r),
                    f"{r['cost_s']:.2f}",
                    _pm(r["a2"], r["a2_err"]),
                    _pm(r["c"], r["c_err"]),
                ]
                for r in rs
            ],
        )
    return out


def _n_outputs(r):
    from granular_jax import theory
    from granular_jax.dsmc import beta1

    Ts = float(theory.steady_temperature(1.0, ALPHA, DIM))
    nu = beta1(DIM) * 2 * math.sqrt(Ts) * math.gamma((DIM + 1) / 2) / math.gamma(DIM / 2)
    t_of_tau = float(theory.t_of_tau(1.0, Ts, ALPHA, DIM))
    return max(1, int(math.ceil(r["collisions"] / nu / (r["dtau"] * t_of_tau))))


# --- figures -------------------------------------------------------------------------------------


def plots(res, outdir):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    written = []

    def save(fig, name):
        fig.tight_layout()
        p = outdir / f"frontier_{name}.png"
        fig.savefig(p, dpi=110)
        plt.close(fig)
        written.append(str(p))

    if "N" in res:
        rows, f = res["N"]["rows"], res["N"]["fits"]
        N = np.array([r["particles"] for r in rows], float)
        fig, ax = plt.subplots(1, 3, figsize=(14, 4.2))
        xs = np.linspace(0, 1.05 / N.min(), 50)
        for k, lab, m in (("a2", "raw", "o"), ("a2_corrected", "bias-corrected", "s")):
            ax[0].errorbar(1 / N, [r[k] for r in rows], [r[k + "_err"] for r in rows], fmt=m, capsize=3, label=lab)
            ax[0].plot(xs, f[k]["a"] + f[k]["b"] * xs, "--", lw=0.8)
        from granular_jax import theory

        ax[0].axhline(float(theory.a2_steady(ALPHA, DIM)), color="k", lw=0.6, label="(1.10), first Sonine")
        ax[0].set(xlabel="1/N", ylabel="$a_{2,s}$", title=f"a2_s vs 1/N at N R = {res['settings']['N_work']}")
        ax[0].legend(fontsize=8)
        ax[1].errorbar(1 / N, [r["c"] for r in rows], [r["c_err"] for r in rows], fmt="o", capsize=3)
        ax[1].plot(xs, f["c"]["a"] + f["c"]["b"] * xs, "--", lw=0.8, label=f"fit: b = {f['c']['b']:.3f}")
        ax[1].set(xlabel="1/N", ylabel="c  ($T_s = c\\,\\xi^{4/3}$)", title="c vs 1/N")
        ax[1].legend(fontsize=8)
        cost = [r["cost_s"] for r in rows]
        Ns = np.geomspace(N.min() / 1.2, N.max() * 1.2, 30)
        ax[2].plot(Ns, abs(f["a2"]["b"]) / Ns, "-", color="C0", label="a2 raw: systematic |b|/N (fit)")
        ax[2].plot(
            Ns, abs(f["a2_corrected"]["b"]) / Ns, "-", color="C2", label="a2 bias-corrected: residual |b|/N (fit)"
        )
        ax[2].plot(Ns, abs(f["c"]["b"]) / f["c"]["a"] / Ns, "-", color="C1", label="c: relative systematic |b|/(c N)")
        ax[2].plot(N, [r["a2_err"] for r in rows], "o--", color="C0", mfc="none", label="a2: statistical error")
        ax[2].plot(
            N,
            [r["c_err"] / f["c"]["a"] for r in rows],
            "s--",
            color="C1",
            mfc="none",
            label="c: relative statistical error",
        )
        ax[2].set(
            xscale="log",
            yscale="log",
            xlabel="N (at N R = %d)" % res["settings"]["N_work"],
            ylabel="error",
            title="systematic vs statistical, cost %.1f-%.1f s each" % (min(cost), max(cost)),
        )
        ax[2].legend(fontsize=7)
        save(fig, "N")

    if "R" in res:
        fig, ax = plt.subplots(1, 2, figsize=(11, 4.2))
        for k, title in (("a2_err", "statistical error of a2_s"), ("c_err", "c error in β-1: δc/(2c)")):
            a = ax[0] if k == "a2_err" else ax[1]
            for name, m in (("R_rows", "o"), ("M_rows", "s")):
                rows = res["R"][name]
                y = [r[k] / (2 * r["c"]) if k == "c_err" else r[k] for r in rows]
                lab = (
                    "realisations R (N = 256, 40 coll./particle)"
                    if name == "R_rows"
                    else f"measured length (R = {rows[0]['realisations']})"
                )
                a.plot([r["cost_s"] for r in rows], y, m + "-", label=lab)
                for r, yy in zip(rows, y):
                    a.annotate(
                        f"R={r['realisations']}" if name == "R_rows" else f"{r['collisions']:g} c/p",
                        (r["cost_s"], yy),
                        fontsize=7,
                        xytext=(3, 3),
                        textcoords="offset points",
                    )
            dc = res["R"].get("default_calibration")
            if dc:
                y = dc["a2_err"] if k == "a2_err" else dc["c_err"] / (2 * dc["c"])
                a.plot([dc["cost_s"]], [y], "*", ms=12, color="k", label="calibrate() defaults (R=256, 50 τ)")
            rows = res["R"]["R_rows"]
            c0 = rows[0]["cost_s"]
            y0 = rows[0][k] / (2 * rows[0]["c"]) if k == "c_err" else rows[0][k]
            cs = np.geomspace(c0, max(r["cost_s"] for r in res["R"]["R_rows"] + res["R"]["M_rows"]) * 2, 20)
            a.plot(cs, y0 * np.sqrt(c0 / cs), ":", color="gray", label="∝ cost$^{-1/2}$")
            if k == "c_err":
                a.axhline(1.2166e-3, color="r", lw=0.7, label="Sonine hump β*-1, α=0.3, F=0.01")
            a.set(xscale="log", yscale="log", xlabel="cost (s, wall, after compilation)", ylabel="error", title=title)
            a.legend(fontsize=7)
        save(fig, "realisations")

    if "dtype" in res:
        d = res["dtype"]
        fig, ax = plt.subplots(1, 3, figsize=(12, 3.8))
        for i, k in enumerate(("a2", "c")):
            ax[i].errorbar(
                [0, 1],
                [d["float32"][k], d["float64"][k]],
                [d["float32"][k + "_err"], d["float64"][k + "_err"]],
                fmt="o",
                capsize=4,
            )
            ax[i].set_xticks([0, 1], ["float32", "float64"])
            ax[i].set_xlim(-0.5, 1.5)
            ax[i].set(ylabel=k, title=f"{k}: Δ = {d['diff'][k]['diff']:+.1e} ± {d['diff'][k]['err']:.1e}")
        for name, m in (("float32", "o"), ("float64", "s")):
            ax[2].plot([d[name]["cost_s"]], [d[name]["a2_err"]], m, color="C0", label=f"a2 stat. err, {name}")
            ax[2].plot(
                [d[name]["cost_s"]], [d[name]["c_err"] / d[name]["c"]], m, color="C1", label=f"c rel. stat. err, {name}"
            )
        ax[2].axhline(abs(d["diff"]["a2"]["diff"]), color="C0", ls=":", label="|a2(f64) - a2(f32)|")
        ax[2].axhline(abs(d["diff"]["c"]["diff"]) / d["float32"]["c"], color="C1", ls=":", label="|Δc| / c")
        ax[2].set(
            yscale="log", xlabel="cost (s)", ylabel="error", title=f"cost ratio f64/f32 = {d['cost_ratio']:.2f} (wall)"
        )
        ax[2].legend(fontsize=7)
        save(fig, "dtype")

    if "scheme" in res:
        rows = res["scheme"]["rows"]
        fig, ax = plt.subplots(1, 2, figsize=(10, 3.8))
        x = np.arange(len(rows))
        ax[0].errorbar(
            x,
            [r["c_rel"] for r in rows],
            [r["c_rel_err"] for r in rows],
            fmt="o",
            capsize=4,
            label="measured (kicks - lazy) / lazy",
        )
        ax[0].plot(
            x,
            [kicks_offset(r["particles"], r["kick_every"]) for r in rows],
            "x",
            ms=9,
            label="expected (N_c+1)(1-α²)/(dN)",
        )
        ax[0].axhline(0, color="k", lw=0.5)
        ax[0].set_xticks(x, [f"N={r['particles']}, R={r['realisations']}\nN_c={r['kick_every']}" for r in rows])
        ax[0].set(ylabel="Δc / c", title="c under the paper's kicks")
        ax[0].legend(fontsize=7)
        for i, r in enumerate(rows):
            ax[1].plot(
                [r["lazy"]["cost_s"]],
                [r["lazy"]["c_err"] / r["lazy"]["c"]],
                "o",
                color=f"C{i}",
                label=f"lazy, N={r['particles']}: stat. error",
            )
            ax[1].errorbar(
                [r["kicks"]["cost_s"]],
                [abs(r["c_rel"])],
                [r["c_rel_err"]],
                fmt="s",
                capsize=3,
                color=f"C{i}",
                label=f"kicks, N={r['particles']}: offset from lazy",
            )
        ax[1].set(
            xscale="log",
            yscale="log",
            xlabel="cost (s)",
            ylabel="relative error of c",
            title="kicks: systematic offset vs lazy's statistical error",
        )
        ax[1].legend(fontsize=7)
        save(fig, "scheme")

    if "dtau" in res:
        rows = res["dtau"]["rows"]
        fig, ax = plt.subplots(1, 1, figsize=(5.5, 4))
        ax.plot([r["cost_s"] for r in rows], [r["a2_err"] for r in rows], "o-", label="a2 stat. err")
        ax.plot([r["cost_s"] for r in rows], [r["c_err"] / r["c"] for r in rows], "s-", label="c rel. stat. err")
        for r in rows:
            ax.annotate(
                f"dτ={r['dtau']:g}", (r["cost_s"], r["a2_err"]), fontsize=7, xytext=(3, 3), textcoords="offset points"
            )
        ax.set(
            yscale="log",
            xlabel="cost (s)",
            ylabel="error",
            title="output interval dτ (N=256, R=256, 40 coll./particle)",
        )
        ax.legend(fontsize=7)
        save(fig, "output")

    if "ode" in res:
        o = res["ode"]
        batched = bool(o.get("batch")) and all(r.get("batch_seconds") for r in o["rows"])
        xkeys = [("seconds", 1e3, "wall per call (ms, after compilation)")]
        if batched:
            xkeys.append(("batch_seconds", 1e6, f"wall per evaluation in a vmap of {o['batch']} (µs)"))
        fig, axes = plt.subplots(len(xkeys), 3, figsize=(15, 4.3 * len(xkeys)), squeeze=False)
        floor = 1e-17
        groups = {}
        for r in o["rows"]:
            groups.setdefault(r["solver"] + ("" if r["dtype"] == "float64" else " float32"), []).append(r)
        for row_i, (xk, scale, xlabel) in enumerate(xkeys):
            ax = axes[row_i]
            for i, (k, title) in enumerate(
                (("hump_rel_err", "hump height β*-1"), ("tau_star_rel_err", "τ*"), ("A2_rel_err", "A2 = a2(t_w)/a2_s"))
            ):
                for j, (g, rs) in enumerate(groups.items()):
                    xs = [r[xk] * scale for r in rs]
                    ys = [max(r[k], floor) for r in rs]
                    ax[i].plot(xs, ys, "o-", color=f"C{j}", label=g)
                    for r, x, y in zip(rs, xs, ys):
                        ax[i].annotate(
                            f"{r['rtol']:.0e}", (x, y), fontsize=6, xytext=(2, 2), textcoords="offset points"
                        )
                        if r["default"]:
                            ax[i].plot([x], [y], "*", ms=14, mfc="none", color="k")
                if xk == "seconds":
                    kd = o["kovacs_default"]
                    ax[i].plot(
                        [kd["seconds"] * 1e3],
                        [max(kd[k], floor)],
                        "D",
                        color="k",
                        mfc="none",
                        label="kovacs() default (+201 outputs)",
                    )
                ax[i].set(
                    xscale="log",
                    yscale="log",
                    xlabel=xlabel,
                    ylabel="relative error vs Dopri8 rtol 1e-13",
                    title=title + ("" if row_i == 0 else " (batched)"),
                )
            ax[0].legend(fontsize=7, title="☆ package default", title_fontsize=7)
        save(fig, "ode")
    return written


# --- main ----------------------------------------------------------------------------------------


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="tiny sizes (N = 32, R = 32), seconds")
    p.add_argument("--sections", default=",".join(SECTIONS), help=f"comma-separated subset of {','.join(SECTIONS)}")
    p.add_argument(
        "--json",
        default=None,
        metavar="FILE",
        help="write everything (default run: benchmarks/results/frontier.json; --quick: none)",
    )
    p.add_argument("--plots", default=None, metavar="DIR", help="figure folder (default docs/figures; --quick: none)")
    p.add_argument("--no-plots", action="store_true")
    p.add_argument("--from-json", default=None, metavar="FILE", help="redraw from a saved run, measure nothing")
    p.add_argument(
        "--update",
        default=None,
        metavar="FILE",
        help="measure --sections only and merge them into this saved run (written back to it)",
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--repeat",
        type=int,
        default=None,
        help="time each DSMC point this many times, keep the fastest (default 2; --quick 1)",
    )
    a = p.parse_args(argv)
    import granular_jax

    granular_jax.use_all_cores()  # one CPU device per core (before any JAX computation)
    sections = [s for s in a.sections.split(",") if s]
    bad = set(sections) - set(SECTIONS)
    if bad:
        p.error(f"unknown sections {sorted(bad)}; choose from {SECTIONS}")
    if a.from_json:
        res = json.loads(Path(a.from_json).read_text())
    else:
        cfg = QUICK if a.quick else DEFAULT
        t0 = time.perf_counter()
        load0 = os.getloadavg()
        res = {"settings": dict(cfg, alpha=ALPHA, dim=DIM, seed=a.seed, quick=a.quick, sections=sections)}
        repeat = a.repeat if a.repeat is not None else (1 if a.quick else 2)
        res["settings"]["repeat"] = repeat
        P = Points(seed=a.seed, repeat=repeat)
        timings = {}
        dsmc = [
            (name, fn)
            for name, fn in (
                ("N", section_N),
                ("R", section_R),
                ("scheme", section_scheme),
                ("dtau", section_dtau),
                ("dtype", section_dtype),
            )
            if name in sections
        ]
        if dsmc:
            ts = time.perf_counter()
            for _name, fn in dsmc:  # plan
                fn(P, cfg)
            P.measure()  # every point `repeat` times, round-robin
            for name, fn in dsmc:
                res[name] = fn(P, cfg)
            timings["dsmc"] = time.perf_counter() - ts
        if "ode" in sections:
            ts = time.perf_counter()
            res["ode"] = section_ode(cfg)
            timings["ode"] = time.perf_counter() - ts
        import jax

        cond = {
            "cpus": os.cpu_count(),
            "backend": jax.default_backend(),
            "load_before": load0,
            "load_after": os.getloadavg(),
            "wall_s": time.perf_counter() - t0,
            "section_wall_s": timings,
            "cpu_s": time.process_time(),
            "sections": sections,
            "date_utc": time.strftime("%Y-%m-%d %H:%M", time.gmtime()),
        }
        if a.update:  # keep the other sections of a saved run, with their own conditions
            old = json.loads(Path(a.update).read_text())
            prev = old.get("conditions_by_run", [old["conditions"]] if "conditions" in old else [])
            old.update({k: v for k, v in res.items() if k != "settings"})
            old["settings"].update({k: v for k, v in res["settings"].items() if k in ("repeat", "sections")})
            res = old
            res["conditions_by_run"] = prev + [cond]
        res["conditions"] = cond
        json_path = (
            a.json
            if a.json is not None
            else (a.update if a.update else (None if a.quick else str(ROOT / "benchmarks/results/frontier.json")))
        )
        if json_path:
            Path(json_path).parent.mkdir(parents=True, exist_ok=True)
            Path(json_path).write_text(json.dumps(res, indent=1))
    tab = tables(res)
    c = res.get("conditions", {})
    if c:
        for cc in res.get("conditions_by_run", [c]):
            print(
                f"frontier ({'quick' if res['settings'].get('quick') else 'default'}), sections "
                f"{','.join(cc.get('sections', SECTIONS))}: {cc['cpus']} CPUs ({cc['backend']}), load "
                f"{cc['load_before'][0]:.2f} -> {cc['load_after'][0]:.2f}, wall {cc['wall_s']:.0f} s, "
                f"process CPU {cc['cpu_s']:.0f} s"
            )
    for name, t in tab.items():
        print(f"\n### {name}\n\n{t}")
    plot_dir = a.plots if a.plots is not None else (None if (a.quick or a.no_plots) else str(ROOT / "docs/figures"))
    if plot_dir and not a.no_plots:
        res["figures"] = plots(res, plot_dir)
        print("\nfigures: " + ", ".join(res["figures"]))
    res["tables"] = tab
    return res


if __name__ == "__main__":
    main()
