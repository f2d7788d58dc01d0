"""``run_experiment``: a team of robot processes on one task, then the execution table and JSON.

Kinematic mode (the default) is the team launcher's (:mod:`multi_robot_task_tree.apps.team`): one
:mod:`multi_robot_task_tree.apps.kinematic_robot` process per robot of the scenario, each with its own
ZeroMQ endpoint on ``--host`` (loopback by default); what they did, from their journals of events, is
merged into one timeline and checked (THEN order, no step twice, one OR child, no robot doing two things
at once, the task complete). The result goes to stdout as a table and to ``--json``.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from contextlib import contextmanager
from pathlib import Path

from .analysis.timeline import execution_table, executions_from_dicts
from .apps.team import STARTUP_S, kinematic_run, stop_process
from .defaults import RUN
from .errors import InputError, exit_on_input_error
from .peers.transport import free_ports
from .robot.allocation import MODES as ALLOCATION_MODES
from .scenario import check_starts_apart, check_task_against_scenario, load_scenario
from .tree.loader import load_task

__all__ = ["STARTUP_S", "build_parser", "main", "run_kinematic", "run_pybullet", "stop_process"]

TEAM_LAUNCH = "team.launch"  # the scenario's team, one robot.launch per robot (launch/)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="run_experiment",
        description="Run a team of robots on a task: one process per robot, peers over ZeroMQ. "
                    "Prints who did what, when, and writes the run as JSON.",
        epilog="exit status: 0 the task completed without violations; 1 it did not; 2 bad input; "
               "128+N stopped by signal N (SIGINT, SIGTERM), with every robot process it started ended "
               "and the keys it made removed.")
    parser.add_argument("--task", required=True, help="task file, e.g. config/tasks/then.yaml")
    parser.add_argument("--scenario", required=True, help="scenario file, e.g. config/scenarios/simple_1.yaml")
    parser.add_argument("--json", help="write the run here (executions, makespan, completed, violations)")
    parser.add_argument("--sim", choices=("kinematic", "pybullet"), default="kinematic",
                        help="kinematic: straight-line gripper motion, no simulator (default); pybullet: "
                             "roslaunch of the scenario's team (sim node, a robot node per robot) on a free "
                             "master port")
    parser.add_argument("--gui", action="store_true", help="pybullet: open the simulator's window")
    parser.add_argument("--vision", action="store_true",
                        help="pybullet: the first robot with a head camera (the PR2) finds objects with it "
                             "(the vision service)")
    parser.add_argument("--no-record", dest="record", action="store_false",
                        help="pybullet: do not record the run to a bag")
    parser.add_argument("--bag", help="pybullet: the bag to record (default: the --json file's name with .bag, "
                                      "else runs/<time>_<task>_<scenario>.bag)")
    parser.add_argument("--timeout", type=float, default=RUN.timeout_s,
                        help=f"wall seconds after which the run is stopped (default {RUN.timeout_s:g})")
    parser.add_argument("--real-time-factor", type=float, default=RUN.real_time_factor,
                        help="simulated seconds per wall second: the kinematic clock's, or the pybullet "
                             f"sim's (0 with pybullet: as fast as it goes) (default {RUN.real_time_factor:g})")
    parser.add_argument("--loop-hz", type=float, default=RUN.loop_hz,
                        help=f"the robots' update loop, cycles per simulated second (default {RUN.loop_hz:g})")
    parser.add_argument("--robot-speed", type=float, default=RUN.robot_speed,
                        help=f"kinematic: gripper speed in m/s of simulated time (default {RUN.robot_speed:g}, "
                             "the paper's simulated robots)")
    parser.add_argument("--allocation", choices=ALLOCATION_MODES, default=RUN.allocation,
                        help="which free step a robot claims: lookahead (every robot plans the team's remaining "
                             "work and claims its own part) or paper (the published nearest-first rule) "
                             f"(default {RUN.allocation})")
    parser.add_argument("--traffic", choices=("changes", "paper"), default=RUN.traffic,
                        help="peer traffic: state on change (changes) or every node every cycle (paper) "
                             f"(default {RUN.traffic})")
    parser.add_argument("--host", default=RUN.host, help=f"address the robots bind and reach (default {RUN.host})")
    parser.add_argument("--plain", action="store_true",
                        help="plain ZeroMQ links; by default every link is CURVE-authenticated with keys "
                             "made for the run")
    parser.add_argument("--log-level", default=RUN.log_level, help=f"robots' log level (default {RUN.log_level})")
    parser.add_argument("--quiet", action="store_true", help="print nothing but errors")
    return parser


def check_run_values(*, sim: str = "kinematic", real_time_factor: float = RUN.real_time_factor,
                     loop_hz: float = RUN.loop_hz, robot_speed: float = RUN.robot_speed,
                     timeout: float = RUN.timeout_s) -> None:
    """InputError for a value no run can use, named as the command line spells it."""
    if sim == "pybullet":
        if not real_time_factor >= 0:  # also NaN
            raise InputError(None, "--real-time-factor", f"must be >= 0 (0: as fast as it goes), got {real_time_factor:g}")
    elif not real_time_factor > 0:
        raise InputError(None, "--real-time-factor", f"must be > 0, got {real_time_factor:g}")
    for flag, value in (("--loop-hz", loop_hz), ("--robot-speed", robot_speed), ("--timeout", timeout)):
        if not value > 0:
            raise InputError(None, flag, f"must be > 0, got {value:g}")


class Interrupted(Exception):
    """SIGINT or SIGTERM arrived: unwind, so every ``with`` and ``finally`` cleans up on the way out."""

    def __init__(self, signum: int):
        self.signum = signum
        super().__init__(signal.Signals(signum).name)


@contextmanager
def interruptible():
    """Within: SIGINT and SIGTERM raise :class:`Interrupted` (once; further ones are ignored while the
    clean-up runs, so it is not cut short)."""
    signals = (signal.SIGINT, signal.SIGTERM)

    def on_signal(signum, _frame):
        for s in signals:
            signal.signal(s, signal.SIG_IGN)
        raise Interrupted(signum)

    previous = {s: signal.signal(s, on_signal) for s in signals}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)


def run_kinematic(task: str, scenario_file: str, *, timeout: float = RUN.timeout_s,
                  real_time_factor: float = RUN.real_time_factor, robot_speed: float = RUN.robot_speed,
                  loop_hz: float = RUN.loop_hz, traffic: str = RUN.traffic, host: str = RUN.host,
                  log_level: str = RUN.log_level, extra_args: dict | None = None,
                  faults: dict | None = None, kill: dict[str, float] | None = None,
                  kill_at_start: dict[str, int] | None = None,
                  restart: dict[str, float] | None = None, plain: bool = False,
                  allocation: str = RUN.allocation, kill_after_done: dict[str, int] | None = None,
                  companions: Callable | None = None) -> dict:
    """Run the team once and return the run's JSON document (see README): the team launcher's kinematic
    run (:func:`~multi_robot_task_tree.apps.team.kinematic_run`).

    ``faults``: fault injection for every robot's sends (peers/faults.py fields). ``kill``: robot ->
    run time (simulated seconds) at which its process gets SIGKILL; ``kill_at_start``: robot -> n,
    SIGKILL as soon as its journal shows it started its n-th step (an event, not a time: the same
    moment of the run however loaded the machine); ``kill_after_done``: robot -> n, SIGKILL within
    about a millisecond of its journal showing its n-th finished step; ``restart``: robot -> seconds
    after its kill at which a new process takes its place (same endpoint, new incarnation).
    ``companions``: processes started beside the robots (see ``kinematic_run``). Links are
    CURVE-authenticated with keys made for this run, unless ``plain``. The robot processes never
    outlive the call, and the keys are removed, also when it is interrupted.
    """
    check_run_values(real_time_factor=real_time_factor, loop_hz=loop_hz, robot_speed=robot_speed,
                     timeout=timeout)
    return kinematic_run(task, scenario_file, timeout=timeout, real_time_factor=real_time_factor,
                         robot_speed=robot_speed, loop_hz=loop_hz, traffic=traffic, host=host, log_level=log_level,
                         extra_args=extra_args, faults=faults, kill=kill, kill_at_start=kill_at_start,
                         restart=restart, plain=plain, allocation=allocation, kill_after_done=kill_after_done,
                         companions=companions)


def default_bag(task_name: str, scenario_name: str) -> str:
    """Where a recorded run's bag goes when neither --bag nor --json names it."""
    return f"runs/{time.strftime('%Y%m%d_%H%M%S')}_{task_name}_{scenario_name}.bag"


