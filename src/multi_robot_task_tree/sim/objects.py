"""The seven objects of the paper's toy sets as pybullet bodies, built from the catalogue's primitives.

Created in code (no URDF files) so that the vision trainer can spawn any object anywhere with
:func:`spawn_object`. The shapes themselves are plain data in ``multi_robot_task_tree.objects``.
"""

from __future__ import annotations

import pybullet as p

from multi_robot_task_tree.geometry import Point
from multi_robot_task_tree.objects import OBJECTS, ObjectShape

FRICTION = 0.9


def _primitives(shape: ObjectShape) -> dict[str, list]:
    """The shape's parts as the arrays pybullet's ``create*ShapeArray`` take (the frames' key aside)."""
    kinds, radii, halves, lengths, offsets = [], [], [], [], []
    for part in shape.parts:
        if part.geom == "box":
            kinds.append(p.GEOM_BOX)
            radii.append(0.0)
            halves.append([s / 2 for s in part.size])
            lengths.append(0.0)
        else:
            kinds.append(p.GEOM_CYLINDER)
            radii.append(part.size[0])
            halves.append([0.0, 0.0, 0.0])
            lengths.append(part.size[1])
        offsets.append(list(part.offset))
    return {"shapeTypes": kinds, "radii": radii, "halfExtents": halves, "lengths": lengths, "offsets": offsets}


def _collision_shape(client: int, shape: ObjectShape) -> int:
    arrays = _primitives(shape)
    return p.createCollisionShapeArray(collisionFramePositions=arrays.pop("offsets"), physicsClientId=client,
                                       **arrays)


def _visual_shape(client: int, shape: ObjectShape) -> int:
    arrays = _primitives(shape)
    return p.createVisualShapeArray(visualFramePositions=arrays.pop("offsets"), physicsClientId=client, **arrays)


def spawn_object(client: int, name: str, position: Point, yaw: float = 0.0) -> int:
    """Create object ``name`` with its body origin at ``position`` (world frame); return the body id.

    One rigid body (maximal coordinates: far cheaper to simulate than a multibody) with one compound
    collision shape, so a multi-part object rests, sleeps and is held as a whole; pybullet derives its
    inertia from the collision shape.
    """
    shape = OBJECTS[name]
    body = p.createMultiBody(
        baseMass=shape.mass,
        baseCollisionShapeIndex=_collision_shape(client, shape),
        baseVisualShapeIndex=_visual_shape(client, shape),
        basePosition=position,
        baseOrientation=p.getQuaternionFromEuler((0.0, 0.0, yaw)),
        useMaximalCoordinates=True,
        physicsClientId=client,
    )
    p.changeVisualShape(body, -1, rgbaColor=shape.colour, physicsClientId=client)
    p.changeDynamics(
        body,
        -1,
        lateralFriction=FRICTION,
        spinningFriction=0.002,
        rollingFriction=0.0005,
        restitution=0.0,
        physicsClientId=client,
    )
    # at rest an object sleeps (no solver jitter, so it cannot creep); a contact or a grasp wakes it
    p.changeDynamics(body, -1, activationState=p.ACTIVATION_STATE_ENABLE_SLEEPING, physicsClientId=client)
    return body
