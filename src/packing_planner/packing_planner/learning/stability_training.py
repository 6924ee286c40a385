"""Train the stability critic on physics outcomes (stability_labels' shards): `packing train critic`.

Each step draws `batch` labelled placements (seeded), each as its window
centred on the footprint (`view` blocks a side) under a random one of the
box's 8 symmetries, and minimises the binary cross-entropy of the
critic's logit against whether the placement settled stable, unstable ones
weighted by `unstable_weight` (they are the rarer class), with Adam whose
learning rate decays along a cosine to 0 over `steps`. Validation: the
labels of `validation_cases` case seeds spread over the labelled ones (held
out), their loss, the share of unstable placements the critic flags at the
decision threshold (recall) and the share of its flags that are unstable
(precision).

bf16 autocast and channels_last where the CPU supports bf16. Resumable bit for
bit (training_io.TrainingRun); OUT/checkpoint.pt, OUT/critic.pt (float16
weights to ship), log.csv and curve.png.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import torch

from packing_sim.object_model import ObjectModel

from packing_planner.learning.label_shards import LabelDataError, shard_paths
from packing_planner.learning.stability_inputs import CHANNELS, centred_view, symmetric
from packing_planner.learning.stability_net import StabilityNet
from packing_planner.learning.training_io import TrainingRun, run_steps, save_run
from packing_planner.learning.worker_data import SYMMETRIES
from packing_planner.settings import PackingConfig

CHECKPOINT_NAME = "checkpoint.pt"
WEIGHTS_NAME = "critic.pt"
LOG_FIELDS = ("step", "train_loss", "validation_loss", "validation_recall", "validation_precision", "seconds")


@dataclass(frozen=True)
class TrainCriticConfig:
    """config/train_critic.yaml: what `packing train critic` reads."""

    labels: str = "out/stability_labels"  # label folder(s) from `packing label --stability-of`
    out: str = "out/train_critic"
    seed: int = 0
    width: int = 16
    factor: int = 2  # the labels' working factor (checked against their planes)
    view: int = 64  # the critic sees this many blocks a side centred on the footprint (0: the whole box)
    learning_rate: float = 1e-3
    batch: int = 64
    steps: int = 3000
    unstable_weight: float = 3.0  # loss weight of an unstable placement
    threshold: float = 0.5  # a placement whose stable chance is below this is flagged (the check's rule)
    log_every: int = 100
    checkpoint_minutes: float = 3.0
    validation_cases: int = 8


@dataclass(frozen=True)
class StabilityLabels:
    """Every label of some shards: planes (n, C, m, m) float16, stable (n,), case seed (n,)."""

    planes: np.ndarray
    stable: np.ndarray
    case_seed: np.ndarray

    @classmethod
    def read(cls, folders: str | Sequence[str]) -> StabilityLabels:
        """The labels of one folder, several (comma-separated or a list), or every key folder under them."""
        names = folders.split(",") if isinstance(folders, str) else list(folders)
        planes, stable, seeds = [], [], []
        for path in [p for name in names for p in shard_paths(name.strip())]:
            with np.load(path) as data:
                if "stable" not in data.files:
                    raise LabelDataError(f"{path} holds no stability labels (write them with `packing label "
                                         "--stability-of METHOD`)")
                if data["stable"].size:
                    planes.append(data["planes"])
                    stable.append(data["stable"])
                    seeds.append(np.full(data["stable"].size, int(data["case_seed"])))
        if not planes:
            raise LabelDataError(f"the stability label shards in {folders} hold no labels")
        if planes[0].shape[1] != len(CHANNELS):
            raise LabelDataError(f"stability labels with {planes[0].shape[1]} planes; this code builds {CHANNELS}")
        return cls(np.concatenate(planes), np.concatenate(stable), np.concatenate(seeds))

    def viewed(self, size: int) -> StabilityLabels:
        """The same labels with each placement's planes cut to its centred view (size 0: as they are)."""
        if not size:
            return self
        return StabilityLabels(np.stack([centred_view(p, size) for p in self.planes]), self.stable, self.case_seed)

    def split(self, validation_cases: int) -> tuple[np.ndarray, np.ndarray]:
        """(train, validation) label indices: `validation_cases` case seeds, evenly spread over them, held out."""
        seeds = np.unique(self.case_seed)
        count = min(validation_cases, len(seeds) - 1)
        held = seeds[np.round(np.linspace(0, len(seeds) - 1, count)).astype(int)] if count > 0 else seeds[:0]
        validation = np.isin(self.case_seed, held)
        return np.flatnonzero(~validation), np.flatnonzero(validation)


