"""The Mpemba effect: the Sonine engine's crossing against scipy, DSMC against the Sonine engine, bad input.

The reference integrates the paper's own form of the Sonine equations, (1.13) for beta = sqrt(T_s/T) and
(1.14) for a2, for both samples at once with scipy's DOP853 and locates beta_hot = beta_cold as an event:
independent of the package's (T, a2) right-hand side and of its bisection.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from granular_jax import theory
from granular_jax.mpemba import crossing_time, mpemba
from granular_jax.programme import ProgrammeError

# alpha = 0.3, d = 2, T1 = 1: the hot sample starts 3% hotter with a2 = 0.8, the cold one with a2 = -0.3
# (a2_s = 0.065): a large direct effect, the curves cross at t ~ 0.09 (tau ~ 0.08 of the final drive)
ALPHA, HOT, COLD, T1 = 0.3, (1.55, 0.8), (1.5, -0.3), 1.0


def _scipy_crossing(alpha, dim, hot, cold, T1, t_max):
    from scipy.integrate import solve_ivp

    z = float(theory.zeta0(alpha, dim))
    a2s = float(theory.a2_steady(alpha, dim))
    B = float(theory.B_explicit(alpha, dim))

    def rhs(t, y):
        out = []
        for b, a2 in (y[:2], y[2:]):
            db = 0.5 * z * math.sqrt(T1) * (1 + 3 * a2 / 16 - (1 + 3 * a2s / 16) * b**3)  # (1.13)
            da2 = 2 * z * math.sqrt(T1) * ((1 - b**3) * a2 + B * (a2s - a2)) / b  # (1.14)
            out += [db, da2]
        return out

    def meet(t, y):
        return y[0] - y[2]

    y0 = [math.sqrt(T1 / hot[0]), hot[1], math.sqrt(T1 / cold[0]), cold[1]]
    sol = solve_ivp(rhs, (0, t_max), y0, method="DOP853", rtol=1e-12, atol=1e-14, events=meet)
    return sol.t_events[0][0] if sol.t_events[0].size else None


def test_sonine_crossing_matches_scipy():
    r = mpemba(alpha=ALPHA, hot=HOT, cold=COLD, target_temperature=T1, n_outputs=101)
    ref = _scipy_crossing(ALPHA, 2, HOT, COLD, T1, r.meta["t_max"])
    assert ref is not None and r.crossing_time is not None
    assert r.crossing_time == pytest.approx(ref, rel=1e-8)  # both integrators at rtol ~1e-10..1e-12
    assert r.meta["effect"] == "direct"
    # before the crossing the hot sample is hotter, after it colder: the hotter one reaches T1 first
    before, after = r.t < r.crossing_time, r.t > r.crossing_time
    assert np.all(r.T_hot[before] > r.T_cold[before]) and np.all(r.T_hot[after] < r.T_cold[after])
    assert np.all(r.T_hot[after] > T1)  # a direct effect: both cool towards T1 from above
    # and with the hot sample's a2 at the cold one's, no crossing: the effect comes from a2 (1.7)
    same = mpemba(alpha=ALPHA, hot=(HOT[0], COLD[1]), cold=COLD, target_temperature=T1, n_outputs=101)
    assert (
        same.crossing_time is None
        and _scipy_crossing(ALPHA, 2, (HOT[0], COLD[1]), COLD, T1, same.meta["t_max"]) is None
    )


def test_inverse_effect_in_three_dimensions_matches_scipy():
    hot, cold = (0.41, 0.8), (0.4, -0.3)  # heating towards T1 = 1: the colder sample, with the smaller a2, wins
    r = mpemba(alpha=0.8, dim=3, hot=hot, cold=cold, target_temperature=1.0)
    ref = _scipy_crossing(0.8, 3, hot, cold, 1.0, r.meta["t_max"])
    assert r.meta["effect"] == "inverse" and ref is not None
    assert r.crossing_time == pytest.approx(ref, rel=1e-8)
    after = r.t > r.crossing_time
    assert np.all(r.T_cold[after] > r.T_hot[after]) and np.all(r.T_cold[after] < 1.0)


def test_crossing_time_on_a_grid():
    t = np.linspace(0, 1, 11)
    assert crossing_time(t, 1 - t, 0.5 + 0 * t)[0] == pytest.approx(0.5)
    assert crossing_time(t, 2 + t, 1 + t)[0] is None
    # with errors (DSMC): sign flips within noise do not count; the crossing is the last flip before the
    # difference stands `sigmas` errors on the other side
    t = np.arange(6.0)
    d = np.array([0.1, 0.05, -0.001, 0.002, -0.05, -0.06])
    assert crossing_time(t, d, 0 * d, err=np.full(6, 0.01))[0] == pytest.approx(3 + 0.002 / 0.052)
    assert crossing_time(t, d[:4], 0 * d[:4], err=np.full(4, 0.01))[0] is None
    assert crossing_time(t, d, 0 * d)[0] == pytest.approx(1 + 0.05 / 0.051)  # no errors: the first flip
    # a first point within noise on the wrong side does not make a relaxation a crossing (start known: +1)
    noisy = np.array([-0.002, 0.004, 0.02, 0.03, 0.02, 0.01])
    assert crossing_time(t, noisy, 0 * noisy, err=np.full(6, 0.003), sigmas=4, start=1)[0] is None


@pytest.mark.parametrize(
    "argv, words",
    [
        (["--hot", "1.0", "0.1", "--cold", "1.5", "0.0"], "hot must be hotter than cold"),
        (["--hot", "2.0", "-0.6", "--cold", "1.5", "0.0"], "hot a2 must be > -2/(d+2) = -0.5"),
        (["--hot", "2.0", "0.1", "--cold", "-1", "0.0"], "cold temperature must be in (0, inf)"),
        (["--hot", "2.0", "0.1", "--cold", "1.5", "0.0", "--target-temperature", "0"], "target-temperature"),
        (["--hot", "2.0", "0.1", "--cold", "1.5", "0.0", "--alpha", "1.2"], "alpha must be in [0, 1]"),
        (["--hot", "2.0", "0.1", "--cold", "1.5", "0.0", "--alpha", "1"], "alpha = 1"),
        (["--hot", "2.0", "x", "--cold", "1.5", "0.0"], "hot must be a number"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(argv, words, capsys):
    from granular_jax import cli

    base = {"--alpha": "0.3", "--target-temperature": "1"}
    for k, v in base.items():
        if k not in argv:
            argv = argv + [k, v]
    try:
        rc = cli.main(["mpemba", *argv])  # errors found by the command: returned
    except SystemExit as e:  # errors found by argparse: raised
        rc = e.code
    err = capsys.readouterr().err.strip()
    assert rc == 2 and words in err and "\n" not in err


def test_cli_json_keys(capsys, tmp_path):
    from granular_jax import cli

    png = tmp_path / "m.png"
    argv = ["mpemba", "--alpha", "0.3", "--hot", "1.55", "0.8", "--cold", "1.5", "-0.3", "--target-temperature", "1"]
    assert cli.main([*argv, "--outputs", "41", "--json", "--plot", str(png)]) == 0
    out = json.loads(capsys.readouterr().out)
    for k in ("crossing_time", "t", "T_hot", "T_cold", "a2_hot", "a2_cold", "engine", "effect", "plot"):
        assert k in out
    assert len(out["t"]) == 41 and png.stat().st_size > 0


@pytest.mark.slow
def test_dsmc_crossing_agrees_with_the_sonine_engine():
    """DSMC (N = 1000, 400 realisations per sample; ~25-50 s on 2 cores with its calibration) against the
    first-Sonine ODEs at the point above, where the effect is large: within 4 bootstrap standard errors of
    the DSMC crossing (half its bootstrap 16-84% range, ~0.010 here), so the first-Sonine truncation must be
    below that (measured: 0.0989 +- 0.0104 against 0.0935)."""
    son = mpemba(alpha=ALPHA, hot=HOT, cold=COLD, target_temperature=T1, t_max=0.5, n_outputs=51)
    r = mpemba(
        alpha=ALPHA, hot=HOT, cold=COLD, target_temperature=T1, engine="dsmc", particles=1000, realisations=400,
        t_max=0.5, n_outputs=51, seed=3,
    )  # fmt: skip
    assert r.crossing_time is not None and r.crossing_time_err is not None
    assert abs(r.crossing_time - son.crossing_time) < 4 * r.crossing_time_err
    # the initial states were sampled with the prescribed T and a2: T within 5 SE once the centre of mass is
    # removed ((N-1)/N), raw a2 within 5 SE plus the estimator's O(1/N) bias, -(2 + (d+12) a2)/(dN)
    # (observables.a2_bias: 6.6/N at a2 = 0.8, where a sampled state measures about 3.7/N)
    from granular_jax.dsmc.observables import a2_bias

    N = 1000
    for name, (T, a2) in (("hot", HOT), ("cold", COLD)):
        assert abs(getattr(r, f"T_{name}")[0] - T * (N - 1) / N) < 5 * getattr(r, f"T_{name}_err")[0]
        bias = abs(float(a2_bias(a2, 2, N)))
        assert abs(getattr(r, f"a2_{name}")[0] - a2) < 5 * getattr(r, f"a2_{name}_err")[0] + bias


def test_dsmc_refusals_before_any_work():
    for kw, words in (({"realisations": 1}, "realisations must be >= 2"), ({"seed": -1}, "seed must be")):
        with pytest.raises(ProgrammeError, match=words):
            mpemba(alpha=ALPHA, hot=HOT, cold=COLD, target_temperature=T1, engine="dsmc", particles=16, **kw)


def test_kovacs_result_needs_its_final_stage_in_tau():
    """The Sonine engine runs any stage (the Mpemba relaxations report in t); the Kovacs result refuses."""
    from granular_jax.kovacs import run_programme
    from granular_jax.mpemba import relaxation_programme

    with pytest.raises(ProgrammeError, match="final stage in tau"):
        run_programme(relaxation_programme(1.5, 0.0, 1.0, 1.0, 5), alpha=0.3)
