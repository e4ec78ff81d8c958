"""The first-Sonine theory and the Sonine engine under drag + noise and the Gaussian thermostat (issue 14).

The reference is an independent numpy/scipy implementation of docs/thermostats.md's (T2)-(T3) (DOP853, tight
tolerances); the closed forms (T4)-(T6) are checked against its long-time limit.
"""

import json
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import minimize_scalar

from granular_jax import theory as th
from granular_jax import thermostat_theory as tt
from granular_jax.interpreter import run_stages
from granular_jax.kovacs import run_programme
from granular_jax.programme import (
    Drive,
    Duration,
    Programme,
    ProgrammeError,
    SonineState,
    Stage,
    TemperatureCrossing,
    kovacs_programme,
)
from granular_jax.sonine import SonineModel
from granular_jax.sonine_engine import SonineEngine, TheoryEngine
from granular_jax.thermostats import Thermostat

DRAG = Thermostat("drag", 0.3)
GAUSS = Thermostat("gaussian")
WHITE = Thermostat()
D = 2


def coefficients(alpha, d=D):
    z = float(th.zeta0(alpha, d))
    zb = float(th.kurtosis_rate(alpha, d))
    a2s = float(th.a2_steady(alpha, d))
    return z, zb, a2s, 1 / (1 + 3 * a2s / 16)


def reference_rhs(alpha, thermostat, drive):
    """(T3) and (T2) as printed in docs/thermostats.md; `drive` is xi^2 (white, drag) or gamma_G (gaussian)."""
    z, zb, a2s, kappa = coefficients(alpha)
    xi2 = 0.0 if thermostat.kind == "gaussian" else drive
    rho = {"white": 0.0, "drag": -2 * thermostat.drag, "gaussian": 2 * drive}[thermostat.kind]

    def rhs(t, y):
        T, a2 = y
        dT = xi2 + rho * T - z * T**1.5 * (1 + 3 * a2 / 16)  # (T3)
        da2 = 2 * z * math.sqrt(T) * a2 + 2 * math.sqrt(T) * zb * (a2s - a2) - 2 * kappa * xi2 * a2 / T  # (T2)
        return [dT, da2]

    return rhs


def ref_solve(alpha, thermostat, drive, y0, t1, **kw):
    return solve_ivp(
        reference_rhs(alpha, thermostat, drive), (0, t1), y0, method="DOP853", rtol=1e-12, atol=1e-15, **kw
    )


# --- closed forms --------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "thermostat, alpha",
    [(t, a) for t in (WHITE, DRAG, GAUSS) for a in (0.0, 0.5, 0.9)] + [(DRAG, 1.0), (Thermostat("drag", 5.0), 0.5)],
)
def test_steady_state_of_the_equations_is_the_closed_form(thermostat, alpha):
    """Long relaxation of (T2)-(T3) under a fixed drive ends at steady_temperature(drive), steady_a2(T_s)."""
    drive = 0.4 if thermostat.kind == "gaussian" else 0.8
    sol = ref_solve(alpha, thermostat, drive, [2.0, 0.0], 300.0)
    T_end, a2_end = sol.y[:, -1]
    T_s = tt.steady_temperature(drive, alpha, D, thermostat)
    assert T_end == pytest.approx(T_s, rel=1e-9)
    assert a2_end == pytest.approx(tt.steady_a2(T_s, alpha, D, thermostat), rel=1e-8, abs=1e-13)
    assert tt.drive_for(T_s, alpha, D, thermostat) == pytest.approx(drive, rel=1e-13)
    if alpha == 1.0:  # the Maxwellian at xi^2 / (2 gamma)
        assert T_s == drive / (2 * thermostat.drag) and tt.steady_a2(T_s, alpha, D, thermostat) == 0.0


