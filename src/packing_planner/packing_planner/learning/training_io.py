"""What every training run writes beside its checkpoint: atomic checkpoint saves, a CSV log, a PNG curve."""
from __future__ import annotations

import csv
from pathlib import Path
from typing import Any, Sequence

import torch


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


def plot_curve(path: Path, rows: Sequence[dict[str, float]], loss_label: str,
               panels: Sequence[tuple[str, str]]) -> None:
    """Loss (train and validation) on the left, then one panel per (log field, label)."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    if not rows:
        return
    steps = [r["step"] for r in rows]
    figure, axes = plt.subplots(1, 1 + len(panels), figsize=(4.5 * (1 + len(panels)), 3.5))
    axes[0].plot(steps, [r["train_loss"] for r in rows], label="train")
    axes[0].plot(steps, [r["validation_loss"] for r in rows], label="validation")
    axes[0].set(xlabel="step", ylabel=loss_label)
    axes[0].legend()
    for axis, (field, label) in zip(axes[1:], panels):
        points = [(r["step"], r[field]) for r in rows if r.get(field) is not None]
        axis.plot([p[0] for p in points], [p[1] for p in points], marker=".")
        axis.set(xlabel="step", ylabel=label)
    figure.tight_layout()
    figure.savefig(path, dpi=100)
    plt.close(figure)
