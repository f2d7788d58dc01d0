"""The one pybullet world: floor, table, the two robot stand-ins facing each other, the seven objects.

Plain Python, no rospy: the ROS sim node owns one :class:`World`, steps it, and publishes what it
reads from it. Motions (see ``pick_and_place.py``) register with the world and are advanced inside
:meth:`World.step`, before every physics step, so that two robots' motions share one clock and one
physics step, whoever calls ``step``.

Scenario input: anything with the fields of ``multi_robot_task_tree.scenario.Scenario`` (``robots``: a
list of items with ``name``, ``base``, ``gripper_start``; ``objects``: a mapping name -> item with
``position`` and ``place``; ``file``; ``table``, a :class:`~multi_robot_task_tree.table.Table`, default
today's). Mappings with the same keys work too. Objects are put *on the table* at their scenario
(x, y): the z of a scenario position is not used, each object rests with its centre at
:meth:`World.rest_height`.
"""

from __future__ import annotations

import math
import os
import threading
from collections.abc import Mapping, Sequence
from typing import Any, Protocol

import numpy as np
import pybullet as p

from multi_robot_task_tree.camera import CameraIntrinsics
from multi_robot_task_tree.errors import InputError
from multi_robot_task_tree.geometry import Point, Pose, as_point
from multi_robot_task_tree.objects import OBJECT_NAMES, OBJECTS
from multi_robot_task_tree.sim.arm import Arm, link_index
from multi_robot_task_tree.sim.camera import CameraFrame, HeadCamera
from multi_robot_task_tree.sim.geometry import relative_pose, top_down_quat
from multi_robot_task_tree.sim.grasp import natural_yaw, yaw_candidates
from multi_robot_task_tree.sim.objects import spawn_object
from multi_robot_task_tree.sim.robots import ROBOTS, base_yaw, model_for
from multi_robot_task_tree.sim.table import ON_TABLE_INSET, spawn_floor, spawn_table
from multi_robot_task_tree.table import TABLE, Table
from multi_robot_task_tree.tolerances import within_place_tolerance

GRAVITY = -9.81
SETTLE_TIME = 0.3  # s of physics run before sim_time 0, so objects start at rest
SPAWN_GAP = 0.0005  # m above the table, so no object starts inside it
HOLD_FORCE = 200.0  # N: the grasp constraint's strength
CONTACT_CHECK_STEPS = 12
CONTACT_RESTORE_DISTANCE = 0.12  # m from the tool to a released object's centre: clear of the fingers
SOLVER_ITERATIONS = 30  # contact/motor solver passes per step: stable stacks at 1/240 s, half the cost of 60


class Controller(Protocol):
    """Anything the world advances before each physics step (a motion)."""

    robot: str

    def update(self, now: float) -> bool:
        """Set motor targets for time ``now``; return False once finished (the world then drops it)."""
        ...


def _field(item: Any, name: str) -> Any:
    if isinstance(item, Mapping):
        return item[name]
    return getattr(item, name)


def _optional_field(item: Any, name: str) -> Any:
    if isinstance(item, Mapping):
        return item.get(name)
    return getattr(item, name, None)


class UnknownName(KeyError):
    """A robot or object name the world does not hold; ``str()`` is a readable message."""

    def __str__(self) -> str:
        return str(self.args[0])


