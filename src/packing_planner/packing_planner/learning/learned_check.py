"""The learned order checked by the stability critic instead of physics (sequence policy `sp-critic`).

As `sp-check`, the manager's first `heuristics.bestfit_checks` objects with a
legal placement have that placement (the episode's placement policy's) judged
in turn, the first judged stable is packed next and the ones judged unstable
go last; here the judge is the stability critic (stability_net, trained on
physics outcomes by `packing train critic`): a placement is judged stable when
its predicted chance is at least the critic's threshold. No simulator is
needed, only the placements (over ROS: worker_node's). A critic file that
names a `manager_volume_bias` (the shipped one: 0, chosen with its threshold
on training cases) sets the learned order's bias toward large objects in place
of `heuristics.manager_volume_bias`.
Inference as for the manager: torch.inference_mode, bf16 autocast with
channels_last where the CPU has bf16.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch

from packing_sim.object_model import ObjectInstance

from packing_planner.learning.learned_sequence import LearnedSequence, LoadedManager, load_manager
from packing_planner.learning.stability_inputs import CHANNELS, centred_view, decision_planes
from packing_planner.learning.stability_net import StabilityNet
from packing_planner.learning.training_io import factor_at, inference_net, read_checkpoint
from packing_planner.policies.base import PlacementDecider
from packing_planner.policies.methods import CheckpointError
from packing_planner.policies.sequence_teachers import HeightmapLookup, checked_ranking, first_judged_stable
from packing_planner.policies.state import PackingState
from packing_planner.settings import PackingConfig

CRITIC_NAME = "critic.pt"  # the critic's file beside a manager checkpoint (the shipped pair: checkpoints/)


@dataclass(frozen=True)
class LoadedCritic:
    """A trained stability critic, its working factor, threshold and file."""

    net: StabilityNet
    factor: int
    threshold: float
    bf16: bool
    path: Path
    resolution: int = 200
    view: int = 0  # blocks a side of the window it sees, centred on the footprint (0: the whole box)
    volume_bias: float | None = None  # the manager's volume bias it was selected with (None: the config's)

    def chance(self, planes: np.ndarray) -> float:
        """The predicted chance (0-1) that the placement of these planes (the whole box) settles stable."""
        seen = centred_view(planes, self.view) if self.view else planes
        tensor = torch.from_numpy(seen[None].astype(np.float32))
        if self.bf16:
            tensor = tensor.contiguous(memory_format=torch.channels_last)
        with torch.inference_mode(), torch.autocast("cpu", dtype=torch.bfloat16, enabled=self.bf16):
            return float(torch.sigmoid(self.net(tensor).float())[0])


def load_critic(path: Path) -> LoadedCritic:
    """Read a critic checkpoint (`packing train critic`'s critic.pt or checkpoint.pt); CheckpointError naming it."""
    saved: Any = read_checkpoint(path, "stability critic")
    if not isinstance(saved, dict) or saved.get("role") != "critic" or "model" not in saved:
        raise CheckpointError(f"stability critic checkpoint {path} is not a critic checkpoint (needs role 'critic' "
                              "and model; write it with `packing train critic`)")
    if tuple(saved.get("channels", ())) != CHANNELS:
        raise CheckpointError(f"stability critic {path} was trained on planes {tuple(saved.get('channels', ()))}, "
                              f"this code builds {CHANNELS}: retrain it")
    train = saved["train_config"]
    net, bf16 = inference_net(StabilityNet(len(CHANNELS), int(train["width"])), saved,
                              f"stability critic {path} does not fit a critic of width {train['width']}")
    bias = saved.get("manager_volume_bias")
    return LoadedCritic(net, int(train["factor"]), float(train["threshold"]), bf16, Path(path),
                        int(saved.get("box_resolution", 200)), int(train.get("view", 0)),
                        None if bias is None else float(bias))


@dataclass(frozen=True)
class CheckedManager:
    """What `sp-critic` loads: the manager and the critic beside its checkpoint (CRITIC_NAME)."""

    manager: LoadedManager
    critic: LoadedCritic


def load_checked_manager(path: Path) -> CheckedManager:
    """The manager at `path` and the critic file beside it; CheckpointError when the critic is missing."""
    critic = Path(path).with_name(CRITIC_NAME)
    if not critic.is_file():
        raise CheckpointError(f"sequence policy 'sp-critic' needs a stability critic beside its manager "
                              f"checkpoint: {critic} not found (train one with `packing train critic`)")
    return CheckedManager(load_manager(Path(path)), load_critic(critic))


class CriticCheckedSequence:
    """The learned order, its first objects' placements judged by the stability critic (see the module)."""

    name = "sp-critic"

    def __init__(self, config: PackingConfig, loaded: CheckedManager) -> None:
        if config.heuristics.bestfit_checks < 1:
            raise ValueError(f"heuristics.bestfit_checks must be at least 1, got {config.heuristics.bestfit_checks}")
        if loaded.critic.volume_bias is not None:  # selected together with the critic: it overrides the config's
            config = replace(config, heuristics=replace(config.heuristics,
                                                        manager_volume_bias=loaded.critic.volume_bias))
        self.inner = LearnedSequence(config, loaded.manager)
        self.critic = loaded.critic
        self._config = config
        self._factor = factor_at(loaded.critic.factor, loaded.critic.resolution, config.box.resolution)
        self._lookup = HeightmapLookup(config)

    def rank(self, state: PackingState) -> list[ObjectInstance]:
        raise TypeError(f"sequence policy {self.name!r} judges the placements of its objects: use "
                        "rank_with_placements")

    def rank_with_placements(self, state: PackingState, placer: PlacementDecider) -> list[ObjectInstance]:
        """The learned ranking with the first of its objects whose placement the critic judges stable first."""
        ranked = self.inner.rank(state)

        def judged_stable(instance: ObjectInstance, decision: Any) -> bool:
            planes = decision_planes(state, instance, decision, decision.orientation_index, self._lookup,
                                     self._config, self._factor)
            return self.critic.chance(planes) >= self.critic.threshold

        stable, unstable = first_judged_stable(ranked, self._config.heuristics.bestfit_checks, state, placer,
                                               judged_stable)
        return checked_ranking(ranked, stable, unstable)


def build_critic_sequence(config: Any, seed: int, loaded: CheckedManager) -> CriticCheckedSequence:
    """PolicyKind.build of `sp-critic`."""
    return CriticCheckedSequence(config, loaded)
