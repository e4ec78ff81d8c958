"""The exact block scheme (issue 11, item 2): K candidates per loop iteration, the one-pair process kept.

Each iteration draws a realisation's next K candidates and processes the longest prefix in which no
particle repeats, cut right after any candidate that changes the rule for the next ones. Against K = 1
(one candidate per iteration, the one-pair process by construction) every count must be identical:
candidates, accepted collisions, majorant violations and adaptations; the outputs equal to float32
rounding (the vectorised arithmetic may round differently; 1e-5 relative here, measured <= 3e-7 in T).
Each test forces one cut often: repeats (N = 8), majorant raises (g_max started far too low),
adaptations and crossings (a free-cooling window), count stops (an s grid), kicks (`--scheme kicks`),
output / stage-end times (every stage has them).
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from granular_jax.dsmc import engine
from granular_jax.dsmc.run import execute
from granular_jax.dsmc.runner import Runner, default_block
from granular_jax.programme import (
    Drive,
    Duration,
    GaussianKick,
    Programme,
    RescaleTo,
    Stage,
    SteadyState,
    TemperatureCrossing,
)
from granular_jax.thermostats import Thermostat

ONE = jax.devices()[:1]


def _programme():
    return Programme(
        SteadyState(T_s=1.0, relax_tau=0.3),
        (
            Stage(Drive(0.0), TemperatureCrossing(0.5), action=RescaleTo(0.5), name="window"),  # adapt + cross
            Stage(
                Drive(0.5),
                Duration(s=3.0),
                outputs=(0.5, 1.0, 2.0, 3.0),
                output_unit="s",
                action=GaussianKick(1.5),
                name="s-grid",
            ),  # count stops
            Stage(Drive(1.5), Duration(tau=0.2), outputs=(0.05, 0.1, 0.2), name="final"),  # output times
        ),
    )


def _run(K, *, N=32, scheme="lazy", g_max0=None, devices=ONE, R=5, group_size=None, thermostat=None):
    r = Runner(
        alpha=0.3,
        dim=2,
        particles=N,
        realisations=R,
        seed=7,
        progress=False,
        scheme=scheme,
        candidates_per_step=K,
        devices=devices,
        group_size=group_size,
        thermostat=thermostat,
    )
    if g_max0 is not None:  # a majorant far too low: raises at every turn
        init = r.init_velocities

        def low(*a, **kw):
            init(*a, **kw)
            r.state = r._place(engine.eqx_replace(r.state, g_max=jnp.full((r.Rp,), g_max0, r.np_dtype)))

        r.init_velocities = low
    drag = thermostat is not None and thermostat.kind == "drag"
    recs = execute(_programme(), r, None if drag else 0.72, (lambda T_s: {"c": 1.0}) if drag else None)
    return r, recs


def _counts(r):
    s = r.state
    return {k: np.asarray(getattr(s, k))[: r.R] for k in ("n_cand", "n_acc", "n_viol", "n_adapt", "counter")}


def _same(a, b, rtol=1e-5):
    (r1, rec1), (r2, rec2) = a, b
    for k, v in _counts(r1).items():
        np.testing.assert_array_equal(v, _counts(r2)[k], err_msg=k)
    assert r1.candidates == r2.candidates
    for x, y in zip(rec1, rec2):
        for k in ("T", "a2", "s"):
            np.testing.assert_allclose(y[k], x[k], rtol=rtol, atol=1e-6, err_msg=k)  # a2 can be ~0
    np.testing.assert_allclose(r2.velocities(), r1.velocities(), rtol=0, atol=1e-4)


# (lazy, 8) and (kicks, 3) in the default suite, the other two pairs in the slow one (~45 s of compiling:
# the default suite's 10-minute budget)
@pytest.mark.parametrize(
    "K,scheme",
    [
        (8, "lazy"),
        (3, "kicks"),
        pytest.param(3, "lazy", marks=pytest.mark.slow),
        pytest.param(8, "kicks", marks=pytest.mark.slow),
    ],
)
def test_block_is_the_one_pair_process(K, scheme):
    _same(_run(1, scheme=scheme), _run(K, scheme=scheme))


@pytest.mark.parametrize("thermostat", [Thermostat("drag", 0.7), Thermostat("gaussian")])
def test_block_is_the_one_pair_process_under_other_thermostats(thermostat):
    # drag: each touched pair's Ornstein-Uhlenbeck step from its own last touch; gaussian: the majorant's
    # schedule (1 + gamma_G s)^-1 cuts the block at every adaptation (issue 14)
    a, b = _run(1, thermostat=thermostat), _run(8, thermostat=thermostat)
    if thermostat.kind == "gaussian":
        assert a[0].majorant_adaptations() >= a[0].R  # the schedule's cut is exercised
    _same(a, b)


def test_block_cut_at_repeated_particles():
    # N = 8, K = 8: most blocks hit a repeat after 1-3 pairs
    _same(_run(1, N=8), _run(8, N=8))


def test_block_cut_at_majorant_raises():
    a, b = _run(1, g_max0=0.5), _run(8, g_max0=0.5)
    assert a[0].majorant_violations() >= 3 * a[0].R  # the cut is exercised (~4.6 raises per realisation)
    _same(a, b)


def test_block_cut_at_adaptations_and_crossings():
    r, _ = _run(8)
    # the window cools from T_s = 0.72 to 0.5: sqrt(T) falls by 17%, one or two adaptations of 10% each
    n = np.asarray(r.state.n_adapt)[: r.R]
    assert np.all(n >= 1) and np.sum(n) >= 1.5 * r.R, n


def test_block_with_groups_devices_and_realisation_counts_bit_identical():
    if len(jax.devices()) < 2:
        pytest.skip("needs two (forced host) devices")
    ref, rec_ref = _run(8, R=6, group_size=6)
    r, rec = _run(8, R=5, devices=jax.devices()[:2], group_size=2)
    for a, b in zip(rec_ref, rec):
        for k in ("T", "a2", "s"):
            np.testing.assert_array_equal(a[k][:5], b[k])
    np.testing.assert_array_equal(ref.velocities()[:5], r.velocities())


def test_default_block_and_bad_value():
    assert default_block(1024) == 8 and default_block(10_000) == 8 and default_block(256) == 1
    assert default_block(1024, 3) == 1  # spheres: K = 1 (bit-identity across group sizes, runner.default_block)
    with pytest.raises(ValueError, match="candidates-per-step must be an integer >= 1"):
        Runner(alpha=0.3, dim=2, particles=8, realisations=2, candidates_per_step=0)
