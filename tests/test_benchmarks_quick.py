"""benchmarks/matrix.py --quick and benchmarks/frontier.py --quick run and print the expected tables.

Structure only: no timing is asserted (the machine may be shared). Each script runs in its own process,
as by hand (one host device, not the test session's two forced ones).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
BENCH = ROOT / "benchmarks"


def _run(script, *args, timeout=300):
    env = dict(os.environ)
    env.pop("XLA_FLAGS", None)  # one host device, as the scripts are run by hand
    env["GRANULAR_JAX_CACHE"] = ""
    p = subprocess.run(
        [sys.executable, str(BENCH / script), *args], cwd=ROOT, env=env, capture_output=True, text=True, timeout=timeout
    )
    assert p.returncode == 0, p.stderr[-3000:]
    return p.stdout


def _table(text, first_header):
    """The markdown table whose header starts with `first_header`: (header cells, rows of cells)."""
    lines = text.splitlines()
    start = next(i for i, ln in enumerate(lines) if ln.startswith(f"| {first_header} |"))
    rows = []
    for ln in lines[start + 2 :]:
        if not ln.startswith("|"):
            break
        rows.append([c.strip() for c in ln.strip("|").split("|")])
    header = [c.strip() for c in lines[start].strip("|").split("|")]
    assert lines[start + 1].startswith("|---|")
    return header, rows


@pytest.mark.slow  # ~20 s: the default suite's 10-minute budget (the matrix itself is benchmarks/)
def test_matrix_quick(tmp_path):
    sys.path.insert(0, str(BENCH))
    try:
        import matrix
    finally:
        sys.path.remove(str(BENCH))
    out = _run("matrix.py", "--quick", "--json", str(tmp_path / "m.json"))
    header, rows = _table(out, "line")
    assert header == matrix.COLUMNS
    assert len(rows) == len(matrix.plan("quick")) == 6
    lines = [r[0] for r in rows]
    assert lines.count("reference") == 1 and {"d", "N", "R", "dtype", "scheme"} <= set(lines)
    ref = rows[lines.index("reference")]
    assert ref[1:6] == ["2", "64", "16", "float32", "lazy"]
    assert [r[4] for r in rows].count("float64") == 1 and [r[5] for r in rows].count("kicks") == 1
    for r in rows:
        for col in ("candidates/s", "accepted/s", "B/particle", "max N x R"):
            assert float(r[header.index(col)]) > 0
    j = json.loads((tmp_path / "m.json").read_text())
    assert j["mode"] == "quick" and len(j["rows"]) == 6
    for r in j["rows"]:
        assert r["max N x R"] == int(24e9 // r["B/particle"])
        assert 0 < r["acceptance"] < 1 and r["accepted/s"] <= r["candidates/s"]
    # the default and full plans: one knob at a time (10 rows), the product (128 rows)
    assert len(matrix.plan("default")) == 10 and len(matrix.plan("full")) == 128


@pytest.mark.slow  # ~30 s from a cold cache; the default suite's 10-minute budget (tests/test_notebooks.py)
def test_frontier_quick(tmp_path):
    out = _run("frontier.py", "--quick", "--json", str(tmp_path / "f.json"), "--plots", str(tmp_path))
    h, rows = _table(out, "N")
    assert h[:4] == ["N", "R", "cost s", "a2_s (raw)"] and [r[0] for r in rows] == ["32", "64"]
    h, rows = _table(out, "quantity")
    assert [r[0] for r in rows] == ["a2", "a2_corrected", "c"]
    h, rows = _table(out, "line")
    assert [r[0] for r in rows] == ["R", "R", "M", "M"] and "c_err/(2c)" in h
    h, rows = _table(out, "dtype")
    assert [r[0] for r in rows] == ["float32", "float64", "float64 - float32"]
    h, rows = _table(out.split("### scheme", 1)[1], "N")  # the first "| N |" table is the N line
    assert [r[2] for r in rows] == ["lazy", "kicks (N_c = 1)", "kicks - lazy"] and "Δc/c expected" in h
    h, rows = _table(out, "dtau")
    assert [r[0] for r in rows] == ["0.25", "1"]
    h, rows = _table(out, "solver / tolerance")
    assert h[2] == "ms per call" and h[3].startswith("µs per eval") and h[4:6] == ["compile s", "rel err β*-1"]
    assert any("package default" in r[0] for r in rows) and rows[-1][0].startswith("reference")
    j = json.loads((tmp_path / "f.json").read_text())
    assert set(j) >= {"settings", "N", "R", "dtype", "scheme", "dtau", "ode", "conditions"}
    ode = j["ode"]
    default = next(r for r in ode["rows"] if r["default"])
    assert default["hump_rel_err"] < 1e-8 and ode["kovacs_default"]["hump_rel_err"] < 1e-8
    for name in ("N", "realisations", "dtype", "scheme", "output", "ode"):
        assert (tmp_path / f"frontier_{name}.png").stat().st_size > 0


@pytest.mark.slow  # ~15 s of subprocesses: the default suite's 10-minute budget
def test_pinned_processes_quick():
    """The three configurations run, report positive rates, and two ran one process per core."""
    import os

    if not hasattr(os, "sched_setaffinity"):
        pytest.skip("pinning needs Linux")
    out = json.loads(_run("pinned_processes.py", "--quick", "--json"))
    cores = len(os.sched_getaffinity(0))
    one = "one process, a device per core (--processes 1)"
    assert {r["config"] for r in out["rows"]} == {one, "worker processes (the default)", "independent pinned processes"}
    for r in out["rows"]:
        assert r["accepted_per_s"] > 0 and r["candidates_per_s"] > r["accepted_per_s"]
        assert r["processes"] == (1 if r["config"] == one else cores)
        assert all(-0.5 < a2 < 0.5 for a2 in r["a2"])
