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
