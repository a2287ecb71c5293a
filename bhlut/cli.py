"""The `bhlut` command line: a thin layer over library functions."""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys

from .atomic import check_target
from .parsing import is_power_of_two, parse_memory, parse_orders


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit status 2, no traceback
        self.exit(2, f"bhlut: error: {message}\n")


def _cmd_solve(args) -> int:
    from .cli_solve import cmd_solve

    return cmd_solve(args)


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
    from pathlib import Path

    from renderer.commands import demo_render

    demo_render(Path(args.out))
    return 0


def check_samples(n: int, option: str = "--samples") -> None:
    if n < 1000 or n > 5_000_000:
        raise ValueError(f"{option} must be in [1000, 5000000], got {n}")


def _check_has_objects(scene, path) -> None:
    if not scene.objects:
        raise ValueError(f"--scene {path}: the scene has no objects (the hole, its shadow and "
                         "the sky need no table)")


def _cmd_export(args) -> int:
    from .accuracy import HELD_OUT_SEED, Box, evaluate
    from .builder import build_layers
    from .fileformat import save_table
    from .meshfile import resolve_mesh
    from .table import Layer

    memory = parse_memory(args.memory)
    orders = parse_orders(args.orders)
    if args.errors != 0:
        check_samples(args.errors, "--errors")
    _export_targets(args, orders)   # (before the build: unwritable paths fail now)
    protocol = "paper"
    if args.scene is not None:
        # a table for a scene's domain (bhlut.domain): a viewer slice for a static observer,
        # a slab over a moving one's radii; errors over the domain's samples
        from renderer import scene as scene_mod, scene_table

        from .domain import default_layers, scene_layers

        sc = scene_mod.load(args.scene)
        dom = scene_table.domain(sc, orders=orders)
        _check_has_objects(sc, args.scene)
        layers = scene_layers(default_layers(memory, dom.orders), dom)
        if args.mesh is not None:   # a mesh tuned for the scene (bhlut optimize --scene)
            from .meshfile import load_mesh

            mparams, mgrid, morder = load_mesh(args.mesh)
            for i, lay in enumerate(layers):
                if morder in (None, lay.order):
                    grid = mgrid if mgrid is not None and mgrid.bytes == memory else lay.grid
                    layers[i] = dataclasses.replace(lay, grid=grid, params=mparams)
        protocol = Box(dom.viewer, dom.vertex)
        orders = dom.orders
        if not args.quiet:
            print(f"scene {args.scene}: domain {protocol}, orders {list(orders)}",
                  file=sys.stderr)
    else:
        layers = []
        for order in orders:
            # (a mesh file of one order leaves the other order its default mesh)
            grid, params, source = resolve_mesh(memory, order, mesh_file=args.mesh,
                                                other_order="default")
            if not args.quiet:
                print(f"order {order}: grid {tuple(grid)}, mesh from {source}", file=sys.stderr)
            layers.append(Layer.of(order, grid, params))
    table = build_layers(layers, steps=args.steps, progress=not args.quiet)
    if args.scene is not None:   # the scene's domain, shown by `inspect` and its error map
        table.info["domain"] = dom.describe()
    if args.errors:
        # held out (a seed no optimiser saw), then raised by a local ascent from the worst 32
        table.info["errors"] = [evaluate(table, protocol, args.errors, o, seed=HELD_OUT_SEED,
                                         progress=not args.quiet, ascend_from=32)
                                for o in orders]
    import jax

    if jax.process_index() != 0:   # under BHLUT_COORDINATOR: the file is written once
        return 0
    if args.format != "bhlut":
        from .engine_formats import write

        written = write(table, args.out, args.format, "float16" if args.half else "float32")
        print(f"wrote {', '.join(map(str, written))}")
        return 0
    path = save_table(table, args.out)
    print(f"wrote {path} ({path.stat().st_size / 2**20:.1f} MiB): orders {orders}, "
          f"{table.shape} table, grids {[tuple(table.mesh(o)[0]) for o in orders]}, built in "
          f"{table.info['build_seconds']:.1f} s")
    for e in table.info.get("errors") or []:
        print(f"  order {e['order']}: psi max {e['psi_max_deg']:.4g} deg held out, "
              f"{e['psi_max_ascended_deg']:.4g} deg ascended, mean {e['psi_mean_deg']:.4g} deg "
              f"({e['samples']} samples, {e['protocol']} protocol, seed {e['seed']})")
    return 0


