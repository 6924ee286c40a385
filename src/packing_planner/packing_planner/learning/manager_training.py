"""Distil a sequence teacher (`bestfit`) into the learned manager.

Each step draws `batch_states` labelled training states (seeded), scores every
top-K slot with the network and minimises the cross-entropy between the
teacher's softmax(score / temperature) over its scored slots and the
network's softmax over all filled slots. Validation: the loss and the share of
held-out states (the last `validation_cases` case seeds) where the network's
first choice is the teacher's, and every `episode_every` steps the objects
packed and J of `sp+hm` with the current network on fixed validation cases
(the training seed stream, never the benchmark's test cases).

bf16 autocast and channels_last where the CPU supports bf16, fp32 otherwise or
with PACKING_FP32=1 (the tests). Resumable bit for bit: the checkpoint (every
`checkpoint_minutes` and at the end) holds the model, Adam's state, the step
and both random generators; log.csv and curve.png sit beside it.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import torch

from packing_msgs_py.plan import PackingPlan
from packing_sim.object_model import ObjectModel
from packing_sim.simulator import PackingSimulator

from packing_planner.evaluation.cases import prepare_case
from packing_planner.evaluation.episode import PolicyPlacer, case_heightmaps, run_episode
from packing_planner.learning.distillation import split_states
from packing_planner.learning.learned_sequence import LearnedSequence, LoadedManager, load_initial_manager, manager_net
from packing_planner.learning.manager_data import LabelledSequenceStates, ManagerSample
from packing_planner.learning.manager_inputs import CHANNELS
from packing_planner.learning.manager_net import ManagerNet
from packing_planner.learning.training_io import TrainingRun, run_steps, save_run
from packing_planner.learning.label_shards import shard_paths
from packing_planner.policies.placement import HeightmapMinimization
from packing_planner.settings import PackingConfig

CHECKPOINT_NAME = "checkpoint.pt"  # everything a resumed run needs
WEIGHTS_NAME = "manager.pt"  # what ships: float16 weights, config and log (no optimizer state)
LOG_FIELDS = ("step", "train_loss", "validation_loss", "validation_agreement", "validation_objects",
              "validation_objective", "seconds")
VALIDATION_SEED = 900_000  # validation episodes use training-stream seeds from here on


@dataclass(frozen=True)
class TrainManagerConfig:
    """config/train_manager.yaml: what `packing train manager` reads."""

    labels: str = "out/manager_labels"  # label folder (OUT/<key>) or its parent, from `packing label`
    out: str = "out/train_manager"  # checkpoint, CSV log and PNG curve
    seed: int = 0
    width: int = 16  # ResNet-18 base width (16-32-64-128)
    factor: int = 4  # working resolution = box resolution / factor (50 x 50 at 200)
    temperature: float = 0.05  # softness of the teacher's distribution (its scores: minus a volume ratio)
    fit_exponent: float = 1.0  # the fit maps' volume exponent: the teacher's heuristics.bestfit_volume_exponent
    learning_rate: float = 1e-3
    batch_states: int = 16
    steps: int = 3000
    log_every: int = 100
    checkpoint_minutes: float = 5.0
    validation_cases: int = 6  # labelled training cases held out for the loss and agreement
    validation_episodes: int = 2  # sp+hm episodes on fixed validation cases (0: none)
    validation_set: str = "hard"  # difficulty of their objects
    validation_items: int = 50
    episode_every: int = 600  # steps between validation episodes
    init: str = ""  # a manager to start from ("default": the shipped checkpoint); "": a fresh network


def batch_tensors(samples: Sequence[ManagerSample]) -> tuple[torch.Tensor, ...]:
    """(planes, rank, valid, target) of a batch, padded to the widest sample."""
    slots = max(s.valid.size for s in samples)
    shape = samples[0].planes.shape[1:]
    planes = np.zeros((len(samples), slots, *shape), np.float32)
    rank, valid, target = (np.zeros((len(samples), slots), dtype) for dtype in (np.float32, bool, np.float32))
    for i, s in enumerate(samples):
        n = s.valid.size
        planes[i, :n], rank[i, :n], valid[i, :n], target[i, :n] = s.planes, s.rank, s.valid, s.target
    return tuple(torch.from_numpy(a) for a in (planes, rank, valid, target))


def _cross_entropy(scores: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Mean over states of the cross-entropy between the teacher's slot distribution and softmax(scores)."""
    log_p = torch.log_softmax(scores.float(), dim=1)
    return -(torch.where(target > 0, target * log_p, torch.zeros_like(log_p))).sum(dim=1).mean()


def manager_loss(net: ManagerNet, samples: Sequence[ManagerSample]) -> torch.Tensor:
    """Mean cross-entropy between the teacher's slot distribution and the network's."""
    planes, rank, valid, target = batch_tensors(samples)
    return _cross_entropy(net(planes, rank, valid), target)


def evaluate(net: ManagerNet, samples: Sequence[ManagerSample], chunk: int = 32) -> tuple[float, float]:
    """(mean loss, share of samples whose best-scored slot is the teacher's best), in chunks of states."""
    losses, hits = [], []
    with torch.inference_mode():
        for first in range(0, len(samples), chunk):
            part = samples[first : first + chunk]
            planes, rank, valid, target = batch_tensors(part)
            scores = net(planes, rank, valid)
            losses.append(float(_cross_entropy(scores, target)) * len(part))
            hits += (scores.argmax(dim=1) == target.argmax(dim=1)).tolist()
    return sum(losses) / len(samples), float(np.mean(hits))


