"""The learned manager's network: a narrow ResNet-18 encoder per candidate and three FC layers.

Each of the top-K candidate objects is one image (manager_inputs.CHANNELS at
the working resolution). The encoder (ResNet-18's 2-2-2-2 basic blocks at
widths w, 2w, 4w, 8w; a 3x3 stride-2 stem in place of the 7x7 one and its
max pool, since the images are small) and the head (three fully connected
layers) are shared by the slots, so every slot is scored alike. The encoder's
features are pooled by average and by maximum (a good fit anywhere in the box
must show; averaging dilutes it); the head also sees the best (lowest) value
of each fit map and the slot's rank by bounding-box volume (0 the largest, 1
the K-th), so a teacher that scores only the largest objects is learnable.
Empty slots score -inf.
"""
from __future__ import annotations

import copy
from typing import Sequence

import torch
from torch import nn
from torch.nn import functional as F
from torch.nn.utils.fusion import fuse_conv_bn_eval


class _BasicBlock(nn.Module):
    def __init__(self, in_channels: int, out_channels: int, stride: int) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(in_channels, out_channels, 3, stride, 1, bias=False)
        self.bn1 = nn.BatchNorm2d(out_channels)
        self.conv2 = nn.Conv2d(out_channels, out_channels, 3, 1, 1, bias=False)
        self.bn2 = nn.BatchNorm2d(out_channels)
        self.shortcut = (
            nn.Sequential(nn.Conv2d(in_channels, out_channels, 1, stride, bias=False), nn.BatchNorm2d(out_channels))
            if stride != 1 or in_channels != out_channels
            else nn.Identity()
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        out = F.relu(self.bn1(self.conv1(x)))
        return F.relu(self.bn2(self.conv2(out)) + self.shortcut(x))


class ManagerNet(nn.Module):
    """(N, K, C, H, W) candidate planes, (N, K) slot ranks in [0, 1], (N, K) bool valid -> (N, K) scores.

    fit_channels: the input channels holding fit maps (their minimum goes to the head).
    """

    def __init__(self, in_channels: int, width: int = 16, fit_channels: Sequence[int] = ()) -> None:
        super().__init__()
        widths = [width, 2 * width, 4 * width, 8 * width]
        self.stem = nn.Sequential(nn.Conv2d(in_channels, width, 3, 2, 1, bias=False), nn.BatchNorm2d(width),
                                  nn.ReLU(inplace=True))
        layers, previous = [], width
        for level, channels in enumerate(widths):
            stride = 1 if level == 0 else 2
            layers += [_BasicBlock(previous, channels, stride), _BasicBlock(channels, channels, 1)]
            previous = channels
        self.encoder = nn.Sequential(*layers)
        self.head = nn.Sequential(nn.Linear(2 * widths[-1] + len(fit_channels) + 1, 64), nn.ReLU(inplace=True),
                                  nn.Linear(64, 32), nn.ReLU(inplace=True), nn.Linear(32, 1))
        self.fit_channels = list(fit_channels)

    def forward(self, planes: torch.Tensor, rank: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
        batch, slots = planes.shape[:2]
        flat = planes[valid]  # only real candidates go through the encoder
        encoded = self.encoder(self.stem(flat))
        best_fit = flat[:, self.fit_channels].amin(dim=(-2, -1)).float()
        features = [encoded.mean(dim=(-2, -1)).float(), encoded.amax(dim=(-2, -1)).float(), best_fit,
                    rank[valid].unsqueeze(1).float()]
        scores = self.head(torch.cat(features, dim=1))[:, 0]
        out = torch.full((batch, slots), -torch.inf, dtype=scores.dtype, device=scores.device)
        out[valid] = scores
        return out


def folded(net: ManagerNet) -> ManagerNet:
    """A copy for fp32 inference: each batch norm folded into its convolution (eval statistics), channels_last.

    The same scores up to float rounding, about a quarter faster on an AVX2 CPU (README, "Kernel timings").
    """
    out = copy.deepcopy(net).eval()
    out.stem[0], out.stem[1] = fuse_conv_bn_eval(out.stem[0], out.stem[1]), nn.Identity()
    for block in out.encoder:
        block.conv1, block.bn1 = fuse_conv_bn_eval(block.conv1, block.bn1), nn.Identity()
        block.conv2, block.bn2 = fuse_conv_bn_eval(block.conv2, block.bn2), nn.Identity()
        if isinstance(block.shortcut, nn.Sequential):
            block.shortcut = fuse_conv_bn_eval(block.shortcut[0], block.shortcut[1])
    return out.to(memory_format=torch.channels_last)
