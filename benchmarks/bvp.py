"""Run time against psi error of the boundary-value solver (bhlut.solve).

For RK4 step counts 16..512, float32 and float64, both orders: solves per second (best of
three runs on 200,000 uniform-domain points, compiled first) and max/mean |psi error| against
the closed form (Carlson R_F, tests/reference.py) on 20,567 points: 10,000 log-uniform radii,
10,000 uniform radii and the domain's edges. The truth is computed at the float64 inputs: the
solver forms v - 1, p - 1 and v - p in float64 before rounding (`bvp_problem.Inputs`), so it answers
for them (a truth at float32-rounded inputs put errors of 5e-4 deg on viewers at v = 1.0005,
where rounding v moves v - 1 by 1e-4 relative). Writes benchmarks/results/bvp.{json,md,png}.

Speed: solves per second of `bhlut.solve` (float32, 64 steps, 200,000
rays; v, p uniform and log-uniform in (1, 1000]; the same in float64) for both orders, beside
a plain bisection shooter (float64, 64 RK4 steps of the package's integrator, 40 bisections of
[0, pi]: psi to 3e-12 rad; compiled with the package's options, `bhlut.jit`, and with plain
`jax.jit`) and the package as it was at `--baseline` (a git worktree, imported in the same
process and timed alternately with the current code, call by call: the machine is shared and
noisy). Best of 9 calls.

Usage: python benchmarks/bvp.py [--quick] [--baseline REV] [--speed-only]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import bhlut  # noqa: E402
import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
from bhlut import geodesic  # noqa: E402
from bhlut.jit import jit as _package_jit  # noqa: E402
from common import RESULTS, revision_checkout, write  # noqa: E402
from helpers import domain_points, max_abs_deg  # noqa: E402
from reference import reference_psi  # noqa: E402


SPEED_N = 200_000
SPEED_ROUNDS = 9


def speed_inputs(n=SPEED_N):
    rng = np.random.default_rng(12)
    uniform = rng.uniform(1.0 + 1e-3, 1000.0, (2, n))
    log_uniform = 1 + np.exp(rng.uniform(np.log(1e-3), np.log(999.0), (2, n)))
    theta = rng.uniform(0, np.pi, n)
    return {"uniform": (*uniform, theta), "log-uniform": (*log_uniform, theta)}


def bisection_shooter(v, p, theta, order, steps=64, iterations=40, kind="bisection shooter"):
    """The plain method: bisection on psi in [0, pi] of the end point of one RK4 ray, float64;
    `kind`: a key of `_SHOOTERS` (how it is compiled)."""
    return _SHOOTERS[kind](*(np.asarray(a, np.float64) for a in (v, p, theta)), order=order,
                           steps=steps, iterations=iterations)


def _shooter_impl(v, p, theta, order, steps, iterations):

    sweep = theta if order == 1 else 2 * np.pi - theta
    u0, up = 1 / v, 1 / p
    k0 = u0 * jnp.sqrt(1 - u0)

    def body(_, lohi):
        lo, hi = lohi
        mid = 0.5 * (lo + hi)
        du, _w = geodesic.shoot(u0, k0 / jnp.tan(mid), sweep, steps)
        below = u0 + du > up  # arrives inside p: the root lies at larger psi
        return jnp.where(below, mid, lo), jnp.where(below, hi, mid)

    lo, hi = jax.lax.fori_loop(0, iterations, body, (jnp.zeros_like(v), jnp.full_like(v, np.pi)))
    return 0.5 * (lo + hi)


# compiled once (a jit made inside each call was traced again at every timed call): with the
# package's own compiler options (`bhlut.jit`), as the solver is, and with plain `jax.jit`
_SHOOTERS = {k: j(_shooter_impl, static_argnames=("order", "steps", "iterations"))
             for k, j in (("bisection shooter", _package_jit),
                          ("bisection shooter, plain jax.jit", jax.jit))}


def speed_cases():
    """{case: (package -> a function that solves the case, blocking)} of the speed table."""
    cases = {}
    for dtype in ("float32", "float64"):
        for name, (v, p, t) in speed_inputs().items():
            for order in (1, 2):
                cases[f"solve {name} order {order}{_DTYPE_LABEL[dtype]}"] = (
                    lambda pkg, v=v, p=p, t=t, order=order, dtype=dtype:
                    pkg.solve(v, p, t, order, dtype=dtype).psi.block_until_ready())
    return cases


def shooter_cases():
    """{case: a function that runs the shooter on its 20,000 rays, blocking}."""
    v, p, t = (a[:20_000] for a in speed_inputs()["uniform"])
    return {f"{kind} uniform order 1":
            lambda kind=kind: jax.block_until_ready(bisection_shooter(v, p, t, 1, kind=kind))
            for kind in _SHOOTERS}


def speed(rounds=SPEED_ROUNDS, packages=(bhlut,)):
    """[{case: solves per second} a package], each the best of `rounds` calls after one that
    compiles, the packages (default: the importable bhlut; others from `package_at`) taking
    turns call by call, so that they share the machine's drift; the shooter's figures are
    the same in each."""
    cases, shooters = speed_cases(), shooter_cases()
    best = [dict.fromkeys([*cases, *shooters], np.inf) for _ in packages]
    for k in range(rounds + 1):   # the first round compiles
        for case, fn in cases.items():
            for pkg, b in zip(packages, best):
                t0 = time.perf_counter()
                fn(pkg)
                if k:
                    b[case] = min(b[case], time.perf_counter() - t0)
        for case, fn in shooters.items():
            t0 = time.perf_counter()
            fn()
            if k:
                for b in best:
                    b[case] = min(b[case], time.perf_counter() - t0)
    n = {**dict.fromkeys(cases, SPEED_N), **dict.fromkeys(shooters, 20_000)}
    return [{case: n[case] / secs for case, secs in b.items()} for b in best]


# the case names' dtype suffix (float32, the targets' dtype, unlabelled)
_DTYPE_LABEL = {"float32": "", "float64": ", float64"}


def speed_errors():
    """{case: worst psi and gamma error (deg) and d error (relative)} of the float32 solve on
    the speed sets against the float64 solver (64 steps: the float32 arithmetic's share)."""
    out = {}
    for name, (v, p, t) in speed_inputs().items():
        for order in (1, 2):
            ref = bhlut.solve(v, p, t, order, dtype="float64")
            sol = bhlut.solve(v, p, t, order)
            d_rel = np.abs(np.asarray(sol.d, float) - np.asarray(ref.d)) / np.asarray(ref.d)
            out[f"solve {name} order {order}"] = dict(
                psi_err_deg=max_abs_deg(sol.psi, ref.psi),
                gamma_err_deg=max_abs_deg(sol.gamma, ref.gamma),
                d_err_rel=float(np.max(d_rel)))
    return out


def package_at(rev: str):
    """The package as it was at git revision `rev`, imported in this process beside the
    current one, under the name bhlut_at_<rev> (its modules import each other relatively)."""
    import importlib.util

    root = revision_checkout(rev) / "bhlut"
    name = f"bhlut_at_{rev}"
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(
            name, root / "__init__.py", submodule_search_locations=[str(root)])
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        spec.loader.exec_module(module)
    return sys.modules[name]


def speed_table(baseline: str, rounds=SPEED_ROUNDS):
    """Current and `baseline` code timed alternately, call by call, in this process (`speed`),
    each case's best of `rounds`. (A baseline timed in a fresh process a round, one call after
    compiling, comes out 1.6-2x slower than itself warm in this process; and alternating
    whole sets of cases is not enough: the machine's speed drifts within a run.)"""
    import json

    cur, base = speed(rounds, (bhlut, package_at(baseline)))
    shooter = cur["bisection shooter uniform order 1"]
    plain = cur["bisection shooter, plain jax.jit uniform order 1"]
    errs = speed_errors()
    rows = [dict(case=k, solves_per_s=cur[k], baseline_solves_per_s=base.get(k),
                 vs_shooter=cur[k] / shooter, vs_plain_jit_shooter=cur[k] / plain,
                 **errs.get(k, {})) for k in cur]
    print(json.dumps(rows, indent=1), flush=True)
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="fewer points and step counts")
    ap.add_argument("--baseline", default="HEAD",
                    help="git revision timed beside the current code")
    ap.add_argument("--speed-only", action="store_true", help="only the speed table")
    args = ap.parse_args(argv)
    speed_rows = speed_table(args.baseline)
    speed_md = ["## Speed", "",
                f"float32 (float64 where marked), 64 RK4 steps, {SPEED_N:,} rays a batch, best "
                f"of {SPEED_ROUNDS} calls after one that compiles; baseline: "
                f"the package at `{args.baseline}`, imported beside the current one and timed "
                "alternately with it, call by call, in the same process.", "",
                "The bisection shooter is compiled as the solver is (`bhlut.jit`) and, in "
                "the last column, with plain `jax.jit`; both use the package's RK4.", "",
                "| case | solves/s | baseline solves/s | x bisection shooter | "
                "x shooter (plain jax.jit) | "
                "max psi / gamma err (deg), d err (rel) against float64 |",
                "|---|---|---|---|---|---|"]
    for r in speed_rows:
        b = r["baseline_solves_per_s"]
        err = (f"{r['psi_err_deg']:.1e} / {r['gamma_err_deg']:.1e}, {r['d_err_rel']:.1e}"
               if "psi_err_deg" in r else "-")
        speed_md.append(f"| {r['case']} | {r['solves_per_s']:,.0f} | "
                        f"{'-' if b is None else f'{b:,.0f}'} | {r['vs_shooter']:.1f} | "
                        f"{r['vs_plain_jit_shooter']:.1f} | {err} |")
    speed_md.append("")
    if args.speed_only:
        write("bvp_speed", {"baseline": args.baseline, "rows": speed_rows}, "\n".join(
            ["# BVP solver speed", ""] + speed_md[2:] + [
                "Reproduce: `.venv/bin/python benchmarks/bvp.py --speed-only`", ""]))
        return
    n_ref = 2000 if args.quick else 10000
    n_time = 50_000 if args.quick else 200_000
    steps_list = [16, 64] if args.quick else [16, 32, 64, 128, 256, 512]
    V, P, T = domain_points(n_ref, n_ref, seed=11)
    rng = np.random.default_rng(12)
    tv, tp = rng.uniform(1.0 + 1e-3, 1000.0, (2, n_time))
    tt = rng.uniform(0, np.pi, n_time)
    rows = []
    truth = {}
    for order in (1, 2):
        truth["float32", order] = truth["float64", order] = reference_psi(V, P, T, order)
    for dtype in ("float32", "float64"):
        for order in (1, 2):
            for steps in steps_list:
                sol = bhlut.solve(V, P, T, order, steps=steps, dtype=dtype)
                err = np.degrees(np.abs(np.asarray(sol.psi, float) - truth[dtype, order]))
                bhlut.solve(tv[:1000], tp[:1000], tt[:1000], order, steps=steps, dtype=dtype)
                times = []
                for _ in range(3):
                    t0 = time.perf_counter()
                    s = bhlut.solve(tv, tp, tt, order, steps=steps, dtype=dtype)
                    s.psi.block_until_ready()
                    times.append(time.perf_counter() - t0)
                row = dict(dtype=dtype, order=order, steps=steps,
                           solves_per_s=n_time / min(times),
                           max_err_deg=float(err.max()), mean_err_deg=float(err.mean()),
                           non_converged=int(np.sum(~np.asarray(sol.converged))),
                           non_finite=int(sum(np.sum(~np.isfinite(np.asarray(x, float)))
                                              for x in sol[:4])))
                rows.append(row)
                print(row, flush=True)
    md = ["# BVP solver: run time against psi error", "",
          f"Reference points: {len(V)} (closed form, Carlson R_F); timing on {n_time} points, "
          "best of 3. Machine and versions in bvp.json.", "",
          "| dtype | order | RK4 steps | solves/s | max err (deg) | mean err (deg) | "
          "non-converged | non-finite |", "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        md.append(f"| {r['dtype']} | {r['order']} | {r['steps']} | {r['solves_per_s']:,.0f} | "
                  f"{r['max_err_deg']:.2e} | {r['mean_err_deg']:.2e} | {r['non_converged']} | "
                  f"{r['non_finite']} |")
    md += ["", *speed_md, "![run time against error](bvp.png)", "",
           "Reproduce: `.venv/bin/python benchmarks/bvp.py`", ""]
    write("bvp", {"n_reference": int(len(V)), "n_timing": n_time, "rows": rows,
                  "speed": {"baseline": args.baseline, "rows": speed_rows}}, "\n".join(md))
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    for dtype, mk in (("float32", "o"), ("float64", "s")):
        for order, ls in ((1, "-"), (2, "--")):
            rs = [r for r in rows if r["dtype"] == dtype and r["order"] == order]
            ax.loglog([r["solves_per_s"] for r in rs], [r["max_err_deg"] for r in rs], ls,
                      marker=mk, label=f"{dtype}, order {order}")
            for r in rs:
                ax.annotate(str(r["steps"]), (r["solves_per_s"], r["max_err_deg"]), fontsize=7)
    ax.axhline(1e-4, color="gray", lw=0.8)
    ax.axhline(1e-7, color="gray", lw=0.8, ls=":")
    ax.set_xlabel("solves per second (2-core CPU)")
    ax.set_ylabel("max |psi error| (deg)")
    ax.set_title("bhlut.solve: run time against error (labels: RK4 steps)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(RESULTS / "bvp.png", dpi=120)


if __name__ == "__main__":
    main()
