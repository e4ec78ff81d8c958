"""DSMC driving programmes: reproducibility, compile counts, save/load, the Kovacs hump (small)."""

import math

import numpy as np
import pytest

from granular_jax import theory
from granular_jax.dsmc import engine, io, run_programme
from granular_jax.dsmc.run import execute
from granular_jax.dsmc.runner import EngineGuardError, Runner
from granular_jax.programme import (
    Drive,
    Duration,
    Maxwellian,
    Programme,
    ProgrammeError,
    RescaleTo,
    SavedState,
    Stage,
    SteadyState,
    TemperatureCrossing,
    kovacs_programme,
)

CAL = {"c": 0.72, "c_err": 0.0, "a2_steady": 0.06, "a2_steady_err": 0.0}  # a fixed "calibration" for mechanics tests


def _crossing_programme():
    return Programme(
        SteadyState(T_s=1.0, relax_tau=0.5),
        (
            Stage(Drive(0.2), TemperatureCrossing(0.6), action=RescaleTo(0.6), name="window"),
            Stage(Drive(0.6), Duration(tau=0.3), outputs=(0.0, 0.1, 0.2, 0.3), name="final"),
        ),
    )


def _records(prog, R, chunk=20000, seed=4, scheme="lazy"):
    r = Runner(alpha=0.3, dim=2, particles=32, realisations=R, seed=seed, chunk=chunk, progress=False, scheme=scheme)
    return execute(prog, r, CAL["c"])


def _assert_same_realisations(a, b, k):
    """Every stage's per-realisation records of realisations 0..k-1 bit-identical: outputs (T, a2, s, gs2),
    the stage-end (crossing) times and the a2 at the stage start."""
    assert len(a) == len(b)
    for ra, rb in zip(a, b):
        np.testing.assert_array_equal(ra["t"], rb["t"])
        for key in ("T", "a2", "s", "gs2", "t_end", "a2_start"):
            np.testing.assert_array_equal(ra[key][:k], rb[key][:k], err_msg=f"{ra['name']}: {key}")


@pytest.mark.parametrize("scheme", ["lazy", "kicks"])
def test_reproducible_and_independent_of_ensemble_size_and_chunk(scheme):
    # Realisations 0..k (k + 1 = 3) of a programme that does not read the ensemble (relaxation, a crossing
    # window with a per-realisation rescale, a final stage with outputs), under each noise scheme:
    # bit-identical for the same seed twice, for chunk sizes 20000 and 97 (a chunk boundary is a pure
    # pause), and when 4(k + 1) = 12 realisations run (under "kicks" the kick clock is per realisation).
    prog = _crossing_programme()
    assert not prog.reads_ensemble
    k1 = 3
    a = _records(prog, k1, scheme=scheme)
    _assert_same_realisations(a, _records(prog, k1, scheme=scheme), k1)  # same seed twice
    _assert_same_realisations(a, _records(prog, k1, chunk=97, scheme=scheme), k1)  # chunk size
    _assert_same_realisations(a, _records(prog, 4 * k1, scheme=scheme), k1)  # k+1 vs 4(k+1) realisations
    final = a[-1]
    assert final["T"].shape == (k1, 4) and np.all(a[1]["t_end"] > 0)  # outputs taken, crossings happened
    # every realisation starts the final stage exactly at T = 0.6 (rescaled at its own crossing), with the
    # a2 it had at its crossing (the rescale is a change of scale; a2 is scale-free), to float32 rounding
    # of the re-measured moments (measured <= 2.4e-7 relative in T, <= 4.8e-7 in a2 over 12 realisations)
    np.testing.assert_allclose(final["T"][:, 0], 0.6, rtol=1e-6)
    np.testing.assert_allclose(final["a2"][:, 0], final["a2_start"], rtol=0, atol=16 * np.finfo(np.float32).eps)
    e = _records(prog, k1, seed=5, scheme=scheme)[-1]
    assert not np.array_equal(final["T"], e["T"])  # and the seed matters


