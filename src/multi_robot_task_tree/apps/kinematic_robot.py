"""One robot as its own OS process: the controller over real ZeroMQ with kinematic behaviours.

``run_experiment`` starts one of these per robot of the scenario. Each binds its own endpoint, connects
to its teammates', runs the update loop until the task is done on the team (or ``--timeout``), and
writes what it did as JSON; its events go to its journal as they happen. Nothing here is ROS: the ROS robot node wraps the same controller.

    python -m multi_robot_task_tree.apps.kinematic_robot --task T.yaml --scenario S.yaml --robot pr2 \\
        --team pr2@127.0.0.1:5601,baxter@127.0.0.1:5602 --out pr2.json
"""

from __future__ import annotations

import argparse
import json
import logging
import signal
import sys
import time

from ..behaviours.base import carry_work, inverse_horizontal_distance
from ..behaviours.kinematic import KinematicExecutor
from ..behaviours.kinematic_world import KinematicWorld
from ..behaviours.motion import MotionModel
from ..errors import InputError, exit_on_input_error
from ..peers.curve import CurveConfig
from ..peers.faults import FaultConfig
from ..peers.team import curve_for, load_team
from ..peers.transport import Endpoint, PeerTransport, TransportError
from ..robot.clocks import ScaledClock
from ..robot.controller import Controller, ControllerParams
from ..robot.events import Event
from ..scenario import check_task_against_scenario, load_scenario
from ..tree.activation import ActivationParams
from ..tree.loader import load_task
from .journal import Journal

log = logging.getLogger("multi_robot_task_tree.robot")


def parse_team(text: str, path: str = "--team") -> list[Endpoint]:
    """``pr2@127.0.0.1:5601,baxter@127.0.0.1:5602`` -> endpoints."""
    team = [Endpoint.parse(item, path=path) for item in filter(None, (part.strip() for part in text.split(",")))]
    if not team:
        raise InputError(None, path, "no endpoints given")
    return team


