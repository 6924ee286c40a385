"""The learned worker's network: a U-Net giving a placement score map per orientation.

Four levels (widths w, 2w, 4w, 8w), two 3x3 convolutions per block, max-pool
down, nearest upsampling and skip concatenation up, a 1x1 head: 15
convolutions (the paper's U-Net has 14). Any input size works (upsampling
matches each skip's size). Architecture only: training lives in distillation.py.
"""
from __future__ import annotations

import os

import torch
from torch import nn
from torch.nn import functional as F


class _Block(nn.Sequential):
    def __init__(self, in_channels: int, out_channels: int) -> None:
        super().__init__(
            nn.Conv2d(in_channels, out_channels, 3, padding=1),
            nn.ReLU(inplace=True),
            nn.Conv2d(out_channels, out_channels, 3, padding=1),
            nn.ReLU(inplace=True),
        )


class PlacementUNet(nn.Module):
    """(N, in_channels, H, W) input planes -> (N, H, W) placement scores (higher is better)."""

    def __init__(self, in_channels: int, width: int = 16, levels: int = 4) -> None:
        super().__init__()
        widths = [width * 2**level for level in range(levels)]
        self.down = nn.ModuleList(
            _Block(in_channels if level == 0 else widths[level - 1], widths[level]) for level in range(levels)
        )
        self.up = nn.ModuleList(
            _Block(widths[level + 1] + widths[level], widths[level]) for level in reversed(range(levels - 1))
        )
        self.head = nn.Conv2d(width, 1, 1)

    def forward(self, planes: torch.Tensor) -> torch.Tensor:
        skips = []
        x = planes
        for level, block in enumerate(self.down):
            x = block(x)
            if level < len(self.down) - 1:
                skips.append(x)
                x = F.max_pool2d(x, 2, ceil_mode=True)
        for block, skip in zip(self.up, reversed(skips)):
            x = F.interpolate(x, size=skip.shape[-2:], mode="nearest")
            x = block(torch.cat([x, skip], dim=1))
        return self.head(x)[:, 0]


def bf16_supported() -> bool:
    """bf16 autocast pays off here (the CPU has bf16 instructions) and PACKING_FP32=1 does not forbid it."""
    return os.environ.get("PACKING_FP32") != "1" and bool(torch.cpu._is_avx512_bf16_supported())
