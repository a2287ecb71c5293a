"""Shared benchmark plumbing: machine facts and result files."""

from __future__ import annotations

import datetime
import json
import os
import platform
import sys
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"


def cpu() -> dict:
    """The CPU's model and widest vector extension, from /proc/cpuinfo where there is one:
    machines of one kind here have differed (AVX-512 and AVX2 only), and the solver's speed
    and its ratio to the shooter depend on it (`bhlut.jit`'s 512-bit vectors)."""
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return {}
    fields = dict(line.split(":", 1) for line in text.splitlines() if ":" in line)
    fields = {k.strip(): v.strip() for k, v in fields.items()}
    flags = set(fields.get("flags", "").split())
    isa = next((f for f in ("avx512f", "avx2", "avx", "sse4_2") if f in flags), "")
    return {"cpu": fields.get("model name", ""), "vector_isa": isa}


def machine() -> dict:
    import jax
    import numpy

    return {
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        **cpu(),
        "cpu_count": os.cpu_count(),
        "python": sys.version.split()[0],
        "jax": jax.__version__,
        "numpy": numpy.__version__,
        "jax_devices": [str(d) for d in jax.devices()],
        "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
    }


def write(name: str, payload: dict, markdown: str) -> None:
    RESULTS.mkdir(parents=True, exist_ok=True)
    payload = {"machine": machine(), **payload}
    (RESULTS / f"{name}.json").write_text(json.dumps(payload, indent=2) + "\n")
    (RESULTS / f"{name}.md").write_text(markdown)


def revision_checkout(rev: str) -> Path:
    """A checkout of the repository at `rev` (a git worktree under the temporary directory,
    made once), to time the previous code beside the current one in the same run."""
    import subprocess
    import tempfile

    root = Path(__file__).resolve().parents[1]
    sha = subprocess.run(["git", "-C", str(root), "rev-parse", "--short", rev], check=True,
                         capture_output=True, text=True).stdout.strip()
    path = Path(tempfile.gettempdir()) / f"bhlut-rev-{sha}"
    if not (path / "bhlut").is_dir():
        subprocess.run(["git", "-C", str(root), "worktree", "add", "--detach", "--force",
                        str(path), sha], check=True, capture_output=True)
    return path


def run_at_revision(rev: str | None, argv: list) -> dict:
    """Run this directory's script `argv[0]` with `argv[1:]` in a fresh process against the
    package as it was at `rev` (PYTHONPATH first; None: the package as it is), returning the
    JSON the script printed last on stdout."""
    import subprocess

    env = dict(os.environ)
    if rev is not None:
        env["PYTHONPATH"] = str(revision_checkout(rev))
    out = subprocess.run([sys.executable, str(Path(__file__).resolve().parent / argv[0]),
                          *argv[1:]], check=True, capture_output=True, text=True, env=env)
    return json.loads(out.stdout.strip().splitlines()[-1])


def take_turns(argv: list, revs: list, rounds: int, score, label) -> dict:
    """Run this directory's script `argv` (it prints {row: result} as JSON) against each of
    `revs` ("current": the package as it is) in a fresh process, the revisions taking turns
    for `rounds` rounds, so they share the machine's drift; keeps per revision and row the
    result of the highest `score(result)`, printing `label(result)` per row and run.
    Returns {rev: {row: result}}."""
    best = {rev: {} for rev in revs}
    for k in range(rounds):
        for rev in revs:
            got = run_at_revision(None if rev == "current" else rev, argv)
            for row, val in got.items():
                if row not in best[rev] or score(val) > score(best[rev][row]):
                    best[rev][row] = val
            print(f"round {k + 1}, {rev}: " + ", ".join(f"{r} {label(v)}" for r, v in
                                                        got.items()), flush=True)
    return best
