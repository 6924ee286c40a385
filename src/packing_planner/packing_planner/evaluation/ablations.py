"""The paper's ablations (its Tables I-III): one benchmark per setting, side by side.

- `k`: how many candidates (largest bounding boxes) the manager chooses from,
  top_k = 0 (the bounding-box order itself), 10, 20, 30, each fixed (top_k_irregular 0);
- `intervals`: the orientation search, roll/pitch and yaw at pi/2 or pi/4;
- `resolution`: the box heightmap at 100, 200 and 400 pixels a side. The
  networks are not retrained per resolution: each keeps its working
  resolution (its factor scales with the box: the manager sees the same
  50 x 50 planes, the worker the same 100 x 100 ones).

Each setting runs the same seeded test cases through evaluation.benchmark with
its own shard folder under `out`; every other setting is paired case by case
with the ablation's reference (REFERENCES: the paper's defaults).
"""
from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path
from typing import Any, Callable, Sequence

from packing_sim.config import BoxSpec
from packing_sim.object_model import ObjectModel

from packing_planner.evaluation.benchmark import run_benchmark
from packing_planner.evaluation.statistics import METRICS, format_paired_table, paired_differences
from packing_planner.policies.methods import method_parts
from packing_planner.settings import OrientationConfig, PackingConfig

Setting = tuple[str, Callable[[PackingConfig, str], tuple[PackingConfig, str]]]  # label, (config, method) ->


def _top_k(k: int) -> Callable[[PackingConfig, str], tuple[PackingConfig, str]]:
    def apply(config: PackingConfig, method: str) -> tuple[PackingConfig, str]:
        if k == 0:  # no choice: the bounding-box order with the method's placement
            return config, f"bbox+{method_parts(method)[1]}"
        return replace(config, top_k=k, top_k_irregular=0), method

    return apply


def _intervals(roll_pitch: float, yaw: float) -> Callable[[PackingConfig, str], tuple[PackingConfig, str]]:
    def apply(config: PackingConfig, method: str) -> tuple[PackingConfig, str]:
        return replace(config, orientations=OrientationConfig(roll_pitch, yaw)), method

    return apply


def _resolution(pixels: int) -> Callable[[PackingConfig, str], tuple[PackingConfig, str]]:
    def apply(config: PackingConfig, method: str) -> tuple[PackingConfig, str]:
        box = config.box
        return replace(config, box=BoxSpec(box.length, box.width, box.height, pixels)), method

    return apply


ABLATIONS: dict[str, list[Setting]] = {
    "k": [(f"K={k}", _top_k(k)) for k in (0, 10, 20, 30)],
    "intervals": [
        (f"roll/pitch {rp}, yaw {yaw}", _intervals(math.pi / a, math.pi / b))
        for (rp, a), (yaw, b) in ((("pi/2", 2), ("pi/2", 2)), (("pi/2", 2), ("pi/4", 4)),
                                  (("pi/4", 4), ("pi/2", 2)), (("pi/4", 4), ("pi/4", 4)))
    ],
    "resolution": [(f"{pixels} x {pixels}", _resolution(pixels)) for pixels in (100, 200, 400)],
}
REFERENCES = {"k": "K=20", "intervals": "roll/pitch pi/2, yaw pi/2", "resolution": "200 x 200"}


def run_ablation(
    name: str,
    config: PackingConfig,
    models: Sequence[ObjectModel],
    set_name: str,
    cases: int,
    items: int,
    method: str,
    seed: int,
    out: str | Path | None = None,
    **benchmark: Any,
) -> dict[str, Any]:
    """One benchmark of `method` per setting of ablation `name`; JSON-ready rows in the settings' order.

    `paired` holds each other setting's per-case difference from the reference setting
    (statistics.paired_differences: mean and 95 % interval of C, P, S, objects, J).
    """
    if name not in ABLATIONS:
        raise ValueError(f"unknown ablation {name!r}; use one of {', '.join(ABLATIONS)}")
    rows = []
    for label, apply in ABLATIONS[name]:
        variant, variant_method = apply(config, method)
        shard_folder = None if out is None else Path(out) / f"{name}-{label.replace(' ', '').replace('/', '')}"
        result = run_benchmark(variant, models, set_name, cases, items, [variant_method], seed, out=shard_folder,
                               **benchmark)
        rows.append({"setting": label, "method": variant_method, **result["methods"][variant_method]})
    by_setting = [{**case, "method": row["setting"]} for row in rows for case in row["cases"]]
    paired = paired_differences(by_setting, [row["setting"] for row in rows], REFERENCES[name])
    return {"ablation": name, "set": set_name, "cases": cases, "items": items, "seed": seed,
            "split": benchmark.get("split", "test"), "rows": rows, "reference": REFERENCES[name], "paired": paired}


def format_ablation(result: dict[str, Any]) -> str:
    """The ablation as the paper prints it: one line per setting, C, P, S, objects, latency (mean ± 95 %)."""
    header = f"{'setting':<26}{'method':<14}{'C':>16}{'P':>16}{'S':>16}{'# obj':>16}{'lat. (s)':>18}"
    split = "" if result.get("split", "test") == "test" else f" ({result['split']} cases)"
    lines = [f"ablation {result['ablation']}: {result['set']} set{split}, {result['cases']} cases x {result['items']} "
             "objects",
             header, "-" * len(header)]
    for row in result["rows"]:
        cells = [f"{row[key]['mean']:.{d}f} ± {row[key]['ci95']:.{d}f}" for key, d in zip(METRICS, (3, 3, 3, 2, 3))]
        lines.append(f"{row['setting']:<26}{row['method']:<14}" + "".join(f"{c:>16}" for c in cells[:4])
                     + f"{cells[4]:>18}")
    if result.get("paired"):
        lines += ["", format_paired_table(result["paired"], result["reference"])]
    return "\n".join(lines)


def ablation_summary(result: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """The rows keyed by setting, in the shape render.save_benchmark_png plots."""
    return {row["setting"]: row for row in result["rows"]}
