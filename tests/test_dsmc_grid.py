"""Outputs on a grid of collisions per particle s = 2 x accepted collisions / N (DSMC only)."""

import json
import math

import jax
import numpy as np
import pytest

from granular_jax.cli import main
from granular_jax.dsmc import io, run_programme
from granular_jax.kovacs import run_programme as run_theory
from granular_jax.programme import Drive, Duration, Maxwellian, Programme, ProgrammeError, Stage, kovacs_programme

CAL = {"c": 0.9, "c_err": 1e-3, "a2_steady": 0.06, "a2_steady_err": 1e-3}


def _run(prog, R=6, chunk=20000, devices=None, out=None, N=64):
    return run_programme(
        prog,
        alpha=0.3,
        dim=2,
        particles=N,
        realisations=R,
        key_seed=4,
        calibration=CAL,
        progress=False,
        chunk=chunk,
        devices=devices,
        out=out,
    )


def test_outputs_sit_exactly_on_the_s_grid_and_do_not_depend_on_chunks_or_devices(tmp_path):
    p = kovacs_programme("cooling", 0.0, temperature_change=0.1, s_max=3.0, n_outputs=7, relax_tau=1.0)
    f = tmp_path / "s.npz"
    ref = _run(p, out=f)
    run = io.load_run(f)
    s = run["stage2_s"]  # (R, K): every realisation exactly at s_k (64 particles: counts 0, 16, ..., 96)
    np.testing.assert_array_equal(s, np.broadcast_to(np.linspace(0, 3, 7), s.shape))
    t = run["stage2_t"]  # (R, K): each realisation's own physical time at s_k
    assert t.shape == s.shape and np.all(np.diff(t, axis=1) > 0) and np.all(t[:, 0] == 0)
    assert np.all(np.std(t[:, 1:], axis=0) > 0)  # realisations reach s_k at different times
    assert ref.meta["output_grid"] == "s"
    # tau of (1.18) in the final drive (T_s = F = 0.1): the mean over realisations of each one's own tau
    from granular_jax import theory

    np.testing.assert_allclose(ref.tau, t.mean(axis=0) * float(theory.zeta0(0.3, 2)) * math.sqrt(0.1) / 2)
    # pausing every 7 candidates (mid-way between count stops) and two devices change nothing
    small = _run(p, chunk=7)
    np.testing.assert_array_equal(small.T, ref.T)
    np.testing.assert_array_equal(small.a2, ref.a2)
    if len(jax.devices()) >= 2:
        shard = _run(p, devices=jax.devices()[:2])
        np.testing.assert_array_equal(shard.T, ref.T)
    # realisation r's outputs do not depend on how many realisations run (2 against 4 x 2 = 8)
    ref8 = tmp_path / "s8.npz"
    _run(p, R=8, out=ref8)
    run = io.load_run(ref8)
    f2 = tmp_path / "s2.npz"
    _run(p, R=2, out=f2)
    np.testing.assert_array_equal(io.load_run(f2)["stage2_T"], run["stage2_T"][:2])
    np.testing.assert_array_equal(io.load_run(f2)["stage2_t"], run["stage2_t"][:2])


def test_free_cooling_rate_per_collision_on_the_s_grid():
    # No drive: between outputs on the s grid every realisation has had exactly N ds / 2 collisions.
    # -d ln T / ds per realisation (over s = 2..4, where a2 is near a2_HCS) against the first-Sonine rate
    # (1 - alpha^2)/d x (1 + 3 a2/16)/(1 - a2/16) at the measured, bias-corrected a2 of the interval:
    # within 4 standard errors of the mean slope plus 1% (the form's accuracy and O(1/N) at N = 512).
    from granular_jax.dsmc.observables import bias_corrected_a2
    from granular_jax.dsmc.run import execute
    from granular_jax.dsmc.runner import Runner

    N, R, alpha, d = 512, 48, 0.3, 2
    prog = Programme(
        Maxwellian(1.0),
        (Stage(Drive(0.0), Duration(s=4.0), outputs=(0.0, 2.0, 3.0, 4.0), output_unit="s", name="cool"),),
    )
    r = Runner(alpha=alpha, dim=d, particles=N, realisations=R, seed=8, progress=False)
    rec = execute(prog, r, None)[0]
    np.testing.assert_array_equal(rec["s"], np.broadcast_to([0.0, 2.0, 3.0, 4.0], (R, 4)))
    T = rec["T"]
    slope = -np.log(T[:, 3] / T[:, 1]) / 2
    a2 = float(bias_corrected_a2(rec["a2"][:, 1:].mean(), d, N))
    # the first-Sonine form with the finite-N factor N/(N - 1) of pairs about the centre of mass (as
    # test_dsmc_physics._check_cool); allowance 3e-3 (neglected a2^2, a3 terms) + 1/N (other O(1/N) effects)
    lam = (1 - alpha**2) / d * (1 + 3 * a2 / 16) / (1 - a2 / 16) * N / (N - 1)
    se = slope.std(ddof=1) / math.sqrt(R)
    assert abs(slope.mean() - lam) < 4 * se + (3e-3 + 1 / N) * lam, (slope.mean(), se, lam, a2)
    # and the exact bookkeeping: the drop of T equals the counted loss (1 - alpha^2)/4 sum (g.sigma)^2 2/(d N),
    # to float32 rounding (10 eps of T)
    pred = (1 - alpha**2) / 4 * rec["gs2"][:, 1:] * 2 / (d * N)
    eps = float(np.finfo(np.float32).eps)
    assert np.all(np.abs(-np.diff(T, axis=1) - pred) < 10 * eps * T[:, :-1])


