"""The `bhlut` command line: a thin layer over library functions."""

from __future__ import annotations

import argparse
import json
import math
import sys


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit status 2, no traceback
        self.exit(2, f"bhlut: error: {message}\n")


def _cmd_solve(args) -> int:
    from .bvp import solve

    theta = math.radians(args.theta_deg)
    sol = solve(args.v, args.p, theta, order=args.order, dtype=args.dtype, steps=args.steps)
    out = {
        "v": args.v, "p": args.p, "theta_deg": args.theta_deg, "order": args.order,
        "psi_deg": math.degrees(float(sol.psi)), "gamma_deg": math.degrees(float(sol.gamma)),
        "d": float(sol.d), "e": float(sol.e), "converged": bool(sol.converged),
    }
    print(json.dumps(out, indent=2))
    return 0 if out["converged"] else 1


def _cmd_demo(args) -> int:
    import numpy as np

    from .bvp import solve

    print("bhlut demo: rays from a viewer at v = 10 to vertices at p = 10 (units a = 1)")
    print(f"{'theta_deg':>10} {'order':>5} {'psi_deg':>12} {'gamma_deg':>12} {'d':>10} {'e':>8}")
    theta = np.radians(np.array([0.0, 30.0, 60.0, 90.0, 120.0, 150.0, 180.0]))
    for order in (1, 2):
        sol = solve(10.0, 10.0, theta, order=order)
        for i, t in enumerate(theta):
            print(f"{math.degrees(t):10.1f} {order:5d} {math.degrees(float(sol.psi[i])):12.6f} "
                  f"{math.degrees(float(sol.gamma[i])):12.6f} {float(sol.d[i]):10.4f} "
                  f"{float(sol.e[i]):8.5f}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="bhlut", description="Black-hole lensing lookup tables for rasterization.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    s = sub.add_parser("solve", help="solve one viewer-vertex ray and print JSON")
    s.add_argument("v", type=float, help="viewer radius, in (1, 1000] (units a = 1)")
    s.add_argument("p", type=float, help="vertex radius, in (1, 1000]")
    s.add_argument("theta_deg", type=float, help="angle VOP in degrees, in [0, 180]")
    s.add_argument("--order", type=int, choices=(1, 2), default=1,
                   help="1: primary ray (sweeps theta), 2: secondary (sweeps 360 - theta)")
    s.add_argument("--dtype", choices=("float32", "float64"), default="float64")
    s.add_argument("--steps", type=int, default=256, help="RK4 steps per ray")
    s.set_defaults(func=_cmd_solve)
    d = sub.add_parser("demo", help="solve and print a few rays")
    d.set_defaults(func=_cmd_demo)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "steps", 1) < 1:
        parser.error(f"--steps must be at least 1, got {args.steps}")
    if args.command == "solve" and not (0.0 <= args.theta_deg <= 180.0):
        parser.error(f"THETA_DEG must be in [0, 180], got {args.theta_deg:g}")
    try:
        return args.func(args)
    except ValueError as exc:
        parser.error(str(exc))
    return 2


if __name__ == "__main__":
    sys.exit(main())
