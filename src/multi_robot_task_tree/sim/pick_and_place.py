"""PickAndPlace for a robot's right arm, as a state machine the world advances one physics step at a time.

Why step-able: the ROS action server must publish the phase as feedback and must be able to preempt,
and both robots' motions must share one physics clock. So a :class:`PickAndPlaceMotion` registers with
the :class:`~multi_robot_task_tree.sim.world.World`, which calls :meth:`PickAndPlaceMotion.update`
before each physics step; whoever steps the world sees ``phase`` change and ``result`` appear.

The motion (all through the joint motors; nothing is teleported):

- approach: open the fingers, go to travel height above the object, descend to the grasp pose;
- grasp:    close the fingers, then hold the object with a fixed constraint (gripper tool <- object);
- lift:     straight up, until the object's bottom clears the other objects;
- carry:    to a point above and to the robot's right of the place pose, pause there (as in the paper,
            so that a watcher sees where it is going), then above the place pose;
- place:    descend until the object's bottom is just above its resting height, open, release;
- retreat:  straight up, then back to the robot's home pose (its scenario ``gripper_start``), out of
            the other robots' way and of the head camera's view; then check where the object ended.

It starts from the object's *current* pose and the arm's current configuration, so a robot can take
over an object another robot dropped half-way. Failures end the motion with a reason: unknown object,
object or place out of reach, IK failure on the way, the arm blocked, the object dropped (it ended far
from where the gripper holds it), the object placed too far from its place pose, or cancelled.
"""

from __future__ import annotations

import math
from collections.abc import Generator, Sequence
from dataclasses import dataclass
from enum import StrEnum

import pybullet as p

from multi_robot_task_tree.behaviours.world import PLACE_TOLERANCE_M
from multi_robot_task_tree.sim.arm import PlanningError
from multi_robot_task_tree.sim.geometry import (
    Pose,
    Quat,
    Vec3,
    compose,
    relative_pose,
    top_down_quat,
    vec3,
    yaw_of,
)
from multi_robot_task_tree.sim.grasp import (
    TRAVEL_Z,
    choose_finger_yaw,
    finger_opening,
    grasp_tool_z,
    natural_yaw,
)
from multi_robot_task_tree.sim.objects import OBJECTS
from multi_robot_task_tree.sim.reach import check_reach
from multi_robot_task_tree.sim.table import TABLE_TOP_Z
from multi_robot_task_tree.sim.world import World


class Phase(StrEnum):
    APPROACH = "approach"
    GRASP = "grasp"
    LIFT = "lift"
    CARRY = "carry"
    PLACE = "place"
    RETREAT = "retreat"


@dataclass(frozen=True)
class MotionResult:
    success: bool
    reason: str = ""  # empty on success
    phase: Phase | None = None  # the phase it ended in (None: refused before moving)
    duration: float = 0.0  # simulated seconds from start to end


@dataclass(frozen=True)
class MotionSettings:
    speed: float = 0.3  # m/s, mean tool speed along each straight line
    hover: float = 0.08  # m above the grasp / place tool pose where the vertical moves start
    carry_clearance: float = 0.11  # m between the table top and the held object's bottom while carried
    pause_right: float = 0.06  # m to the robot's right of the place pose ...
    pause_up: float = 0.06  # ... and above the carry height
    pause_time: float = 0.5  # s
    grasp_time: float = 0.35  # s for the fingers to close
    release_time: float = 0.3  # s for the fingers to open and the object to settle
    retreat_up: float = 0.12  # m
    park: bool = True  # end back at the robot's home (its scenario gripper_start): out of the others' way
    release_gap: float = 0.004  # m between the object's bottom and its resting height at release
    drop_distance: float = 0.03  # m between held object and gripper that counts as dropped
    place_tolerance: float = PLACE_TOLERANCE_M  # m, horizontal, for success (the World's "at its place")
    max_tilt: float = math.radians(20)  # an object placed more tilted than when grasped has tipped over
    fine_tolerance: float = 0.006  # m the tool must come within at the grasp and place poses
    coarse_tolerance: float = 0.02  # m at the other waypoints
    settle_timeout: float = 1.5  # s the arm may take beyond the planned time before it counts as blocked


class _Failure(Exception):
    pass


def _tilt(orientation: Quat, reference: Quat) -> float:
    """Angle between the object's up axis now and in ``reference`` (rotations about the vertical ignored)."""
    up_now = p.getMatrixFromQuaternion(orientation)[2::3]
    up_ref = p.getMatrixFromQuaternion(reference)[2::3]
    dot = sum(a * b for a, b in zip(up_now, up_ref, strict=True))
    return math.acos(max(-1.0, min(1.0, dot)))


def _horizontal(a: Sequence[float], b: Sequence[float]) -> float:
    return math.hypot(a[0] - b[0], a[1] - b[1])


