"""std_msgs/Header and builtin_interfaces/Time from plain arguments."""
from __future__ import annotations

from typing import TYPE_CHECKING, Union

from builtin_interfaces.msg import Time
from std_msgs.msg import Header

from packing_msgs_py.errors import MessageValidationError

if TYPE_CHECKING:
    import rclpy.time

# What a stamp argument may be: a Time message, an rclpy Time, or None for zero time.
Stamp = Union[Time, "rclpy.time.Time", None]


def stamp_to_msg(stamp: Stamp = None) -> Time:
    """A Time message from None (zero time), a Time message or an rclpy.time.Time."""
    if stamp is None:
        return Time()
    if isinstance(stamp, Time):
        return stamp
    if hasattr(stamp, "to_msg"):
        return stamp.to_msg()
    raise MessageValidationError(
        "stamp must be None, a builtin_interfaces.msg.Time or an rclpy.time.Time, "
        f"got {type(stamp).__name__}")


def make_header(frame_id: str, stamp: Stamp = None) -> Header:
    """A Header in frame `frame_id` stamped with `stamp` (see stamp_to_msg)."""
    return Header(frame_id=frame_id, stamp=stamp_to_msg(stamp))
