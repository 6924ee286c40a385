"""Ray-cast surface columns of a mesh, and its six principal-view heightmaps.

Heights come from vertical rays through the pixel centres (trimesh ray casting,
embree when installed): the first hit from above gives a column's upper
surface, the first hit from below its lower one, so meshes need not be
watertight. The mesh vertices inside each pixel's column count too: they make
thin parts and tips between pixel centres show, put the object's lowest point
into its bottom heightmap and give even a tiny object a footprint of at least
one pixel. The principal views describe an object to the sequence planner; the
per-orientation top/bottom heightmaps (packing_planner.geometry.object_heightmaps) use
the same columns.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import trimesh

_CEIL_TOLERANCE = 1e-6  # pixels: an extent of 50.000001 px still needs 50 pixels


class ObjectHeightmapError(ValueError):
    """An object heightmap cannot be made (bad mesh, pixel size or canvas)."""


@dataclass(frozen=True)
class SurfaceColumns:
    """Extreme depths of a mesh per pixel column of a view frame (depth = third axis)."""

    upper: np.ndarray  # float64 (h, w), max depth in the column, -inf where empty
    lower: np.ndarray  # float64 (h, w), min depth in the column, +inf where empty
    bounds_min: np.ndarray  # (3,) AABB min of the mesh in the view frame
    bounds_max: np.ndarray  # (3,) AABB max


def grid_cells(extent: float, pixel_size: float) -> int:
    return max(1, math.ceil(extent / pixel_size - _CEIL_TOLERANCE))


def vertical_hit_depth(
    corners: np.ndarray, points_u: np.ndarray, points_v: np.ndarray
) -> np.ndarray:
    """Depth where the vertical lines through (u, v) cross the planes of the hit triangles.

    corners: (3, m, 3) = (u, v, depth) of each triangle's three corners. Computed
    in float64 (embree only says which triangle a ray hits); clamped to each
    triangle's depth range so near-vertical triangles stay well behaved.
    """
    corner_u, corner_v, corner_depth = corners
    edge_a = corners[:, :, 1] - corners[:, :, 0]
    edge_b = corners[:, :, 2] - corners[:, :, 0]
    normal_u = edge_a[1] * edge_b[2] - edge_a[2] * edge_b[1]
    normal_v = edge_a[2] * edge_b[0] - edge_a[0] * edge_b[2]
    normal_depth = edge_a[0] * edge_b[1] - edge_a[1] * edge_b[0]
    with np.errstate(divide="ignore", invalid="ignore"):
        depth = (
            corner_depth[:, 0]
            - (normal_u * (points_u - corner_u[:, 0]) + normal_v * (points_v - corner_v[:, 0]))
            / normal_depth
        )
    depth_min, depth_max = corner_depth.min(axis=1), corner_depth.max(axis=1)
    depth = np.where(np.isfinite(depth), depth, 0.5 * (depth_min + depth_max))
    return np.clip(depth, depth_min, depth_max)


def surface_columns(
    mesh: trimesh.Trimesh, frame_rotation: np.ndarray, pixel_size: float
) -> SurfaceColumns:
    """Extreme depths per pixel column of the view frame p' = frame_rotation @ p."""
    coords = frame_rotation @ np.asarray(mesh.vertices, dtype=np.float64).T  # (3, n): u, v, depth
    bounds_min, bounds_max = coords.min(axis=1), coords.max(axis=1)
    rows = grid_cells(bounds_max[0] - bounds_min[0], pixel_size)
    cols = grid_cells(bounds_max[1] - bounds_min[1], pixel_size)

    centres_u = bounds_min[0] + (np.arange(rows) + 0.5) * pixel_size
    centres_v = bounds_min[1] + (np.arange(cols) + 0.5) * pixel_size
    grid_u, grid_v = (grid.ravel() for grid in np.meshgrid(centres_u, centres_v, indexing="ij"))
    margin = 0.1 * float(np.max(bounds_max - bounds_min)) + 1e-3
    # Rays are mapped into the mesh frame (p = R^T p'), so one ray structure serves every frame.
    # The first hit going down is the column's upper surface, going up its lower one.
    depth_axis = frame_rotation[2]
    faces = np.asarray(mesh.faces)
    ray_indices, hit_depths = [], []
    for start_depth, direction in ((bounds_max[2] + margin, -1.0), (bounds_min[2] - margin, 1.0)):
        origins = np.column_stack([grid_u, grid_v, np.full(grid_u.size, start_depth)])
        directions = np.broadcast_to(direction * depth_axis, origins.shape)
        hit_triangle = mesh.ray.intersects_first(origins @ frame_rotation, directions)
        hit = np.flatnonzero(hit_triangle >= 0)
        ray_indices.append(hit)
        corners = coords[:, faces[hit_triangle[hit]]]
        hit_depths.append(vertical_hit_depth(corners, grid_u[hit], grid_v[hit]))

    vertex_rows = np.clip(((coords[0] - bounds_min[0]) // pixel_size).astype(np.int64), 0, rows - 1)
    vertex_cols = np.clip(((coords[1] - bounds_min[1]) // pixel_size).astype(np.int64), 0, cols - 1)
    cell_index = np.concatenate([*ray_indices, vertex_rows * cols + vertex_cols])
    depth = np.concatenate([*hit_depths, coords[2]])

    upper = np.full(rows * cols, -np.inf)
    lower = np.full(rows * cols, np.inf)
    np.maximum.at(upper, cell_index, depth)
    np.minimum.at(lower, cell_index, depth)
    return SurfaceColumns(
        upper=upper.reshape(rows, cols),
        lower=lower.reshape(rows, cols),
        bounds_min=bounds_min,
        bounds_max=bounds_max,
    )


def check_mesh_inputs(mesh: trimesh.Trimesh, pixel_size: float) -> None:
    if len(mesh.vertices) == 0 or len(mesh.faces) == 0:
        raise ObjectHeightmapError("mesh has no vertices or faces; load a non-empty mesh")
    if not np.all(np.isfinite(mesh.vertices)):
        raise ObjectHeightmapError("mesh has non-finite vertex coordinates; repair the mesh")
    if not pixel_size > 0:
        raise ObjectHeightmapError(f"pixel_size must be positive (metres), got {pixel_size}")


# View frames p' = F @ p: rows along p'[0], columns along p'[1], depth along p'[2].
_X_VIEW_FRAME = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])  # rows y, cols z
_Y_VIEW_FRAME = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0]])  # rows x, cols z
_Z_VIEW_FRAME = np.eye(3)  # rows x, cols y

