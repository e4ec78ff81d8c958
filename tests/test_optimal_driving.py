"""Optimal driving (issue 15, item 2): the reach time against an independent integration, its gradient against
finite differences, the optimiser against a grid search over two-piece schedules, DSMC against the Sonine
engine, and the refusals.

The reference for the reach time integrates the paper's own form of the Sonine equations, (1.13) for
beta = sqrt(T_s/T) and (1.14) for a2, with scipy's DOP853 on a fine grid and reads the last exit from the
tolerance box there: independent of the package's (T, a2) right-hand side, of (1.17) and of the bisection.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from granular_jax import theory
from granular_jax.programme import ProgrammeError

ALPHA, DIM, T0, T1, EPS = 0.3, 2, 1.0, 2.0, 1e-2
XI_MAX = 2 * T1**0.75  # twice the final drive


def _scipy_reach(schedule, alpha=ALPHA, dim=DIM, T0=T0, T1=T1, eps=EPS, t_after=4.0):
    """t_reach by (1.13) + (1.14) with DOP853: the pieces, then the final drive on a grid of 20001 points."""
    from scipy.integrate import solve_ivp

    z = float(theory.zeta0(alpha, dim))
    a2s = float(theory.a2_steady(alpha, dim))
    B = float(theory.B_explicit(alpha, dim))

    def rhs(T_s):
        def f(t, y):
            T, a2 = y
            if T_s == 0:  # free cooling: (1.7) with xi = 0 and (1.14) with the drive term 0
                return [-z * T**1.5 * (1 + 3 * a2 / 16), 2 * z * math.sqrt(T) * (a2 + B * (a2s - a2))]
            b = math.sqrt(T_s / T)
            db = 0.5 * z * math.sqrt(T_s) * (1 + 3 * a2 / 16 - (1 + 3 * a2s / 16) * b**3)  # (1.13)
            da2 = 2 * z * math.sqrt(T_s) * ((1 - b**3) * a2 + B * (a2s - a2)) / b  # (1.14)
            return [-2 * T * db / b, da2]  # T = T_s / beta^2

        return f

    y, t0 = [T0, a2s], 0.0
    for xi, d in schedule:
        if d > 0:
            y = solve_ivp(rhs(xi ** (4 / 3)), (0, d), y, method="DOP853", rtol=1e-12, atol=1e-14).y[:, -1]
            t0 += d
    ts = np.linspace(0, t_after, 20001)
    sol = solve_ivp(rhs(T1), (0, t_after), y, method="DOP853", rtol=1e-12, atol=1e-14, t_eval=ts)
    g = np.maximum(np.abs(sol.y[0] / T1 - 1) / eps, np.abs(sol.y[1] - a2s) / (eps * abs(a2s)))
    out = np.flatnonzero(g > 1)
    assert out.size == 0 or out[-1] < ts.size - 1  # inside at the end of the reference's grid
    return t0 + (ts[out[-1]] if out.size else 0.0), ts[1] - ts[0]


@pytest.mark.parametrize(
    "T0_, T1_, schedule",
    [
        (T0, T1, ()),  # the direct quench, heating
        (T0, T1, ((XI_MAX, 0.08), (0.0, 0.09))),  # a two-bang near the optimum
        (T0, T1, ((XI_MAX, 0.1045), (0.0, 0.0981))),  # one that ends inside the box (t_reach = the pieces)
        (1.0, 0.5, ((0.0, 0.8), (2.0, 0.02))),  # cooling: none, then a kick of drive
        (1e-4, 1.0, ()),  # from a very cold state: beta(0) = 100
    ],
)
def test_reach_time_matches_scipy(T0_, T1_, schedule):
    from granular_jax.optimal_driving import reach_time

    ours = reach_time(ALPHA, DIM, T0_, T1_, schedule, tolerance=EPS)
    ref, dt = _scipy_reach(schedule, T0=T0_, T1=T1_, t_after=4.0 if T1_ >= 1 else 8.0)
    assert ours == pytest.approx(ref, abs=2 * dt)  # the reference's grid spacing bounds its last exit


def test_reach_time_gradient_matches_finite_differences():
    import equinox as eqx
    import jax
    import jax.numpy as jnp

    from granular_jax.optimal_driving import _reach
    from granular_jax.precision import float64
    from granular_jax.sonine import SonineModel

    @float64
    def check():
        m = SonineModel.from_alpha(ALPHA, DIM)
        f = lambda xs, ds: _reach(m, m.drive_xi2(1.0), T0, T1, EPS, xs, ds)[0]  # noqa: E731
        grad = eqx.filter_jit(jax.grad(f, argnums=(0, 1)))
        xs, ds = jnp.array([2.5, 0.7]), jnp.array([0.11, 0.13])  # generic: neither bang nor optimum
        gx, gd = grad(xs, ds)
        fj = eqx.filter_jit(f)
        h = 1e-6  # central differences: error ~ h^2 f''' ~ 1e-12, rounding ~ 1e-16 / h ~ 1e-10
        for k in range(2):
            e = jnp.zeros(2).at[k].set(h)
            assert float(gx[k]) == pytest.approx(float(fj(xs + e, ds) - fj(xs - e, ds)) / (2 * h), rel=1e-5)
            assert float(gd[k]) == pytest.approx(float(fj(xs, ds + e) - fj(xs, ds - e)) / (2 * h), rel=1e-5)
        # the last exit moves with the schedule: the gradient is not that of the durations alone
        assert abs(float(gd[0]) - 1) > 0.1

    check()


@pytest.mark.parametrize(
    "argv, words",
    [
        (["--xi-max", "0"], "xi-max must be in (0, inf)"),
        (["--xi-max", "1.5"], "xi-max must be >= 1.68179, the drive of max(T0, T1)"),
        (["--from-temperature", "3", "--to-temperature", "1", "--xi-max", "2"], "xi-max must be >= 2.27951"),
        (["--xi-max", "inf"], "xi-max must be in (0, inf)"),
        (["--pieces", "0"], "pieces must be an integer in [1, 16]"),
        (["--pieces", "17"], "pieces must be an integer in [1, 16]"),
        (["--tolerance", "0"], "tolerance must be in (0, 1)"),
        (["--tolerance", "1"], "tolerance must be in (0, 1)"),
        (["--to-temperature", "1.005"], "is within the tolerance 0.01 of from-temperature"),
        (["--dsmc", "--realisations", "1"], "realisations must be an integer >= 2"),
        (["--dsmc", "--seed", "-1"], "seed must be an integer >= 0"),
        (["--tolerance", "-0.1"], "tolerance must be in (0, 1)"),
        (["--to-temperature", "0"], "to-temperature must be in (0, inf)"),
        (["--to-temperature", "1"], "to-temperature 1.0 is within the tolerance"),
        (["--alpha", str(math.sqrt(0.5))], "the target is unreachable at alpha = alpha_c"),
        (["--alpha", "1"], "alpha must be < 1"),
        (["--xi-max", "x"], "xi-max must be a number"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(argv, words, capsys):
    from granular_jax import cli

    base = {"--alpha": "0.3", "--to-temperature": "2", "--xi-max": "4"}
    for k, v in base.items():
        if k not in argv:
            argv = argv + [k, v]
    try:
        rc = cli.main(["optimise", *argv])
    except SystemExit as e:
        rc = e.code
    err = capsys.readouterr().err.strip()
    assert rc == 2 and words in err and "\n" not in err


def test_bad_schedules_are_refused():
    from granular_jax.optimal_driving import reach_time, schedule_programme

    for bad in (((1.0, -0.1),), ((-1.0, 0.1),), ((1.0, math.inf),)):
        with pytest.raises(ProgrammeError, match="schedule piece 0 must be"):
            reach_time(ALPHA, DIM, T0, T1, bad)
    with pytest.raises(ProgrammeError, match="needs t_after, or alpha"):
        schedule_programme(T0, T1, ())


def test_schedule_programme_skips_empty_pieces_and_ends_with_the_final_drive():
    from granular_jax.optimal_driving import schedule_programme
    from granular_jax.programme import Drive, SteadyState

    p = schedule_programme(T0, T1, [(XI_MAX, 0.1), (1.0, 0.0), (0.0, 0.2)], alpha=ALPHA)
    assert p.initial == SteadyState(T_s=T0)
    assert [s.drive for s in p.stages] == [Drive(XI_MAX ** (4 / 3)), Drive(0.0), Drive(T1)]
    assert p.stages[-1].end.t == pytest.approx(float(theory.t_of_tau(4.0, T1, ALPHA, DIM)))


@pytest.mark.slow
def test_optimiser_against_a_grid_of_two_piece_schedules(capsys, tmp_path):
    """The optimised 2-piece schedule is no worse than the best of a grid over (xi1, xi2, d1, d2), and the
    CLI reports the keys."""
    from granular_jax import cli
    from granular_jax.optimal_driving import _problem, _reach_batch

    png = tmp_path / "o.png"
    argv = ["optimise", "--alpha", str(ALPHA), "--to-temperature", str(T1), "--xi-max", str(XI_MAX)]
    assert cli.main([*argv, "--json", "--plot", str(png)]) == 0
    r = json.loads(capsys.readouterr().out)
    for k in ("schedule", "t_reach", "t_reach_direct", "gain", "tolerance", "two_bang", "converged", "xi_final"):
        assert k in r
    assert png.stat().st_size > 0
    assert r["t_reach"] <= min(r["two_bang"][k]["t_reach"] for k in ("max_then_zero", "zero_then_max")) * (1 + 1e-9)
    assert r["gain"] > 2  # the direct quench is far from optimal here

    import jax.numpy as jnp

    from granular_jax.precision import float64

    @float64
    def grid_best():
        pr, _ = _problem(ALPHA, DIM, T0, T1, EPS, XI_MAX, "explicit")
        levels = np.array([0.0, 0.5, 1.0, 1.5, 2.0]) * T1**0.75  # 0 to xi_max through the final drive
        d = np.linspace(0, 0.4, 41)  # the optimum's pieces are ~0.1 long (t_direct ~ 1.3)
        X1, X2, D1, D2 = (a.ravel() for a in np.meshgrid(levels, levels, d, d, indexing="ij"))
        best = np.inf
        for i in range(0, X1.size, 4096):
            c = slice(i, i + 4096)
            xs, ds = jnp.stack([X1[c], X2[c]], 1), jnp.stack([D1[c], D2[c]], 1)
            t, ok = _reach_batch(pr.model, pr.xi_unit2, pr.T0, pr.T1, pr.eps, xs, ds)
            best = min(best, float(np.min(np.where(np.asarray(ok), np.asarray(t), np.inf))))
        return best

    best = grid_best()
    assert r["t_reach"] <= best * (1 + 1e-9)
    # and the grid, with spacing 0.01 in each duration, gets within a few spacings of it (no spurious optimum)
    assert best - r["t_reach"] < 0.03
    # heating: full drive first, then none (the bang-bang of minimum-time control)
    assert r["schedule"][0]["xi"] == pytest.approx(XI_MAX) and r["schedule"][1]["xi"] == 0.0


@pytest.mark.slow
def test_dsmc_confirms_the_gain():
    """One DSMC run of the optimised schedule and of the direct quench (paired ensembles): the temperature
    criterion's gain agrees with the Sonine engine's on the same grid within 3 bootstrap errors plus 10%
    (the DSMC's own B and a2_s differ from the first-Sonine ones by a few percent), and exceeds 1 by 3 errors."""
    from granular_jax.optimal_driving import optimise
    from granular_jax.optimal_dsmc import confirm_with_dsmc

    res = optimise(alpha=ALPHA, dim=DIM, to_temperature=T1, xi_max=XI_MAX, n_random=256, n_starts=2)
    # 1600 realisations: at 400 the paired bootstrap's error had heavy tails (gain 5.0 +- 1.6 after the engine's
    # sync changed its last bits, against 5.35 +- 0.14 at 1600; measured 2026-12-16): the test was a coin flip
    d = confirm_with_dsmc(res, particles=500, realisations=1600, seed=3, n_boot=100)
    g, e, gs = d["gain_T"], d["gain_T_err"], d["gain_T_sonine"]
    assert g is not None and e is not None
    assert abs(g - gs) < 3 * e + 0.1 * gs
    assert g - 1 > 3 * e