class PickAndPlaceMotion:
    """Pick ``object_name`` with ``robot``'s right arm and put it at ``place`` (world frame, object centre).

    Construction never raises for bad goals: the motion is then finished at once with a failed
    :attr:`result`. Otherwise it registers with the world and runs while the world steps.
    """

    def __init__(self, world: World, robot: str, object_name: str, place: Sequence[float],
                 settings: MotionSettings | None = None):
        self.world = world
        self.robot = robot
        self.object_name = object_name
        self.place = vec3(place)
        self.settings = settings or MotionSettings()
        self.phase: Phase | None = None
        self.result: MotionResult | None = None
        self.start_time = world.sim_time
        self._now = world.sim_time
        self._hold: Pose | None = None  # object pose in the tool frame while held
        with world.lock:  # an action server may start a motion while the sim thread steps the world
            refusal = self._refusal()
            if refusal:
                self.result = MotionResult(False, refusal, None, 0.0)
                return
            self.arm = world.arm(robot)
            self._script = self._run()
            world.add_controller(self)

    # -- goal checks -------------------------------------------------------------------------------------
    def _refusal(self) -> str:
        world, robot, name = self.world, self.robot, self.object_name
        if robot not in world.robot_names:
            return f"unknown robot {robot!r}; robots here: {', '.join(world.robot_names)}"
        if not world.has_object(name):
            return f"unknown object {name!r}; objects here: {', '.join(world.object_names)}"
        if world.busy(robot):
            return f"{robot} is already running a motion"
        holder = world.holder_of(name)
        if holder is not None:
            return f"{name} is held by {holder}"
        ik = world.arm(robot).ik
        base = world.base_pose(robot)[0]
        verdict = check_reach(ik, base, self.place, name)
        if not verdict:
            x, y, z = self.place
            return f"place pose ({x:.3f}, {y:.3f}, {z:.3f}) is out of reach of {robot}: {verdict.reason}"
        position, _ = world.object_pose(name)
        verdict = check_reach(ik, base, position, name)
        if not verdict:
            return (f"{name} at ({position[0]:.3f}, {position[1]:.3f}, {position[2]:.3f}) is out of reach of "
                    f"{robot}: {verdict.reason}")
        return ""

    # -- driving -----------------------------------------------------------------------------------------
    @property
    def done(self) -> bool:
        return self.result is not None

    def update(self, now: float) -> bool:
        """Called by the world before each physics step; False once finished."""
        if self.result is not None:
            return False
        self._now = now
        try:
            next(self._script)
        except StopIteration:
            pass
        except _Failure as failure:
            self._finish(False, str(failure))
        except Exception as err:  # a bug here must fail this goal, not the sim node that steps the world
            self._finish(False, f"internal error in the motion: {err!r}")
        return self.result is None

    def step(self, dt: float | None = None) -> Phase | MotionResult:
        """Advance the whole world by ``dt`` seconds (default one physics step); the phase, or the result."""
        if self.result is None:
            steps = 1 if dt is None else max(1, int(round(dt / self.world.time_step)))
            self.world.step(steps)
        return self.result if self.result is not None else self.phase  # type: ignore[return-value]

    def run(self, timeout: float = 60.0) -> MotionResult:
        """Step the world until the motion ends (or ``timeout`` simulated seconds pass: then cancel)."""
        deadline = self.world.sim_time + timeout
        while self.result is None and self.world.sim_time < deadline:
            self.world.step(24)
        if self.result is None:
            self.cancel(f"timed out after {timeout:.0f} s")
        assert self.result is not None
        return self.result

    def cancel(self, reason: str = "cancelled") -> None:
        """Stop where the arm is; a held object is let go. Safe to call from another thread."""
        with self.world.lock:
            if self.result is None:
                self._finish(False, reason)
                self.world.remove_controller(self)

    def _finish(self, success: bool, reason: str = "") -> None:
        if not success and self.world.held_object(self.robot) is not None:
            self.world.release(self.robot)
            self.arm.command_fingers(self.arm.model.finger_open)
        if hasattr(self, "arm"):
            self.arm.command(self.arm.joint_positions())  # hold still where it is
        self.result = MotionResult(success, reason, self.phase, self.world.sim_time - self.start_time)

    # -- the motion --------------------------------------------------------------------------------------
    def _run(self) -> Generator[None, None, None]:
        s, world, arm, name = self.settings, self.world, self.arm, self.object_name
        shape = OBJECTS[name]
        base = world.base_pose(self.robot)[0]

        self.phase = Phase.APPROACH
        opening = finger_opening(shape, arm.model.finger_open)
        arm.command_fingers(opening)
        position, orientation = world.object_pose(name)
        low, high = world.object_aabb(name)
        neighbours = [world.object_aabb(other) for other in world.object_names
                      if other != name and math.dist(world.object_pose(other)[0], position) < 0.25]
        yaw = choose_finger_yaw(shape, yaw_of(orientation), natural_yaw(base, position), position, opening,
                                neighbours)
        down = top_down_quat(yaw)
        grasp_z = grasp_tool_z(high[2], low[2])
        tool = arm.tool_pose()[0]
        if tool[2] < TRAVEL_Z - 0.01 and _horizontal(tool, position) > 0.03:
            yield from self._move((tool[0], tool[1], TRAVEL_Z), down, "travel height", s.coarse_tolerance)
        yield from self._move((position[0], position[1], max(grasp_z + s.hover, TRAVEL_Z)), down,
                              "above the object", s.coarse_tolerance)
        position, _ = world.object_pose(name)  # where it is now, in case it was nudged
        yield from self._move((position[0], position[1], grasp_z), down, "the grasp pose", s.fine_tolerance)

        self.phase = Phase.GRASP
        world.set_gripper_contacts(self.robot, name, False)
        arm.command_fingers(max(0.0, shape.grasp_width / 2 - 0.002))
        yield from self._wait(s.grasp_time)
        world.grasp(self.robot, name)
        tool_pose, object_pose = arm.tool_pose(), world.object_pose(name)
        self._hold = relative_pose(tool_pose, object_pose)
        hang = tool_pose[0][2] - world.object_bottom(name)  # tool height above the object's bottom
        centre_above_bottom = object_pose[0][2] - world.object_bottom(name)
        offset = [object_pose[0][k] - tool_pose[0][k] for k in range(2)]

        self.phase = Phase.LIFT
        carry_z = max(TRAVEL_Z, TABLE_TOP_Z + s.carry_clearance + hang)
        here = tool_pose[0]
        yield from self._move((here[0], here[1], carry_z), down, "the lift pose", s.coarse_tolerance)

        self.phase = Phase.CARRY
        bottom_at_release = max(self.place[2] - centre_above_bottom, TABLE_TOP_Z) + s.release_gap
        place_tool = (self.place[0] - offset[0], self.place[1] - offset[1], bottom_at_release + hang)
        right = world.right_direction(self.robot)
        pause = (place_tool[0] + s.pause_right * right[0], place_tool[1] + s.pause_right * right[1],
                 carry_z + s.pause_up)
        yield from self._move(pause, down, "the pause point beside the place pose", s.coarse_tolerance)
        yield from self._wait(s.pause_time)
        yield from self._move((place_tool[0], place_tool[1], max(carry_z, place_tool[2] + s.hover)), down,
                              "above the place pose", s.coarse_tolerance)

        self.phase = Phase.PLACE
        yield from self._move(place_tool, down, "the place pose", s.fine_tolerance)
        world.release(self.robot)
        self._hold = None
        arm.command_fingers(opening)
        yield from self._wait(s.release_time)

        self.phase = Phase.RETREAT
        yield from self._move((place_tool[0], place_tool[1], place_tool[2] + s.retreat_up), down,
                              "the retreat pose", s.coarse_tolerance)
        if s.park:
            home = world.home_position(self.robot)
            yield from self._move(home, top_down_quat(natural_yaw(base, home)), "its home pose",
                                  s.coarse_tolerance)
        final, _ = world.object_pose(name)
        miss = _horizontal(final, self.place)
        if miss > s.place_tolerance:
            raise _Failure(f"{name} ended {100 * miss:.1f} cm from its place pose")
        tilt = _tilt(world.object_pose(name)[1], object_pose[1])
        if tilt > s.max_tilt:
            raise _Failure(f"{name} tipped over at its place pose ({math.degrees(tilt):.0f} deg)")
        bottom = world.object_bottom(name)
        if bottom_at_release - s.release_gap <= TABLE_TOP_Z + 0.005 and bottom > TABLE_TOP_Z + s.place_tolerance:
            raise _Failure(f"{name} ended on top of something, {100 * (bottom - TABLE_TOP_Z):.1f} cm above the table")
        self._finish(True)

    def _move(self, position: Vec3, orientation: Quat, what: str, tolerance: float) -> Generator[None, None, None]:
        """Follow a straight tool line from where the tool is now to ``position``."""
        arm = self.arm
        try:
            trajectory = arm.plan_line(arm.tool_pose(), (position, orientation), self.settings.speed,
                                       seed=arm.joint_positions())
        except PlanningError as err:
            raise _Failure(f"IK failed on the way to {what}: {err}") from None
        start = self._now
        while True:
            elapsed = self._now - start
            q, qd = trajectory.sample(elapsed)
            arm.command(q, qd)
            self._check_hold()
            if elapsed >= trajectory.duration:
                miss = math.dist(arm.tool_pose()[0], position)
                if miss <= tolerance:
                    return
                if elapsed > trajectory.duration + self.settings.settle_timeout:
                    raise _Failure(f"the arm did not reach {what}: the tool stopped {100 * miss:.1f} cm short "
                                   "(blocked?)")
            yield

    def _wait(self, duration: float) -> Generator[None, None, None]:
        start = self._now
        while self._now - start < duration:
            self._check_hold()
            yield

    def _check_hold(self) -> None:
        """While held, the object must stay where the gripper holds it."""
        if self._hold is None:
            return
        if self.world.held_object(self.robot) != self.object_name:
            self._hold = None
            raise _Failure(f"{self.object_name} dropped: the grasp was released during {self.phase.value}")
        expected, _ = compose(self.arm.tool_pose(), self._hold)
        actual, _ = self.world.object_pose(self.object_name)
        slip = math.dist(expected, actual)
        if slip > self.settings.drop_distance:
            raise _Failure(f"{self.object_name} dropped during {self.phase.value}: "
                           f"{100 * slip:.1f} cm from the gripper")
