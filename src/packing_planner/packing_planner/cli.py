"""`packing`: command-line entry point of the suite.

Subcommands: objects, plan, execute, benchmark, label, train, bench-kernels, demo; and for the ROS nodes:
bringup, call, send-goal, echo, bench-ros.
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

from packing_sim.config import ConfigError

from packing_planner.settings import PackingConfig, load_config
from packing_planner.policies.methods import (
    DEFAULT_METHOD,
    UnknownMethodError,
    method_factories,
    node_placements,
    node_sequences,
)

LOG = logging.getLogger("packing")
DEFAULT_METHODS = "random,bbox-hm,packit,stable-hm"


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


def _add_backend(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--backend", default="local", choices=("local", "ray"),
                        help="where the work runs: local worker processes (--workers) or a Ray cluster")
    parser.add_argument("--ray-address", help="the Ray cluster to join (default: $RAY_ADDRESS, else a local instance)")


def _load(config: PackingConfig, args: argparse.Namespace):
    """The set's models; every mesh left out is reported on stderr with its reason."""
    from packing_planner.evaluation.cases import load_set

    pool, models = load_set(config, args.set, args.objects, args.mesh_scale, args.workers, progress=True)
    for error in pool.errors:
        print(f"skipped mesh: {error}", file=sys.stderr)
    return pool, models


def cmd_objects(args: argparse.Namespace) -> int:
    from packing_sim.object_sets import pool_table

    pool, models = _load(_config(args), args)
    print(pool_table(models))
    shapes = sum(m.difficulty == "easy" for m in pool.models)
    easy = len(pool.subset("easy"))
    print(
        f"\n{len(models)} objects in set {args.set!r} (pool: {easy} easy, {len(pool.models) - shapes} hard, "
        f"{shapes - easy} easy shapes under pool.easy_min_volume in neither set)"
    )
    return 0


def cmd_plan(args: argparse.Namespace) -> int:
    from packing_planner.evaluation.cases import prepare_case
    from packing_planner.evaluation.planning import plan_case, write_plan_json, write_plan_png

    config = _config(args)
    method_factories(args.method, args.manager_checkpoint, args.worker_checkpoint)  # fail on a typo before any work
    _pool, models = _load(config, args)
    case = prepare_case(config, models, args.items, args.seed, workers=args.workers)
    result = plan_case(
        config, case, args.method, args.seed, args.set,
        sequence_checkpoint=args.manager_checkpoint, placement_checkpoint=args.worker_checkpoint,
        execute=args.execute,
    )
    try:
        json_path = write_plan_json(args.json, result.plan)
        png_path = write_plan_png(args.png, result, config) if args.png else None
    finally:
        result.simulator.close()
    if result.execution is not None:
        from packing_planner.evaluation.plan_execution import write_report

        summary = result.execution.summary()
        print(f"closed loop with the arm: {summary['reachable']} of {summary['placements']} reachable, "
              f"{summary['within_tolerance']} within tolerance; report written to "
              f"{write_report(args.exec_json, result.execution).resolve()}")
    m = result.plan.metrics
    print(
        f"{args.method}: packed {m.packed}/{args.items}, C={m.compactness:.3f} P={m.pyramidality:.3f} "
        f"S={m.stability:.3f} J={m.objective:.3f}, {m.latency_s:.3f} s/object"
    )
    print(f"plan written to {json_path.resolve()}")
    if png_path:
        print(f"picture written to {png_path.resolve()}")
    return 0


def cmd_execute(args: argparse.Namespace) -> int:
    from packing_planner.evaluation.cases import prepare_case
    from packing_planner.evaluation.plan_execution import check_case, execute_plan, read_plan, write_report

    config = _config(args)
    plan = read_plan(args.plan)
    args.set = plan["set_name"]
    _pool, models = _load(config, args)
    instances = check_case(plan, prepare_case(config, models, plan["items"], plan["seed"], workers=args.workers))

    def show(done) -> None:
        error = "" if done.position_error_m is None else (
            f", error {100 * done.position_error_m:.1f} cm / {done.angle_error_rad:.2f} rad")
        print(f"  step {done.step:2d} object {done.object_id:3d}: {'reachable' if done.reachable else 'UNREACHABLE'}"
              f"{error}, {'stable' if done.stable else 'not stable'}"
              f"{', collisions: ' + '; '.join(done.collisions) if done.collisions else ''} ({done.time_s:.1f} s)",
              flush=True)

    from packing_sim.arm import ArmError

    try:
        report = execute_plan(plan, instances, config, gif=args.gif, png=args.png, progress=show)
    except ArmError as err:
        print(f"packing execute: error: {err}", file=sys.stderr)
        return 2
    summary = report.summary()
    print(f"executed {summary['placements']} placements: {summary['reachable']} reachable, "
          f"{summary['within_tolerance']} within tolerance, {summary['collisions']} with collisions, "
          f"{summary['time_s']:.1f} s")
    print(f"report written to {write_report(args.json, report).resolve()}")
    for kind, path in (("GIF", args.gif), ("picture", args.png)):
        if path:
            print(f"{kind} written to {Path(path).resolve()}")
    return 0


