"""`granular-jax fit-b` on a short DSMC run saved by `kovacs --engine dsmc --out`."""

import json

from granular_jax.cli import main

KEYS = ("B", "B_err", "a2_steady_fit", "a2_steady_fit_err", "chi2_dof", "window")


def test_fit_b_from_saved_run(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("GRANULAR_JAX_CACHE", str(tmp_path / "cache"))
    run = tmp_path / "run.npz"
    common = ["--alpha", "0.3", "--particles", "128", "--realisations", "256", "--tau-max", "1.0", "--outputs", "21",
              "--calibration-realisations", "32", "--calibration-tau", "10", "--seed", "2"]
    assert main(["kovacs", "--engine", "dsmc", *common, "--out", str(run), "--json"]) == 0
    capsys.readouterr()
    assert main(["fit-b", "--from", str(run), "--bootstrap", "50", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    for k in KEYS:
        assert k in d
    # B of a short run: finite, positive, its bootstrap error finite; the window is the documented default
    assert d["B"] > 0 and d["B_err"] > 0 and d["error_method"].startswith("bootstrap")
    assert d["window"][0] == 0.0 and abs(d["window"][1] - 3 / (4 * d["B_eqB"])) < 1e-12
    # a file that is not a saved run: one line, exit 2
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"nope")
    assert main(["fit-b", "--from", str(bad), "--json"]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1
