"""The kinematic behaviour executor: a robot's leaves as motions in the shared kinematic world.

Used by ``run_experiment`` without a simulator. Each leaf starts its registered behaviour's motion in
the :class:`~multi_robot_task_tree.behaviours.kinematic_world.KinematicWorld` the whole team shares
(for PickAndPlace: the pybullet motion's phases with pybullet's durations, ending at the robot's
home; see :mod:`~multi_robot_task_tree.behaviours.motion`), so teammates see the object move and
where it ends. The world's clock (the run's simulated time) times everything, so a run can go faster
than real time.
"""

from __future__ import annotations

from ..geometry import Point
from ..tree.nodes import Behaviour
from .base import BehaviourResult
from .kinematic_world import KinematicWorld
from .motion import MotionPlan
from .registry import behaviour_for


class KinematicExecutor:
    """The :class:`~multi_robot_task_tree.behaviours.base.BehaviourExecutor` of ``robot`` in ``world``."""

    def __init__(self, robot: str, world: KinematicWorld):
        if robot not in world.robot_names:
            raise ValueError(f"robot {robot!r} is not in the kinematic world ({', '.join(world.robot_names)})")
        self.robot = robot
        self.world = world
        self._running = False

    def start(self, leaf: Behaviour, place: Point) -> str | None:
        if self._running:
            raise RuntimeError(f"{self.robot}: a behaviour is already running")
        started = behaviour_for(leaf).kinematic_start(self.world, self.robot, leaf.obj, place)
        if isinstance(started, str):
            return started  # refused inside the world's one transaction: the arm never moved
        self._running = True
        return None

    def poll(self) -> BehaviourResult | None:
        if not self._running:
            return None
        plan = self.world.motion(self.robot)
        if plan is None or self.world.now() < plan.end:
            return None
        self._running = False
        return BehaviourResult(plan.succeeds, plan.outcome)

    def cancel(self, reason: str = "cancelled") -> None:
        """Stop the running motion where the arm is (a held object drops); poll() then reports the failure."""
        if self._running:
            self.world.cancel_motion(self.robot, reason)

    @property
    def motion(self) -> MotionPlan | None:
        return self.world.motion(self.robot) if self._running else None

    @property
    def phase(self) -> str | None:
        """The phase under way (approach, grasp, lift, carry, place, retreat), None when idle."""
        plan = self.motion
        return plan.phase_at(self.world.now()) if plan is not None else None

    def ends_at(self) -> float | None:
        """When the running behaviour ends (the world's clock), so the loop can sleep until then."""
        if not self._running:
            return None
        plan = self.world.motion(self.robot)
        return plan.end if plan is not None else None

    def position_at_end(self) -> Point | None:
        """Where the gripper will be when the running behaviour ends (where a next step is judged from)."""
        plan = self.motion
        return plan.gripper_at(plan.end) if plan is not None else None

    def gripper_position(self) -> Point:
        return self.world.gripper_position(self.robot)

    def object_position(self, name: str) -> Point | None:
        """Where the world has the object now (the potential's other end)."""
        return self.world.object_position(name)
