"""The CLI's outputs and the DSMC per-realisation numbers are those stored before the issue-13 redesign.

tests/data/golden_cli.json was written by tests/data/make_golden_cli.py at the commit it records, before
the programme interpreter, the result types and the precision handling were changed. Every command runs
again here in one fresh process, as a user's would (no test-session switches: the CLI's own device count,
x64 as the package leaves it), and its JSON must equal the stored one key for key (timing keys aside),
and the saved per-realisation arrays of the DSMC runs (T, a2 at every output, the final velocities) must
be bit-identical. A difference is a changed trajectory or a changed contract, not noise: the seeds are
fixed and the engine is deterministic.

Bit-identity holds on the same hardware and software (docs/dsmc.md): XLA:CPU compiles for the CPU it runs
on, and on another CPU float32 sums round differently (measured 2026-12-17 on an AMD EPYC against the file's
machine: values without an error of their own within 8e-5 relative (the `cool` run's rates; 1e-7 absolute
for its near-zero energy-balance residual), values with one within 0.034 of it (`cool`'s a3), one candidate
in 23118 (4e-5); the bounds below leave a 3-12x margin over these). Where the file records a
machine (`make_golden_cli.machine()`) and it is this one, every value must be equal; elsewhere (and for the
current file, written before machines were recorded, unless its values reproduce exactly) the contract is
checked exactly -- keys, types, list lengths, array shapes and dtypes -- and the numbers to a tolerance
far below any trajectory or formula change: 1e-3 relative (plus 1e-6), or a tenth of the value's own
reported error where it has one (an error: a tenth of itself); counts to 1e-3 relative.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

DATA = Path(__file__).resolve().parent / "data"
sys.path.insert(0, str(DATA))

import make_golden_cli as golden  # noqa: E402

RTOL, ATOL, ERR_FRACTION = 1e-3, 1e-6, 0.1


def _near(a, b, err):
    if isinstance(a, bool) or isinstance(b, bool) or not isinstance(a, (int, float)) or not isinstance(b, (int, float)):
        return False
    if isinstance(a, int) and isinstance(b, int):
        return abs(a - b) <= RTOL * abs(a) + 1
    bound = RTOL * abs(a) + ATOL
    if isinstance(err, (int, float)) and not isinstance(err, bool) and np.isfinite(err):
        bound = max(bound, ERR_FRACTION * abs(err))
    return abs(a - b) <= bound


def _err_of(d, k):
    """The value's own reported error in the same object: k_err, or the base quantity's (a3_bias_corrected);
    an error is its own scale (a standard error over R realisations is itself uncertain by 1/sqrt(2(R-1)))."""
    if k.endswith("_err"):
        return d[k]
    for name in (f"{k}_err", f"{k.split('_bias')[0]}_err"):
        if name in d and name != k:
            return d[name]
    return None


def _compare(stored, new, path, problems, numbers, err=None):
    """Contract differences go to `problems`; numeric ones to `numbers` as (path, stored, new, error)."""
    if isinstance(stored, dict):
        if not isinstance(new, dict):
            problems.append(f"{path}: {type(new).__name__} instead of an object")
            return
        for k in sorted(set(stored) | set(new)):
            if k in golden.TIMING_KEYS:
                continue
            if k not in new:
                problems.append(f"{path}/{k}: key gone")
            elif k not in stored:
                continue  # a key added is allowed: the contract is kept, not frozen
            else:
                _compare(stored[k], new[k], f"{path}/{k}", problems, numbers, _err_of(stored, k))
    elif isinstance(stored, list):
        if not isinstance(new, list) or len(new) != len(stored):
            problems.append(f"{path}: list of {len(stored)} became {new!r:.80}")
            return
        for i, (a, b) in enumerate(zip(stored, new)):
            e = err[i] if isinstance(err, list) and len(err) == len(stored) else None
            _compare(a, b, f"{path}[{i}]", problems, numbers, e)
    elif stored != new:
        if type(stored) is not type(new) and not (isinstance(stored, (int, float)) and isinstance(new, (int, float))):
            problems.append(f"{path}: {stored!r} -> {new!r}")
        else:
            numbers.append((path, stored, new, err))


def test_cli_outputs_and_dsmc_trajectories_equal_the_stored_ones():
    doc = json.loads((DATA / "golden_cli.json").read_text())
    stored = doc["commands"]
    same_machine = doc.get("machine") == golden.machine()
    new = golden.run_all(stored)
    problems, numbers, arrays = [], [], []
    for name, ref in stored.items():
        _compare(ref["stdout"], new[name]["stdout"], f"{name}:stdout", problems, numbers)
        for key, arr in ref.get("arrays", {}).items():
            got = new[name]["arrays"].get(key)
            if got is None:
                problems.append(f"{name}:{key}: array gone")
                continue
            a = np.asarray(arr["values"], arr["dtype"]).reshape(arr["shape"])
            b = np.asarray(got["values"], got["dtype"]).reshape(got["shape"])
            if a.dtype != b.dtype or a.shape != b.shape:
                problems.append(f"{name}:{key}: {a.dtype}{a.shape} -> {b.dtype}{b.shape}")
            elif not np.array_equal(a, b):
                arrays.append((f"{name}:{key}", a, b))
    assert not problems, "\n".join(problems[:40])
    if same_machine or not (numbers or arrays):
        differ = [f"{p}: {a!r} -> {b!r}" for p, a, b, _ in numbers]
        differ += [f"{p}: {int(np.sum(a != b))} values differ" for p, a, b in arrays]
        assert not differ, "\n".join(differ[:40])
        return
    # another machine: the same trajectories to rounding
    far = [f"{p}: {a!r} -> {b!r} (error {e!r})" for p, a, b, e in numbers if not _near(a, b, e)]
    for p, a, b in arrays:
        x, y = a.astype(float), b.astype(float)
        if not np.allclose(y, x, rtol=RTOL, atol=ATOL * max(1.0, float(np.max(np.abs(x))))):
            far.append(f"{p}: max |difference| {np.max(np.abs(x - y)):.3g}")
    assert not far, f"not this file's machine ({doc.get('machine')} against {golden.machine()}):\n" + "\n".join(
        far[:40]
    )


def test_the_tolerant_comparison_still_sees_a_changed_value():
    # the other-machine branch must not wave real changes through: a count off by 1%, a value off by 1% of
    # itself with a small error, a key gone
    problems, numbers = [], []
    stored = {"candidates": 23118, "a3": -0.0368, "a3_err": 0.0256, "T": [1.0, 0.5], "T_err": [1e-6, 1e-6]}
    new = {"candidates": 23349, "a3": -0.0374, "a3_err": 0.0256, "T": [1.0, 0.505], "T_err": [1e-6, 1e-6]}
    _compare(stored, new, "x", problems, numbers)
    far = [p for p, a, b, e in numbers if not _near(a, b, e)]
    assert far == ["x/T[1]", "x/candidates"]  # a3 moved 0.02 of its error: rounding-level, as measured
    _compare({"k": 1.0}, {}, "y", problems, numbers)
    assert problems == ["y/k: key gone"]