def run_pybullet(task: str, scenario_file: str, *, timeout: float = RUN.pybullet_timeout_s,
                 real_time_factor: float = RUN.real_time_factor, loop_hz: float = RUN.loop_hz,
                 host: str = RUN.host, plain: bool = False, gui: bool = False, record: bool = False,
                 bag: str | None = None, quiet: bool = True, vision: bool = False,
                 allocation: str = RUN.allocation, companions: Callable | None = None) -> dict:
    """Run the team launch (``launch/team.launch``) once on a master of its own (a free port), for the
    scenario's whole team, and return the run's JSON.

    The launch makes the run's keys itself (and removes them). The master, the sim and the robot nodes
    all end with the run, also when it is interrupted. roslaunch's output goes to the terminal unless
    ``quiet``; then it goes to a log whose error lines the returned document carries as
    ``launch_errors`` when the task did not complete. ``allocation``: the robots' rule (``paper`` for the
    published one). ``companions(env)`` starts processes beside the launch (``env`` names its master: the
    fault campaign's stray action goals); their standard output, one JSON line each, comes back as
    ``companions`` in the result, and they are killed when the run ends.
    """
    check_run_values(sim="pybullet", real_time_factor=real_time_factor, loop_hz=loop_hz, timeout=timeout)
    tree, scenario = load_pybullet_run(task, scenario_file)
    master_port, *ports = free_ports(1 + len(scenario.robots))
    if record:
        bag = os.path.abspath(bag or default_bag(tree.name, scenario.name))
        Path(bag).parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="mrtt_pybullet_") as tmp:
        out, log = Path(tmp, "run.json"), Path(tmp, "roslaunch.log")
        launch_args = [
            f"task:={os.path.abspath(task)}", f"scenario:={os.path.abspath(scenario_file)}",
            f"real_time_factor:={real_time_factor:g}", f"loop_hz:={loop_hz:g}", f"json:={out}",
            f"timeout:={timeout:g}", f"gui:={str(gui).lower()}", f"record:={str(record).lower()}",
            f"vision:={str(vision).lower()}", f"host:={host}", f"ports:={','.join(map(str, ports))}",
            f"plain:={str(plain).lower()}", f"allocation:={allocation}", *([f"bag:={bag}"] if record else [])]
        said = roslaunch_run(master_port, launch_args, log if quiet else None, timeout + 60.0, companions)
        errors = launch_errors(log) if quiet else []
        if not out.exists():
            raise RuntimeError("the pybullet run left no result" + "".join(f"\n  {line}" for line in errors))
        run = json.loads(out.read_text())
    if companions:
        run["companions"] = said
    if errors and not run["completed"]:
        run["launch_errors"] = errors
    if record:
        run["bag"] = _wait_for_bag(bag)
    return run


