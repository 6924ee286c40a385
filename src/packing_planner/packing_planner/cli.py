"""`packing`: command-line entry point of the suite.

Subcommands: objects, plan, benchmark, bench-kernels, demo.
"""
from __future__ import annotations

import argparse
import json
import logging
import sys
from pathlib import Path

from packing_sim.config import BoxSpec
from packing_sim.object_model import MeshError
from packing_sim.mesh_sources import ObjectSourceError

from packing_sim.config import ConfigError, PackingConfig, load_config
from .methods import UnknownMethodError

LOG = logging.getLogger("packing")
DEFAULT_METHODS = "random,bbox-hm,packit,stable-hm"
DEMO_METHOD = "stable-hm"


def _config(args: argparse.Namespace) -> PackingConfig:
    config = load_config(args.config)
    if getattr(args, "resolution", None):
        box = config.box
        config = config.replace(box=BoxSpec(box.length, box.width, box.height, args.resolution))
    return config


def _add_common(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", help="YAML config (default: built-in defaults = config/packing.yaml)")
    parser.add_argument("--objects", help="folder of OBJ/STL/PLY meshes (searched recursively) instead of the pool")
    parser.add_argument("--mesh-scale", type=float, default=1.0, help="factor to metres (0.001 for mm files)")
    parser.add_argument("--workers", type=int, default=2, help="worker processes")
    parser.add_argument("--resolution", type=int, choices=(100, 200, 400), help="box heightmap resolution")


def cmd_objects(args: argparse.Namespace) -> int:
    from packing_sim.object_sets import pool_table

    from .cases import load_set

    pool, models = load_set(_config(args), args.set, args.objects, args.mesh_scale, args.workers, progress=True)
    print(pool_table(models))
    easy = sum(m.difficulty == "easy" for m in pool.models)
    print(f"\n{len(models)} objects in set {args.set!r} ({easy} easy, {len(pool.models) - easy} hard in the pool)")
    for error in pool.errors:
        print(f"skipped: {error}")
    return 0


def cmd_plan(args: argparse.Namespace) -> int:
    from .cases import load_set, prepare_case
    from .planning import plan_case, write_plan_json, write_plan_png

    config = _config(args)
    _pool, models = load_set(config, args.set, args.objects, args.mesh_scale, args.workers)
    case = prepare_case(config, models, args.items, args.seed, workers=args.workers)
    result = plan_case(config, case, args.method, args.seed, args.set)
    try:
        json_path = write_plan_json(args.json, result.plan)
        png_path = write_plan_png(args.png, result, config) if args.png else None
    finally:
        result.simulator.close()
    m = result.plan.metrics
    print(
        f"{args.method}: packed {m.packed}/{args.items}, C={m.compactness:.3f} P={m.pyramidality:.3f} "
        f"S={m.stability:.3f} J={m.objective:.3f}, {m.latency_s:.3f} s/object"
    )
    print(f"plan written to {json_path.resolve()}")
    if png_path:
        print(f"picture written to {png_path.resolve()}")
    return 0


def cmd_benchmark(args: argparse.Namespace) -> int:
    from .benchmark import format_table, run_benchmark
    from .cases import load_set
    from .render import save_benchmark_png

    config = _config(args)
    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    _pool, models = load_set(config, args.set, args.objects, args.mesh_scale, args.workers)
    result = run_benchmark(
        config, models, args.set, args.cases, args.items, methods, args.seed, workers=args.workers
    )
    print(format_table(result["methods"]))
    json_path = Path(args.json)
    json_path.parent.mkdir(parents=True, exist_ok=True)
    json_path.write_text(json.dumps(result, indent=2))
    png_path = Path(args.png) if args.png else json_path.with_suffix(".png")
    title = f"{args.set} set, {args.cases} cases x {args.items} objects, seed {args.seed}"
    save_benchmark_png(png_path, result["methods"], title)
    print(f"results written to {json_path.resolve()} and {png_path.resolve()}")
    return 0


def cmd_bench_kernels(args: argparse.Namespace) -> int:
    from .kernel_bench import run_kernel_bench

    print(run_kernel_bench(_config(args), repeats=args.repeats))
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    out = Path(args.out)
    plan_args = argparse.Namespace(
        config=args.config, objects=None, mesh_scale=1.0, workers=args.workers, resolution=None,
        set="easy", items=50, seed=0, method=DEMO_METHOD, json=str(out / "plan.json"), png=str(out / "plan.png"),
    )
    return cmd_plan(plan_args)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="packing", description=__doc__.splitlines()[0])
    parser.add_argument("-v", "--verbose", action="store_true")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("objects", help="list the object pool or one set")
    p.add_argument("--set", default="all", choices=("easy", "hard", "all"))
    _add_common(p)
    p.set_defaults(func=cmd_objects)

    p = sub.add_parser("plan", help="plan one case and write plan JSON and PNG")
    p.add_argument("--set", default="easy", choices=("easy", "hard", "all"))
    p.add_argument("--items", type=int, default=50)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--method", default=DEMO_METHOD)
    p.add_argument("--json", default="plan.json")
    p.add_argument("--png", default="plan.png")
    _add_common(p)
    p.set_defaults(func=cmd_plan)

    p = sub.add_parser("benchmark", help="compare methods on seeded cases (the paper's tables)")
    p.add_argument("--set", default="easy", choices=("easy", "hard", "all"))
    p.add_argument("--cases", type=int, default=2)
    p.add_argument("--items", type=int, default=50)
    p.add_argument("--methods", default=DEFAULT_METHODS)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", default="benchmark.json")
    p.add_argument("--png", help="plot path (default: next to the JSON)")
    _add_common(p)
    p.set_defaults(func=cmd_benchmark)

    p = sub.add_parser("bench-kernels", help="time the heightmap, landing, HM and physics kernels")
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--config")
    p.add_argument("--resolution", type=int, choices=(100, 200, 400))
    p.set_defaults(func=cmd_bench_kernels)

    p = sub.add_parser("demo", help="plan one 50-object easy case with the best heuristic")
    p.add_argument("--out", default="out/demo")
    p.add_argument("--config")
    p.add_argument("--workers", type=int, default=2)
    p.set_defaults(func=cmd_demo)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING, format="%(levelname)s %(message)s")
    try:
        return args.func(args)
    except (ConfigError, UnknownMethodError, ObjectSourceError, MeshError, ValueError) as err:
        print(f"packing {args.command}: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
