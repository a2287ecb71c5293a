"""Where `bhlut.solve`'s time goes, by stage .

On the speed sets of `benchmarks/bvp.py` (float32, 64 RK4 steps, 200,000 rays, v and p
uniform or log-uniform in (1, 1000], both orders), each stage of the chord path
(`bvp_chord._chord_pass`, then `bvp._finish` for the elements it leaves) compiled and timed on
its own, with the inputs it gets inside the solve, in ns an element (best of `--rounds`):

- inputs: v - 1, p - 1 and v - p formed in float64, then rounded (`bvp_problem._inputs`);
- problem: the stand-ins and shared quantities (`bvp_problem._problem`);
- coarse solves: the safeguarded Newton steps on rays of a few and of steps / 5 (order 1) or
  / 4 (order 2) RK4 steps (`bvp_start._coarse`), the last iteration apart;
- last coarse iteration: that iteration's forward-mode pass over the coarse ray (the
  derivatives the chord iteration steps with; the time's move needs none: `bvp_chord._time_move`);
- full residual: the 64-step ray of the first chord step;
- full traced ray: the 64-step ray with the time, traced for the values and the check;
- values: psi, gamma, d and e from the traced ray (`bvp_problem._values`);
- chord pass: all of the above but the inputs, in one compiled call (XLA fuses across
  stages, so it need not be their sum);
- tail: the elements the chord pass leaves (the count beside it), finished on the device;
- solve: `bhlut.solve` as a user calls it.

Writes benchmarks/results/bvp_profile.{json,md,png}. Usage: python benchmarks/bvp_profile.py
[--rounds N]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import bhlut  # noqa: E402
import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
from bhlut import bvp, bvp_chord, bvp_problem, bvp_start  # noqa: E402
from bhlut.jit import jit  # noqa: E402
from bvp import speed_inputs  # noqa: E402  (benchmarks/bvp.py)
from common import RESULTS, write  # noqa: E402

STEPS = 64
STAGES = ("inputs", "problem", "coarse solves", "last coarse iteration", "full residual",
          "full traced ray", "values", "chord pass", "tail", "solve")
# the stages inside the chord pass, in its order (what the plot stacks)
INNER = STAGES[1:7]


def best_ns(fn, n, rounds):
    """Best wall time of `rounds` calls of fn (blocking on its result) in ns an element, after
    one call that compiles."""
    jax.block_until_ready(fn())
    best = np.inf
    for _ in range(rounds):
        t0 = time.perf_counter()
        jax.block_until_ready(fn())
        best = min(best, time.perf_counter() - t0)
    return 1e9 * best / n


def stage_functions(order):
    """{stage: compiled function} of the chord path's stages (`bvp_chord._chord_pass`'s steps)."""
    *coarse, (c_steps, c_its) = bvp_start._coarse(STEPS, order)
    first = (*coarse, (c_steps, c_its - 1))

    def last_coarse(pr, q0):
        return jax.jvp(lambda q: bvp_problem._shot(pr, q, c_steps), (q0,), (jnp.ones_like(q0),))

    return {
        "problem": jit(lambda x: bvp_problem._problem(x, order, bvp.R_MAX)),
        "coarse solves": jit(lambda pr: bvp_start._start(pr, order, first)),
        "last coarse iteration": jit(last_coarse),
        "full residual": jit(lambda pr, q: bvp_problem._residual(pr, STEPS)(q, None)),
        "full traced ray": jit(lambda pr, q: bvp_chord._traced(pr, q, STEPS)),
        "values": jit(lambda x, pr, q, w, t: bvp_problem._values(x, pr, q, w, t,
                                                         jnp.ones_like(q, bool))),
    }


def profile_case(v, p, theta, order, rounds):
    """{stage: ns an element} and the number of elements the chord pass leaves."""
    n = v.size
    x = bvp_problem._inputs(v, p, theta, jnp.float32)
    out = {"inputs": best_ns(lambda: bvp_problem._inputs(v, p, theta, jnp.float32), n, rounds)}
    fns = stage_functions(order)
    pr = fns["problem"](x)
    q0 = fns["coarse solves"](pr)
    _f, w, t = fns["full traced ray"](pr, q0)
    args = {"problem": (x,), "coarse solves": (pr,), "last coarse iteration": (pr, q0),
            "full residual": (pr, q0), "full traced ray": (pr, q0),
            "values": (x, pr, q0, w, t)}
    for name, fn in fns.items():
        out[name] = best_ns(lambda fn=fn, a=args[name]: fn(*a), n, rounds)
    kw = dict(order=order, steps=STEPS)
    out["chord pass"] = best_ns(lambda: bvp_chord._chord_pass(x, **kw), n, rounds)
    sol, ch = bvp_chord._chord_pass(x, **kw)
    bad = np.flatnonzero(~np.asarray(sol.converged))

    def tail():   # (the tail takes its input's buffers)
        return bvp._finish(bvp_problem.Solution(*(a.copy() for a in sol)), x, ch, 40, kw)

    out["tail"] = best_ns(tail, n, rounds) if bad.size else 0.0
    out["solve"] = best_ns(lambda: bhlut.solve(v, p, theta, order), n, rounds)
    return out, int(bad.size)


def plot(rows, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9.0, 3.6))
    labels = [f"{r['case']}\norder {r['order']}" for r in rows]
    y = np.arange(len(rows))
    left = np.zeros(len(rows))
    parts = ("inputs", *INNER, "tail")
    colours = plt.get_cmap("tab10")(np.arange(len(parts)))
    for part, colour in zip(parts, colours):
        widths = np.array([r["ns"][part] for r in rows])
        ax.barh(y, widths, left=left, color=colour, label=part)
        left += widths
    ax.scatter([r["ns"]["solve"] for r in rows], y, marker="|", s=400, color="k",
               label="solve (measured whole)", zorder=3)
    ax.set_yticks(y, labels)
    ax.invert_yaxis()
    ax.set_xlabel("ns an element (each stage timed apart)")
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    ax.set_title("bhlut.solve by stage: float32, 64 steps, 200,000 rays")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=5)
    args = ap.parse_args(argv)
    rows = []
    for case, (v, p, theta) in speed_inputs().items():
        for order in (1, 2):
            ns, left = profile_case(v, p, theta, order, args.rounds)
            rows.append(dict(case=case, order=order, ns=ns, left=left, n=int(v.size)))
            print(case, order, {k: round(val, 1) for k, val in ns.items()}, "left", left,
                  flush=True)
    md = ["# BVP solver profile by stage", "",
          f"float32, {STEPS} RK4 steps, {rows[0]['n']:,} rays a batch (the speed sets of "
          "`benchmarks/bvp.py`); each stage compiled and timed on its own with the inputs it "
          f"gets in the solve, best of {args.rounds}; ns an element. The chord pass is the "
          "stages from `problem` to `values` compiled together; the tail finishes the elements "
          "it leaves (count in the last column).", "",
          "| case | order | " + " | ".join(STAGES) + " | left |",
          "|---|---|" + "---|" * (len(STAGES) + 1)]
    for r in rows:
        md.append(f"| {r['case']} | {r['order']} | "
                  + " | ".join(f"{r['ns'][s]:.0f}" for s in STAGES)
                  + f" | {r['left']:,} ({100 * r['left'] / r['n']:.2f} %) |")
    md += ["", "![stages](bvp_profile.png)", "",
           "Reproduce: `.venv/bin/python benchmarks/bvp_profile.py` (about half a minute).", ""]
    plot(rows, RESULTS / "bvp_profile.png")
    write("bvp_profile", {"steps": STEPS, "rounds": args.rounds, "rows": rows}, "\n".join(md))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
