"""Static stability of a heightmap placement (Stable HM's filter).

A rigid object resting on rigid supports under gravity can be held by
non-negative vertical contact forces exactly when its centre of mass projects
into the convex hull of its contact points (force and moment balance). Contacts
are the footprint pixels whose bottom surface lies within a tolerance of the
box heightmap below them. Because a heightmap only approximates the contacts
(a rounded bottom has many pixels near its single touching point), the test
also asks for robustness: the object must tilt by at least `min_tilt` before
its centre of mass leaves the support polygon (margin >= com height x tan).
Measured on 150 single placements of hard objects on the floor, this agrees
with PyBullet's verdict in 89 % of cases (79 % for plain balance).
"""
from __future__ import annotations

import math

import cv2
import numpy as np

from packing_planner.geometry.object_heightmaps import OrientedHeightmaps


def tipping_angle(
    box_heightmap: np.ndarray,
    heightmaps: OrientedHeightmaps,
    corner: tuple[int, int],
    z: float,
    pixel_size: float,
    contact_tolerance: float,
    min_support: int,
) -> float:
    """Tilt (rad) that brings the centre of mass over the support polygon's edge.

    Positive when the centre of mass is inside the polygon, negative outside,
    -inf with fewer than `min_support` contact pixels.
    """
    i, j = corner
    h, w = heightmaps.bottom.shape
    gap = (z + heightmaps.bottom) - box_heightmap[i : i + h, j : j + w]
    contact = gap <= contact_tolerance
    rows, cols = np.nonzero(contact)
    if rows.size < min_support:
        return -math.inf
    points = np.stack([(rows + 0.5) * pixel_size, (cols + 0.5) * pixel_size], axis=1).astype(np.float32)
    hull = cv2.convexHull(points)
    com = heightmaps.com_offset
    margin = cv2.pointPolygonTest(hull, (float(com[0]), float(com[1])), True)
    com_height = max(float(com[2] - heightmaps.bottom[contact].mean()), pixel_size)
    return math.atan2(margin, com_height)


def is_statically_stable(
    box_heightmap: np.ndarray,
    heightmaps: OrientedHeightmaps,
    corner: tuple[int, int],
    z: float,
    pixel_size: float,
    contact_tolerance: float,
    min_support: int,
    min_tilt: float = 0.0,
) -> bool:
    """True if the centre of mass stays over the support polygon for tilts up to min_tilt."""
    angle = tipping_angle(box_heightmap, heightmaps, corner, z, pixel_size, contact_tolerance, min_support)
    return angle >= min_tilt
