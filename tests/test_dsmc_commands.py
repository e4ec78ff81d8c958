"""The DSMC engine's commands (granular_jax.cli.dsmc): options, subcommands, bad input."""

import argparse
import json
import math

import pytest

from granular_jax import kovacs_programme
from granular_jax.cli import dsmc as commands
from granular_jax.cli.options import add_dsmc_options
from granular_jax.dsmc import io


def _parser():
    p = argparse.ArgumentParser()
    sub = p.add_subparsers(dest="command")
    commands.register(sub)
    return p


def test_steady_and_cool_subcommands_return_json_dicts():
    p = _parser()
    a = p.parse_args("steady --alpha 0.5 --dim 2 --particles 16 --realisations 4 --tau 1 --relax-tau 1 --json".split())
    d = a.func(a)
    json.dumps(d, allow_nan=False)
    assert {"a2", "a2_err", "T", "T_err"} <= set(d) and a.json
    a = p.parse_args("cool --alpha 0.5 --dim 3 --particles 16 --realisations 4 --json".split())
    d = a.func(a)
    json.dumps(d, allow_nan=False)
    assert {"a2", "a2_err", "cooling_rate", "cooling_rate_err"} <= set(d)


@pytest.mark.parametrize(
    "argv",
    [
        "steady --alpha 0.5 --particles 1 --realisations 4",
        "steady --alpha 0.5 --particles 16 --realisations 0",
        "steady --alpha nan --particles 16 --realisations 4",
        "steady --alpha 1.0 --particles 16 --realisations 4",
        "cool --alpha 1.5 --particles 16 --realisations 4",
        "cool --alpha 0.5 --dim 4 --particles 16 --realisations 4",
    ],
)
def test_bad_input_is_a_one_line_value_error(argv, capsys):
    a = _parser().parse_args(argv.split())
    with pytest.raises(ValueError) as e:
        a.func(a)
    assert "\n" not in str(e.value)
    # and through the command line: exit 2, one line on stderr
    from granular_jax.cli import main

    assert main(argv.split()) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "error" in err


def test_kovacs_from_args_honours_out(tmp_path, monkeypatch):
    monkeypatch.setenv("GRANULAR_JAX_CACHE", "")  # no calibration file written by the test
    p = argparse.ArgumentParser()
    p.add_argument("--alpha", type=float)
    p.add_argument("--dim", type=int, default=2)
    add_dsmc_options(p)
    f = tmp_path / "k.npz"
    a = p.parse_args(
        f"--alpha 0.3 --particles 16 --realisations 3 --calibration-realisations 4 "
        f"--calibration-tau 1 --out {f} --no-progress".split()
    )
    prog = kovacs_programme("cooling", 0.0, temperature_change=0.5, tau_max=0.2, n_outputs=5, relax_tau=0.5)
    res = commands.kovacs_from_args(prog, a)
    d = res.to_dict()
    json.dumps(d, allow_nan=False)
    for k in ("beta_minus_1_err", "a2_err", "A2_ini_err", "extremum", "calibration"):
        assert k in d
    assert set(d["calibration"]) == {"c", "c_err", "a2_steady", "a2_steady_err"}
    assert {"tau", "beta_minus_1", "beta_minus_1_err"} <= set(d["extremum"])
    run = io.load_run(f)
    assert run["header"]["settings"]["realisations"] == 3
    assert math.isfinite(run["header"]["result"]["tau"][-1])


def test_dsmc_kovacs_json_has_every_key_of_the_sonine_engine(capsys, monkeypatch):
    from granular_jax.cli import main

    monkeypatch.setenv("GRANULAR_JAX_CACHE", "")
    common = (
        "kovacs --alpha 0.3 --dim 2 --protocol cooling --temperature-ratio 0 --temperature-change 0.5 "
        "--tau-max 0.2 --outputs 5 --json"
    )
    keys = {}
    for engine, extra in (
        ("sonine", ""),
        ("dsmc", " --particles 16 --realisations 4 --calibration-realisations 4 --calibration-tau 1 --no-progress"),
    ):
        assert main((common + f" --engine {engine}" + extra).split()) == 0
        keys[engine] = json.loads(capsys.readouterr().out)
    s, d = keys["sonine"], keys["dsmc"]
    assert set(s) - set(d) == set(), set(s) - set(d)
    assert set(s["extremum"]) <= set(d["extremum"])
    assert d["T_final_drive"] == d["T_s_final"] == 0.5 and d["B"] is None
    assert d["t_w"] > 0 and d["t_w_std"] >= 0 and math.isfinite(d["a2_ini"])
    assert d["a2_steady"] == d["calibration"]["a2_steady"]
    assert d["A2_ini_raw"] == pytest.approx(d["a2_ini"] / d["a2_steady"])