def _export_targets(args, orders) -> list:
    """The files `export` writes (each checked writable): the .bhlut file, or the engine
    format's files of the stem --out (`bhlut.engine_formats`)."""
    if args.format == "bhlut":
        return [check_target(args.out)]
    from .engine_formats import paths

    return [check_target(p) for p in paths(args.out, args.format, orders,
                                           "float16" if args.half else "float32")]


def _cmd_optimize(args) -> int:
    from pathlib import Path

    from .meshfile import resolve_mesh, save_mesh

    memory = parse_memory(args.memory)
    check_samples(args.samples)
    if args.iterations < 1:
        raise ValueError(f"--iterations must be at least 1, got {args.iterations}")
    out = Path(args.out)
    if out.suffix.lower() != ".json":
        raise ValueError(f"--out must be a .json file, got {args.out!r}")
    for path in (out, out.with_suffix(".png"), out.with_suffix(".error-map.png")):
        check_target(path)
    grid, params, source = resolve_mesh(memory, args.order, mesh_file=args.start,
                                        split=args.split)

    from . import accuracy
    from .mesh import FULL_VIEWER
    from .mesh_opt import optimize

    viewer, protocol = FULL_VIEWER, "paper"
    if args.scene is not None:
        # the mesh of a moving observer's scene table: a slab over its radii, tuned on
        # samples of its domain (bhlut.domain)
        from renderer import scene as scene_mod, scene_table

        from .domain import scene_layers
        from .table import Layer

        sc = scene_mod.load(args.scene)
        dom = scene_table.domain(sc, orders=(args.order,))
        _check_has_objects(sc, args.scene)
        if dom.static:
            raise ValueError(f"--scene {args.scene}: a static observer renders from a viewer "
                             "slice at its distance, which has no viewer axis to tune; "
                             "optimize takes a moving observer's scene")
        if args.order not in dom.orders:
            raise ValueError(f"--scene {args.scene}: order {args.order}'s images cannot reach "
                             "the screen, so its table is not built")
        lay = scene_layers([Layer.of(args.order, grid, params)], dom)[0]
        grid, params, viewer = lay.grid, lay.params, lay.viewer
        protocol = accuracy.Box(dom.viewer, dom.vertex)
    print(f"optimising the order-{args.order} mesh for {args.memory} (grid {tuple(grid)}, "
          f"viewer {viewer[0]:.4g}-{viewer[1]:.4g}), start: {source}; objective: max |psi "
          f"error| over {args.samples} samples ({protocol} protocol, seed 2014) through the "
          f"real lookup; {args.optimizer}", file=sys.stderr)
    v, p, theta = accuracy.samples(protocol, args.samples)
    data = (v, p, theta, accuracy.truth(protocol, args.samples, args.order)[:, 0])

    def log(e):
        print(f"  [{e['iter']:2d}] {e['kind']:>10}: max {e['psi_max_deg']:.5g} deg, mean "
              f"{e['psi_mean_deg']:.4g} deg ({e['seconds']:.1f} s)", file=sys.stderr, flush=True)

    res = optimize.optimize(grid, args.order, data, params, outer=args.iterations, log=log,
                            method=args.optimizer, viewer=viewer)
    doc = res.to_json()
    doc["objective"]["protocol"] = str(protocol)
    if viewer != FULL_VIEWER:
        doc["viewer"] = list(viewer)
    save_mesh(out, doc)
    png = out.with_suffix(".png")
    optimize.plot_history(res.history, png, f"order {args.order}, {args.memory}, {tuple(grid)}")
    # where the result's error sits, on held-out samples (the table's domain: the scene's)
    from .error_map import error_map

    emap = out.with_suffix(".error-map.png")
    if args.scene is not None:
        res.table.info["domain"] = dom.describe()
    error_map(res.table, (args.order,), emap, samples=min(args.samples, 40_000))
    print(f"wrote {out}, {png} and {emap}: max {res.max_deg:.5g} deg, mean "
          f"{res.mean_deg:.4g} deg ({res.seconds:.0f} s)")
    return 0


