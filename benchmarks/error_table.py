"""Error-table benchmark: the paper's Table 2 reproduced with optimised meshes, and beaten.

For 4..512 MB (primary) and 4..32 MB (secondary, the paper's rows): split and density chosen to
minimise the max psi error (see bhlut/mesh_opt/error_table.py), errors over 5M samples of the
paper's protocol and of the log-uniform one, build and optimisation time per row. Writes
benchmarks/results/error_table.{json,md,png} and, on a full run, the shipped meshes
bhlut/data/meshes.json. Usage: python benchmarks/error_table.py [--quick] [--orders 2]
(--orders reruns those orders only and keeps the other orders' rows, meshes and run time from
the existing results, saying so in the .md).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bhlut.mesh_opt import error_table as et  # noqa: E402
from common import RESULTS, write  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="4 and 8 MB, 200k samples")
    ap.add_argument("--orders", default="1,2", help="orders to run (others kept), e.g. 2")
    args = ap.parse_args(argv)
    orders = tuple(int(o) for o in args.orders.split(","))
    name = "error_table_quick" if args.quick else "error_table"
    kept, seconds = [], {}
    if set(orders) != {1, 2}:
        old = json.loads((RESULTS / f"{name}.json").read_text())
        kept = [r for r in old["rows"] if r["order"] not in orders]
        seconds = {int(k): v for k, v in old.get("order_seconds", {}).items()
                   if int(k) not in orders}
    for order in orders:
        t0 = time.perf_counter()
        if args.quick:
            rows = et.run((4, 8), (order,), n_eval=200_000, n_opt=200_000, progress=False)
        else:
            rows = et.run(orders=(order,), progress=False)
        seconds[order] = time.perf_counter() - t0
        kept += rows
    rows = sorted(kept, key=lambda r: (r["order"], r["memory_mb"]))
    total = sum(seconds.values())
    md = et.markdown(rows, "Error table (Table 2)") + "\n" + "; ".join(
        f"order {o}: {seconds[o] / 60:.1f} min" for o in sorted(seconds)) + \
        f" (whole run {total / 60:.1f} min)" + (
            f"; rerun now: orders {list(orders)}, the other rows kept from the previous run"
            if set(orders) != {1, 2} else "") + ".\n"
    write(name, {"rows": rows, "total_seconds": total,
                 "order_seconds": {str(o): s for o, s in seconds.items()}}, md)
    et.plot(rows, RESULTS / f"{name}.png")
    if not args.quick:
        path = Path(__file__).resolve().parent.parent / "bhlut" / "data" / "meshes.json"
        path.write_text(json.dumps(et.shipped_meshes(rows), indent=1) + "\n")
    print(md)


if __name__ == "__main__":
    main()
