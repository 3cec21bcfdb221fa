"""Fixtures of the Python module's tests: the built CLI and one simulated log per session.

Run with the build folder on PYTHONPATH (ctest's PythonModule does):
    PYTHONPATH=build python3 -m pytest python/tests
"""
import json
import os
import subprocess

import pytest

import ironcal


def cli_path():
    path = os.environ.get("IRONCAL_CLI") or os.path.join(os.path.dirname(ironcal.__file__), "ironcal")
    if not os.access(path, os.X_OK):
        pytest.skip("the ironcal CLI is not built next to the module (set IRONCAL_CLI)")
    return path


def run_cli(*args):
    """Runs the built CLI; returns (exit status, stdout, stderr)."""
    p = subprocess.run([cli_path(), *map(str, args)], capture_output=True, text=True)
    return p.returncode, p.stdout, p.stderr


@pytest.fixture(scope="session")
def cli():
    return run_cli


@pytest.fixture(scope="session")
def sim(tmp_path_factory):
    """A simulated procedure (CSV), its truth, and `ironcal calibrate`'s JSON of it."""
    d = tmp_path_factory.mktemp("sim")
    log, truth, cal = str(d / "sim.csv"), str(d / "truth.json"), str(d / "cal.json")
    status, _, err = run_cli("simulate", "--seed", "1", "--heading0", "37", "-o", log, "--truth", truth)
    assert status == 0, err
    status, _, err = run_cli("calibrate", log, "-o", cal)
    assert status == 0, err
    with open(cal) as f:
        text = f.read()
    return {"dir": d, "log": log, "truth": truth, "cal": cal, "cal_text": text, "cal_json": json.loads(text)}