def test_closed_forms_limits():
    a = 0.3
    m = SonineModel.from_alpha(a, D)
    for T_s in (0.01, 1.0, 7.0):
        assert tt.drive_for(T_s, a, D, "white") == float(m.drive_xi2(T_s))  # (1.9), the same expression
        assert tt.drive_for(T_s, a, D) == pytest.approx(float(th.drive_for_temperature(T_s, a, D)) ** 2, rel=1e-14)
        assert tt.steady_temperature(tt.drive_for(T_s, a, D), a, D) == pytest.approx(T_s, rel=1e-14)
    for th_ in (WHITE, DRAG, GAUSS):
        assert tt.drive_for(0.0, a, D, th_) == 0.0 and tt.steady_temperature(0.0, a, D, th_) == 0.0
    a2s, B = float(th.a2_steady(a, D)), float(th.B_explicit(a, D))
    # drag: (1.10) as gamma -> 0, 0 as gamma -> inf; first order B a2_s / (B + g)
    assert tt.steady_a2(1.0, a, D, Thermostat("drag", 1e-12)) == pytest.approx(a2s, rel=1e-11)
    assert abs(tt.steady_a2(1.0, a, D, Thermostat("drag", 1e6))) < 1e-6
    z = float(th.zeta0(a, D))
    g = 2 * 10.0 / z
    assert tt.steady_a2(1.0, a, D, Thermostat("drag", 10.0)) == pytest.approx(B * a2s / (B + g), rel=0.05)
    # depends on gamma / sqrt(T_s) only
    assert tt.steady_a2(4.0, a, D, Thermostat("drag", 0.6)) == pytest.approx(
        tt.steady_a2(1.0, a, D, Thermostat("drag", 0.3)), rel=1e-14
    )
    # Gaussian: (T6), T_s proportional to gamma_G^2
    assert tt.steady_a2(0.5, a, D, GAUSS) == pytest.approx(B * a2s / (B - 1), rel=1e-14)
    assert tt.steady_temperature(0.2, a, D, GAUSS) == pytest.approx(4 * tt.steady_temperature(0.1, a, D, GAUSS))


# --- the Sonine engine against scipy ---------------------------------------------------------------


CASES = [(t, a) for t in (DRAG, GAUSS) for a in (0.0, 0.5, 0.9)] + [(DRAG, 1.0)]


@pytest.mark.parametrize("thermostat, alpha", CASES)
def test_physical_time_stages_against_scipy(thermostat, alpha):
    """A stage with outputs in t, then a crossing (the window's clock), from an arbitrary first-Sonine state."""
    T0, a2_0, T_s, T_x = 2.0, 0.03, 0.5, 0.2
    ts = (0.3, 1.0, 2.5)
    prog = Programme(
        SonineState(T=T0, a2=a2_0),
        (
            Stage(Drive(T_s=T_s), Duration(t=2.5), outputs=ts, output_unit="t"),
            Stage(Drive(T_s=0.1), TemperatureCrossing(T=T_x)),
        ),
    )
    rec1, rec2 = run_stages(prog, SonineEngine(alpha=alpha, dim=D, thermostat=thermostat))
    ref = ref_solve(alpha, thermostat, tt.drive_for(T_s, alpha, D, thermostat), [T0, a2_0], 2.5, t_eval=ts)
    np.testing.assert_allclose(rec1["T"], ref.y[0], rtol=1e-9)
    np.testing.assert_allclose(rec1["a2"], ref.y[1], rtol=1e-8, atol=1e-13)
    ev = lambda t, y: y[0] - T_x  # noqa: E731
    ev.terminal = True
    ref2 = ref_solve(alpha, thermostat, tt.drive_for(0.1, alpha, D, thermostat), ref.y[:, -1], 1e4, events=ev)
    assert rec2["t_end"] == pytest.approx(ref2.t_events[0][0], rel=1e-8)


