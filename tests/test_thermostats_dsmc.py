"""DSMC under the drag and Gaussian thermostats (issue 14, item 2): checks that pin the physics.

Every statistical tolerance is a number of standard errors of the run (errors across independent
realisations of per-realisation time averages), stated beside each assertion; seeds are fixed.
"""

import numpy as np
import pytest

from granular_jax import thermostat_theory
from granular_jax.dsmc import observables as obs
from granular_jax.dsmc.measure import cool, steady
from granular_jax.dsmc.run import run_programme
from granular_jax.dsmc.runner import Runner
from granular_jax.programme import ProgrammeError, kovacs_programme
from granular_jax.thermostats import Thermostat, check_thermostat

DRAG = Thermostat("drag", 0.5)
GAUSS = Thermostat("gaussian")


def _gaussian_a2_estimator(N, d, sets=200_000, seed=3):
    """The engine's per-realisation a2 estimator (about the centre of mass) on exact Gaussian velocities:
    its mean and the standard error of that mean (the finite-N reference of an a2 = 0 state)."""
    g = np.random.default_rng(seed)
    a = []
    for _ in range(sets // 20_000):
        v = g.standard_normal((20_000, N, d))
        v -= v.mean(axis=1, keepdims=True)
        c2 = np.sum(v * v, axis=-1)
        a.append((d / (d + 2)) * np.mean(c2 * c2, axis=1) / np.mean(c2, axis=1) ** 2 - 1)
    a = np.concatenate(a)
    return a.mean(), a.std(ddof=1) / np.sqrt(a.size)


# T_s = 0.05 and 20 (the internal units far from 1) in the slow suite: ~15 s each
@pytest.mark.parametrize(
    "T_s", [pytest.param(0.05, marks=pytest.mark.slow), 1.0, pytest.param(20.0, marks=pytest.mark.slow)]
)
def test_drag_at_alpha_1_is_the_maxwellian_at_xi2_over_2_gamma(T_s):
    # Elastic collisions conserve energy, so the bath alone sets the state: the Ornstein-Uhlenbeck
    # stationary Maxwellian at T = xi^2/(2 gamma) (docs/thermostats.md). The engine's T is the peculiar
    # temperature (centre of mass removed at every output), whose mean is (1 - 1/N) of that. T_s far from 1
    # puts the internal units (gamma / scale, xi^2 / scale^3) to the test.
    N = 64
    res = steady(alpha=1.0, dim=2, particles=N, realisations=128, seed=5, thermostat=DRAG, tau=12.0, relax_tau=3.0,
                 temperature=T_s)  # fmt: skip
    assert res.T_s_theory == pytest.approx(T_s)  # the drive of T_s is xi^2 = 2 gamma T_s
    assert abs(res.T - (1 - 1 / N)) < 4 * res.T_err, (res.T, res.T_err)  # 4 standard errors
    a2_ref, a2_ref_err = _gaussian_a2_estimator(N, 2)
    assert abs(res.a2 - a2_ref) < 4 * np.hypot(res.a2_err, a2_ref_err), (res.a2, a2_ref)  # a2 = 0 (its bias)


@pytest.mark.parametrize(
    "alpha, gamma",
    [
        pytest.param(0.0, 0.5, marks=pytest.mark.slow),
        (0.3, 0.5),
        (0.3, 2.0),
        pytest.param(0.5, 0.5, marks=pytest.mark.slow),
    ],
)
def test_drag_steady_a2_against_first_sonine(alpha, gamma):
    # The first-Sonine a2_s of drag (docs/thermostats.md) interpolates between (1.10) (gamma -> 0) and 0;
    # the truncation itself is good to a few per cent (white noise at alpha = 0.3: DSMC 0.0638 against
    # (1.10)'s 0.0651, 2%): allowed 5% of a2_s beside 4 standard errors.
    th = Thermostat("drag", gamma)
    N = 256
    res = steady(alpha=alpha, dim=2, particles=N, realisations=128, seed=2, thermostat=th, tau=10.0, relax_tau=3.0)
    a2 = float(obs.bias_corrected_a2(res.a2, 2, N))
    a2_th = thermostat_theory.steady_a2(1.0, alpha, 2, th)
    assert res.a2_theory == pytest.approx(a2_th)
    assert abs(a2 - a2_th) < 4 * res.a2_err + 0.05 * abs(a2_th), (alpha, gamma, a2, res.a2_err, a2_th)
    assert abs(res.T - 1.0) < 0.02  # the first-Sonine drive of T_s = 1 gives T_s within its truncation


def test_gaussian_thermostat_a2_is_the_homogeneous_cooling_state_a2():
    # The force +gamma_G v rescales every velocity alike: the scaled state is the HCS's (end of Sec. III.A).
    # Same N and estimator on both sides, so the raw a2 compare (their O(1/N) biases are the same).
    N, R = 256, 128
    g = steady(alpha=0.3, dim=2, particles=N, realisations=R, seed=4, thermostat=GAUSS, tau=10.0, relax_tau=3.0)
    h = cool(alpha=0.3, dim=2, particles=N, realisations=R, seed=6)
    assert abs(g.a2 - h.a2) < 4 * np.hypot(g.a2_err, h.a2_err), (g.a2, g.a2_err, h.a2, h.a2_err)  # 4 SE
    assert g.a2_theory == pytest.approx(thermostat_theory.steady_a2(1.0, 0.3, 2, GAUSS))


def test_gaussian_thermostat_steady_temperature_scales_as_gamma_squared():
    # No velocity scale: T_s = c gamma_G^2 exactly; doubling gamma_G quadruples T_s (4 standard errors).
    out = []
    for gG in (1.0, 2.0):
        r = Runner(alpha=0.3, dim=2, particles=128, realisations=64, seed=9, thermostat=GAUSS, progress=False)
        r.init_velocities("maxwellian", T=1.0)
        r.set_drive(gG)
        r.start_stage()
        r.run_until(6.0 / gG)
        r.sync(6.0 / gG)
        r.start_stage()
        Ts = []
        for k in range(1, 41):
            r.run_until(k * 0.25 / gG)
            Ts.append(r.sync(k * 0.25 / gG)["T"])
        Tr = np.mean(Ts, axis=0)
        out.append((Tr.mean(), Tr.std(ddof=1) / np.sqrt(Tr.size)))
    (T1, e1), (T2, e2) = out
    assert abs(T2 / T1 - 4) < 4 * 4 * np.hypot(e1 / T1, e2 / T2), (T1, T2)


def test_gaussian_kovacs_programme_shows_no_hump(monkeypatch):
    # Small size: beta - 1 within 4 of its standard errors of 0 at every output, and A2(t_w) = 1 within
    # 4 errors (the window is free cooling: the HCS again). The contrast with the white hump at >= 5 sigma
    # is the slow test below.
    monkeypatch.setenv("GRANULAR_JAX_CACHE", "")
    p = kovacs_programme("cooling", 0.0, temperature_change=0.1, tau_max=1.0, n_outputs=6)
    res = run_programme(
        p, alpha=0.3, dim=2, particles=128, realisations=256, thermostat=GAUSS, calibration_realisations=64,
        calibration_tau=10.0, progress=False,
    )  # fmt: skip
    b, e = np.asarray(res.beta_minus_1), np.asarray(res.beta_minus_1_err)
    assert np.all(np.abs(b[1:]) < 4 * e[1:]), (b, e)
    assert abs(res.A2_ini - 1) < 4 * res.A2_ini_err, (res.A2_ini, res.A2_ini_err)
    j = res.to_json()
    assert j["thermostat"] == "gaussian" and j["drag"] == 0.0


def test_drag_kovacs_programme_runs_and_echoes_its_bath(monkeypatch):
    monkeypatch.setenv("GRANULAR_JAX_CACHE", "")
    p = kovacs_programme("cooling", 0.0, temperature_change=0.3, tau_max=0.5, n_outputs=3)
    res = run_programme(
        p, alpha=0.3, dim=2, particles=64, realisations=16, thermostat=Thermostat("drag", 0.3),
        calibration_realisations=32, calibration_tau=3.0, progress=False,
    )  # fmt: skip
    j = res.to_json()
    assert j["thermostat"] == "drag" and j["drag"] == 0.3
    assert j["calibration"]["c"] == pytest.approx(1.0, abs=0.03)  # DSMC T_s against first-Sonine's at T_s = 0.3
    assert np.all(np.isfinite(res.beta_minus_1))


@pytest.mark.slow
def test_gaussian_kovacs_flat_where_the_white_hump_stands_at_5_sigma(monkeypatch):
    # The paper's claim (end of Sec. III.A) at full contrast: the same programme, size and seed; the white
    # hump's fitted extremum at >= 5 of its errors, the Gaussian beta - 1 within 4 errors of 0 everywhere.
    # N = 4096: the rescale to exactly F at t_w resets the spread of T across realisations, and the mean of
    # the Gaussian thermostat's slow T relaxation then dips by O(1/N) while the spread rebuilds (-1.3e-3 at
    # N = 256, ~-0.4e-3 at N = 1024: docs/results.md); at N = 4096 it is below the error (~1.2e-4 here).
    monkeypatch.setenv("GRANULAR_JAX_CACHE", "")
    p = kovacs_programme("cooling", 0.0, temperature_change=0.01, tau_max=1.0, n_outputs=21)
    # (docs/results.md at 2048 realisations: white 5.5 sigma, the Gaussian curve within 1.01 errors everywhere)
    kw = dict(alpha=0.3, dim=2, particles=4096, realisations=4096, calibration_realisations=1024,
              calibration_tau=20.0, key_seed=1, progress=False)  # fmt: skip
    white = run_programme(p, **kw)
    gauss = run_programme(p, thermostat=GAUSS, **kw)
    ext = white.extremum
    assert abs(ext["beta_minus_1"]) > 5 * ext["beta_minus_1_err"], ext
    b, e = np.asarray(gauss.beta_minus_1), np.asarray(gauss.beta_minus_1_err)
    assert np.all(np.abs(b[1:]) < 4 * e[1:]), (b, e)


def test_gaussian_thermostat_over_a_long_interval_without_outputs():
    # One run_until over gamma_G t = 45 (the co-moving velocities would fall by e^-45 and underflow in float32):
    # the Runner runs it in pieces of gamma_G t <= 5 with a synchronisation between them, so T stays the
    # steady one, T_s = c gamma_G^2 (c within 3% of the first-Sonine value at this small N).
    r = Runner(alpha=0.3, dim=2, particles=64, realisations=16, seed=3, thermostat=GAUSS, progress=False)
    r.init_velocities("maxwellian", T=1.4)
    r.set_drive(1.0)
    r.start_stage()
    r.run_until(45.0)
    m = r.sync(45.0)
    T_th = thermostat_theory.steady_temperature(1.0, 0.3, 2, GAUSS)
    assert np.all(np.isfinite(m["a2"])) and abs(np.mean(m["T"]) / T_th - 1) < 0.15, np.mean(m["T"])
    assert r.majorant_violations() < 1e-4 * r.candidates  # (measured 3.8e-5; in one piece 215 and T off by 1e8)


def test_guard_of_an_unreachable_drag_crossing_is_one_line():
    r = Runner(alpha=0.3, dim=2, particles=16, realisations=2, seed=1, thermostat=Thermostat("drag", 5.0),
               progress=False)  # fmt: skip
    r.init_velocities("maxwellian", T=1.0)
    r.set_drive(10.0)  # T_s = 1 under gamma = 5: a crossing down to 0.01 never comes
    r.start_stage()
    with pytest.raises(ValueError, match="ran past 2 gamma t = 60 without crossing"):
        r.run_until(np.inf, crossing=-1, T_cross=0.01)


def test_bad_thermostat_input_is_refused():
    with pytest.raises(ProgrammeError, match="drag must be finite and >= 0"):
        check_thermostat("drag", -1.0)
    with pytest.raises(ProgrammeError, match="drag needs thermostat 'drag'"):
        check_thermostat("white", 0.5)
    with pytest.raises(ProgrammeError, match="thermostat must be one of"):
        check_thermostat("nose-hoover")
    with pytest.raises(ValueError, match="needs scheme 'lazy'"):
        Runner(alpha=0.3, dim=2, particles=8, realisations=2, scheme="kicks", thermostat=DRAG)
    with pytest.raises(ValueError, match="alpha must be < 1 for a heated steady state"):
        steady(alpha=1.0, dim=2, particles=8, realisations=2, thermostat=GAUSS)
    with pytest.raises(ValueError, match="alpha must be < 1 for a heated steady state"):
        steady(alpha=1.0, dim=2, particles=8, realisations=2)
    with pytest.raises(ValueError, match="temperature is the drag thermostat's"):
        steady(alpha=0.3, dim=2, particles=8, realisations=2, temperature=2.0)
    p = kovacs_programme("cooling", 0.0, temperature_change=0.1, tau_max=0.5, n_outputs=3)
    with pytest.raises(ProgrammeError, match="alpha = 1 with drag"):  # the result's tau would be undefined
        run_programme(p, alpha=1.0, dim=2, particles=8, realisations=2, thermostat=DRAG, progress=False)