def _cmd_error_table(args) -> int:
    import json
    from pathlib import Path

    from .mesh_opt import error_table as et

    try:
        sizes = tuple(int(x) for x in args.sizes.split(",") if x.strip())
    except ValueError:
        raise ValueError(f"--sizes must be a list like 4,8,16, got {args.sizes!r}") from None
    if not sizes or not all(is_power_of_two(m) for m in sizes):
        raise ValueError(f"--sizes must be powers of two (MB), got {args.sizes!r}")
    orders = parse_orders(args.orders)
    check_samples(args.samples)
    out = Path(args.out)
    rows = et.run(sorted(sizes), orders, n_eval=args.samples,
                  n_opt=min(args.samples, 1_000_000), progress=False,
                  log=lambda s: print(s, file=sys.stderr, flush=True))
    out.mkdir(parents=True, exist_ok=True)
    (out / "error_table.json").write_text(json.dumps({"rows": rows}, indent=1) + "\n")
    md = et.markdown(rows)
    (out / "error_table.md").write_text(md)
    et.plot(rows, out / "error_table.png")
    (out / "meshes.json").write_text(json.dumps(et.shipped_meshes(rows), indent=1) + "\n")
    print(md)
    print(f"wrote {out}/error_table.{{json,md,png}} and {out}/meshes.json")
    return 0


def _cmd_render(args) -> int:
    from renderer.commands import cmd_render

    return cmd_render(args)


def _cmd_view(args) -> int:
    from renderer.commands import cmd_view

    return cmd_view(args)