def load_pybullet_run(task: str, scenario_file: str):
    """The task and scenario, checked as the sim checks them, before anything starts (InputError)."""
    tree = load_task(task)
    scenario = load_scenario(scenario_file)
    check_task_against_scenario(tree, scenario)
    check_starts_apart(scenario)
    from .sim.reach import check_scenario_reach  # pybullet is needed here only

    check_scenario_reach(scenario)  # also: every robot has a stand-in in the sim
    return tree, scenario


def roslaunch_run(master_port: int, launch_args: list[str], log: Path | None, wait_s: float,
                  companions: Callable | None) -> list[dict]:
    """``roslaunch`` of the team launch on its own master until it ends (at most ``wait_s``), then
    stopped with its companions; their JSON lines. Output to ``log`` (None: the terminal)."""
    env = dict(os.environ, ROS_MASTER_URI=f"http://127.0.0.1:{master_port}")
    cmd = ["roslaunch", "--no-summary", "--skip-log-check", "-p", str(master_port), "multi_robot_task_tree",
           TEAM_LAUNCH, *launch_args]
    with open(log or os.devnull, "w") as output:
        # Its own process group, stopped by us: roslaunch shuts its nodes down on SIGINT.
        launch = subprocess.Popen(cmd, env=env, stdout=output if log else None,
                                  stderr=subprocess.STDOUT if log else None, start_new_session=True)
        extra = companions(env) if companions else []
        try:
            launch.wait(timeout=wait_s)
        except subprocess.TimeoutExpired:
            pass
        finally:
            stop_process(launch, signal.SIGINT, grace_s=40.0)
            said = []
            for proc in extra:
                if proc.poll() is None:
                    proc.kill()
                text = proc.communicate()[0] if proc.stdout else ""
                said += [json.loads(line) for line in (text or "").splitlines() if line.startswith("{")]
    return said


