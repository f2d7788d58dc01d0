"""The floor and the table between the robots.

Scenario frame: table centre at the origin, table top at z = 0.62 m. The table is 0.9 m deep (along x,
between the robots, whose bases stand at x = -/+0.75) and 1.2 m wide: :mod:`multi_robot_task_tree.scenario`
defines these sizes, and checks scenario files against them. Only the top collides (the legs are drawn,
they never meet anything). Its grey differs from every object's colour, and from the floor,
so the vision node's background model of the empty table is easy to learn.
"""

from __future__ import annotations

import pybullet as p

from multi_robot_task_tree.scenario import TABLE_LENGTH_X, TABLE_TOP_Z, TABLE_WIDTH_Y

TABLE_SIZE = (TABLE_LENGTH_X, TABLE_WIDTH_Y)  # x (between the robots), y
TABLE_THICKNESS = 0.04
TABLE_COLOUR = (0.50, 0.50, 0.52, 1.0)
FLOOR_COLOUR = (0.30, 0.27, 0.24, 1.0)
LEG_SIZE = 0.05


def on_table(x: float, y: float, margin: float = 0.0) -> bool:
    """True when (x, y) lies on the table top, at least ``margin`` inside its edge."""
    half_x, half_y = TABLE_SIZE[0] / 2 - margin, TABLE_SIZE[1] / 2 - margin
    return abs(x) <= half_x and abs(y) <= half_y


def spawn_floor(client: int) -> int:
    col = p.createCollisionShape(p.GEOM_PLANE, physicsClientId=client)
    vis = p.createVisualShape(
        p.GEOM_BOX, halfExtents=(3.0, 3.0, 0.001), visualFramePosition=(0, 0, -0.001),
        rgbaColor=FLOOR_COLOUR, physicsClientId=client,
    )
    return p.createMultiBody(0.0, col, vis, (0.0, 0.0, 0.0), physicsClientId=client)


def spawn_table(client: int) -> int:
    """A static body: the top collides, four legs are drawn."""
    half_top = (TABLE_SIZE[0] / 2, TABLE_SIZE[1] / 2, TABLE_THICKNESS / 2)
    top_centre_z = TABLE_TOP_Z - TABLE_THICKNESS / 2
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
