"""Turn a mesh file into an ObjectModel: repair, resting pose, canonical frame, volume.

Steps (all lengths metres):
1. Load and scale to metres. Files split into convex parts (pybullet random_urdfs)
   keep their parts, each replaced by its convex hull.
2. Repair: merge duplicate vertices (texture seams), drop degenerate faces,
   cancel back-to-back duplicate faces (the zero-volume flaps that make 20 YCB
   scans non-watertight) and keep one of same-facing duplicates, make the
   winding consistent, close each boundary loop (hole) with a fan around its
   centroid, turn the normals outward. `watertight` reports the file's surface
   before this repair.
3. Volume and centre of mass: exact mass properties when the surface is closed
   (every directed edge matched by its reverse); the union of the convex parts
   sampled on a grid for part files; otherwise the voxelized, filled mesh
   (interior voxels plus half the surface voxels). Never `mesh.volume` of an
   open mesh.
4. Resting pose ("stable in the plane"), on the convex hull: every hull
   triangle drains, by tipping over the edge beyond which the centre of mass
   projects, into a facet on which the centre of mass projects inside; a
   stable facet's probability is the solid angle (seen from the centre of
   mass) of the triangles draining into it, over 4 pi. Stable facets with
   nearly equal normals form one pose (a cylinder's side strips); of the poses
   at least half as probable as the likeliest, the one with the lowest centre
   of mass is taken (see _resting_facet). About 10 ms per YCB mesh (median;
   trimesh.poses.compute_stable_poses took 0.1-42 s).
5. Canonical frame: that facet down, yaw turned so the footprint's bounding
   rectangle is the smallest with its long side along x, lowest point at z=0,
   bounding box centred at x=y=0.

The result is cached by mesh bytes and parameters (see packing_sim.mesh_cache);
the box-fit check and the easy/hard label are applied on every load, so
changing the box or the thresholds needs no new analysis.
"""
from __future__ import annotations

import logging
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import trimesh
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import ConvexHull, QhullError, cKDTree

from packing_sim.config import BoxSpec, PoolConfig
from packing_sim.mesh_cache import cache_key, file_digest, read_json, read_obj_parts, write_json, write_obj_parts
from packing_sim.mesh_sources import MeshSource
from packing_sim.object_model import MeshError, ObjectModel

LOG = logging.getLogger(__name__)

ANALYSIS_VERSION = 4  # bump when the analysis below changes its results
VOXEL_BUDGET = 2_000_000  # voxels in the bounding box (fallback for open meshes), 64-256 along the largest side
SAMPLES_ALONG_LARGEST_SIDE = 64  # grid sampling of convex-part unions
MIN_SAMPLES_ALONG_SMALLEST_SIDE = 12
MAX_GRID_SAMPLES = 4_000_000
CLOSED_VOLUME_TOLERANCE = 0.01  # a closed surface enclosing more than its hull has overlapping shells
RESTING_GROUP_ANGLE = np.radians(20)  # stable facets this close in normal count as one resting pose
LIKELY_POSE_FRACTION = 0.5  # poses this probable relative to the likeliest compete on height
EQUAL_HEIGHT_TOLERANCE = 0.05  # centre-of-mass heights within 5% count as equal
MIN_SIDE = 1e-4  # metres; a mesh thinner than this along a principal axis is flat


def shape_difficulty(bbox_fill: float, convexity: float, thinness: float, pool: PoolConfig) -> str:
    """"easy" when all three regularity measures reach the pool's thresholds, else "hard"."""
    regular = (
        bbox_fill >= pool.easy_min_bbox_fill
        and convexity >= pool.easy_min_convexity
        and thinness >= pool.easy_min_thinness
    )
    return "easy" if regular else "hard"


