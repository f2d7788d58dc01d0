"""The floor and the table between the robots, as pybullet bodies.

The table's size and height are the scenario's :class:`~multi_robot_task_tree.table.Table`; this module
only builds it. Only the top collides (the legs are drawn, they never meet anything). Its grey differs
from every object's colour, and from the floor, so the vision node's background model of the empty
table is easy to learn.
"""

from __future__ import annotations

import pybullet as p

from multi_robot_task_tree.table import TABLE, Table

# An object the sim puts on the table, or an arm grasps at or sets down at, has its centre at least
# this far inside the top's edge.
ON_TABLE_INSET = 0.02
TABLE_THICKNESS = 0.04
TABLE_COLOUR = (0.50, 0.50, 0.52, 1.0)
FLOOR_COLOUR = (0.30, 0.27, 0.24, 1.0)
LEG_SIZE = 0.05


def spawn_floor(client: int) -> int:
    col = p.createCollisionShape(p.GEOM_PLANE, physicsClientId=client)
    vis = p.createVisualShape(
        p.GEOM_BOX, halfExtents=(3.0, 3.0, 0.001), visualFramePosition=(0, 0, -0.001),
        rgbaColor=FLOOR_COLOUR, physicsClientId=client,
    )
    return p.createMultiBody(0.0, col, vis, (0.0, 0.0, 0.0), physicsClientId=client)


def spawn_table(client: int, table: Table = TABLE) -> int:
    """A static body: the top collides, four legs are drawn."""
    half_top = (table.length_x / 2, table.width_y / 2, TABLE_THICKNESS / 2)
    top_centre_z = table.top_z - TABLE_THICKNESS / 2
    col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half_top, physicsClientId=client)
    vis = p.createVisualShape(p.GEOM_BOX, halfExtents=half_top, rgbaColor=TABLE_COLOUR, physicsClientId=client)
    leg_len = top_centre_z - TABLE_THICKNESS / 2
    leg_half = (LEG_SIZE / 2, LEG_SIZE / 2, leg_len / 2)
    leg_x = half_top[0] - LEG_SIZE
    leg_y = half_top[1] - LEG_SIZE
    legs = [(sx * leg_x, sy * leg_y, -TABLE_THICKNESS / 2 - leg_len / 2) for sx in (-1, 1) for sy in (-1, 1)]
    leg_vis = [
        p.createVisualShape(p.GEOM_BOX, halfExtents=leg_half, rgbaColor=TABLE_COLOUR, physicsClientId=client)
        for _ in legs
    ]
    body = p.createMultiBody(
        baseMass=0.0,
        baseCollisionShapeIndex=col,
        baseVisualShapeIndex=vis,
        basePosition=(0.0, 0.0, top_centre_z),
        linkMasses=[0.0] * len(legs),
        linkCollisionShapeIndices=[-1] * len(legs),
        linkVisualShapeIndices=leg_vis,
        linkPositions=legs,
        linkOrientations=[(0, 0, 0, 1)] * len(legs),
        linkInertialFramePositions=[(0, 0, 0)] * len(legs),
        linkInertialFrameOrientations=[(0, 0, 0, 1)] * len(legs),
        linkParentIndices=[0] * len(legs),
        linkJointTypes=[p.JOINT_FIXED] * len(legs),
        linkJointAxis=[(0, 0, 1)] * len(legs),
        physicsClientId=client,
    )
    p.changeDynamics(body, -1, lateralFriction=0.9, restitution=0.0, physicsClientId=client)
    return body