def test_changing_alpha_xi_or_seed_does_not_retrace():
    def go(alpha, xi2, seed):
        r = Runner(alpha=alpha, dim=2, particles=24, realisations=5, seed=seed, progress=False)
        r.init_velocities()
        r.set_drive(xi2)
        r.start_stage()
        r.run_until(0.2)
        r.sync(0.2)

    go(0.3, 1.0, 0)
    n_adv, n_sync = engine.trace_counts()["advance"], engine.trace_counts()["synchronise"]
    assert n_adv >= 1 and n_sync >= 1  # the counter does count
    go(0.5, 2.0, 1)
    go(0.9, 0.3, 7)
    assert engine.trace_counts()["advance"] == n_adv
    assert engine.trace_counts()["synchronise"] == n_sync


def test_save_load_and_saved_state(tmp_path):
    prog = Programme(Maxwellian(1.0), (Stage(Drive(1.0), Duration(t=0.2), outputs=(0.0, 0.1, 0.2), output_unit="t"),))
    f = tmp_path / "run.npz"
    res = run_programme(
        prog, alpha=0.5, dim=2, particles=16, realisations=6, key_seed=2, calibration=CAL, out=f, progress=False
    )
    run = io.load_run(f)
    h = run["header"]
    assert h["format"] == io.FORMAT and h["settings"]["particles"] == 16 and h["calibration"]["c"] == CAL["c"]
    assert run["stage0_T"].shape == (6, 3) and run["final_velocities"].shape == (6, 16, 2)
    np.testing.assert_allclose(run["stage0_T"].mean(axis=0), res.T, rtol=1e-12)
    # read back as an initial state
    prog2 = Programme(SavedState(str(f)), (Stage(Drive(1.0), Duration(t=0.0), outputs=(0.0,), output_unit="t"),))
    res2 = run_programme(prog2, alpha=0.5, dim=2, particles=16, realisations=6, calibration=CAL, progress=False)
    v = run["final_velocities"]
    T_saved = np.mean(np.sum((v - v.mean(axis=1, keepdims=True)) ** 2, axis=-1), axis=1) / 2
    np.testing.assert_allclose(res2.T[0], T_saved.mean(), rtol=1e-5)
    with pytest.raises(ValueError):
        run_programme(prog2, alpha=0.5, dim=2, particles=17, realisations=6, calibration=CAL, progress=False)


def test_bad_programmes_raise():
    with pytest.raises(ValueError):
        run_programme(
            kovacs_programme("cooling", 0.0, temperature_change=0.5),
            alpha=1.0,
            dim=2,
            particles=8,
            realisations=2,
            progress=False,
        )
    with pytest.raises(ValueError):
        run_programme(
            kovacs_programme("cooling", 0.0, temperature_change=0.5),
            alpha=0.3,
            dim=5,
            particles=8,
            realisations=2,
            calibration=CAL,
            progress=False,
        )
    never = Programme(Maxwellian(1.0), (Stage(Drive(2.0), TemperatureCrossing(0.5)),))
    with pytest.raises(ProgrammeError):
        run_programme(never, alpha=0.3, dim=2, particles=8, realisations=2, calibration=CAL, progress=False)
    with pytest.raises(ProgrammeError):
        Stage(Drive(1.0), Duration(t=1.0), outputs=(0.2, 0.1))
    with pytest.raises(ProgrammeError):
        Drive(-1.0)


@pytest.fixture(scope="module")
def small_cal():
    from granular_jax.dsmc import calibrate

    return calibrate(alpha=0.3, dim=2, particles=256, realisations=64, tau=20.0, cache=False)


def _hump(protocol, R, F, N=256, tau_max=1.5, cal=None, seed=1, relax_tau=3.0, n_outputs=31):
    Rr = 0.0 if protocol == "cooling" else math.inf
    p = kovacs_programme(protocol, Rr, temperature_change=F, tau_max=tau_max, n_outputs=n_outputs, relax_tau=relax_tau)
    return run_programme(
        p, alpha=0.3, dim=2, particles=N, realisations=R, key_seed=seed, calibration=cal, progress=False
    )


