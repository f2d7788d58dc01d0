"""One function assembles a robot: tree, link, executor, controller, journal.

The kinematic robot process, the ROS robot node and the benchmarks all call :func:`build_robot` with a
:class:`~multi_robot_task_tree.apps.params.RobotConfig` and the parts their environment provides: the
team clock, the behaviour executor, and the world the robot reads object positions from. What differs
between them is only those parts; how potentials, places, abilities, the journal and the links are
wired is written once, here.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Protocol

from ..behaviours.base import BehaviourExecutor, Point, carry_work, inverse_horizontal_distance
from ..behaviours.registry import LeafChecks
from ..behaviours.world import World
from ..errors import InputError
from ..peers.curve import CurveConfig
from ..peers.team import TeamFileWatch, curve_for, load_team
from ..peers.transport import Endpoint, PeerTransport
from ..robot import allocation
from ..robot.clocks import TeamClock
from ..robot.controller import Controller, Link
from ..robot.events import Event
from ..scenario import Scenario, check_task_against_scenario, load_scenario
from ..tree.loader import load_task
from ..tree.nodes import Behaviour, TaskTree
from .journal import Journal
from .params import RobotConfig

log = logging.getLogger("multi_robot_task_tree.robot")

FORM_TEAM_S = 10.0
"""Wall seconds past the run's start a robot waits for every teammate to answer before it starts."""


class ObjectLocator(Protocol):
    """Where an object is now, as far as this robot can tell (None: not known)."""

    def object_position(self, name: str) -> Point | None: ...


@dataclass(frozen=True)
class Layout:
    """Where the task's objects start and must go, and what this robot may do.

    ``starts`` and ``team_can_do``: every robot's gripper start and abilities (every robot reads the same
    scenario), which the look-ahead allocation plans the team's work with.
    """

    objects: Mapping[str, Point]  # start positions
    places: Mapping[str, Point]
    gripper_start: Point
    can_do: Callable[[Behaviour], bool] = lambda leaf: True
    starts: Mapping[str, Point] = field(default_factory=dict)
    team_can_do: Callable[[str, Behaviour], bool] = lambda robot, leaf: True

    @classmethod
    def from_scenario(cls, scenario: Scenario, robot: str) -> Layout:
        spec = scenario.robot(robot)
        return cls({name: obj.position for name, obj in scenario.objects.items()},
                   {name: obj.place for name, obj in scenario.objects.items()}, spec.gripper_start,
                   lambda leaf: scenario.can_do(robot, leaf.label, leaf.obj),
                   {r.name: r.gripper_start for r in scenario.robots},
                   lambda name, leaf: scenario.can_do(name, leaf.label, leaf.obj))


def load_files(config: RobotConfig) -> tuple[TaskTree, Scenario]:
    """The task and the scenario, checked against each other and for this robot (InputError if not)."""
    tree = load_task(config.task)
    scenario = load_scenario(config.scenario)
    check_task_against_scenario(tree, scenario)
    scenario.robot(config.robot)
    return tree, scenario


def parse_endpoints(text: str, path: str = "--team") -> list[Endpoint]:
    """``pr2@127.0.0.1:5601,baxter@127.0.0.1:5602`` -> endpoints."""
    team = [Endpoint.parse(item, path=path) for item in filter(None, (part.strip() for part in text.split(",")))]
    if not team:
        raise InputError(None, path, "no endpoints given")
    return team


def team_links(config: RobotConfig) -> tuple[list[Endpoint], CurveConfig | None]:
    """Every robot's endpoint and, unless plain, this robot's CURVE settings."""
    if config.plain:
        if config.team_file:
            return load_team(config.team_file).endpoints(), None
        return parse_endpoints(config.team), None
    team = load_team(config.team_file)
    return team.endpoints(), curve_for(team, config.robot, config.key or None)


def open_link(config: RobotConfig) -> tuple[PeerTransport, list[str]]:
    """This robot's transport to its teammates, and the team's names (this robot's included).

    With a team file, the transport follows it: a teammate moved to another endpoint there is redialled.
    """
    team, curve = team_links(config)
    me = next((e for e in team if e.robot == config.robot), None)
    if me is None:
        raise InputError(config.team_file or None, "robots", f"robot {config.robot!r} has no endpoint in the team")
    peers = [e for e in team if e.robot != config.robot]
    watch = TeamFileWatch(config.team_file, config.robot, peers) if config.team_file else None
    link = PeerTransport(me, peers, curve=curve, fault=config.fault_config(),
                         moved=watch.moved if watch is not None else None)
    return link, [e.robot for e in team]


