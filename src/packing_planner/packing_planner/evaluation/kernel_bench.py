"""`packing bench-kernels`: times of the planner's kernels, measured side by side.

Rows: heightmaps per object (all orientations), landing-height maps per object
(all orientations; the level-set dilation kernel on one thread per core, next
to the same kernel on one thread and the plain numpy shift-and-max loop it
replaces, with their ratios; the per-object split of the bottoms by level is
timed on its own row), one decision of each
heuristic placement policy on a half-full box, the shipped worker's U-Net
scoring HM's candidates there (whole score maps against the candidates'
windows only), and one settle in PyBullet.
"""
from __future__ import annotations

import statistics
import time
from dataclasses import replace
from typing import Callable

import numpy as np

from packing_sim.object_model import ObjectInstance
from packing_sim.simulator import PackingSimulator

from packing_planner.evaluation.cases import physics_ready
from packing_planner.settings import PackingConfig
from packing_planner.evaluation.episode import PolicyPlacer, case_heightmaps, run_episode
from packing_planner.geometry.bottom_levels import bottom_levels
from packing_planner.geometry.landing import landing_height_map, landing_height_maps
from packing_planner.policies.methods import make_method
from packing_planner.geometry.object_heightmaps import instance_heightmaps
from packing_msgs_py.plan import PackingPlan
from packing_planner.policies.placement import HeightmapMinimization, PackItPlacement, StableHeightmapMinimization

BENCH_OBJECTS = (
    "ycb/003_cracker_box",
    "ycb/024_bowl",
    "ycb/035_power_drill",
    "ycb/025_mug",
    "ycb/011_banana",
    "ycb/006_mustard_bottle",
)


def landing_height_map_shift_loop(box_heightmap: np.ndarray, bottom: np.ndarray) -> np.ndarray:
    """Baseline: Eq. 1 by one shifted np.maximum per footprint pixel (corner-indexed)."""
    h, w = bottom.shape
    rows, cols = box_heightmap.shape
    out = np.full((rows - h + 1, cols - w + 1), -np.inf, np.float32)
    for s, t in zip(*np.nonzero(np.isfinite(bottom))):
        np.maximum(out, box_heightmap[s : s + out.shape[0], t : t + out.shape[1]] - bottom[s, t], out=out)
    return out


