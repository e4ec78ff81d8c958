"""Ctrl-C between chunks keeps what was computed (steady, cool, Kovacs); a calibration is never cut short."""

import numpy as np
import pytest

from granular_jax.dsmc import calibrate, cool, run_programme, steady
from granular_jax.dsmc.runner import Runner
from granular_jax.programme import kovacs_programme

_RUN_UNTIL = Runner.run_until
CAL = {"c": 0.9, "c_err": 1e-3, "a2_steady": 0.06, "a2_steady_err": 1e-3}


def _interrupt_after(monkeypatch, n):
    """Runner.run_until raises KeyboardInterrupt (as Ctrl-C between two chunks would) on its call n + 1."""
    calls = {"n": 0}
    orig = _RUN_UNTIL

    def run_until(self, *a, **k):
        calls["n"] += 1
        if calls["n"] > n:
            raise KeyboardInterrupt
        return orig(self, *a, **k)

    monkeypatch.setattr(Runner, "run_until", run_until)


def test_interrupted_steady_and_cool_return_what_was_measured(monkeypatch):
    _interrupt_after(monkeypatch, 1 + 4)  # relaxation + 4 outputs of 0.25 tau
    out = steady(alpha=0.3, dim=2, particles=32, realisations=4, tau=10.0, relax_tau=1.0, progress=False)
    assert out["interrupted"] and out["tau"] == pytest.approx(1.0) and np.isfinite(out["a2"])
    _interrupt_after(monkeypatch, 0)  # nothing measured: the interrupt propagates
    with pytest.raises(KeyboardInterrupt):
        steady(alpha=0.3, dim=2, particles=32, realisations=4, tau=10.0, relax_tau=1.0, progress=False)
    _interrupt_after(monkeypatch, 60)  # 51 outputs of relaxation, then 9 measured
    c = cool(alpha=0.3, dim=2, particles=32, realisations=4, progress=False)
    assert c["interrupted"] and np.isfinite(c["cooling_rate"]) and c["s_measure"] < 10 / (1 - 0.09)
    _interrupt_after(monkeypatch, 3)
    with pytest.raises(KeyboardInterrupt):  # a calibration cut short is neither returned nor cached
        calibrate(alpha=0.3, dim=2, particles=32, realisations=4, tau=5.0, relax_tau=1.0, cache=False)


def test_interrupted_kovacs_keeps_its_outputs(monkeypatch, tmp_path):
    p = kovacs_programme("cooling", 0.0, temperature_change=0.1, tau_max=1.0, n_outputs=11, relax_tau=1.0)
    _interrupt_after(monkeypatch, 2 + 5)  # relaxation, window, then 5 outputs of the final stage
    f = tmp_path / "cut.npz"
    res = run_programme(p, alpha=0.3, dim=2, particles=32, realisations=4, calibration=CAL, progress=False, out=f)
    assert res.meta["interrupted"] and not res.meta["complete"]
    assert res.tau.size == 5 and np.all(np.isfinite(res.beta_minus_1))
    assert f.exists()  # and the partial run is saved


def test_interrupt_in_the_window_gives_no_curve_and_no_saved_state(monkeypatch, tmp_path):
    from granular_jax.dsmc import io
    from granular_jax.programme import Drive, Duration, Programme, SavedState, Stage

    p = kovacs_programme("cooling", 0.0, temperature_change=0.1, tau_max=1.0, n_outputs=11, relax_tau=1.0)
    _interrupt_after(monkeypatch, 1)  # during the window (after the relaxation)
    f = tmp_path / "cut.npz"
    res = run_programme(p, alpha=0.3, dim=2, particles=32, realisations=4, calibration=CAL, progress=False, out=f)
    assert res.meta["interrupted"] and res.tau.size == 0 and res.A2_ini is None
    assert "final_velocities" not in io.load_run(f)
    with pytest.raises(ValueError, match="interrupted"):
        run_programme(
            Programme(SavedState(str(f)), (Stage(Drive(1.0), Duration(tau=0.1)),)),
            alpha=0.3,
            dim=2,
            particles=32,
            realisations=4,
            calibration=CAL,
            progress=False,
        )


def test_interrupted_cli_prints_the_partial_result_and_exits_130(monkeypatch, capsys):
    import json

    from granular_jax.cli import main

    _interrupt_after(monkeypatch, 1 + 4)
    code = main("steady --alpha 0.3 --particles 32 --realisations 4 --tau 10 --json".split())
    out = json.loads(capsys.readouterr().out)
    assert code == 130 and out["interrupted"] is True


def test_s_outputs_closer_than_one_collision_are_refused():
    from granular_jax.programme import ProgrammeError

    p = kovacs_programme("cooling", 0.0, temperature_change=0.1, s_max=1.0, n_outputs=21, relax_tau=0.5)
    with pytest.raises(ProgrammeError, match="closer than one collision"):
        run_programme(p, alpha=0.3, dim=2, particles=16, realisations=2, calibration=CAL, progress=False)
