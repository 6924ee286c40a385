"""Block pooling of heightmaps to a coarser grid (the heuristics' search, the networks' working resolution).

Exact: a block's value is the maximum (or minimum) of its pixels, NaN if one of
them is NaN, as numpy's reductions give it; edge blocks may be cut.
"""

from __future__ import annotations

import numpy as np


def downsample_max(heightmap: np.ndarray, factor: int) -> np.ndarray:
    """Block maximum over factor x factor pixels, shape ceil(n / factor); edge blocks may be cut."""
    if int(factor) != factor or factor < 1:
        raise ValueError(f"downsampling factor must be a positive integer, got {factor}")
    factor = int(factor)
    array = np.asarray(heightmap, dtype=np.float32)
    rows, cols = array.shape
    if rows % factor or cols % factor:
        padded = np.full((-(-rows // factor) * factor, -(-cols // factor) * factor), -np.inf, dtype=np.float32)
        padded[:rows, :cols] = array
        array = padded
    # the maximum of the factor**2 strided sub-grids: 20-35 x faster than a reshape's max(axis=(1, 3))
    out = array[::factor, ::factor].copy()
    for row in range(factor):
        for col in range(factor):
            if row or col:
                np.maximum(out, array[row::factor, col::factor], out=out)
    return out


def downsample_min(heightmap: np.ndarray, factor: int) -> np.ndarray:
    """Block minimum over factor x factor pixels (downsample_max of the negated map)."""
    return -downsample_max(-np.asarray(heightmap, dtype=np.float32), factor)
