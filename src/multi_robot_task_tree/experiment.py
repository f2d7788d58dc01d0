"""``run_experiment``: a team of robot processes on one task, then the execution table and JSON.

Kinematic mode (the default) starts one :mod:`multi_robot_task_tree.robot.standalone` process per robot
of the scenario, each with its own ZeroMQ endpoint on ``--host`` (loopback by default), waits for them,
merges what they did into one timeline and checks it (THEN order, no step twice, one OR child, no robot
doing two things at once, the task complete). The result goes to stdout as a table and to ``--json``.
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
from dataclasses import dataclass
from pathlib import Path

from .analysis.timeline import check_executions, execution_table, executions_from_dicts, makespan_of
from .behaviours.kinematic_world import KinematicWorld, sim_reach
from .errors import InputError, exit_on_input_error
from .peers.team import TEAM_FILE, write_team
from .peers.transport import Endpoint, free_ports
from .robot.standalone import Journal
from .scenario import check_task_against_scenario, load_scenario
from .tree.loader import load_task

# Time the robot processes get to import and bind before the run's clock starts.
STARTUP_S = 1.0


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


@dataclass
class RobotProcess:
    """One robot's OS process (and its earlier incarnations, if it was restarted)."""

    name: str
    cmd: list[str]
    journal: Path
    report: Path
    proc: subprocess.Popen | None = None
    killed_at: float | None = None  # run time (simulated seconds) of the SIGKILL
    restart_at: float | None = None
    restarts: int = 0

    def start(self) -> None:
        self.proc = subprocess.Popen(self.cmd)

    def kill(self, now: float) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGKILL)
            self.proc.wait()
            self.killed_at = now


def run_kinematic(task: str, scenario_file: str, *, timeout: float = 120.0, speed: float = 1.0,
                  robot_speed: float = 0.1, rate: float = 20.0, traffic: str = "changes",
                  host: str = "127.0.0.1", log_level: str = "WARNING", extra_args: dict | None = None,
                  faults: dict | None = None, kill: dict[str, float] | None = None,
                  restart: dict[str, float] | None = None, plain: bool = False) -> dict:
    """Run the team once and return the run's JSON document (see README).

    ``faults``: fault injection for every robot's sends (peers/faults.py fields). ``kill``: robot ->
    run time (simulated seconds) at which its process gets SIGKILL; ``restart``: robot -> seconds after
    its kill at which a new process takes its place (same endpoint, new incarnation). Links are
    CURVE-authenticated with keys made for this run, unless ``plain``.
    """
    tree = load_task(task)
    scenario = load_scenario(scenario_file)
    check_task_against_scenario(tree, scenario)
    names = [robot.name for robot in scenario.robots]
    for name in (*(kill or {}), *(restart or {})):
        scenario.robot(name)  # an unknown robot name is an InputError
    team = [Endpoint(name, host, port) for name, port in zip(names, free_ports(len(names)), strict=True)]
    reach = sim_reach(scenario)  # the sim's IK for the robots it has: about a second, before the clock starts
    t0 = time.time() + STARTUP_S

    def run_time() -> float:
        return (time.time() - t0) * speed

    with tempfile.TemporaryDirectory(prefix="mrtt_run_") as tmp:
        if plain:
            links = ["--plain", "--team", ",".join(f"{e.robot}@{e.host}:{e.port}" for e in team)]
        else:
            write_team(Path(tmp, "keys"), team)
            links = ["--team-file", str(Path(tmp, "keys", TEAM_FILE))]
        # The team's one world, in which their behaviours move the objects (behaviours/kinematic_world.py).
        world = Path(tmp, "world.json")
        KinematicWorld.create(world, scenario, t0=t0, real_time_factor=speed, robot_speed=robot_speed, reach=reach)
        robots: dict[str, RobotProcess] = {}
        for name in names:
            journal, report = Path(tmp, f"{name}.journal"), Path(tmp, f"{name}.json")
            cmd = [sys.executable, "-m", "multi_robot_task_tree.robot.standalone",
                   "--task", task, "--scenario", scenario_file, "--robot", name, *links,
                   "--out", str(report), "--journal", str(journal), "--world", str(world), "--t0", repr(t0), "--speed", str(speed),
                   "--robot-speed", str(robot_speed), "--rate", str(rate), "--timeout", str(timeout),
                   "--traffic", traffic, "--log-level", log_level]
            if faults:
                cmd += ["--faults", json.dumps(faults)]
            for flag, value in (extra_args or {}).get(name, {}).items():
                cmd += [flag, str(value)]
            robots[name] = RobotProcess(name, cmd, journal, report)
            robots[name].start()
        deadline = time.monotonic() + STARTUP_S + timeout + 10.0
        kill_plan = dict(kill or {})
        while time.monotonic() < deadline:
            now = run_time()
            for name, at in list(kill_plan.items()):
                if now >= at:
                    robots[name].kill(now)
                    del kill_plan[name]
                    # A robot that had already finished and left is not brought back: alone, with
                    # nobody left to tell it what was done, it would do the whole task again.
                    if restart and name in restart and robots[name].killed_at is not None:
                        robots[name].restart_at = now + restart[name]
            for robot in robots.values():
                if robot.restart_at is not None and now >= robot.restart_at:
                    robot.restart_at = None
                    if all(r.proc.poll() is not None for r in robots.values() if r is not robot):
                        continue  # the rest of the team has finished and left: nobody to rejoin
                    robot.restarts += 1
                    robot.start()
            pending = kill_plan or any(r.restart_at is not None for r in robots.values())
            if not pending and all(r.proc.poll() is not None for r in robots.values()):
                break
            time.sleep(0.02)
        for robot in robots.values():
            if robot.proc.poll() is None:
                robot.proc.kill()
                robot.proc.wait()
        reports = {name: json.loads(r.report.read_text()) if r.report.exists() else None
                   for name, r in robots.items()}
        executions = [e for r in robots.values() for e in _journal_records(r)]
    executions.sort(key=lambda e: (e["start"], e["robot"]))
    records = executions_from_dicts(executions)
    # The run is complete when the robots alive at the end all saw the task done.
    finals = {name: reports[name] for name, r in robots.items() if r.killed_at is None or r.restarts}
    completed = bool(finals) and all(rep is not None and rep["completed"] for rep in finals.values())
    violations = check_executions(tree, records, completed=completed)
    lost = [name for name in finals if reports[name] is None]
    if lost:
        violations.append(f"no report from robot(s) {', '.join(lost)} (crashed)")
    return {
        "task": tree.name,
        "scenario": scenario.name,
        "robots": names,
        "executions": [e.to_dict() for e in records],
        "makespan": round(makespan_of(records), 3),
        "completed": completed,
        "violations": violations,
        "killed": {name: round(r.killed_at, 3) for name, r in robots.items() if r.killed_at is not None},
        "restarted": sorted(name for name, r in robots.items() if r.restarts),
        "robot_stats": {name: rep and {k: rep[k] for k in ("stats", "transport", "cycles")}
                        for name, rep in reports.items()},
        "robot_done": {name: rep["done"] for name, rep in reports.items() if rep is not None},
    }


def _journal_records(robot: RobotProcess) -> list[dict]:
    """The robot's executions from its journal: the last line per attempt wins.

    An attempt still open when its process was killed ends at the kill, as a failure.
    """
    records = Journal.records(str(robot.journal))
    for record in records:
        if record["end"] is None and robot.killed_at is not None and record["start"] <= robot.killed_at:
            record["end"], record["success"], record["reason"] = robot.killed_at, False, "robot killed"
    return records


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
