"""The learned worker's network: a U-Net giving a placement score map per orientation.

Four levels (widths w, 2w, 4w, 8w), two 3x3 convolutions per block, max-pool
down, nearest upsampling and skip concatenation up, a 1x1 head: 15
convolutions (the paper's U-Net has 14). Any input size works (upsampling
matches each skip's size). Architecture only: training lives in distillation.py.

`scores_at` gives the scores of a few cells only: the two top decoder blocks
(about 45 % of the work at 100 x 100) run on the small windows those cells
read (7 x 7 and 5 x 5 pixels) instead of the whole map, the same numbers as
`forward` up to rounding.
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
        x, skips = self._encode(planes)
        for block, skip in zip(self.up, reversed(skips)):
            x = _up_block(block, x, skip)
        return self.head(x)[:, 0]

    def scores_at(self, planes: torch.Tensor, slot: torch.Tensor, row: torch.Tensor, col: torch.Tensor
                  ) -> torch.Tensor:
        """forward(planes)[slot, row, col] (1-D int64 tensors of cells), with the top two decoder blocks run
        only on the windows around those cells (planes of even height and width; any other shape runs whole)."""
        height, width = planes.shape[-2:]
        if len(self.up) < 2 or height % 2 or width % 2:
            return self.forward(planes)[slot, row, col]
        x, skips = self._encode(planes)
        for block, skip in zip(self.up[:-2], reversed(skips[2:])):
            x = _up_block(block, x, skip)
        # level 1: outputs at rows/cols r//2 - 1 .. r//2 + 1, from a 7 x 7 window of its input
        half_row, half_col = row // 2, col // 2
        level1 = _conv_window(self.up[-2], _up_input(x, skips[1]), slot, half_row, half_col, 3)  # (M, C, 3, 3)
        # level 0: the cell's output from a 5 x 5 window: the level-1 patch upsampled, beside the skip
        offsets = torch.arange(-2, 3)
        patch_rows = (row[:, None] + offsets) // 2 - half_row[:, None] + 1  # (M, 5) in 0..2
        patch_cols = (col[:, None] + offsets) // 2 - half_col[:, None] + 1
        cells = torch.arange(row.numel())
        upsampled = level1[cells[:, None, None], :, patch_rows[:, :, None], patch_cols[:, None, :]]
        skip0 = _windows(skips[0], slot, row, col, 2)
        level0 = torch.cat([upsampled.permute(0, 3, 1, 2), skip0], dim=1)
        level0 = level0 * _inside(row, col, 2, height, width)
        out = _conv_window(self.up[-1], level0, None, row, col, 1, size=(height, width))
        return self.head(out)[:, 0, 0, 0]

    def _encode(self, planes: torch.Tensor) -> tuple[torch.Tensor, list[torch.Tensor]]:
        """The deepest level's features and the skips of the levels above it."""
        skips = []
        x = planes
        for level, block in enumerate(self.down):
            x = block(x)
            if level < len(self.down) - 1:
                skips.append(x)
                x = F.max_pool2d(x, 2, ceil_mode=True)
        return x, skips


def _up_input(x: torch.Tensor, skip: torch.Tensor) -> torch.Tensor:
    """A decoder block's input: x upsampled to the skip's size, concatenated with it."""
    return torch.cat([F.interpolate(x, size=skip.shape[-2:], mode="nearest"), skip], dim=1)


def _up_block(block: _Block, x: torch.Tensor, skip: torch.Tensor) -> torch.Tensor:
    """One decoder block on x and its skip."""
    return block(_up_input(x, skip))


def _windows(x: torch.Tensor, slot: torch.Tensor, row: torch.Tensor, col: torch.Tensor, radius: int
             ) -> torch.Tensor:
    """(M, C, 2 radius + 1, 2 radius + 1) windows of x (N, C, H, W) centred on the cells, zeros outside it."""
    padded = F.pad(x, (radius, radius, radius, radius))
    offsets = torch.arange(2 * radius + 1)
    rows, cols = row[:, None] + offsets, col[:, None] + offsets  # padded coordinates of each window
    return padded[slot[:, None, None], :, rows[:, :, None], cols[:, None, :]].permute(0, 3, 1, 2)


def _inside(row: torch.Tensor, col: torch.Tensor, radius: int, height: int, width: int) -> torch.Tensor:
    """(M, 1, 2 radius + 1, 2 radius + 1) mask of the window pixels inside the map (1) or in its padding (0)."""
    offsets = torch.arange(-radius, radius + 1)
    rows, cols = row[:, None] + offsets, col[:, None] + offsets
    inside = ((rows >= 0) & (rows < height))[:, :, None] & ((cols >= 0) & (cols < width))[:, None, :]
    return inside[:, None].float()


def _conv_window(block: _Block, x: torch.Tensor, slot: torch.Tensor | None, row: torch.Tensor, col: torch.Tensor,
                 out_size: int, size: tuple[int, int] | None = None) -> torch.Tensor:
    """The block's outputs on out_size x out_size windows centred on the cells, as the padded block gives them.

    x is the whole map (N, C, H, W) to cut windows from (slot given), or the windows already cut (slot None,
    the map's size given). The block's intermediate pixels outside the map are zeroed, as its padding does."""
    conv1, relu1, conv2, relu2 = block
    radius = out_size // 2 + 2
    if slot is not None:
        size = x.shape[-2:]
        x = _windows(x, slot, row, col, radius)
    middle = relu1(F.conv2d(x, conv1.weight, conv1.bias)) * _inside(row, col, radius - 1, *size)
    return relu2(F.conv2d(middle, conv2.weight, conv2.bias))


def bf16_supported() -> bool:
    """bf16 autocast pays off here (the CPU has bf16 instructions) and PACKING_FP32=1 does not forbid it."""
    return os.environ.get("PACKING_FP32") != "1" and bool(torch.cpu._is_avx512_bf16_supported())
