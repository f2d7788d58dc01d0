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

from multi_robot_task_tree.geometry import Point, Pose, Quat, as_point, horizontal_distance
from multi_robot_task_tree.objects import OBJECTS
from multi_robot_task_tree.sim.arm import PlanningError
from multi_robot_task_tree.sim.geometry import absolute_pose, relative_pose, top_down_quat, yaw_of
from multi_robot_task_tree.sim.grasp import (
    TRAVEL_Z,
    choose_finger_yaw,
    finger_opening,
    grasp_tool_z,
    natural_yaw,
)
from multi_robot_task_tree.sim.reach import check_reach
from multi_robot_task_tree.sim.world import World
from multi_robot_task_tree.tolerances import PLACE_TOLERANCE_M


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


@dataclass(frozen=True)
class _Grip:
    """How the held object hangs from the tool, measured as the grasp closed."""

    object_pose: Pose  # the object's pose then (its tilt at the end is measured against it)
    tool: Point  # the tool's position then
    hang: float  # the tool's height above the object's bottom
    centre_above_bottom: float  # the object's centre above its bottom
    offset: tuple[float, float]  # the object's centre from the tool, horizontally (x, y)


def _tilt(orientation: Quat, reference: Quat) -> float:
    """Angle between the object's up axis now and in ``reference`` (rotations about the vertical ignored)."""
    up_now = p.getMatrixFromQuaternion(orientation)[2::3]
    up_ref = p.getMatrixFromQuaternion(reference)[2::3]
    dot = sum(a * b for a, b in zip(up_now, up_ref, strict=True))
    return math.acos(max(-1.0, min(1.0, dot)))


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
        self.place = as_point(place)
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
        verdict = check_reach(ik, base, self.place, name, world.table)
        if not verdict:
            x, y, z = self.place
            return f"place pose ({x:.3f}, {y:.3f}, {z:.3f}) is out of reach of {robot}: {verdict.reason}"
        position, _ = world.object_pose(name)
        verdict = check_reach(ik, base, position, name, world.table)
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
        """The whole motion, phase by phase; each phase is a generator the world advances a physics step a time."""
        base = self.world.base_pose(self.robot)[0]
        down, opening = yield from self._approach(base)
        grip = yield from self._grasp()
        carry_z = yield from self._lift(grip, down)
        place_tool, bottom_at_release = yield from self._carry(grip, down, carry_z)
        yield from self._place(place_tool, down, opening)
        yield from self._retreat(place_tool, down, base)
        self._check_placed(grip, bottom_at_release)
        self._finish(True)

    def _approach(self, base: Point) -> Generator[None, None, tuple[Quat, float]]:
        """Open the fingers, go over the object at travel height, descend to the grasp pose.

        Returns the top-down tool orientation (its finger yaw chosen for the object and its neighbours)
        and the finger opening, which the rest of the motion keeps.
        """
        s, world, arm, name = self.settings, self.world, self.arm, self.object_name
        shape = OBJECTS[name]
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
        if tool[2] < TRAVEL_Z - 0.01 and horizontal_distance(tool, position) > 0.03:
            yield from self._move((tool[0], tool[1], TRAVEL_Z), down, "travel height", s.coarse_tolerance)
        yield from self._move((position[0], position[1], max(grasp_z + s.hover, TRAVEL_Z)), down,
                              "above the object", s.coarse_tolerance)
        position, _ = world.object_pose(name)  # where it is now, in case it was nudged
        yield from self._move((position[0], position[1], grasp_z), down, "the grasp pose", s.fine_tolerance)
        return down, opening

    def _grasp(self) -> Generator[None, None, _Grip]:
        """Close the fingers, then hold the object with a fixed constraint; how it hangs from the tool."""
        world, arm, name = self.world, self.arm, self.object_name
        self.phase = Phase.GRASP
        world.set_gripper_contacts(self.robot, name, False)
        arm.command_fingers(max(0.0, OBJECTS[name].grasp_width / 2 - 0.002))
        yield from self._wait(self.settings.grasp_time)
        world.grasp(self.robot, name)
        tool_pose, object_pose = arm.tool_pose(), world.object_pose(name)
        self._hold = relative_pose(tool_pose, object_pose)
        bottom = world.object_bottom(name)
        return _Grip(object_pose, tool_pose[0], hang=tool_pose[0][2] - bottom,
                     centre_above_bottom=object_pose[0][2] - bottom,
                     offset=(object_pose[0][0] - tool_pose[0][0], object_pose[0][1] - tool_pose[0][1]))

    def _lift(self, grip: _Grip, down: Quat) -> Generator[None, None, float]:
        """Straight up to the carry height, where the object's bottom clears the others; returns that height."""
        s = self.settings
        self.phase = Phase.LIFT
        carry_z = max(TRAVEL_Z, self.world.table.top_z + s.carry_clearance + grip.hang)
        yield from self._move((grip.tool[0], grip.tool[1], carry_z), down, "the lift pose", s.coarse_tolerance)
        return carry_z

    def _carry(self, grip: _Grip, down: Quat, carry_z: float) -> Generator[None, None, tuple[Point, float]]:
        """To the pause point beside and above the place pose, a pause, then above the place pose.

        Returns the tool's place pose and the height of the object's bottom at release.
        """
        s, place = self.settings, self.place
        self.phase = Phase.CARRY
        bottom_at_release = max(place[2] - grip.centre_above_bottom, self.world.table.top_z) + s.release_gap
        place_tool = (place[0] - grip.offset[0], place[1] - grip.offset[1], bottom_at_release + grip.hang)
        right = self.world.right_direction(self.robot)
        pause = (place_tool[0] + s.pause_right * right[0], place_tool[1] + s.pause_right * right[1],
                 carry_z + s.pause_up)
        yield from self._move(pause, down, "the pause point beside the place pose", s.coarse_tolerance)
        yield from self._wait(s.pause_time)
        yield from self._move((place_tool[0], place_tool[1], max(carry_z, place_tool[2] + s.hover)), down,
                              "above the place pose", s.coarse_tolerance)
        return place_tool, bottom_at_release

    def _place(self, place_tool: Point, down: Quat, opening: float) -> Generator[None, None, None]:
        """Down to the place pose, open, let go."""
        self.phase = Phase.PLACE
        yield from self._move(place_tool, down, "the place pose", self.settings.fine_tolerance)
        self.world.release(self.robot)
        self._hold = None
        self.arm.command_fingers(opening)
        yield from self._wait(self.settings.release_time)

    def _retreat(self, place_tool: Point, down: Quat, base: Point) -> Generator[None, None, None]:
        """Straight up, then (``park``) back to the robot's home pose, out of the others' way."""
        s = self.settings
        self.phase = Phase.RETREAT
        yield from self._move((place_tool[0], place_tool[1], place_tool[2] + s.retreat_up), down,
                              "the retreat pose", s.coarse_tolerance)
        if s.park:
            home = self.world.home_position(self.robot)
            yield from self._move(home, top_down_quat(natural_yaw(base, home)), "its home pose",
                                  s.coarse_tolerance)

    def _check_placed(self, grip: _Grip, bottom_at_release: float) -> None:
        """Where the object ended: at its place, upright, on the table (unless it was put on something)."""
        s, world, name = self.settings, self.world, self.object_name
        table_top = world.table.top_z
        final, _ = world.object_pose(name)
        miss = horizontal_distance(final, self.place)
        if miss > s.place_tolerance:
            raise _Failure(f"{name} ended {100 * miss:.1f} cm from its place pose")
        tilt = _tilt(world.object_pose(name)[1], grip.object_pose[1])
        if tilt > s.max_tilt:
            raise _Failure(f"{name} tipped over at its place pose ({math.degrees(tilt):.0f} deg)")
        bottom = world.object_bottom(name)
        if bottom_at_release - s.release_gap <= table_top + 0.005 and bottom > table_top + s.place_tolerance:
            raise _Failure(f"{name} ended on top of something, {100 * (bottom - table_top):.1f} cm above the table")

    def _move(self, position: Point, orientation: Quat, what: str, tolerance: float) -> Generator[None, None, None]:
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
        expected, _ = absolute_pose(self.arm.tool_pose(), self._hold)
        actual, _ = self.world.object_pose(self.object_name)
        slip = math.dist(expected, actual)
        if slip > self.settings.drop_distance:
            raise _Failure(f"{self.object_name} dropped during {self.phase.value}: "
                           f"{100 * slip:.1f} cm from the gripper")
