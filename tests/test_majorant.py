"""The majorant in a crossing stage follows each realisation's own T (issue 11, item 4).

Free cooling from T = 1 to the crossing at T = 0.01 has no synchronisation inside, so a majorant fixed at
the stage start is ~10x too large at the end (acceptance ~0.065 against ~0.24). Re-adapted to the tracked
T, the window needs ~3.6x fewer candidates; the physics (the crossing time, a2 at the crossing) must not
move beyond the statistical error.
"""

import numpy as np

from granular_jax.dsmc.runner import Runner


def _window(adapt, seed, R=192, N=64):
    r = Runner(alpha=0.3, dim=2, particles=N, realisations=R, seed=seed, progress=False, adapt_majorant=adapt)
    r.init_velocities("maxwellian", T=1.0)
    r.set_drive(0.0)
    r.start_stage()
    r.run_until(np.inf, crossing=-1, T_cross=0.01)
    m = r.sync(None)
    cand, acc = r.counts()
    return r, m, acc / cand


def test_adapted_majorant_keeps_acceptance_and_physics():
    # independent seeds, so the two ensembles are independent and their errors add in quadrature
    ra, ma, pa = _window(True, seed=11)
    rf, mf, pf = _window(False, seed=12)
    assert pa > 0.2 and pf < 0.1 and pa > 2.5 * pf  # measured 0.24 against 0.065 (N = 256)
    assert int(np.sum(np.asarray(ra.state.n_adapt))) > 10 * ra.R  # ~20 adaptations per realisation
    assert int(np.sum(np.asarray(rf.state.n_adapt))) == 0
    # every realisation stopped right after its crossing, just below T = 0.01
    for m in (ma, mf):
        assert np.all(m["T"] < 0.01) and np.all(m["T"] > 0.01 * (1 - 8 / 64))  # one collision removes O(1/N) of T
    # the crossing time and a2 at the crossing agree within 4 standard errors of their difference
    for x, y in ((ra.t0, rf.t0), (ma["a2"], mf["a2"])):
        se = np.hypot(x.std(ddof=1) / np.sqrt(x.size), y.std(ddof=1) / np.sqrt(y.size))
        assert abs(x.mean() - y.mean()) < 4 * se, (x.mean(), y.mean(), se)
    # violations stay rare: well under one per realisation
    assert ra.majorant_violations() < 0.5 * ra.R


def _after_window(adapt, seed=13, R=64, N=64):
    r, _, _ = _window(adapt, seed, R=R, N=N)
    v0 = r.majorant_violations()
    g_rel = np.asarray(r.state.g_max)[: r.R]  # internal T is 1 after the crossing's synchronisation
    r.set_drive((0.01 / 0.72) ** 1.5)  # T_s ~ 0.01: the heated stage after a Fig. 3 window
    r.start_stage()
    r.run_until(2.0)
    r.sync(2.0)
    cand, acc = r.counts()
    return g_rel, acc / cand, r.majorant_violations() - v0


def test_stage_after_an_adapted_window_runs_at_the_calibration_rule():
    # the synchronisation at the crossing brings the adapted majorant back to its value relative to sqrt(T),
    # so the next stage has the acceptance and the (rare) violations of a fixed-majorant run, the rule of the
    # calibration; before this was so, g_max was ~0.7 sqrt(T) there and every candidate a violation
    ga, pa, va = _after_window(True)
    gf, pf, vf = _after_window(False)
    assert np.all(ga > 6.0) and np.all(gf > 6.0)  # 7 sqrt(T) at the start, raised by rare violations
    assert abs(pa / pf - 1) < 0.05, (pa, pf)
    assert va < 0.5 * ga.size and vf < 0.5 * gf.size
