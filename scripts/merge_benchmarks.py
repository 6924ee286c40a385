"""Pair methods from several `packing benchmark` JSONs of the same cases in one table (README, the learned manager).

A method rerun under another config (a new default, say) can be paired case for case with the
methods of an earlier run on the same set, seed, items and split, without rerunning those: their
episodes do not depend on the changed setting (check that on a case or two first). Each input is
FILE:METHOD or FILE:METHOD=NAME (NAME tells apart two runs of one method). Latencies are only comparable
between inputs from the same machine (each source's `machines` says which). Writes the benchmark's
JSON layout (methods, paired differences from --baseline, the sources) and its PNG:

    .venv/bin/python scripts/merge_benchmarks.py --baseline bbox-hm --json docs/results/k_irregular/sppp100_hard.json \\
        out/sppp100_hard_k30.json:sp-pp docs/results/pp100_hard.json:sp-pp=sp-pp@K20 \\
        docs/results/pp100_hard.json:bbox-hm docs/results/pp100_hard.json:random+hm
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT / "src" / package) for package in ("packing_sim", "packing_planner", "packing_msgs_py")]

from packing_planner.evaluation.render import save_benchmark_png  # noqa: E402
from packing_planner.evaluation.statistics import (  # noqa: E402
    format_paired_table,
    format_table,
    paired_differences,
    summarize,
)

SAME = ("set", "seed", "items", "split")  # what every input must share for its cases to be the same cases


def parse_input(spec: str) -> tuple[Path, str, str]:
    """FILE:METHOD[=NAME] -> (file, method, name)."""
    path, _, method = spec.rpartition(":")
    if not path or not method:
        raise SystemExit(f"input {spec!r} is not FILE:METHOD or FILE:METHOD=NAME")
    method, _, name = method.partition("=")
    return Path(path), method, name or method


def merge(specs: list[str], baseline: str) -> dict:
    """The merged result: the named methods' rows, their summary, paired differences and where each came from."""
    rows, sources, shared = [], [], None
    for spec in specs:
        path, method, name = parse_input(spec)
        result = json.loads(path.read_text())
        config = result["config"]
        key = {field: config[field] for field in SAME}
        if shared is not None and key != shared:
            raise SystemExit(f"{path} ran {key}, the first input {shared}: not the same cases")
        shared = key
        if method not in result["methods"]:
            raise SystemExit(f"{path} has no method {method!r} (it has {', '.join(result['methods'])})")
        rows += [{**row, "method": name} for row in result["methods"][method]["cases"]]
        sources.append({"name": name, "file": str(path), "method": method, "shard_key": config.get("shard_key"),
                        "machines": config.get("machines"), "packing": config.get("packing")})
    names = list(dict.fromkeys(source["name"] for source in sources))
    if len(names) < len(sources):
        raise SystemExit("two inputs give the same method name: rename one with FILE:METHOD=NAME")
    if baseline not in names:
        raise SystemExit(f"--baseline {baseline!r} is not one of the inputs' names {names}")
    return {"methods": summarize(rows, names), "paired": paired_differences(rows, names, baseline),
            "config": {**shared, "baseline": baseline, "merged_from": sources}}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("inputs", nargs="+", help="FILE:METHOD or FILE:METHOD=NAME")
    parser.add_argument("--baseline", required=True, help="the name every other method is paired with")
    parser.add_argument("--json", required=True, help="merged JSON (the PNG goes beside it)")
    args = parser.parse_args()
    result = merge(args.inputs, args.baseline)
    print(format_table(result["methods"]))
    print(format_paired_table(result["paired"], args.baseline))
    path = Path(args.json)
    path.write_text(json.dumps(result, indent=2))
    config = result["config"]
    title = f"{config['set']} set, {len(result['methods'][args.baseline]['cases'])} cases, seed {config['seed']}"
    machines = {tuple(source["machines"] or ()) for source in config["merged_from"]}
    if len(machines) > 1:
        title += f" (latencies from {len(machines)} machines: not comparable)"
    save_benchmark_png(path.with_suffix(".png"), result["methods"], title, result["paired"], args.baseline)
    print(f"results written to {path} and {path.with_suffix('.png')}")


if __name__ == "__main__":
    main()