def analyse_mesh(
    source: MeshSource, pool: PoolConfig, box: BoxSpec, cache: Path, face_limit: int | None = None
) -> ObjectModel:
    """Analyse one mesh (or load its cached analysis); raises MeshError when it is unusable.

    `face_limit`: a file with more triangles is refused (user files; the pool's are trusted).
    The returned model has `collision_path=""`; see packing_sim.object_sets.with_collision.
    """
    mesh_path, info_path = _entry_paths(source, pool, cache)
    info = _cached_info(mesh_path, info_path)
    if info is None:
        try:
            parts, watertight = _load_parts(source, face_limit)
            info, canonical_parts = _canonicalise(parts, watertight, source)
        except QhullError as err:
            raise MeshError(source.path, f"has no proper convex hull (degenerate geometry): {err}") from err
        info["source_faces"] = sum(len(part.faces) for part in parts)
        simplified = _decimated(canonical_parts, pool.max_faces)
        write_obj_parts(mesh_path, [(part.vertices, part.faces) for part in simplified])
        write_json(info_path, info)
    elif face_limit is not None and info["source_faces"] > face_limit:
        _refuse_faces(source.path, info["source_faces"], face_limit)
    return _model(info, source, mesh_path, pool, box)


def _refuse_faces(path: str, faces: int, limit: int) -> None:
    raise MeshError(path, f"has {faces} triangles; the limit is {limit} (limits.max_mesh_faces): decimate it first")


def _decimated(parts: Sequence[trimesh.Trimesh], max_faces: int) -> list[trimesh.Trimesh]:
    """Parts with at most about max_faces faces in all (quadric decimation), for fast scans and rays.

    Volume, centre of mass and the resting pose come from the full mesh before this.
    """
    total = sum(len(part.faces) for part in parts)
    if total <= max_faces:
        return list(parts)
    out = []
    for part in parts:
        target = max(8, int(len(part.faces) * max_faces / total))
        out.append(part.simplify_quadric_decimation(face_count=target) if len(part.faces) > target else part)
    return out


def cached_analysis(source: MeshSource, pool: PoolConfig, box: BoxSpec, cache: Path) -> ObjectModel | None:
    """The model from the cache, or None when this mesh has not been analysed yet (MeshError if unusable)."""
    mesh_path, info_path = _entry_paths(source, pool, cache)
    info = _cached_info(mesh_path, info_path)
    return None if info is None else _model(info, source, mesh_path, pool, box)


def _cached_info(mesh_path: Path, info_path: Path) -> dict[str, Any] | None:
    return read_json(info_path) if mesh_path.exists() else None


def _entry_paths(source: MeshSource, pool: PoolConfig, cache: Path) -> tuple[Path, Path]:
    """Cache files (canonical OBJ, metrics JSON) of a source; MeshError when it cannot be read."""
    try:
        digest = file_digest(source.path)
    except OSError as err:
        raise MeshError(source.path, f"cannot read the file ({err.strerror or err})") from err
    params = {
        "scale": source.scale,
        "convex_parts": source.convex_parts,
        "max_faces": pool.max_faces,
        "version": ANALYSIS_VERSION,
    }
    mesh_path = Path(cache) / "models" / f"{cache_key(digest, params)}.obj"
    return mesh_path, mesh_path.with_suffix(".json")


def _model(info: dict[str, Any], source: MeshSource, mesh_path: Path, pool: PoolConfig, box: BoxSpec) -> ObjectModel:
    extents = tuple(float(value) for value in info["extents"])
    box_sides = sorted((box.length, box.width, box.height))
    if any(side > limit for side, limit in zip(sorted(extents), box_sides)):
        raise MeshError(
            source.path,
            f"too large for the {box.length} x {box.width} x {box.height} m box in every axis-aligned "
            f"orientation (extents {np.round(extents, 3).tolist()} m); scale it down (mesh_scale)",
        )
    return ObjectModel(
        name=source.name,
        source_path=source.path,
        mesh_path=str(mesh_path),
        collision_path="",
        volume=float(info["volume"]),
        extents=extents,
        center_of_mass=tuple(float(value) for value in info["center_of_mass"]),
        bbox_fill=float(info["bbox_fill"]),
        convexity=float(info["convexity"]),
        thinness=float(info["thinness"]),
        watertight=bool(info["watertight"]),
        difficulty=shape_difficulty(info["bbox_fill"], info["convexity"], info["thinness"], pool),
    )


