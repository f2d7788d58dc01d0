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
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from .analysis.timeline import execution_table, executions_from_dicts
from .apps.team import STARTUP_S, kinematic_run
from .errors import InputError, exit_on_input_error
from .peers.team import TEAM_FILE, write_team
from .peers.transport import Endpoint, free_ports
from .scenario import check_task_against_scenario, load_scenario
from .tree.loader import load_task

__all__ = ["STARTUP_S", "build_parser", "main", "run_kinematic", "run_pybullet"]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="run_experiment",
        description="Run a team of robots on a task: one process per robot, peers over ZeroMQ. "
                    "Prints who did what, when, and writes the run as JSON.")
    parser.add_argument("--task", required=True, help="task file, e.g. config/tasks/then.yaml")
    parser.add_argument("--scenario", required=True, help="scenario file, e.g. config/scenarios/simple_1.yaml")
    parser.add_argument("--json", help="write the run here (executions, makespan, completed, violations)")
    parser.add_argument("--sim", choices=("kinematic", "pybullet"), default="kinematic",
                        help="kinematic: straight-line gripper motion, no simulator (default); pybullet: "
                             "roslaunch of the two-robot demo (sim node, robot nodes) on a free master port")
    parser.add_argument("--gui", action="store_true", help="pybullet: open the simulator's window")
    parser.add_argument("--vision", action="store_true",
                        help="pybullet: the PR2 finds objects with its head camera (the vision service)")
    parser.add_argument("--no-record", dest="record", action="store_false",
                        help="pybullet: do not record the run (by default it goes to runs/<time>_<task>_<scenario>.bag)")
    parser.add_argument("--timeout", type=float, default=120.0,
                        help="wall seconds after which the run is stopped (default 120)")
    parser.add_argument("--speed", type=float, default=1.0,
                        help="simulated seconds per wall second: the kinematic clock's factor, or the "
                             "pybullet sim's real-time factor (default 1)")
    parser.add_argument("--robot-speed", type=float, default=0.1,
                        help="gripper speed in m/s (default 0.1, the paper's simulated robots)")
    parser.add_argument("--rate", type=float, default=20.0, help="update-loop rate in Hz (default 20)")
    parser.add_argument("--traffic", choices=("changes", "paper"), default="changes",
                        help="peer traffic: state on change (default) or every node every cycle (paper)")
    parser.add_argument("--host", default="127.0.0.1", help="address the robots bind and reach (default 127.0.0.1)")
    parser.add_argument("--plain", action="store_true",
                        help="plain ZeroMQ links; by default every link is CURVE-authenticated with keys "
                             "made for the run")
    parser.add_argument("--log-level", default="WARNING", help="robots' log level (default WARNING)")
    parser.add_argument("--quiet", action="store_true", help="print nothing but errors")
    return parser


def run_kinematic(task: str, scenario_file: str, *, timeout: float = 120.0, speed: float = 1.0,
                  robot_speed: float = 0.1, rate: float = 20.0, traffic: str = "changes",
                  host: str = "127.0.0.1", log_level: str = "WARNING", extra_args: dict | None = None,
                  faults: dict | None = None, kill: dict[str, float] | None = None,
                  restart: dict[str, float] | None = None, plain: bool = False) -> dict:
    """Run the team once and return the run's JSON document (see README).

    The team launcher's kinematic run (:func:`~multi_robot_task_tree.apps.team.kinematic_run`):
    ``speed`` is the kinematic clock's real-time factor, ``rate`` the loop rate (cycles per simulated
    second). ``faults``: fault injection for every robot's sends (peers/faults.py fields). ``kill``:
    robot -> run time (simulated seconds) at which its process gets SIGKILL; ``restart``: robot ->
    seconds after its kill at which a new process takes its place (same endpoint, new incarnation).
    Links are CURVE-authenticated with keys made for this run, unless ``plain``.
    """
    return kinematic_run(task, scenario_file, timeout=timeout, real_time_factor=speed, robot_speed=robot_speed,
                         loop_hz=rate, traffic=traffic, host=host, log_level=log_level, extra_args=extra_args,
                         faults=faults, kill=kill, restart=restart, plain=plain)


