"""VisionService on a real sim world (pybullet, the shipped model): where each object is, and the answers
for an unknown name, an object not in view, an object that moved and a camera that fails."""

from __future__ import annotations

import math
from pathlib import Path

import pybullet as p
import pytest

from multi_robot_task_tree.scenario import load_scenario
from multi_robot_task_tree.sim.world import World
from multi_robot_task_tree.vision.service import VisionService
from multi_robot_task_tree.vision.synthetic.rendering import world_render_fn

pytestmark = pytest.mark.slow  # pybullet and the renderer

SCENARIO = """\
name: vision_test
description: four objects in clear view of the PR2's head camera, away from its arm
robots:
  pr2:    {base: [-0.75, 0.0, 0.0], gripper_start: [-0.45, -0.15, 0.85]}
  baxter: {base: [0.75, 0.0, 0.0],  gripper_start: [0.45, 0.15, 0.85]}
objects:
  Cup:         {position: [-0.15, 0.20, 0.65], place: [-0.15, 0.05, 0.65]}
  Tea:         {position: [0.10, 0.05, 0.65],  place: [0.10, -0.10, 0.65]}
  Left_Bread:  {position: [0.25, 0.30, 0.65],  place: [0.30, 0.10, 0.65]}
  Meat:        {position: [0.05, 0.35, 0.65],  place: [0.15, 0.15, 0.65]}
"""


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    path = Path(tmp_path_factory.mktemp("vision")) / "vision_test.yaml"
    path.write_text(SCENARIO)
    w = World(load_scenario(str(path)))
    yield w
    w.close()


def test_every_object_on_the_table_is_found_within_a_centimetre(world, model):
    service = VisionService(world_render_fn(world), model)
    for name in world.object_names:
        answer = service.get_object_pose(name)
        assert answer.found, answer.reason
        truth, _ = world.object_pose(name)
        assert math.dist(answer.position, truth) < 0.01, (name, answer.position, truth)
        assert answer.confidence >= 0.5 and answer.reason == ""
    assert [d.label for d in service.list_objects()] == sorted(world.object_names)
    assert service.looks == 1  # the queries shared one look (max_age)


def test_unknown_names_and_unseen_objects_answer_not_found_with_a_reason(world, model):
    service = VisionService(world_render_fn(world), model)
    teapot = service.get_object_pose("Teapot")
    assert not teapot.found and "unknown object 'Teapot'" in teapot.reason and "did you mean 'Tea'" in teapot.reason
    assert "Cup" in teapot.reason  # lists what it knows
    sugar = service.get_object_pose("Sugar")  # known to the model, not in this world
    assert not sugar.found and "Sugar not seen" in sugar.reason and "Cup" in sugar.reason
    empty = service.get_object_pose("  ")
    assert not empty.found and "no object name" in empty.reason
    assert service.looks == 1  # unknown names never cost a render


def test_a_moved_object_is_seen_where_it_is_now(world, model):
    now = [0.0]
    service = VisionService(world_render_fn(world), model, max_age=1.0, clock=lambda: now[0])
    before = service.get_object_pose("Meat").position
    body = world.object_body("Meat")
    (x, y, z), orn = world.object_pose("Meat")
    with world.lock:
        p.resetBasePositionAndOrientation(body, (x - 0.2, y - 0.1, z), orn, physicsClientId=world.client)
    try:
        assert service.get_object_pose("Meat").position == before  # still the same look
        now[0] = 2.0  # older than max_age: look again
        after = service.get_object_pose("Meat")
        assert after.found and math.dist(after.position, (x - 0.2, y - 0.1, z)) < 0.01
        assert service.looks == 2
    finally:
        with world.lock:
            p.resetBasePositionAndOrientation(body, (x, y, z), orn, physicsClientId=world.client)


def test_a_failing_camera_is_an_answer_not_an_exception(model):
    def broken():
        raise RuntimeError("camera unplugged")

    service = VisionService(broken, model)
    answer = service.get_object_pose("Cup")
    assert not answer.found and "no usable frame" in answer.reason and "camera unplugged" in answer.reason
    assert service.list_objects() == []
