"""The learned worker's input planes for one orientation (numpy only; no torch here).

Per orientation, at the worker's working resolution (the box heightmap's
pixels grouped factor x factor): the box heightmap (block maximum), the
landing-height map of Eq. 1 (exact at box resolution, then block maximum;
positions crossing a wall read as the lid), its legal mask (block: any legal
position), and the object's top and bottom heightmaps in this orientation
centred on a canvas of the same size (the paper's "crop and alignment").
Heights are divided by the box height, so every plane lies in [0, 1]. A
placement's centre pixel (row, col) at box resolution scores at
(row // factor, col // factor).

Two optional planes (a worker's checkpoint names the channels it was trained
on) give the U-Net object-aligned means it would otherwise have to learn to
form for every shape: "support_mean", the mean box height under the object's
footprint with its centre at each cell (with the landing plane: the gap under
it, HM's term), and "ring_mean", the mean height of the cells just outside the footprint, walls
counting as the lid (with the landing plane: how much of its sides would touch
something, the side-contact teacher's term). Both are one correlation of the
working-resolution box heightmap with the footprint (geometry.footprint_sums).
"""
from __future__ import annotations

import numpy as np

from packing_sim.config import BoxSpec

from packing_planner.geometry.footprint_sums import footprint_mean, footprint_ring
from packing_planner.geometry.pooling import downsample_max
from packing_planner.geometry.landing import legal_mask
from packing_planner.geometry.object_heightmaps import OrientedHeightmaps

CHANNELS = ("box", "landing", "legal", "object_top", "object_bottom")  # a worker's planes unless it names more
CONTACT_CHANNELS = ("support_mean", "ring_mean")
KNOWN_CHANNELS = CHANNELS + CONTACT_CHANNELS


def working_shape(box: BoxSpec, factor: int) -> tuple[int, int]:
    """Shape of the planes: the box heightmap's, divided by factor (rounded up)."""
    return -(-box.shape[0] // factor), -(-box.shape[1] // factor)


def canvas(image: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """`image` centred on a zero canvas of `shape` (cropped symmetrically when larger)."""
    out = np.zeros(shape, np.float32)
    rows, cols = min(image.shape[0], shape[0]), min(image.shape[1], shape[1])
    top, left = (image.shape[0] - rows) // 2, (image.shape[1] - cols) // 2
    r0, c0 = (shape[0] - rows) // 2, (shape[1] - cols) // 2
    out[r0 : r0 + rows, c0 : c0 + cols] = image[top : top + rows, left : left + cols]
    return out


def orientation_planes(
    box_heightmap: np.ndarray, oriented: OrientedHeightmaps, landing: np.ndarray, box: BoxSpec, factor: int,
    channels: tuple[str, ...] = CHANNELS,
) -> np.ndarray:
    """float32 (len(channels), *working_shape) input planes of one orientation; `landing` at box resolution."""
    unknown = [name for name in channels if name not in KNOWN_CHANNELS]
    if unknown:
        raise ValueError(f"unknown worker input channels {unknown}; known: {KNOWN_CHANNELS}")
    shape = working_shape(box, factor)
    legal = legal_mask(landing, oriented.height, box.height)
    reachable = np.where(np.isfinite(landing), landing, box.height)
    footprint = oriented.footprint
    bottom = np.where(footprint, oriented.bottom, 0.0)
    coarse_box = downsample_max(box_heightmap, factor)
    planes = {
        "box": coarse_box,
        "landing": downsample_max(reachable, factor),
        "legal": downsample_max(legal.astype(np.float32), factor),
        "object_top": canvas(downsample_max(oriented.top, factor), shape),
        "object_bottom": canvas(downsample_max(bottom, factor), shape),
    }
    if any(name in CONTACT_CHANNELS for name in channels):
        coarse_footprint = downsample_max(footprint.astype(np.float32), factor) > 0
        planes["support_mean"] = footprint_mean(coarse_box, coarse_footprint, box.height)
        planes["ring_mean"] = footprint_mean(coarse_box, footprint_ring(coarse_footprint), box.height)
    stacked = np.stack([planes[name] for name in channels])
    stacked[[i for i, name in enumerate(channels) if name != "legal"]] /= np.float32(box.height)
    return np.clip(stacked, 0.0, 1.0).astype(np.float32)
