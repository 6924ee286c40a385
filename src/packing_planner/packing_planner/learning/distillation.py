"""Stage 1 of the learned worker: distil a physics teacher into the placement U-Net.

Each step draws `batch_states` labelled training states (seeded), each under a
random one of the 8 symmetries, scores every tried candidate with the U-Net
(one score map per tried orientation, read at the candidate's cell) and
minimises the cross-entropy between softmax(student scores) and the teacher's
softmax(score / temperature) over that state's candidates. With `rank_prior`
the student's logit of the candidate HM ranks k-th is its score plus log p_k,
p_k how often the teacher took HM's k-th candidate in the training states:
the U-Net then learns where to leave HM's order, not the order itself (kept in
the checkpoint; the worker adds it when it plans). Validation states
come from held-out training cases (never the benchmark's test cases): their
loss and how often the student's first choice is the teacher's. A run
starts from a fresh U-Net, or from a trained worker's weights (`init`: a
file, or "default" for the shipped one) to fine-tune it on other labels.

Steps run with bf16 autocast and channels_last where the CPU supports bf16
(2-3 x faster here), fp32 otherwise or with PACKING_FP32=1 (the tests).
Resumable bit for bit: a checkpoint (every `checkpoint_minutes` and at the
end) holds the model, Adam's state, the step and both random generators; the
CSV log and a PNG learning curve sit beside it, and `worker.pt` (float16
weights, no optimizer state: what ships) loads as a `pp` checkpoint.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import torch

from packing_sim.object_model import ObjectModel

from packing_planner.learning.learned_placement import load_initial_worker, prior_logits
from packing_planner.learning.placement_net import PlacementUNet
from packing_planner.learning.student_inputs import CHANNELS, KNOWN_CHANNELS
from packing_planner.learning.training_io import (
    TrainingRun,
    half_precision,
    run_steps,
    save_checkpoint,
    write_report,
)
from packing_planner.learning.label_shards import shard_paths
from packing_planner.learning.worker_data import SYMMETRIES, LabelledStates, WorkerSample
from packing_planner.settings import CONTACT_PROPOSERS, PackingConfig

CHECKPOINT_NAME = "checkpoint.pt"
WEIGHTS_NAME = "worker.pt"  # what ships: float16 weights, config, rank prior and geometry (no optimizer state)
LOG_FIELDS = ("step", "train_loss", "validation_loss", "validation_agreement", "seconds")


@dataclass(frozen=True)
class TrainWorkerConfig:
    """config/train_worker.yaml: what `packing train worker` reads."""

    labels: str = "out/labels"  # label folder (OUT/<key>) or its parent, from `packing label`
    out: str = "out/train_worker"  # checkpoint, CSV log and PNG curve
    seed: int = 0
    width: int = 16  # U-Net base width
    factor: int = 2  # working resolution = box resolution / factor (100 x 100 at 200)
    temperature: float = 0.002  # m^3: softness of the teacher's score distribution
    learning_rate: float = 1e-3
    batch_states: int = 8
    steps: int = 2000
    log_every: int = 50
    checkpoint_minutes: float = 5.0
    validation_cases: int = 4  # training cases held out for validation (by case seed)
    candidates: int = 8  # HM candidates the trained worker re-ranks when it plans
    proposer: str = "hm"  # whose ranking gives those candidates: hm or hm-j (the labels' teacher's contact_proposer)
    target: str = "choice"  # "choice" (the teacher's pick) or "stability" (each candidate's settled-stable flag)
    rank_prior: bool = False  # choice only: add log(how often the teacher takes HM's k-th candidate) to logit k
    init: str = ""  # a worker to start from ("default": the shipped checkpoint); "": a fresh network
    channels: tuple[str, ...] = CHANNELS  # input planes (student_inputs.KNOWN_CHANNELS); init's first ones, then more

    def __post_init__(self) -> None:
        if self.target not in ("choice", "stability"):
            raise ValueError(f"target must be 'choice' or 'stability', got {self.target!r}")
        if self.rank_prior and self.target != "choice":
            raise ValueError("rank_prior needs target 'choice' (it is a prior over the teacher's pick)")
        if self.proposer not in CONTACT_PROPOSERS:
            raise ValueError(f"proposer must be one of {', '.join(CONTACT_PROPOSERS)}, got {self.proposer!r}")
        unknown = [name for name in self.channels if name not in KNOWN_CHANNELS]
        if unknown or len(set(self.channels)) != len(self.channels) or not self.channels:
            raise ValueError(f"channels must be distinct names among {KNOWN_CHANNELS}, got {self.channels}")


def rank_prior(states: LabelledStates, indices: Sequence[int]) -> np.ndarray:
    """log p_k: the teacher's soft targets summed by HM rank over `indices`, add-one smoothed, normalised."""
    targets = [states.target(i) for i in indices]
    counts = np.ones(max((len(t) for t in targets), default=1))
    for t in targets:
        counts[: len(t)] += t
    return np.log(counts / counts.sum()).astype(np.float32)


