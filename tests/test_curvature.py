"""The curvature estimator behind docs/results.md's "Curvature of ln(a2 - a2_s)" (scripts/table1_estimators.py
`curvature`, used by scripts/curvature_n10000.py): a weighted quadratic through the default log-slope's points.

Synthetic mean curves a2 = a2_s + D exp(-4 B tau + c2 tau^2) with independent Gaussian noise of known SE per
point, so the quadratic's own (independent-points) error is the true one and the pull over seeds must be
standard normal. All numpy: a few seconds.
"""

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
from table1_estimators import curvature  # noqa: E402

TAU = np.linspace(0.0, 1.5, 61)  # the reproduce_dsmc grid
A2S, D, B = 0.0636, 0.03, 1.8  # alpha = 0.3's a2_s, a2(t_w) - a2_s and rate at N = 10^4
SE = 2e-4  # per point: D/SE = 150 at tau = 0, ~8 at the default window's end (0.43)
WINDOW = (0.0, 0.43)


def curve(c2, seed, se=SE):
    rng = np.random.default_rng(seed)
    mean = A2S + D * np.exp(-4 * B * TAU + c2 * TAU**2)
    return mean + se * rng.standard_normal(TAU.size), np.full(TAU.size, se)


@pytest.mark.parametrize("c2_true", [0.0, -1.0])
def test_curvature_recovers_c2_with_its_error(c2_true):
    # 100 seeds: mean pull within 3/sqrt(100) = 0.3 of zero (3 sigma; bias below a third of the error), pull
    # scatter within [0.7, 1.3] (the sample SD of 100 standard normals is 1 +- 0.07: about 4 sigma, left for
    # the cut's and weights' dependence on the noise, which makes the quadratic's own error approximate)
    pulls = []
    for seed in range(100):
        a2, e = curve(c2_true, seed)
        c = curvature(TAU, a2, e, A2S, 0.0, WINDOW)
        assert c is not None
        pulls.append((c["c2"] - c2_true) / c["c2_err"])
    pulls = np.asarray(pulls)
    assert abs(pulls.mean()) < 0.3, pulls.mean()
    assert 0.7 < pulls.std(ddof=1) < 1.3, pulls.std(ddof=1)


def test_curvature_detects_a_bend_and_its_sign():
    # at SE = 5e-5 c2 = -1 is ~7 of its errors (0.53 at SE = 2e-4, 4x smaller here): B_eff rises across the window
    a2, e = curve(-1.0, 7, se=5e-5)
    c = curvature(TAU, a2, e, A2S, 0.0, WINDOW)
    assert c["c2"] < 0 and abs(c["c2"]) / c["c2_err"] > 5
    assert c["dB_eff"] > 0


def test_curvature_below_a2s_uses_the_difference_of_either_sign():
    # a decay towards a2_s from below (alpha = 0.8's case): the same bend is found in |a2 - a2_s|
    rng = np.random.default_rng(3)
    a2 = A2S - D * np.exp(-4 * B * TAU - 1.0 * TAU**2) + SE * rng.standard_normal(TAU.size)
    c = curvature(TAU, a2, np.full(TAU.size, SE), A2S, 0.0, WINDOW)
    assert abs(c["c2"] + 1.0) < 3 * c["c2_err"]  # 3 sigma: fails with probability 0.3% on a fresh seed


def test_three_points_give_a_line_but_no_quadratic():
    # noiseless decay with SE such that only tau = 0, 0.025, 0.05 lie above 3 SE: the log-slope (>= 3
    # points) is defined, the quadratic (>= 4) is not
    a2 = A2S + D * np.exp(-4 * B * TAU)
    e = np.full(TAU.size, D * np.exp(-4 * B * 0.06) / 3)
    assert curvature(TAU, a2, e, A2S, 0.0, WINDOW) is None


def test_add_keeps_the_rows_already_written(tmp_path):
    """scripts/curvature_n10000.py --add: a run measured later joins the file's rows (the same label
    replaced), where a plain call rewrites the file with its own rows only."""
    import json

    import curvature_n10000 as script

    res = Path(__file__).resolve().parents[1] / "docs" / "results" / "n10000_issue12"
    out = tmp_path / "curvature.json"
    script.main(["--out", str(out)])  # the two stored curves, alpha = 0 and 0.3
    assert [r["alpha"] for r in json.loads(out.read_text())["rows"]] == [0.0, 0.3]
    one = ["--stored", str(res / "results_alpha0.3.json"), "--out", str(out)]
    script.main([*one, "--add"])  # its row replaced, not doubled; alpha = 0's kept
    rows = json.loads(out.read_text())["rows"]
    assert [r["alpha"] for r in rows] == [0.0, 0.3] and rows[1]["argv"] == [*one, "--add"]
    script.main(one)
    assert [r["alpha"] for r in json.loads(out.read_text())["rows"]] == [0.3]