def _load_parts(source: MeshSource, face_limit: int | None = None) -> tuple[list[trimesh.Trimesh], bool]:
    """The source's mesh in metres, repaired (convex-part files: one hull per part), and
    whether the file's surface was watertight once duplicate vertices were merged."""
    if source.convex_parts:
        try:
            raw_parts = read_obj_parts(source.path)
        except (OSError, ValueError) as err:
            raise MeshError(source.path, f"cannot be read as a multi-part OBJ file ({err})") from err
        hulls = []
        for vertices, _ in raw_parts:
            _check_vertices(vertices, source.path)
            try:
                hulls.append(trimesh.convex.convex_hull(vertices * source.scale))
            except QhullError:
                LOG.debug("%s: skipping a flat convex part", source.path)
        if not hulls:
            raise MeshError(source.path, "has no convex part with volume (all parts are flat or empty)")
        return hulls, True
    try:
        loaded = trimesh.load(source.path, force="mesh", process=False)
    except Exception as err:  # trimesh's loaders raise many types for malformed files
        raise MeshError(source.path, f"cannot be parsed as a mesh ({type(err).__name__}: {err})") from err
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        raise MeshError(source.path, "holds no triangles (empty mesh)")
    if face_limit is not None and len(loaded.faces) > face_limit:
        _refuse_faces(source.path, len(loaded.faces), face_limit)
    _check_vertices(loaded.vertices, source.path)
    mesh = trimesh.Trimesh(np.asarray(loaded.vertices) * source.scale, np.asarray(loaded.faces), process=False)
    _check_not_flat(mesh.vertices, source.path)
    mesh.merge_vertices()
    watertight = mesh.is_watertight
    return [_repaired(mesh, source.path)], watertight


def _check_vertices(vertices: np.ndarray, path: str) -> None:
    if len(vertices) == 0:
        raise MeshError(path, "holds no vertices (empty mesh)")
    if not np.isfinite(vertices).all():
        raise MeshError(path, "has non-finite (NaN or infinite) vertex coordinates")


def _check_not_flat(vertices: np.ndarray, path: str) -> None:
    """MeshError when the vertices lie in a plane (or on a line), in any orientation."""
    centred = vertices - vertices.mean(axis=0)
    principal_axes = np.linalg.svd(centred, full_matrices=False)[2]
    extents = np.ptp(centred @ principal_axes.T, axis=0)
    if extents.min() < MIN_SIDE:
        raise MeshError(
            path, f"is flat (zero volume): {np.round(extents, 6).tolist()} m along its principal axes after scaling"
        )


def _repaired(mesh: trimesh.Trimesh, path: str) -> trimesh.Trimesh:
    mesh.update_faces(mesh.nondegenerate_faces())
    mesh.update_faces(_cancelled_duplicates(mesh.faces))
    mesh.remove_unreferenced_vertices()
    if len(mesh.faces) == 0:
        raise MeshError(path, "holds only degenerate (zero-area) triangles")
    trimesh.repair.fix_winding(mesh)
    filled = _filled_holes(mesh)
    if filled is not None:
        mesh = filled
    trimesh.repair.fix_inversion(mesh)
    return mesh


