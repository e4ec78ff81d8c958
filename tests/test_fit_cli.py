"""`granular-jax fit-b` on short DSMC runs saved by `kovacs --engine dsmc --out`."""

import json

import pytest

from granular_jax.cli import main

KEYS = ("B", "B_err", "a2_steady_fit", "a2_steady_fit_err", "chi2_dof", "window")
SEEDS = (2, 3)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Two saved runs of one experiment, seeds 2 and 3 (one calibration, cached in the module's dir)."""
    d = tmp_path_factory.mktemp("fit_cli")
    mp = pytest.MonkeyPatch()
    mp.setenv("GRANULAR_JAX_CACHE", str(d / "cache"))
    common = [
        "--alpha",
        "0.3",
        "--particles",
        "128",
        "--realisations",
        "512",
        "--tau-max",
        "1.0",
        "--outputs",
        "21",
        "--calibration-realisations",
        "32",
        "--calibration-tau",
        "10",
    ]
    out = [d / f"run{s}.npz" for s in SEEDS]
    try:
        for s, run in zip(SEEDS, out):
            assert main(["kovacs", "--engine", "dsmc", *common, "--seed", str(s), "--out", str(run), "--json"]) == 0
    finally:
        mp.undo()
    return out


def test_fit_b_from_saved_run(runs, tmp_path, capsys):
    capsys.readouterr()
    assert main(["fit-b", "--from", str(runs[0]), "--bootstrap", "20", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    for k in KEYS:
        assert k in d
    # B of a short run: finite, positive, its bootstrap error finite; the window is the documented default
    assert d["B"] > 0 and d["B_err"] > 0 and d["error_method"].startswith("bootstrap")
    assert d["window"][0] == 0.0 and abs(d["window"][1] - 3 / (4 * d["B_eqB"])) < 1e-12
    assert not d["a2_steady_fixed"] and d["a2_steady_source"] == "fitted"
    # the default method is the ODE fit: B, B_err are its own, the a2_s used is the fitted one, no log-slope
    assert d["method"] == "ode" and d["log_slope"] is None
    assert (d["B"], d["B_err"]) == (d["B_ode"], d["B_ode_err"]) and d["a2_steady_used"] == d["a2_steady_fit"]
    # a file that is not a saved run: one line, exit 2
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"nope")
    assert main(["fit-b", "--from", str(bad), "--json"]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1


def test_fit_b_pools_runs_and_fixes_a2s_to_the_calibration(runs, capsys):
    capsys.readouterr()
    assert main(["fit-b", "--from", *map(str, runs), "--a2-steady", "calibration", "--bootstrap", "20", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    cal = d["calibration"]
    # the pool is both ensembles; a2_s is the calibration's, not fitted, with its error
    assert d["realisations"] == 1024 and d["runs_pooled"] == 2 and d["seed"] == list(SEEDS)
    assert d["a2_steady_fixed"] and d["a2_steady_source"] == "calibration"
    assert d["a2_steady_fit"] == cal["a2_steady"] and d["a2_steady_fit_err"] == cal["a2_steady_err"]
    assert d["B"] > 0 and d["B_err"] > 0
    # the same run twice is no new data: refused in one line, exit 2; so is a non-number a2_s
    assert main(["fit-b", "--from", str(runs[0]), str(runs[0]), "--json"]) == 2
    assert "same realisations" in capsys.readouterr().err
    assert main(["fit-b", "--from", str(runs[0]), "--a2-steady", "zero", "--json"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--a2-steady must be" in err[0]
    # a negative resample count is named, not turned into "no bootstrap" or a numpy shape error
    assert main(["fit-b", "--from", str(runs[0]), "--bootstrap", "-1", "--json"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--bootstrap must be >= 0" in err[0]


def test_fit_b_method_log_slope_reports_the_log_slope_as_B(runs, capsys):
    from granular_jax.cli.fit import _fit_b_text
    from granular_jax.dsmc.io import kurtosis_decay
    from granular_jax.log_slope import log_slope_B

    capsys.readouterr()
    # a2_s not given: the log-slope's default, the calibration's (the ODE fit beside it uses it too, so the
    # ODE part is the fit test_fit_b_pools_runs_and_fixes_a2s_to_the_calibration compiled)
    # both runs pooled (1024 realisations): the third output sits ~4 SE above a2_s, so the 3 points the
    # log-slope needs survive the 3 SE cut with room (one run alone has 2.9 SE there: which side of the cut it
    # lands on depended on the machine's rounding, 2026-12-17)
    argv = ["fit-b", "--from", *map(str, runs), "--method", "log-slope", "--bootstrap", "20", "--json"]
    assert main(argv) == 0
    d = json.loads(capsys.readouterr().out)
    for k in (*KEYS, "error_method", "B_err_jacobian", "B_exponential", "a2_steady_fixed", "B_eqB", "B_gmt12"):
        assert k in d, k  # every key of --method ode is still there
    cal = d["calibration"]
    assert d["method"] == "log-slope" and d["a2_steady_source"] == "calibration"
    assert d["a2_steady_used"] == cal["a2_steady"] == d["log_slope"]["a2_steady"]
    # B, B_err are the log-slope's: the estimator itself on the run's decay (same a2_s, window, resamples, seed)
    dec = kurtosis_decay(list(runs))  # the pool, as fit-b reads it
    ls = log_slope_B(
        dec.tau,
        dec.a2,
        a2_steady=cal["a2_steady"],
        a2_steady_err=cal["a2_steady_err"],
        window=d["window"],
        alpha=0.3,
        n_bootstrap=20,
        seed=0,
    )
    assert (d["B"], d["B_err"]) == (ls.B, ls.B_err) == (d["log_slope"]["B"], d["log_slope"]["B_err"])
    assert d["B"] != d["B_ode"] and d["B_ode_err"] > 0 and d["error_method"].startswith("bootstrap")
    assert d["log_slope"]["weights"] == "inverse-variance" and d["log_slope"]["cut_sigma"] == 3.0
    assert {"a2_steady", "window", "weights"} <= set(d["log_slope"]["systematics"])
    assert len(d["local_slope"]["B_eff"]) == len(d["local_slope"]["tau"]) > 0
    text = _fit_b_text(d)
    assert text[0].startswith("B (log-slope)") and text[-1].startswith("log-slope (2.8b)")
    # bad input: one line naming the argument, exit 2 (the window's order before any work, its range after
    # reading the run)
    for argv, name in (
        (["--method", "slope"], "method"),
        (["--window", "0.5", "0.2"], "window"),
        (["--window", "2", "3"], "window"),
        (["--method", "log-slope", "--a2-steady", "free"], "a2-steady"),
    ):
        assert main(["fit-b", "--from", str(runs[0]), *argv, "--json"]) == 2, argv
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and name in err[0], (argv, err)


def _copy(src, dst, edit=None, arrays=None):
    """A copy of a saved run with its header edited (edit(header)) and arrays replaced."""
    import numpy as np

    with np.load(src, allow_pickle=False) as z:
        data = {k: z[k] for k in z.files}
    h = json.loads(str(data.pop("header")))
    if edit is not None:
        edit(h)
    data.update(arrays or {})
    with open(dst, "wb") as f:
        np.savez(f, header=np.array(json.dumps(h)), **data)
    return dst


def test_pooled_statistics_are_those_of_the_concatenated_ensemble(runs):
    import numpy as np

    from granular_jax.dsmc import observables as obs
    from granular_jax.dsmc.energy_balance import controlled_temperatures
    from granular_jax.dsmc.ensemble import kovacs_statistics, pooled_statistics
    from granular_jax.dsmc.io import load_run

    tau, st, headers = pooled_statistics(runs, control_variates=False)
    loaded = [load_run(p) for p in runs]
    k = len(headers[0]["stages"]) - 1
    T = np.concatenate([r[f"stage{k}_T"] for r in loaded])
    b, b_err = obs.jackknife_beta(T, headers[0]["stages"][k]["T_s"])
    cal = headers[0]["calibration"]
    np.testing.assert_allclose(st["beta_minus_1"], b, rtol=0, atol=1e-15)
    np.testing.assert_allclose(st["beta_minus_1_err"], np.hypot(b_err, cal["c_err"] / cal["c"] / 2), rtol=1e-12)
    np.testing.assert_allclose(st["a2"], np.concatenate([r[f"stage{k}_a2"] for r in loaded]).mean(0), rtol=1e-12)
    # by default the pool's T carries the control variates of the concatenated records (fitted on the pool)
    rec = {n: np.concatenate([r[f"stage{k}_{n}"] for r in loaded]) for n in ("T", "gs2", "gq", "T_start")}
    rec.update(t=loaded[0][f"stage{k}_t"], xi2=headers[0]["stages"][k]["xi2"])
    Z = controlled_temperatures(rec, 0.3, 2, 128)[0]
    _, stc, _ = pooled_statistics(runs)
    np.testing.assert_allclose(
        stc["beta_minus_1"], obs.jackknife_beta(Z, headers[0]["stages"][k]["T_s"])[0], atol=1e-15
    )
    assert np.all(stc["beta_minus_1_err"][1:] < st["beta_minus_1_err"][1:])  # smaller after t_w
    # one run through the same function reproduces what the run itself saved (the refactor changed nothing)
    r0, res0 = loaded[0], loaded[0]["header"]["result"]
    one = kovacs_statistics(
        np.asarray(res0["tau"]),
        controlled_temperatures(
            {**{n: r0[f"stage{k}_{n}"] for n in ("T", "gs2", "gq", "T_start", "t")}, "xi2": rec["xi2"]}, 0.3, 2, 128
        )[0],
        r0[f"stage{k}_a2"],
        headers[0]["stages"][k]["T_s"],
        cal,
        dim=2,
        particles=128,
    )
    np.testing.assert_allclose(one["beta_minus_1"], res0["beta_minus_1"], rtol=0, atol=1e-15)
    np.testing.assert_allclose(one["beta_minus_1_err"], res0["beta_minus_1_err"], rtol=1e-12)
    # the run used the engine's a2 at the stage start, a saved run has its first output (the same state,
    # measured again at the sync): equal to float32 rounding
    assert one["A2_ini"] == pytest.approx(res0["A2_ini"], rel=1e-5)


def test_pooling_refuses_what_is_not_one_experiment(runs, tmp_path):
    from granular_jax.dsmc.io import load_runs_pooled
    from granular_jax.fit import fit_B_saved_run

    def setting(**kw):
        return lambda h: h["settings"].update(kw)

    other_alpha = _copy(runs[1], tmp_path / "alpha.npz", setting(alpha=0.31))
    with pytest.raises(ValueError, match=r"not the same experiment .*\(settings differ\)"):
        load_runs_pooled([runs[0], other_alpha])
    k = "stage2_t"
    import numpy as np

    with np.load(runs[1]) as z:
        t = z[k]
    other_t = _copy(runs[1], tmp_path / "t.npz", arrays={k: t * 1.01})
    with pytest.raises(ValueError, match="other output times"):
        load_runs_pooled([runs[0], other_t])
    # blocks of one seed (first_realisation, as on several hosts): disjoint pools, overlapping is refused
    disjoint = _copy(runs[0], tmp_path / "block2.npz", setting(first_realisation=512))
    headers, arrays, _ = load_runs_pooled([runs[0], disjoint])
    assert arrays["stage2_a2"].shape[0] == 1024
    assert arrays["stage2_gq"].shape[0] == 1024 and arrays["stage2_T_start"].shape == (1024,)  # the controls' too
    overlap = _copy(runs[0], tmp_path / "overlap.npz", setting(first_realisation=100))
    with pytest.raises(ValueError, match="same realisations"):
        load_runs_pooled([runs[0], overlap])
    # a programme that reads its ensemble (tau_w) cannot be pooled
    reads = _copy(runs[1], tmp_path / "reads.npz", lambda h: h["result"].update(reads_ensemble=True))
    with pytest.raises(ValueError, match="reads its ensemble"):
        load_runs_pooled([runs[0], reads])
    # a2_s from a calibration the run does not hold; a run interrupted before its final stage
    nocal = _copy(runs[0], tmp_path / "nocal.npz", lambda h: h.update(calibration=None))
    with pytest.raises(ValueError, match="holds no calibration"):
        fit_B_saved_run(nocal, a2_steady="calibration", n_bootstrap=0)
    stopped = _copy(
        runs[0],
        tmp_path / "stopped.npz",
        lambda h: (h["stages"][-1].update(outputs=0), h["result"].update(interrupted=True)),
    )
    with pytest.raises(ValueError, match="before its final stage"):
        load_runs_pooled([stopped])


def test_fit_b_with_a_given_a2s(runs, capsys):
    capsys.readouterr()
    assert (
        main(
            [
                "fit-b",
                "--from",
                str(runs[0]),
                "--a2-steady",
                "0.05",
                "--a2-steady-err",
                "0.001",
                "--bootstrap",
                "0",
                "--json",
            ]
        )
        == 0
    )
    d = json.loads(capsys.readouterr().out)
    assert d["a2_steady_source"] == "given" and d["a2_steady_fit"] == 0.05 and d["a2_steady_fit_err"] == 0.001
    # an error for a value that is not given: refused in one line
    assert main(["fit-b", "--from", str(runs[0]), "--a2-steady", "calibration", "--a2-steady-err", "0.1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "a2-steady-err" in err[0]


def test_reproduce_script_pools_runs_of_one_experiment(runs, tmp_path):
    import importlib.util
    import os

    spec = importlib.util.spec_from_file_location(
        "reproduce_dsmc", os.path.join(os.path.dirname(__file__), "..", "scripts", "reproduce_dsmc.py")
    )
    rd = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(rd)
    other = _copy(runs[1], tmp_path / "alpha.npz", lambda h: h["settings"].update(alpha=0.31))
    groups = rd._experiments([str(runs[0]), str(other), str(runs[1])])
    assert groups == [[str(runs[0]), str(runs[1])], str(other)]  # pooled by experiment, the odd one alone
    r = rd.summarise(groups[0], n_bootstrap=20)
    assert r["runs_pooled"] == 2 and r["realisations"] == 1024 and r["seed"] == list(SEEDS)
    assert r["B_fit"] > 0 and r["B_fit_calibrated_a2s"] > 0 and len(r["beta_minus_1"]) == 21
    # Table I's row: both ODE fits and the paper's log-slope (2.8b) with its bootstrap error, on the pool
    md = rd.table1_markdown([r])
    assert "ODE fit, a2_s calibration" in md and "log-slope, defaults" in md
    assert r["B_log_slope"] > 0 and r["B_log_slope_err"] > 0 and f"{r['B_log_slope']:.3f} ± " in md