def candidate_scores(net: PlacementUNet, samples: Sequence[WorkerSample]) -> list[torch.Tensor]:
    """Per sample, the student's score of each of its candidates."""
    planes = torch.from_numpy(np.concatenate([s.planes for s in samples]))
    maps = net(planes)
    scores, start = [], 0
    for s in samples:
        chosen = maps[start + torch.from_numpy(s.plane.astype(np.int64))]
        rows, cols = torch.from_numpy(s.cell[:, 0]), torch.from_numpy(s.cell[:, 1])
        scores.append(chosen[torch.arange(len(s.plane)), rows, cols])
        start += len(s.planes)
    return scores


def prior_scores(net: PlacementUNet, samples: Sequence[WorkerSample], prior: Sequence[float] = ()) -> list[torch.Tensor]:
    """candidate_scores plus the rank prior (none: unchanged)."""
    scores = candidate_scores(net, samples)
    if len(prior) == 0:
        return scores
    return [score + torch.from_numpy(prior_logits(prior, len(score))) for score in scores]


def distillation_loss(
    net: PlacementUNet, samples: Sequence[WorkerSample], target: str = "choice", prior: Sequence[float] = ()
) -> torch.Tensor:
    """Mean over samples of the loss against the teacher.

    "choice": cross-entropy between the teacher's and the student's candidate
    distributions (the student's logits with the rank prior, if any);
    "stability": binary cross-entropy of each candidate's score (a logit)
    against whether it settled stable in the teacher's trial.
    """
    scores = prior_scores(net, samples, prior)
    if target == "stability":
        losses = [
            torch.nn.functional.binary_cross_entropy_with_logits(score.float(), torch.from_numpy(s.stable))
            for s, score in zip(samples, scores)
        ]
    else:
        losses = [-(torch.from_numpy(s.target) * torch.log_softmax(score.float(), dim=0)).sum()
                  for s, score in zip(samples, scores)]
    return torch.stack(losses).mean()


def agreement(
    net: PlacementUNet, samples: Sequence[WorkerSample], target: str = "choice", prior: Sequence[float] = ()
) -> float:
    """"choice": share of samples whose highest-scored candidate (prior included) is the teacher's;
    "stability": share of candidates whose predicted stability (logit > 0) is what the teacher's trial found."""
    with torch.inference_mode():
        scores = prior_scores(net, samples, prior)
    if target == "stability":
        hits = np.concatenate([(sc.float().numpy() > 0) == (s.stable > 0.5) for s, sc in zip(samples, scores)])
        return float(hits.mean())
    return float(np.mean([int(torch.argmax(sc)) == int(np.argmax(s.target)) for s, sc in zip(samples, scores)]))


def split_states(states: LabelledStates, validation_cases: int) -> tuple[list[int], list[int]]:
    """(training, validation) state indices; validation = the states of the last `validation_cases` case seeds."""
    seeds = sorted({states.case_seed(i) for i in range(len(states))})
    held = set(seeds[-validation_cases:]) if 0 < validation_cases < len(seeds) else set()
    train = [i for i in range(len(states)) if states.case_seed(i) not in held]
    return train, [i for i in range(len(states)) if states.case_seed(i) in held]


