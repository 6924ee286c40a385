"""PNG pictures: a packed box (simulator view + heightmap) and benchmark bar charts."""
from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.ticker import MaxNLocator  # noqa: E402
import numpy as np  # noqa: E402

from packing_sim.config import BoxSpec  # noqa: E402

from packing_planner.evaluation.statistics import PAIRED_COLUMNS  # noqa: E402

from packing_msgs_py.plan import PackingPlan  # noqa: E402


def save_plan_png(
    path: str | Path, rgb_view: np.ndarray, box_heightmap: np.ndarray, box: BoxSpec, plan: PackingPlan
) -> Path:
    """Side by side: the simulated box from above a corner, and its top-down heightmap, titled by the plan."""
    m = plan.metrics
    title = f"{plan.method} on {plan.set_name} set, seed {plan.seed}: {m.packed}/{plan.items} packed" if m else ""
    if m:
        title += f", C={m.compactness:.3f} P={m.pyramidality:.3f} S={m.stability:.3f}, {m.latency_s:.3f} s/object"
    return save_box_png(path, rgb_view, box_heightmap, box, title)


def save_box_png(path: str | Path, rgb_view: np.ndarray, box_heightmap: np.ndarray, box: BoxSpec, title: str) -> Path:
    """Side by side: the simulated box from above a corner, and its top-down heightmap."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig, (left, right) = plt.subplots(1, 2, figsize=(12, 5.2), gridspec_kw={"width_ratios": [1.25, 1]})
    left.imshow(rgb_view)
    left.set_axis_off()
    left.set_title("simulated box (PyBullet)")
    image = right.imshow(
        box_heightmap * 100.0,
        origin="lower",
        extent=(0, box.width * 100, 0, box.length * 100),
        cmap="viridis",
        vmin=0,
        vmax=box.height * 100,
    )
    right.set_xlabel("y (cm)")
    right.set_ylabel("x (cm)")
    right.set_title("box heightmap (top-down scan)")
    fig.colorbar(image, ax=right, label="height (cm)")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def save_benchmark_png(
    path: str | Path,
    summary: Mapping[str, Mapping[str, Any]],
    title: str,
    paired: Mapping[str, Mapping[str, Mapping[str, float]]] | None = None,
    baseline: str | None = None,
) -> Path:
    """Bar charts (mean with 95% interval) of C, P, S, objects packed and latency per method.

    With `paired` (method -> metric -> mean, ci95) a second row shows each method's paired
    difference from `baseline` with its interval against a zero line: the reading that counts.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    metrics = [
        ("compactness", "C"),
        ("pyramidality", "P"),
        ("stability", "S"),
        ("packed", "objects packed"),
        ("latency_s", "latency (s/object)"),
    ]
    names = list(summary)
    rows = 2 if paired else 1
    fig, axes = plt.subplots(rows, len(metrics), figsize=(3.2 * len(metrics), 3.8 * rows), squeeze=False)
    colours = plt.cm.tab10(np.arange(len(names)) % 10)
    for ax, (key, label) in zip(axes[0], metrics):
        means = [summary[n][key]["mean"] for n in names]
        errors = [summary[n][key]["ci95"] for n in names]
        ax.bar(range(len(names)), means, yerr=errors, color=colours, capsize=3)
        ax.set_xticks(range(len(names)), names, rotation=35, ha="right")
        ax.set_title(label)
    if paired:
        _paired_row(axes[1], paired, baseline, [colours[names.index(n)] for n in paired])
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def _paired_row(axes: Any, paired: Mapping[str, Mapping[str, Mapping[str, float]]], baseline: str | None,
                colours: list[Any]) -> None:
    """Per metric, each method's paired difference from the baseline (mean and 95 % interval)."""
    names = list(paired)
    for ax, (key, label, _) in zip(axes, PAIRED_COLUMNS):
        for row, (name, colour) in enumerate(zip(names, colours)):
            ax.errorbar(paired[name][key]["mean"], row, xerr=paired[name][key]["ci95"], fmt="o", color=colour,
                        capsize=3)
        ax.axvline(0.0, color="grey", linewidth=1)
        ax.xaxis.set_major_locator(MaxNLocator(4))  # readable tick labels on a narrow panel
        ax.set_yticks(range(len(names)), names if ax is axes[0] else [])
        ax.set_ylim(len(names) - 0.5, -0.5)
        ax.set_title(f"{label} (paired)")
    axes[0].set_ylabel(f"method - {baseline}, same cases")
