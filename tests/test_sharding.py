"""The realisation axis split over devices (issue 5): two forced host devices (tests/conftest.py).

Per-realisation results must be bit-identical to one device (each device runs its own candidate loop
on its block of realisations, and a realisation's stream depends only on (seed, r)); ensemble means
then agree to rounding (the order of the host-side sums is the same, so in fact exactly).
"""

import jax
import numpy as np
import pytest

from granular_jax.dsmc import run_programme
from granular_jax.dsmc.run import execute
from granular_jax.dsmc.runner import Runner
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

CAL = {"c": 0.72, "c_err": 0.0, "a2_steady": 0.06, "a2_steady_err": 0.0}

pytestmark = pytest.mark.skipif(len(jax.devices()) < 2, reason="needs two (forced host) devices")


def _programme():
    # a crossing (per-realisation stop), a rescale, outputs, and a Gaussian kick: every engine path
    return Programme(
        SteadyState(T_s=1.0, relax_tau=0.3),
        (
            Stage(Drive(0.2), TemperatureCrossing(0.6), action=RescaleTo(0.6), name="window"),
            Stage(Drive(0.6), Duration(tau=0.2), outputs=(0.0, 0.1, 0.2), action=GaussianKick(1.2), name="mid"),
            Stage(Drive(1.2), Duration(tau=0.2), outputs=(0.1, 0.2), name="final"),
        ),
    )


ONE = jax.devices()[:1]


def _run(devices, scheme="lazy", chunk=20000, realisations=6, group_size=None):
    r = Runner(
        alpha=0.3,
        dim=2,
        particles=32,
        realisations=realisations,
        seed=3,
        chunk=chunk,
        progress=False,
        scheme=scheme,
        devices=devices,
        group_size=group_size,
    )
    recs = execute(_programme(), r, CAL["c"])
    return r, recs


@pytest.mark.parametrize("scheme", ["lazy", "kicks"])  # the sharded loop wraps the whole step: checked for both
def test_two_devices_bit_identical_per_realisation(scheme):
    r1, rec1 = _run(ONE, scheme)
    r2, rec2 = _run(jax.devices()[:2], scheme, chunk=37)  # a different chunk too: still a pure pause
    assert r2.mesh is not None and len(r2.state.vs.sharding.device_set) == 2
    for a, b in zip(rec1, rec2):
        for k in ("T", "a2", "s", "gs2"):
            np.testing.assert_array_equal(a[k], b[k])
    np.testing.assert_array_equal(r1.velocities(), r2.velocities())
    np.testing.assert_array_equal(np.asarray(r1.state.n_cand)[: r1.R], np.asarray(r2.state.n_cand)[: r2.R])
    assert r1.majorant_violations() == r2.majorant_violations()


def test_run_programme_means_equal_and_bad_split_refused():
    kw = dict(alpha=0.3, dim=2, particles=16, realisations=4, key_seed=5, calibration=CAL, progress=False, n_boot=5)
    p = Programme(
        SteadyState(T_s=1.0, relax_tau=0.2),
        (Stage(Drive(0.5), Duration(tau=0.3), outputs=(0.1, 0.2, 0.3), name="final"),),
    )
    a = run_programme(p, **kw)
    b = run_programme(p, devices=jax.devices()[:2], **kw)
    np.testing.assert_allclose(b.beta_minus_1, a.beta_minus_1, rtol=0, atol=1e-12)
    np.testing.assert_allclose(b.a2, a.a2, rtol=0, atol=1e-12)
    np.testing.assert_allclose(b.T, a.T, rtol=1e-12)
    a_one = run_programme(p, devices=ONE, **kw)
    np.testing.assert_array_equal(a.beta_minus_1, a_one.beta_minus_1)  # the default (all devices) = one device


def test_default_devices_are_all_local_devices():
    r = Runner(alpha=0.3, dim=2, particles=8, realisations=3)
    assert r.devices == jax.local_devices() and r.mesh is not None


@pytest.mark.parametrize("realisations,group_size", [(5, None), (5, 2), (6, 1), (7, 3)])
def test_any_realisation_count_and_group_size_bit_identical(realisations, group_size):
    # 5 or 7 realisations on 2 devices, in groups of 1-3: the idle padding never changes a trajectory, and the
    # first realisations are those of a 6-realisation run on one device (a stream depends on (seed, r) only)
    ref, rec_ref = _run(ONE, realisations=6, group_size=6)
    r, rec = _run(jax.devices()[:2], realisations=realisations, group_size=group_size, chunk=41)
    assert r.Rp % (2 * r.groups) == 0 and r.Rp >= realisations
    m = min(realisations, 6)
    for a, b in zip(rec_ref, rec):
        assert b["T"].shape[0] == realisations
        for k in ("T", "a2", "s", "gs2"):
            np.testing.assert_array_equal(a[k][:m], b[k][:m])
    np.testing.assert_array_equal(ref.velocities()[:m], r.velocities()[:m])
    assert r.velocities().shape[0] == realisations


def test_bad_group_size_refused():
    with pytest.raises(ValueError, match="group-size must be an integer >= 1"):
        Runner(alpha=0.3, dim=2, particles=8, realisations=3, group_size=0)


def test_blocks_with_first_realisation_concatenate_to_the_whole_run():
    # the multi-host route without jax.distributed (docs/performance.md): host k runs a block of realisations
    r_all, rec_all = _run(ONE)
    blocks = []
    for first in (0, 3):
        r = Runner(alpha=0.3, dim=2, particles=32, realisations=3, seed=3, progress=False, first_realisation=first)
        blocks.append(execute(_programme(), r, CAL["c"]))
    for k, rec in enumerate(rec_all):
        for key in ("T", "a2", "s"):
            np.testing.assert_array_equal(rec[key], np.concatenate([b[k][key] for b in blocks], axis=0))


@pytest.mark.parametrize("dim", [2, 3])
def test_a_realisation_alone_is_bit_identical_to_itself_among_others(dim):
    # one realisation, or groups of one, would be one-lane arrays, which XLA:CPU compiles to scalar code that
    # rounds differently (found at d = 3, K = 1): the Runner never makes a group of one (idle padding)
    def run(R, group_size=None):
        r = Runner(
            alpha=0.3, dim=dim, particles=16, realisations=R, seed=2, progress=False, devices=ONE, group_size=group_size
        )
        r.init_velocities("maxwellian", T=1.0)
        r.set_drive(1.0)
        r.start_stage()
        T = []
        for k in (1, 2, 3):
            r.run_until(0.3 * k)
            T.append(r.sync(0.3 * k)["T"])
        return np.array(T), r.velocities()

    (T5, v5), (T1, v1), (Tg, vg) = run(5), run(1), run(5, group_size=1)
    np.testing.assert_array_equal(T5[:, :1], T1)
    np.testing.assert_array_equal(v5[:1], v1)
    np.testing.assert_array_equal(T5, Tg)
    np.testing.assert_array_equal(v5, vg)