def team_links(robot: str, team_file: str | None, team_text: str | None, key_file: str | None,
               plain: bool) -> tuple[list[Endpoint], CurveConfig | None]:
    """Every robot's endpoint and, unless ``plain``, this robot's CURVE settings.

    Authenticated links are the default: a team file from ``make_team_keys`` gives endpoints and public
    keys. Plain links need ``plain`` and an explicit endpoint list.
    """
    if plain:
        if team_file:
            return load_team(team_file).endpoints(), None
        if not team_text:
            raise InputError(None, "--team", "plain links need the team's endpoints (--team or --team-file)")
        return parse_team(team_text), None
    if not team_file:
        raise InputError(None, "--team-file", "authenticated links need a team file from make_team_keys "
                                              "(or pass --plain to run without authentication)")
    team = load_team(team_file)
    return team.endpoints(), curve_for(team, robot, key_file)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="multi_robot_task_tree.apps.kinematic_robot",
        description="Run one robot's task-tree controller with kinematic behaviours over ZeroMQ.")
    parser.add_argument("--task", required=True, help="task file (YAML)")
    parser.add_argument("--scenario", required=True, help="scenario file (YAML)")
    parser.add_argument("--robot", required=True, help="this robot's name, as in the scenario")
    parser.add_argument("--team-file", help="team file from make_team_keys: endpoints and public keys")
    parser.add_argument("--key", help="this robot's secret key file (default: <team dir>/<robot>.key_secret)")
    parser.add_argument("--plain", action="store_true",
                        help="plain ZeroMQ links without authentication (logged at start)")
    parser.add_argument("--team", help="with --plain: every robot's endpoint, this one's included: "
                                       "name@host:port,...")
    parser.add_argument("--out", help="write this robot's executions and statistics here (JSON)")
    parser.add_argument("--t0", type=float, default=None,
                        help="wall-clock start of the run (UNIX time); times are seconds after it")
    parser.add_argument("--real-time-factor", type=float, default=1.0,
                        help="simulated seconds per wall second for the kinematic clock (default 1)")
    parser.add_argument("--world", help="the run's shared kinematic world (run_experiment makes it); without it "
                                        "the robot has a world of its own, which its teammates do not see")
    parser.add_argument("--robot-speed", type=float, default=0.1,
                        help="without --world: gripper speed in m/s of simulated time of robots the motion "
                             "model has no calibration for (default 0.1, as in the paper)")
    parser.add_argument("--loop-hz", type=float, default=20.0,
                        help="update-loop rate, cycles per simulated second (default 20)")
    parser.add_argument("--timeout", type=float, default=120.0,
                        help="give up after this many wall seconds (default 120)")
    parser.add_argument("--traffic", choices=("changes", "paper"), default="changes",
                        help="peer traffic: state on change (default) or every node every cycle (paper)")
    parser.add_argument("--threshold", type=float, default=ActivationParams.threshold)
    parser.add_argument("--falloff", type=float, default=ActivationParams.falloff)
    parser.add_argument("--lease", type=float, default=ControllerParams.lease_s,
                        help="seconds of silence after which a teammate is presumed gone")
    parser.add_argument("--on-silence", choices=("takeover", "wait"), default="takeover",
                        help="a teammate silent for the lease: release its claims and carry on (takeover, "
                             "default) or keep waiting for it (wait: never a duplicate)")
    parser.add_argument("--journal",
                        help="append each event (claims, starts, dones, ...) as a JSON line as it happens, so "
                             "a killed robot's work is on record; read back when the robot restarts")
    parser.add_argument("--faults", help="fault injection on this robot's sends, as JSON "
                                         '(e.g. \'{"drop": 0.2, "delay_s": 0.05}\'; see peers/faults.py)')
    parser.add_argument("--log-level", default="WARNING")
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=args.log_level.upper(), stream=sys.stderr,
                        format=f"[{args.robot}] %(levelname)s %(message)s")
    try:
        tree = load_task(args.task)
        scenario = load_scenario(args.scenario)
        check_task_against_scenario(tree, scenario)
        scenario.robot(args.robot)  # an unknown robot is an InputError
        team, curve = team_links(args.robot, args.team_file, args.team, args.key, args.plain)
        me = next((e for e in team if e.robot == args.robot), None)
        if me is None:
            raise InputError(args.team_file, "robots", f"robot {args.robot!r} has no endpoint in the team")
        faults = None
        if args.faults:
            try:
                faults = FaultConfig.from_dict(json.loads(args.faults), path="--faults")
            except json.JSONDecodeError as err:
                raise InputError(None, "--faults", f"not JSON: {err}") from None
        params = ControllerParams(
            activation=ActivationParams(threshold=args.threshold, falloff=args.falloff),
            loop_hz=args.loop_hz, lease_s=args.lease, traffic=args.traffic, on_silence=args.on_silence)
    except InputError as err:
        exit_on_input_error(err, f"robot {args.robot}")
    except ValueError as err:
        exit_on_input_error(InputError(None, "arguments", str(err)), f"robot {args.robot}")

    t0 = args.t0 if args.t0 is not None else time.time()
    clock = ScaledClock(t0, args.real_time_factor)
    try:
        world = (KinematicWorld.open(args.world, clock.now) if args.world else
                 KinematicWorld.in_memory(scenario, clock.now, MotionModel.load(robot_speed=args.robot_speed)))
        executor = KinematicExecutor(args.robot, world)
    except InputError as err:
        exit_on_input_error(err, f"robot {args.robot}")
    except ValueError as err:
        exit_on_input_error(InputError(args.world, "robots", str(err)), f"robot {args.robot}")

    def potential(leaf, gripper) -> float:
        position = world.object_position(leaf.obj)
        return 0.0 if position is None else inverse_horizontal_distance(gripper, position)

    try:
        link = PeerTransport(me, [e for e in team if e.robot != args.robot], curve=curve, fault=faults)
    except TransportError as err:
        print(f"robot {args.robot}: error: {err}", file=sys.stderr)
        return 1
    controller = Controller(
        args.robot, tree, [e.robot for e in team], link, executor,
        potential=potential,
        place_of=lambda leaf: scenario.objects[leaf.obj].place,
        params=params,
        can_do=lambda leaf: scenario.can_do(args.robot, leaf.label, leaf.obj) and world.reaches(args.robot, leaf.obj),
        work=lambda leaf: carry_work(scenario.objects[leaf.obj].position, scenario.objects[leaf.obj].place),
        team_clock=clock)
    events: list[Event] = []
    journal = None
    if args.journal:
        try:
            remembered = Journal.done_labels(args.journal, args.robot)
            journal = Journal(args.journal)
        except InputError as err:
            exit_on_input_error(err, f"robot {args.robot}")
        if remembered:  # a restart: what this robot finished before stays done
            controller.remember_done(remembered)
            log.warning("%s: restarted; its journal says it finished %s", args.robot, ", ".join(sorted(remembered)))

    def on_event(event: Event) -> None:
        events.append(event)
        if journal is not None:
            journal.write(event)

    controller.on_event = on_event

    stop = {"signal": False}
    signal.signal(signal.SIGTERM, lambda *_: stop.update(signal=True))
    # Wait for the common start so every robot's clock reads 0 at the same moment.
    while time.time() < t0 and not stop["signal"]:
        controller.keep_alive(min(0.05, max(0.0, t0 - time.time())))
    deadline = time.monotonic() + args.timeout

    def should_stop() -> bool:
        return stop["signal"] or time.monotonic() > deadline or controller.finished

    controller.run(should_stop)
    controller.end("complete" if controller.complete else "stopped" if stop["signal"] else "timeout")
    result = {
        "robot": args.robot,
        "completed": controller.complete,
        "events": [e.to_dict() for e in events],
        "done": sorted(controller.tree.by_id[n].label for n in controller.claims.done),
        "stats": controller.stats,
        "cycles": controller.cycle,
        "transport": {key: ({str(k): v for k, v in value.items()} if isinstance(value, dict) else value)
                      for key, value in vars(link.stats).items()},
    }
    link.close()
    if journal is not None:
        journal.close()
    if args.out:
        with open(args.out, "w") as f:
            json.dump(result, f, indent=1)
    return 0 if controller.complete else 1


if __name__ == "__main__":
    sys.exit(main())
