"""Sweeps: resume after a kill, recorded failures, foreign files, Dask equals serial."""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from granular_jax.sweep import SweepError, SweepSpec, load_sweep, run_sweep

ALPHAS = (0.0, 0.1, 0.2, 0.3, 0.5, 0.8)


def _cmd(out, alphas=ALPHAS, engine="sonine"):
    return [
        sys.executable,
        "-m",
        "granular_jax",
        "sweep",
        "--engine",
        engine,
        "--alpha",
        *map(str, alphas),
        "--temperature-change",
        "0.01",
        "0.1",
        "--tau-max",
        "2",
        "--outputs",
        "21",
        "--out",
        str(out),
    ]


def _same(a, b):
    for v in ("beta_minus_1", "a2", "extremum_tau", "extremum_beta_minus_1", "A2_ini"):
        np.testing.assert_array_equal(a[v].values, b[v].values)
    np.testing.assert_array_equal(a["status"].values, b["status"].values)
    np.testing.assert_array_equal(a["alpha"].values, b["alpha"].values)


def test_killed_sweep_resumes_to_the_uninterrupted_result(tmp_path):
    full = tmp_path / "full"
    subprocess.run(_cmd(full), check=True, capture_output=True, timeout=300)
    cut = tmp_path / "cut"
    p = subprocess.Popen(_cmd(cut), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    pts = cut / "points"
    t0 = time.time()
    done = lambda: (
        [f for f in os.listdir(pts) if f.endswith(".json") and not f.startswith(".tmp")] if pts.exists() else []
    )  # noqa: E731
    while time.time() - t0 < 120 and len(done()) < 2:
        time.sleep(0.01)
    p.send_signal(signal.SIGKILL)
    p.wait()
    n_before = len(done())
    assert 2 <= n_before < 2 * len(ALPHAS), n_before  # killed mid-way
    subprocess.run(_cmd(cut), check=True, capture_output=True, timeout=300)
    assert len(done()) == 2 * len(ALPHAS) and len(os.listdir(pts)) == 2 * len(ALPHAS)  # nothing duplicated or left over
    _same(load_sweep(full), load_sweep(cut))


def test_failing_point_is_recorded_and_others_go_on(tmp_path):
    spec = SweepSpec(engine="theory", alphas=(0.3, 1.0, 0.8), temperature_changes=(0.01,), tau_max=2.0, outputs=21)
    ds = run_sweep(spec, str(tmp_path / "s"), progress=False)
    assert list(ds["status"].values) == ["ok", "error", "ok"]
    assert "alpha" in str(ds["error"].values[1])  # alpha = 1: the final stage has no tau (zeta0 = 0)
    assert ds["extremum_beta_minus_1"].values[0] > 0 > ds["extremum_beta_minus_1"].values[2]
    meta = json.loads(ds.attrs["versions"])
    assert "jax" in meta and "granular_jax" in meta
    assert json.loads(str(ds["programme"].values[0]))["stages"][0]["name"] == "window"


def test_three_alphas_with_the_deterministic_engines(tmp_path):
    for engine in ("theory", "sonine"):
        spec = SweepSpec(engine=engine, alphas=(0.0, 0.3, 0.8), temperature_changes=(0.01,), tau_max=2.0, outputs=21)
        ds = run_sweep(spec, str(tmp_path / engine), progress=False)
        assert list(ds["status"].values) == ["ok"] * 3
        s = np.sign(ds["extremum_beta_minus_1"].values)
        assert list(s) == [1, 1, -1]  # Table II: the sign flips across alpha_c


def test_three_alphas_with_dsmc_at_tiny_size(tmp_path):
    spec = SweepSpec(
        engine="dsmc",
        alphas=(0.0, 0.3, 0.8),
        temperature_changes=(0.1,),
        particles=(16,),
        realisations=(8,),
        tau_max=1.0,
        outputs=6,
        calibration_realisations=8,
        calibration_tau=2.0,
    )
    ds = run_sweep(spec, str(tmp_path / "dsmc"), progress=False)
    assert list(ds["status"].values) == ["ok"] * 3, list(ds["error"].values)
    assert np.all(np.isfinite(ds["beta_minus_1_err"].values[:, 1:]))  # DSMC carries error bars
    assert list(ds["particles"].values) == [16] * 3
    # same seed, same numbers: rerunning into a new folder reproduces the sweep exactly
    again = run_sweep(spec, str(tmp_path / "dsmc2"), progress=False)
    np.testing.assert_array_equal(ds["beta_minus_1"].values, again["beta_minus_1"].values)


def test_corrupted_or_foreign_files_give_clear_errors(tmp_path):
    spec = SweepSpec(engine="theory", alphas=(0.3,), temperature_changes=(0.01,), tau_max=2.0, outputs=21)
    folder = tmp_path / "s"
    run_sweep(spec, str(folder), progress=False)
    # a different sweep in the same folder
    with pytest.raises(SweepError, match="different sweep"):
        run_sweep(SweepSpec(engine="theory", alphas=(0.8,), temperature_changes=(0.01,)), str(folder), progress=False)
    # a corrupted point file
    (pt,) = list((folder / "points").iterdir())
    pt.write_text("{not json")
    with pytest.raises(SweepError, match="corrupted point file"):
        run_sweep(spec, str(folder), progress=False)
    # not netCDF at all, and netCDF that is not ours
    bad = tmp_path / "bad.nc"
    bad.write_bytes(b"hello")
    with pytest.raises(SweepError, match="not a readable netCDF"):
        load_sweep(str(bad))
    import xarray as xr

    other = tmp_path / "other.nc"
    xr.Dataset({"x": ("i", np.arange(3.0))}).to_netcdf(other, engine="scipy")
    with pytest.raises(SweepError, match="not a granular-jax sweep"):
        load_sweep(str(other))


def test_dask_local_cluster_equals_serial(tmp_path):
    pytest.importorskip("distributed")
    spec = SweepSpec(engine="sonine", alphas=(0.0, 0.3, 0.8), temperature_changes=(0.01,), tau_max=2.0, outputs=21)
    serial = run_sweep(spec, str(tmp_path / "serial"), progress=False)
    dask = run_sweep(spec, str(tmp_path / "dask"), scheduler="dask", n_workers=2, progress=False)
    _same(serial, dask)


def test_plots_of_saved_sweeps(tmp_path, capsys):
    from granular_jax.cli import main

    spec = SweepSpec(engine="theory", alphas=(0.0, 0.3, 0.8), temperature_changes=(0.01, 0.1), tau_max=2.0, outputs=21)
    run_sweep(spec, str(tmp_path / "s"), progress=False)
    for kind in ("humps", "extrema", "A2-map"):
        out = tmp_path / f"{kind}.png"
        assert main(["plot", str(tmp_path / "s"), "--kind", kind, "--out", str(out)]) == 0
        assert out.stat().st_size > 1000
    # B needs error bars: a deterministic sweep is refused in one line
    assert main(["plot", str(tmp_path / "s"), "--kind", "B", "--out", str(tmp_path / "b.png")]) == 2
    assert "dsmc sweep" in capsys.readouterr().err
    assert main(["plot", str(tmp_path / "nope"), "--out", str(tmp_path / "x.png")]) == 2