def run_pybullet(task: str, scenario_file: str, *, timeout: float = 300.0, speed: float = 1.0,
                 rate: float = 20.0, host: str = "127.0.0.1", plain: bool = False, gui: bool = False,
                 record: bool = False, bag: str | None = None, quiet: bool = True, vision: bool = False) -> dict:
    """Run the roslaunch demo once on a master of its own (a free port) and return the run's JSON.

    ``speed`` is the sim's real-time factor, ``rate`` the robots' loop rate. The master, the sim and
    the robot nodes all end with the run; roslaunch's output goes to the terminal unless ``quiet``.
    """
    tree = load_task(task)
    scenario = load_scenario(scenario_file)
    check_task_against_scenario(tree, scenario)
    names = [robot.name for robot in scenario.robots]
    if sorted(names) != ["baxter", "pr2"]:
        raise InputError(scenario.file, "robots", f"the pybullet demo runs pr2 and baxter; this scenario has "
                                                  f"{', '.join(names)}")
    from .sim.reach import check_scenario_reach  # pybullet is needed here only

    check_scenario_reach(scenario)
    master_port, pr2_port, baxter_port = free_ports(3)
    with tempfile.TemporaryDirectory(prefix="mrtt_pybullet_") as tmp:
        out = Path(tmp, "run.json")
        launch_args = [f"task:={os.path.abspath(task)}", f"scenario:={os.path.abspath(scenario_file)}",
                       f"rate:={speed}", f"loop_rate:={rate}", f"json:={out}", f"timeout:={timeout}",
                       f"gui:={str(gui).lower()}", f"record:={str(record).lower()}",
                       f"vision:={str(vision).lower()}"]
        if record:
            bag = bag or f"runs/{time.strftime('%Y%m%d_%H%M%S')}_{tree.name}_{scenario.name}.bag"
            Path(bag).parent.mkdir(parents=True, exist_ok=True)
            launch_args.append(f"bag:={os.path.abspath(bag)}")
        if plain:
            launch_args += ["plain:=true", f"host:={host}", f"pr2_port:={pr2_port}", f"baxter_port:={baxter_port}"]
        else:
            write_team(Path(tmp, "keys"), [Endpoint("pr2", host, pr2_port), Endpoint("baxter", host, baxter_port)])
            launch_args.append(f"team_file:={Path(tmp, 'keys', TEAM_FILE)}")
        env = dict(os.environ, ROS_MASTER_URI=f"http://127.0.0.1:{master_port}")
        cmd = ["roslaunch", "-p", str(master_port), "multi_robot_task_tree", "two_robot_demo.launch", *launch_args]
        output = subprocess.DEVNULL if quiet else None
        try:
            subprocess.run(cmd, env=env, stdout=output, stderr=output, timeout=timeout + 60.0, check=False)
        except subprocess.TimeoutExpired:
            pass
        if not out.exists():
            raise RuntimeError(f"the pybullet run left no result (roslaunch logs under {env.get('ROS_HOME', '~/.ros')})")
        run = json.loads(out.read_text())
        if record:
            run["bag"] = _wait_for_bag(os.path.abspath(bag))
        return run


def _wait_for_bag(path: str, timeout_s: float = 10.0) -> str:
    """rosbag record renames X.bag.active to X.bag as it closes; give it the time to do so."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and not os.path.exists(path):
        time.sleep(0.1)
    return path if os.path.exists(path) else path + ".active"


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        if args.sim == "pybullet":
            run = run_pybullet(args.task, args.scenario, timeout=args.timeout, speed=args.speed, rate=args.rate,
                               host=args.host, plain=args.plain, gui=args.gui, record=args.record,
                               quiet=args.quiet, vision=args.vision)
        else:
            run = run_kinematic(args.task, args.scenario, timeout=args.timeout, speed=args.speed,
                                robot_speed=args.robot_speed, rate=args.rate, traffic=args.traffic,
                                host=args.host, log_level=args.log_level, plain=args.plain)
    except InputError as err:
        exit_on_input_error(err, "run_experiment")
    if not args.quiet:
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
