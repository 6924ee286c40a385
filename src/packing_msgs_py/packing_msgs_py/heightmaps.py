"""Heightmaps (float32 arrays, metres) to and from sensor_msgs/Image.

A box heightmap has rows along the box x axis and columns along y; it travels as
an Image with height = rows, width = columns, encoding 32FC1, little endian.
Received images may also be 16UC1 in millimetres (the usual depth-camera
encoding); they are converted to metres.
"""
from __future__ import annotations

import array

import numpy as np
from sensor_msgs.msg import Image

from packing_msgs_py.errors import MessageValidationError
from packing_msgs_py.headers import Stamp, make_header

HEIGHTMAP_ENCODING = "32FC1"
# encoding -> (little-endian pixel dtype, metres per stored unit)
ACCEPTED_ENCODINGS: dict[str, tuple[np.dtype, float]] = {
    "32FC1": (np.dtype("<f4"), 1.0),
    "16UC1": (np.dtype("<u2"), 0.001),
}
_ACCEPTED_TEXT = "32FC1 (float32 metres) or 16UC1 (uint16 millimetres)"


def heightmap_to_image(heightmap: np.ndarray, frame_id: str = "box",
                       stamp: Stamp = None) -> Image:
    """A 32FC1 little-endian Image (metres, step = 4 * width) holding `heightmap`."""
    values = np.asarray(heightmap)
    if values.ndim != 2 or values.size == 0:
        raise MessageValidationError(
            f"heightmap must be a non-empty 2-D array (rows x columns), got shape {values.shape}")
    if not (np.issubdtype(values.dtype, np.integer) or np.issubdtype(values.dtype, np.floating)):
        raise MessageValidationError(f"heightmap must hold real numbers, got dtype {values.dtype}")
    pixels = np.ascontiguousarray(values, dtype="<f4")
    _reject_non_finite(pixels)
    rows, columns = pixels.shape
    msg = Image()
    msg.header = make_header(frame_id, stamp)
    msg.height = rows
    msg.width = columns
    msg.encoding = HEIGHTMAP_ENCODING
    msg.is_bigendian = 0
    msg.step = columns * pixels.itemsize
    msg.data = array.array("B", pixels.tobytes())
    return msg


def image_to_heightmap(msg: Image, expected_shape: tuple[int, int] | None = None) -> np.ndarray:
    """The heightmap (float32 metres, shape (height, width)) an Image holds, after checks.

    Rows may be padded (step larger than width x pixel size); the data must hold
    exactly step x height bytes.
    """
    if msg.encoding not in ACCEPTED_ENCODINGS:
        raise MessageValidationError(
            f"heightmap image has encoding {msg.encoding!r}; accepted encodings are "
            f"{_ACCEPTED_TEXT}")
    dtype, metres_per_unit = ACCEPTED_ENCODINGS[msg.encoding]
    rows, columns = int(msg.height), int(msg.width)
    if rows == 0 or columns == 0:
        raise MessageValidationError(f"heightmap image is empty ({rows} x {columns} pixels)")
    if expected_shape is not None and (rows, columns) != tuple(expected_shape):
        raise MessageValidationError(
            f"heightmap image is {rows} x {columns} pixels (height x width) but a "
            f"{expected_shape[0]} x {expected_shape[1]} heightmap was expected")
    if msg.is_bigendian:
        raise MessageValidationError(
            "heightmap image is big-endian (is_bigendian = 1); send little-endian data")
    row_bytes = columns * dtype.itemsize
    if msg.step < row_bytes:
        raise MessageValidationError(
            f"heightmap image step is {msg.step} bytes but a row of {columns} {msg.encoding} "
            f"pixels needs {row_bytes} (step = width x {dtype.itemsize})")
    data = _image_bytes(msg)
    if data.size != msg.step * rows:
        raise MessageValidationError(
            f"heightmap image data holds {data.size} bytes but step x height = "
            f"{msg.step} x {rows} = {msg.step * rows}; the data is truncated or the size is wrong")
    pixel_bytes = data.reshape(rows, msg.step)[:, :row_bytes]
    pixels = np.ascontiguousarray(pixel_bytes).view(dtype).reshape(rows, columns)
    heightmap = pixels.astype(np.float32) * np.float32(metres_per_unit)
    _reject_non_finite(heightmap)
    return heightmap


def _image_bytes(msg: Image) -> np.ndarray:
    """The image data as a flat uint8 array (no copy when it is a buffer)."""
    try:
        return np.frombuffer(memoryview(msg.data), dtype=np.uint8)
    except TypeError:
        return np.asarray(msg.data, dtype=np.uint8)


def _reject_non_finite(heightmap: np.ndarray) -> None:
    nan_count = int(np.count_nonzero(np.isnan(heightmap)))
    inf_count = int(np.count_nonzero(np.isinf(heightmap)))
    if nan_count or inf_count:
        raise MessageValidationError(
            f"heightmap holds {nan_count} NaN and {inf_count} infinite values out of "
            f"{heightmap.size}; fill pixels without a measurement (e.g. with 0) before sending")
