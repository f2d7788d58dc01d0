"""A robot's right arm: inverse kinematics on a shadow copy, joint-space trajectories, joint motors.

Why a shadow copy: pybullet's ``calculateInverseKinematics`` starts from the body's *current* joint
state and is only accurate when iterated (solve, set the joints, solve again). Doing that on the real
robot would teleport it. So every :class:`IkSolver` owns its own DIRECT physics client holding one more
copy of the robot at the same base pose, where joints may be reset freely; the robot in the world only
ever moves through its joint motors.

A motion is planned as straight tool lines (:meth:`Arm.plan_line`): waypoints along a minimum-jerk
profile, each solved from the previous one, so the arm follows a smooth path and a target that cannot
be reached is known before the arm moves.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pybullet as p

from multi_robot_task_tree.geometry import Point, Pose, Quat, as_point
from multi_robot_task_tree.sim.geometry import lerp, min_jerk, quat_angle, slerp
from multi_robot_task_tree.sim.robots import RobotModel

POSITION_TOLERANCE = 0.005  # m: an IK solution further than this from the target is a failure
ORIENTATION_TOLERANCE = 0.08  # rad
WAYPOINT_RATE = 40.0  # waypoints per second of motion
MAX_JOINT_STEP = 0.35  # rad between two waypoints: more means IK jumped to another branch
CONVERGED_POSITION = 0.0015  # m: good enough to stop iterating
CONVERGED_ORIENTATION = 0.02  # rad
POSITION_GAIN = 0.6
VELOCITY_GAIN = 1.0


def _joint_table(client: int, body: int) -> dict[str, int]:
    return {
        p.getJointInfo(body, j, physicsClientId=client)[1].decode(): j
        for j in range(p.getNumJoints(body, physicsClientId=client))
    }


def link_index(client: int, body: int, link: str) -> int:
    for j in range(p.getNumJoints(body, physicsClientId=client)):
        if p.getJointInfo(body, j, physicsClientId=client)[12].decode() == link:
            return j
    raise KeyError(f"link {link!r} not in the URDF")


@dataclass(frozen=True)
class IkSolution:
    q: tuple[float, ...]  # the 7 arm joints
    position_error: float
    orientation_error: float

    @property
    def ok(self) -> bool:
        return self.position_error <= POSITION_TOLERANCE and self.orientation_error <= ORIENTATION_TOLERANCE


class IkSolver:
    """Inverse and forward kinematics of one robot's right arm, on a private shadow copy."""

    def __init__(self, model: RobotModel, base_position: Point, base_orientation: Quat):
        self.model = model
        self.client = p.connect(p.DIRECT)
        self.body = p.loadURDF(
            str(model.urdf_path), base_position, base_orientation, useFixedBase=True, physicsClientId=self.client
        )
        joints = _joint_table(self.client, self.body)
        self.tool = link_index(self.client, self.body, model.tool_link)
        self.arm_joints = [joints[name] for name in model.arm_joints]
        # calculateInverseKinematics works on every movable joint, in joint-index order
        self.dofs = [
            j
            for j in range(p.getNumJoints(self.body, physicsClientId=self.client))
            if p.getJointInfo(self.body, j, physicsClientId=self.client)[2] != p.JOINT_FIXED
        ]
        self._arm_dof = [self.dofs.index(j) for j in self.arm_joints]
        info = [p.getJointInfo(self.body, j, physicsClientId=self.client) for j in self.dofs]
        self.lower = [i[8] for i in info]
        self.upper = [i[9] for i in info]
        self.ranges = [hi - lo for lo, hi in zip(self.lower, self.upper, strict=True)]
        self.arm_lower = np.array([self.lower[k] for k in self._arm_dof])
        self.arm_upper = np.array([self.upper[k] for k in self._arm_dof])
        self.max_velocity = [info[k][11] for k in self._arm_dof]
        self._rest_all = self._full(model.rest_pose)
        # fingers are not part of the arm's IK: pin them
        for k, j in enumerate(self.dofs):
            if j not in self.arm_joints:
                self.upper[k] = self.lower[k] + 1e-4
                self.ranges[k] = 1e-4

    def _full(self, arm_q: Sequence[float]) -> list[float]:
        full = [0.0] * len(self.dofs)
        for k, value in zip(self._arm_dof, arm_q, strict=True):
            full[k] = float(value)
        return full

    def _set(self, arm_q: Sequence[float]) -> None:
        for j, value in zip(self.arm_joints, arm_q, strict=True):
            p.resetJointState(self.body, j, value, physicsClientId=self.client)

    def forward(self, arm_q: Sequence[float]) -> Pose:
        """Tool pose in the world frame for the arm joint values ``arm_q``."""
        self._set(arm_q)
        state = p.getLinkState(self.body, self.tool, computeForwardKinematics=True, physicsClientId=self.client)
        return as_point(state[4]), (state[5][0], state[5][1], state[5][2], state[5][3])

    def solve(self, position: Point, orientation: Quat, seed: Sequence[float] | None = None,
              iterations: int = 20) -> IkSolution:
        """Joint values putting the tool at ``position`` with ``orientation``, starting from ``seed``."""
        q = np.array(seed if seed is not None else self.model.rest_pose, dtype=float)
        best = None
        for _ in range(iterations):
            self._set(q)
            full = p.calculateInverseKinematics(
                self.body,
                self.tool,
                position,
                orientation,
                lowerLimits=self.lower,
                upperLimits=self.upper,
                jointRanges=self.ranges,
                restPoses=self._rest_all,
                maxNumIterations=20,
                residualThreshold=1e-4,
                physicsClientId=self.client,
            )
            q = np.clip(np.array([full[k] for k in self._arm_dof]), self.arm_lower, self.arm_upper)
            pos, orn = self.forward(q)
            solution = IkSolution(tuple(float(v) for v in q), math.dist(pos, position), quat_angle(orn, orientation))
            if best is None or (solution.position_error + 0.05 * solution.orientation_error
                                < best.position_error + 0.05 * best.orientation_error):
                best = solution
            if solution.position_error < CONVERGED_POSITION and solution.orientation_error < CONVERGED_ORIENTATION:
                break
        assert best is not None
        return best

    def close(self) -> None:
        if p.isConnected(self.client):
            p.disconnect(self.client)


