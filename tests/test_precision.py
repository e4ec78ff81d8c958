"""Importing the package changes no JAX configuration; its entry points compute in float64 regardless.

Run in fresh subprocesses (a pytest session may have imported JAX in any mode): the state a user's process
is in after `import granular_jax`.
"""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

# One fresh process for the three checks (a user's process: nothing switched before the import).
_CHILD = r"""
import json, jax, jax.numpy as jnp, numpy as np
import granular_jax, granular_jax.dsmc, granular_jax.dsmc.run, granular_jax.fit
import granular_jax.figures, granular_jax.sweep, granular_jax.cli
out = {"import": [bool(jax.config.jax_enable_x64), str(jnp.ones(3).dtype), str(jnp.asarray(0.1).dtype)]}
from granular_jax import theory, sonine
a = 0.3; d = 2
x = theory.a2_steady(a, d)
# (1.10) written out in numpy float64
ref = 16 * (1 - a) * (1 - 2 * a * a) / (73 + 56 * d - 24 * d * a - 105 * a + 30 * (1 - a) * a * a)
m = sonine.SonineModel.from_alpha(a, d)
sol = sonine.solve_rescaled(m, np.array([1.5, 0.0]), np.linspace(0.0, 2.0, 5))
out["sonine"] = dict(x64_after=bool(jax.config.jax_enable_x64), dtype=str(np.asarray(x).dtype), x=float(x), ref=ref,
    sol_dtype=str(np.asarray(sol).dtype), model_dtype=str(np.asarray(m.zeta0).dtype), kind=type(x).__name__)
from granular_jax.dsmc.measure import steady
from granular_jax.dsmc.runner import Runner
st = steady(alpha=0.5, dim=2, particles=32, realisations=4, tau=0.5, relax_tau=0.5, dtype="float64")
R = Runner(alpha=0.5, dim=2, particles=16, realisations=2, dtype="float64")
R.init_velocities()
out["dsmc"] = dict(x64=bool(jax.config.jax_enable_x64), state=str(R.state.vs.dtype),
    v=str(np.asarray(R.velocities()).dtype), a2=type(st["a2"]).__name__)
print(json.dumps(out))
"""


@pytest.fixture(scope="module")
def child():
    p = subprocess.run([sys.executable, "-c", _CHILD], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-3000:]
    return json.loads(p.stdout.strip().splitlines()[-1])


def test_import_leaves_x64_off_and_user_float32_code_unchanged(child):
    assert child["import"] == [False, "float32", "float32"]


def test_theory_and_sonine_give_float64_without_a_global_switch(child):
    """The first-Sonine a2_s of (1.10) in float64 (against its value written out in numpy), and the Sonine
    ODE (1.17) integrated in float64 (a float32 solve would agree to ~1e-7 only); x64 is still off after."""
    r = child["sonine"]
    assert r["x64_after"] is False
    assert r["dtype"] == "float64" and r["kind"] == "ndarray"
    assert r["x"] == pytest.approx(r["ref"], rel=1e-14)
    assert r["sol_dtype"] == "float64" and r["model_dtype"] == "float64"


def test_float64_dsmc_runs_in_float64_without_a_global_switch(child):
    assert child["dsmc"] == {"x64": False, "state": "float64", "v": "float64", "a2": "float"}


def test_float64_rules():
    """Inside the user's own trace (x64 off) the function runs in the user's precision; in x64 mode it is
    called as it is; otherwise the result comes back as numpy float64."""
    import jax
    import jax.numpy as jnp

    from granular_jax import theory
    from granular_jax.precision import float64, x64_enabled

    assert not x64_enabled()
    host = theory.zeta0(0.3, 2)
    assert isinstance(host, np.ndarray) and host.dtype == np.float64
    traced = jax.jit(lambda a: theory.zeta0(a, 2))(jnp.float32(0.3))
    assert traced.dtype == jnp.float32
    # constants inside the user's own trace: the user's precision too (no x64 switch mid-trace)
    const = jax.jit(lambda x: x * theory.zeta0(0.9))(jnp.float32(1.0))
    assert const.dtype == jnp.float32
    np.testing.assert_allclose(np.asarray(const), theory.zeta0(0.9), rtol=1e-6)
    np.testing.assert_allclose(np.asarray(traced), host, rtol=1e-6)
    with jax.enable_x64(True):
        inside = theory.zeta0(0.3, 2)
        assert isinstance(inside, jax.Array) and inside.dtype == jnp.float64

    @float64
    def pair():
        return {"a": jnp.asarray(1.0) / 3, "n": 3}

    out = pair()
    assert out["n"] == 3 and isinstance(out["a"], np.ndarray) and out["a"].dtype == np.float64
    assert not x64_enabled()


def test_the_public_api_wears_float64():
    """Every public function of the modules users call with host values is an x64-scoped entry point, but for
    an explicit list of those that compute nothing in JAX (or are kernels, traced inside an entry point)."""
    import inspect

    from granular_jax import (
        figures,
        fit,
        interpreter,
        kovacs,
        mpemba,
        optimal_window,
        sonine,
        sweep,
        theory,
        thermostat_theory,
    )
    from granular_jax.dsmc import calibration, run
    from granular_jax.dsmc.bench import bench
    from granular_jax.dsmc.runner import Runner
    from granular_jax.sonine_engine import SonineEngine

    no_jax = {  # numpy/Python only, classes, constants, or kernels
        "theory": {"ALPHA_C", "t_of_tau_traced"},  # t_of_tau_traced: a kernel, traced inside an entry point
        "sonine": {"SonineModel", "BathModel", "Tolerances", "physical_rhs", "rescaled_rhs", "bath_rescaled_rhs"},
        "thermostat_theory": {"Coefficients", "hump", "hump_extremum"},  # numpy only
        "kovacs": {"check_alpha", "check_dim", "SUPPORTED_DIMS"},
        "fit": {"BFit", "default_window"},
        "sweep": {"SweepSpec", "load_sweep", "SweepError", "point_id"},
        "calibration": {"CALIBRATION_SEED", "DEFAULTS", "realisations_for_run"},
        "run": set(),
        "figures": set(),
        "interpreter": {"settle_drive", "span_of"},  # host arithmetic on floats
        "mpemba": {"MpembaResult", "relaxation_programme", "crossing_time", "check_state", "default_t_max"},
        "optimal_window": set(),
    }
    missing = []
    modules = (theory, sonine, kovacs, fit, sweep, figures, calibration, run, interpreter, mpemba, optimal_window)
    for mod in modules + (thermostat_theory,):
        name = mod.__name__.rsplit(".", 1)[-1]
        for attr in mod.__all__:
            obj = getattr(mod, attr)
            if attr in no_jax[name] or not callable(obj):
                continue
            if not getattr(obj, "__float64__", False):
                missing.append(f"{mod.__name__}.{attr}")
    assert getattr(sonine.SonineModel.from_alpha, "__float64__", False)
    assert getattr(bench, "__float64__", False)
    assert getattr(SonineEngine.__init__, "__float64__", False)  # its methods run inside run_stages' scope
    for attr, fn in inspect.getmembers(Runner, inspect.isfunction):
        if not attr.startswith("_") or attr == "__init__":
            if not getattr(fn, "__float64__", False):
                missing.append(f"Runner.{attr}")
    assert not missing, missing
