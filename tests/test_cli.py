"""The real `bhlut` command on tiny inputs."""

import json
import math
import subprocess
import sys

import pytest

import bhlut
from helpers import run_main

BHLUT = [sys.executable, "-m", "bhlut"]


def run(*args):
    return subprocess.run([*BHLUT, *args], capture_output=True, text=True, timeout=300)


def test_solve_prints_json_matching_the_library():
    r = run("solve", "10", "10", "90", "--order", "2")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    sol = bhlut.solve(10.0, 10.0, math.pi / 2, order=2, steps=256, dtype="float64")
    assert out["psi_deg"] == pytest.approx(math.degrees(float(sol.psi)), abs=1e-9)
    assert out["gamma_deg"] == pytest.approx(math.degrees(float(sol.gamma)), abs=1e-9)
    assert out["d"] == pytest.approx(float(sol.d), rel=1e-12)
    assert out["e"] == pytest.approx(1.0)
    assert out["psi_deg"] + out["gamma_deg"] == pytest.approx(180.0, abs=1e-7)


@pytest.mark.parametrize("args,needle", [
    (("solve", "0.5", "10", "90"), "v=0.5"),
    (("solve", "10", "1001", "90"), "p=1001"),
    (("solve", "10", "nan", "90"), "p=nan"),
    (("solve", "10", "10", "181"), "THETA_DEG"),
    (("solve", "10", "10", "90", "--order", "3"), "--order"),
    (("solve", "10", "ten", "90"), "ten"),
])
def test_bad_input_one_line_exit_2(args, needle, capsys):
    rc, _, err = run_main(args, capsys)
    assert rc == 2
    assert needle in err
    assert "Traceback" not in err
    assert len(err.strip().splitlines()) == 1


def test_demo_runs(tmp_path):
    import os

    env = dict(os.environ, BHLUT_CACHE_DIR=str(tmp_path / "cache"))
    r = subprocess.run([*BHLUT, "demo", "--out", str(tmp_path / "out")], capture_output=True,
                       text=True, timeout=600, env=env)
    assert r.returncode == 0, r.stderr
    assert "psi_deg" in r.stdout and "fps" in r.stdout
    assert (tmp_path / "out" / "demo.png").stat().st_size > 1000
    assert (tmp_path / "out" / "demo.mp4").read_bytes()[4:8] == b"ftyp"
