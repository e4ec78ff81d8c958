"""The numba peer of the speed benchmark (benchmarks/numba_peer.py): physics checks.

Both loops: "careful" (the default of run_peer, issue 11 item 6) and "reference"
(the earlier loop).  Fast (a few seconds of peer work after numba's compilation);
the comparison with the JAX engine is marked slow.  Skipped without numba.

Statistical tolerances: every run has a fixed seed (so a test is deterministic), and
each statistical bound is k standard errors of that run (k = 4 or 5: a correct
implementation fails with probability < 1e-4 per bound for a new seed), plus,
where named, a known systematic offset.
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
    r = peer.run_peer(0.3, 2, 256, 64, 1.0, 100.0, seed=1, relax_collisions_per_particle=10.0, loop="reference")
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
    kw = dict(seed=3, relax_collisions_per_particle=5.0, loop="reference")
    res = {
        s: peer.run_peer(0.3, 2, 128, 32, 1.0, 40.0, scheme=s, **kw) for s in ("uniform", "uniform-literal", "weighted")
    }
    Ts, _ = peer.theory_steady_state(0.3, 2, 1.0)
    for r in res.values():
        assert abs(r["T_mean"] / Ts - 1) < 0.006 + 4 * r["T_err"] / Ts, r
    u, lit = res["uniform"], res["uniform-literal"]
    assert u["acceptance"] == pytest.approx(lit["acceptance"], rel=0.05)
    r3 = peer.run_peer(0.8, 3, 128, 32, 1.0, 40.0, **kw)
    Ts3, _ = peer.theory_steady_state(0.8, 3, 1.0)
    assert abs(r3["T_mean"] / Ts3 - 1) < 0.006 + 4 * r3["T_err"] / Ts3, r3


@pytest.mark.parametrize("loop", ["careful", "reference"])
def test_same_seed_same_result(loop):
    a = peer.run_peer(0.5, 2, 64, 4, 2.0, 5.0, seed=11, relax_collisions_per_particle=1.0, loop=loop)
    b = peer.run_peer(0.5, 2, 64, 4, 2.0, 5.0, seed=11, relax_collisions_per_particle=1.0, loop=loop)
    c = peer.run_peer(0.5, 2, 64, 4, 2.0, 5.0, seed=12, relax_collisions_per_particle=1.0, loop=loop)
    for k in ("T_mean", "a2", "candidates", "accepted"):
        assert a[k] == b[k]
    assert a["T_mean"] != c["T_mean"]


# ----------------------------------------------------------------------------
# The careful loop
# ----------------------------------------------------------------------------
def _sigma_hat(g, r):
    """The impact direction the careful collision uses: d = 2, c g_hat + b g_hat_perp (r = (b,));
    d = 3, normalise(g_hat + n) (r = n)."""
    gh = g / np.linalg.norm(g)
    if g.size == 2:
        b = r[0]
        return math.sqrt(1 - b * b) * gh + b * np.array([-gh[1], gh[0]])
    s = gh + r
    return s / np.linalg.norm(s)


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("alpha", [0.0, 0.3, 0.8, 1.0])
def test_careful_collision_is_rule_1_1(dim, alpha):
    """The divide-free forms (d = 2: c (c g + b g_perp); d = 3: (g + |g| n)/2) equal
    (g.sigma_hat) sigma_hat: momentum kept, (1 - alpha^2)/4 (g.sigma)^2 lost, the normal
    relative velocity reversed and scaled by alpha, the tangential one kept."""
    rng = np.random.default_rng(100 + dim * 10 + int(alpha * 10))
    for _ in range(50):
        v = rng.normal(size=(2, dim))
        if dim == 2:
            r = rng.uniform(-1, 1, size=1)
        else:
            r = rng.normal(size=3)
            r /= np.linalg.norm(r)
        before = v.copy()
        g = before[0] - before[1]
        s = _sigma_hat(g, r)
        gs = g @ s
        assert gs >= 0  # on the hemisphere around g_hat
        dv = peer.careful_collide(v, 0, 1, r, alpha)
        np.testing.assert_allclose(dv, 0.5 * (1 + alpha) * gs * s, atol=1e-13)
        np.testing.assert_allclose(v.sum(0), before.sum(0), atol=1e-14)
        e_lost = 0.5 * (before**2).sum() - 0.5 * (v**2).sum()
        assert e_lost == pytest.approx((1 - alpha**2) / 4 * gs**2, abs=1e-13)
        g_new = v[0] - v[1]
        assert g_new @ s == pytest.approx(-alpha * gs, abs=1e-13)
        np.testing.assert_allclose(g_new - (g_new @ s) * s, g - gs * s, atol=1e-13)


def test_careful_impact_direction_is_cosine_weighted():
    """d = 3: n uniform on the sphere (the kernel's sampler) and sigma_hat = normalise(g_hat + n):
    mu = g_hat.sigma_hat has density 2 mu on [0, 1] (cosine weight on the hemisphere), i.e. mu^2
    uniform, and the azimuth about g_hat is uniform, independent of mu.  d = 2: with b uniform,
    sigma_hat's angle theta to g_hat has density cos(theta)/2 on (-pi/2, pi/2), i.e. sin(theta) = b
    uniform.  Bounds: 5 standard errors of each moment, KS at p > 1e-3 (fixed seed)."""
    stats = pytest.importorskip("scipy.stats")
    n = peer.unit_sphere_vectors(12345, 200_000)
    m = len(n)
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-12)
    assert np.all(np.abs(n.mean(0)) < 5 / math.sqrt(3 * m))  # Var(n_k) = 1/3
    assert np.all(np.abs((n**2).mean(0) - 1 / 3) < 5 * math.sqrt(4 / 45 / m))  # Var(n_k^2) = 1/5 - 1/9
    rng = np.random.default_rng(5)
    for gh in (np.array([0.0, 0.0, 1.0]), rng.normal(size=3)):
        gh = gh / np.linalg.norm(gh)
        s = gh + n
        s /= np.linalg.norm(s, axis=1, keepdims=True)
        mu = s @ gh
        assert mu.min() >= 0
        assert stats.kstest(mu**2, "uniform").pvalue > 1e-3
        assert abs(mu.mean() - 2 / 3) < 5 * math.sqrt((1 / 2 - 4 / 9) / m)  # <mu> = 2/3, <mu^2> = 1/2
        e1 = np.cross(gh, [1.0, 0, 0] if abs(gh[0]) < 0.9 else [0, 1.0, 0])
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(gh, e1)
        phi = np.arctan2(s @ e2, s @ e1)
        assert stats.kstest(phi, "uniform", args=(-math.pi, 2 * math.pi)).pvalue > 1e-3
        # independence of azimuth and mu: <cos(phi) mu> = <sin(phi) mu> = 0
        assert abs(np.mean(np.cos(phi) * mu)) < 5 * math.sqrt(0.5 * 0.5 / m)
    # d = 2: sigma_hat . g_hat_perp = b, the impact parameter
    b = rng.uniform(-1, 1, 100_000)
    g = np.array([0.3, -1.2])
    sp = np.array([_sigma_hat(g, [bb]) for bb in b[:2000]]) @ (np.array([-g[1], g[0]]) / np.linalg.norm(g))
    np.testing.assert_allclose(sp, b[:2000], atol=1e-14)


def test_careful_normals_are_gaussian():
    """The careful loop's ziggurat (signed-abscissa form on SplitMix64): moments within 5 standard
    errors, the tail beyond the base layer's edge r at its Gaussian frequency."""
    x = peer.sm_normals(7, 2_000_000)
    n = x.size
    assert abs(x.mean()) < 5 / math.sqrt(n)
    assert abs(x.var() - 1) < 5 * math.sqrt(2 / n)
    assert abs((x**3).mean()) < 5 * math.sqrt(15 / n)
    assert abs((x**4).mean() - 3) < 5 * math.sqrt(96 / n)
    p = math.erfc(peer._ZIG_R / math.sqrt(2))
    assert abs((np.abs(x) > peer._ZIG_R).mean() - p) < 5 * math.sqrt(p / n)


def test_top_two_speeds_stay_an_upper_bound():
    """The majorant's bookkeeping: after any sequence of speed changes, q1 >= |v_i1|^2,
    q2 >= |v_i2|^2 and q2 >= every other particle's, so every pair's |v_a| + |v_b| <=
    sqrt(q1) + sqrt(q2) (checked against the true speeds)."""
    top2 = peer._top2.py_func
    rng = np.random.default_rng(9)
    N = 12
    q = rng.exponential(size=N)
    order = np.argsort(q)[::-1]
    s = (q[order[0]], int(order[0]), q[order[1]], int(order[1]))
    for _ in range(5000):
        k = int(rng.integers(N))
        q[k] = rng.exponential() * rng.choice([0.5, 1.0, 3.0])
        s = top2(k, q[k], *s)
        q1, i1, q2, i2 = s
        assert i1 != i2 and q1 >= q2
        assert q1 >= q[i1] and q2 >= q[i2]
        assert all(q2 >= q[m] for m in range(N) if m not in (i1, i2))
        sp = np.sqrt(q)
        best = np.max(sp[:, None] + sp[None, :] - np.diag(np.full(N, np.inf)))
        assert best <= math.sqrt(q1) + math.sqrt(q2) + 1e-12


def _close(x, y, ex, ey, k=4.0, sys=0.0):
    return abs(x - y) <= k * math.hypot(ex, ey) + sys


def test_careful_steady_state_matches_theory_and_the_reference_loop():
    """d = 2, alpha = 0.3, N = 256, 256 realisations x 100 (+10) collisions per particle
    (about 0.5 s for the careful loop, 1 s for the reference).

    T: within 1% of T_s, sized so that 1% >= 4 standard errors (the known systematic parts, the
    first-Sonine T_s and O(1/N), are well inside 1%: see the reference test above).  Careful
    against reference (the same process; the time counter against exponential waiting times moves
    T by about -0.40 p/N = -3e-4 relative at acceptance p = 0.19, NOTES.md, allowed for): T and
    a2 agree within 4 standard errors of the difference.  Bookkeeping: collisions per particle,
    acceptance ~ <|g|>/g_max with g_max ~ 1.2 x 7 sqrt(T), no majorant violation expected at
    this size (measured 0)."""
    kw = dict(seed=21, relax_collisions_per_particle=10.0)
    c = peer.run_peer(0.3, 2, 256, 256, 1.0, 100.0, **kw)
    r = peer.run_peer(0.3, 2, 256, 256, 1.0, 100.0, loop="reference", scheme="weighted", **kw)
    Ts, a2s = peer.theory_steady_state(0.3, 2, 1.0)
    assert c["loop"] == "careful" and c["scheme"] == "weighted" and r["loop"] == "reference"
    assert 4 * c["T_err"] <= 0.01 * Ts
    assert abs(c["T_mean"] / Ts - 1) < 0.01, c
    assert _close(c["T_mean"], r["T_mean"], c["T_err"], r["T_err"], sys=3e-4 * Ts), (c, r)
    assert _close(c["a2"], r["a2"], c["a2_err"], r["a2_err"]), (c, r)
    # a2 against theory: per-realisation bias about -(2 + 14 a2)/(2N) = -0.0057 at N = 256
    assert abs(c["a2"] - (a2s - 0.0057)) < 5 * c["a2_err"], c
    assert c["collisions_per_particle"] == pytest.approx(110.0, rel=0.02)
    assert 0.15 < c["acceptance"] < 0.25
    assert c["majorant_violations"] == 0 and c["majorant_raises"] > 0
    for k in (
        "collisions_per_s",
        "candidates_per_s",
        "seconds",
        "cpu_seconds",
        "collisions_per_cpu_s",
        "acceptance",
        "a2",
        "a2_err",
        "accepted",
        "threads",
        "w_max_mean",
        "raises",
    ):
        assert k in c


def test_careful_three_dimensions_and_violations_counted():
    """d = 3, alpha = 0.8 (and alpha = 0.3): careful T within 4 standard errors + 0.6% (first
    Sonine, O(1/N)) of T_s, a2 against the reference loop within 4 standard errors of the
    difference.  A majorant factor of 1.0 (g_max = s1 + s2, a true bound for the stored speeds)
    leaves only the noise-made violations: a few per 10^6 candidates, counted, and the
    physics unchanged within errors."""
    kw = dict(seed=5, relax_collisions_per_particle=10.0)
    c = peer.run_peer(0.8, 3, 128, 128, 1.0, 60.0, **kw)
    r = peer.run_peer(0.8, 3, 128, 128, 1.0, 60.0, loop="reference", scheme="weighted", **kw)
    Ts, _ = peer.theory_steady_state(0.8, 3, 1.0)
    assert abs(c["T_mean"] / Ts - 1) < 0.006 + 4 * c["T_err"] / Ts, c
    assert _close(c["a2"], r["a2"], c["a2_err"], r["a2_err"]), (c, r)
    v = peer.run_peer(0.3, 3, 256, 64, 1.0, 50.0, seed=2, majorant_factor=1.0)
    assert v["majorant_violations"] >= 1, v
    assert v["majorant_violations"] < 1e-4 * v["candidates"]
    Ts3, _ = peer.theory_steady_state(0.3, 3, 1.0)
    assert abs(v["T_mean"] / Ts3 - 1) < 0.006 + 4 * v["T_err"] / Ts3, v


def test_careful_results_do_not_depend_on_threads():
    """One stream per realisation, from (seed, r) only."""
    import numba

    n0 = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        a = peer.run_peer(0.3, 2, 64, 6, 1.0, 4.0, seed=4, relax_collisions_per_particle=1.0)
    finally:
        numba.set_num_threads(n0)
    b = peer.run_peer(0.3, 2, 64, 6, 1.0, 4.0, seed=4, relax_collisions_per_particle=1.0)
    for k in ("T_mean", "a2", "candidates", "accepted"):
        assert a[k] == b[k]


def test_careful_rejects_other_schemes():
    with pytest.raises(ValueError, match="reference"):
        peer.run_peer(0.3, 2, 64, 2, 1.0, 1.0, scheme="uniform")
    with pytest.raises(ValueError):
        peer.run_peer(0.3, 2, 64, 2, 1.0, 1.0, loop="fast")


@pytest.mark.slow
def test_careful_a2_matches_the_jax_engine():
    """The careful peer against the engine (`granular_jax.dsmc.bench.bench`, float64) at N = 128,
    256 realisations, 40 + 10 collisions per particle: a2_s (per-realisation estimator, same N, so
    the same O(1/N) bias) and T within 4 standard errors of the difference (+ 3e-4 T_s for the
    time counters' different acceptances, NOTES.md).  The engine's T is m2/d (1/N about the
    centre of mass), the peer's N m2/(d (N - 1)): compared on the engine's normalisation."""
    from granular_jax.dsmc.bench import bench

    N, R = 128, 256
    j = bench(
        alpha=0.3, dim=2, particles=N, realisations=R, dtype="float64", seed=3, collisions=40.0, relax_collisions=10.0
    )
    c = peer.run_peer(0.3, 2, N, R, 1.0, 40.0, seed=3, relax_collisions_per_particle=10.0, sample_every=0.5)
    Ts, _ = peer.theory_steady_state(0.3, 2, 1.0)
    assert _close(c["a2"], j["a2"], c["a2_err"], j["a2_err"]), (c, j)
    f = (N - 1) / N / Ts
    assert _close(c["T_mean"] * f, j["T_over_Ts_theory"], c["T_err"] * f, j["T_err"], sys=3e-4), (c, j)
    print(
        f"careful peer: a2 {c['a2']:.5f} +- {c['a2_err']:.5f}, T/T_s {c['T_mean'] * f:.5f} +- {c['T_err'] * f:.5f}; "
        f"engine: a2 {j['a2']:.5f} +- {j['a2_err']:.5f}, T/T_s {j['T_over_Ts_theory']:.5f} +- {j['T_err']:.5f}"
    )
