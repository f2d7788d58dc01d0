"""One robot as its own OS process: the controller over real ZeroMQ with kinematic behaviours.

``run_experiment`` starts one of these per robot of the scenario (:mod:`.team`). Each binds its own
endpoint, connects to its teammates', waits for the run's common start ``--t0``, runs the update loop
until the task is done on the team (or ``--timeout``), and writes what it did as JSON; its events go to
its journal as they happen. Nothing here is ROS: the ROS robot node assembles the same robot
(:func:`~multi_robot_task_tree.apps.assembly.build_robot`) with other parts.

Exit status: 0 the task completed; 1 it did not (timeout, stopped, a transport that cannot run);
2 bad input; 3 (:data:`EXIT_ENDPOINT_TAKEN`) its endpoint's port is held by another process, said in
one line ``robot R: error: robot R cannot listen on tcp://HOST:PORT: Address already in use (...)``:
the team launcher then starts it again on a newly drawn port (apps/team.py).

    python -m multi_robot_task_tree.apps.kinematic_robot --task T.yaml --scenario S.yaml --robot pr2 \\
        --team-file keys/team.yaml --out pr2.json
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import signal
import sys
import time

from ..analysis.executions import executions_from_events
from ..behaviours.kinematic import KinematicExecutor
from ..behaviours.kinematic_world import KinematicWorld
from ..behaviours.motion import MotionModel, PickAndPlaceSteps
from ..errors import InputError, exit_on_input_error
from ..peers.transport import EndpointTaken, TransportError
from ..robot.clocks import ScaledClock
from .assembly import Layout, Robot, build_robot, load_files
from .params import PROCESS, RobotConfig

PROG = "multi_robot_task_tree.apps.kinematic_robot"
FORM_TEAM_S = 30.0  # wall seconds to wait for every teammate's digest before beginning without it
EXIT_ENDPOINT_TAKEN = 3
"""The exit status of a robot whose port another process holds: nothing else about it is wrong."""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog=PROG, description="Run one robot's task-tree controller with kinematic behaviours over ZeroMQ.",
        epilog=f"exit status: 0 the task completed; 1 it did not; 2 bad input; {EXIT_ENDPOINT_TAKEN} another "
               "process holds this robot's port (the team launcher starts it again on another)")
    RobotConfig.add_arguments(parser, PROCESS)
    return parser


def loop_periods(ticks: list[float]) -> dict[str, float] | None:
    """Median, 99th percentile and largest wall-clock period between cycles, in milliseconds."""
    periods = sorted(1000 * (b - a) for a, b in zip(ticks, ticks[1:], strict=False))
    if not periods:
        return None
    return {"median": round(periods[len(periods) // 2], 2),
            "p99": round(periods[min(len(periods) - 1, int(0.99 * len(periods)))], 2),
            "max": round(periods[-1], 2)}


def report(robot: Robot, link_stats, ticks: list[float] | None = None) -> dict:
    """What the process writes to ``--out``: its events, its executions on the run's clock, statistics."""
    controller = robot.controller
    return {
        "robot": robot.name,
        "completed": controller.complete,
        "events": [e.to_dict() for e in robot.events],
        "executions": [e.to_dict() for e in executions_from_events(robot.events, run_start=0.0)],
        "done": sorted(controller.tree.by_id[n].label for n in controller.claims.done),
        # With how often the allocation rule planned, and fell back to the paper's rule after a stall.
        "stats": {**controller.stats, "plans": controller.allocator.plans,
                  "fallbacks": controller.allocator.fallbacks},
        "cycles": controller.cycle,
        "loop_period_ms": loop_periods(ticks or []),  # wall time: what the fault campaign's flood case holds
        "transport": {key: ({str(k): v for k, v in value.items()} if isinstance(value, dict) else value)
                      for key, value in vars(link_stats).items()},
    }


def assemble(config: RobotConfig) -> tuple[Robot, ScaledClock]:
    """The robot with kinematic parts, on the run's clock; its link is bound (TransportError if not)."""
    tree, scenario = load_files(config)
    clock = ScaledClock(config.t0 or time.time(), config.real_time_factor)
    # The run's shared world (run_experiment makes it), or, without one, a world of this robot alone.
    world = (KinematicWorld.open(config.world, clock.now) if config.world else
             KinematicWorld.in_memory(scenario, clock.now, MotionModel.load(robot_speed=config.robot_speed)))
    executor = KinematicExecutor(config.robot, world)
    # What every robot reaches and how long its steps take come from the world, for this robot's own
    # choices and for the look-ahead's plan of the team.
    layout = Layout.from_scenario(scenario, config.robot)
    able = layout.team_can_do
    layout = dataclasses.replace(layout, team_can_do=lambda r, leaf: able(r, leaf) and world.reaches(r, leaf.obj))
    robot = build_robot(config, tree=tree, layout=layout, executor=executor, world=world, team_clock=clock,
                        checks=world if config.world else None,
                        can_do=lambda leaf: world.reaches(config.robot, leaf.obj),
                        steps=PickAndPlaceSteps.for_scenario(world.model, scenario))
    return robot, clock


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    name = getattr(args, "robot", "?")
    try:
        config = RobotConfig.from_args(args, PROCESS)
        logging.basicConfig(level=config.log_level, stream=sys.stderr, format=f"[{name}] %(levelname)s %(message)s")
        robot, clock = assemble(config)
    except InputError as err:
        exit_on_input_error(err, f"robot {name}")
    except EndpointTaken as err:
        print(f"robot {name}: error: {err} (another process holds the port)", file=sys.stderr)
        return EXIT_ENDPOINT_TAKEN
    except TransportError as err:
        print(f"robot {name}: error: {err}", file=sys.stderr)
        return 1

    stop = {"signal": False}
    signal.signal(signal.SIGTERM, lambda *_: stop.update(signal=True))
    # Form the team first (every teammate heard and synced, as the robot node does), then begin at the
    # run's common start: a process that came up late on a busy machine does not leave its teammates
    # claiming alone (and the first claims go to the nearest robot, as in pybullet mode).
    robot.controller.form_team(FORM_TEAM_S)
    robot.wait_for_start(clock.t0, lambda: stop["signal"])  # every robot's clock reads 0 at the same moment
    deadline = time.monotonic() + config.timeout

    def should_stop() -> bool:
        return stop["signal"] or time.monotonic() > deadline or robot.controller.finished

    ticks: list[float] = []  # wall time of every cycle
    if not stop["signal"]:  # stopped before the start: it never joined the run
        robot.run(should_stop, after_step=lambda: ticks.append(time.monotonic()))
    complete = robot.controller.complete
    robot.close("complete" if complete else "stopped" if stop["signal"] else "timeout")
    if config.out:
        with open(config.out, "w") as f:
            json.dump(report(robot, robot.link.stats, ticks), f, indent=1)
    return 0 if complete else 1


if __name__ == "__main__":
    sys.exit(main())
