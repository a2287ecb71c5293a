"""Shared sample sets and comparisons for the tests."""

import numpy as np

HORIZON_EDGE = 1.0 + 5e-4  # within 1e-3 of the horizon


def domain_points(n_log, n_uni, seed=0):
    """(v, p, theta) over the whole domain: log-uniform radii, uniform radii and the edges."""
    rng = np.random.default_rng(seed)
    lo, hi = np.log(1.0 + 1e-3), np.log(1000.0)
    v1, p1 = np.exp(rng.uniform(lo, hi, (2, n_log)))
    v2, p2 = rng.uniform(1.0 + 1e-3, 1000.0, (2, n_uni))
    t12 = rng.uniform(0, np.pi, n_log + n_uni)
    # edges: theta = 0 and pi, p = v, p or v next to the horizon or at 1000
    radii = np.array([HORIZON_EDGE, 1.001, 1.01, 1.5, 2.0, 10.0, 100.0, 999.0, 1000.0])
    thetas = np.array([0.0, 1e-6, 1e-3, 0.5, np.pi / 2, np.pi - 1e-3, np.pi])
    ve, pe, te = (a.ravel() for a in np.meshgrid(radii, radii, thetas, indexing="ij"))
    v = np.concatenate([v1, v2, ve])
    p = np.concatenate([p1, p2, pe])
    t = np.concatenate([t12, te])
    return v, p, t


def max_abs_deg(a, b):
    return float(np.degrees(np.max(np.abs(np.asarray(a, float) - np.asarray(b, float)))))


def run_main(argv, capsys):
    """(exit status, stdout, stderr) of the real `bhlut` entry point run in this process
    (`bhlut.cli.main`): argument and input errors need no subprocess and JAX import each."""
    import os

    from bhlut import cli

    # (main turns on JAX's persistent compilation cache in the cache folder: not for the test
    # session, whose compilations stay in memory and are shared by the tests)
    keep = os.environ.get("BHLUT_JAX_CACHE")
    os.environ["BHLUT_JAX_CACHE"] = "0"
    try:
        rc = cli.main([str(a) for a in argv])
    except SystemExit as exc:
        rc = exc.code
    finally:
        if keep is None:
            os.environ.pop("BHLUT_JAX_CACHE")
        else:
            os.environ["BHLUT_JAX_CACHE"] = keep
    out = capsys.readouterr()
    return rc, out.out, out.err
