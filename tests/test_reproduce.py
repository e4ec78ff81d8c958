"""The reproduction script runs end to end at its --quick size (the full size is documented in docs/results.md)."""

import json
import os
import subprocess
import sys

import pytest


@pytest.mark.slow  # ~45-65 s from a cold cache: the default suite's 10-minute budget (tests/test_notebooks.py)
def test_reproduce_dsmc_quick(tmp_path):
    env = dict(os.environ, GRANULAR_JAX_CACHE=str(tmp_path / "cache"))
    p = subprocess.run(
        [sys.executable, "scripts/reproduce_dsmc.py", "--quick", "--alphas", "0.3", "--outdir", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=600,
        env=env,
        cwd=os.path.join(os.path.dirname(__file__), ".."),
    )
    assert p.returncode == 0, p.stderr[-2000:]
    res = json.load(open(tmp_path / "results.json"))["results"][0]
    assert res["alpha"] == 0.3 and len(res["tau"]) == 16
    # the paper's log-slope (2.8b) beside the ODE fit: a rate with a bootstrap error, or None with the reason
    for k in ("B_log_slope", "B_log_slope_1_10_a2s"):
        assert k in res and (res[k] is None or (res[k] > 0 and res[k + "_err"] > 0)), (k, res.get(k))
    assert (tmp_path / "table1.md").read_text().count("|") > 10
    assert (tmp_path / "fig3_humps.png").stat().st_size > 1000
