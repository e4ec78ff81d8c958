"""The committed figures of docs/results.md are redrawn from the committed JSONs alone (`--replot`): no run
file, no simulation, so a figure is never lost with the machine that made it."""

import os
import shutil
import subprocess
import sys

import pytest

ROOT = os.path.join(os.path.dirname(__file__), "..")
RES = os.path.join(ROOT, "docs", "results")


def _script(*argv):
    p = subprocess.run([sys.executable, *argv], capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert p.returncode == 0, p.stderr[-2000:]


def _png(path):
    with open(path, "rb") as f:
        assert f.read(8) == b"\x89PNG\r\n\x1a\n"
    assert os.path.getsize(path) > 10_000  # a drawn figure, not an empty canvas


def test_reproduce_dsmc_replot(tmp_path):
    stored = [os.path.join(RES, "n10000_issue12", f"results_alpha{a}.json") for a in ("0.0", "0.3")]
    _script("scripts/reproduce_dsmc.py", "--replot", *stored, "--outdir", str(tmp_path))
    for name in ("fig3_humps.png", "fig4_a2_decay_alpha0.0.png", "fig4_a2_decay_alpha0.3.png"):
        _png(tmp_path / name)
    assert not (tmp_path / "results.json").exists()  # a replot writes figures only


def test_fig5_controlled_replot(tmp_path):
    stored = os.path.join(RES, "fig5_controlled", "fig5_controlled.json")
    _script("scripts/fig5_controlled.py", "--replot", stored, str(tmp_path))
    _png(tmp_path / "fig5_controlled.png")


@pytest.mark.parametrize(
    "script, src, name",
    [
        ("thermostat_humps.py", "thermostats/humps.json", "humps"),
        ("mpemba_diagram.py", "mpemba/diagram.json", "diagram"),
    ],
)
def test_replot_from_the_out_folder(tmp_path, script, src, name):
    shutil.copy(os.path.join(RES, src), tmp_path / f"{name}.json")
    _script(os.path.join("scripts", script), "--replot", "--out", str(tmp_path))
    _png(tmp_path / f"{name}.png")
