"""--thermostat / --drag on kovacs, steady and sweep (issue 14): keys echoed, bad input refused in one line."""

import json

import pytest

from granular_jax.cli import main
from granular_jax.sweep import SweepSpec, point_id


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.parametrize("engine", ["theory", "sonine"])
def test_kovacs_with_the_gaussian_thermostat_has_no_hump(capsys, engine):
    code, out, err = run(capsys, "kovacs", "--alpha", "0.3", "--engine", engine, "--thermostat", "gaussian",
                         "--outputs", "11", "--tau-max", "1", "--json")  # fmt: skip
    assert code == 0, err
    d = json.loads(out)
    assert d["thermostat"] == "gaussian" and d["drag"] == 0.0
    assert max(abs(b) for b in d["beta_minus_1"]) < 1e-12  # white at the same programme: ~1e-3


def test_kovacs_with_drag_echoes_gamma_and_keeps_the_white_keys(capsys):
    code, out, err = run(capsys, "kovacs", "--alpha", "0.3", "--thermostat", "drag", "--drag", "0.5",
                         "--outputs", "11", "--tau-max", "1", "--json")  # fmt: skip
    assert code == 0, err
    d = json.loads(out)
    assert d["thermostat"] == "drag" and d["drag"] == 0.5
    code, out_w, _ = run(capsys, "kovacs", "--alpha", "0.3", "--outputs", "11", "--tau-max", "1", "--json")
    white = json.loads(out_w)
    assert set(white) <= set(d) and white["thermostat"] == "white"
    assert 0 < d["extremum"]["beta_minus_1"] < white["extremum"]["beta_minus_1"]  # same sign, damped by friction


def test_text_output_names_the_bath(capsys):
    code, out, _ = run(capsys, "kovacs", "--alpha", "0.3", "--thermostat", "drag", "--drag", "0.5",
                       "--outputs", "11", "--tau-max", "1")  # fmt: skip
    assert code == 0 and "thermostat drag (gamma = 0.5)" in out


@pytest.mark.parametrize(
    "argv, message",
    [
        (["kovacs", "--alpha", "0.3", "--drag", "0.5"], "--drag needs --thermostat drag"),
        (["kovacs", "--alpha", "0.3", "--thermostat", "drag"], "--thermostat drag needs --drag GAMMA"),
        (["kovacs", "--alpha", "0.3", "--thermostat", "drag", "--drag", "-1"], "drag must be finite and >= 0"),
        (["kovacs", "--alpha", "0.3", "--thermostat", "drag", "--drag", "0"], "needs drag > 0"),
        (["kovacs", "--alpha", "0.3", "--thermostat", "gaussian", "--drag", "1"], "--drag needs --thermostat drag"),
        (
            [
                "kovacs",
                "--alpha",
                "0.3",
                "--engine",
                "dsmc",
                "--thermostat",
                "drag",
                "--drag",
                "0.5",
                "--scheme",
                "kicks",
                "--particles",
                "8",
                "--realisations",
                "2",
            ],
            "needs scheme 'lazy'",
        ),  # fmt: skip
        (["kovacs", "--alpha", "1", "--thermostat", "drag", "--drag", "0.5"], "alpha = 1"),
        (["steady", "--alpha", "1", "--particles", "8", "--realisations", "2"], "alpha must be < 1"),
        (
            ["steady", "--alpha", "1", "--thermostat", "gaussian", "--particles", "8", "--realisations", "2"],
            "alpha must be < 1",
        ),  # fmt: skip
        (
            ["steady", "--alpha", "0.3", "--temperature", "2", "--particles", "8", "--realisations", "2"],
            "--temperature is the drag thermostat's",
        ),  # fmt: skip
        (["sweep", "--alpha", "0.3", "--out", "unused", "--drag", "0.5"], "--drag needs --thermostat drag"),
    ],
)
def test_bad_bath_refused_in_one_line_with_exit_2(capsys, argv, message):
    code, out, err = run(capsys, *argv)
    assert code == 2 and out == ""
    assert len(err.strip().splitlines()) == 1 and message in err, err


def test_steady_with_drag_at_alpha_1_from_the_command_line(capsys):
    code, out, err = run(capsys, "steady", "--alpha", "1", "--thermostat", "drag", "--drag", "1", "--particles",
                         "32", "--realisations", "16", "--tau", "4", "--relax-tau", "1", "--json")  # fmt: skip
    assert code == 0, err
    d = json.loads(out)
    assert d["thermostat"] == "drag" and d["drag"] == 1.0 and d["T_s_theory"] == pytest.approx(1.0)
    assert abs(d["T"] - (1 - 1 / 32)) < 5 * d["T_err"]  # the Maxwellian at xi^2/(2 gamma), centre of mass removed


def test_white_sweep_points_keep_their_ids_and_a_bath_makes_new_ones():
    white = SweepSpec(engine="sonine", alphas=(0.3,))
    (p,) = white.points()
    assert "thermostat" not in p and "drag" not in p  # the ids of every sweep made before issue 14
    assert "thermostat" not in white.to_dict()  # and its manifest, so such a folder still resumes
    (q,) = SweepSpec(engine="sonine", alphas=(0.3,), thermostat="drag", drag=0.5).points()
    assert q["thermostat"] == "drag" and point_id(q) != point_id(p)


def test_sweep_under_a_bath_runs_and_records_it(capsys, tmp_path):
    out = tmp_path / "sw"
    code, text, err = run(capsys, "sweep", "--alpha", "0.3", "0.8", "--thermostat", "drag", "--drag", "0.5",
                          "--outputs", "6", "--tau-max", "1", "--out", str(out), "--json")  # fmt: skip
    assert code == 0, err
    assert json.loads(text)["ok"] == 2
    from granular_jax.sweep import load_sweep

    ds = load_sweep(str(out))
    assert ds.attrs["thermostat"] == "drag" and ds.attrs["drag"] == 0.5
    # the paper's sign pattern survives the friction: a maximum at alpha = 0.3, a minimum at 0.8
    assert ds["extremum_beta_minus_1"].values[0] > 0 > ds["extremum_beta_minus_1"].values[1]


def test_cool_takes_no_bath(capsys):
    # free cooling has no thermostat: argparse refuses the option (exit 2, its usage line and the error)
    with pytest.raises(SystemExit) as e:
        main(["cool", "--alpha", "0.3", "--thermostat", "gaussian"])
    assert e.value.code == 2 and "unrecognized arguments: --thermostat" in capsys.readouterr().err