class World:
    """Physics of the shared table scene; not thread-safe except through :attr:`lock`."""

    def __init__(self, scenario: Any, gui: bool = False, time_step: float = 1.0 / 240.0,
                 settle_time: float = SETTLE_TIME):
        self.file: str | None = _optional_field(scenario, "file")
        self.scenario_name: str = _optional_field(scenario, "name") or ""
        self.table: Table = _optional_field(scenario, "table") or TABLE
        self.time_step = float(time_step)
        self.lock = threading.RLock()
        self.sim_time = 0.0
        if gui and not os.environ.get("DISPLAY"):
            # pybullet's GUI would print "cannot connect to X server" and end the whole process
            raise RuntimeError("the pybullet GUI needs a display (DISPLAY is not set); run with gui=False")
        self.client = p.connect(p.GUI if gui else p.DIRECT)
        if gui:  # no side panels; nothing drawn while the world is built (each new body would redraw it)
            p.configureDebugVisualizer(p.COV_ENABLE_GUI, 0, physicsClientId=self.client)
            p.configureDebugVisualizer(p.COV_ENABLE_RENDERING, 0, physicsClientId=self.client)
        self._arms: dict[str, Arm] = {}
        self._bases: dict[str, tuple[Point, float]] = {}
        self._homes: dict[str, Point] = {}
        self._robot_bodies: dict[str, int] = {}
        self._movable: dict[str, list[tuple[int, str]]] = {}  # robot -> (joint index, name), for joint_states
        self._objects: dict[str, int] = {}
        self._places: dict[str, Point] = {}
        self._holds: dict[str, tuple[str, int]] = {}  # robot -> (object, constraint id)
        self._controllers: list[Controller] = []
        self._contacts_off: set[tuple[str, str]] = set()
        self._steps = 0
        self._camera = HeadCamera()
        try:
            self._build(scenario, settle_time)
        except BaseException:
            self.close()
            raise
        if gui:
            p.configureDebugVisualizer(p.COV_ENABLE_RENDERING, 1, physicsClientId=self.client)

    # -- construction ------------------------------------------------------------------------------------
    def _build(self, scenario: Any, settle_time: float) -> None:
        c = self.client
        p.resetSimulation(physicsClientId=c)
        p.setGravity(0.0, 0.0, GRAVITY, physicsClientId=c)
        p.setTimeStep(self.time_step, physicsClientId=c)
        p.setPhysicsEngineParameter(numSolverIterations=SOLVER_ITERATIONS, physicsClientId=c)
        self.floor = spawn_floor(c)
        self.table_body = spawn_table(c, self.table)
        for spec in _field(scenario, "robots"):
            self._add_robot(spec)
        objects = _field(scenario, "objects")
        for name, spec in objects.items():
            self._add_object(name, spec)
        p.setRealTimeSimulation(0, physicsClientId=c)
        for _ in range(int(round(settle_time / self.time_step))):
            p.stepSimulation(physicsClientId=c)
        self.sim_time = 0.0

    def _add_robot(self, spec: Any) -> None:
        name = _field(spec, "name")
        where = f"robots.{name}"
        model = model_for(name)
        if model is None:
            raise InputError(
                self.file, where,
                f"unknown robot {name!r}; the sim has {', '.join(ROBOTS)} (a second one: e.g. 'pr2_2')",
            )
        base = as_point(_field(spec, "base"))
        yaw = base_yaw(base)
        orientation = p.getQuaternionFromEuler((0.0, 0.0, yaw))
        body = p.loadURDF(str(model.urdf_path), base, orientation, useFixedBase=True, physicsClientId=self.client)
        p.changeDynamics(body, -1, activationState=p.ACTIVATION_STATE_DISABLE_SLEEPING, physicsClientId=self.client)
        arm = Arm(self.client, body, model, base, orientation)
        self._arms[name] = arm
        self._bases[name] = (base, yaw)
        self._robot_bodies[name] = body
        start = as_point(_field(spec, "gripper_start"))
        solutions = [arm.ik.solve(start, top_down_quat(yaw)) for yaw in yaw_candidates(natural_yaw(base, start))]
        solution = min(solutions, key=lambda s: s.position_error)
        if not solution.ok:
            raise InputError(
                self.file, f"{where}.gripper_start",
                f"{start} is out of reach of {name}'s right arm with the gripper pointing down "
                f"(best IK solution {100 * solution.position_error:.1f} cm off)",
            )
        arm.reset(solution.q)
        self._homes[name] = start

    def _add_object(self, name: str, spec: Any) -> None:
        where = f"objects.{name}"
        if name not in OBJECTS:
            raise InputError(self.file, where, f"unknown object {name!r}; known objects: {', '.join(OBJECT_NAMES)}")
        x, y, _ = as_point(_field(spec, "position"))
        if not self.table.covers(x, y, inset=ON_TABLE_INSET):
            raise InputError(
                self.file, f"{where}.position",
                f"({x}, {y}) is not on the table (|x| <= {self.table.length_x / 2 - ON_TABLE_INSET:.2f}, "
                f"|y| <= {self.table.width_y / 2 - ON_TABLE_INSET:.2f})",
            )
        body = spawn_object(self.client, name, (x, y, self.rest_height(name) + SPAWN_GAP))
        self._objects[name] = body
        place = _optional_field(spec, "place")
        if place is not None:
            self._places[name] = as_point(place)

    # -- names and static facts --------------------------------------------------------------------------
    @property
    def robot_names(self) -> list[str]:
        return list(self._arms)

    @property
    def object_names(self) -> list[str]:
        return list(self._objects)

    def has_object(self, name: str) -> bool:
        return name in self._objects

    def arm(self, robot: str) -> Arm:
        try:
            return self._arms[robot]
        except KeyError:
            raise UnknownName(f"unknown robot {robot!r}; robots here: {', '.join(self._arms)}") from None

    def object_body(self, name: str) -> int:
        try:
            return self._objects[name]
        except KeyError:
            raise UnknownName(f"unknown object {name!r}; objects here: {', '.join(self._objects)}") from None

    def base_pose(self, robot: str) -> tuple[Point, float]:
        """Base position and yaw (the robot faces the table centre)."""
        self.arm(robot)
        return self._bases[robot]

    def home_position(self, robot: str) -> Point:
        """Where the robot's gripper started (the scenario's ``gripper_start``); motions end there."""
        self.arm(robot)
        return self._homes[robot]

    @staticmethod
    def rest_height(name: str) -> float:
        """z of the object's centre when it stands upright on the table."""
        return Table.top_z + OBJECTS[name].half_height

    def right_direction(self, robot: str) -> Point:
        """Unit vector to the robot's own right, in the world frame."""
        _, yaw = self.base_pose(robot)
        return (math.sin(yaw), -math.cos(yaw), 0.0)

    def natural_grasp_yaw(self, robot: str, position: Point) -> float:
        """Finger-axis yaw that suits the arm at ``position``: across the line from the base to it."""
        return natural_yaw(self.base_pose(robot)[0], position)

    # -- state -------------------------------------------------------------------------------------------
    def object_pose(self, name: str) -> Pose:
        with self.lock:
            pos, orn = p.getBasePositionAndOrientation(self.object_body(name), physicsClientId=self.client)
        return as_point(pos), (orn[0], orn[1], orn[2], orn[3])

    def object_poses(self) -> dict[str, Pose]:
        return {name: self.object_pose(name) for name in self._objects}

    def object_velocity(self, name: str) -> float:
        """Linear speed of the object (m/s): near zero when it rests."""
        with self.lock:
            lin, _ = p.getBaseVelocity(self.object_body(name), physicsClientId=self.client)
        return float(np.linalg.norm(lin))

    def object_bottom(self, name: str) -> float:
        """Lowest z of the object's bounding box."""
        return self.object_aabb(name)[0][2]

    def object_aabb(self, name: str) -> tuple[Point, Point]:
        body = self.object_body(name)
        lows, highs = [], []
        with self.lock:
            for link in range(-1, p.getNumJoints(body, physicsClientId=self.client)):
                low, high = p.getAABB(body, link, physicsClientId=self.client)
                lows.append(low)
                highs.append(high)
        return as_point(np.min(lows, axis=0)), as_point(np.max(highs, axis=0))

    def place_target(self, name: str, place: Sequence[float]) -> Point:
        """Where the object's centre belongs when it stands at ``place``, taking the place's z as "on the table".

        A place z near the table (as scenario files write it, e.g. 0.65) means standing on the table, so
        the object's resting height stands in for it; a place well above that (a stack) is used as is.
        """
        target_z = place[2] if place[2] > self.rest_height(name) + 0.05 else self.rest_height(name)
        return (float(place[0]), float(place[1]), float(target_z))

    def place_error(self, name: str, place: Sequence[float]) -> float:
        """Distance (m) of the object from its place pose (see :meth:`place_target`)."""
        return math.dist(self.object_pose(name)[0], self.place_target(name, place))

    def gripper_pose(self, robot: str) -> Pose:
        """The grasp point (tool frame) of ``robot``'s right gripper; its x axis is the approach direction."""
        with self.lock:
            return self.arm(robot).tool_pose()

    def joint_states(self, robot: str) -> list[tuple[str, float, float]]:
        """``(name, position, velocity)`` of each movable joint of ``robot`` (URDF names): its /joint_states."""
        arm = self.arm(robot)
        with self.lock:
            joints = self._movable.get(robot)
            if joints is None:
                infos = [p.getJointInfo(arm.body, j, physicsClientId=self.client)
                         for j in range(p.getNumJoints(arm.body, physicsClientId=self.client))]
                joints = [(i[0], i[1].decode()) for i in infos if i[2] != p.JOINT_FIXED]
                self._movable[robot] = joints
            states = p.getJointStates(arm.body, [j for j, _ in joints], physicsClientId=self.client)
        return [(name, float(s[0]), float(s[1])) for (_, name), s in zip(joints, states, strict=True)]

    def camera_link_pose(self, robot: str = "pr2") -> Pose:
        """World pose of the robot's ``head_camera`` link (x along the optical axis, z up)."""
        arm = self.arm(robot)
        if arm.model.camera_link is None:
            raise UnknownName(f"robot {robot!r} has no head camera")
        link = link_index(self.client, arm.body, arm.model.camera_link)
        with self.lock:
            state = p.getLinkState(arm.body, link, computeForwardKinematics=True, physicsClientId=self.client)
        return as_point(state[4]), (state[5][0], state[5][1], state[5][2], state[5][3])

    def camera_intrinsics(self) -> CameraIntrinsics:
        """The intrinsics of the head camera :meth:`render_head_camera` draws with by default."""
        return self._camera.intrinsics

    def render_head_camera(self, camera: HeadCamera | None = None, robot: str = "pr2",
                           renderer: int = p.ER_TINY_RENDERER, segmentation: bool = True) -> CameraFrame:
        """One frame of ``robot``'s head camera (640x480 Kinect-like unless ``camera`` says otherwise)."""
        camera = camera or self._camera
        with self.lock:
            return camera.render(self.client, self.camera_link_pose(robot), renderer=renderer,
                                 segmentation=segmentation)

    def body_names(self) -> dict[int, str]:
        """pybullet body id -> object or robot name, e.g. to read a camera frame's segmentation."""
        names = {body: name for name, body in self._objects.items()}
        names.update({body: name for name, body in self._robot_bodies.items()})
        names[self.table_body] = "table"
        names[self.floor] = "floor"
        return names

    # -- the World protocol (behaviours/world.py): what robots ask before they start or believe a step ----
    def object_position(self, name: str) -> Point | None:
        """Where the object's centre is now; None for an object this world does not have."""
        if name not in self._objects:
            return None
        return self.object_pose(name)[0]

    def held_by(self, name: str) -> str | None:
        """The robot whose gripper holds the object (a grasp constraint), None when none does."""
        return self.holder_of(name)

    def picking(self, name: str) -> str | None:
        """The robot whose running motion is on the object (from its approach to the end of its retreat),
        else the one holding it."""
        for running in self._controllers:
            if getattr(running, "object_name", None) == name:
                return running.robot
        return self.holder_of(name)

    def place_of(self, name: str) -> Point | None:
        """The object's place from the scenario, None when the scenario gives none."""
        return self._places.get(name)

    def at_place(self, name: str) -> bool:
        """The object rests within the place tolerance of its place (horizontally) and in no gripper."""
        position, place = self.object_position(name), self.place_of(name)
        if position is None or place is None or self.holder_of(name) is not None:
            return False
        return within_place_tolerance(position, place)

    # -- grasping ----------------------------------------------------------------------------------------
    def held_object(self, robot: str) -> str | None:
        hold = self._holds.get(robot)
        return hold[0] if hold else None

    def holder_of(self, name: str) -> str | None:
        for robot, (held, _) in self._holds.items():
            if held == name:
                return robot
        return None

    def set_gripper_contacts(self, robot: str, name: str, enabled: bool) -> None:
        """Turn contacts between ``robot``'s gripper links and the object on or off.

        Off while held, so the fingers and the grasp constraint do not fight. :meth:`step` turns them back
        on by itself once the object is free and the gripper has moved away from it (so a released object
        never starts inside a finger).
        """
        arm, body = self.arm(robot), self.object_body(name)
        if enabled:
            self._contacts_off.discard((robot, name))
        else:
            self._contacts_off.add((robot, name))
        with self.lock:
            for link in arm.gripper_links:
                for obj_link in range(-1, p.getNumJoints(body, physicsClientId=self.client)):
                    p.setCollisionFilterPair(arm.body, body, link, obj_link, int(enabled),
                                             physicsClientId=self.client)

    def grasp(self, robot: str, name: str) -> None:
        """Hold ``name`` rigidly in ``robot``'s gripper where it is now (a fixed constraint)."""
        arm, body = self.arm(robot), self.object_body(name)
        if robot in self._holds:
            raise RuntimeError(f"{robot} already holds {self._holds[robot][0]}")
        holder = self.holder_of(name)
        if holder is not None:
            raise RuntimeError(f"{name} is held by {holder}")
        with self.lock:
            self.set_gripper_contacts(robot, name, False)
            p.changeDynamics(body, -1, activationState=p.ACTIVATION_STATE_DISABLE_SLEEPING,
                             physicsClientId=self.client)
            tool_state = p.getLinkState(arm.body, arm.tool, computeForwardKinematics=True,
                                        physicsClientId=self.client)
            # constraint frames are relative to the link's centre of mass frame (the tool's is its origin)
            tool_com = (as_point(tool_state[0]), tuple(tool_state[1]))
            local_pos, local_orn = relative_pose(tool_com, self.object_pose(name))  # type: ignore[arg-type]
            constraint = p.createConstraint(
                arm.body, arm.tool, body, -1, p.JOINT_FIXED, (0, 0, 0),
                parentFramePosition=local_pos, childFramePosition=(0, 0, 0),
                parentFrameOrientation=local_orn, childFrameOrientation=(0, 0, 0, 1),
                physicsClientId=self.client,
            )
            p.changeConstraint(constraint, maxForce=HOLD_FORCE, physicsClientId=self.client)
        self._holds[robot] = (name, constraint)

    def release(self, robot: str) -> str | None:
        """Let go of whatever ``robot`` holds; return its name (None when it held nothing)."""
        hold = self._holds.pop(robot, None)
        if hold is None:
            return None
        body = self.object_body(hold[0])
        with self.lock:
            p.removeConstraint(hold[1], physicsClientId=self.client)
            p.changeDynamics(body, -1, activationState=p.ACTIVATION_STATE_ENABLE_SLEEPING,
                             physicsClientId=self.client)
            p.changeDynamics(body, -1, activationState=p.ACTIVATION_STATE_WAKE_UP, physicsClientId=self.client)
        return hold[0]

    # -- time --------------------------------------------------------------------------------------------
    def add_controller(self, controller: Controller) -> None:
        """Advance ``controller`` before every physics step until it reports it is finished."""
        with self.lock:
            for running in self._controllers:
                if running.robot == controller.robot:
                    raise RuntimeError(f"{controller.robot} is already running a motion")
            self._controllers.append(controller)

    def remove_controller(self, controller: Controller) -> None:
        with self.lock:
            if controller in self._controllers:
                self._controllers.remove(controller)

    def busy(self, robot: str) -> bool:
        return any(c.robot == robot for c in self._controllers)

    def step(self, n: int = 1) -> None:
        """Advance physics by ``n`` time steps, running the registered motions before each."""
        with self.lock:
            for _ in range(n):
                for controller in list(self._controllers):
                    if not controller.update(self.sim_time):
                        self._controllers.remove(controller)
                p.stepSimulation(physicsClientId=self.client)
                self.sim_time += self.time_step
                self._steps += 1
                if self._contacts_off and self._steps % CONTACT_CHECK_STEPS == 0:
                    self._restore_contacts()

    def _restore_contacts(self) -> None:
        for robot, name in list(self._contacts_off):
            if self.holder_of(name) == robot:
                continue
            tool = self._arms[robot].tool_pose()[0]
            if math.dist(tool, self.object_pose(name)[0]) > CONTACT_RESTORE_DISTANCE:
                self.set_gripper_contacts(robot, name, True)

    def run_for(self, seconds: float) -> None:
        self.step(max(0, int(round(seconds / self.time_step))))

    def close(self) -> None:
        for arm in self._arms.values():
            arm.close()
        self._arms.clear()
        if p.isConnected(self.client):
            p.disconnect(self.client)

    def __enter__(self) -> World:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


__all__ = ["World", "UnknownName", "Controller"]
