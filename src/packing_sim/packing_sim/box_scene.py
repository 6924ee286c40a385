"""The static packing box in a PyBullet world and the colour camera that looks into it.

The PyBullet world frame is the box frame: origin at the inner bottom corner,
x along the box length, y along its width, z up. The floor and the four walls
are static boxes outside the inner volume, so the inner volume is exactly
[0, length] x [0, width] x [0, height]. The box heightmap is not rendered here
but ray cast from the object meshes (packing_sim.box_scan).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pybullet as pb

from packing_sim.config import BoxSpec

WALL_THICKNESS = 0.01  # metres, floor and walls
FLOOR_RGBA = (0.82, 0.78, 0.70, 1.0)
WALL_RGBA = (0.62, 0.50, 0.36, 1.0)


@dataclass(frozen=True)
class ObliqueCameraSpec:
    """Perspective colour camera looking into the box from above one corner."""

    distance: float = 0.90  # metres from the camera target
    yaw: float = -35.0  # degrees, PyBullet's camera convention
    pitch: float = -66.0  # degrees below the horizon
    fov: float = 45.0  # vertical field of view, degrees
    light_direction: tuple[float, float, float] = (0.6, -0.4, 1.0)


def build_box(client: int, box: BoxSpec, lateral_friction: float) -> list[int]:
    """Create the static floor and walls of the box; returns their body ids."""
    t = WALL_THICKNESS
    outer_length, outer_width = box.length + 2 * t, box.width + 2 * t
    # (half extents, centre, colour) of each slab
    slabs = [
        ((outer_length / 2, outer_width / 2, t / 2), (box.length / 2, box.width / 2, -t / 2), FLOOR_RGBA),
        ((t / 2, outer_width / 2, box.height / 2), (-t / 2, box.width / 2, box.height / 2), WALL_RGBA),
        ((t / 2, outer_width / 2, box.height / 2), (box.length + t / 2, box.width / 2, box.height / 2), WALL_RGBA),
        ((box.length / 2, t / 2, box.height / 2), (box.length / 2, -t / 2, box.height / 2), WALL_RGBA),
        ((box.length / 2, t / 2, box.height / 2), (box.length / 2, box.width + t / 2, box.height / 2), WALL_RGBA),
    ]
    body_ids = []
    for half_extents, centre, rgba in slabs:
        collision = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half_extents, physicsClientId=client)
        visual = pb.createVisualShape(
            pb.GEOM_BOX, halfExtents=half_extents, rgbaColor=rgba, physicsClientId=client
        )
        body = pb.createMultiBody(
            baseMass=0.0,
            baseCollisionShapeIndex=collision,
            baseVisualShapeIndex=visual,
            basePosition=centre,
            physicsClientId=client,
        )
        pb.changeDynamics(body, -1, lateralFriction=lateral_friction, physicsClientId=client)
        body_ids.append(body)
    return body_ids


def render_oblique(
    client: int, box: BoxSpec, width: int, height: int, spec: ObliqueCameraSpec = ObliqueCameraSpec()
) -> np.ndarray:
    """uint8 RGB image (height, width, 3) of the box and its contents, lit, seen from above a corner."""
    if width < 1 or height < 1:
        raise ValueError(f"image size must be positive, got {width}x{height}")
    view = pb.computeViewMatrixFromYawPitchRoll(
        cameraTargetPosition=[box.length / 2, box.width / 2, box.height * 0.3],
        distance=spec.distance,
        yaw=spec.yaw,
        pitch=spec.pitch,
        roll=0.0,
        upAxisIndex=2,
    )
    projection = pb.computeProjectionMatrixFOV(spec.fov, width / height, 0.05, 5.0)
    _, _, rgba, _, _ = pb.getCameraImage(
        width=width,
        height=height,
        viewMatrix=view,
        projectionMatrix=projection,
        renderer=pb.ER_TINY_RENDERER,
        lightDirection=list(spec.light_direction),
        shadow=1,
        flags=pb.ER_NO_SEGMENTATION_MASK,
        physicsClientId=client,
    )
    return np.reshape(np.asarray(rgba, dtype=np.uint8), (height, width, 4))[:, :, :3].copy()
