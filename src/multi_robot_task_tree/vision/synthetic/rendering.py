"""Rendering the head camera under chosen lighting, for training and evaluation, and its frames as the
pipeline takes them.

:meth:`HeadCamera.render` exposes only the light direction; the training set also varies the light's
colour, its ambient/diffuse/specular mix and shadows, so that the classifier does not learn one
lighting. This module draws with the same camera matrices and the same depth conversion as
``sim/camera.py`` (pybullet's non-linear depth buffer to metres along the optical axis).

Every light setting is passed explicitly on every render: TinyRenderer *keeps* a setting once given
(per pybullet client), so a render "with the defaults" after a coloured one would silently reuse the
colour. :data:`DEFAULT_LIGHTING` holds pybullet's own defaults (measured: a fresh client renders
identically with them), which is what the sim node's ``World.render_head_camera`` draws with.

:func:`frame_from_camera` turns a render into the pipeline's :class:`~multi_robot_task_tree.vision.frames.Frame`
(the sim's table, the robots' pixels as the self-filter), and :func:`world_render_fn` gives frames of a
sim world in this process, for tests and the evaluation; the ROS vision node reads camera topics instead.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
import pybullet as p

from multi_robot_task_tree.geometry import Pose
from multi_robot_task_tree.sim.camera import CameraFrame, HeadCamera
from multi_robot_task_tree.table import TABLE, Table
from multi_robot_task_tree.vision.frames import Frame, RenderFn
from multi_robot_task_tree.vision.table import TableTop


@dataclass(frozen=True)
class Lighting:
    """TinyRenderer light settings; the defaults are pybullet's own (z up)."""

    direction: tuple[float, float, float] = (-50.0, 30.0, 100.0)
    colour: tuple[float, float, float] = (1.0, 1.0, 1.0)
    ambient: float = 0.6
    diffuse: float = 0.35
    specular: float = 0.05
    shadow: bool = False
    distance: float = 2.0  # of the light, for shadows

    @classmethod
    def random(cls, rng: np.random.Generator) -> Lighting:
        """A light somewhere above the table, near-white, with a random mix and shadows half the time."""
        azimuth = rng.uniform(-np.pi, np.pi)
        elevation = rng.uniform(np.radians(25), np.radians(90))
        direction = (float(np.cos(elevation) * np.cos(azimuth)), float(np.cos(elevation) * np.sin(azimuth)),
                     float(np.sin(elevation)))
        colour = tuple(float(c) for c in rng.uniform(0.8, 1.0, 3))
        return cls(direction, colour,  # type: ignore[arg-type]
                   ambient=float(rng.uniform(0.35, 0.8)), diffuse=float(rng.uniform(0.2, 0.6)),
                   specular=float(rng.uniform(0.0, 0.15)), shadow=bool(rng.random() < 0.5))

    def kwargs(self) -> dict:
        return {"lightDirection": list(self.direction), "lightColor": list(self.colour),
                "lightAmbientCoeff": self.ambient, "lightDiffuseCoeff": self.diffuse,
                "lightSpecularCoeff": self.specular, "lightDistance": self.distance, "shadow": int(self.shadow)}


DEFAULT_LIGHTING = Lighting()


def render(camera: HeadCamera, client: int, link_pose: Pose, lighting: Lighting = DEFAULT_LIGHTING) -> CameraFrame:
    """One TinyRenderer frame of ``client`` from the camera link pose, lit by ``lighting``."""
    _, _, rgba, depth_buffer, seg = p.getCameraImage(
        camera.width, camera.height,
        viewMatrix=camera.view_matrix(link_pose), projectionMatrix=camera.projection,
        renderer=p.ER_TINY_RENDERER, physicsClientId=client, **lighting.kwargs(),
    )
    h, w = camera.height, camera.width
    rgb = np.asarray(rgba, dtype=np.uint8).reshape(h, w, 4)[:, :, :3].copy()
    buffer = np.asarray(depth_buffer, dtype=np.float32).reshape(h, w)
    near, far = camera.near, camera.far
    depth = (far * near / (far - (far - near) * buffer)).astype(np.float32)
    segmentation = np.asarray(seg, dtype=np.int32).reshape(h, w)
    return CameraFrame(rgb, depth, segmentation, link_pose, camera.intrinsics)


def frame_from_camera(frame: CameraFrame, robot_bodies: Iterable[int] = (), stamp: float = 0.0,
                      table: Table = TABLE) -> Frame:
    """A pipeline frame from a render of a sim world with ``table``; ``robot_bodies`` (their segmentation)
    become the self-filter mask."""
    bodies = list(robot_bodies)
    mask = np.isin(frame.segmentation, bodies) if bodies else None
    return Frame(frame.rgb, frame.depth.astype(np.float32, copy=False), frame.intrinsics,
                 frame.optical_pose, TableTop.of(table), self_mask=mask, stamp=stamp)


def world_render_fn(world, robot: str = "pr2") -> RenderFn:
    """Frames of ``robot``'s head camera in a sim :class:`~multi_robot_task_tree.sim.world.World`, in this
    process (tests and evaluation; the ROS vision node reads the camera topics instead).

    The world's lock is held while rendering (``World.render_head_camera`` takes it), so a thread stepping
    physics sees one consistent scene per frame.
    """
    robot_names = set(world.robot_names)
    robot_bodies = [body for body, name in world.body_names().items() if name in robot_names]

    def render() -> Frame:
        return frame_from_camera(world.render_head_camera(robot=robot), robot_bodies, world.sim_time, world.table)

    return render
