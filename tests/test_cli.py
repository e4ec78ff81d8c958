"""The command line: JSON contract, one-line errors and exit codes."""

import json
import math
import subprocess
import sys

import pytest

from granular_jax.cli import main


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_theory_json_keys(capsys):
    code, out, err = run(capsys, "theory", "--alpha", "0.3", "--dim", "2", "--json")
    assert code == 0 and err == ""
    d = json.loads(out)
    for k in ("alpha", "dim", "a2_steady", "a2_hcs", "B", "B_gmt12", "gamma", "alpha_c"):
        assert k in d
    assert d["B"] == pytest.approx(1.7533, abs=1e-4) and d["B_gmt12"] == pytest.approx(1.5546, abs=1e-4)


def test_theory_at_alpha_one_is_standard_json(capsys):
    code, out, _ = run(capsys, "theory", "--alpha", "1", "--json")
    assert code == 0
    d = json.loads(out)  # json.loads accepts NaN/Infinity, so check the text too
    assert "NaN" not in out and "Infinity" not in out
    assert d["B"] is None and d["a2_hcs_over_a2_steady"] is None


def test_kovacs_json_contract_and_plot(capsys, tmp_path):
    png = tmp_path / "hump.png"
    code, out, err = run(
        capsys,
        "kovacs",
        "--alpha",
        "0.3",
        "--protocol",
        "cooling",
        "--temperature-ratio",
        "0",
        "--temperature-change",
        "0.01",
        "--engine",
        "sonine",
        "--tau-max",
        "3",
        "--json",
        "--plot",
        str(png),
    )
    assert code == 0, err
    d = json.loads(out)
    for k in ("tau", "beta_minus_1", "a2", "A2_ini", "extremum"):
        assert k in d
    assert set(d["extremum"]) >= {"tau", "beta_minus_1"}
    assert d["extremum"]["beta_minus_1"] > 0 and 0.1 < d["extremum"]["tau"] < 0.4
    assert png.stat().st_size > 1000


def test_kovacs_heating_inf_and_alpha_c_null(capsys):
    code, out, _ = run(
        capsys,
        "kovacs",
        "--alpha",
        "0.3",
        "--protocol",
        "heating",
        "--temperature-ratio",
        "inf",
        "--temperature-change",
        "2",
        "--engine",
        "theory",
        "--json",
    )
    assert code == 0
    d = json.loads(out)
    assert d["extremum"]["beta_minus_1"] < 0 and 0 < d["A2_ini"] < 1
    assert "Infinity" not in out
    code, out, _ = run(capsys, "kovacs", "--alpha", repr(1 / math.sqrt(2)), "--engine", "theory", "--json")
    assert code == 0
    d = json.loads(out)
    assert d["A2_ini"] is None and d["extremum"]["tau"] is None


@pytest.mark.parametrize(
    "argv,needle",
    [
        (["theory", "--alpha", "1.5"], "alpha must be in [0, 1]"),
        (["theory", "--alpha", "nan"], "alpha must be in [0, 1]"),
        (["theory", "--alpha", "0.3", "--dim", "5"], "dim must be one of"),
        (["kovacs", "--alpha", "0.3", "--temperature-ratio", "-1"], "temperature-ratio"),
        (["kovacs", "--alpha", "0.3", "--protocol", "heating", "--temperature-ratio", "0.5"], "heating protocol"),
        (["kovacs", "--alpha", "0.3", "--temperature-ratio", "0.5", "--temperature-change", "0.2"], "strictly between"),
        (["kovacs", "--alpha", "0.3", "--temperature-ratio", "0.5", "--tau-w", "-1"], "tau-w"),
        (["kovacs", "--alpha", "0.3", "--temperature-ratio", "0", "--tau-w", "1"], "tau-w needs"),
        (["kovacs", "--alpha", "abc"], "alpha must be a number"),
        (["kovacs", "--alpha", "0.9999999"], "too close to 1"),
        (
            ["kovacs", "--alpha", "0.3", "--protocol", "heating", "--temperature-ratio", "1e300", "--tau-w", "1"],
            "[1e-100, 1e100]",
        ),
        (["kovacs", "--alpha", "0.3", "--temperature-ratio", "0.04", "--tau-w", "1e4"], "solver failed"),
        (["kovacs", "--alpha", "0.3", "--tau-max", "0"], "tau-max must be in (0, inf)"),
        (["theory", "--alpha", "0.3", "--dim", "2.0"], "dim must be one of (2, 3)"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(capsys, argv, needle):
    try:
        code = main(argv)
    except SystemExit as e:  # argparse type errors exit from inside parse_args
        code = e.code
    out, err = capsys.readouterr()
    assert code == 2
    assert needle in err
    assert len(err.strip().splitlines()) == 1
    assert "Traceback" not in err


def test_defaults_follow_protocol_and_ratio(capsys):
    # R defaults to 0 (cooling) or inf (heating); F to 0.01, 2 or sqrt(R): never contradicting what was typed.
    for argv in (
        ["--temperature-ratio", "0.5"],
        ["--protocol", "heating"],
        ["--protocol", "heating", "--temperature-ratio", "1.5"],
    ):
        code, out, err = run(capsys, "kovacs", "--alpha", "0.3", "--engine", "theory", "--json", *argv)
        assert code == 0, err
        d = json.loads(out)
        assert (d["extremum"]["beta_minus_1"] > 0) == ("heating" not in argv)


def test_python_dash_m_entry_point():
    p = subprocess.run(
        [sys.executable, "-m", "granular_jax", "theory", "--alpha", "0.8", "--json"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert p.returncode == 0
    assert json.loads(p.stdout)["a2_steady"] < 0
    p = subprocess.run(
        [sys.executable, "-m", "granular_jax", "theory", "--alpha", "2"], capture_output=True, text=True, timeout=120
    )
    assert p.returncode == 2 and len(p.stderr.strip().splitlines()) == 1