def test_s_grid_validation_and_engines():
    with pytest.raises(ProgrammeError, match="Duration"):
        Stage(Drive(1.0), Duration(tau=1.0), outputs=(0.0, 1.0), output_unit="s")
    with pytest.raises(ProgrammeError, match="outputs in s"):
        Stage(Drive(1.0), Duration(s=1.0), outputs=(0.0, 1.0))
    with pytest.raises(ProgrammeError, match="past the stage's end"):
        Stage(Drive(1.0), Duration(s=1.0), outputs=(0.0, 2.0), output_unit="s")
    with pytest.raises(ProgrammeError, match="exactly one"):
        Duration(t=1.0, s=1.0)
    with pytest.raises(ProgrammeError, match="s-max"):
        kovacs_programme("cooling", 0.0, temperature_change=0.1, s_max=0.0)
    p = kovacs_programme("cooling", 0.0, temperature_change=0.1, s_max=2.0, n_outputs=5)
    with pytest.raises(ProgrammeError, match="dsmc engine"):
        run_theory(p, alpha=0.3, dim=2, engine="sonine")


def test_cli_s_max(capsys, monkeypatch):
    monkeypatch.setenv("GRANULAR_JAX_CACHE", "")
    argv = (
        "kovacs --alpha 0.3 --engine dsmc --particles 32 --realisations 4 --temperature-change 0.1 --s-max 1 "
        "--outputs 3 --calibration-realisations 4 --calibration-tau 1 --no-progress --json"
    ).split()
    assert main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["output_grid"] == "s" and out["collisions_per_particle"] == [0.0, 0.5, 1.0]
    assert len(out["tau"]) == 3 and out["tau"][0] == 0 and out["tau"][2] > out["tau"][1] > 0
    assert main(["kovacs", "--alpha", "0.3", "--engine", "sonine", "--s-max", "1", "--json"]) == 2
    assert "dsmc" in capsys.readouterr().err


def test_s_grid_samples_at_collisions_so_its_steady_T_is_lower_by_order_1_over_N():
    # docs/dsmc.md: an s output is the state right after a collision (which has just removed about
    # 2 (1 - alpha^2)/(d N) of T), at a rate-weighted moment; a time grid samples at random moments.
    # Measured with this test's settings (N = 16, 2048 realisations, seed 5, drive from c = 0.9):
    # -1.26% +- 0.17% (x N = -0.20); with the calibrated c instead, -1.63% +- 0.16%. Asserted: the offset
    # is resolved (beyond 4 standard errors) and of order 1/N (|offset| N between 0.05 and 1).
    from granular_jax.dsmc.run import execute
    from granular_jax.dsmc.runner import Runner
    from granular_jax.programme import SteadyState

    N, R, a, K = 16, 2048, 0.3, 80

    def mean_T(stage):
        r = Runner(alpha=a, dim=2, particles=N, realisations=R, seed=5, progress=False)
        rec = execute(Programme(SteadyState(1.0, 3.0), (stage,)), r, CAL["c"])[-1]
        return rec["T"][:, 1:].mean(axis=1), rec

    Tt, rt = mean_T(Stage(Drive(1.0), Duration(tau=20.0), outputs=tuple(np.linspace(0, 20, K))))
    s_end = float(np.mean(rt["s"][:, -1]))
    Ts, _ = mean_T(Stage(Drive(1.0), Duration(s=s_end), outputs=tuple(np.linspace(0, s_end, K)), output_unit="s"))
    off = Ts.mean() / Tt.mean() - 1
    err = math.hypot(Ts.std(ddof=1) / Ts.mean(), Tt.std(ddof=1) / Tt.mean()) / math.sqrt(R)
    assert off < -4 * err, (off, err)
    assert 0.05 < abs(off) * N < 1.0, (off, err)
