"""Interrupted writes (real subprocesses, real signals): a write killed mid-way by SIGKILL or
SIGINT leaves the previous file (or none), never a damaged one; SIGINT also removes its
temporary file; a store entry whose write was killed is recomputed by the next run."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]

# a child that writes half a file through atomic_write, says so, then waits to be killed
WRITER = """
import sys, time
from bhlut.atomic import atomic_write
def write(f):
    f.write(b"new data, first half ")
    f.flush()
    print("writing", flush=True)
    time.sleep(60)
    f.write(b"second half")
atomic_write(sys.argv[1], write)
"""

STORE = """
import sys, time
import numpy as np
from bhlut import store
def compute():
    print("computing", flush=True)
    if sys.argv[2] == "slow":
        time.sleep(60)
    return np.arange(10.0)
print(store.array("probe", {"n": 10}, compute).sum(), flush=True)
"""


# A child started from a shell without job control (a background job, `nohup ... &`) inherits
# SIGINT ignored, and Python then installs no KeyboardInterrupt handler: the SIGINT case hung
# until its timeout when the suite was run that way. The child asks for Python's own handler,
# as a program run from a terminal has it.
_SIGINT_HANDLER = "import signal; signal.signal(signal.SIGINT, signal.default_int_handler)\n"


def _child(code, *args, env=None):
    return subprocess.Popen([sys.executable, "-c", _SIGINT_HANDLER + code, *map(str, args)],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, **(env or {})})


def _wait_for(proc, word, timeout=60):
    t0 = time.time()
    while time.time() - t0 < timeout:
        line = proc.stdout.readline()
        if word in line:
            return
        if proc.poll() is not None:
            break
    raise AssertionError(f"child never said {word!r}: {proc.stderr.read()[-2000:]}")


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGINT])
def test_killed_write_leaves_the_previous_file(tmp_path, sig):
    target = tmp_path / "out.bin"
    target.write_bytes(b"the previous, complete file")
    proc = _child(WRITER, target)
    _wait_for(proc, "writing")
    temps = [p for p in tmp_path.iterdir() if p.name != "out.bin"]
    assert len(temps) == 1   # the half-written temporary, beside the target
    proc.send_signal(sig)
    proc.wait(timeout=30)
    assert proc.returncode != 0
    assert target.read_bytes() == b"the previous, complete file"
    left = [p.name for p in tmp_path.iterdir() if p.name != "out.bin"]
    if sig == signal.SIGINT:   # (a KeyboardInterrupt: the temporary is removed)
        assert left == []
    # with no previous file, nothing appears at the target
    target.unlink()
    proc = _child(WRITER, target)
    _wait_for(proc, "writing")
    proc.send_signal(sig)
    proc.wait(timeout=30)
    assert not target.exists()


def test_killed_store_write_is_recomputed(tmp_path):
    env = {"BHLUT_CACHE_DIR": str(tmp_path), "BHLUT_JAX_CACHE": "0"}
    proc = _child(STORE, "-", "slow", env=env)
    _wait_for(proc, "computing")
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    assert not list(tmp_path.glob("probe-*.npy"))   # nothing stored that could be trusted
    done = subprocess.run([sys.executable, "-c", STORE, "-", "fast"], cwd=ROOT, env={
        **os.environ, **env}, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0 and "computing" in done.stdout and "45.0" in done.stdout
    assert np.load(next(tmp_path.glob("probe-*.npy"))).sum() == 45.0


def test_export_killed_at_any_moment_leaves_the_previous_file_or_a_whole_one(tmp_path):
    """`bhlut export` itself, killed by SIGKILL at four moments spread over a run (after the
    table is in the store, so the run is mostly starting, loading and writing the 512 KB
    file): each time
    the target holds either the previous file or the whole new one (it loads, checksum
    included), never a part. (The moments are spread, not aimed: that a write killed half way
    leaves the previous file is shown above, with the write held open.)"""
    from bhlut.fileformat import load_table, read_header

    env = {"BHLUT_CACHE_DIR": str(tmp_path / "cache"), "BHLUT_JAX_CACHE": "0"}
    target = tmp_path / "t.bhlut"
    cmd = [sys.executable, "-m", "bhlut", "export", "--memory", "256KB", "--errors", "0",
           "--quiet", "--out", str(target)]
    run = dict(cwd=ROOT, env={**os.environ, **env}, capture_output=True, timeout=600)
    assert subprocess.run(cmd, **run).returncode == 0          # builds into the store
    whole = target.read_bytes()
    t0 = time.time()
    assert subprocess.run(cmd, **run).returncode == 0          # from the store
    span = time.time() - t0
    previous = b"the previous, complete file"
    for k in range(1, 5):
        target.write_bytes(previous)
        proc = subprocess.Popen(cmd, cwd=ROOT, env={**os.environ, **env},
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        time.sleep(span * k / 5)
        proc.kill()
        proc.wait(timeout=60)
        got = target.read_bytes()
        # the previous file, or a whole new one: it loads (its checksum covers the header and
        # the payload) and its payload is the first run's (the header's "created" time differs
        # when a kill comes after the write, as it may on a loaded machine)
        if got != previous:
            assert len(got) == len(whole), (k, len(got))
            assert sorted(load_table(target).orders) == [1, 2]
            payload = read_header(target)[0]["payload_bytes"]
            assert payload > 0 and got[-payload:] == whole[-payload:], k


def test_processes_sharing_the_store_compute_an_entry_once(tmp_path):
    """Three processes ask the store for the same missing entry at once: one computes it (its
    computation takes 2 s and leaves a mark), the others wait on the entry's lock and read it;
    all three get the same array."""
    import subprocess
    import sys

    code = ("import sys, time, numpy as np\n"
            "from bhlut import store\n"
            "def compute():\n"
            "    open(sys.argv[2] + '/computed-' + sys.argv[3], 'w').close()\n"
            "    time.sleep(2.0)\n"
            "    return np.arange(5.0)\n"
            "a = store.array('shared', {'k': 1}, compute, folder=sys.argv[1])\n"
            "print(a.sum())\n")
    marks = tmp_path / "marks"
    marks.mkdir()
    procs = [subprocess.Popen([sys.executable, "-c", code, str(tmp_path / "store"), str(marks),
                               str(i)], stdout=subprocess.PIPE, text=True) for i in range(3)]
    outs = [p.communicate(timeout=120)[0].strip() for p in procs]
    assert all(p.returncode == 0 for p in procs)
    assert outs == ["10.0"] * 3
    assert len(list(marks.iterdir())) == 1
