"""What every training run shares: its resumable state, atomic checkpoint saves, a CSV log, a PNG curve."""
from __future__ import annotations

import csv
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np
import torch
from tqdm import tqdm

from packing_planner.learning.placement_net import bf16_supported
from packing_planner.policies.methods import CheckpointError


@dataclass
class TrainingRun:
    """A resumable run: the network (channels_last when bf16 pays), Adam, the generator, the step, the log."""

    net: torch.nn.Module
    optimizer: torch.optim.Optimizer
    rng: np.random.Generator
    bf16: bool
    step: int = 0
    rows: list[dict[str, Any]] | None = None

    @classmethod
    def start(cls, net: torch.nn.Module, learning_rate: float, seed: int, checkpoint: Path,
              resume: bool) -> TrainingRun:
        """A fresh run (the net built after torch.manual_seed(seed)), or the one saved in `checkpoint`."""
        bf16 = bf16_supported()
        if bf16:
            net = net.to(memory_format=torch.channels_last)
        run = cls(net, torch.optim.Adam(net.parameters(), lr=learning_rate), np.random.default_rng(seed), bf16,
                  0, [])
        if resume and checkpoint.exists():
            saved = torch.load(checkpoint, weights_only=False)
            net.load_state_dict(saved["model"])
            run.optimizer.load_state_dict(saved["optimizer"])
            run.rng.bit_generator.state = saved["numpy_rng"]
            torch.set_rng_state(saved["torch_rng"])
            run.step, run.rows = saved["step"], saved["log"]
        return run

    def state(self) -> dict[str, Any]:
        """What a checkpoint needs to resume this run bit for bit."""
        return {"model": self.net.state_dict(), "optimizer": self.optimizer.state_dict(), "step": self.step,
                "log": self.rows, "numpy_rng": self.rng.bit_generator.state, "torch_rng": torch.get_rng_state()}


def run_steps(run: TrainingRun, steps: int, loss_at: Callable[[], torch.Tensor],
              log_row: Callable[[float, float], dict[str, Any]], save: Callable[[], None], log_every: int,
              checkpoint_minutes: float, desc: str, shown: dict[str, str], progress: bool = True) -> None:
    """The supervised loop every distillation shares, from run.step to `steps`: one Adam step on `loss_at()`
    (bf16 autocast where it pays); every `log_every` steps and at the last, `log_row(loss, seconds)` joins the
    log (`shown`: progress-bar name -> log field); every `checkpoint_minutes` and at the end, `save()`."""
    last_save = time.monotonic()
    start = time.monotonic() - (run.rows[-1]["seconds"] if run.rows else 0.0)
    with tqdm(total=steps, initial=run.step, desc=desc, unit="step", disable=not progress) as bar:
        while run.step < steps:
            with torch.autocast("cpu", dtype=torch.bfloat16, enabled=run.bf16):
                loss = loss_at()
            loss_value = gradient_step(run.optimizer, loss)
            run.step += 1
            bar.update()
            if run.step % log_every == 0 or run.step == steps:
                run.rows.append(log_row(loss_value, time.monotonic() - start))
                bar.set_postfix({name: f"{run.rows[-1][field]:.3f}" for name, field in shown.items()})
            if time.monotonic() - last_save > 60 * checkpoint_minutes or run.step == steps:
                save()
                last_save = time.monotonic()


def save_run(run: TrainingRun, checkpoint: Path, weights: Path, described: dict[str, Any], fields: Sequence[str],
             loss_label: str, panels: Sequence[tuple[str, ...]]) -> None:
    """A distillation's files: the resumable `checkpoint`, the float16 `weights` to ship (both with `described`),
    and log.csv and curve.png beside the weights."""
    save_checkpoint(checkpoint, {**run.state(), **described})
    save_checkpoint(weights, {**described, "model": half_precision(run.net.state_dict())})
    write_report(weights.parent, run.rows, fields, loss_label, panels)


def factor_at(factor: int, trained_resolution: int, resolution: int) -> int:
    """The downsampling factor that keeps a network's trained working resolution at another box resolution."""
    return max(1, round(factor * resolution / trained_resolution))


