"""`granular-jax bench` (cli/dsmc.py over granular_jax.dsmc.bench) at a tiny size: keys and positivity, no timing."""

import argparse
import json

import jax
import pytest

from granular_jax.cli import dsmc as bench_cli
from granular_jax.dsmc import bench as bench_mod

KEYS = ("candidates_per_s", "collisions_per_s", "seconds", "compile_seconds", "peak_memory_bytes")


def _parser():
    p = argparse.ArgumentParser()
    bench_cli.register(p.add_subparsers(dest="command"))
    return p


def test_bench_command_keys_and_positivity(capsys):
    args = _parser().parse_args(
        [
            "bench",
            "--alpha",
            "0.3",
            "--dim",
            "2",
            "--particles",
            "16",
            "--realisations",
            "4",
            "--collisions",
            "1",
            "--relax-collisions",
            "0.5",
            "--seed",
            "1",
            "--json",
        ]
    )
    d = json.loads(json.dumps(args.func(args)))
    for k in KEYS:
        assert k in d and d[k] > 0, k
    assert d["collisions"] > 0 and d["candidates"] >= d["collisions"]
    assert d["particles"] == 16 and d["realisations"] == 4 and d["dtype"] == "float32"
    assert bench_cli._bench_text(d)[0].startswith("DSMC heated steady state")


@pytest.mark.skipif(len(jax.devices()) < 2, reason="needs two (forced host) devices")
def test_bench_sharded_same_physics():
    kw = dict(alpha=0.3, dim=2, particles=16, realisations=4, collisions=1.0, relax_collisions=0.5, seed=1)
    a = bench_mod.bench(**kw)
    b = bench_mod.bench(devices=jax.devices()[:2], **kw)
    assert b["devices"] == ["cpu:0", "cpu:1"] or len(b["devices"]) == 2
    assert (a["candidates"], a["collisions"], a["a2"]) == (b["candidates"], b["collisions"], b["a2"])


def test_bench_bad_input():
    with pytest.raises(ValueError, match="alpha"):
        bench_mod.bench(alpha=1.0, particles=8, realisations=2)
    with pytest.raises(ValueError, match="collisions"):
        bench_mod.bench(alpha=0.3, particles=8, realisations=2, collisions=0)


def _load_script(name):
    import importlib.util
    import pathlib

    path = pathlib.Path(__file__).resolve().parents[1] / "benchmarks" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_gpu_fig3b_tiny_runs_on_cpu(tmp_path, capsys):
    cal = tmp_path / "cal.json"
    cal.write_text(json.dumps({"calibration": {"c": 0.71, "c_err": 0.0, "a2_steady": 0.05, "a2_steady_err": 0.0}}))
    out = tmp_path / "fig3b.json"
    mod = _load_script("gpu_fig3b")
    d = mod.main(["--tiny", "--calibration", str(cal), "--json", str(out)])
    assert d["realisations"] == 64 and d["particles"] == 64 and d["calibration_s"] == 0.0
    assert d["run_s"] > 0 and d["compile_s"] > 0 and d["candidate_slots"] > 0
    assert d["traces_during_run"] == 0  # precompile covered every configuration: run_s holds no compilation
    assert len(d["tau"]) == 7 and len(d["beta_minus_1"]) == 7 and "beta_minus_1" in d["extremum"]  # may be None: tiny
    saved = json.loads(out.read_text())
    assert saved["device_kind"] and saved["backend"] == jax.default_backend()
    assert "Fig. 3(b)" in capsys.readouterr().out