def _cancelled_duplicates(faces: np.ndarray) -> np.ndarray:
    """Mask keeping one face of each same-orientation duplicate; back-to-back pairs cancel out."""
    first = faces.argmin(axis=1)
    rolled = np.take_along_axis(faces, (first[:, None] + np.arange(3)) % 3, axis=1)
    positive = rolled[:, 1] < rolled[:, 2]
    _, group, counts = np.unique(np.sort(faces, axis=1), axis=0, return_inverse=True, return_counts=True)
    group = group.ravel()
    net = np.bincount(group, weights=np.where(positive, 1, -1), minlength=len(counts)).astype(np.int64)
    keep = counts[group] == 1
    order = np.argsort(group, kind="stable")
    starts = np.cumsum(counts) - counts
    for index in np.flatnonzero(counts > 1):
        members = order[starts[index] : starts[index] + counts[index]]
        facing = positive[members] if net[index] > 0 else ~positive[members]
        keep[members[facing][: abs(net[index])]] = True
    return keep


def _filled_holes(mesh: trimesh.Trimesh) -> trimesh.Trimesh | None:
    """The mesh with each boundary loop closed by a fan around its centroid.

    None when the boundary is not a set of simple loops (a non-manifold edge or
    vertex), which leaves the mesh to the voxel fallback.
    """
    edges = mesh.faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2).astype(np.int64)
    count = len(mesh.vertices)
    boundary = edges[~np.isin(edges[:, 0] * count + edges[:, 1], edges[:, 1] * count + edges[:, 0])]
    if len(boundary) == 0:
        return mesh
    if len(np.unique(boundary[:, 0])) != len(boundary):
        return None
    following = dict(zip(boundary[:, 0].tolist(), boundary[:, 1].tolist()))
    vertices, faces, seen = [mesh.vertices], [mesh.faces], set()
    for start in boundary[:, 0].tolist():
        if start in seen:
            continue
        loop, vertex = [start], following[start]
        seen.add(start)
        while vertex != start:
            if vertex in seen or vertex not in following:
                return None
            loop.append(vertex)
            seen.add(vertex)
            vertex = following[vertex]
        loop_array = np.array(loop)
        centre_index = count + len(vertices) - 1
        vertices.append(mesh.vertices[loop_array].mean(axis=0, keepdims=True))
        # the boundary edge a->b lies in an existing face, so the new face holds b->a
        faces.append(np.column_stack([np.roll(loop_array, -1), loop_array, np.full(len(loop), centre_index)]))
    return trimesh.Trimesh(np.vstack(vertices), np.vstack(faces), process=False)


def _is_closed(mesh: trimesh.Trimesh) -> bool:
    """True when every directed edge is matched by its reverse (a closed, oriented surface)."""
    edges = mesh.faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2).astype(np.int64)
    count = len(mesh.vertices)
    forward = np.sort(edges[:, 0] * count + edges[:, 1])
    backward = np.sort(edges[:, 1] * count + edges[:, 0])
    return bool(np.array_equal(forward, backward))


def _canonicalise(
    parts: Sequence[trimesh.Trimesh], watertight: bool, source: MeshSource
) -> tuple[dict[str, Any], list[trimesh.Trimesh]]:
    """Metrics (canonical frame) and the parts moved into the canonical frame."""
    whole = trimesh.util.concatenate(list(parts)) if len(parts) > 1 else parts[0]
    _check_not_flat(whole.vertices, source.path)
    hull = whole.convex_hull
    volume, center_of_mass, method = _volume_and_center(parts, whole, hull.volume, source.path)
    rotation = _resting_rotation(hull, center_of_mass)
    rotation = _footprint_yaw(hull.vertices @ rotation.T) @ rotation
    rotated = whole.vertices @ rotation.T
    low, high = rotated.min(axis=0), rotated.max(axis=0)
    offset = -np.array([(low[0] + high[0]) / 2, (low[1] + high[1]) / 2, low[2]])
    transform = np.eye(4)
    transform[:3, :3] = rotation
    transform[:3, 3] = offset
    canonical_parts = [part.copy().apply_transform(transform) for part in parts]
    extents = high - low
    info = {
        "volume": volume,
        "extents": extents.tolist(),
        "center_of_mass": (rotation @ center_of_mass + offset).tolist(),
        "bbox_fill": min(1.0, volume / float(np.prod(extents))),
        "convexity": min(1.0, volume / hull.volume),
        "thinness": float(extents.min() / extents.max()),
        "watertight": bool(watertight),
        "volume_method": method,
        "parts": len(parts),
    }
    return info, canonical_parts