def _write_benchmark(args: argparse.Namespace, result: dict, summary: dict, title: str, baseline: str | None) -> None:
    """The benchmark's (or ablation's) JSON at --json and its plot at --png (default: beside the JSON)."""
    from packing_planner.evaluation.render import save_benchmark_png

    json_path = Path(args.json)
    json_path.parent.mkdir(parents=True, exist_ok=True)
    json_path.write_text(json.dumps(result, indent=2))
    png_path = Path(args.png) if args.png else json_path.with_suffix(".png")
    save_benchmark_png(png_path, summary, title, result.get("paired"), baseline)
    print(f"results written to {json_path.resolve()} and {png_path.resolve()}")


def _ablation(args: argparse.Namespace, config: PackingConfig, models, methods: list[str]) -> int:
    """`packing benchmark --ablation NAME`: one benchmark of the single method per setting."""
    from packing_planner.evaluation.ablations import ablation_summary, format_ablation, run_ablation

    if len(methods) != 1:
        raise ValueError(f"--ablation runs one method over its settings; got {len(methods)} ({', '.join(methods)})")
    result = run_ablation(args.ablation, config, models, args.set, args.cases, args.items, methods[0], args.seed,
                          out=args.out, workers=args.workers, worker_checkpoint=args.worker_checkpoint,
                          manager_checkpoint=args.manager_checkpoint, backend=args.backend,
                          ray_address=args.ray_address, split=args.split)
    print(format_ablation(result))
    title = (f"ablation {args.ablation} of {methods[0]}: {args.set} set, {args.cases} cases x {args.items} objects, "
             f"seed {args.seed}")
    _write_benchmark(args, result, ablation_summary(result), title, result["reference"])
    return 0


def cmd_benchmark(args: argparse.Namespace) -> int:
    from packing_planner.evaluation.ablations import REFERENCES
    from packing_planner.evaluation.benchmark import check_methods, run_benchmark
    from packing_planner.evaluation.statistics import format_paired_table, format_table

    config = _config(args)
    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    check_methods(methods, args.baseline)
    if args.ablation and args.baseline:
        raise ValueError("--baseline does not apply to --ablation: every setting is paired with the ablation's "
                         f"reference setting ({'; '.join(REFERENCES.values())})")
    _pool, models = _load(config, args)
    if args.ablation:
        return _ablation(args, config, models, methods)
    result = run_benchmark(
        config, models, args.set, args.cases, args.items, methods, args.seed, workers=args.workers,
        baseline=args.baseline, out=args.out, worker_checkpoint=args.worker_checkpoint,
        manager_checkpoint=args.manager_checkpoint, backend=args.backend, ray_address=args.ray_address,
        split=args.split,
    )
    print(format_table(result["methods"]))
    if args.baseline:
        print()
        print(format_paired_table(result["paired"], args.baseline))
    title = f"{args.set} set, {args.cases} cases x {args.items} objects, seed {args.seed}"
    _write_benchmark(args, result, result["methods"], title, args.baseline)
    return 0


