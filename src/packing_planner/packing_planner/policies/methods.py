"""Packing methods: a sequence policy combined with a placement policy, and the policy registry.

Named methods follow the paper's baselines; any other pair can be asked for as
"SEQUENCE+PLACEMENT", e.g. "volume+stable-hm" or "random+hm".

Every policy is registered in SEQUENCES or PLACEMENTS as a PolicyKind. A
learned policy registers a `load` that reads its checkpoint (and imports its
framework inside that function, so the engine and the heuristics never import
it); a PolicyFactory calls it once, on first use, and builds a fresh policy
per episode from the loaded model.
"""
from __future__ import annotations

import importlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Generic, Mapping, TypeVar

from packing_sim.mesh_cache import file_digest

from packing_planner.settings import PackingConfig
from packing_planner.policies.base import PlacementPolicy, SequencePolicy
from packing_planner.policies.placement import (
    ContactHM,
    HeightmapMinimization,
    ObjectiveGreedyHM,
    PackItPlacement,
    RandomLegalPlacement,
    RandomPlacement,
    StableHeightmapMinimization,
)
from packing_planner.policies.physics_teachers import CheckedHM, SettledHM
from packing_planner.policies.sequence import BoundingBoxSequence, RandomSequence, VolumeSequence
from packing_planner.policies.sequence_teachers import BestFitSequence, CheckedSequence

P = TypeVar("P")  # a SequencePolicy or a PlacementPolicy
SHIPPED = Path(__file__).resolve().parent.parent / "checkpoints"  # trained checkpoints installed with the package


class UnknownMethodError(ValueError):
    """The method name names no known sequence/placement policy pair."""


class CheckpointError(ValueError):
    """A checkpoint given to a heuristic, missing for a learned policy, or not found."""


@dataclass(frozen=True)
class PolicyKind(Generic[P]):
    """A registered policy: build(config, seed, model) makes one per episode; a learned one has load."""

    build: Callable[[PackingConfig, int, Any], P]  # model: what load returned, None for a heuristic
    load: Callable[[Path], Any] | None = None  # reads a checkpoint file; None: a heuristic (takes none)
    needs_simulator: bool = False  # checks its choices in physics: needs a simulator that tries placements
    needs_placements: bool = False  # judges the episode's placements of its objects (no select_object alone)
    teacher: bool = False  # keeps scores a student is distilled from: per object (sequence), per candidate (placement)
    shipped: Path | None = None  # the committed checkpoint a learned policy loads when given none
    companions: tuple[str, ...] = ()  # files beside its checkpoint that it loads too (sp-critic: the critic)

    def checkpoint(self, given: str | Path | None) -> str | Path | None:
        """What a policy of this kind loads: nothing for a heuristic; the given file, else the shipped one."""
        if self.load is None:
            return None
        if given:
            return given
        return self.shipped if self.shipped is not None and self.shipped.is_file() else None

    def version(self, checkpoint: str | Path) -> str:
        """What identifies a loaded checkpoint in a shard key: its digest, and its companions' beside it."""
        files = [Path(checkpoint), *(Path(checkpoint).with_name(name) for name in self.companions)]
        return "-".join(file_digest(path)[:12] for path in files if path.is_file())


def _learned(module: str, function: str) -> Callable[..., Any]:
    """A function of packing_planner.learning.MODULE, imported (with torch) only when called.

    The registry names learned policies by module path, like a plugin entry
    point, so that importing the engine or running a heuristic never imports torch.
    """

    def call(*args: Any) -> Any:
        return getattr(importlib.import_module(f"packing_planner.learning.{module}"), function)(*args)

    return call


SEQUENCES: dict[str, PolicyKind[SequencePolicy]] = {
    "random": PolicyKind(lambda config, seed, model: RandomSequence(seed)),
    "bbox": PolicyKind(lambda config, seed, model: BoundingBoxSequence()),
    "volume": PolicyKind(lambda config, seed, model: VolumeSequence()),
    "bestfit": PolicyKind(lambda config, seed, model: BestFitSequence(config), teacher=True),
    "bestfit-check": PolicyKind(
        lambda config, seed, model: CheckedSequence(BestFitSequence(config), config, "bestfit-check"), teacher=True,
        needs_simulator=True,
    ),
    "sp": PolicyKind(_learned("learned_sequence", "build_sequence"),
                     load=_learned("learned_sequence", "load_manager"), shipped=SHIPPED / "manager.pt"),
    "sp-check": PolicyKind(_learned("learned_sequence", "build_checked_sequence"),
                           load=_learned("learned_sequence", "load_manager"), shipped=SHIPPED / "manager.pt",
                           needs_simulator=True),
    "sp-critic": PolicyKind(_learned("learned_check", "build_critic_sequence"),
                            load=_learned("learned_check", "load_checked_manager"), shipped=SHIPPED / "manager.pt",
                            needs_placements=True, companions=("critic.pt",)),
}

PLACEMENTS: dict[str, PolicyKind[PlacementPolicy]] = {
    "random": PolicyKind(lambda config, seed, model: RandomPlacement(config.box, seed + 1)),
    "random-legal": PolicyKind(lambda config, seed, model: RandomLegalPlacement(config.box, seed + 1)),
    "hm": PolicyKind(lambda config, seed, model: HeightmapMinimization(config.box, config.heuristics)),
    "stable-hm": PolicyKind(lambda config, seed, model: StableHeightmapMinimization(config.box, config.heuristics)),
    "hm-j": PolicyKind(lambda config, seed, model: ObjectiveGreedyHM(config.box, config.heuristics, config.objective),
                       teacher=True),
    "hm-contact": PolicyKind(lambda config, seed, model: ContactHM(config.box, config.heuristics, config.objective),
                             teacher=True),
    "packit": PolicyKind(lambda config, seed, model: PackItPlacement(config.box)),
    "hm-check": PolicyKind(lambda config, seed, model: CheckedHM(config.box, config.heuristics), needs_simulator=True),
    "hm-settled": PolicyKind(
        lambda config, seed, model: SettledHM(config.box, config.heuristics), needs_simulator=True
    ),
    "pp": PolicyKind(_learned("learned_placement", "build_placement"),
                     load=_learned("learned_placement", "load_worker"), shipped=SHIPPED / "worker.pt"),
}

