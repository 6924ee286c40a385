"""The static packing box in a PyBullet world and the cameras that look into it.

The PyBullet world frame is the box frame: origin at the inner bottom corner,
x along the box length, y along its width, z up. The floor and the four walls
are static boxes outside the inner volume, so the inner volume is exactly
[0, length] x [0, width] x [0, height].
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pybullet as pb

from packing_sim.config import BoxSpec

WALL_THICKNESS = 0.01  # metres, floor and walls
FLOOR_RGBA = (0.82, 0.78, 0.70, 1.0)
WALL_RGBA = (0.62, 0.50, 0.36, 1.0)
HEIGHT_DECIMALS = 6  # scanned heights are rounded to micrometres


@dataclass(frozen=True)
class ScanCameraSpec:
    """Orthographic top-down depth camera over the inner box (distances in metres)."""

    eye_above_box_top: float = 0.70  # the eye sits this far above the box rim
    near: float = 0.05  # clip planes, measured down from the eye
    far_below_floor: float = 0.05  # the far plane lies this far below the floor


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


def orthographic_projection(
    left: float, right: float, bottom: float, top: float, near: float, far: float
) -> list[float]:
    """OpenGL orthographic projection matrix, column-major as PyBullet expects."""
    return [
        2.0 / (right - left), 0.0, 0.0, 0.0,
        0.0, 2.0 / (top - bottom), 0.0, 0.0,
        0.0, 0.0, -2.0 / (far - near), 0.0,
        -(right + left) / (right - left), -(top + bottom) / (top - bottom), -(far + near) / (far - near), 1.0,
    ]  # fmt: skip


def depth_buffer_to_distance(depth_buffer: np.ndarray, projection: list[float]) -> np.ndarray:
    """Eye distance (m) of each TinyRenderer depth value.

    TinyRenderer stores depth as if the projection were perspective, also for an
    orthographic matrix, so the near/far planes are recovered from the matrix
    as n' = P[14] / (P[10] - 1), f' = P[14] / (P[10] + 1).
    """
    near = projection[14] / (projection[10] - 1.0)
    far = projection[14] / (projection[10] + 1.0)
    return far * near / (far - (far - near) * depth_buffer)


class TopDownScanner:
    """Renders the box heightmap: rows along x, columns along y, values = height above the floor."""

    def __init__(self, box: BoxSpec, spec: ScanCameraSpec = ScanCameraSpec()) -> None:
        self._box = box
        self._rows, self._columns = box.shape
        self._eye_height = box.height + spec.eye_above_box_top
        centre_x, centre_y = box.length / 2, box.width / 2
        # Camera axes: image right = +y, image up = -x, so image row r grows with x
        # and image column c grows with y; the camera looks along -z.
        self._view = pb.computeViewMatrix(
            cameraEyePosition=[centre_x, centre_y, self._eye_height],
            cameraTargetPosition=[centre_x, centre_y, 0.0],
            cameraUpVector=[-1.0, 0.0, 0.0],
        )
        half_x = self._rows * box.pixel_size / 2
        half_y = self._columns * box.pixel_size / 2
        # TinyRenderer samples each pixel at a corner, not at its centre (measured:
        # row r at x = (r + 1) px, column c at y = c px); shifting the window by half
        # a pixel along both camera axes moves the samples to the pixel centres.
        shift = box.pixel_size / 2
        self._projection = orthographic_projection(
            -half_y + shift,
            half_y + shift,
            -half_x + shift,
            half_x + shift,
            spec.near,
            self._eye_height + spec.far_below_floor,
        )

    def scan(self, client: int) -> np.ndarray:
        """Heightmap (float32, box.shape) of the scene in `client`, clipped to [0, box.height]."""
        _, _, _, depth, _ = pb.getCameraImage(
            width=self._columns,
            height=self._rows,
            viewMatrix=self._view,
            projectionMatrix=self._projection,
            renderer=pb.ER_TINY_RENDERER,
            flags=pb.ER_NO_SEGMENTATION_MASK,
            physicsClientId=client,
        )
        depth_buffer = np.reshape(np.asarray(depth, dtype=np.float64), (self._rows, self._columns))
        heights = self._eye_height - depth_buffer_to_distance(depth_buffer, self._projection)
        # Rounded to the depth buffer's resolution (about 1 um here) so that the floor reads 0.
        heights = np.round(heights, HEIGHT_DECIMALS)
        return np.clip(heights, 0.0, self._box.height).astype(np.float32)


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