def _volume_and_center(
    parts: Sequence[trimesh.Trimesh], whole: trimesh.Trimesh, hull_volume: float, path: str
) -> tuple[float, np.ndarray, str]:
    if len(parts) > 1:
        volume, center = _union_of_convex_parts(parts)
        method = "convex-part grid"
    elif _is_closed(whole) and 0 < whole.volume <= hull_volume * (1 + CLOSED_VOLUME_TOLERANCE):
        volume, center, method = float(whole.volume), np.asarray(whole.center_mass), "closed surface"
    else:
        volume, center = _voxel_volume(whole)
        method = "voxels"
    if not volume > 0:
        raise MeshError(path, "encloses no volume (a flat or inside-out surface)")
    return volume, center, method


def _union_of_convex_parts(parts: Sequence[trimesh.Trimesh]) -> tuple[float, np.ndarray]:
    """Volume and centre of the union of convex parts, from a regular grid of sample points."""
    low = np.min([part.bounds[0] for part in parts], axis=0)
    high = np.max([part.bounds[1] for part in parts], axis=0)
    sides = high - low
    pitch = min(sides.max() / SAMPLES_ALONG_LARGEST_SIDE, sides.min() / MIN_SAMPLES_ALONG_SMALLEST_SIDE)
    pitch = max(pitch, (np.prod(sides) / MAX_GRID_SAMPLES) ** (1 / 3))
    axes = [np.arange(low[i] + pitch / 2, high[i], pitch) for i in range(3)]
    inside = np.zeros([len(axis) for axis in axes], dtype=bool)
    for part in parts:
        equations = ConvexHull(part.vertices).equations
        start = [int(np.searchsorted(axis, part.bounds[0][i])) for i, axis in enumerate(axes)]
        stop = [int(np.searchsorted(axis, part.bounds[1][i], side="right")) for i, axis in enumerate(axes)]
        if any(b <= a for a, b in zip(start, stop)):
            continue
        block = np.stack(
            np.meshgrid(*[axis[a:b] for axis, a, b in zip(axes, start, stop)], indexing="ij"), axis=-1
        )
        block_inside = np.all(block @ equations[:, :3].T + equations[:, 3] <= 1e-12, axis=-1)
        inside[start[0] : stop[0], start[1] : stop[1], start[2] : stop[2]] |= block_inside
    if not inside.any():
        return 0.0, np.zeros(3)
    index = np.nonzero(inside)
    center = np.array([axes[i][index[i]].mean() for i in range(3)])
    return float(inside.sum() * pitch**3), center


def _voxel_volume(mesh: trimesh.Trimesh) -> tuple[float, np.ndarray]:
    """Volume and centre of the voxelized, filled mesh: interior voxels plus half the surface voxels."""
    largest = mesh.extents.max()
    pitch = float(np.clip((np.prod(mesh.extents) / VOXEL_BUDGET) ** (1 / 3), largest / 256, largest / 64))
    origin = mesh.bounds[0] - pitch  # one empty voxel of padding on every side
    index = np.floor((_surface_samples(mesh.triangles, pitch / 2) - origin) / pitch).astype(np.int64)
    surface = np.zeros(index.max(axis=0) + 2, dtype=bool)
    surface[tuple(index.T)] = True
    solid = ndimage.binary_fill_holes(surface)
    weights = solid - 0.5 * surface
    occupied = np.nonzero(solid)
    weight_sum = float(weights.sum())
    if weight_sum <= 0:
        return 0.0, np.zeros(3)
    centres = origin + (np.column_stack(occupied) + 0.5) * pitch
    center = (centres * weights[occupied][:, None]).sum(axis=0) / weight_sum
    return weight_sum * pitch**3, center