def _cmd_inspect(args) -> int:
    from .fileformat import load_table, read_header

    if args.error_map is not None:
        if not str(args.error_map).lower().endswith(".png"):
            raise ValueError(f"--error-map must be a .png file, got {args.error_map!r}")
        check_samples(args.samples)
        check_target(args.error_map)
    table = load_table(args.file)  # validates size and checksum
    head, offset = read_header(args.file)
    head = {**head, "payload_offset": offset}
    print(json.dumps(head, indent=2))
    if args.error_map is not None:
        from .error_map import error_map

        rows = error_map(table, table.orders, args.error_map, samples=args.samples)
        for row in rows:
            for pn in row["panels"]:
                p, theta, err = pn["worst"][0]
                print(f"order {row['order']}, v = {pn['v']:.5g}: held-out max {err:.4g} deg "
                      f"at p = {p:.5g}, theta = {theta:.4g} rad", file=sys.stderr)
        print(f"wrote {args.error_map}", file=sys.stderr)
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="bhlut",
                     description="Black-hole lensing lookup tables for rasterization.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    s = sub.add_parser("solve", help="solve one viewer-vertex ray and print JSON")
    s.add_argument("v", type=float, help="viewer radius, in (1, 1000] (units a = 1)")
    s.add_argument("p", type=float, help="vertex radius, in (1, 1000]")
    s.add_argument("theta_deg", type=float, help="angle VOP in degrees, in [0, 180]")
    s.add_argument("--order", type=int, choices=(1, 2), default=1,
                   help="1: primary ray (sweeps theta), 2: secondary (sweeps 360 - theta)")
    s.add_argument("--dtype", choices=("float32", "float64"), default="float64")
    s.add_argument("--steps", type=int, default=256, help="RK4 steps per ray")
    s.add_argument("--spin", type=float, default=None, metavar="CHI",
                   help="the hole's spin chi = J/M^2 in [0, 0.999] (default: none, "
                   "Schwarzschild): V is then a ZAMO's radius, P the vertex's radius and "
                   "THETA_DEG its polar angle from the spin axis")
    s.add_argument("--observer-theta", type=float, default=90.0, metavar="DEG",
                   help="with --spin: the observer's polar angle from the spin axis "
                   "(default 90, the equatorial plane)")
    s.add_argument("--dphi", type=float, default=180.0, metavar="DEG",
                   help="with --spin: the vertex's azimuth from the observer's about the spin "
                   "axis (default 180, the far side)")
    s.set_defaults(func=_cmd_solve)
    e = sub.add_parser("export", help="build a lookup table and write it to a .bhlut file")
    e.add_argument("--memory", default="4MB", help="memory per order, e.g. 64MB (default 4MB)")
    e.add_argument("--orders", default="1,2", help="ray orders, e.g. 1,2 (default)")
    e.add_argument("--mesh", default=None, help="mesh.json with density parameters (and grid); "
                   "default: the shipped optimised mesh for the memory and order")
    e.add_argument("--steps", type=int, default=64, help="RK4 steps per ray (default 64)")
    e.add_argument("--errors", type=int, default=100_000,
                   help="held-out samples to measure at export (paper protocol, or the "
                   "scene's domain; 0: none)")
    e.add_argument("--scene", default=None, help="a table for this scene's domain only (a "
                   "viewer slice for a static observer, a slab over a moving one's radii)")
    e.add_argument("--quiet", action="store_true", help="no progress bars")
    e.add_argument("--format", choices=("bhlut", "ktx2", "exr", "raw"), default="bhlut",
                   help="bhlut (default), or for engines: ktx2 / exr / raw files of the stem --out")
    e.add_argument("--half", action="store_true", help="float16 texels (ktx2, exr, raw)")
    e.add_argument("--out", required=True, help="output file (the stem of an engine format's)")
    e.set_defaults(func=_cmd_export)
    o = sub.add_parser("optimize", help="optimise the mesh density for a memory and order")
    o.add_argument("--memory", default="4MB", help="memory per order, e.g. 64MB (default 4MB)")
    o.add_argument("--order", type=int, choices=(1, 2), default=1, help="ray order (default 1)")
    o.add_argument("--split", default=None, help="grid NVxNUxNT (default: the shipped mesh's)")
    o.add_argument("--start", default=None, help="mesh.json to start from (default: shipped)")
    o.add_argument("--samples", type=int, default=1_000_000,
                   help="paper-protocol samples of the objective (default 1000000)")
    o.add_argument("--iterations", type=int, default=6, help="table builds at most (default 6)")
    o.add_argument("--optimizer", choices=("bfgs", "lbfgsb"), default="bfgs",
                   help="the surrogate's minimiser: optimistix BFGS in logistic/log variables "
                   "(default) or jaxopt's box-constrained L-BFGS-B")
    o.add_argument("--scene", default=None, help="tune the mesh of this scene's table (a "
                   "moving observer's slab) on samples of its domain")
    o.add_argument("--out", required=True, help="output mesh.json (a .png plot goes beside it)")
    o.set_defaults(func=_cmd_optimize)
    t = sub.add_parser("error-table", help="the paper's Table 2 with optimised meshes")
    t.add_argument("--sizes", default="4,8,16,32,64,128,256,512", help="memories in MB")
    t.add_argument("--orders", default="1,2", help="ray orders (secondary up to 32 MB)")
    t.add_argument("--samples", type=int, default=5_000_000, help="samples per protocol")
    t.add_argument("--out", default="error_table", help="output folder (default error_table/)")
    t.set_defaults(func=_cmd_error_table)
    i = sub.add_parser("inspect", help="print a table file's header")
    i.add_argument("file")
    i.add_argument("--error-map", default=None, metavar="PNG",
                   help="draw the held-out max psi error over (p, theta) at a few viewer "
                   "distances of the table's domain to this PNG")
    i.add_argument("--samples", type=int, default=40_000,
                   help="held-out samples a viewer distance of the error map (default 40000)")
    i.set_defaults(func=_cmd_inspect)
    r = sub.add_parser("render", help="render a scene (or a model file on the demo orbit) to "
                       "PNG, or an orbit to MP4")
    r.add_argument("scene", help="scene .toml/.json, a model file (obj, stl, ply, gltf, glb, "
                   "3ds) or a built-in model (apollo, shuttle, sphere)")
    r.add_argument("--out", required=True, help="frame.png, or orbit.mp4 with --frames N")
    r.add_argument("--frames", type=int, default=1, help="frames over one orbit (default 1)")
    r.add_argument("--fps", type=float, default=24.0, help="video frame rate (default 24)")
    r.add_argument("--time", type=float, default=0.0,
                   help="coordinate time of the (first) frame (default 0)")
    r.add_argument("--size", default=None, help="image size WxH (default: the scene's)")
    r.add_argument("--orders", default=None, help="ray orders drawn, e.g. 1 or 1,2")
    r.add_argument("--table", default=None, help=".bhlut table (default: the scene's, or the "
                   "cached default built on first use)")
    r.add_argument("--no-colour-shift", action="store_true", help="no red/blue shift")
    r.add_argument("--quiet", action="store_true", help="no progress bars")
    r.set_defaults(func=_cmd_render)
    w = sub.add_parser("view", help="show a scene in a window (needs a display)")
    w.add_argument("scene", help="as for render")
    w.add_argument("--size", default=None, help="window size WxH (default: the scene's)")
    w.add_argument("--orders", default=None, help="ray orders drawn, e.g. 1 or 1,2")
    w.add_argument("--table", default=None, help=".bhlut table")
    w.add_argument("--no-colour-shift", action="store_true", help="no red/blue shift")
    w.add_argument("--seconds-per-orbit", type=float, default=10.0,
                   help="wall-clock seconds the scene's animation takes (default 10)")
    w.add_argument("--keys", default=None, help="controls applied at the start, e.g. "
                   "left,left,in,pause (left right up down in out pause reset)")
    w.add_argument("--frames", type=int, default=None, help="quit after N frames")
    w.add_argument("--screenshot", default=None, help="write the window's picture after "
                   "--frames frames (default 1) to this PNG and quit")
    w.add_argument("--quiet", action="store_true", help="no progress bars")
    w.set_defaults(func=_cmd_view)
    d = sub.add_parser("demo", help="solve a few rays, build small tables, render the Apollo-like "
                       "model orbiting the hole to out/demo.png and out/demo.mp4")
    d.add_argument("--out", default="out", help="output folder (default out/)")
    d.set_defaults(func=_cmd_demo)
    return parser


