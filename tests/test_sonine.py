"""The Sonine ODE engine against scipy's DOP853, the closed form (2.13) and the paper's bounds."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from granular_jax import theory as th
from granular_jax.kovacs import kovacs, optimal_waiting_time, run_programme, window_A2_curve
from granular_jax.programme import kovacs_programme
from granular_jax.sonine import (
    SonineModel,
    physical_rhs,
    rescaled_extremum,
    rescaled_rhs,
    solve_physical,
    solve_rescaled,
)


def reference_kovacs(alpha, R, tau_w=None, F=None, taus=None, d=2, method="DOP853", atol=1e-14):
    """Independent numpy/scipy version written from (1.7), (1.13)-(1.14) and (1.17) as printed."""
    z, a2s, B = float(th.zeta0(alpha, d)), float(th.a2_steady(alpha, d)), float(th.B_explicit(alpha, d))
    Ts1 = R  # T_s(xi0) = 1
    xi2 = z * (1 + 3 * a2s / 16) * Ts1**1.5

    def window(t, y):
        T, a2 = y
        dT = xi2 - z * T**1.5 * (1 + 3 * a2 / 16)  # (1.7)
        if Ts1 == 0:  # beta -> 0 limit of (1.14): beta da2/dt -> 2 zeta0 sqrt(T) beta [...]
            da2 = 2 * z * math.sqrt(T) * (a2 + B * (a2s - a2))
        else:
            beta = math.sqrt(Ts1 / T)
            da2 = 2 * z * math.sqrt(Ts1) * ((1 - beta**3) * a2 + B * (a2s - a2)) / beta  # (1.14)
        return [dT, da2]

    if tau_w is not None:
        t_w = 2 * tau_w / (z * math.sqrt(Ts1))  # (1.18)
        sol = solve_ivp(window, (0, t_w), [1.0, a2s], method=method, rtol=1e-10, atol=1e-14)
        T_w, a2_w = sol.y[:, -1]
    else:
        ev = lambda t, y: y[0] - F
        ev.terminal = True
        sol = solve_ivp(window, (0, 1e12), [1.0, a2s], method=method, rtol=1e-10, atol=1e-14, events=ev)
        a2_w = sol.y_events[0][0][1]

    def final(tau, y):  # (1.17) in (beta, A2) as printed, written in x = beta - 1, w = A2 - 1
        x, w = y
        beta, A2 = 1 + x, 1 + w
        omb3 = -x * (3 + 3 * x + x * x)  # 1 - beta^3
        return [omb3 + 3 * a2s / 16 * (A2 - beta**3), 4 * (omb3 * A2 + B * (1 - A2)) / beta]

    sol = solve_ivp(final, (0, taus[-1]), [0.0, a2_w / a2s - 1], t_eval=taus, method=method, rtol=1e-12, atol=atol)
    return a2_w / a2s, sol.y[0]


@pytest.mark.parametrize(
    "alpha,protocol,R,tau_w,F",
    [
        (0.3, "cooling", 0.0, None, 0.01),  # the paper's free-cooling window
        (0.0, "cooling", 0.04, 0.3, None),
        (0.8, "cooling", 0.25, None, 0.5),
        (0.3, "heating", 4.0, 0.2, None),
        (0.8, "heating", 9.0, None, 3.0),
    ],
)
def test_sonine_engine_against_scipy_dop853(alpha, protocol, R, tau_w, F):
    taus = np.linspace(0, 3, 31)
    res = run_programme(
        kovacs_programme(protocol, R, tau_w=tau_w, temperature_change=F, outputs=tuple(taus), tau_max=3.0),
        alpha=alpha,
        engine="sonine",
    )
    A2_ref, bm1_ref = reference_kovacs(alpha, R, tau_w=tau_w, F=F, taus=taus)
    assert res.A2_ini == pytest.approx(A2_ref, rel=1e-8)
    # beta - 1 is ~1e-3: compare with an absolute tolerance 1e-6 of its scale.
    scale = np.max(np.abs(bm1_ref))
    assert np.max(np.abs(res.beta_minus_1 - bm1_ref)) < 1e-6 * scale + 1e-13


@pytest.mark.parametrize("alpha", [pytest.param(0.99, marks=pytest.mark.slow), 0.999])  # 0.99: slow suite (~19 s)
def test_near_elastic_curve_against_explicit_solver(alpha):
    # Stiff (B ~ 1/(1 - alpha)): the engine switches to implicit Kvaerno5 with atol scaled to the
    # hump (~1e-7 .. 1e-10 here). Check it against explicit Tsit5 with a tiny atol and many steps.
    from granular_jax.sonine import Tolerances

    taus = np.linspace(0, 2, 21)
    res = run_programme(
        kovacs_programme("cooling", 0.0, temperature_change=0.01, outputs=tuple(taus), tau_max=2.0), alpha=alpha
    )
    m = SonineModel.from_alpha(alpha)
    y0 = np.array([0.0, res.meta["a2_ini"] - float(m.a2_s)])
    ref = solve_rescaled(m, y0, taus, tol=Tolerances(rtol=1e-12, atol=1e-30, max_steps=400000))
    scale = np.max(np.abs(np.asarray(ref[:, 0])))
    assert np.max(np.abs(res.beta_minus_1 - np.asarray(ref[:, 0]))) < 1e-6 * scale


def test_no_recompilation_when_alpha_or_window_changes(monkeypatch):
    import granular_jax.sonine as sonine

    traces = {"n": 0}
    real = sonine.rescaled_rhs

    def counting(tau, y, args):
        traces["n"] += 1
        return real(tau, y, args)

    monkeypatch.setattr(sonine, "rescaled_rhs", counting)
    m = SonineModel.from_alpha(0.3)
    ts = np.linspace(0, 2, 11)
    solve_rescaled(m, np.array([0.0, 0.05]), ts)
    n_first = traces["n"]
    assert n_first > 0
    for a, u in ((0.0, 0.1), (0.8, -0.01), (0.5, 0.02)):
        solve_rescaled(SonineModel.from_alpha(a), np.array([0.0, u]), ts)
    assert traces["n"] == n_first  # alpha, B, a2_s and the initial state are array leaves: no retrace


def test_steady_point_is_a_fixed_point():
    # the right-hand sides are kernels: called directly with float64 data, in x64 mode
    with jax.enable_x64(True):
        _steady_point_is_a_fixed_point()


def _steady_point_is_a_fixed_point():
    for a in (0.0, 0.3, 0.8):
        m = SonineModel.from_alpha(a)
        assert np.allclose(rescaled_rhs(0.0, jnp.zeros(2), m), 0.0, atol=1e-16)
        T_s = 1.7
        xi2 = m.zeta0 * (1 + 3 * m.a2_s / 16) * T_s**1.5
        assert np.allclose(physical_rhs(0.0, jnp.asarray([T_s, m.a2_s]), (m, xi2)), 0.0, atol=1e-15)


def test_free_cooling_relaxes_to_B_a2s_over_B_minus_1():
    for a in (0.0, 0.3, 0.8):
        m = SonineModel.from_alpha(a)
        _, y, _, _ = solve_physical(m, 0.0, np.array([1.0, 0.0]), 1e6)
        target = float(m.B * m.a2_s / (m.B - 1))
        assert float(y[1]) == pytest.approx(target, rel=1e-6)
        # within 0.6% of a2_HCS (eq:a2hcs), as the issue states
        assert abs(target / float(th.a2_hcs(a)) - 1) < 0.006


def test_2p13_error_shrinks_like_epsilon_squared():
    # Scale a2_s by eps at fixed alpha and A2_ini: (2.13) is first order, so its error is O(eps^2).
    a = 0.3
    taus = np.linspace(0, 3, 61)
    errs = []
    for eps in (1.0, 0.5, 0.25, 0.125):
        m = SonineModel.from_alpha(a, a2_s=eps * th.a2_steady(a))
        A2_ini = 2.3
        ys = solve_rescaled(m, np.array([0.0, (A2_ini - 1) * m.a2_s]), taus)
        first_order = th.hump(taus, A2_ini * m.a2_s, m.a2_s, m.B)
        errs.append(float(np.max(np.abs(ys[:, 0] - first_order))))
    ratios = [errs[i + 1] / errs[i] for i in range(3)]
    assert all(0.2 < r < 0.3 for r in ratios), ratios  # -> 1/4


@pytest.mark.parametrize("alpha", [0.0, 0.3, 0.6, 0.75, 0.8, 0.95])
def test_A2_bounds_cooling_and_heating(alpha):
    tau_w = np.linspace(0.02, 4, 40)
    bound = float(th.a2_hcs(alpha) / th.a2_steady(alpha))
    for R in (0.5, 0.04, 0.005):
        A2 = window_A2_curve(alpha, 2, R, tau_w)
        assert np.all(A2 > 1) and np.all(A2 < bound)
    for R in (2.0, 25.0, 1e4):
        A2 = window_A2_curve(alpha, 2, R, tau_w)
        assert np.all(A2 > 0) and np.all(A2 < 1)
    # The F windows, R = 0 and R = inf included.
    for R, F in ((0.0, 0.01), (0.0, 1e-4), (0.3, 0.31)):
        r = kovacs(alpha=alpha, protocol="cooling", temperature_ratio=R, temperature_change=F, engine="theory")
        assert 1 < r.A2_ini < bound
    for R, F in ((math.inf, 2.0), (math.inf, 100.0), (5.0, 4.9)):
        r = kovacs(alpha=alpha, protocol="heating", temperature_ratio=R, temperature_change=F, engine="theory")
        assert 0 < r.A2_ini < 1


def test_R_infinity_limit_against_R_1e8():
    for a in (0.0, 0.3, 0.8):
        inf = kovacs(alpha=a, protocol="heating", temperature_ratio=math.inf, temperature_change=2.0)
        big = kovacs(alpha=a, protocol="heating", temperature_ratio=1e8, temperature_change=2.0)
        # linearised (1.14) limit: A2 = F^(-2/(1 + 3 a2_s/16))
        assert inf.A2_ini == pytest.approx(2.0 ** (-2 / (1 + 3 * float(th.a2_steady(a)) / 16)), rel=1e-12)
        assert big.A2_ini == pytest.approx(inf.A2_ini, rel=1e-7)
        assert np.max(np.abs(big.beta_minus_1 - inf.beta_minus_1)) < 1e-9


@pytest.mark.parametrize("engine", ["theory", "sonine"])
def test_table_II_sign_pattern(engine):
    # Table II: cooling, alpha < alpha_c -> T minimum (beta - 1 > 0); alpha > alpha_c -> T maximum;
    # heating reversed. a2_ini - a2_s has the sign of beta - 1.
    for alpha, low in ((0.3, False), (0.9, True)):
        c = kovacs(alpha=alpha, protocol="cooling", temperature_ratio=0.0, temperature_change=0.1, engine=engine)
        h = kovacs(alpha=alpha, protocol="heating", temperature_ratio=math.inf, temperature_change=2.0, engine=engine)
        sc = np.sign(c.extremum["beta_minus_1"])
        sh = np.sign(h.extremum["beta_minus_1"])
        assert sc == (-1 if low else 1)
        assert sh == -sc
        assert np.sign(c.meta["a2_ini"] - c.meta["a2_steady"]) == sc
        assert np.sign(h.meta["a2_ini"] - h.meta["a2_steady"]) == sh


@pytest.mark.parametrize(
    "dtype,alpha",
    [
        (jnp.float32, 0.0),
        (jnp.float64, 0.0),
        (jnp.float32, th.ALPHA_C),
        (jnp.float64, th.ALPHA_C),
        (jnp.float32, 0.95),
        pytest.param(jnp.float64, 0.99, marks=pytest.mark.slow),  # ~19 s; 1 - 1e-6 is the harder case
        (jnp.float64, 1 - 1e-6),
    ],
)
def test_extremes_are_finite(dtype, alpha):
    for protocol, R, F in (
        ("cooling", 0.0, 1e-3),
        ("cooling", 1e-8, 1e-3),
        ("heating", math.inf, 10.0),
        ("heating", 1e12, 10.0),
    ):
        r = kovacs(alpha=alpha, protocol=protocol, temperature_ratio=R, temperature_change=F, tau_max=50.0, dtype=dtype)
        assert np.all(np.isfinite(r.beta_minus_1)) and np.all(np.isfinite(r.a2))
        if r.meta["a2_steady"] == 0.0:
            # alpha_c exactly (float64): a2_s = 0, A2 undefined; the (T, a2) form still runs, no hump.
            assert r.A2_ini is None
            assert np.all(r.beta_minus_1 == 0)
        elif alpha == th.ALPHA_C:
            # float32 cannot hold alpha_c: a2_s ~ 1e-8 and A2 is the finite limit ratio; no visible hump.
            assert np.isfinite(r.A2_ini) and np.max(np.abs(r.beta_minus_1)) < 1e-7
        else:
            assert np.isfinite(r.A2_ini)
            # long times: back to the steady state
            assert abs(r.beta_minus_1[-1]) < 1e-6 * max(1e-3, np.max(np.abs(r.beta_minus_1))) + (
                1e-7 if dtype == jnp.float32 else 1e-15
            )


def test_programme_validation():
    from granular_jax.programme import Drive, Duration, ProgrammeError, Stage, TemperatureCrossing

    with pytest.raises(ProgrammeError, match="drive T_s"):
        Drive(T_s=-1.0)
    with pytest.raises(ProgrammeError, match="exactly one of t, tau or s"):
        Duration(t=1.0, tau=1.0)
    with pytest.raises(ProgrammeError, match="exactly one of t, tau or s"):
        Duration()
    with pytest.raises(ProgrammeError, match="> 0"):
        TemperatureCrossing(T=0.0)
    with pytest.raises(ProgrammeError, match="strictly increasing"):
        Stage(Drive(1.0), Duration(tau=1.0), outputs=(0.0, 0.5, 0.5))
    with pytest.raises(ProgrammeError, match="1 and R"):
        kovacs_programme("heating", 4.0, temperature_change=5.0)
    with pytest.raises(ProgrammeError, match="past the final stage's end"):
        run_programme(
            kovacs_programme("cooling", 0.0, temperature_change=0.1, tau_max=1.0, outputs=(0.0, 0.5, 2.0)), alpha=0.3
        )


def test_alpha_one_with_drive_is_refused():
    from granular_jax.programme import ProgrammeError

    with pytest.raises(ProgrammeError, match="alpha = 1"):
        kovacs(alpha=1.0, protocol="cooling", temperature_ratio=0.5, tau_w=1.0)
    # float32 near alpha = 1 (stiff, hump below resolution) is refused with the remedy named.
    with pytest.raises(ProgrammeError, match="float64"):
        kovacs(alpha=0.999, protocol="cooling", temperature_ratio=0.0, temperature_change=0.01, dtype=jnp.float32)


def test_grad_of_hump_extremum_in_alpha_matches_finite_difference():
    # our own jit and grad through the solves: float64 requested as a user would
    with jax.enable_x64(True):
        _grad_of_hump_extremum_in_alpha_matches_finite_difference()


def _grad_of_hump_extremum_in_alpha_matches_finite_difference():
    # A tau_w window (duration) under xi1, then the extremum of (1.17) found as an event: all in JAX.
    @jax.jit
    def extremum(alpha, R=0.04, tau_w=0.3):
        m = SonineModel.from_alpha(alpha)
        xi2 = m.zeta0 * (1 + 3 * m.a2_s / 16) * R**1.5
        t_w = 2 * tau_w / (m.zeta0 * jnp.sqrt(R))
        _, y, _, _ = solve_physical(m, xi2, jnp.stack([jnp.ones_like(alpha), m.a2_s]), t_w)
        y0 = jnp.stack([jnp.sqrt(1.0 / y[0]) - 1, y[1] - m.a2_s])
        return rescaled_extremum(m, y0, 5.0)[1]

    for a in (0.3, 0.8):
        g = float(jax.jit(jax.grad(extremum))(jnp.asarray(a)))
        h = 1e-5
        fd = (float(extremum(jnp.asarray(a + h))) - float(extremum(jnp.asarray(a - h)))) / (2 * h)
        assert g == pytest.approx(fd, rel=1e-5)


def test_optimal_waiting_time_and_divergence_of_t_w():
    taus, ts = [], []
    for R in (0.25, 0.04, 0.005, 1e-4):
        tau_star, t_star, A2_star = optimal_waiting_time(0.3, 2, R)
        grid = np.linspace(0.005, 3, 600)
        A2 = window_A2_curve(0.3, 2, R, grid)
        assert A2_star == pytest.approx(A2.max(), rel=1e-4)
        taus.append(tau_star)
        ts.append(t_star)
    assert all(b < a for a, b in zip(taus, taus[1:]))  # tau_w* -> 0 as R -> 0 ...
    assert all(b > a for a, b in zip(ts, ts[1:]))  # ... while t_w* grows without bound
