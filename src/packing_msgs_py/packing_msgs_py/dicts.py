"""Messages to plain dicts (for YAML/JSON printing), like `ros2 service call` shows them.

rosidl_runtime_py is not on PyPI, so this walks get_fields_and_field_types() itself.
With summarize_images, a sensor_msgs/Image shows its size, encoding and the first
decoded pixel values instead of every byte of its data.
"""
from __future__ import annotations

import array
from typing import Any

import numpy as np
from sensor_msgs.msg import Image

from packing_msgs_py.errors import MessageValidationError
from packing_msgs_py.heightmaps import image_to_heightmap


def message_to_dict(msg: Any, summarize_images: bool = False,
                    image_values: int = 8) -> dict[str, Any]:
    """The fields of a ROS message as nested dicts, lists and Python scalars, in field order.

    summarize_images: replace each Image's data by its byte count, the first
    `image_values` pixel values (metres) and their minimum and maximum.
    """
    if not hasattr(type(msg), "get_fields_and_field_types"):
        raise TypeError(f"message_to_dict needs a ROS message, got {type(msg).__name__}")
    if summarize_images and isinstance(msg, Image):
        return _image_summary(msg, image_values)
    return {name: _value_to_plain(getattr(msg, name), summarize_images, image_values)
            for name in msg.get_fields_and_field_types()}


def _value_to_plain(value: Any, summarize_images: bool, image_values: int) -> Any:
    if hasattr(type(value), "get_fields_and_field_types"):
        return message_to_dict(value, summarize_images, image_values)
    if isinstance(value, (bytes, bytearray)):
        return list(value)
    if isinstance(value, (array.array, np.ndarray)):
        return value.tolist()
    if isinstance(value, (list, tuple)):
        return [_value_to_plain(item, summarize_images, image_values) for item in value]
    if isinstance(value, np.generic):
        return value.item()
    return value


def _image_summary(msg: Image, image_values: int) -> dict[str, Any]:
    summary = {name: _value_to_plain(getattr(msg, name), False, image_values)
               for name in msg.get_fields_and_field_types() if name != "data"}
    summary["data_bytes"] = len(msg.data)
    try:
        heightmap = image_to_heightmap(msg)
    except MessageValidationError as error:
        summary["invalid"] = str(error)
        summary["first_bytes"] = list(msg.data[:image_values])
        return summary
    summary["first_values"] = [float(v) for v in heightmap.ravel()[:image_values]]
    summary["min"] = float(heightmap.min())
    summary["max"] = float(heightmap.max())
    return summary
