"""PlannedPlacement (packing_msgs_py.plan) to and from packing_msgs/Placement.

Poses are in the box frame (origin at the inner bottom corner, z up, metres) and
give the pose of the object's canonical frame; quaternions are (x, y, z, w).
"""
from __future__ import annotations

from collections.abc import Iterable

from packing_msgs.msg import Placement, PlacementArray
from packing_msgs_py.plan import PlannedPlacement

from packing_msgs_py import _checks
from packing_msgs_py.headers import Stamp, make_header
from packing_msgs_py.poses import msg_to_pose, pose_to_msg


def placement_to_msg(placement: PlannedPlacement) -> Placement:
    """The Placement message of one planned (and possibly settled) placement."""
    msg = Placement()
    msg.object_id = _checks.uint32(placement.object_id, "object_id")
    msg.object_name = placement.object_name
    msg.mesh_path = placement.mesh_path
    msg.scale = _checks.positive_float(placement.scale, "scale")
    msg.pose = pose_to_msg(placement.position, placement.quaternion)
    msg.orientation_index = _checks.uint32(placement.orientation_index, "orientation_index")
    msg.score = float(placement.score)
    msg.stable = bool(placement.stable)
    msg.inside_box = bool(placement.inside_box)
    msg.settled_pose = pose_to_msg(placement.settled_position, placement.settled_quaternion)
    msg.planning_time = _checks.non_negative_float(placement.planning_time_s, "planning_time_s")
    return msg


def msg_to_placement(msg: Placement, step: int = 0) -> PlannedPlacement:
    """The PlannedPlacement a Placement message describes, as decision number `step`."""
    position, quaternion = msg_to_pose(msg.pose)
    settled_position, settled_quaternion = msg_to_pose(msg.settled_pose)
    return PlannedPlacement(
        step=step,
        object_id=msg.object_id,
        object_name=msg.object_name,
        mesh_path=msg.mesh_path,
        scale=_checks.positive_float(msg.scale, "scale"),
        position=tuple(float(v) for v in position),
        quaternion=quaternion,
        orientation_index=msg.orientation_index,
        score=msg.score,
        stable=msg.stable,
        inside_box=msg.inside_box,
        settled_position=tuple(float(v) for v in settled_position),
        settled_quaternion=settled_quaternion,
        planning_time_s=_checks.non_negative_float(msg.planning_time, "planning_time"),
    )


def placements_to_array(placements: Iterable[PlannedPlacement], frame_id: str = "box",
                        stamp: Stamp = None) -> PlacementArray:
    """A PlacementArray of `placements` in their order, stamped and in frame `frame_id`."""
    msg = PlacementArray()
    msg.header = make_header(frame_id, stamp)
    msg.placements = [placement_to_msg(placement) for placement in placements]
    return msg
