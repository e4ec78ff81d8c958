"""The window that maximises the hump, by gradient through diffrax, against finite differences and a grid."""

from __future__ import annotations

import jax
import pytest

from granular_jax.optimal_window import optimal_hump_window


@pytest.mark.slow  # ~35 s for the three (compiling the vmapped grid, BFGS and the gradient)
@pytest.mark.parametrize("alpha, R", [(0.3, 0.04), (0.8, 4.0), (0.0, 0.25)])
def test_the_gradient_optimum_is_the_grid_optimum(alpha, R):
    r = optimal_hump_window(alpha, 2, R)
    # the grid's best point is within one spacing of the optimum, and no grid point beats it
    assert abs(r["grid_best_tau_w"] - r["tau_w"]) <= r["grid_spacing"]
    assert abs(r["beta_minus_1"]) >= abs(r["grid_best_beta_minus_1"]) * (1 - 1e-12)
    # a stationary point: the gradient is ~0 against the hump's scale per unit tau_w
    assert abs(r["gradient"]) * r["tau_w"] < 1e-5 * abs(r["beta_minus_1"])
    # found from half the A2 optimum, it is the A2 optimum: the final stage starts at beta = 1, so the window
    # acts only through a2(t_w) - a2_s, and the hump grows monotonically with it (module docstring)
    assert r["converged"] and r["optimiser_steps"] > 2
    assert r["tau_w"] == pytest.approx(r["start"]["tau_w"], rel=1e-6)
    assert r["beta_minus_1"] == pytest.approx(r["start"]["beta_minus_1"], rel=1e-9)


def test_gradient_of_the_hump_in_tau_w_matches_finite_differences():
    from granular_jax.optimal_window import _hump_grad, _hump_jit
    from granular_jax.sonine import SonineModel

    with jax.enable_x64(True):
        m = SonineModel.from_alpha(0.3)
        R, tm = jax.numpy.asarray(0.04), jax.numpy.asarray(10.0)
        g = float(_hump_grad(m, R, jax.numpy.asarray(0.2), tm))
        h = 1e-5
        up, down = (float(_hump_jit(m, R, jax.numpy.asarray(0.2 + e), tm)) for e in (h, -h))
    # central differences: truncation ~h^2 (1e-10 relative), the solves' rtol 1e-10 over 2h: ~1e-6 relative
    assert g == pytest.approx((up - down) / (2 * h), rel=1e-5)


def test_bad_ratio_and_no_window_at_alpha_c():
    from granular_jax.programme import ProgrammeError
    from granular_jax.theory import ALPHA_C

    with pytest.raises(ProgrammeError, match="temperature-ratio"):
        optimal_hump_window(0.3, 2, 1.0)
    with pytest.raises(ProgrammeError, match="no extremum|no hump"):
        optimal_hump_window(ALPHA_C, 2, 0.04)  # a2_s = 0: A2 undefined, no hump