def cmd_label(args: argparse.Namespace) -> int:
    """Teacher-labelled states (placement or sequence) on training cases, as resumable shards."""
    from packing_planner.learning.labelling import Visitor, check_teacher, run_labelling

    config = _config(args)
    if args.stability_of:
        return _label_stability(args, config)
    if args.manager_checkpoint and not args.visit:
        raise ValueError("--manager-checkpoint is the visiting policy's (--visit sp); give --visit too")
    if args.worker_checkpoint and not args.visit_placement:
        raise ValueError("--worker-checkpoint is the visiting placement policy's (--visit-placement pp); "
                         "give --visit-placement too")
    if args.visit and args.visit_placement:
        raise ValueError("give one visiting policy: --visit (a sequence) or --visit-placement (a placement)")
    visitor = None
    if args.visit:
        visitor = Visitor.resolve(args.visit, args.manager_checkpoint)
    elif args.visit_placement:
        visitor = Visitor.resolve(args.visit_placement, args.worker_checkpoint, role="placement")
    check_teacher(args.teacher, visitor)
    _pool, models = _load(config, args)
    summary = run_labelling(config, models, args.set, args.cases, args.items, args.seed, args.teacher, args.out,
                            workers=args.workers, backend=args.backend, ray_address=args.ray_address,
                            visitor=visitor)
    visited = f", states visited by {summary['visit']}" if summary["visit"] else ""
    print(f"{summary['states']} labelled states from {summary['cases']} training cases{visited} in "
          f"{summary['folder']}")
    return 0


def _label_stability(args: argparse.Namespace, config: PackingConfig) -> int:
    """`packing label --stability-of METHOD`: the stability critic's labels (physics outcomes, no teacher)."""
    from packing_planner.learning.stability_labels import run_stability_labelling

    if args.visit or args.visit_placement or args.manager_checkpoint or args.worker_checkpoint:
        raise ValueError("--stability-of labels the method's own placements: give no --visit, --visit-placement "
                         "or checkpoint flags with it")
    _pool, models = _load(config, args)
    summary = run_stability_labelling(config, models, args.set, args.cases, args.items, args.seed, args.stability_of,
                                      args.out, checks=args.checks, workers=args.workers, backend=args.backend,
                                      ray_address=args.ray_address)
    print(f"{summary['labels']} tried placements ({summary['stable']} stable) from {summary['cases']} training "
          f"cases of {summary['method']} in {summary['folder']}")
    return 0


def cmd_train(args: argparse.Namespace) -> int:
    """Train a learned policy: distil a teacher (worker stage 1, manager) or Q-learning (worker-q, joint)."""
    from packing_sim.config import load_config as load_section

    if args.role == "critic":
        from packing_planner.learning.stability_training import TrainCriticConfig as TrainConfig
        from packing_planner.learning.stability_training import train_critic as train_function
    elif args.role == "manager":
        from packing_planner.learning.manager_training import TrainManagerConfig as TrainConfig
        from packing_planner.learning.manager_training import train_manager as train_function
    elif args.role in ("worker-q", "joint"):
        from packing_planner.learning.q_learning import TrainQConfig as TrainConfig
        from packing_planner.learning.q_learning import train_q as train_function
    else:
        from packing_planner.learning.distillation import TrainWorkerConfig as TrainConfig
        from packing_planner.learning.distillation import train_worker as train_function

    if args.config:
        train = load_section(args.config, TrainConfig)
    else:
        train = TrainConfig.joint() if args.role == "joint" else TrainConfig()
    if args.role in ("worker-q", "joint") and bool(train.manager_init) != (args.role == "joint"):
        print(f"error: {args.config}: `packing train joint` needs manager_init (the manager to start from), "
              "`packing train worker-q` none (the worker alone, in the bounding-box order)", file=sys.stderr)
        return 2
    config = load_config(args.packing_config)
    _pool, models = _load(config, argparse.Namespace(set="all", objects=args.objects, mesh_scale=args.mesh_scale,
                                                     workers=args.workers))
    last = train_function(train, config, models, resume=args.resume)
    if args.role in ("worker-q", "joint"):
        print(f"episode {last.get('episode')}: worker loss {last.get('train_loss')}, validation objects "
              f"{last.get('validation_objects')}, J {last.get('validation_objective')} (HM: "
              f"{last.get('hm_validation_objects')}, {last.get('hm_validation_objective')}); checkpoint, weights, "
              f"log.csv and curve.png in {train.out}")
        return 0
    if args.role == "critic":
        print(f"step {last.get('step')}: train loss {last.get('train_loss', float('nan')):.4f}, unstable placements "
              f"flagged {last.get('validation_recall', float('nan')):.2f} (precision "
              f"{last.get('validation_precision', float('nan')):.2f}); checkpoint, critic.pt, log.csv and curve.png "
              f"in {train.out}")
        return 0
    print(f"step {last.get('step')}: train loss {last.get('train_loss', float('nan')):.4f}, validation agreement "
          f"{last.get('validation_agreement', float('nan')):.3f}; checkpoint, log.csv and curve.png in {train.out}")
    return 0


