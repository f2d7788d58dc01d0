"""The robot self-filter against the renderer's ground truth: with the arms over the table, the points
the camera sees on the robots are the ones the URDF shapes (placed where pybullet has the links) contain,
and the objects' points are not."""

from __future__ import annotations

import math

import numpy as np
import pybullet as p
import pytest

from multi_robot_task_tree.camera import pixels_to_world
from multi_robot_task_tree.errors import InputError
from multi_robot_task_tree.sim.robots import ROBOTS
from multi_robot_task_tree.vision.self_filter import SelfFilter, rpy_quat, visual_shapes
from multi_robot_task_tree.vision.synthetic.dataset import PlacedObject, SceneLayout, Studio

pytestmark = pytest.mark.slow  # pybullet and the renderer


def link_poses(world, robot: str) -> dict:
    """Every link's URDF frame in the world, as TF would give it (frame names <robot>/<link>)."""
    body = world.arm(robot).body
    base, yaw = world.base_pose(robot)
    poses = {f"{robot}/base_link": (base, (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)))}
    for j in range(p.getNumJoints(body, physicsClientId=world.client)):
        name = p.getJointInfo(body, j, physicsClientId=world.client)[12].decode()
        state = p.getLinkState(body, j, computeForwardKinematics=True, physicsClientId=world.client)
        poses[f"{robot}/{name}"] = (tuple(state[4]), tuple(state[5]))
    return poses


@pytest.fixture(scope="module")
def scene():
    studio = Studio()
    layout = SceneLayout([PlacedObject("Cup", -0.12, -0.05, 0.0), PlacedObject("Tea", 0.05, -0.15, 0.3),
                          PlacedObject("Meat", 0.15, 0.1, 0.0)],
                         pr2_gripper=(-0.15, -0.1, 0.78), baxter_gripper=(0.2, 0.1, 0.8), self_filter=False)
    rendered = studio.render(layout)
    world = studio.rig(0.0).world
    poses = {**link_poses(world, "pr2"), **link_poses(world, "baxter")}
    robots = {world.arm(r).body for r in ("pr2", "baxter")}
    yield rendered, poses, robots
    studio.close()


def test_the_points_seen_on_the_arms_are_inside_their_shapes_and_the_objects_are_not(scene):
    rendered, poses, robots = scene
    shapes = {f"{robot}/{link}": s for robot in ("pr2", "baxter")
              for link, s in visual_shapes(ROBOTS[robot].urdf_path.read_text()).items()}
    self_filter = SelfFilter(shapes)
    frame = rendered.frame
    rows, cols = np.nonzero(frame.depth < 3.0)
    points = pixels_to_world(cols, rows, frame.depth[rows, cols], frame.intrinsics, frame.optical_pose)
    over = frame.table.over_top(points, 0.02, 0.003, 0.30)  # what could become a region
    seg = rendered.segmentation[rows, cols]
    on_robot = over & np.isin(seg, list(robots))
    on_object = over & np.isin(seg, list(rendered.bodies))
    assert on_robot.sum() > 2000 and on_object.sum() > 1000  # the arms are over the table, in view
    hit = self_filter(points[over], poses)
    flagged = np.zeros(len(points), dtype=bool)
    flagged[np.flatnonzero(over)[hit]] = True
    assert flagged[on_robot].mean() > 0.98, flagged[on_robot].mean()
    assert flagged[on_object].mean() < 0.02, flagged[on_object].mean()


def test_urdf_angles_and_shapes_are_read_as_urdf_means_them():
    q = rpy_quat(-math.pi / 2, 0.0, -math.pi / 2)  # the optical frame's turn (sim/camera.py)
    assert q == pytest.approx((-0.5, 0.5, -0.5, 0.5))
    shapes = visual_shapes('<robot name="r"><link name="a"><visual><origin xyz="0 0 0.1"/>'
                           '<geometry><cylinder radius="0.05" length="0.2"/></geometry></visual></link></robot>')
    (cylinder,) = shapes["a"]
    assert cylinder.kind == "cylinder" and cylinder.size == (0.05, 0.2)
    inside = cylinder.contains(np.array([[0.0, 0.0, 0.09], [0.07, 0.0, 0.0]]), padding=0.01)
    assert inside.tolist() == [True, False]
    with pytest.raises(InputError, match="expected 3 numbers"):
        visual_shapes('<robot name="r"><link name="a"><visual><geometry><box size="1 2"/></geometry></visual>'
                      '</link></robot>', file="x.urdf")
    with pytest.raises(InputError, match="not a URDF"):
        visual_shapes("<html/>")
