"""On-disk cache of preprocessed meshes: content keys, atomic writes, multi-part OBJ files.

Entries are keyed by the bytes of the input mesh plus the parameters that
shaped the result, so an edited mesh file or a changed parameter gives a new
entry and stale ones are never read. Files are written to a temporary name and
renamed, so parallel workers and interrupted runs never leave half a file.

A multi-part OBJ holds one `o part_<i>` group per part (PyBullet turns such a
file into a compound of convex shapes); vertices are metres.
"""
from __future__ import annotations

import hashlib
import json
import os
import tempfile
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

Part = tuple[np.ndarray, np.ndarray]  # (vertices (n, 3) float, triangles (m, 3) int)


def bytes_digest(data: bytes) -> str:
    """SHA-256 of some bytes, as hex."""
    return hashlib.sha256(data).hexdigest()


def file_digest(path: str | Path) -> str:
    """SHA-256 of a file's bytes (raises OSError when it cannot be read)."""
    return bytes_digest(Path(path).read_bytes())


def cache_key(digest: str, params: Mapping[str, Any]) -> str:
    """Key of a cache entry: the input's digest combined with the parameters."""
    text = json.dumps({"digest": digest, **params}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:32]


def _write_atomic(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, tmp_name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(handle, "w") as tmp_file:
            tmp_file.write(text)
        os.replace(tmp_name, path)
    except BaseException:
        Path(tmp_name).unlink(missing_ok=True)
        raise


def write_json(path: Path, data: Mapping[str, Any]) -> None:
    """Write a JSON file atomically."""
    _write_atomic(path, json.dumps(data, indent=1, sort_keys=True))


def read_json(path: Path) -> dict[str, Any] | None:
    """The JSON content of a cache file, or None when it is missing or unreadable."""
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def write_obj_parts(path: Path, parts: Sequence[Part]) -> None:
    """Write triangle meshes as one OBJ with an `o part_<i>` group per part, atomically."""
    lines: list[str] = []
    offset = 1
    for index, (vertices, triangles) in enumerate(parts):
        lines.append(f"o part_{index}")
        lines.extend(f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in np.asarray(vertices, float))
        lines.extend(f"f {a} {b} {c}" for a, b, c in np.asarray(triangles, np.int64) + offset)
        offset += len(vertices)
    _write_atomic(path, "\n".join(lines) + "\n")


def read_obj_parts(path: str | Path) -> list[Part]:
    """Read an OBJ file as one triangle mesh per `o` (or `g`) group.

    Faces may use the `v/vt/vn` forms and negative indices; polygons are fanned
    into triangles. Groups without faces are skipped. Raises OSError when the
    file cannot be read and ValueError when a line is malformed.
    """
    vertices: list[list[float]] = []
    groups: list[list[list[int]]] = [[]]
    for line_number, line in enumerate(Path(path).read_text(errors="replace").splitlines(), 1):
        fields = line.split()
        if not fields:
            continue
        try:
            if fields[0] == "v":
                vertices.append([float(value) for value in fields[1:4]])
            elif fields[0] == "f":
                corners = [int(field.split("/")[0]) for field in fields[1:]]
                corners = [c - 1 if c > 0 else len(vertices) + c for c in corners]
                groups[-1].extend([corners[0], b, c] for b, c in zip(corners[1:-1], corners[2:]))
            elif fields[0] in ("o", "g") and groups[-1]:
                groups.append([])
        except ValueError as err:
            raise ValueError(f"line {line_number}: {line.strip()!r}: {err}") from err
    all_vertices = np.asarray(vertices, dtype=float).reshape(-1, 3)
    parts = []
    for triangles in groups:
        if not triangles:
            continue
        triangles_array = np.asarray(triangles, dtype=np.int64)
        if triangles_array.min() < 0 or triangles_array.max() >= len(all_vertices):
            raise ValueError(f"a face refers to a vertex that does not exist ({len(all_vertices)} vertices)")
        used, local = np.unique(triangles_array, return_inverse=True)
        parts.append((all_vertices[used], local.reshape(-1, 3)))
    return parts