def cmd_bench_kernels(args: argparse.Namespace) -> int:
    from packing_planner.evaluation.kernel_bench import run_kernel_bench

    print(run_kernel_bench(_config(args), repeats=args.repeats))
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    """Bring the nodes up, call /plan_packing, echo the placements, write plan.json and plan.png."""
    from packing_planner.ros.demo import run_ros_demo

    run_ros_demo(args.out, items=args.items, seed=args.seed, method=args.method, config_file=args.config)
    return 0


def _ros_errors(command):
    """Run a ROS subcommand; its BringupError/RosCliError become an error line and exit code 1."""
    from packing_planner.ros.bringup import BringupError
    from packing_planner.ros.client_tools import RosCliError

    def run(args: argparse.Namespace) -> int:
        try:
            return command(args)
        except (BringupError, RosCliError) as err:
            print(f"packing {args.command}: error: {err}", file=sys.stderr)
            return 1

    return run


def _case_spec(args: argparse.Namespace):
    from packing_sim.case_spec import CaseSpec

    return CaseSpec(
        object_names=tuple(args.objects or ()), object_set=args.set, items=args.items, seed=args.seed,
        mesh_paths=tuple(str(Path(p).resolve()) for p in args.mesh_paths or ()), mesh_scale=args.mesh_scale,
    )


def cmd_bringup(args: argparse.Namespace) -> int:
    from packing_planner.ros.bringup import run_bringup

    parameters = {}
    for item in args.param:
        if ":=" not in item:
            raise ValueError(f"-p {item!r}: write NAME:=VALUE, e.g. -p box.resolution:=100")
        name, value = item.split(":=", 1)
        parameters[name] = value
    for name, value in (("placement_policy", args.placement_policy), ("sequence_policy", args.sequence_policy),
                        ("call_timeout", args.call_timeout)):
        if value is not None:
            parameters[name] = str(value)
    return run_bringup(args.params, parameters, namespace=args.namespace, executor=args.executor)


def cmd_call(args: argparse.Namespace) -> int:
    from packing_planner.ros.client_tools import call_service

    return call_service(args.service, _case_spec(args), args.method, args.time_budget, args.timeout,
                        namespace=args.namespace, execute=args.execute)


def cmd_send_goal(args: argparse.Namespace) -> int:
    from packing_planner.ros.client_tools import send_goal

    return send_goal(_case_spec(args), args.method, args.time_budget, args.timeout, namespace=args.namespace,
                     cancel_after=args.cancel_after, execute=args.execute)


def cmd_echo(args: argparse.Namespace) -> int:
    from packing_planner.ros.client_tools import echo_topic

    return echo_topic(args.topic, args.count, args.timeout)


def cmd_bench_ros(args: argparse.Namespace) -> int:
    from packing_planner.ros.client_tools import bench_ros

    bench_ros(args.config, _case_spec(args), args.method, args.repeats)
    return 0


