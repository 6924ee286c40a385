"""Object instances with their six principal-view heightmaps to and from
packing_msgs/ObjectViews and ObjectCatalog.

The views are float32 heightmaps in metres, all of one shape, in VIEW_NAMES order;
they describe the scaled instance in its canonical frame.
"""
from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np
from packing_msgs.msg import ObjectCatalog, ObjectViews

from packing_msgs_py import _checks
from packing_msgs_py.errors import MessageValidationError
from packing_msgs_py.headers import Stamp, make_header
from packing_msgs_py.heightmaps import heightmap_to_image, image_to_heightmap

VIEW_NAMES = ("front", "rear", "left", "right", "top", "bottom")
DIFFICULTIES = ("easy", "hard", "")  # ObjectViews.difficulty: the pool's shape rule; "" not known


def checked_difficulty(difficulty: str, object_id: int | None = None) -> str:
    """`difficulty` if it is one of DIFFICULTIES, else MessageValidationError naming the object."""
    if difficulty not in DIFFICULTIES:
        owner = "" if object_id is None else f"object {object_id}: "
        raise MessageValidationError(f"{owner}difficulty must be 'easy', 'hard' or '' (not known), got {difficulty!r}")
    return difficulty


def object_views_to_msg(object_id: int, name: str, mesh_path: str, scale: float, volume: float,
                        size: Sequence[float], views: np.ndarray | None,
                        frame_id: str = "object",
                        center_of_mass: Sequence[float] = (0.0, 0.0, 0.0),
                        stamp: Stamp = None, difficulty: str = "") -> ObjectViews:
    """An ObjectViews message; `views` is (6, rows, columns) in VIEW_NAMES order, metres, or
    None for an entry without views; `center_of_mass` of the scaled instance, canonical frame;
    the view images carry `stamp`; `difficulty` one of DIFFICULTIES."""
    msg = ObjectViews()
    msg.difficulty = checked_difficulty(difficulty)
    com = [float(v) for v in center_of_mass]
    if len(com) != 3 or not all(math.isfinite(v) for v in com):
        raise MessageValidationError(f"center_of_mass must be 3 finite numbers, got {list(center_of_mass)}")
    msg.center_of_mass.x, msg.center_of_mass.y, msg.center_of_mass.z = com
    msg.object_id = _checks.uint32(object_id, "object_id")
    msg.name = name
    msg.mesh_path = mesh_path
    msg.scale = _checks.positive_float(scale, "scale")
    msg.volume = _checks.positive_float(volume, "volume")
    msg.size.x, msg.size.y, msg.size.z = _extents(size)
    if views is None:
        return msg
    view_stack = np.asarray(views)
    if view_stack.ndim != 3 or view_stack.shape[0] != len(VIEW_NAMES):
        raise MessageValidationError(
            f"views must be an array of shape ({len(VIEW_NAMES)}, rows, columns) in the order "
            f"{', '.join(VIEW_NAMES)}; got shape {view_stack.shape}")
    msg.views = [heightmap_to_image(view, frame_id, stamp) for view in view_stack]
    return msg


def msg_to_object_views(msg: ObjectViews) -> dict[str, Any]:
    """The fields of an ObjectViews message; "views" is a (6, rows, columns) float32 array."""
    if len(msg.views) != len(VIEW_NAMES):
        raise MessageValidationError(
            f"object {msg.object_id} ({msg.name!r}) has {len(msg.views)} views; "
            f"{len(VIEW_NAMES)} are needed ({', '.join(VIEW_NAMES)})")
    first_shape = (msg.views[0].height, msg.views[0].width)
    views = []
    for view_name, image in zip(VIEW_NAMES, msg.views):
        try:
            views.append(image_to_heightmap(image, expected_shape=first_shape))
        except MessageValidationError as error:
            raise MessageValidationError(
                f"object {msg.object_id} ({msg.name!r}), {view_name} view: {error}") from error
    return {
        "object_id": msg.object_id,
        "name": msg.name,
        "mesh_path": msg.mesh_path,
        "scale": _checks.positive_float(msg.scale, "scale"),
        "volume": _checks.positive_float(msg.volume, "volume"),
        "size": np.array(_extents((msg.size.x, msg.size.y, msg.size.z))),
        "center_of_mass": np.array([msg.center_of_mass.x, msg.center_of_mass.y, msg.center_of_mass.z]),
        "views": np.stack(views),
        "difficulty": checked_difficulty(msg.difficulty, msg.object_id),
    }


def catalog_to_msg(objects: Iterable[ObjectViews], frame_id: str = "box",
                   stamp: Stamp = None) -> ObjectCatalog:
    """An ObjectCatalog of ObjectViews messages (see object_views_to_msg)."""
    msg = ObjectCatalog()
    msg.header = make_header(frame_id, stamp)
    msg.objects = list(objects)
    ids = [views.object_id for views in msg.objects]
    if len(set(ids)) != len(ids):
        repeated = sorted({object_id for object_id in ids if ids.count(object_id) > 1})
        raise MessageValidationError(
            f"object ids must be unique in a catalog; repeated: {repeated}")
    return msg


def msg_to_catalog(msg: ObjectCatalog) -> list[dict[str, Any]]:
    """The objects of an ObjectCatalog, each as msg_to_object_views gives it."""
    return [msg_to_object_views(views) for views in msg.objects]


def _extents(size: Sequence[float]) -> tuple[float, float, float]:
    values = tuple(size)
    if len(values) != 3:
        raise MessageValidationError(f"size must be 3 extents (x, y, z) in metres, got {values!r}")
    x, y, z = (_checks.positive_float(value, f"size[{axis}]") for axis, value in zip("xyz", values))
    return x, y, z
