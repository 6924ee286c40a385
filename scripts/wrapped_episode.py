"""One episode of a method with its sequence policy wrapped, in the benchmark's worker (the easy-J experiments).

Used by easy_leftovers.py, easy_big_first.py, easy_early_bias.py and easy_reserve.py: the same steps as
benchmark._run_unit (the case's heightmaps computed once per case and copied, the worker's simulator reset),
with `wrap(sequence)` in place of the method's own sequence policy.
"""
from __future__ import annotations

from dataclasses import replace
from typing import Any, Callable, Sequence

from packing_msgs_py.plan import PackingPlan
from packing_planner.evaluation import benchmark
from packing_planner.evaluation.episode import PolicyPlacer, policy_geometry, run_episode
from packing_planner.policies.methods import make_method
from packing_planner.settings import PackingConfig


def start(config: PackingConfig) -> None:
    """Set up this process as a benchmark worker (its simulator and heightmap cache)."""
    benchmark._init_worker(config)


def episode(config: PackingConfig, case: Sequence[Any], method: str, seed: int, set_name: str = "easy",
            wrap: Callable[[Any], Any] | None = None) -> PackingPlan:
    """The finished plan (metrics included) of `method` on `case`, its sequence policy passed through `wrap`."""
    manager, worker = benchmark.method_checkpoints(method, None, None)
    sequence, policy = make_method(method, config, seed=seed, sequence_checkpoint=manager,
                                   placement_checkpoint=worker)
    maps, _ = benchmark._heightmaps_of(benchmark.Unit(0, seed, method), list(case), policy_geometry(policy, config))
    fresh = {key: [replace(o) for o in oriented] for key, oriented in maps.items()}
    plan = PackingPlan(method=method, set_name=set_name, seed=seed, items=len(case))
    simulator = benchmark._worker["simulator"]
    simulator.reset()
    run_episode(case, wrap(sequence) if wrap else sequence,
                PolicyPlacer(policy, fresh, config.box.pixel_size, trials=simulator), simulator, config, plan)
    return plan
