"""The learned manager (`sp`): the network scores the top-K candidates; the best is packed next.

The top-K remaining objects by bounding-box volume (config.top_k) are scored
from their planes (manager_inputs: the box, their six views, their fit maps);
they are ranked by score (plus heuristics.manager_volume_bias times the log of
each one's volume, 1 by default: config/volume_bias0.yaml gives the network's
own order, config/volume_bias.yaml trades more objects for packed volume),
the other remaining objects follow in bounding-box order (the episode packs
the first ranked object that has a legal placement).
Inference as for the worker: torch.inference_mode, bf16 autocast with
channels_last where the CPU has bf16, fp32 otherwise or with PACKING_FP32=1
(then with the batch norms folded into the convolutions: manager_net.folded).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from packing_sim.object_model import ObjectInstance

from packing_planner.learning.manager_data import slot_ranks
from packing_planner.learning.manager_inputs import (CHANNELS, FIT_CHANNELS, FitShape, assemble, fit_shapes,
                                                     state_planes, view_planes)
from packing_planner.learning.manager_net import ManagerNet, folded
from packing_planner.learning.training_io import factor_at, inference_net, read_checkpoint
from packing_planner.policies.methods import SEQUENCES, CheckpointError
from packing_planner.policies.state import PackingState, top_k_by_bbox
from packing_planner.policies.sequence_teachers import CheckedSequence
from packing_planner.settings import PackingConfig


@dataclass(frozen=True)
class LoadedManager:
    """A trained manager network and its working resolution."""

    net: ManagerNet
    factor: int  # pooling factor at the resolution it was trained at
    bf16: bool
    path: Path
    resolution: int = 200  # box heightmap pixels a side it was trained at
    fit_exponent: float = 1.0  # volume exponent of its fit maps (as heuristics.bestfit_volume_exponent)

    def factor_at(self, resolution: int) -> int:
        """The pooling factor that gives the trained working resolution at another box resolution."""
        return factor_at(self.factor, self.resolution, resolution)


def manager_net(width: int) -> ManagerNet:
    """The manager network for this code's input planes."""
    return ManagerNet(len(CHANNELS), width, FIT_CHANNELS)


def load_manager(path: Path) -> LoadedManager:
    """Read a manager checkpoint (training checkpoint or the committed fp16 one); CheckpointError naming the file."""
    saved: Any = read_checkpoint(path, "manager")
    if not isinstance(saved, dict) or not {"model", "train_config", "channels"} <= set(saved) \
            or saved.get("role") != "manager":
        raise CheckpointError(f"manager checkpoint {path} is not a sequence-manager checkpoint "
                              "(needs role 'manager', model, train_config, channels; write it with "
                              "`packing train manager`)")
    if tuple(saved["channels"]) != CHANNELS:
        raise CheckpointError(f"manager checkpoint {path} was trained on input planes {tuple(saved['channels'])}, "
                              f"this code builds {CHANNELS}: retrain it")
    train = saved["train_config"]
    net, bf16 = inference_net(manager_net(int(train["width"])), saved,
                              f"manager checkpoint {path} does not fit a manager network of width {train['width']}")
    return LoadedManager(net, int(train["factor"]), bf16, Path(path), int(saved.get("box_resolution", 200)),
                         float(train.get("fit_exponent", 1.0)))


def load_initial_manager(init: str) -> LoadedManager:
    """The manager a training run starts from: "default" is the shipped checkpoint, else a file."""
    path = SEQUENCES["sp"].checkpoint(None) if init == "default" else init
    if not path:
        raise ValueError("a manager to start from 'default': no shipped manager checkpoint; give its file")
    return load_manager(Path(path))


class LearnedSequence:
    """The paper's sequence planning module over the top-K candidates (methods `sp-hm`, `sp-pp`)."""

    name = "sp"

    def __init__(self, config: PackingConfig, manager: LoadedManager) -> None:
        self._config = config
        self.manager = manager
        # fp32: batch norms folded into a copy, made per policy (a training run builds one per episode)
        self._net = manager.net if manager.bf16 or manager.net.training else folded(manager.net)
        # instance id -> (the views they were computed from, its view planes, its fit shapes): fixed for an
        # episode; a policy kept across episodes (manager_node) sees new objects under the same ids
        self._objects: dict[int, tuple[np.ndarray, np.ndarray, tuple[FitShape, FitShape]]] = {}

    def rank(self, state: PackingState) -> list[ObjectInstance]:
        slots = list(state.candidates)
        scores = self.score(state.box_heightmap, [(c.instance, c.views) for c in slots])
        bias = self._config.heuristics.manager_volume_bias
        if bias:
            scores = scores + bias * np.log([c.instance.volume for c in slots])
        best = [slots[k].instance for k in np.argsort(-scores, kind="stable")]
        chosen = {obj.instance_id for obj in best}
        return best + [obj for obj in top_k_by_bbox(state.remaining, None) if obj.instance_id not in chosen]

    def score(self, box_heightmap: np.ndarray, slots: list[tuple[ObjectInstance, np.ndarray]]) -> np.ndarray:
        """The network's score of each (instance, views) slot, in slot order."""
        box = self._config.box
        factor = self.manager.factor_at(box.resolution)
        planes = []
        for instance, views in slots:
            cached = self._objects.get(instance.instance_id)
            if cached is None or cached[0] is not views:
                cached = views, view_planes(views, box, factor), fit_shapes(views, factor)
                self._objects[instance.instance_id] = cached
            _, objects, shapes = cached
            state = state_planes(box_heightmap, views, box, factor, self.manager.fit_exponent, shapes)
            planes.append(assemble(state, objects))
        tensor = torch.from_numpy(np.stack(planes)[None])
        rank = torch.from_numpy(slot_ranks(len(slots), self._config.top_k)[None])
        valid = torch.ones((1, len(slots)), dtype=torch.bool)
        with torch.inference_mode(), torch.autocast("cpu", dtype=torch.bfloat16, enabled=self.manager.bf16):
            scores = self._net(tensor, rank, valid)
        return scores.float().numpy()[0]


def build_sequence(config: Any, seed: int, manager: LoadedManager) -> LearnedSequence:
    """PolicyKind.build of `sp`."""
    return LearnedSequence(config, manager)


def build_checked_sequence(config: Any, seed: int, manager: LoadedManager) -> CheckedSequence:
    """PolicyKind.build of `sp-check`: the learned order, its first objects' HM placements checked in physics."""
    return CheckedSequence(LearnedSequence(config, manager), config, "sp-check")