def train_worker(
    train: TrainWorkerConfig, config: PackingConfig, models: Sequence[ObjectModel], resume: bool = False,
    progress: bool = True,
) -> dict[str, Any]:
    """Run (or resume) stage 1; returns the last log row. Writes OUT/checkpoint.pt, worker.pt, log.csv, curve.png."""
    out = Path(train.out)
    out.mkdir(parents=True, exist_ok=True)
    states = LabelledStates(shard_paths(train.labels), config, models, train.factor, train.temperature,
                            train.channels)
    train_ids, validation_ids = split_states(states, train.validation_cases)
    prior = rank_prior(states, train_ids).tolist() if train.rank_prior else []
    torch.manual_seed(train.seed)
    checkpoint = out / CHECKPOINT_NAME
    run = TrainingRun.start(_initial_net(train, config), train.learning_rate, train.seed, checkpoint, resume)

    def loss_at() -> torch.Tensor:
        picks = run.rng.choice(train_ids, size=min(train.batch_states, len(train_ids)), replace=False)
        symmetries = run.rng.integers(SYMMETRIES, size=len(picks))
        batch = [states.sample(int(i), int(k)) for i, k in zip(picks, symmetries)]
        return distillation_loss(run.net, batch, train.target, prior)

    def log_row(loss: float, seconds: float) -> dict[str, Any]:
        return _log_row(run.net, states, validation_ids, run.step, loss, seconds, train.target, prior)

    def save() -> None:
        saved = {**run.state(), "train_config": asdict(train), "channels": train.channels, "rank_prior": prior,
                 "object_geometry": config.heightmaps.object_geometry, "box_resolution": config.box.resolution}
        save_checkpoint(checkpoint, saved)
        save_checkpoint(out / WEIGHTS_NAME, shippable_worker(saved))
        write_report(out, run.rows, LOG_FIELDS, "distillation loss",
                     [("validation_agreement", "validation agreement with the teacher")])

    run_steps(run, train.steps, loss_at, log_row, save, train.log_every, train.checkpoint_minutes,
              "training worker", {"loss": "train_loss", "agree": "validation_agreement"}, progress)
    return run.rows[-1] if run.rows else {}


def _initial_net(train: TrainWorkerConfig, config: PackingConfig) -> PlacementUNet:
    """A fresh U-Net of the configured width, or the weights of `init` (same width, factor and object geometry;
    channels past init's own start with zero weights, so the network starts as init plans)."""
    if not train.init:
        return PlacementUNet(len(train.channels), train.width)
    loaded = load_initial_worker(train.init, config.heightmaps.object_geometry)
    width = loaded.net.head.in_channels
    if (width, loaded.factor) != (train.width, train.factor):
        raise ValueError(f"init {loaded.path}: a worker of width {width} at factor {loaded.factor}; this run asks "
                         f"for width {train.width} at factor {train.factor}")
    if train.channels[: len(loaded.channels)] != loaded.channels:
        raise ValueError(f"init {loaded.path} reads channels {loaded.channels}; this run's channels {train.channels} "
                         "must start with them")
    net = loaded.net
    if len(train.channels) > len(loaded.channels):
        net = widened_input(net, len(train.channels))
    return net.train()  # float32 as loaded; TrainingRun.start sets the memory format


def widened_input(net: PlacementUNet, channels: int) -> PlacementUNet:
    """`net` reading `channels` input planes: its first convolution gets zero weights for the new ones."""
    first: torch.nn.Conv2d = net.down[0][0]
    wider = torch.nn.Conv2d(channels, first.out_channels, first.kernel_size, padding=first.padding)
    with torch.no_grad():
        wider.weight.zero_()
        wider.weight[:, : first.in_channels] = first.weight
        wider.bias.copy_(first.bias)
    net.down[0][0] = wider
    return net


def shippable_worker(saved: dict[str, Any]) -> dict[str, Any]:
    """A stage-1 checkpoint as it ships: float16 weights and what planning needs, no optimizer or generators."""
    keep = ("train_config", "channels", "rank_prior", "object_geometry", "box_resolution", "step", "log")
    return {"model": half_precision(saved["model"]), **{key: saved[key] for key in keep if key in saved}}


def _log_row(net: PlacementUNet, states: LabelledStates, validation: list[int], step: int, loss: float,
             seconds: float, target: str, prior: Sequence[float]) -> dict[str, float]:
    samples = [states.sample(i) for i in validation]
    if samples:
        with torch.inference_mode():
            validation_loss = float(distillation_loss(net, samples, target, prior))
        agree = agreement(net, samples, target, prior)
    else:
        validation_loss, agree = float("nan"), float("nan")
    return {"step": step, "train_loss": loss, "validation_loss": validation_loss, "validation_agreement": agree,
            "seconds": seconds}