def test_kovacs_hump_small(small_cal, tmp_path):
    # alpha = 0.3, d = 2, from the steady state, F = 0.01 (cooling). Theory (2.13): beta - 1 ~ +1.3e-3
    # near tau ~ 0.2. At these sizes (N R = 2.6e5) one point of beta - 1 has an error ~1e-3, the size of
    # the hump, and so does the fitted extremum, so the sign cannot be resolved here; the small version
    # checks the pipeline and that the linear projection of beta - 1 on the theory's shape h(s) of
    # (eq:factorized3), A = sum h y / sum h^2 (theory: a2_HCS - a2_s ~ 0.09), agrees with the theory
    # within 3 jackknife standard errors (~0.065). The slow test requires the sign at 5 sigma.
    # Measured (seed 1): A = 0.041(66) against 0.087; a2(t_w) bias-corrected 0.1432(37) against
    # a2_HCS = 0.1524 (tolerance 0.030).
    f = tmp_path / "hump.npz"
    p = kovacs_programme("cooling", 0.0, temperature_change=0.01, tau_max=1.0, n_outputs=21, relax_tau=2.0)
    res = run_programme(
        p, alpha=0.3, dim=2, particles=256, realisations=1000, key_seed=1, calibration=small_cal, progress=False, out=f
    )
    run = io.load_run(f)
    T = run["stage2_T"]  # (R, K): stages are relax, window, final
    h = np.asarray(theory.hump_shape(res.tau, theory.B_explicit(0.3, 2)))
    R = T.shape[0]
    S = T.sum(axis=0)

    def amp(Tmean):
        y = np.sqrt(0.01 / Tmean) - 1
        return np.sum(h * y) / np.sum(h * h)

    A = amp(S / R)
    loo = np.array([amp((S - T[r]) / (R - 1)) for r in range(R)])
    A_err = np.sqrt((R - 1) / R * np.sum((loo - loo.mean()) ** 2))
    dA_theory = float(theory.a2_hcs(0.3, 2) - theory.a2_steady(0.3, 2))  # a2_ini - a2_s of (2.13)
    assert abs(A - dA_theory) < 3 * A_err, (A, A_err, "theory", dA_theory)
    assert A_err < 0.1
    # at S/N ~ 1 the extremum fit may run to its bound (seed 1 does since the majorant follows T in the
    # window, issue 11: another trajectory); where it converges the extremum is finite (slow test: 5 sigma)
    ex = res.extremum
    assert ex["fit_status"] in ("ok", "at bound", "outside grid")
    assert (ex["fit_status"] == "ok") == (ex["tau"] is not None and np.isfinite(ex["beta_minus_1"]))
    np.testing.assert_allclose(res.beta_minus_1[0], 0.0, atol=1e-6)  # every realisation rescaled to F
    assert res.A2_ini > 1.5  # a2 at t_w is near a2_HCS / a2_s = 2.3
    # The reported a2 does not jump at the rescaling: at the first output after t_w (tau = 0) it is the
    # ensemble mean of the per-realisation a2 measured at t_w (before the rescale), to rounding: the
    # per-realisation estimator is scale-free and no candidate has time <= 0 (float32 moments of
    # velocities renormalised once more: a few float32 ulps of a2 + 1 per realisation).
    assert res.tau[0] == 0
    eps = 16 * np.finfo(np.float32).eps  # measured 1.4e-8 here; per realisation <= 4.8e-7 (reproducibility test)
    np.testing.assert_allclose(res.a2[0], res.meta["a2_ini"], rtol=0, atol=eps)
    np.testing.assert_allclose(np.mean(run["stage2_a2"][:, 0]), res.meta["a2_ini"], rtol=0, atol=eps)
    # ... and a2(t_w) is a2_HCS (eq:a2hcs): the R = 0 window is free cooling over ~10 collisions per
    # particle (T from 1 to F = 0.01), ~16 a2 relaxation times. Tolerance: the first-Sonine a2_HCS's
    # accuracy at alpha = 0.3 (10%; docs/dsmc.md measures -3% to -8%) + 4 se of the bias-corrected mean
    # (realisations independent; the O(1/N) estimator bias, -0.008 at N = 256, is removed).
    a2_hcs = float(theory.a2_hcs(0.3, 2))
    g = 1 / (1 - 14 / (2 * 256))  # d(bias-corrected)/d(raw) at d = 2, N = 256
    a2_w, a2_w_err = res.meta["a2_ini_bias_corrected"], g * res.meta["a2_ini_err"]
    assert abs(a2_w - a2_hcs) < 0.1 * a2_hcs + 4 * a2_w_err, (a2_w, a2_w_err, a2_hcs)


