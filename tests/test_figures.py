"""The figures of the first-Sonine theory: the numbers behind them, and the script.

One quick run of `scripts/reproduce_theory_figures.py` (in-process, so the
compiled solves are shared) produces every figure into a tmp dir; the tests
then check the numbers it plotted against the paper's statements.
"""

from __future__ import annotations

import importlib.util
import json
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from granular_jax import theory  # noqa: E402

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "reproduce_theory_figures.py"


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    spec = importlib.util.spec_from_file_location("reproduce_theory_figures", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    out = tmp_path_factory.mktemp("figures")
    data = mod.main(["--quick", "--outdir", str(out)])
    return out, data, mod


def test_script_writes_every_file(run):
    out, _, mod = run
    for fname, _, _ in mod.FIGURES:
        f = out / fname
        assert f.exists() and f.stat().st_size > 5000, fname
        assert f.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    table = (out / "table2.md").read_text()
    assert table.count("\n| cooling |") == 2 and table.count("\n| heating |") == 2
    s = json.loads((out / "summary.json").read_text())  # standard JSON (no NaN literals)
    assert set(s["fig6_tau_w_star"]) == {"2", "4", "9", "25", "200"}


def test_table2_signs_computed(run):
    rows = {(r["protocol"], r["inelasticity"]): r for r in run[1]["table2"]}
    expect = {  # Table II of the paper
        ("cooling", "low"): (">alpha_c", "<0", "smaller than stationary", "maximum", "normal"),
        ("cooling", "high"): ("<alpha_c", ">0", "larger than stationary", "minimum", "anomalous"),
        ("heating", "low"): (">alpha_c", ">0", "larger than stationary", "minimum", "normal"),
        ("heating", "high"): ("<alpha_c", "<0", "smaller than stationary", "maximum", "anomalous"),
    }
    assert set(rows) == set(expect)
    for key, (a, sgn, diss, hump, effect) in expect.items():
        r = rows[key]
        assert (
            r["alpha_vs_alpha_c"],
            r["sign_a2_ini_minus_a2_s"],
            r["dissipation"],
            r["T_hump"],
            r["kovacs_effect"],
        ) == (
            a,
            sgn,
            diss,
            hump,
            effect,
        ), key
        # the sign entries are consistent with the computed numbers
        assert np.sign(r["a2_ini_minus_a2_s"]) == (1 if sgn == ">0" else -1)
        assert np.sign(r["beta_minus_1_extremum"]) == (1 if hump == "minimum" else -1)


def test_fig2_ratio_and_insets(run):
    d = run[1]["a2_ratio"]
    assert np.all(d["ratio"][d["alpha"] < 0.99] > 1)
    assert abs(d["ratio"][0] - d["a2_hcs"][0] / d["a2_s"][0]) < 1e-12
    # B/(B-1) (free-cooling limit of the ODE) within 0.6% of a2_HCS/a2_s
    assert np.max(np.abs(d["B_over_B_minus_1"] / d["ratio"] - 1)) < 0.006
    # a2_s changes sign at alpha_c; both B's above 3/4 (gamma > 0)
    assert np.all(np.sign(d["a2_s"]) == np.where(d["alpha"] < theory.ALPHA_C, 1, -1))
    assert np.all(d["B_explicit"] > 0.75) and np.all(d["B_gmt12"] > 0.75)


def test_fig6_fig7_fig8_waiting(run):
    data = run[1]
    c = data["waiting_cooling"]
    hcs = c["a2_hcs_over_a2_s"]
    stars = [x["A2_star"] for x in c["curves"]]
    assert all(1 < a < hcs for a in stars)
    assert stars == sorted(stars)  # deeper quench, larger A2 (R = 1/2 ... 1/200)
    for x in c["curves"]:
        assert 0.1 < x["tau_w_star"] < 0.4
        assert np.all(x["A2"][1:] > 1) and np.all(x["A2"] < hcs)
        assert x["A2_star"] >= x["A2"].max() - 1e-9  # the event finds the true maximum
    lim = c["limit"]
    assert max(stars) < lim["A2_extreme"] < hcs
    assert abs(lim["A2_extreme"] - c["B_over_B_minus_1"]) < 2e-3  # the ODE's HCS value B/(B-1)
    h = data["waiting_heating"]
    stars = [x["A2_star"] for x in h["curves"]]
    assert all(0 < a < 1 for a in stars) and stars == sorted(stars, reverse=True)
    taus = [x["tau_w_star"] for x in h["curves"]]
    assert taus == sorted(taus, reverse=True)  # tau_w* -> 0 as R -> inf
    assert 0 <= h["limit"]["A2_extreme"] < min(stars)
    a = data["waiting_alphas"]
    assert all(1 < x["A2_star"] for x in a["curves"])
    assert [x["A2_star"] for x in a["curves"]] == sorted((x["A2_star"] for x in a["curves"]), reverse=True)


def test_optimal_waiting_time_diverges(run):
    d = run[1]["optimal"]
    c = d["cooling"]
    assert np.all(np.diff(c["t_w_star"]) < 0)  # R increasing: t_w* decreasing, so it grows as R -> 0
    assert c["t_w_star"][0] > 10 * c["t_w_star"][-1]
    assert d["cooling_small_R_exponent"] < -0.2
    assert np.all(np.diff(d["heating"]["t_w_star"]) < 0)


def test_phase_diagram_sign_flips_at_alpha_c(run):
    d = run[1]["phase"]
    s, al, xr = d["T_hump_sign"], d["alpha"], d["xi_ratio"]
    high, cool = al[:, None] < theory.ALPHA_C, xr[None, :] < 1
    # T maximum (+1) for cooling at low inelasticity and heating at high; minimum otherwise
    assert np.array_equal(s, np.where(high == cool, -1.0, 1.0))
    assert np.all(np.isfinite(d["alpha_flip"]))
    assert np.max(np.abs(d["alpha_flip"] - theory.ALPHA_C)) < 1e-5


def test_fig10_reference_state(run):
    d = run[1]["reference"]
    assert d["a2_ini_minus_a2_s"] > 0.08  # 0.086 at alpha = 0.3 (paper's caption of Fig. 10)
    # a2 - a2_s changes sign and tends to zero from below, with a tiny minimum
    assert d["tau_sign_change"] is not None and 1 < d["tau_sign_change"] < 2
    assert d["u_extreme"] < 0 and abs(d["u_extreme"]) < 1e-4 * d["a2_ini_minus_a2_s"]
    tail = d["tau"] >= 6
    u = d["a2_minus_a2_s"]
    assert np.all(u[tail] < 0) and np.abs(u[d["tau"] <= 3.0]).min() < 1e-7
    # the ratio tends to the slow mode's slope, within O(a2_s) of -64 gamma (2.21)
    r = d["ratio"][tail]
    assert np.max(np.abs(r / d["slope_linear"] - 1)) < 1e-6
    assert abs(d["slope_linear"] / d["minus_64_gamma"] - 1) < 3 * abs(d["a2_s"]) / 16 * 2
    # the asymptote (2.17) has the right sign and order of magnitude
    assert np.all(np.sign(d["asymptote"][tail]) == -1)
    assert np.all(np.abs(np.log(u[tail] / d["asymptote"][tail])) < 1.5)


def test_humps_theory_vs_sonine(run):
    for c in run[1]["humps"]["curves"]:
        es, et = c["extremum_sonine"], c["extremum_theory"]
        assert math.copysign(1, es["beta_minus_1"]) == (1 if c["alpha"] < theory.ALPHA_C else -1)
        assert abs(es["beta_minus_1"] / et["beta_minus_1"] - 1) < 0.02
        assert abs(es["tau"] - et["tau"]) < 0.01
        assert np.max(np.abs(c["sonine"] - c["theory"])) < 0.03 * abs(et["beta_minus_1"])


def test_fig1_protocol_trajectory_matches_engine(run):
    d = run[1]["protocol"]
    for name in ("cooling", "heating"):
        tr = d[name]
        e = tr["engine"]
        t_w = tr["stage_bounds"][0]
        assert abs(t_w - e["t_w"]) < 1e-12 * max(1, t_w)
        assert abs(tr["T_s"][1] / e["T_final_drive"] - 1) < 1e-9
        k = np.searchsorted(tr["t"], t_w, side="right") - 1
        assert abs(tr["a2"][k] / e["a2_ini"] - 1) < 1e-8
        after = tr["t"] > t_w
        rel = tr["T"][after] / tr["T_s"][1] - 1
        # alpha = 0.8 > alpha_c: 'normal', T maximum after cooling, minimum after heating
        assert (rel.max() > 0 and rel.min() > -1e-9) if name == "cooling" else (rel.min() < 0 and rel.max() < 1e-9)
        xi = tr["xi"]
        assert (xi[-1] < xi[0]) == (name == "cooling")


def test_programme_trajectory_crossing_window(run):
    """A temperature-crossing (free-cooling, R = 0) window drawn in physical time agrees with the engine."""
    from granular_jax.figures import programme_trajectory
    from granular_jax.kovacs import run_programme
    from granular_jax.programme import kovacs_programme

    prog = kovacs_programme("cooling", 0.0, temperature_change=0.5, tau_max=2.0)
    tr = programme_trajectory(prog, alpha=0.3, n=30)
    res = run_programme(prog, alpha=0.3, engine="sonine")
    t_w = tr["stage_bounds"][0]
    assert abs(t_w / res.meta["t_w"] - 1) < 1e-6
    k = np.searchsorted(tr["t"], t_w, side="right") - 1
    assert abs(tr["T"][k] / 0.5 - 1) < 1e-6 and abs(tr["a2"][k] / res.meta["a2_ini"] - 1) < 1e-6
    assert tr["xi"][1 + 1] == 0.0  # free cooling inside the window


def test_figures_package_exports_and_phase_diagram_physics():
    """Every name of the figures API resolves from the package; the sign grid and its bisection live in
    `phase_diagram` (figures re-exports `hump_sign_grid`), and a column without a sign flip gives NaN."""
    import granular_jax.figures as F
    from granular_jax import phase_diagram

    assert len(F.__all__) == 21 and all(callable(getattr(F, name)) for name in F.__all__)
    assert F.hump_sign_grid is phase_diagram.hump_sign_grid
    assert all(getattr(getattr(phase_diagram, n), "__float64__", False) for n in phase_diagram.__all__)
    sign = np.array([[1.0, -1.0], [1.0, -1.0]])  # no flip along alpha in either column: no solve is run
    assert np.all(np.isnan(phase_diagram.sign_flip_alpha([0.1, 0.2], [0.5, 2.0], sign)))
