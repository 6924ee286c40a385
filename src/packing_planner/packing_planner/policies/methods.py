"""Packing methods: a sequence policy combined with a placement policy.

Named methods follow the paper's baselines; any other pair can be asked for as
"SEQUENCE+PLACEMENT", e.g. "volume+stable-hm" or "random+hm".
"""
from __future__ import annotations

from typing import Callable

from packing_sim.config import PackingConfig
from packing_planner.policies.base import PlacementPolicy, SequencePolicy
from packing_planner.policies.placement import (
    HeightmapMinimization,
    PackItPlacement,
    RandomLegalPlacement,
    RandomPlacement,
    StableHeightmapMinimization,
)
from packing_planner.policies.sequence import BoundingBoxSequence, RandomSequence, VolumeSequence


class UnknownMethodError(ValueError):
    """The method name names no known sequence/placement policy pair."""


SEQUENCES: dict[str, Callable[[PackingConfig, int], SequencePolicy]] = {
    "random": lambda config, seed: RandomSequence(seed),
    "bbox": lambda config, seed: BoundingBoxSequence(),
    "volume": lambda config, seed: VolumeSequence(),
}

PLACEMENTS: dict[str, Callable[[PackingConfig, int], PlacementPolicy]] = {
    "random": lambda config, seed: RandomPlacement(config.box, seed + 1),
    "random-legal": lambda config, seed: RandomLegalPlacement(config.box, seed + 1),
    "hm": lambda config, seed: HeightmapMinimization(config.box, config.heuristics),
    "stable-hm": lambda config, seed: StableHeightmapMinimization(config.box, config.heuristics),
    "packit": lambda config, seed: PackItPlacement(config.box),
}

BEST_HEURISTIC = "stable-hm"  # the demo's and the nodes' default method (highest J in the benchmark)

METHODS: dict[str, tuple[str, str]] = {
    "random": ("random", "random"),
    "bbox-hm": ("bbox", "hm"),
    "packit": ("volume", "packit"),
    "stable-hm": ("bbox", "stable-hm"),
}


def method_parts(name: str) -> tuple[str, str]:
    """(sequence, placement) names of a method; raises UnknownMethodError."""
    if name in METHODS:
        return METHODS[name]
    if "+" in name:
        sequence, placement = name.split("+", 1)
        if sequence in SEQUENCES and placement in PLACEMENTS:
            return sequence, placement
    raise UnknownMethodError(
        f"unknown method {name!r}: use one of {sorted(METHODS)} or SEQUENCE+PLACEMENT with "
        f"SEQUENCE in {sorted(SEQUENCES)} and PLACEMENT in {sorted(PLACEMENTS)}"
    )


def make_method(name: str, config: PackingConfig, seed: int = 0) -> tuple[SequencePolicy, PlacementPolicy]:
    """Build the (sequence, placement) policies of a method, seeded for reproducibility."""
    sequence, placement = method_parts(name)
    return SEQUENCES[sequence](config, seed), PLACEMENTS[placement](config, seed)
