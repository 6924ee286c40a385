"""The stability critic: a small CNN that says whether a planned placement will settle stable.

Input: stability_inputs' planes of one placement (C, n, n); output: one logit
per placement (sigmoid: the chance that physics leaves the object within the
stability tolerances of its planned pose, as the S metric counts it).
Five 3x3 convolutions with batch norm (the last four stride 2), global max and
mean pooling, two fully connected layers.
"""
from __future__ import annotations

import torch
from torch import nn


def _block(inputs: int, outputs: int, stride: int) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(inputs, outputs, 3, stride=stride, padding=1, bias=False),
                         nn.BatchNorm2d(outputs), nn.ReLU(inplace=True))


class StabilityNet(nn.Module):
    """Placement planes (B, C, n, n) -> stability logits (B,)."""

    def __init__(self, channels: int, width: int = 16) -> None:
        super().__init__()
        sizes = (width, 2 * width, 4 * width, 4 * width, 4 * width)
        blocks, inputs = [], channels
        for index, outputs in enumerate(sizes):
            blocks.append(_block(inputs, outputs, 1 if index == 0 else 2))
            inputs = outputs
        self.features = nn.Sequential(*blocks)
        self.head = nn.Sequential(nn.Linear(2 * inputs, 64), nn.ReLU(inplace=True), nn.Linear(64, 1))

    def forward(self, planes: torch.Tensor) -> torch.Tensor:
        features = self.features(planes)
        pooled = torch.cat([features.amax(dim=(2, 3)), features.mean(dim=(2, 3))], dim=1)
        return self.head(pooled.float()).squeeze(1)
