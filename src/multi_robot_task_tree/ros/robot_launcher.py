"""The robot launcher: ``launch/robot.launch`` once per robot of the scenario, through roslaunch's API.

A launch file cannot loop, and the team is in the scenario, not in the launch: so ``team.launch``
starts this node, which reads the scenario and starts one ``robot.launch`` per robot (its namespace,
robot_description, robot_state_publisher and task-tree node), all in one roslaunch of its own. With
``~vision`` the first robot with a head camera (``ros/team.py``) finds the objects through the vision
service, and its ``robot.launch`` starts the vision node on that camera; with ``~vision_all`` every
other robot asks the service too.

It supervises them as roslaunch does: every node is required, so one that exits shuts the others down
and this node exits with that node's status, which ends the outer launch (this node is required there);
SIGINT (the outer launch ending) stops them all.

Parameters (private):
    ~task, ~scenario     task and scenario files (YAML)                               required
    ~team_file           team file from make_team_keys                                default "" (none)
    ~run_keys            the node that makes the run's keys (e.g. /run_keys)          default "" (none)
    ~plain               plain links to host and ports                                default false
    ~host, ~ports        where the robots listen without a team file: ports one per robot in the
                         scenario's order, or the first only (each next one up)       default 127.0.0.1, 5601
    ~loop_hz, ~allocation   the robots' loop rate and allocation rule               default 20, lookahead
    ~vision, ~vision_all    the camera's robot (~vision_all: every robot) finds objects by looking
    ~min_subscribers     each robot starts work once this many nodes listen to it     default 1
    ~replay              only every robot's robot_description, for a bag's replay (launch/replay.launch):
                         no robot is launched; the node waits for the launch to end   default false
"""

from __future__ import annotations

import signal
import sys
from pathlib import Path

import roslaunch.parent
import roslaunch.pmon
import rospy

from ..defaults import RUN
from ..errors import InputError
from ..resources import package_file
from ..scenario import Scenario, load_scenario
from .cli import start_node
from .robot_description import with_massless_root
from .team import FIRST_PORT, camera_robot, stand_in_urdf, team_endpoints, team_spec

PROG = "robot_launcher"
# Within the outer roslaunch's own SIGINT timeout (15 s), so our nodes are down before it escalates.
SIGINT_TIMEOUT_S = 10.0
SIGTERM_TIMEOUT_S = 2.0


def vision_roles(scenario: Scenario, vision: bool, vision_all: bool) -> tuple[str | None, set[str]]:
    """The robot whose camera the vision node reads, and the robots that ask the vision service."""
    if not vision:
        return None, set()
    camera = camera_robot(scenario)
    if camera is None:
        raise InputError(scenario.file, "robots", "vision: no robot of the team has a head camera "
                                                  "(a PR2 stand-in: pr2, pr2_2, ...)")
    return camera, set(scenario.robot_names) if vision_all else {camera}


def robot_arguments(scenario: Scenario, params: dict) -> list[list[str]]:
    """``robot.launch``'s arguments for each robot of the scenario, in the team's order."""
    team = team_spec(team_endpoints(scenario, str(params.get("host", RUN.host)), params.get("ports", FIRST_PORT)))
    camera, lookers = vision_roles(scenario, bool(params.get("vision", False)), bool(params.get("vision_all", False)))
    shared = [f"task:={params['task']}", f"scenario:={params['scenario']}",
              f"team_file:={params.get('team_file') or 'none'}", f"run_keys:={params.get('run_keys') or 'none'}",
              f"plain:={str(bool(params.get('plain', False))).lower()}", f"team:={team}",
              f"loop_hz:={float(params.get('loop_hz', RUN.loop_hz)):g}",
              f"allocation:={params.get('allocation', RUN.allocation)}",
              f"min_subscribers:={int(params.get('min_subscribers', 1))}",
              f"self_filter:={','.join(scenario.robot_names)}"]
    shared.append("description:=false")  # set_descriptions sets every robot's at once
    return [[f"robot:={name}", *shared, f"object_source:={'vision' if name in lookers else 'ground_truth'}",
             f"vision_node:={str(name == camera).lower()}"] for name in scenario.robot_names]