def node_placements() -> dict[str, PolicyKind[PlacementPolicy]]:
    """The placement policies that need no simulator (a worker node's default; a request with a scene may name any)."""
    return {name: kind for name, kind in PLACEMENTS.items() if not kind.needs_simulator}


def node_sequences() -> dict[str, PolicyKind[SequencePolicy]]:
    """The sequence policies that need neither a simulator nor placements (select_object's; a plan may name any)."""
    return {name: kind for name, kind in SEQUENCES.items() if not (kind.needs_simulator or kind.needs_placements)}

DEFAULT_METHOD = "sp-check+hm-contact"  # demo, nodes, CLI: above every heuristic in objects and J (README)

METHODS: dict[str, tuple[str, str]] = {
    "random": ("random", "random"),
    "bbox-hm": ("bbox", "hm"),
    "packit": ("volume", "packit"),
    "stable-hm": ("bbox", "stable-hm"),
    "bbox-pp": ("bbox", "pp"),
    "sp-hm": ("sp", "hm"),
    "sp-pp": ("sp-critic", "pp"),  # the paper's SP-PP here: the learned order checked by the critic (sp+pp: unchecked)
}


class PolicyFactory(Generic[P]):
    """Builds one registered policy per episode; a learned one's checkpoint is read once, on first use."""

    def __init__(self, role: str, name: str, kind: PolicyKind[P], checkpoint: str | Path | None = None) -> None:
        if kind.load is None and checkpoint:
            raise CheckpointError(
                f"{role} policy {name!r} is a heuristic and takes no checkpoint (got {str(checkpoint)!r}); "
                f"leave the checkpoint empty or choose a learned {role} policy"
            )
        if kind.load is not None:
            checkpoint = kind.checkpoint(checkpoint)
            if not checkpoint:
                raise CheckpointError(f"{role} policy {name!r} is learned: give the checkpoint file to load it from")
        self.role, self.name, self.kind = role, name, kind
        self.checkpoint = Path(checkpoint) if checkpoint else None
        self._model: Any = None
        self._loaded = kind.load is None

    def load(self) -> None:
        """Read the checkpoint now (a node does so at start); later calls do nothing."""
        if self._loaded:
            return
        if not self.checkpoint.is_file():
            raise CheckpointError(f"{self.role} policy {self.name!r}: checkpoint {self.checkpoint} not found")
        self._model = self.kind.load(self.checkpoint)
        self._loaded = True

    def __call__(self, config: PackingConfig, seed: int) -> P:
        """A fresh policy for one episode (seeded), sharing the loaded model."""
        self.load()
        return self.kind.build(config, seed, self._model)


def policy_factory(
    role: str, table: Mapping[str, PolicyKind[P]], name: str, checkpoint: str | Path | None = None
) -> PolicyFactory[P]:
    """The factory of a registered policy; role is "sequence" or "placement" (for messages)."""
    if name not in table:
        raise UnknownMethodError(f"unknown {role} policy {name!r}; use one of {', '.join(table)}")
    return PolicyFactory(role, name, table[name], checkpoint)


class NodePolicies(Generic[P]):
    """The policies a node serves: its configured one, checkpoint read at start, and others on request."""

    def __init__(
        self, role: str, table: Mapping[str, PolicyKind[P]], default: str, checkpoint: str | Path | None
    ) -> None:
        self.role, self.table, self.default = role, table, default
        self._factories = {default: policy_factory(role, table, default, checkpoint)}
        self._factories[default].load()

    def factory(self, name: str) -> PolicyFactory[P]:
        """The factory of `name`; a learned policy other than the configured one has no checkpoint here."""
        if name not in self._factories:
            try:
                self._factories[name] = policy_factory(self.role, self.table, name)
            except CheckpointError as err:
                raise CheckpointError(f"{err}; this node loads a checkpoint only for {self.default!r}") from err
        return self._factories[name]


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


def method_factories(
    name: str, sequence_checkpoint: str | Path | None = None, placement_checkpoint: str | Path | None = None
) -> tuple[PolicyFactory[SequencePolicy], PolicyFactory[PlacementPolicy]]:
    """The two factories of a method; checks names and checkpoints, reads nothing yet."""
    sequence, placement = method_parts(name)
    return (
        policy_factory("sequence", SEQUENCES, sequence, sequence_checkpoint),
        policy_factory("placement", PLACEMENTS, placement, placement_checkpoint),
    )


def make_method(
    name: str,
    config: PackingConfig,
    seed: int = 0,
    sequence_checkpoint: str | Path | None = None,
    placement_checkpoint: str | Path | None = None,
) -> tuple[SequencePolicy, PlacementPolicy]:
    """Build the (sequence, placement) policies of a method, seeded for reproducibility.

    A sequence teacher that searches with HM shares the placement's HM (plain
    HM only: the same search), so the episode's placement of the object it
    ranks first is a lookup.
    """
    sequence, placement = method_factories(name, sequence_checkpoint, placement_checkpoint)
    built_sequence, built_placement = sequence(config, seed), placement(config, seed)
    share = getattr(built_sequence, "share_hm", None)
    if share is not None and type(built_placement) is HeightmapMinimization:
        share(built_placement)
    return built_sequence, built_placement