@dataclass
class JointTrajectory:
    """Arm joint values at increasing times (seconds from the trajectory's start)."""

    times: np.ndarray  # (n,)
    positions: np.ndarray  # (n, 7)
    end_pose: Pose

    @property
    def duration(self) -> float:
        return float(self.times[-1])

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Joint positions and velocities at time ``t`` (held at the ends)."""
        if t <= 0.0:
            return self.positions[0], np.zeros(self.positions.shape[1])
        if t >= self.duration:
            return self.positions[-1], np.zeros(self.positions.shape[1])
        k = int(np.searchsorted(self.times, t, side="right")) - 1
        span = self.times[k + 1] - self.times[k]
        fraction = (t - self.times[k]) / span
        q = self.positions[k] + fraction * (self.positions[k + 1] - self.positions[k])
        qd = (self.positions[k + 1] - self.positions[k]) / span
        return q, qd


class PlanningError(Exception):
    """No joint path along the requested tool line; the message says where and why."""


class Arm:
    """The right arm of one robot in the world: reads joints, plans, and drives the joint motors."""

    def __init__(self, client: int, body: int, model: RobotModel, base_position: Point, base_orientation: Quat):
        self.client = client
        self.body = body
        self.model = model
        joints = _joint_table(client, body)
        self.arm_joints = [joints[name] for name in model.arm_joints]
        self.finger_joints = [joints[name] for name in model.finger_joints]
        self.tool = link_index(client, body, model.tool_link)
        self.gripper_links = self._gripper_links()
        self.ik = IkSolver(model, base_position, base_orientation)
        self.efforts = [p.getJointInfo(body, j, physicsClientId=client)[10] for j in self.arm_joints]
        self.finger_effort = p.getJointInfo(body, self.finger_joints[0], physicsClientId=client)[10]
        self.target = np.array(model.rest_pose, dtype=float)
        self.finger_target = model.finger_open

    def _gripper_links(self) -> list[int]:
        """Links from the wrist roll joint out: the palm, the fingers, the tool frame."""
        wrist = self.arm_joints[-1]
        links = {wrist}
        for j in range(p.getNumJoints(self.body, physicsClientId=self.client)):
            parent = p.getJointInfo(self.body, j, physicsClientId=self.client)[16]
            if parent in links:
                links.add(j)
        return sorted(links)

    # -- state -------------------------------------------------------------------------------------------
    def joint_positions(self) -> np.ndarray:
        states = p.getJointStates(self.body, self.arm_joints, physicsClientId=self.client)
        return np.array([s[0] for s in states])

    def tool_pose(self) -> Pose:
        state = p.getLinkState(self.body, self.tool, computeForwardKinematics=True, physicsClientId=self.client)
        return as_point(state[4]), (state[5][0], state[5][1], state[5][2], state[5][3])

    def finger_opening(self) -> float:
        return float(p.getJointState(self.body, self.finger_joints[0], physicsClientId=self.client)[0])

    # -- commands ----------------------------------------------------------------------------------------
    def reset(self, q: Sequence[float], finger: float | None = None) -> None:
        """Teleport the joints (only when the world is built, before physics runs) and hold there."""
        finger = self.model.finger_open if finger is None else finger
        for j, value in zip(self.arm_joints, q, strict=True):
            p.resetJointState(self.body, j, value, physicsClientId=self.client)
        for j in self.finger_joints:
            p.resetJointState(self.body, j, finger, physicsClientId=self.client)
        self.command(np.array(q, dtype=float))
        self.command_fingers(finger)

    def command(self, q: np.ndarray, qd: np.ndarray | None = None) -> None:
        """Position targets (and feed-forward velocities) for the 7 arm joint motors."""
        self.target = np.array(q, dtype=float)
        velocities = [0.0] * len(q) if qd is None else [float(v) for v in qd]
        p.setJointMotorControlArray(
            self.body,
            self.arm_joints,
            p.POSITION_CONTROL,
            targetPositions=[float(v) for v in q],
            targetVelocities=velocities,
            forces=self.efforts,
            positionGains=[POSITION_GAIN] * len(q),
            velocityGains=[VELOCITY_GAIN] * len(q),
            physicsClientId=self.client,
        )

    def command_fingers(self, opening: float) -> None:
        """Each finger to ``opening`` metres from the gripper axis."""
        self.finger_target = opening
        p.setJointMotorControlArray(
            self.body,
            self.finger_joints,
            p.POSITION_CONTROL,
            targetPositions=[opening, opening],
            forces=[self.finger_effort] * 2,
            positionGains=[0.3, 0.3],
            physicsClientId=self.client,
        )

    # -- planning ----------------------------------------------------------------------------------------
    def plan_line(self, start: Pose, end: Pose, speed: float, seed: Sequence[float],
                  angular_speed: float = 1.2, min_duration: float = 0.4) -> JointTrajectory:
        """Joint trajectory moving the tool along the straight line ``start`` -> ``end``.

        Duration from the mean tool speed and the rotation; minimum-jerk along the line. Raises
        :class:`PlanningError` naming the first waypoint with no IK solution or a branch jump.
        """
        length = math.dist(start[0], end[0])
        turn = quat_angle(start[1], end[1])
        duration = max(min_duration, length / speed, turn / angular_speed)
        count = max(2, int(math.ceil(duration * WAYPOINT_RATE)) + 1)
        times = np.linspace(0.0, duration, count)
        positions = np.empty((count, len(self.arm_joints)))
        q = np.array(seed, dtype=float)
        for k, t in enumerate(times):
            s = min_jerk(t / duration)
            target_pos = lerp(start[0], end[0], s)
            target_orn = slerp(start[1], end[1], s)
            solution = self.ik.solve(target_pos, target_orn, seed=q, iterations=6 if k else 20)
            if not solution.ok:
                raise PlanningError(
                    f"no IK solution at ({target_pos[0]:.3f}, {target_pos[1]:.3f}, {target_pos[2]:.3f}): "
                    f"{100 * solution.position_error:.1f} cm, {math.degrees(solution.orientation_error):.0f} deg off"
                )
            new_q = np.array(solution.q)
            if k and float(np.max(np.abs(new_q - q))) > MAX_JOINT_STEP:
                raise PlanningError(
                    f"IK jumped to another arm configuration near ({target_pos[0]:.3f}, {target_pos[1]:.3f}, "
                    f"{target_pos[2]:.3f})"
                )
            positions[k] = new_q
            q = new_q
        # slow down where a joint would exceed its velocity limit (the path stays the same)
        speeds = np.abs(np.diff(positions, axis=0)) / np.diff(times)[:, None]
        ratio = float(np.max(speeds / np.array(self.ik.max_velocity)[None, :])) if count > 1 else 0.0
        if ratio > 0.8:
            times = times * (ratio / 0.8)
        return JointTrajectory(times, positions, end)

    def close(self) -> None:
        self.ik.close()
