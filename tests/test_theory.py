"""Closed forms of the first-Sonine theory against the paper's equations."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from granular_jax import theory as th
from granular_jax.precision import float64

ALPHAS = (0.0, 0.3, 0.8)


def test_table1_rows_2_and_3():
    # Table I: B from (1.15) and from (eq:B) at alpha = 0 / 0.3 / 0.8, d = 2 (printed to 3 decimals).
    for a, b15, beq in zip(ALPHAS, (1.422, 1.555, 2.602), (1.652, 1.753, 2.507)):
        assert abs(float(th.B_gmt12(a, 2)) - b15) < 1e-3
        assert abs(float(th.B_explicit(a, 2)) - beq) < 1e-3


def test_values_worked_out_from_the_equations():
    # (1.10) at alpha = 0.3, d = 2: 16 * 0.7 * 0.82 / (73 + 112 - 14.4 - 31.5 + 30 * 0.7 * 0.09)
    assert math.isclose(float(th.a2_steady(0.3)), 16 * 0.7 * 0.82 / (73 + 112 - 14.4 - 31.5 + 1.89), rel_tol=1e-12)
    # Fig. 6 caption: a2_HCS / a2_s close to 2.33 at alpha = 0.3.
    assert abs(float(th.a2_hcs(0.3) / th.a2_steady(0.3)) - 2.33) < 0.01
    # Sec. III.A: |a2_s| <= 0.086 over the whole range (its maximum is at alpha = 0).
    grid = np.linspace(0, 1, 1001)  # numpy in: the theory runs in float64 (granular_jax.precision)
    assert float(np.max(np.abs(th.a2_steady(grid)))) == pytest.approx(16 / 185, rel=1e-12)
    assert 16 / 185 <= 0.0865
    # zeta0 (1.8): sqrt(pi)(1 - a^2) in d = 2, 4 sqrt(pi)(1 - a^2)/3 in d = 3.
    assert math.isclose(float(th.zeta0(0.3, 2)), math.sqrt(math.pi) * 0.91, rel_tol=1e-12)
    assert math.isclose(float(th.zeta0(0.3, 3)), 4 * math.sqrt(math.pi) * 0.91 / 3, rel_tol=1e-12)


@pytest.mark.parametrize("dim", [2, 3])
def test_B_lines_of_eqB_agree_within_0p4_percent(dim):
    a = np.concatenate([np.linspace(0, 0.70, 71), np.linspace(0.72, 0.99, 28)])
    ratio = np.asarray(th.B_ratio(a, dim)) / np.asarray(th.B_explicit(a, dim))
    # The "up to 0.4%": the largest gap is 0.417% near alpha = 0.47 (d = 2), 0.33% (d = 3).
    assert np.all(np.abs(ratio - 1) < 0.0042)
    assert np.max(np.abs(ratio - 1)) > 0.003  # the two lines do differ
    # B > 3/4 (so gamma > 0, Eq. 2.12) everywhere.
    assert np.all(np.asarray(th.B_explicit(a, dim)) > 0.75)
    assert np.all(np.asarray(th.gamma(th.B_explicit(a, dim))) > 0)


def test_alpha_c_is_the_sign_change():
    assert float(th.a2_steady(th.ALPHA_C)) == 0.0
    assert float(th.a2_hcs(th.ALPHA_C)) == 0.0
    assert float(th.a2_steady(th.ALPHA_C - 1e-3)) > 0 > float(th.a2_steady(th.ALPHA_C + 1e-3))
    assert math.isnan(float(th.B_ratio(th.ALPHA_C)))  # the first line of (eq:B) is 0/0 there


def test_steady_temperature_inverts_and_satisfies_1p9():
    for d in (2, 3):
        for a in (0.0, 0.3, 0.8):
            xi = th.drive_for_temperature(2.5, a, d)
            Ts = th.steady_temperature(xi, a, d)
            assert math.isclose(float(Ts), 2.5, rel_tol=1e-12)
            # (1.9): xi^2 = zeta0 T_s^(3/2) (1 + 3 a2_s/16)
            assert math.isclose(
                float(xi**2), float(th.zeta0(a, d) * Ts**1.5 * (1 + 3 * th.a2_steady(a, d) / 16)), rel_tol=1e-12
            )
            # T_s scales as xi^(4/3) (hard particles).
            assert math.isclose(float(th.steady_temperature(2 * xi, a, d) / Ts), 2 ** (4 / 3), rel_tol=1e-12)


def test_hump_extremum_is_the_zero_of_the_derivative():
    B = th.B_explicit(0.3)
    s_star, val = th.hump_extremum(0.15, 0.065, B)
    f = lambda s: th.hump(s, 0.15, 0.065, B)
    assert abs(float(jax.grad(f)(s_star))) < 1e-14
    assert float(val) > float(f(s_star * 0.9)) and float(val) > float(f(s_star * 1.1))


def test_moment_ratio():
    # (eq:moment): n = 0 and n = 2 are uncorrected; n = 3 is 1 + 3 a2/16 as in (1.7).
    assert float(th.relative_velocity_moment(0, 0.1)) == 1.0
    assert float(th.relative_velocity_moment(2, 0.1)) == 1.0
    assert math.isclose(float(th.relative_velocity_moment(3, 0.1)), 1 + 0.3 / 16)


def test_long_time_pieces_are_consistent():
    B = th.B_explicit(0.3)
    g = th.gamma(B)
    # (2.15) solves dA21/ds + 4B A21 = (2.14bis) for the e^{-3s} term.
    s = 2.0
    lhs = -3 * th.A21_long_time(s, 1.3, B) + 4 * B * th.A21_long_time(s, 1.3, B)
    assert math.isclose(float(lhs), float(th.long_time_source(s, 1.3, B)), rel_tol=1e-12)
    # (2.21) = (2.18): -64 gamma = -12/(4B - 3).
    assert math.isclose(float(th.universal_slope(B)), float(-12 / (4 * B - 3)), rel_tol=1e-12)
    ratio = th.A2_long_time(s, 1.3, 0.065, B) / th.beta_long_time(s, 1.3, 0.065, B)
    assert math.isclose(float(ratio), float(-64 * g), rel_tol=1e-12)


@pytest.mark.parametrize("dtype", [jnp.float32, jnp.float64])
def test_dtype_is_kept_and_extremes_are_finite(dtype):
    # JAX arrays of a given dtype (float64 ones exist only in x64 mode, which the user turns on for them)
    with jax.enable_x64(dtype == jnp.float64):
        _dtype_kept(dtype)


def _dtype_kept(dtype):
    for f in (th.zeta0, th.a2_steady, th.a2_hcs, th.B_explicit, th.B_gmt12, th.kurtosis_rate):
        for a in (0.0, th.ALPHA_C, 0.999):
            out = f(jnp.asarray(a, dtype))
            assert out.dtype == dtype
            assert bool(jnp.isfinite(out))
    # alpha -> 1: zeta0 -> 0, B -> inf, zeta0 B finite and continuous.
    assert float(th.zeta0(jnp.asarray(1.0, dtype))) == 0.0
    assert math.isinf(float(th.B_explicit(jnp.asarray(1.0, dtype))))
    k1, k2 = float(th.kurtosis_rate(jnp.asarray(1.0, dtype))), float(th.kurtosis_rate(jnp.asarray(0.9999, dtype)))
    assert math.isclose(k1, k2, rel_tol=1e-3)


def test_grad_in_alpha_matches_finite_difference():
    f = lambda a: th.hump_extremum(th.a2_hcs(a), th.a2_steady(a), th.B_explicit(a))[1]
    for a in (0.0 + 0.05, 0.3, 0.8):
        g = float(float64(jax.grad(f))(a))  # our own grad, run in float64 as the package's calls are
        h = 1e-6
        fd = (float(f(a + h)) - float(f(a - h))) / (2 * h)
        assert math.isclose(g, fd, rel_tol=1e-6, abs_tol=1e-12)