class _TimedSimulator(PackingSimulator):
    """A simulator that records the wall time of every settle."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.settle_times: list[float] = []

    def place(self, instance, position, quaternion):
        start = time.perf_counter()
        outcome = super().place(instance, position, quaternion)
        self.settle_times.append(time.perf_counter() - start)
        return outcome


def _best_of(fn: Callable[[], object], repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def _unet_row(config: PackingConfig, box_heightmap: np.ndarray, oriented_sets: list, repeats: int
              ) -> tuple[str, str]:
    """The shipped worker's U-Net on its candidates of each bench object: whole maps vs the candidates' windows."""
    import torch

    _, placer = make_method("bbox-pp", config)
    whole, windows, orientations = [], [], []
    with torch.inference_mode(), torch.autocast("cpu", dtype=torch.bfloat16, enabled=placer.worker.bf16):
        for oriented in oriented_sets:
            choices = placer.choices(box_heightmap, oriented)
            if not choices:
                continue
            planes, cells = placer.network_inputs(box_heightmap, choices)
            slot, row, col = cells.T
            whole.append(_best_of(lambda: placer.worker.net(planes)[slot, row, col], repeats))
            windows.append(_best_of(lambda: placer.worker.net.scores_at(planes, slot, row, col), repeats))
            orientations.append(len(planes))
    return (f"U-Net scores of the shipped worker's candidates (mean {np.mean(orientations):.1f} orientations)",
            f"{1e3 * np.mean(windows):.1f} ms on the candidates' windows, {1e3 * np.mean(whole):.1f} ms "
            f"on whole maps (x{np.mean(whole) / np.mean(windows):.2f})")


def run_kernel_bench(config: PackingConfig, repeats: int = 5) -> str:
    """Measure every kernel and return the table as Markdown."""
    from packing_sim.object_sets import load_pool

    pool = load_pool(config, names=list(BENCH_OBJECTS), progress=False)
    models = {m.name: m for m in pool.models}
    instances = [ObjectInstance(i, models[name], 1.0) for i, name in enumerate(BENCH_OBJECTS) if name in models]
    rng = np.random.default_rng(0)
    pile = [ObjectInstance(i, instances[i % len(instances)].model, float(rng.uniform(0.8, 1.2))) for i in range(20)]
    pile = physics_ready(pile, config, progress=False)

    rows: list[tuple[str, str]] = []
    heightmap_times = [_best_of(lambda o=o: instance_heightmaps(o, config), repeats) for o in instances]
    rows.append(("object heightmaps, all orientations (mean per object)", f"{1e3 * np.mean(heightmap_times):.1f} ms"))

    simulator = _TimedSimulator(config.box, config.sim)
    try:
        sequence, policy = make_method("bbox-hm", config)
        maps, _ = case_heightmaps(pile, config)
        plan = PackingPlan("bbox-hm", "bench", 0, 20)
        placer = PolicyPlacer(policy, maps, config.box.pixel_size)
        _plan, box_heightmap = run_episode(pile, sequence, placer, simulator, config, plan)
        settles = list(simulator.settle_times)
    finally:
        simulator.close()

    fast, serial, slow, split = [], [], [], []
    for o in instances:
        oriented = instance_heightmaps(o, config)
        bottoms = [x.bottom for x in oriented]
        split.append(_best_of(lambda: [bottom_levels(b) for b in bottoms], repeats))
        levels = [x.levels for x in oriented]
        fast.append(_best_of(lambda: landing_height_maps(box_heightmap, levels), repeats))
        serial.append(_best_of(lambda: [landing_height_map(box_heightmap, x) for x in levels], repeats))
        slow.append(_best_of(lambda: [landing_height_map_shift_loop(box_heightmap, b) for b in bottoms], 1))
        rows.append(
            (
                f"landing maps, {len(oriented)} orientations, {o.model.name}",
                f"{1e3 * fast[-1]:.1f} ms (one thread {1e3 * serial[-1]:.0f} ms, numpy loop {1e3 * slow[-1]:.0f} ms)",
            )
        )
    rows.append((
        "landing maps, mean per object",
        f"{1e3 * np.mean(fast):.1f} ms (x{np.mean(serial) / np.mean(fast):.1f} vs one thread, "
        f"x{np.mean(slow) / np.mean(fast):.1f} vs loop)",
    ))
    rows.append(("bottom split by level, all orientations (once per object)", f"{1e3 * np.mean(split):.1f} ms"))

    heuristics = [
        (f"HM decision at {config.heuristics.hm_resolution}x{config.heuristics.hm_resolution}",
         HeightmapMinimization(config.box, config.heuristics)),
        ("Stable HM decision", StableHeightmapMinimization(config.box, config.heuristics)),
        ("PackIt decision", PackItPlacement(config.box)),
    ]
    oriented_sets = [instance_heightmaps(o, config) for o in instances]
    for label, policy in heuristics:
        # first decision for an object: its pooled maps and level splits are not cached yet
        cold = [_best_of(lambda s=s: policy.choose(box_heightmap, [replace(x) for x in s]), repeats)
                for s in oriented_sets]
        for s in oriented_sets:
            policy.choose(box_heightmap, s)  # fills the caches that the warm timing reuses
        # a fresh copy of the box each time: HM keeps its choices on the box heightmap it was given
        warm = [_best_of(lambda s=s: policy.choose(box_heightmap.copy(), s), repeats) for s in oriented_sets]
        rows.append((f"{label} (mean per object, half-full box)",
                     f"{1e3 * np.mean(warm):.1f} ms ({1e3 * np.mean(cold):.1f} ms for an object's first)"))
    rows.append(_unet_row(config, box_heightmap, oriented_sets, repeats))
    rows.append((f"settle one object in PyBullet (median of {len(settles)})", f"{1e3 * statistics.median(settles):.0f} ms"))

    width = max(len(r[0]) for r in rows)
    lines = [
        f"Box {config.box.resolution}x{config.box.shape[1]} ({1e3 * config.box.pixel_size:.0f} mm/px), "
        f"best of {repeats} runs",
        "",
        f"| {'kernel'.ljust(width)} | time |",
        f"|{'-' * (width + 2)}|------|",
    ]
    lines += [f"| {name.ljust(width)} | {value} |" for name, value in rows]
    return "\n".join(lines)
