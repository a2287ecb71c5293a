"""The `bhlut solve` command: one ray solved and printed as JSON (Schwarzschild, or Kerr with
--spin)."""

from __future__ import annotations

import json
import math


def cmd_solve(args) -> int:
    """`bhlut solve`: the ray of one viewer and vertex; exit status 1 if it did not converge."""
    if args.spin is not None:
        return _solve_kerr(args)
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


def _solve_kerr(args) -> int:
    """`bhlut solve --spin`: V is the ZAMO's radius, P the vertex's, THETA_DEG the vertex's
    polar angle from the spin axis (the observer's and the azimuth are options)."""
    from .kerr_bvp import solve_kerr

    sol = solve_kerr(args.spin, args.v, math.radians(args.observer_theta), args.p,
                     math.radians(args.theta_deg), math.radians(args.dphi), order=args.order,
                     dtype=args.dtype, steps=args.steps)
    out = {"spin": args.spin, "r_o": args.v, "theta_o_deg": args.observer_theta, "r": args.p,
           "theta_deg": args.theta_deg, "dphi_deg": args.dphi, "order": args.order,
           "psi_deg": math.degrees(float(sol.psi)), "xi_deg": math.degrees(float(sol.xi)),
           "direction": [float(x) for x in sol.direction],
           **{k: float(getattr(sol, f)) for k, f in (("time", "time"), ("L", "L"), ("Q", "Q"),
              ("dr_dlambda", "ur"), ("dtheta_dlambda", "uth"), ("e_obs", "e_obs"))},
           "converged": bool(sol.converged)}
    print(json.dumps(out, indent=2))
    return 0 if out["converged"] else 1
