"""The numba peer of the speed benchmark (benchmarks/numba_peer.py): physics checks.

Fast (a few seconds after numba's compilation, ~10 s in all).  Skipped without numba.
"""

import importlib.util
import math
import pathlib

import numpy as np
import pytest

pytest.importorskip("numba")

_PATH = pathlib.Path(__file__).resolve().parents[1] / "benchmarks" / "numba_peer.py"
_spec = importlib.util.spec_from_file_location("numba_peer", _PATH)
peer = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(peer)


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("alpha", [0.0, 0.3, 0.8, 1.0])
def test_one_collision_conserves_momentum_and_loses_the_right_energy(dim, alpha):
    rng = np.random.default_rng(dim * 10 + int(alpha * 10))
    for _ in range(20):
        v = rng.normal(size=(2, dim))
        s = rng.normal(size=3)
        s[dim:] = 0.0
        s /= np.linalg.norm(s)
        before = v.copy()
        gs = peer.collide_inplace(v, 0, 1, s[0], s[1], s[2], alpha)
        g = before[0] - before[1]
        assert gs == pytest.approx(g @ s[:dim], abs=1e-14)
        np.testing.assert_allclose(v.sum(0), before.sum(0), atol=1e-14)
        e_lost = 0.5 * (before**2).sum() - 0.5 * (v**2).sum()
        assert e_lost == pytest.approx((1 - alpha**2) / 4 * gs**2, abs=1e-13)
        # normal relative velocity reversed and scaled by alpha, tangential kept
        g_new = v[0] - v[1]
        assert g_new @ s[:dim] == pytest.approx(-alpha * gs, abs=1e-13)
        np.testing.assert_allclose(g_new - (g_new @ s[:dim]) * s[:dim], g - gs * s[:dim], atol=1e-13)


def test_ziggurat_normals_have_gaussian_moments():
    s = np.empty(4, np.uint64)
    peer._seed_state(s, 7)
    buf = np.empty(peer._NBUF)
    x = np.empty(8000 * buf.size)
    for k in range(0, x.size, buf.size):
        peer._fill_normals(s, buf)
        x[k : k + buf.size] = buf
    n = x.size
    assert abs(x.mean()) < 5 / math.sqrt(n)
    assert abs(x.var() - 1) < 5 * math.sqrt(2 / n)
    assert abs((x**4).mean() - 3) < 5 * math.sqrt(96 / n)
    assert abs((np.abs(x) > 3.6541528853610088).mean() - math.erfc(3.6541528853610088 / math.sqrt(2))) < 2e-5


def test_heated_steady_state_temperature_matches_theory_within_one_percent():
    """d = 2, alpha = 0.3, N = 256, 64 realisations x 100 collisions per particle.

    Tolerance: 1% of T_s(xi), and the run is sized so that 1% >= 4 standard
    errors (checked below), so a failure is a bias, not bad luck.  Known
    systematic parts, well inside 1%: the first-Sonine T_s neglects O(a2^2)
    (a2_s = 0.065; 3 a2_s/16 moves T_s by 0.8%, its error is ~1e-4), and the
    finite N gives O(1/N) = 0.4% corrections."""
    r = peer.run_peer(0.3, 2, 256, 64, 1.0, 100.0, seed=1, relax_collisions_per_particle=10.0)
    Ts, a2s = peer.theory_steady_state(0.3, 2, 1.0)
    assert r["T_theory"] == pytest.approx(Ts)
    assert 4 * r["T_err"] <= 0.01 * Ts
    assert abs(r["T_mean"] / Ts - 1) < 0.01, r
    # a2: per-realisation estimator, bias ~ -(2 + 14 a2)/(2N) = -0.0057 at N = 256
    assert abs(r["a2"] - a2s) < 0.006 + 5 * r["a2_err"], r
    # bookkeeping: ~ (relax + measure) collisions per particle, acceptance sane
    assert r["collisions_per_particle"] == pytest.approx(110.0, rel=0.03)
    assert 0.05 < r["acceptance"] < 0.5
    assert r["candidates"] > r["accepted"] > 0 and r["seconds"] > 0


def test_schemes_agree_and_three_dimensions():
    """The marginal 'uniform' sampling, the literal draw-then-test, and the
    'weighted' scheme are one process: same T_s; the uniform acceptance is 2/pi
    (d = 2) of the weighted one at the same majorant.  d = 3 steady T too."""
    kw = dict(seed=3, relax_collisions_per_particle=5.0)
    res = {s: peer.run_peer(0.3, 2, 128, 32, 1.0, 40.0, scheme=s, **kw) for s in
           ("uniform", "uniform-literal", "weighted")}
    Ts, _ = peer.theory_steady_state(0.3, 2, 1.0)
    for r in res.values():
        assert abs(r["T_mean"] / Ts - 1) < 0.006 + 4 * r["T_err"] / Ts, r
    u, lit = res["uniform"], res["uniform-literal"]
    assert u["acceptance"] == pytest.approx(lit["acceptance"], rel=0.05)
    r3 = peer.run_peer(0.8, 3, 128, 32, 1.0, 40.0, **kw)
    Ts3, _ = peer.theory_steady_state(0.8, 3, 1.0)
    assert abs(r3["T_mean"] / Ts3 - 1) < 0.006 + 4 * r3["T_err"] / Ts3, r3


def test_same_seed_same_result():
    a = peer.run_peer(0.5, 2, 64, 4, 2.0, 5.0, seed=11, relax_collisions_per_particle=1.0)
    b = peer.run_peer(0.5, 2, 64, 4, 2.0, 5.0, seed=11, relax_collisions_per_particle=1.0)
    c = peer.run_peer(0.5, 2, 64, 4, 2.0, 5.0, seed=12, relax_collisions_per_particle=1.0)
    for k in ("T_mean", "a2", "candidates", "accepted"):
        assert a[k] == b[k]
    assert a["T_mean"] != c["T_mean"]