@pytest.mark.parametrize("thermostat, alpha", [c for c in CASES if c[1] < 1])
def test_rescaled_stage_against_scipy(thermostat, alpha):
    """A stage reported in tau (1.18) of its drive, (T7), from a state off its steady state (x0, u0 != 0)."""
    T_s, taus = 0.5, np.linspace(0.0, 1.5, 6)
    prog = Programme(SonineState(T=0.6, a2=0.0), (Stage(Drive(T_s=T_s), Duration(tau=1.5), outputs=taus),))
    eng = SonineEngine(alpha=alpha, dim=D, thermostat=thermostat)
    (rec,) = run_stages(prog, eng)
    z = float(th.zeta0(alpha, D))
    t = 2 * taus / (z * math.sqrt(T_s))
    ref = ref_solve(alpha, thermostat, tt.drive_for(T_s, alpha, D, thermostat), [0.6, 0.0], t[-1], t_eval=t)
    # the reference's beta - 1 comes from T at rtol 1e-12: atol 2e-12
    np.testing.assert_allclose(rec["beta_minus_1"], np.sqrt(T_s / ref.y[0]) - 1, rtol=1e-8, atol=2e-12)
    np.testing.assert_allclose(rec["a2"], ref.y[1], rtol=1e-8, atol=1e-13)


def reference_kovacs(prog, alpha, thermostat):
    """The whole Kovacs programme (a window ending at a crossing, then the matched drive) with scipy; returns
    (t_w, a2(t_w), beta - 1 as a function of tau (dense), the final drive's T_s)."""
    window, final = prog.stages
    F = final.drive.target
    a2_0 = tt.steady_a2(1.0, alpha, D, thermostat)
    ev = lambda t, y: y[0] - F  # noqa: E731
    ev.terminal = True
    w = ref_solve(alpha, thermostat, tt.drive_for(window.drive.T_s, alpha, D, thermostat), [1.0, a2_0], 1e5, events=ev)
    t_w, a2_w = w.t_events[0][0], w.y_events[0][0][1]
    z = float(th.zeta0(alpha, D))
    t1 = 2 * final.end.tau / (z * math.sqrt(F))
    fin = ref_solve(alpha, thermostat, tt.drive_for(F, alpha, D, thermostat), [F, a2_w], t1, dense_output=True)
    return t_w, a2_w, lambda tau: math.sqrt(F / fin.sol(2 * tau / (z * math.sqrt(F)))[0]) - 1


@pytest.mark.parametrize("alpha", [0.0, 0.5, 0.9])
@pytest.mark.parametrize("protocol, R, F", [("cooling", 0.0, 0.1), ("heating", 4.0, 2.0)])
def test_drag_kovacs_against_scipy(alpha, protocol, R, F):
    prog = kovacs_programme(protocol, R, temperature_change=F, tau_max=1.0, n_outputs=6)
    res = run_programme(prog, alpha=alpha, dim=D, thermostat=DRAG)
    t_w, a2_w, bm1 = reference_kovacs(prog, alpha, DRAG)
    assert res.meta["t_w"] == pytest.approx(t_w, rel=1e-8)
    assert res.a2[0] == pytest.approx(a2_w, rel=1e-8)
    ref = np.array([bm1(s) for s in res.tau])
    scale = np.max(np.abs(ref))
    np.testing.assert_allclose(res.beta_minus_1, ref, rtol=0, atol=1e-6 * scale)  # 6 digits of the hump
    ext = res.extremum
    opt = minimize_scalar(lambda s: -np.sign(ext["beta_minus_1"]) * bm1(s), bounds=(0.01, 0.9), method="bounded",
                          options={"xatol": 1e-9})  # fmt: skip
    assert ext["beta_minus_1"] == pytest.approx(bm1(opt.x), rel=1e-6)
    assert ext["tau"] == pytest.approx(opt.x, rel=1e-4)
    assert res.meta["thermostat"] == "drag" and res.meta["drag"] == 0.3
    assert res.meta["a2_steady"] == tt.steady_a2(F, alpha, D, DRAG)


# --- the physics of the two baths --------------------------------------------------------------------


