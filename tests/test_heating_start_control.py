"""scripts/heating_start_control.py on a tiny R = infinity heating run: T(t_w) - F regressed out of each output.

At t_w the adjusted T is F in every realisation (the regression's coefficient is 1 there: T(t_w) is its own
control), so beta - 1 is 0 there with only the calibration's error; at early times the control removes most
of the variance (the kick's spread of T(t_w) dominates it), and its weight decays as T relaxes."""

import sys
from pathlib import Path

import numpy as np
import pytest

from granular_jax.cli import main

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
from heating_start_control import analyse  # noqa: E402


@pytest.fixture(scope="module")
def heating_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("heat") / "heat.npz"
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("GRANULAR_JAX_CACHE", "")
        argv = (
            "kovacs --engine dsmc --alpha 0.8 --protocol heating --particles 64 --realisations 256 --tau-max 1 "
            "--outputs 11 --calibration-realisations 64 --calibration-tau 2 --no-progress --json"
        ).split()
        assert main([*argv, "--out", str(out)]) == 0
    return str(out)


def test_the_start_control_fixes_t_w_and_removes_the_early_spread(heating_run, capsys):
    capsys.readouterr()
    r = analyse(heating_run, n_boot=10)
    b, left = np.asarray(r["b"]), np.asarray(r["variance_left"])
    assert r["realisations"] == 256 and r["F"] == 2.0
    assert b[0] == pytest.approx(1.0, abs=1e-6) and left[0] < 1e-8  # T(t_w) is its own control
    assert abs(r["beta_minus_1_start_controlled"][0]) < 1e-6
    # tau = 0.1: T still remembers T(t_w) (b ~ 0.7 at alpha = 0.8 in the 98304-realisation run); with 256
    # realisations b's standard error is ~0.05, so 0.4 < b < 1 and less than half the variance left hold
    # with a wide margin, and b falls with tau (0.05 at tau = 1 in the large run)
    assert 0.4 < b[1] < 1.0 and left[1] < 0.5
    assert b[-1] < b[1]
    # the adjusted errors are smaller where the control bites
    assert r["beta_minus_1_err_start_controlled"][1] < r["beta_minus_1_err"][1]
    # the package's default regresses the start jointly with the noises: the same fixed start and the same
    # gain (joint and sequential regressions differ only by the controls' small sample correlation)
    pkg, seq = np.asarray(r["beta_minus_1_err_package"]), np.asarray(r["beta_minus_1_err_start_controlled"])
    assert abs(r["beta_minus_1_package"][0]) < 1e-6
    assert np.all(np.abs(pkg[1:] / seq[1:] - 1) < 0.1), pkg[1:] / seq[1:]


def test_the_run_itself_uses_the_start_control(heating_run, capsys):
    from granular_jax.dsmc.io import load_run

    res = load_run(heating_run)["header"]["result"]
    assert "start" in res["control_variates"]
    assert res["T_variance_factor"][0] < 1e-8  # T(t_w) is its own control: nothing left at t_w


def test_pooled_statistics_of_the_saved_run_is_the_runs_own(heating_run):
    """A saved heating run read back (`pooled_statistics`, as fit-b and the scripts do) gives the curve the run
    reported, start control included; without it (start_control=False) the early errors are larger."""
    from granular_jax.dsmc.ensemble import pooled_statistics
    from granular_jax.dsmc.io import load_run

    res = load_run(heating_run)["header"]["result"]
    _, st, _ = pooled_statistics([heating_run], n_boot=10)
    np.testing.assert_allclose(st["beta_minus_1"], res["beta_minus_1"], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(st["beta_minus_1_err"], res["beta_minus_1_err"], rtol=1e-12, atol=1e-15)
    _, plain, _ = pooled_statistics([heating_run], n_boot=10, start_control=False)
    assert plain["beta_minus_1_err"][1] > st["beta_minus_1_err"][1]
