"""Keys made for one run: the launch's authenticated links without a team file from the user.

With no ``team_file:=``, ``team.launch`` starts this node. It makes a CURVE key pair for every robot of
the scenario, at the endpoints ``~host`` and ``~ports`` give (``ros/team.py``, as the robot launcher
gives them to the robots), and the team file (as ``make_team_keys`` does) in a fresh private
temporary directory, publishes
the team file's path as its parameter ``~team_file``, and removes the directory when the launch ends.
A robot node started with ``~run_keys:=/run_keys`` and no ``~team_file`` waits for that parameter
(:func:`use_run_keys`) and then loads the keys as from any team file.

Parameters (private):
    ~scenario    scenario file (YAML): the team                              required
    ~host        the address every robot listens on                          default 127.0.0.1
    ~ports       ports, one per robot in the scenario's order, or the first only (each next one up)
                                                                             default 5601
    ~team_file   set by this node: the team file it made (removed with it)
"""

from __future__ import annotations

import shutil
import sys
import tempfile
import time
from pathlib import Path

import rospy

from ..defaults import RUN
from ..errors import InputError
from ..peers.team import TEAM_FILE, write_team
from ..scenario import load_scenario
from .cli import init_node, start_node
from .team import FIRST_PORT, team_endpoints

PROG = "run_keys"
# Long enough for a loaded machine to start the key node; short enough that a launch whose key node
# failed ends within a minute instead of hanging.
WAIT_S = 30.0


def use_run_keys(timeout_s: float = WAIT_S) -> None:
    """For a robot node: with ``~run_keys`` set and no ``~team_file``, wait for the run's team file.

    The path found is set as the node's own ``~team_file``, so the rest of the node (and ``rosparam
    get``) sees the team file in use. InputError when none comes within ``timeout_s`` (wall time: the
    simulated clock may not run yet).
    """
    source = str(rospy.get_param("~run_keys", ""))
    if not source or rospy.get_param("~team_file", "") or rospy.get_param("~plain", False):
        return
    name = rospy.resolve_name(f"{source}/team_file")
    deadline = time.monotonic() + timeout_s
    while not rospy.is_shutdown():
        path = str(rospy.get_param(name, ""))
        if path:
            rospy.set_param("~team_file", path)
            return
        if time.monotonic() > deadline:
            raise InputError(None, "team_file", f"none given and no keys from {source} (parameter {name}) "
                                                f"within {timeout_s:g} s")
        time.sleep(0.05)


def main(argv: list[str] | None = None) -> int:
    start_node(PROG, __doc__, argv)
    init_node("run_keys")
    try:
        scenario = load_scenario(str(rospy.get_param("~scenario")))
        team = team_endpoints(scenario, str(rospy.get_param("~host", RUN.host)), rospy.get_param("~ports", FIRST_PORT))
    except KeyError:
        print(f"{PROG}: error: missing required parameter ~scenario", file=sys.stderr)
        return 2
    except InputError as err:
        print(f"{PROG}: error: {err}", file=sys.stderr)
        return 2
    folder = Path(tempfile.mkdtemp(prefix="mrtt_keys_"))  # mode 0700: this user's only
    try:
        write_team(folder, team)
        rospy.set_param("~team_file", str(folder / TEAM_FILE))
        rospy.loginfo(f"run_keys: keys for {', '.join(e.robot for e in team)} in {folder} "
                      "(removed when the launch ends)")
        rospy.spin()
    finally:
        shutil.rmtree(folder, ignore_errors=True)
        try:
            rospy.delete_param("~team_file")
        except (KeyError, OSError, rospy.ROSException):
            pass  # the master is gone already: nothing to take back
    return 0


if __name__ == "__main__":
    sys.exit(main())
