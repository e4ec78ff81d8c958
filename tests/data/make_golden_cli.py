"""Capture the CLI outputs and per-realisation DSMC numbers that tests/test_golden_cli.py compares against.

Run once, at the commit before a refactor, from the repository root:

    GRANULAR_JAX_CACHE="" python tests/data/make_golden_cli.py

It writes tests/data/golden_cli.json: for each command (its argv in COMMANDS) the JSON it printed, and for
the DSMC runs saved with --out the saved per-realisation arrays (as exact float lists). The commit it was
taken at is recorded; regenerate only when a change of the numbers is intended and explained.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent

# Small versions of the README's commands and of each subcommand's main use (seconds each).
COMMANDS = {
    "theory": ["theory", "--alpha", "0.3", "--json"],
    "theory_d3": ["theory", "--alpha", "0.8", "--dim", "3", "--json"],
    "kovacs_theory": ["kovacs", "--alpha", "0.3", "--engine", "theory", "--outputs", "6", "--tau-max", "1", "--json"],
    "kovacs_sonine": ["kovacs", "--alpha", "0.3", "--engine", "sonine", "--outputs", "6", "--tau-max", "1", "--json"],
    "kovacs_sonine_heating": [
        "kovacs",
        "--alpha",
        "0.8",
        "--engine",
        "sonine",
        "--protocol",
        "heating",
        "--outputs",
        "5",
        "--tau-max",
        "1",
        "--json",
    ],
    "kovacs_dsmc": [
        "kovacs",
        "--alpha",
        "0.3",
        "--engine",
        "dsmc",
        "--particles",
        "64",
        "--realisations",
        "16",
        "--tau-max",
        "0.3",
        "--outputs",
        "4",
        "--calibration-realisations",
        "16",
        "--calibration-tau",
        "2",
        "--json",
        "--out",
        "{out}",
    ],
    "kovacs_dsmc_f64": [
        "kovacs",
        "--alpha",
        "0.8",
        "--engine",
        "dsmc",
        "--particles",
        "32",
        "--realisations",
        "8",
        "--dtype",
        "float64",
        "--tau-max",
        "0.2",
        "--outputs",
        "3",
        "--calibration-realisations",
        "8",
        "--calibration-tau",
        "1",
        "--json",
        "--out",
        "{out}",
    ],
    "steady": [
        "steady",
        "--alpha",
        "0.3",
        "--particles",
        "64",
        "--realisations",
        "8",
        "--tau",
        "1",
        "--relax-tau",
        "1",
        "--json",
    ],
    "cool": ["cool", "--alpha", "0.3", "--particles", "64", "--realisations", "8", "--json"],
}

# Keys whose values are wall-clock measurements, not results.
TIMING_KEYS = {"wall_s", "seconds", "wall_seconds", "compile_seconds", "cpu_seconds"}


def machine():
    """What bit-identity depends on beyond the code: the CPU (XLA:CPU compiles for its instruction set, so
    float32 reductions round differently on another CPU) and the numerical packages' versions."""
    import platform
    from importlib.metadata import version

    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"cpu": cpu, **{p: version(p) for p in ("jax", "jaxlib", "numpy")}}


def run_all(names=None):
    """Run the commands in one fresh process (one import of JAX; the CLI's own `main`, all cores as the CLI
    uses them): {name: {"argv", "stdout" (parsed JSON), "arrays" (saved float arrays, if --out)}}."""
    names = list(COMMANDS) if names is None else list(names)
    env = dict(os.environ, GRANULAR_JAX_CACHE="", GRANULAR_JAX_CORES_HINT="0")
    env.pop("XLA_FLAGS", None)
    # the package of this checkout, not whatever copy is installed (a stale non-editable install would pass)
    root = str(HERE.parent.parent)
    env["PYTHONPATH"] = os.pathsep.join([root] + [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p])
    with tempfile.TemporaryDirectory() as tmp:
        res = os.path.join(tmp, "res.json")
        p = subprocess.run(
            [sys.executable, __file__, "--child", res, *names], env=env, capture_output=True, text=True, timeout=900
        )
        if p.returncode:
            raise RuntimeError(f"exit {p.returncode}: {p.stderr[-3000:]}")
        return json.loads(Path(res).read_text())


def _child(res, names):
    import contextlib
    import io

    from granular_jax import cli

    if not Path(cli.__file__).resolve().is_relative_to(HERE.parent.parent):
        raise RuntimeError(f"the child imported granular_jax from {cli.__file__}, not from this checkout")
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        npz = os.path.join(tmp, "run.npz")
        for name in names:
            argv = [a.replace("{out}", npz) for a in COMMANDS[name]]
            buf = io.StringIO()
            with contextlib.redirect_stdout(buf):
                rc = cli.main(argv)
            if rc:
                raise SystemExit(f"{name}: exit {rc}")
            r = {"argv": COMMANDS[name], "stdout": json.loads(buf.getvalue())}
            if os.path.exists(npz):
                z = np.load(npz)
                r["arrays"] = {
                    k: {"dtype": str(z[k].dtype), "shape": list(z[k].shape), "values": z[k].ravel().tolist()}
                    for k in z.files
                    if k != "header" and z[k].dtype.kind == "f"
                }
                os.remove(npz)
            out[name] = r
    Path(res).write_text(json.dumps(out))


def main():
    if len(sys.argv) > 2 and sys.argv[1] == "--child":
        return _child(sys.argv[2], sys.argv[3:])
    commit = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, cwd=HERE).stdout.strip()
    data = {"commit": commit, "machine": machine(), "commands": run_all()}
    (HERE / "golden_cli.json").write_text(json.dumps(data, indent=0))


if __name__ == "__main__":
    main()
