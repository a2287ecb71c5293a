"""Where a table's error sits: a heat map of the held-out max psi error over (p, theta).

For a few viewer distances of a layer's viewer range (log-spaced in v - 1; the one radius of a
viewer slice), `error_map` draws held-out samples (`accuracy.HELD_OUT_SEED`, never seen by an
optimiser: p log-uniform over the vertex range, theta uniform), measures each sample's |psi
error| of the real lookup (`Table.sample`) against the float64 solver, and shows the max error
of each (log p, theta) bin as a heat map (log colour scale, one scale for all panels), the worst
samples marked. The vertex range is the table's recorded scene domain (`info["domain"]`) when it
has one, else the viewer range's own radii widened to the whole table (1.001 to 1000).
"""

from __future__ import annotations

import numpy as np

from .atomic import atomic_write
from .accuracy import HELD_OUT_SEED, psi_errors

P_FULL = (1.001, 1000.0)
BINS = (48, 36)          # (log p, theta) bins of a panel
WORST = 5                # worst samples marked a panel


def distances(viewer, k: int = 4) -> np.ndarray:
    """k viewer distances of a viewer range (log-spaced in v - 1; one for a single radius)."""
    lo, hi = (float(x) for x in viewer)
    if hi <= lo:
        return np.array([lo])
    return 1.0 + np.geomspace(lo - 1.0, hi - 1.0, k)


def vertex_range(table) -> tuple:
    """The vertex radii a table is meant for (its scene domain's, else the whole table's)."""
    dom = (table.info or {}).get("domain") or {}
    if "vertex" in dom:
        lo, hi = (float(x) for x in dom["vertex"])
        return max(lo, P_FULL[0]), min(hi, P_FULL[1])
    return P_FULL


def panel_errors(table, order: int, v: float, p_range: tuple, n: int, seed: int = HELD_OUT_SEED):
    """(p, theta, |psi error| deg) of n held-out samples at viewer distance v."""
    rng = np.random.default_rng([seed, order, int(round(v * 1e6))])
    p = np.exp(rng.uniform(np.log(p_range[0]), np.log(p_range[1]), n))
    theta = rng.uniform(0.0, np.pi, n)
    return p, theta, psi_errors(table, order, np.full(n, float(v)), p, theta)


def binned_max(p, theta, err, p_range, bins=BINS) -> np.ndarray:
    """Max error of each (log p, theta) bin, shape bins (NaN where a bin has no sample)."""
    lp = np.log(p)
    i = np.clip(((lp - np.log(p_range[0])) / (np.log(p_range[1]) - np.log(p_range[0]))
                 * bins[0]).astype(int), 0, bins[0] - 1)
    j = np.clip((theta / np.pi * bins[1]).astype(int), 0, bins[1] - 1)
    out = np.full(bins, -np.inf)
    np.maximum.at(out, (i, j), err)
    return np.where(np.isfinite(out), out, np.nan)


def error_map(table, orders, path, *, samples: int = 40_000, k: int = 4) -> list:
    """Write the heat map of the held-out max psi error of each of `orders` (a row each) to
    `path` (PNG); returns per order {"order", "panels": [{"v", "psi_max_deg", "worst":
    [(p, theta, err), ...]}]}."""
    from matplotlib.colors import LogNorm
    from matplotlib.figure import Figure   # (no pyplot: no global backend)

    p_range = vertex_range(table)
    rows = []
    for order in orders:
        panels = []
        for v in distances(table.layer(order).viewer, k):
            p, theta, err = panel_errors(table, order, float(v), p_range, samples)
            worst = np.argsort(err)[-WORST:][::-1]
            panels.append({"v": float(v), "psi_max_deg": float(err.max()),
                           "grid": binned_max(p, theta, err, p_range),
                           "worst": [(float(p[i]), float(theta[i]), float(err[i]))
                                     for i in worst]})
        rows.append({"order": order, "panels": panels})
    cols = max(len(r["panels"]) for r in rows)
    fig = Figure(figsize=(3.4 * cols + 1.4, 3.1 * len(rows) + 0.5), layout="constrained")
    axes = fig.subplots(len(rows), cols, squeeze=False)
    extent = (np.log10(p_range[0]), np.log10(p_range[1]), 0.0, 180.0)
    for row, ax_row in zip(rows, axes):
        lay = table.layer(row["order"])
        top = max(pn["psi_max_deg"] for pn in row["panels"])
        norm = LogNorm(vmin=max(top * 1e-4, 1e-9), vmax=max(top, 1e-8))
        for ax, pn in zip(ax_row, row["panels"]):
            im = ax.imshow(np.clip(pn["grid"].T, norm.vmin, None), origin="lower",
                           aspect="auto", extent=extent, norm=norm, cmap="magma")
            wp, wt, _ = zip(*pn["worst"])
            ax.plot(np.log10(wp), np.degrees(wt), "c+", ms=9, mew=1.5, label="worst")
            ax.set_title(f"order {row['order']}, v = {pn['v']:.4g}: max "
                         f"{pn['psi_max_deg']:.3g} deg", fontsize=9)
            ax.set_xlabel("log10 p")
        for ax in ax_row[len(row["panels"]):]:
            ax.axis("off")
        ax_row[0].set_ylabel(f"theta (deg); {lay.shape} {tuple(lay.grid)}", fontsize=8)
        ax_row[0].legend(loc="upper right", fontsize=7)
        fig.colorbar(im, ax=ax_row.tolist(), label="max |psi error| (deg)")
    fig.suptitle(f"held-out max psi error by (p, theta) bin ({samples:,} samples a panel, "
                 f"seed {HELD_OUT_SEED})", fontsize=10)
    atomic_write(path, lambda f: fig.savefig(f, format="png", dpi=100))
    for row in rows:
        for pn in row["panels"]:
            del pn["grid"]
    return rows
