"""Benchmark statistics: 95 % t-intervals per method, paired differences from a baseline, tables."""
from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np
from scipy import stats

METRICS = ("compactness", "pyramidality", "stability", "packed", "latency_s")
PAIRED_METRICS = ("packed", "compactness", "pyramidality", "stability", "objective")
# how paired differences are shown (table and plot): metric, column label, digits
PAIRED_COLUMNS = (("compactness", "dC", 3), ("pyramidality", "dP", 3), ("stability", "dS", 3),
                  ("packed", "d# obj", 2), ("objective", "dJ", 3))


def mean_ci95(values: Sequence[float]) -> dict[str, float]:
    """Mean and half-width of the 95 % Student-t interval (0 for a single value)."""
    data = np.asarray(values, float)
    mean = float(data.mean()) if data.size else math.nan
    if data.size < 2:
        return {"mean": mean, "ci95": 0.0}
    half = float(stats.t.ppf(0.975, data.size - 1) * data.std(ddof=1) / math.sqrt(data.size))
    return {"mean": mean, "ci95": half}


def summarize(rows: Sequence[dict[str, Any]], methods: Sequence[str]) -> dict[str, dict[str, Any]]:
    """Per method: each metric's mean and 95 % interval, plus the per-case rows."""
    summary = {}
    for method in methods:
        cases = sorted((r for r in rows if r["method"] == method), key=lambda r: r["case"])
        summary[method] = {key: mean_ci95([r[key] for r in cases]) for key in METRICS}
        summary[method]["cases"] = cases
    return summary


def paired_differences(
    rows: Sequence[dict[str, Any]], methods: Sequence[str], baseline: str
) -> dict[str, dict[str, dict[str, float]]]:
    """Per method other than `baseline`: mean and 95 % t-interval of (method - baseline) per case.

    Only cases that both methods ran are paired; metrics are PAIRED_METRICS.
    """
    by_unit = {(r["method"], r["case"]): r for r in rows}
    base = sorted((r["case"], r) for r in rows if r["method"] == baseline)
    paired = {}
    for method in methods:
        if method == baseline:
            continue
        pairs = [(by_unit[method, case], row) for case, row in base if (method, case) in by_unit]
        paired[method] = {key: mean_ci95([other[key] - row[key] for other, row in pairs]) for key in PAIRED_METRICS}
    return paired


def format_table(summary: dict[str, dict[str, Any]]) -> str:
    """The paper's table layout: C, P, S, objects packed, latency per object (mean ± 95 %)."""
    header = f"{'method':<22}{'C':>16}{'P':>16}{'S':>16}{'# obj':>16}{'lat. (s)':>18}"
    lines = [header, "-" * len(header)]
    for method, row in summary.items():
        cells = []
        for key, digits in zip(METRICS, (3, 3, 3, 2, 3)):
            cells.append(f"{row[key]['mean']:.{digits}f} ± {row[key]['ci95']:.{digits}f}")
        lines.append(f"{method:<22}" + "".join(f"{c:>16}" for c in cells[:4]) + f"{cells[4]:>18}")
    return "\n".join(lines)


def format_paired_table(paired: dict[str, dict[str, dict[str, float]]], baseline: str) -> str:
    """Method - baseline on the same cases: C, P, S, objects packed and J (mean ± 95 %)."""
    title = f"paired difference from {baseline} (method - {baseline} per case, mean ± 95 %)"
    width = max([22] + [len(method) + 2 for method in paired])
    header = f"{'method':<{width}}" + "".join(f"{label:>17}" for _, label, _ in PAIRED_COLUMNS)
    lines = [title, header, "-" * len(header)]
    for method, row in paired.items():
        cells = [f"{row[key]['mean']:+.{digits}f} ± {row[key]['ci95']:.{digits}f}"
                 for key, _, digits in PAIRED_COLUMNS]
        lines.append(f"{method:<{width}}" + "".join(f"{c:>17}" for c in cells))
    return "\n".join(lines)