GAUSSIAN_PROGRAMMES = [
    kovacs_programme("cooling", 0.0, temperature_change=0.1, tau_max=1.0, n_outputs=6),
    kovacs_programme("cooling", 0.25, tau_w=0.5, tau_max=1.0, n_outputs=6),
    kovacs_programme("heating", 4.0, temperature_change=2.0, tau_max=1.0, n_outputs=6),
    # R = inf: the window is an unbounded gamma_G for no time, a rescale (sonine_engine.apply)
    kovacs_programme("heating", math.inf, temperature_change=2.0, tau_max=1.0, n_outputs=6),
]


@pytest.mark.parametrize("engine", ["sonine", "theory"])
@pytest.mark.parametrize("prog", GAUSSIAN_PROGRAMMES, ids=["cool-F", "cool-tau_w", "heat-F", "heat-inf"])
def test_gaussian_thermostat_has_no_hump(prog, engine):
    """a2 never leaves a2_H (T6) under the Gaussian thermostat: beta - 1 at round-off; white noise's hump."""
    for alpha in (0.3, 0.9):
        g = run_programme(prog, alpha=alpha, dim=D, engine=engine, thermostat="gaussian")
        assert np.max(np.abs(g.beta_minus_1)) < 1e-14
        assert g.meta["thermostat"] == "gaussian" and g.meta["drag"] == 0.0
        if prog is GAUSSIAN_PROGRAMMES[0]:  # white noise: its hump (one programme: the compiles are the cost)
            w = run_programme(prog, alpha=alpha, dim=D, engine=engine)
            assert np.max(np.abs(w.beta_minus_1)) > 5e-5


def _hump(prog, alpha, thermostat):
    return run_programme(prog, alpha=alpha, dim=D, thermostat=thermostat).extremum["beta_minus_1"]


@pytest.mark.parametrize("alpha", [0.3, 0.9])
@pytest.mark.parametrize("protocol, R, F", [("cooling", 0.0, 0.1), ("heating", 4.0, 2.0)])
def test_drag_hump_keeps_the_sign_pattern_and_shrinks(alpha, protocol, R, F):
    """The paper's sign (cooling: beta maximum for alpha < alpha_c, minimum above; heating reversed) at small
    gamma, close to white noise's, and a hump that vanishes as gamma grows (a2* -> 0, (T5))."""
    prog = kovacs_programme(protocol, R, temperature_change=F, tau_max=1.0, n_outputs=6)
    white = _hump(prog, alpha, None)
    sign = (1 if alpha < th.ALPHA_C else -1) * (1 if protocol == "cooling" else -1)
    assert np.sign(white) == sign
    humps = [_hump(prog, alpha, Thermostat("drag", g)) for g in (0.01, 1.0, 10.0)]
    assert all(np.sign(h) == sign for h in humps)
    assert humps[0] == pytest.approx(white, rel=0.1)
    assert abs(humps[0]) > abs(humps[1]) > abs(humps[2]) and abs(humps[2]) < 0.05 * abs(white)


def test_drag_at_alpha_one_relaxes_to_the_maxwellian():
    gamma = 0.5
    ts = (1.0, 10.0, 40.0)
    prog = Programme(
        SonineState(T=3.0, a2=0.1), (Stage(Drive(T_s=1.0), Duration(t=40.0), outputs=ts, output_unit="t"),)
    )
    (rec,) = run_stages(prog, SonineEngine(alpha=1.0, dim=D, thermostat="drag", drag=gamma))
    xi2 = tt.drive_for(1.0, 1.0, D, Thermostat("drag", gamma))
    assert xi2 == 2 * gamma * 1.0
    assert rec["T"][-1] == pytest.approx(xi2 / (2 * gamma), rel=1e-12)
    assert abs(rec["a2"][-1]) < 1e-12 and rec["a2"][0] > 0


# --- white noise unchanged, and refusals -------------------------------------------------------------


