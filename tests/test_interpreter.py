"""The one interpreter over the engine protocol, shown with a toy engine: a new engine is one class.

The toy engine is Newton's law of heating, dT/dt = k (T_s - T) with a2 = 0 throughout: one variable, no
fourth cumulant, so a Kovacs programme must show no hump (the paper's memory effect needs a2, Sec. III).
Everything else (drives settled once, tau -> t through theory, crossings, actions, the inserted relaxation
of an engine that samples a steady state, Ctrl-C) is the interpreter's, and is checked here exactly.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from granular_jax import theory
from granular_jax.backend import Engine
from granular_jax.interpreter import run_stages, t_w_of
from granular_jax.programme import (
    Drive,
    Duration,
    GaussianKick,
    MatchTemperature,
    Maxwellian,
    Programme,
    ProgrammeError,
    RescaleTo,
    SonineState,
    Stage,
    SteadyState,
    TemperatureCrossing,
    kovacs_programme,
)


class Newton(Engine):
    """T relaxes exponentially to the drive's T_s at rate k; the state is exact at every output."""

    name = "newton"

    def __init__(self, alpha=0.3, dim=2, k=1.5):
        self.alpha, self.dim, self.k = alpha, dim, k
        self.drives = []

    def init(self, initial):
        self.T = initial.T_s if isinstance(initial, SteadyState) else initial.T

    def temperature(self):
        return self.T

    def set_drive(self, T_s):
        self.T_s = T_s
        self.drives.append(T_s)

    def begin_stage(self, stage, T_s, *, inserted, last):
        return {"name": stage.name, "T_s": T_s, "inserted": inserted, "T_start": self.T, "t": [], "T": [], "a2": []}

    def _at(self, T0, t):
        return self.T_s + (T0 - self.T_s) * math.exp(-self.k * t)

    def advance(self, span, rec):
        T0 = self.T
        rec["t"] = list(span.t_outputs)
        rec["T"] = [self._at(T0, t) for t in span.t_outputs]
        rec["a2"] = [0.0] * len(span.t_outputs)
        self.T = self._at(T0, span.t_end)
        rec["t_end"] = span.t_end

    def cross(self, T_cross, direction, rec):
        rec["t_end"] = math.log((self.T - self.T_s) / (T_cross - self.T_s)) / self.k
        rec["direction"] = direction
        self.T = T_cross

    def apply(self, action, T_s, rec):
        self.T = action.T  # RescaleTo and GaussianKick both set T (a2 = 0 has nothing to carry)


def test_kovacs_programme_on_a_one_variable_engine_has_no_hump():
    R, F = 0.0, 0.2
    eng = Newton()
    recs = run_stages(kovacs_programme("cooling", R, temperature_change=F, tau_max=1.0, n_outputs=5), eng)
    window, final = recs
    assert eng.drives == [R, F]  # the window's drive, then MatchTemperature(target=F) settled once
    assert window["direction"] == -1
    assert window["t_end"] == pytest.approx(math.log((1 - R) / (F - R)) / eng.k, rel=1e-14)
    assert final["T_start"] == F  # RescaleTo(F) at the window's end
    assert np.all(np.asarray(final["T"]) == F)  # T_s = T(t_w): nothing to relax, no hump
    # the final stage's outputs, in tau of its drive, reach the engine as physical times through theory
    tau = np.linspace(0, 1, 5)
    assert np.allclose(final["t"], theory.t_of_tau(tau, F, eng.alpha, eng.dim), rtol=1e-15, atol=0)
    assert t_w_of(recs) == window["t_end"]


def test_tau_w_window_reads_the_engine_and_duration_in_tau_goes_through_theory():
    R, tau_w = 0.25, 0.4
    eng = Newton(alpha=0.8, dim=3)
    window, final = run_stages(kovacs_programme("cooling", R, tau_w=tau_w, tau_max=0.5, n_outputs=3), eng)
    t_w = float(theory.t_of_tau(tau_w, R, 0.8, 3))
    assert window["t_end"] == pytest.approx(t_w, rel=1e-15)
    T_w = R + (1 - R) * math.exp(-eng.k * t_w)
    assert final["T_s"] == pytest.approx(T_w, rel=1e-14)  # MatchTemperature(None): the engine's T at t_w
    assert float(theory.tau_of_t(t_w, R, 0.8, 3)) == pytest.approx(tau_w, rel=1e-14)


def test_engine_that_samples_the_steady_state_gets_a_relaxation_stage():
    class Sampling(Newton):
        relaxes_into_steady_state = True

        def init(self, initial):
            assert isinstance(initial, Maxwellian)  # sampled from a Maxwellian at T_s, then relaxed
            self.T = initial.T

    eng = Sampling()
    prog = Programme(SteadyState(T_s=2.0, relax_tau=3.0), (Stage(Drive(1.0), Duration(t=0.5), name="only"),))
    relax, only = run_stages(prog, eng)
    assert relax["inserted"] and relax["name"] == "relax" and not only["inserted"]
    assert relax["t_end"] == pytest.approx(float(theory.t_of_tau(3.0, 2.0, eng.alpha, eng.dim)), rel=1e-15)
    assert t_w_of([relax, only]) == 0.0  # the inserted relaxation is not a window