def _surface_samples(triangles: np.ndarray, spacing: float) -> np.ndarray:
    """Points on every triangle (m, 3, 3), no two neighbours further apart than `spacing`."""
    longest = np.linalg.norm(triangles - np.roll(triangles, 1, axis=1), axis=2).max(axis=1)
    divisions = np.maximum(1, np.ceil(longest / spacing)).astype(np.int64)
    samples = []
    for count in np.unique(divisions):
        i, j = np.nonzero(np.add.outer(np.arange(count + 1), np.arange(count + 1)) <= count)
        weights = np.column_stack([count - i - j, i, j]) / count  # barycentric grid
        samples.append(np.einsum("pk,tkd->tpd", weights, triangles[divisions == count]).reshape(-1, 3))
    return np.concatenate(samples)


def _resting_rotation(hull: trimesh.Trimesh, center_of_mass: np.ndarray) -> np.ndarray:
    """Rotation (3x3) that puts the most probable stable hull facet on the plane z=0."""
    facet_of = np.full(len(hull.faces), -1)
    for facet_index, faces in enumerate(hull.facets):
        facet_of[faces] = facet_index
    single = facet_of < 0
    facet_of[single] = len(hull.facets) + np.arange(single.sum())
    facet_count = int(facet_of.max()) + 1
    normals = np.zeros((facet_count, 3))
    np.add.at(normals, facet_of, hull.face_normals * hull.area_faces[:, None])
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    probability = _stable_facet_probability(hull, facet_of, facet_count, center_of_mass)
    heights = np.full(facet_count, np.inf)  # distance from the centre of mass to each facet plane
    np.minimum.at(heights, facet_of, np.einsum("ij,ij->i", hull.triangles[:, 0] - center_of_mass, hull.face_normals))
    best = _resting_facet(normals, heights, probability)
    return trimesh.geometry.align_vectors(normals[best], [0.0, 0.0, -1.0])[:3, :3]


def _stable_facet_probability(
    hull: trimesh.Trimesh, facet_of: np.ndarray, facet_count: int, center_of_mass: np.ndarray
) -> np.ndarray:
    """Per facet: the share of directions (solid angle from the centre of mass) that settle on it."""
    triangles = hull.triangles
    normals = hull.face_normals
    depth = np.einsum("ij,ij->i", center_of_mass - triangles[:, 0], normals)
    projections = center_of_mass - depth[:, None] * normals
    barycentric = trimesh.triangles.points_to_barycentric(triangles, projections)
    inside = barycentric.min(axis=1) >= -1e-9
    if not inside.any():  # numerical corner case: the face nearest the centre of mass
        inside = depth == depth.max()
    stable = np.isin(facet_of, facet_of[inside])
    # An unstable face tips over its edge opposite the most negative barycentric coordinate.
    faces = np.arange(len(hull.faces))
    next_face = np.where(stable, faces, _edge_neighbours(hull)[faces, barycentric.argmin(axis=1)])
    for _ in range(int(np.ceil(np.log2(len(faces) + 1))) + 1):
        next_face = next_face[next_face]
    settles = stable[next_face]  # faces caught in a tipping cycle settle nowhere
    solid_angles = _solid_angles(triangles - center_of_mass)
    return np.bincount(facet_of[next_face[settles]], weights=solid_angles[settles], minlength=facet_count) / (
        4 * np.pi
    )