def _add_ros_parsers(sub) -> None:
    p = sub.add_parser("bringup", help="start sim_node, worker_node and manager_node and supervise them")
    p.add_argument("--params", help="PackingConfig YAML for every node (default: built-in = config/packing.yaml)")
    p.add_argument("--placement-policy", choices=tuple(node_placements()))
    p.add_argument("--sequence-policy", choices=tuple(node_sequences()))
    p.add_argument("--call-timeout", type=float, help="s, the manager's per-call timeout (default 30)")
    p.add_argument("-p", "--param", action="append", default=[], metavar="NAME:=VALUE",
                   help="ROS parameter for every node, e.g. -p box.resolution:=100 (repeatable)")
    p.add_argument("--namespace", default="", help="ROS namespace of the whole suite, e.g. /robot2")
    p.add_argument("--executor", action="store_true", help="also start executor_node (the simulated UR5)")
    p.set_defaults(func=_ros_errors(cmd_bringup))

    def add_case(p: argparse.ArgumentParser, items: int) -> None:
        p.add_argument("--set", default="easy", choices=("easy", "hard", "all"))
        p.add_argument("--items", type=int, default=items, help="objects to draw (0: each named object once)")
        p.add_argument("--seed", type=int, default=0)
        p.add_argument("--objects", nargs="+", metavar="NAME", help="pool model names, e.g. ycb/024_bowl")
        p.add_argument("--mesh-paths", nargs="+", metavar="PATH", help="mesh files to pack instead of pool objects")
        p.add_argument("--mesh-scale", type=float, default=1.0, help="factor to metres of --mesh-paths files")
        p.add_argument("--method", default=DEFAULT_METHOD)

    p = sub.add_parser("call", help="call plan_packing or reset_scene and print the response as YAML")
    p.add_argument("service", choices=("plan_packing", "reset_scene"))
    add_case(p, 0)
    p.add_argument("--time-budget", type=float, default=0.0, help="s for the whole plan (0: none)")
    p.add_argument("--timeout", type=float, default=600.0, help="s to wait for the answer")
    p.add_argument("--namespace", default="", help="the suite's ROS namespace")
    p.add_argument("--execute", action="store_true", help="plan_packing in closed loop with sim_node's UR5")
    p.set_defaults(func=_ros_errors(cmd_call))

    p = sub.add_parser("send-goal", help="send a pack action goal; print its feedback as it comes, then the result")
    add_case(p, 0)
    p.add_argument("--time-budget", type=float, default=0.0, help="s for the whole plan (0: none)")
    p.add_argument("--timeout", type=float, default=600.0, help="s to wait for the result")
    p.add_argument("--namespace", default="", help="the suite's ROS namespace")
    p.add_argument("--cancel-after", type=int, default=0, metavar="N", help="cancel the goal after N placements")
    p.add_argument("--execute", action="store_true", help="closed loop with sim_node's UR5")
    p.set_defaults(func=_ros_errors(cmd_send_goal))

    p = sub.add_parser("echo", help="print a topic's messages as YAML, like ros2 topic echo")
    p.add_argument("topic", help="e.g. /packing/planned_placements, /packing/plan, /packing/box_heightmap")
    p.add_argument("--count", type=int, default=0, help="stop after this many messages (0: until --timeout)")
    p.add_argument("--timeout", type=float, default=0.0, help="s to listen (0: until Ctrl-C or --count)")
    p.set_defaults(func=_ros_errors(cmd_echo))

    p = sub.add_parser("bench-ros", help="plan one case in-process and over ROS, print both wall times")
    add_case(p, 20)
    p.add_argument("--repeats", type=int, default=1, help="alternating runs; medians are compared")
    p.add_argument("--config", help="PackingConfig YAML for both sides")
    p.set_defaults(func=_ros_errors(cmd_bench_ros), method="bbox-hm")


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
    p.add_argument("--method", default=DEFAULT_METHOD)
    p.add_argument("--manager-checkpoint",
                   help="checkpoint of a learned sequence policy (sp: the shipped one if none; heuristics take none)")
    p.add_argument("--worker-checkpoint",
                   help="checkpoint of a learned placement policy (pp: the shipped one if none; heuristics take none)")
    p.add_argument("--json", default="plan.json")
    p.add_argument("--png", default="plan.png")
    p.add_argument("--execute", action="store_true",
                   help="closed loop: the simulated UR5 carries out each placement before the next is planned")
    p.add_argument("--exec-json", default="exec.json", help="the arm's report with --execute")
    _add_common(p)
    p.set_defaults(func=cmd_plan)

    p = sub.add_parser("execute", help="carry out a plan.json with the simulated UR5; write exec.json, a GIF, a PNG")
    p.add_argument("--plan", required=True, help="a plan written by `packing plan --json`")
    p.add_argument("--json", default="exec.json")
    p.add_argument("--gif", help="animation of the arm at work")
    p.add_argument("--png", help="picture of the box after execution")
    _add_common(p)
    p.set_defaults(func=cmd_execute)

    p = sub.add_parser("benchmark", help="compare methods on seeded cases (the paper's tables)")
    p.add_argument("--set", default="easy", choices=("easy", "hard", "all"))
    p.add_argument("--cases", type=int, default=2)
    p.add_argument("--items", type=int, default=50)
    p.add_argument("--methods", default=DEFAULT_METHODS)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--split", default="test", choices=("test", "train"),
                   help="case stream: the test cases, or training cases to choose a teacher or setting on")
    p.add_argument("--baseline", metavar="METHOD",
                   help="one of --methods: also report every other method's paired per-case difference from it")
    p.add_argument("--out", metavar="DIR",
                   help="shard folder: each finished (case, method) is saved there and a rerun skips it")
    p.add_argument("--json", default="benchmark.json")
    p.add_argument("--png", help="plot path (default: next to the JSON)")
    p.add_argument("--worker-checkpoint",
                   help="checkpoint of the learned placement policy (methods ending in pp; default: the shipped one)")
    p.add_argument("--manager-checkpoint",
                   help="checkpoint of the learned sequence policy (methods starting sp; default: the shipped one)")
    _add_backend(p)
    p.add_argument("--ablation", choices=("k", "intervals", "resolution"),
                   help="the paper's ablations for the one method in --methods: top-K (0, 10, 20, 30), orientation "
                        "intervals (pi/2, pi/4), box resolution (100, 200, 400)")
    _add_common(p)
    p.set_defaults(func=cmd_benchmark)

    p = sub.add_parser("label", help="label states with a teacher: a physics placement teacher (worker labels) "
                                     "or a sequence teacher (manager labels); training cases, resumable")
    p.add_argument("--set", default="hard", choices=("easy", "hard", "all"))
    p.add_argument("--cases", type=int, default=100, help="training cases (seeds SEED.. of the training stream)")
    p.add_argument("--items", type=int, default=50)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--teacher", default="bbox+hm-settled",
                   help="SEQUENCE+PLACEMENT: PLACEMENT hm-check/hm-settled/hm-contact (worker) or SEQUENCE bestfit (manager)")
    p.add_argument("--out", default="out/labels", metavar="DIR", help="shard folder; a rerun skips finished cases")
    p.add_argument("--visit", metavar="SEQUENCE",
                   help="a sequence policy (e.g. sp) that packs while the sequence teacher scores every state it "
                        "reaches (DAgger's labels)")
    p.add_argument("--manager-checkpoint", help="checkpoint of a learned --visit policy (default: the shipped one)")
    p.add_argument("--visit-placement", metavar="PLACEMENT",
                   help="a placement policy (e.g. pp) that places while the placement teacher (hm-contact) ranks "
                        "its candidates in every state it reaches (DAgger's labels for the worker)")
    p.add_argument("--worker-checkpoint",
                   help="checkpoint of a learned --visit-placement policy (default: the shipped one)")
    p.add_argument("--stability-of", metavar="METHOD",
                   help="instead of a teacher's labels: METHOD (e.g. sp+pp) packs, and in every state the placements "
                        "of its first --checks ranked objects are tried in physics (the stability critic's labels)")
    p.add_argument("--checks", type=int, default=5, help="objects tried per state with --stability-of")
    _add_backend(p)
    _add_common(p)
    p.set_defaults(func=cmd_label)

    p = sub.add_parser("train", help="train a learned policy: distil a teacher's labels (worker, manager), "
                                     "Q-learning of the worker from its stage-1 weights (worker-q) or of the "
                                     "manager and the worker together (joint), or the stability critic on "
                                     "physics outcomes (critic)")
    p.add_argument("role", choices=("worker", "worker-q", "manager", "joint", "critic"))
    p.add_argument("--config", help="training YAML (default: config/train_ROLE.yaml's values)")
    p.add_argument("--packing-config", help="packing YAML the labels were made with (default: built-in)")
    p.add_argument("--resume", action="store_true", help="continue from the checkpoint in the output folder")
    p.add_argument("--objects", help="the objects folder the labels were made from (default: the pool)")
    p.add_argument("--mesh-scale", type=float, default=1.0)
    p.add_argument("--workers", type=int, default=2)
    p.set_defaults(func=cmd_train)

    p = sub.add_parser("bench-kernels", help="time the heightmap, landing, HM and physics kernels")
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--config")
    p.add_argument("--resolution", type=int, choices=(100, 200, 400))
    p.set_defaults(func=cmd_bench_kernels)

    p = sub.add_parser("demo", help="over ROS: plan one 50-object easy case with the default method, then carry it out with the UR5")
    p.add_argument("--out", default="out/demo")
    p.add_argument("--config")
    p.add_argument("--items", type=int, default=50)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--method", default=DEFAULT_METHOD)
    p.set_defaults(func=_ros_errors(cmd_demo))
    _add_ros_parsers(sub)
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
