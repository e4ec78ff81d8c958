"""Every notebook runs top to bottom at its smoke size (GRANULAR_JAX_SMOKE=1)."""

import pathlib

import pytest

NOTEBOOKS = sorted((pathlib.Path(__file__).parent.parent / "notebooks").glob("*.ipynb"))


# The notebooks run in the slow suite only (their content is tested elsewhere: tests/test_theory.py,
# tests/test_dsmc_programme.py, tests/test_fit.py, tests/test_benchmarks_quick.py; the default suite must
# stay under 10 minutes on 2 cores from a cold compilation cache: 623 s with all DSMC runs on two sharded
# devices by default, issue 11, before 03 and the frontier moved here; 588-631 s on 2026-12-16 before 02
# moved here).
SLOW = {"01_theory_tour.ipynb", "02_dsmc_vs_theory.ipynb", "03_fit_B.ipynb", "04_speed_vs_accuracy.ipynb"}


@pytest.mark.parametrize(
    "path",
    [pytest.param(p, marks=pytest.mark.slow) if p.name in SLOW else p for p in NOTEBOOKS],
    ids=[p.name for p in NOTEBOOKS],
)
def test_notebook_executes(path, monkeypatch):
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    monkeypatch.setenv("GRANULAR_JAX_SMOKE", "1")
    monkeypatch.setenv("MPLBACKEND", "Agg")
    nb = nbformat.read(path, as_version=4)
    # outputs are stripped in git
    assert all(not c.get("outputs") for c in nb.cells if c.cell_type == "code"), f"{path.name} has outputs committed"
    client = nbclient.NotebookClient(
        nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(path.parent)}}
    )
    client.execute()
    errors = [
        o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", []) if o.get("output_type") == "error"
    ]
    assert not errors
