"""The CLI's outputs and the DSMC per-realisation numbers are those stored before the issue-13 redesign.

tests/data/golden_cli.json was written by tests/data/make_golden_cli.py at the commit it records, before
the programme interpreter, the result types and the precision handling were changed. Every command runs
again here in one fresh process, as a user's would (no test-session switches: the CLI's own device count,
x64 as the package leaves it), and its JSON must equal the stored one key for key (timing keys aside),
and the saved per-realisation arrays of the DSMC runs (T, a2 at every output, the final velocities) must
be bit-identical. A difference is a changed trajectory or a changed contract, not noise: the seeds are
fixed and the engine is deterministic.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

DATA = Path(__file__).resolve().parent / "data"
sys.path.insert(0, str(DATA))

import make_golden_cli as golden  # noqa: E402


def _compare(stored, new, path, problems):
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
                _compare(stored[k], new[k], f"{path}/{k}", problems)
    elif isinstance(stored, list):
        if not isinstance(new, list) or len(new) != len(stored):
            problems.append(f"{path}: list of {len(stored)} became {new!r:.80}")
            return
        for i, (a, b) in enumerate(zip(stored, new)):
            _compare(a, b, f"{path}[{i}]", problems)
    elif stored != new:
        problems.append(f"{path}: {stored!r} -> {new!r}")


def test_cli_outputs_and_dsmc_trajectories_equal_the_stored_ones():
    stored = json.loads((DATA / "golden_cli.json").read_text())["commands"]
    new = golden.run_all(stored)
    problems = []
    for name, ref in stored.items():
        _compare(ref["stdout"], new[name]["stdout"], f"{name}:stdout", problems)
        for key, arr in ref.get("arrays", {}).items():
            got = new[name]["arrays"].get(key)
            if got is None:
                problems.append(f"{name}:{key}: array gone")
                continue
            a = np.asarray(arr["values"], arr["dtype"]).reshape(arr["shape"])
            b = np.asarray(got["values"], got["dtype"]).reshape(got["shape"])
            if a.dtype != b.dtype or a.shape != b.shape or not np.array_equal(a, b):
                n = int(np.sum(a != b)) if a.shape == b.shape else -1
                problems.append(f"{name}:{key}: {a.dtype}{a.shape} -> {b.dtype}{b.shape}, {n} values differ")
    assert not problems, "\n".join(problems[:40])
