"""Static stability of a heightmap placement (Stable HM's filter).

A rigid object resting on rigid supports under gravity can be held by
non-negative vertical contact forces exactly when its centre of mass projects
into the convex hull of its contact points (force and moment balance). Contacts
are the footprint pixels whose bottom surface lies within a tolerance of the
box heightmap below them.
"""
from __future__ import annotations

import cv2
import numpy as np

from ..object_heightmaps import OrientedHeightmaps


def support_margin(
    box_heightmap: np.ndarray,
    heightmaps: OrientedHeightmaps,
    corner: tuple[int, int],
    z: float,
    pixel_size: float,
    contact_tolerance: float,
    min_support: int,
) -> float:
    """Signed distance (m) of the centre of mass from the support polygon's edge.

    Positive inside, negative outside; -inf with fewer than `min_support`
    contact pixels.
    """
    i, j = corner
    h, w = heightmaps.bottom.shape
    gap = (z + heightmaps.bottom) - box_heightmap[i : i + h, j : j + w]
    rows, cols = np.nonzero(gap <= contact_tolerance)
    if rows.size < min_support:
        return -np.inf
    points = np.stack([(rows + 0.5) * pixel_size, (cols + 0.5) * pixel_size], axis=1).astype(np.float32)
    hull = cv2.convexHull(points)
    com = heightmaps.com_offset
    return float(cv2.pointPolygonTest(hull, (float(com[0]), float(com[1])), True))


def is_statically_stable(
    box_heightmap: np.ndarray,
    heightmaps: OrientedHeightmaps,
    corner: tuple[int, int],
    z: float,
    pixel_size: float,
    contact_tolerance: float,
    min_support: int,
) -> bool:
    """True if the centre of mass lies over the support polygon (force balance possible)."""
    margin = support_margin(box_heightmap, heightmaps, corner, z, pixel_size, contact_tolerance, min_support)
    return margin >= 0.0