def _distributed(parser) -> None:
    """Join JAX's multi-process runtime when BHLUT_COORDINATOR (host:port of process 0) is
    set, with BHLUT_PROCESSES and BHLUT_PROCESS_ID: `bhlut export` then builds each process's
    share of the table and process 0 writes the file."""
    import os

    coord = os.environ.get("BHLUT_COORDINATOR")
    if not coord:
        return
    try:
        n, i = int(os.environ["BHLUT_PROCESSES"]), int(os.environ["BHLUT_PROCESS_ID"])
    except (KeyError, ValueError):
        parser.error("BHLUT_COORDINATOR needs BHLUT_PROCESSES and BHLUT_PROCESS_ID "
                     "(whole numbers)")
    if not (n >= 1 and 0 <= i < n):
        parser.error(f"BHLUT_PROCESS_ID must be in [0, BHLUT_PROCESSES), got {i} of {n}")
    from .multiprocess import join

    join(coord, n, i)


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    _distributed(parser)
    if getattr(args, "steps", 1) < 1:
        parser.error(f"--steps must be at least 1, got {args.steps}")
    if args.command == "solve" and not (0.0 <= args.theta_deg <= 180.0):
        parser.error(f"THETA_DEG must be in [0, 180], got {args.theta_deg:g}")
    from .store import use_compilation_cache

    use_compilation_cache()
    try:
        return args.func(args)
    except ValueError as exc:
        parser.error(str(exc))
    except OSError as exc:   # a file the user named that cannot be read or written
        where = f"{exc.filename}: " if getattr(exc, "filename", None) else ""
        parser.error(f"{where}{exc.strerror or exc}")
    return 2


if __name__ == "__main__":
    sys.exit(main())