PRINCIPAL_VIEW_NAMES = ("front", "rear", "left", "right", "top", "bottom")


def principal_views(
    mesh: trimesh.Trimesh, pixel_size: float, canvas_shape: tuple[int, int]
) -> np.ndarray:
    """Six principal-view heightmaps of a mesh in its given pose, float32 (6, rows, cols).

    In the order of PRINCIPAL_VIEW_NAMES:
      front  looks along +x (camera on the -x side), image rows = y, cols = z
      rear   looks along -x,                         image rows = y, cols = z
      left   looks along +y (camera on the -y side), image rows = x, cols = z
      right  looks along -y,                         image rows = x, cols = z
      top    looks along -z (down),                  image rows = x, cols = y
      bottom looks along +z (up),                    image rows = x, cols = y
    Coordinates increase with the row/column index in every view (no mirroring),
    so opposite views are pixel-aligned. A view's zero plane is the bounding-box
    face opposite the camera, and each pixel holds the distance from that plane
    to the surface the camera sees (a cuboid's top view is its height
    everywhere); 0 where the object is absent. Each view is centred in the canvas.
    """
    check_mesh_inputs(mesh, pixel_size)
    canvas_rows, canvas_cols = canvas_shape
    views = np.zeros((6, canvas_rows, canvas_cols), dtype=np.float32)
    # (view frame, slot of the view whose camera sees the min-depth side, slot seeing the max side)
    view_slots = ((_X_VIEW_FRAME, 0, 1), (_Y_VIEW_FRAME, 2, 3), (_Z_VIEW_FRAME, 5, 4))
    for frame, sees_min_side, sees_max_side in view_slots:
        columns = surface_columns(mesh, frame, pixel_size)
        rows, cols = columns.upper.shape
        if rows > canvas_rows or cols > canvas_cols:
            raise ObjectHeightmapError(
                f"{PRINCIPAL_VIEW_NAMES[sees_min_side]}/{PRINCIPAL_VIEW_NAMES[sees_max_side]} "
                f"views need {rows}x{cols} pixels of {pixel_size} m but the canvas is "
                f"{canvas_rows}x{canvas_cols}; enlarge the canvas or the pixel size"
            )
        covered = np.isfinite(columns.lower)
        row0, col0 = (canvas_rows - rows) // 2, (canvas_cols - cols) // 2
        window = (slice(row0, row0 + rows), slice(col0, col0 + cols))
        views[sees_min_side][window] = np.where(covered, columns.bounds_max[2] - columns.lower, 0.0)
        views[sees_max_side][window] = np.where(covered, columns.upper - columns.bounds_min[2], 0.0)
    return views


def square_principal_views(mesh: trimesh.Trimesh, pixel_size: float) -> np.ndarray:
    """principal_views on a square canvas just big enough for the mesh's largest extent (as sim_node sends them)."""
    check_mesh_inputs(mesh, pixel_size)
    side = grid_cells(float(np.max(mesh.extents)), pixel_size)
    return principal_views(mesh, pixel_size, (side, side))