def launch_errors(log: Path) -> list[str]:
    """The lines of roslaunch's output that say what went wrong."""
    return [line for line in log.read_text(errors="replace").splitlines()
            if any(mark in line for mark in ("error:", "REQUIRED process", "Traceback", "RLException"))]


def _wait_for_bag(path: str, timeout_s: float = 10.0) -> str:
    """rosbag record renames X.bag.active to X.bag as it closes; give it the time to do so."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and not os.path.exists(path):
        time.sleep(0.1)
    return path if os.path.exists(path) else path + ".active"


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        with interruptible():
            check_run_values(sim=args.sim, real_time_factor=args.real_time_factor, loop_hz=args.loop_hz,
                             robot_speed=args.robot_speed, timeout=args.timeout)
            if args.sim == "pybullet":
                # One run, one name: the bag beside the JSON, with the same stem.
                bag = args.bag or (str(Path(args.json).with_suffix(".bag")) if args.json else None)
                run = run_pybullet(args.task, args.scenario, timeout=args.timeout,
                                   real_time_factor=args.real_time_factor, loop_hz=args.loop_hz, host=args.host,
                                   plain=args.plain, gui=args.gui, record=args.record, bag=bag,
                                   quiet=args.quiet, vision=args.vision, allocation=args.allocation)
            else:
                run = run_kinematic(args.task, args.scenario, timeout=args.timeout,
                                    real_time_factor=args.real_time_factor, robot_speed=args.robot_speed,
                                    loop_hz=args.loop_hz, traffic=args.traffic, host=args.host,
                                    log_level=args.log_level, plain=args.plain, allocation=args.allocation)
    except InputError as err:
        exit_on_input_error(err, "run_experiment")
    except Interrupted as stop:
        print(f"run_experiment: stopped by {stop}: every robot process it started has ended and the keys made "
              "for the run are removed", file=sys.stderr)
        return 128 + stop.signum
    for line in run.pop("launch_errors", []):
        print(f"run_experiment: {line}", file=sys.stderr)
    if not args.quiet:
        # The pybullet run's monitor printed the table already, amid roslaunch's output.
        if args.sim != "pybullet":
            print(execution_table(executions_from_dicts(run["executions"]),
                                  title=f"{run['task']} on {run['scenario']} ({', '.join(run['robots'])})"))
        print(f"makespan {run['makespan']:.2f} s, completed: {run['completed']}")
        for violation in run["violations"]:
            print(f"VIOLATION: {violation}")
    if args.json:
        Path(args.json).write_text(json.dumps(run, indent=1) + "\n")
        if not args.quiet:
            print(f"wrote {args.json}")
    if run.get("bag") and not args.quiet:
        print(f"recorded {run['bag']}")
    return 0 if run["completed"] and not run["violations"] else 1


if __name__ == "__main__":
    sys.exit(main())