def test_kicks_drive_change_matches_lazy():
    # Cooling Kovacs, R = 0 window, F = 0.1, N = 64, 16 realisations, same seed and calibration for both
    # schemes. Under "kicks" a synchronisation applies the noise owed since the last kick at the old xi and
    # restarts the kick clock; before, the first kick after the xi = 0 window charged xi_f^2 x the whole
    # window (T/F = 1.46 at tau = 0.25 here against 0.97 for lazy). Tolerance: at every output after t_w
    # |T_kicks - T_lazy| / F < 4 combined standard errors (hypot of the two T_err, ~0.04-0.07).
    p = kovacs_programme("cooling", 0.0, temperature_change=0.1, tau_max=1.0, n_outputs=5, relax_tau=1.0)
    res = {
        s: run_programme(
            p, alpha=0.3, dim=2, particles=64, realisations=16, key_seed=3, calibration=CAL, progress=False, scheme=s
        )
        for s in ("lazy", "kicks")
    }
    Tl, Tk = (np.asarray(res[s].T) / 0.1 for s in ("lazy", "kicks"))
    el, ek = (np.asarray(res[s].meta["T_err"]) / 0.1 for s in ("lazy", "kicks"))
    np.testing.assert_allclose(Tk[0], 1.0, rtol=1e-5)
    diff = np.abs(Tk[1:] - Tl[1:])
    tol = 4 * np.hypot(el[1:], ek[1:])
    assert np.all(diff < tol), (Tl, Tk, tol)


@pytest.mark.slow
def test_kovacs_hump_signal_to_noise():
    # ~15 minutes on 2 cores. Sizes from the measured noise: at N = 512 the fitted extremum has a total
    # error of ~1.2e-4 with 32000 realisations (cooling) and ~2.1e-4 with 16000 (heating, not rescaled
    # at t_w), so 32000 and 64000 give signal/noise ~8 and ~6.
    from granular_jax.dsmc import calibrate

    cal = calibrate(alpha=0.3, dim=2, particles=512, realisations=1536, tau=50.0)
    res = _hump("cooling", 32000, 0.01, N=512, cal=cal, seed=2)
    ex = res.extremum
    print("cooling", ex, res.A2_ini, res.A2_ini_err)
    assert ex["beta_minus_1"] > 5 * ex["beta_minus_1_err"], ex
    assert 0.5e-3 < ex["beta_minus_1"] < 2e-3 and 0.05 < ex["tau"] < 0.5  # theory: +1.24e-3 at 0.21
    heat = _hump("heating", 64000, 4.0, N=512, cal=cal, seed=2)
    print("heating", heat.extremum)
    assert heat.extremum["beta_minus_1"] < -5 * heat.extremum["beta_minus_1_err"]  # theory: -0.87e-3
    # after t_w, beta - 1 returns to 0 within its error at long times (tau > 1.2: theory tail < 1e-4)
    for r_ in (res, heat):
        late = r_.tau > 1.2
        chi2 = np.mean((r_.beta_minus_1[late] / r_.beta_minus_1_err[late]) ** 2)
        # The late points come from the same realisations and are almost fully correlated (a common offset,
        # e.g. from c_err/(2c), moves them together), so their mean z^2 is about the z^2 of that offset:
        # < 4 is "within 2 sigma of 0".
        assert chi2 < 4.0, chi2