def gradient_step(optimizer: torch.optim.Optimizer, loss: torch.Tensor) -> float:
    """One optimizer step on `loss`; its value."""
    optimizer.zero_grad()
    loss.backward()
    optimizer.step()
    return float(loss.detach())


def read_checkpoint(path: Path, what: str) -> Any:
    """torch.load on the CPU; CheckpointError naming `what` and the file when it cannot be read."""
    try:
        return torch.load(path, map_location="cpu", weights_only=False)
    except Exception as err:  # noqa: BLE001 - torch raises many kinds for a corrupt file
        raise CheckpointError(f"{what} checkpoint {path} cannot be read: {err}") from err


def inference_net(net: torch.nn.Module, saved: dict[str, Any], mismatch: str) -> tuple[torch.nn.Module, bool]:
    """`net` with a checkpoint's (float16 or float32) weights, in eval mode, channels_last where bf16 pays; and
    whether it runs in bf16. CheckpointError starting with `mismatch` when the weights do not fit it."""
    try:
        net.load_state_dict({name: tensor.float() if tensor.is_floating_point() else tensor
                             for name, tensor in saved["model"].items()})
    except RuntimeError as err:
        raise CheckpointError(f"{mismatch}: {str(err).splitlines()[0]}") from err
    bf16 = bf16_supported()
    return (net.eval().to(memory_format=torch.channels_last) if bf16 else net.eval()), bf16


def save_checkpoint(path: Path, payload: dict[str, Any]) -> None:
    """torch.save to a temporary file, then rename: a stopped run never leaves half a checkpoint."""
    temporary = path.with_suffix(".tmp")
    torch.save(payload, temporary)
    temporary.replace(path)


def half_precision(state: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """A state dict with float tensors stored as float16 (half the file; loaders cast back to float32)."""
    return {name: tensor.half() if tensor.is_floating_point() else tensor for name, tensor in state.items()}


def write_log(path: Path, rows: Sequence[dict[str, float]], fields: Sequence[str]) -> None:
    with open(path, "w", newline="") as stream:
        writer = csv.DictWriter(stream, fieldnames=list(fields), extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)


def write_report(out: Path, rows: Sequence[dict[str, Any]], fields: Sequence[str], loss_label: str,
                 panels: Sequence[tuple[str, ...]]) -> None:
    """OUT/log.csv and OUT/curve.png, rewritten at every checkpoint so that a stopped run has both."""
    write_log(out / "log.csv", rows, fields)
    plot_curve(out / "curve.png", rows, loss_label, panels)


def plot_curve(path: Path, rows: Sequence[dict[str, float]], loss_label: str,
               panels: Sequence[tuple[str, ...]]) -> None:
    """Loss (train and validation) on the left, then one panel per (log field, label[, reference field]).

    A reference field (a baseline on the same validation cases) is drawn dashed.
    """
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    if not rows:
        return
    figure, axes = plt.subplots(1, 1 + len(panels), figsize=(4.5 * (1 + len(panels)), 3.5))
    for field, label in (("train_loss", "train"), ("validation_loss", "validation")):
        points = [(r["step"], r[field]) for r in rows if r.get(field) is not None]
        if points:
            axes[0].plot([p[0] for p in points], [p[1] for p in points], label=label)
    axes[0].set(xlabel="step", ylabel=loss_label)
    axes[0].legend()
    for axis, (field, label, *reference) in zip(axes[1:], panels):
        points = [(r["step"], r[field]) for r in rows if r.get(field) is not None]
        axis.plot([p[0] for p in points], [p[1] for p in points], marker=".", label="learned")
        for name in reference:
            base = [(r["step"], r[name]) for r in rows if r.get(name) is not None and r.get(field) is not None]
            axis.plot([p[0] for p in base], [p[1] for p in base], linestyle="--", label="HM")
            axis.legend()
        axis.set(xlabel="step", ylabel=label)
    figure.tight_layout()
    figure.savefig(path, dpi=100)
    plt.close(figure)
