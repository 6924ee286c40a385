"""Means of a heightmap over an object's footprint, or the ring around it, at every placement (numpy, OpenCV)."""
from __future__ import annotations

import cv2
import numpy as np


def footprint_ring(footprint: np.ndarray) -> np.ndarray:
    """The cells around a footprint (8-neighbours outside it), on the footprint's frame padded by one cell."""
    padded = np.pad(footprint, 1)
    return cv2.dilate(padded.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool) & ~padded


def footprint_mean(heightmap: np.ndarray, kernel: np.ndarray, wall_height: float) -> np.ndarray:
    """Per cell, the mean of `heightmap` over `kernel`'s cells with the kernel's centre cell (shape // 2) there,
    as landing.footprint_corner places a footprint; cells outside the map read `wall_height`."""
    weights = kernel.astype(np.float32) / max(int(kernel.sum()), 1)
    rows, cols = kernel.shape
    top, left = rows // 2, cols // 2
    padded = cv2.copyMakeBorder(heightmap.astype(np.float32), top, rows - 1 - top, left, cols - 1 - left,
                                cv2.BORDER_CONSTANT, value=float(wall_height))
    out = cv2.filter2D(padded, -1, weights, anchor=(left, top), borderType=cv2.BORDER_CONSTANT)
    return out[top : top + heightmap.shape[0], left : left + heightmap.shape[1]]
