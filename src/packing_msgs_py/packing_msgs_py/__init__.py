"""Conversions between numpy arrays / packing plans and packing_msgs, sensor_msgs and
geometry_msgs messages, with strict validation (no ROS node code).

Heightmaps are float32 metres; poses are in the box frame (origin at the inner
bottom corner of the box, z up) with quaternions (x, y, z, w).

`packing_msgs_py.plan` (the plan dataclasses) needs no ROS at all; the
conversion functions below are imported on first use, so the engine can use
the plan types on a machine without ROS.
"""
from importlib import import_module

_EXPORTS = {
    "DIFFICULTIES": "catalog",
    "VIEW_NAMES": "catalog",
    "checked_difficulty": "catalog",
    "catalog_to_msg": "catalog",
    "msg_to_catalog": "catalog",
    "msg_to_object_views": "catalog",
    "object_views_to_msg": "catalog",
    "message_to_dict": "dicts",
    "MessageValidationError": "errors",
    "make_header": "headers",
    "stamp_to_msg": "headers",
    "ACCEPTED_ENCODINGS": "heightmaps",
    "heightmap_to_image": "heightmaps",
    "image_to_heightmap": "heightmaps",
    "metrics_to_msg": "metrics",
    "msg_to_metrics": "metrics",
    "msg_to_placement": "placements",
    "placement_to_msg": "placements",
    "placements_to_array": "placements",
    "plan_to_response": "plans",
    "response_to_dict": "plans",
    "msg_to_pose": "poses",
    "pose_to_msg": "poses",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name not in _EXPORTS:
        raise AttributeError(f"module 'packing_msgs_py' has no attribute {name!r}")
    return getattr(import_module(f"packing_msgs_py.{_EXPORTS[name]}"), name)