class Deaths(roslaunch.pmon.ProcessListener):
    """The nodes that exited while the launch ran (not those stopped at its end)."""

    def __init__(self) -> None:
        self.died: list[tuple[str, int]] = []

    def process_died(self, process_name: str, exit_code: int) -> None:
        self.died.append((process_name, exit_code))


def set_descriptions(scenario: Scenario) -> None:
    """Every robot's ``robot_description`` (``ros/robot_description.py``), here at once: a ``rosrun`` per
    robot in the launch file costs seconds each before any robot node may start."""
    for name in scenario.robot_names:
        urdf = stand_in_urdf(name, scenario.file)
        rospy.set_param(f"/{name}/robot_description", with_massless_root(urdf.read_text()))


def launch_team(run_id: str, launch_file: Path, arguments: list[list[str]]) -> int:
    """Run the robots' launches until they end; the status of the first node that exited (0: stopped)."""
    deaths = Deaths()
    # From here roslaunch's process monitor takes SIGINT and SIGTERM (and chains to these, quietly).
    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    parent = roslaunch.parent.ROSLaunchParent(
        run_id, [(str(launch_file), args) for args in arguments], is_core=False, show_summary=False,
        process_listeners=[deaths], sigint_timeout=SIGINT_TIMEOUT_S, sigterm_timeout=SIGTERM_TIMEOUT_S)
    parent.start()  # SIGINT or SIGTERM now stops the robots' nodes
    parent.spin()
    if not deaths.died:
        return 0
    name, code = deaths.died[0]
    print(f"{PROG}: {name} exited (status {code}); the team's nodes are stopped", file=sys.stderr, flush=True)
    return code or 1


def read_params() -> tuple[Scenario, dict]:
    """The scenario and the private parameters (InputError for a missing or bad one)."""
    params = rospy.get_param("~")
    for name in ("scenario", "task"):
        if name not in params and not (name == "task" and params.get("replay")):
            raise InputError(None, f"~{name}", "required parameter missing")
    return load_scenario(str(params["scenario"])), params


def wait_for_the_end() -> None:
    """Until SIGINT or SIGTERM (the launch's end): a replay's launcher has nothing else to do."""
    stops = {signal.SIGINT, signal.SIGTERM}
    signal.pthread_sigmask(signal.SIG_BLOCK, stops)
    signal.sigwait(stops)


class Stopped(Exception):
    """SIGINT or SIGTERM before any robot was launched: nothing to stop, end quietly."""


def _stopped(signum, frame):
    raise Stopped


def main(argv: list[str] | None = None) -> int:
    start_node(PROG, __doc__, argv)
    for stop in (signal.SIGINT, signal.SIGTERM):
        signal.signal(stop, _stopped)
    try:
        return launch_scenario_team()
    except (Stopped, KeyboardInterrupt):  # KeyboardInterrupt: in the instant before roslaunch takes over
        return 0


def launch_scenario_team() -> int:
    """Read the parameters, set the descriptions, then run the robots' launches (or wait, for a replay)."""
    # rospy only to read the parameters: roslaunch's process monitor handles the signals
    rospy.init_node(PROG, disable_signals=True)
    try:
        scenario, params = read_params()
        replay = bool(params.get("replay", False))
        arguments = [] if replay else robot_arguments(scenario, params)
        set_descriptions(scenario)
    except InputError as err:
        print(f"{PROG}: error: {err}", file=sys.stderr)
        return 2
    rospy.loginfo(f"{PROG}: {', '.join(scenario.robot_names)} from {scenario.name}{' (replay)' if replay else ''}")
    if replay:
        wait_for_the_end()
        return 0
    try:
        return launch_team(str(rospy.get_param("/run_id")), package_file("launch", "robot.launch"), arguments)
    except roslaunch.core.RLException as err:
        print(f"{PROG}: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