def test_actions_and_unreachable_crossings():
    eng = Newton()
    prog = Programme(
        Maxwellian(T=1.0),
        (
            Stage(Drive(0.0), Duration(t=0.0), action=GaussianKick(T=3.0)),
            Stage(Drive(0.5), TemperatureCrossing(T=2.0), action=RescaleTo(T=0.7)),
            Stage(MatchTemperature(), Duration(t=1.0), outputs=(0.5,), output_unit="t"),
        ),
    )
    kick, cross, last = run_stages(prog, eng)
    assert cross["T_start"] == 3.0 and last["T_s"] == 0.7 and last["T"] == [0.7]
    never = Programme(SonineState(T=1.0), (Stage(Drive(2.0), TemperatureCrossing(T=0.5)),))
    with pytest.raises(ProgrammeError, match="never crossed while cooling towards T_s = 2.0"):
        run_stages(never, Newton())
    counted = Programme(SonineState(T=1.0), (Stage(Drive(2.0), Duration(s=1.0), output_unit="s"),))
    with pytest.raises(ProgrammeError, match="dsmc engine only, not newton"):
        run_stages(counted, Newton())
    free = Programme(SonineState(T=1.0), (Stage(Drive(0.0), Duration(tau=1.0)),))
    with pytest.raises(ProgrammeError, match="needs a drive with T_s > 0"):
        run_stages(free, Newton())
    late = Programme(SonineState(T=1.0), (Stage(Drive(1.0), Duration(t=1.0), outputs=(2.0,), output_unit="t"),))
    with pytest.raises(ProgrammeError, match="past the final stage's end"):
        run_stages(late, Newton())


def test_ctrl_c_keeps_the_records_only_where_the_engine_says_so():
    class Stopped(Newton):
        keep = True

        def advance(self, span, rec):
            raise KeyboardInterrupt

        def interrupt(self, rec):
            rec["interrupted"] = True
            return self.keep

    prog = kovacs_programme("cooling", 0.5, tau_w=0.2)
    recs = run_stages(prog, Stopped())
    assert len(recs) == 1 and recs[0]["interrupted"]  # stopped in the window, the final stage never ran
    eng = Stopped()
    eng.keep = False
    with pytest.raises(KeyboardInterrupt):
        run_stages(prog, eng)


def test_heating_crossing_and_a_stage_starting_at_its_crossing():
    eng = Newton()
    prog = Programme(SonineState(T=0.5), (Stage(Drive(2.0), TemperatureCrossing(T=1.0)),))
    (rec,) = run_stages(prog, eng)
    assert rec["direction"] == 1 and rec["t_end"] == pytest.approx(math.log(1.5 / 1.0) / eng.k, rel=1e-14)
    at = Programme(SonineState(T=1.0), (Stage(Drive(2.0), TemperatureCrossing(T=1.0)),))
    with pytest.raises(ProgrammeError, match="nothing to cross"):
        run_stages(at, Newton())


def test_an_engine_that_forgets_t_end_is_named():
    class Forgetful(Newton):
        def cross(self, T_cross, direction, rec):
            self.T = T_cross

    prog = Programme(SonineState(T=1.0), (Stage(Drive(0.1), TemperatureCrossing(T=0.5)),))
    with pytest.raises(RuntimeError, match="'newton' did not record the duration t_end"):
        run_stages(prog, Forgetful())


@pytest.mark.parametrize("engine", ["sonine", "theory"])
@pytest.mark.parametrize("window_end", [Duration(tau=0.5), Duration(t=2.0)])
def test_window_outputs_do_not_change_the_state_handed_on(engine, window_end):
    """A window's outputs (in tau or in t) are recorded and the next stage starts from the window's end state,
    as without outputs: to the solvers' tolerance (rtol 1e-10), far below the hump (~1e-3 here)."""
    from granular_jax.kovacs import run_programme

    def prog(outputs, unit):
        window = Stage(Drive(0.3), window_end, outputs=outputs, output_unit=unit, name="window")
        final = Stage(MatchTemperature(), Duration(tau=1.0), outputs=tuple(np.linspace(0, 1, 6)), name="final")
        return Programme(SteadyState(1.0), (window, final))

    ref = run_programme(prog((), "tau"), alpha=0.5, engine=engine)
    for outputs, unit in (((0.1, 0.2), "tau"), ((0.0,), "tau"), ((0.3, 0.6), "t")):
        r = run_programme(prog(outputs, unit), alpha=0.5, engine=engine)
        assert r.meta["t_w"] == ref.meta["t_w"]
        assert r.meta["T_final_drive"] == pytest.approx(ref.meta["T_final_drive"], rel=1e-9)
        assert r.A2_ini == pytest.approx(ref.A2_ini, rel=1e-8)
        scale = np.max(np.abs(ref.beta_minus_1))
        assert np.max(np.abs(r.beta_minus_1 - ref.beta_minus_1)) < 1e-7 * scale