@dataclass
class _ValidationEpisodes:
    """Fixed validation cases packed by sp+hm with the network as it is now."""

    config: PackingConfig
    cases: list[list[Any]]

    @classmethod
    def prepare(cls, train: TrainManagerConfig, config: PackingConfig, models: Sequence[ObjectModel]
                ) -> _ValidationEpisodes:
        chosen = [m for m in models if m.difficulty == train.validation_set] or list(models)
        cases = [prepare_case(config, chosen, train.validation_items, VALIDATION_SEED + i, split="train",
                              progress=False) for i in range(train.validation_episodes)]
        return cls(config, cases)

    def run(self, net: ManagerNet, factor: int, fit_exponent: float) -> tuple[float, float]:
        """Mean (objects packed, J) over the cases."""
        manager = LoadedManager(net, factor, False, Path("(training)"), self.config.box.resolution, fit_exponent)
        simulator = PackingSimulator(self.config.box, self.config.sim)
        packed, objective = [], []
        try:
            for i, case in enumerate(self.cases):
                heightmaps, _ = case_heightmaps(case, self.config)
                placer = PolicyPlacer(HeightmapMinimization(self.config.box, self.config.heuristics), heightmaps,
                                      self.config.box.pixel_size)
                plan = PackingPlan(method="sp+hm", set_name="validation", seed=VALIDATION_SEED + i, items=len(case))
                simulator.reset()
                run_episode(case, LearnedSequence(self.config, manager), placer, simulator, self.config, plan)
                packed.append(plan.metrics.packed)
                objective.append(plan.metrics.objective)
        finally:
            simulator.close()
        return float(np.mean(packed)), float(np.mean(objective))


def train_manager(
    train: TrainManagerConfig, config: PackingConfig, models: Sequence[ObjectModel], resume: bool = False,
    progress: bool = True,
) -> dict[str, Any]:
    """Run (or resume) the manager's distillation; returns the last log row.

    Writes OUT/checkpoint.pt (to resume), OUT/manager.pt (float16 weights to ship), log.csv and curve.png.
    """
    out = Path(train.out)
    out.mkdir(parents=True, exist_ok=True)
    states = LabelledSequenceStates(shard_paths(train.labels), config, models, train.factor, train.temperature,
                                    train.fit_exponent)
    train_ids, validation_ids = split_states(states, train.validation_cases)
    episodes = _ValidationEpisodes.prepare(train, config, models) if train.validation_episodes > 0 else None
    torch.manual_seed(train.seed)
    checkpoint = out / CHECKPOINT_NAME
    run = TrainingRun.start(_initial_net(train), train.learning_rate, train.seed, checkpoint, resume)

    def loss_at() -> torch.Tensor:
        picks = run.rng.choice(train_ids, size=min(train.batch_states, len(train_ids)), replace=False)
        run.net.train()
        return manager_loss(run.net, [states.sample(int(i)) for i in picks])

    def log_row(loss: float, seconds: float) -> dict[str, Any]:
        step = run.step
        run_episodes = episodes is not None and (step % train.episode_every == 0 or step == train.steps)
        return _log_row(run.net, states, validation_ids, episodes if run_episodes else None, train, step, loss,
                        seconds)

    def save() -> None:
        described = {"train_config": asdict(train), "channels": CHANNELS, "role": "manager",
                     "box_resolution": config.box.resolution, "step": run.step, "log": run.rows}
        save_run(run, checkpoint, out / WEIGHTS_NAME, described, LOG_FIELDS, "distillation loss (cross-entropy)", [
            ("validation_agreement", "validation agreement with the teacher"),
            ("validation_objects", "validation objects packed (sp+hm)"),
            ("validation_objective", "validation J (sp+hm)"),
        ])

    run_steps(run, train.steps, loss_at, log_row, save, train.log_every, train.checkpoint_minutes,
              "training manager", {"loss": "train_loss", "agree": "validation_agreement"}, progress)
    return run.rows[-1] if run.rows else {}


def _initial_net(train: TrainManagerConfig) -> ManagerNet:
    """A fresh network of the configured width, or the weights of `init` (same width and planes)."""
    if not train.init:
        return manager_net(train.width)
    loaded = load_initial_manager(train.init)
    width = loaded.net.stem[0].out_channels
    if (width, loaded.factor) != (train.width, train.factor):
        raise ValueError(f"init {train.init}: a manager of width {width} at factor {loaded.factor}; this run "
                         f"asks for width {train.width} at factor {train.factor}")
    return loaded.net.train()  # float32 as loaded; TrainingRun.start sets the memory format


def _log_row(net: ManagerNet, states: LabelledSequenceStates, validation: list[int],
             episodes: _ValidationEpisodes | None, train: TrainManagerConfig, step: int, loss: float,
             seconds: float) -> dict[str, float | None]:
    net.eval()
    samples = [states.sample(i) for i in validation]
    validation_loss, agree = evaluate(net, samples) if samples else (float("nan"), float("nan"))
    objects, objective = episodes.run(net, train.factor, train.fit_exponent) if episodes is not None else (None, None)
    return {"step": step, "train_loss": loss, "validation_loss": validation_loss, "validation_agreement": agree,
            "validation_objects": objects, "validation_objective": objective, "seconds": seconds}