def _resting_facet(normals: np.ndarray, heights: np.ndarray, probability: np.ndarray) -> int:
    """The facet to rest on: the lowest of the likely resting poses (index into `normals`).

    Stable facets whose normals are within RESTING_GROUP_ANGLE (single
    linkage) form one resting pose, so the many strips of a cylinder's side or
    the facets of a scanned, slightly curved face add up instead of each
    losing to one flat end. Among the poses at least LIKELY_POSE_FRACTION as
    probable as the likeliest, the lowest centre of mass wins (a puck lies
    flat, a pencil on its side), the likelier pose among nearly equal heights;
    within the pose, its likeliest facet.
    """
    stable = np.flatnonzero(probability > 0)
    pairs = cKDTree(normals[stable]).query_pairs(2 * np.sin(RESTING_GROUP_ANGLE / 2), output_type="ndarray")
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(len(stable), len(stable)))
    group_count, group = connected_components(graph, directed=False)
    group_probability = np.bincount(group, weights=probability[stable], minlength=group_count)
    representative = np.zeros(group_count, dtype=np.int64)
    for index in np.argsort(probability[stable]):  # ascending: the likeliest facet is written last
        representative[group[index]] = stable[index]
    likely = np.flatnonzero(group_probability >= LIKELY_POSE_FRACTION * group_probability.max())
    likely_heights = heights[representative[likely]]
    low = likely[likely_heights <= likely_heights.min() * (1 + EQUAL_HEIGHT_TOLERANCE)]
    return int(representative[low[np.argmax(group_probability[low])]])


def _edge_neighbours(hull: trimesh.Trimesh) -> np.ndarray:
    """(m, 3): the face across the edge opposite each corner of each face."""
    count = len(hull.vertices)
    pairs = hull.face_adjacency_edges.astype(np.int64)
    edge_codes = np.sort(pairs, axis=1) @ np.array([count, 1])
    order = np.argsort(edge_codes)
    neighbours = np.empty((len(hull.faces), 3), dtype=np.int64)
    faces = hull.faces.astype(np.int64)
    for corner in range(3):
        a, b = faces[:, (corner + 1) % 3], faces[:, (corner + 2) % 3]
        codes = np.minimum(a, b) * count + np.maximum(a, b)
        adjacency = hull.face_adjacency[order[np.searchsorted(edge_codes[order], codes)]]
        neighbours[:, corner] = np.where(adjacency[:, 0] == np.arange(len(faces)), adjacency[:, 1], adjacency[:, 0])
    return neighbours


def _solid_angles(corners: np.ndarray) -> np.ndarray:
    """Solid angle of triangles (m, 3, 3) seen from the origin (Van Oosterom and Strackee)."""
    a, b, c = corners[:, 0], corners[:, 1], corners[:, 2]
    la, lb, lc = (np.linalg.norm(v, axis=1) for v in (a, b, c))
    numerator = np.abs(np.einsum("ij,ij->i", a, np.cross(b, c)))
    denominator = (
        la * lb * lc
        + np.einsum("ij,ij->i", a, b) * lc
        + np.einsum("ij,ij->i", a, c) * lb
        + np.einsum("ij,ij->i", b, c) * la
    )
    return 2.0 * np.arctan2(numerator, denominator)


def _footprint_yaw(points: np.ndarray) -> np.ndarray:
    """Rotation about z giving the smallest axis-aligned footprint, long side along x."""
    xy = points[:, :2]
    hull_xy = xy[ConvexHull(xy).vertices]
    edges = np.roll(hull_xy, -1, axis=0) - hull_xy
    edge_angles = np.unique(np.round(np.mod(np.arctan2(edges[:, 1], edges[:, 0]), np.pi / 2), 12))
    best_area, best_yaw, best_size = np.inf, 0.0, np.ones(2)
    for edge_angle in edge_angles:
        turned = hull_xy @ _rotation_z(-edge_angle)[:2, :2].T
        size = turned.max(axis=0) - turned.min(axis=0)
        if size[0] * size[1] < best_area * (1 - 1e-9):
            best_area, best_yaw, best_size = size[0] * size[1], -edge_angle, size
    if best_size[1] > best_size[0] * (1 + 1e-9):
        best_yaw += np.pi / 2
    return _rotation_z(best_yaw)


def _rotation_z(angle: float) -> np.ndarray:
    cos, sin = np.cos(angle), np.sin(angle)
    return np.array([[cos, -sin, 0.0], [sin, cos, 0.0], [0.0, 0.0, 1.0]])