def test_white_results_are_the_stored_ones_bit_for_bit():
    """tests/data/golden_cli.json's kovacs outputs (written before issue 14), on both deterministic engines."""
    stored = json.loads((Path(__file__).parent / "data" / "golden_cli.json").read_text())["commands"]
    cases = {
        "kovacs_sonine": (kovacs_programme("cooling", 0.0, temperature_change=0.01, tau_max=1.0, n_outputs=6), 0.3),
        "kovacs_theory": (kovacs_programme("cooling", 0.0, temperature_change=0.01, tau_max=1.0, n_outputs=6), 0.3),
        "kovacs_sonine_heating": (
            kovacs_programme("heating", math.inf, temperature_change=2.0, tau_max=1.0, n_outputs=5),
            0.8,
        ),
    }
    for name, (prog, alpha) in cases.items():
        ref = stored[name]["stdout"]
        engine = ref["engine"]
        for thermostat in (None, "white", WHITE):
            got = run_programme(prog, alpha=alpha, dim=D, engine=engine, thermostat=thermostat).to_dict()
            for key in ("tau", "beta_minus_1", "a2", "A2_ini", "extremum", "a2_steady", "B", "a2_ini", "t_w"):
                assert got[key] == ref[key], (name, key)
            assert got["thermostat"] == "white" and got["drag"] == 0.0


def _one_line_error(fn, *words):
    with pytest.raises(ProgrammeError) as e:
        fn()
    msg = str(e.value)
    assert "\n" not in msg and all(w in msg for w in words), msg


def test_bad_input_is_refused_in_one_line():
    prog = kovacs_programme("cooling", 0.0, temperature_change=0.1)
    _one_line_error(lambda: Thermostat("drag", -1.0), "drag")
    _one_line_error(lambda: Thermostat("white", 0.5), "drag")
    _one_line_error(lambda: Thermostat("drag"), "drag > 0")
    _one_line_error(lambda: run_programme(prog, alpha=0.5, thermostat="white", drag=0.5), "drag")
    _one_line_error(lambda: run_programme(prog, alpha=1.0), "alpha = 1")
    _one_line_error(lambda: run_programme(prog, alpha=1.0, thermostat="gaussian"), "alpha = 1", "gaussian")
    _one_line_error(lambda: SonineEngine(alpha=1.0, thermostat="gaussian"), "alpha = 1")
    _one_line_error(lambda: TheoryEngine(alpha=1.0), "alpha = 1")
    # drag at alpha = 1: tau (1.18) is undefined, so the Kovacs result (reported in tau) is refused
    _one_line_error(lambda: run_programme(prog, alpha=1.0, thermostat=Thermostat("drag", 0.3)), "alpha = 1", "tau")
    tau_stage = Programme(SonineState(T=1.0), (Stage(Drive(T_s=1.0), Duration(tau=1.0), name="final"),))
    _one_line_error(lambda: run_stages(tau_stage, SonineEngine(alpha=1.0, thermostat=DRAG)), "tau", "'final'")
    with pytest.raises(ValueError):
        tt.steady_a2(-1.0, 0.5, D, DRAG)


@pytest.mark.parametrize("alpha", [0.3, 0.9])
def test_theory_engine_first_order_hump_with_drag(alpha):
    """(T8) against the Sonine engine's (T7): the same hump to first order in a2 (a few per cent)."""
    prog = kovacs_programme("cooling", 0.0, temperature_change=0.1, tau_max=1.0, n_outputs=6)
    for g in (0.01, 1.0):
        so = run_programme(prog, alpha=alpha, dim=D, thermostat=Thermostat("drag", g))
        te = run_programme(prog, alpha=alpha, dim=D, engine="theory", thermostat=Thermostat("drag", g))
        assert te.extremum["beta_minus_1"] == pytest.approx(so.extremum["beta_minus_1"], rel=0.03)
        assert te.extremum["tau"] == pytest.approx(so.extremum["tau"], rel=0.03)
        np.testing.assert_allclose(te.beta_minus_1, so.beta_minus_1, atol=0.03 * abs(so.extremum["beta_minus_1"]))