def test_extremum_fit_outside_the_grid_or_at_its_bound_gives_none():
    # As dk = k2 - 3 -> 0 the model's s* -> 1/3 whatever the data: with tau_max = 0.2 the CLI used to
    # return tau = 0.3333, outside the grid. Such fits, and s* outside the grid, now give no extremum.
    import types

    from granular_jax.dsmc.extremum import fit_extremum, fit_extremum_status
    from granular_jax.dsmc.run import kovacs_result
    from granular_jax.thermostats import Thermostat

    s = np.linspace(0, 0.2, 9)
    hump = lambda s, k2: 1e-3 * (np.exp(-3 * s) - np.exp(-k2 * s))  # noqa: E731
    assert fit_extremum_status(s, 1e-3 * s * np.exp(-3 * s))[2] != "ok"  # the bound itself: no convergence
    assert fit_extremum_status(s, 1e-3 * s * np.exp(-2.5 * s))[2] == "at bound"  # the fit runs to dk -> 0
    assert fit_extremum_status(s, hump(s, 5.0))[2] == "outside grid"  # s* = 0.255 > 0.2
    assert all(np.isnan(fit_extremum(s, hump(s, 5.0))))
    s_ok, _, st = fit_extremum_status(s, hump(s, 40.0))  # s* = 0.070
    assert st == "ok" and abs(s_ok - np.log(40 / 3) / 37) < 1e-6

    T_s, R = 0.01, 64
    g = np.random.default_rng(0)
    y = 1e-3 * s * np.exp(-2.5 * s)
    T = T_s / (1 + y[None, :]) ** 2 * (1 + 1e-5 * g.standard_normal((R, s.size)))
    final = {
        "T_s": T_s,
        "t": s * 2 / (float(theory.zeta0(0.3, 2)) * math.sqrt(T_s)),
        "T": T,
        "a2": np.full((R, s.size), 0.06),
        "s": np.zeros((R, s.size)),
        "a2_start": np.full(R, 0.06),
    }
    runner = types.SimpleNamespace(
        alpha=0.3,
        dim=2,
        N=256,
        R=R,
        seed=0,
        dtype="float32",
        scheme="lazy",
        thermostat=Thermostat(),
        candidates=0,
        majorant_violations=lambda: 0,
        majorant_adaptations=lambda: 0,
        block=1,
        interrupted=False,
    )
    res = kovacs_result(
        final,
        kovacs_programme("cooling", 0.0, temperature_change=0.01, tau_max=0.2, n_outputs=9),
        runner,
        CAL,
        n_boot=10,
    )
    ex = res.extremum
    assert ex["tau"] is None and ex["beta_minus_1"] is None and ex["beta_minus_1_err"] is None
    assert ex["fit_status"] in ("at bound", "outside grid")


@pytest.mark.parametrize("devices, group_size", [(1, None), (2, None), (1, 1)])
def test_a_wrapping_candidate_counter_is_an_error_not_a_repeated_stream(devices, group_size):
    """rng.py's uint32 counter: a realisation 2^32 candidates in would reuse its random words; the loop
    (one device, sharded, in groups) and the synchronisation flag the wrap (engine.GUARD_MESSAGES) and the
    Runner raises, naming the cause."""
    import equinox as eqx
    import jax
    import jax.numpy as jnp

    if len(jax.devices()) < devices:
        pytest.skip("needs two host devices")
    r = Runner(
        alpha=0.3,
        dim=2,
        particles=16,
        realisations=3,
        seed=0,
        progress=False,
        devices=jax.devices()[:devices],
        group_size=group_size,
    )
    r.init_velocities()
    r.set_drive(1.0)
    r.start_stage()
    r.run_until(0.05)  # far from the wrap: fine
    r.state = eqx.tree_at(lambda s: s.counter, r.state, jnp.full_like(r.state.counter, 2**32 - 5))
    before = np.asarray(r.state.vs).copy()
    with pytest.raises(EngineGuardError, match="counter wrapped"):
        r.run_until(0.5)
    np.testing.assert_array_equal(np.asarray(r.state.vs), before)  # the call's state is not kept
    # a sync at the last counter value wraps it too
    r.state = eqx.tree_at(lambda s: s.counter, r.state, jnp.full_like(r.state.counter, 2**32 - 1))
    with pytest.raises(EngineGuardError, match="counter wrapped"):
        r.sync()
    np.testing.assert_array_equal(np.asarray(r.state.vs), before)