def critic_loss(net: StabilityNet, planes: np.ndarray, stable: np.ndarray, unstable_weight: float) -> torch.Tensor:
    """Weighted binary cross-entropy of the critic's logits on `planes` against the outcomes."""
    return logit_loss(net(torch.from_numpy(planes.astype(np.float32))), stable, unstable_weight)


def logit_loss(logits: torch.Tensor, stable: np.ndarray, unstable_weight: float) -> torch.Tensor:
    """Weighted binary cross-entropy of logits against the outcomes (unstable ones weighted `unstable_weight`)."""
    target = torch.from_numpy(stable.astype(np.float32))
    weight = torch.where(target > 0.5, 1.0, unstable_weight)
    return torch.nn.functional.binary_cross_entropy_with_logits(logits.float(), target, weight=weight)


def evaluate(net: StabilityNet, labels: StabilityLabels, indices: np.ndarray, train: TrainCriticConfig,
             chunk: int = 256) -> tuple[float, float, float]:
    """(loss, recall of unstable placements, precision of the flags) on `indices`."""
    losses, chances = [], []
    with torch.inference_mode():
        for start in range(0, len(indices), chunk):
            picks = indices[start:start + chunk]
            logits = net(torch.from_numpy(labels.planes[picks].astype(np.float32)))
            losses.append(float(logit_loss(logits, labels.stable[picks], train.unstable_weight)) * len(picks))
            chances.append(torch.sigmoid(logits).numpy())
    chance = np.concatenate(chances)
    unstable, flagged = ~labels.stable[indices], chance < train.threshold
    recall = float((flagged & unstable).sum() / max(1, unstable.sum()))
    precision = float((flagged & unstable).sum() / max(1, flagged.sum()))
    return sum(losses) / max(1, len(indices)), recall, precision


def train_critic(train: TrainCriticConfig, config: PackingConfig, models: Sequence[ObjectModel] = (),
                 resume: bool = False, progress: bool = True) -> dict[str, Any]:
    """Run (or resume) the critic's training; returns the last log row. `models` is unused (labels hold planes)."""
    out = Path(train.out)
    out.mkdir(parents=True, exist_ok=True)
    labels = StabilityLabels.read(train.labels)
    expected = -(-config.box.resolution // train.factor)
    if labels.planes.shape[-1] != expected:
        raise LabelDataError(f"the labels' planes are {labels.planes.shape[-1]} wide; factor {train.factor} at box "
                             f"resolution {config.box.resolution} makes {expected}")
    labels = labels.viewed(train.view)
    train_ids, validation_ids = labels.split(train.validation_cases)
    torch.manual_seed(train.seed)
    checkpoint = out / CHECKPOINT_NAME
    run = TrainingRun.start(StabilityNet(len(CHANNELS), train.width), train.learning_rate, train.seed, checkpoint,
                            resume)

    def loss_at() -> torch.Tensor:
        picks = run.rng.choice(train_ids, size=min(train.batch, len(train_ids)), replace=False)
        symmetries = run.rng.integers(SYMMETRIES, size=len(picks))
        planes = np.stack([symmetric(labels.planes[i], int(k)) for i, k in zip(picks, symmetries)])
        for group in run.optimizer.param_groups:  # cosine decay to 0 over the run (a function of the step)
            group["lr"] = train.learning_rate * 0.5 * (1.0 + math.cos(math.pi * run.step / train.steps))
        run.net.train()
        return critic_loss(run.net, planes, labels.stable[picks], train.unstable_weight)

    def log_row(loss: float, seconds: float) -> dict[str, Any]:
        run.net.eval()
        validation = evaluate(run.net, labels, validation_ids, train) if len(validation_ids) else (np.nan,) * 3
        return {"step": run.step, "train_loss": loss, "validation_loss": validation[0],
                "validation_recall": validation[1], "validation_precision": validation[2], "seconds": seconds}

    def save() -> None:
        described = {"train_config": asdict(train), "channels": CHANNELS, "role": "critic",
                     "box_resolution": config.box.resolution, "step": run.step, "log": run.rows}
        save_run(run, checkpoint, out / WEIGHTS_NAME, described, LOG_FIELDS, "weighted binary cross-entropy", [
            ("validation_recall", "unstable placements flagged (recall)"),
            ("validation_precision", "flags that were unstable (precision)"),
        ])

    run_steps(run, train.steps, loss_at, log_row, save, train.log_every, train.checkpoint_minutes,
              "training critic", {"loss": "train_loss", "recall": "validation_recall",
                                  "precision": "validation_precision"}, progress)
    return run.rows[-1] if run.rows else {}
