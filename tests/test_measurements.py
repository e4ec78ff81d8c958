"""The result types of steady, cool, calibrate and bench (granular_jax.measurements), at tiny sizes."""

import dataclasses
import json
import math

import pytest

from granular_jax.dsmc import calibration as cal_mod
from granular_jax.dsmc.bench import bench
from granular_jax.dsmc.measure import cool, steady
from granular_jax.measurements import BenchResult, Calibration, CoolingResult, SteadyResult
from granular_jax.result import to_json_value

TINY = dict(alpha=0.3, dim=2, particles=32, progress=False)
CAL = dict(realisations=4, tau=0.5, relax_tau=0.5)


@pytest.fixture(scope="module")
def results():
    kw = {k: v for k, v in TINY.items() if k != "progress"}
    return {
        SteadyResult: steady(**TINY, realisations=4, tau=0.5, relax_tau=0.5),
        CoolingResult: cool(**TINY, realisations=4, s_relax=0.5, s_measure=1.0),
        Calibration: cal_mod.calibrate(**TINY, **CAL, cache=False),
        BenchResult: bench(**kw, realisations=4, collisions=0.5, relax_collisions=0.5),
    }


KINDS = (SteadyResult, CoolingResult, Calibration, BenchResult)


@pytest.mark.parametrize("kind", KINDS, ids=lambda k: k.__name__)
def test_each_function_returns_its_type(results, kind):
    res = results[kind]
    assert type(res) is kind
    assert list(res) == [f.name for f in dataclasses.fields(kind)]


@pytest.mark.parametrize("kind", KINDS, ids=lambda k: k.__name__)
def test_immutable(results, kind):
    res = results[kind]
    name = dataclasses.fields(kind)[0].name
    with pytest.raises(dataclasses.FrozenInstanceError):
        setattr(res, name, 0.0)
    with pytest.raises(TypeError):  # a read-only mapping: no item assignment
        res[name] = 0.0


@pytest.mark.parametrize("kind", KINDS, ids=lambda k: k.__name__)
def test_json_form(results, kind):
    res = results[kind]
    d = res.to_json()
    assert type(d) is dict and d == dict(res)  # tiny runs give finite host values: the JSON form is the mapping
    assert to_json_value(res) == d  # callers printing to_json_value(res) see the same object
    assert json.loads(json.dumps(to_json_value(res), allow_nan=False)) == d


def test_nonfinite_is_null_as_in_every_command(results):
    res = dataclasses.replace(results[SteadyResult], a2=math.nan, T=math.inf, c_err=-math.inf)
    d = res.to_json()
    assert d["a2"] is None and d["T"] is None and d["c_err"] is None
    json.dumps(to_json_value(res), allow_nan=False)
    assert math.isnan(res["a2"]) and res.T == math.inf  # the object keeps the values; only JSON spells them null


@pytest.mark.parametrize("kind", KINDS, ids=lambda k: k.__name__)
def test_mapping_access(results, kind):
    res = results[kind]
    keys = [f.name for f in dataclasses.fields(kind)]
    for k in keys:
        assert k in res and res[k] is getattr(res, k) and res.get(k) is getattr(res, k)
    assert "no_such_key" not in res and res.get("no_such_key") is None and res.get("no_such_key", 1) == 1
    assert 0 not in res  # non-string keys are simply absent
    with pytest.raises(KeyError):
        res["no_such_key"]
    assert len(res) == len(keys) and list(res.keys()) == keys and dict(res.items()) == dict(res)
    assert res == dict(res)  # equal to the dict it replaces


def test_calibration_through_the_caches_and_as_a_dict(monkeypatch, tmp_path):
    from granular_jax.dsmc.run import _get_calibration

    monkeypatch.setenv("GRANULAR_JAX_CACHE", str(tmp_path))
    monkeypatch.setattr(cal_mod, "_MEMORY", {})
    first = cal_mod.calibrate(**TINY, **CAL)
    monkeypatch.setattr(cal_mod, "_MEMORY", {})  # the disk cache's JSON form comes back as a Calibration
    again = cal_mod.calibrate(**TINY, **CAL)
    assert type(again) is Calibration and again == first
    assert type(cal_mod.calibrate(**TINY, **CAL)) is Calibration  # from memory
    f = tmp_path / "dsmc_calibration.json"
    disk = json.loads(f.read_text())  # cached as its JSON form
    assert [dict(v, settings=None) for v in disk.values()] == [dict(first, settings=None)]
    # a damaged entry is measured again (same settings and seed: the same numbers) and repaired
    f.write_text(json.dumps({k: {"c": v["c"]} for k, v in disk.items()}))
    monkeypatch.setattr(cal_mod, "_MEMORY", {})
    assert cal_mod.calibrate(**TINY, **CAL) == first and json.loads(f.read_text()) == disk
    # a run accepts the type and a plain dict (a user's, or a saved run's header) alike
    plain = {k: first[k] for k in ("c", "c_err", "a2_steady", "a2_steady_err")}
    kw = dict(alpha=0.3, dim=2, particles=32, scheme="lazy", dtype="float32", progress=False)
    assert _get_calibration(first, **kw) == dict(first)
    assert _get_calibration(plain, **kw) == plain
    with pytest.raises(ValueError, match="c_err"):
        _get_calibration({"c": 1.0}, **kw)
    assert Calibration.from_mapping(plain).settings is None
    with pytest.raises(ValueError, match="a2_steady"):
        Calibration.from_mapping({"c": 1.0, "c_err": 0.0})