@dataclass
class Robot:
    """An assembled robot: what :func:`build_robot` wired together, and its lifetime."""

    config: RobotConfig
    tree: TaskTree
    link: Link
    executor: BehaviourExecutor
    controller: Controller
    journal: Journal | None
    events: list[Event] = field(default_factory=list)  # everything it emitted, in order
    _sinks: list[Callable[[Event], None]] = field(default_factory=list)

    @property
    def name(self) -> str:
        return self.controller.robot

    def on_event(self, sink: Callable[[Event], None]) -> None:
        """Also send every event to ``sink`` (the ROS events topic, a meter)."""
        self._sinks.append(sink)

    def _emit(self, event: Event) -> None:
        self.events.append(event)
        if self.journal is not None:
            self.journal.write(event)  # before anything else: the journal is what survives a kill
        for sink in self._sinks:
            sink(event)

    def wait_for_start(self, t0: float, should_stop: Callable[[], bool] = lambda: False) -> None:
        """Form the team (hellos and digests), then wait for the UNIX time ``t0``: answer, take nothing.

        A robot begins once every teammate's digest is in, so from its first cycle it knows what is
        done and may claim; on a loaded machine a process may come up after ``t0``, and the team then
        begins when it has. A teammate that is not heard within ``FORM_TEAM_S`` past ``t0`` is not
        waited for (it is presumed gone after the lease).
        """
        deadline = max(time.time(), t0) + FORM_TEAM_S
        while not self.controller.form_team(timeout_s=0.1):
            if should_stop():
                return
            if time.time() > deadline:
                log.warning("%s: not every teammate answered; starting anyway", self.name)
                break
        while (left := t0 - time.time()) > 0 and not should_stop():
            self.controller.keep_alive(min(0.05, left))

    def run(self, should_stop: Callable[[], bool], after_step: Callable[[], None] | None = None, *,
            every_period: bool = False) -> None:
        """The update loop (from BEGIN) until ``should_stop()`` (see ``Controller.run``)."""
        self.controller.run(should_stop, after_step, every_period=every_period)

    def close(self, reason: str) -> None:
        """END (INTERRUPTED first if a behaviour is under way), stop the behaviour, close link and journal.

        The link and the journal are closed whatever happens before (a sink that fails at shutdown): an
        open link keeps ZeroMQ's threads, and so the process, alive.
        """
        try:
            self.controller.end(reason)
            cancel = getattr(self.executor, "cancel", None)
            if cancel is not None:
                cancel()
        finally:
            close = getattr(self.link, "close", None)
            if close is not None:
                close()
            if self.journal is not None:
                self.journal.close()


def build_robot(config: RobotConfig, *, tree: TaskTree, layout: Layout, executor: BehaviourExecutor,
                world: ObjectLocator, team_clock: TeamClock, wall_clock: Callable[[], float] = time.monotonic,
                can_do: Callable[[Behaviour], bool] | None = None, link: Link | None = None,
                teammates: list[str] | None = None, steps: allocation.StepModel | None = None,
                checks: World | None = None) -> Robot:
    """Wire one robot: potentials from ``world``, places and work from ``layout``, links from ``config``.

    ``checks``: the world the whole team shares (the run's kinematic world, the sim, what vision sees),
    asked before a step starts and before a teammate's 'done' is believed; None where the robot's world
    is its own (a benchmark process's, a kinematic robot without the run's world): then the messages
    alone decide.

    ``link`` and ``teammates`` replace the transport the config describes (tests pass a fake link).
    ``can_do`` narrows what the layout allows (e.g. what the arm reaches). With ``config.journal``, the
    steps the journal says this robot finished stay done (a restart), and every event is appended.
    ``steps``: how long the robot's steps take, for the look-ahead allocation (default: the kinematic
    PickAndPlace's at ``config.robot_speed``).
    """
    if link is None:
        link, teammates = open_link(config)
    elif teammates is None:
        raise ValueError("a link given without the team's names")

    def potential(leaf: Behaviour, gripper: Point) -> float:
        position = world.object_position(leaf.obj)
        return 0.0 if position is None else inverse_horizontal_distance(gripper, position)

    allowed = layout.can_do if can_do is None else (lambda leaf: layout.can_do(leaf) and can_do(leaf))
    controller = Controller(
        config.robot, tree, teammates, link, executor, potential,
        place_of=lambda leaf: layout.places[leaf.obj], params=config.controller_params(), can_do=allowed,
        work=lambda leaf: carry_work(layout.objects[leaf.obj], layout.places[leaf.obj]),
        team_clock=team_clock, wall_clock=wall_clock, world=None if checks is None else LeafChecks(checks),
        allocator=make_allocator(config, tree, layout, teammates, steps))
    journal = None
    if config.journal:
        remembered = Journal.done_labels(config.journal, config.robot)
        if remembered:  # a restart: what this robot finished before stays done
            controller.remember_done(remembered)
            log.warning("%s: restarted; its journal says it finished %s", config.robot, ", ".join(sorted(remembered)))
        journal = Journal(config.journal)
    robot = Robot(config, tree, link, executor, controller, journal)
    controller.on_event = robot._emit
    return robot


def make_allocator(config: RobotConfig, tree: TaskTree, layout: Layout, teammates: list[str],
                   steps: allocation.StepModel | None = None) -> allocation.Allocator:
    """The allocation rule ``config.allocation`` names; the look-ahead plans with every teammate's start."""
    if config.allocation == "paper":
        return allocation.NearestFirst()
    missing = [name for name in teammates if name not in layout.starts and name != config.robot]
    if missing:
        raise InputError(config.scenario or None, "robots", f"the look-ahead allocation needs every robot's "
                         f"gripper start; the layout has none for {', '.join(missing)}")
    starts = {**layout.starts, config.robot: layout.gripper_start}
    model = steps or allocation.KinematicSteps(layout.objects, layout.places, config.robot_speed)
    return allocation.LookAhead(config.robot, tree, model, starts, layout.team_can_do)


def run_in_threads(robots: list[Robot], should_stop: Callable[[], bool],
                   after_step: Callable[[Robot], None] | None = None) -> None:
    """Several robots in one process (a benchmark's large team): each runs its own loop in its own thread.

    A transport belongs to one thread, so each robot's loop must: its own, as in its own process.
    """
    if len(robots) == 1:
        robots[0].run(should_stop, None if after_step is None else (lambda: after_step(robots[0])))
        return
    errors: list[BaseException] = []

    def loop(robot: Robot) -> None:
        try:
            robot.run(should_stop, None if after_step is None else (lambda: after_step(robot)))
        except BaseException as err:  # noqa: BLE001 - re-raised in the caller's thread below
            errors.append(err)

    threads = [threading.Thread(target=loop, args=(robot,), name=robot.name) for robot in robots]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    if errors:
        raise errors[0]
