"""The recorder: ``rosbag record`` of a run's topics for the scenario's team, once ``/clock`` ticks.

    recorder SCENARIO BAG [--images true|false]

The topics are those of every robot the scenario lists (``ros/team.py``'s ``run_topics``): the clock,
each robot's tree state and events, gripper pose, joint states and action status and feedback, the
sim's object poses and holders, the vision node's poses, and TF with the static frames, so that
``rosbag play`` of the bag moves the arms in rviz with nothing else running (``launch/replay.launch``).
``--images`` adds the head camera of the robot the vision node reads and the annotated image (about
2 MB a frame), from which ``analyze_bag --frames`` draws. The recorder starts once simulated time
runs (``after_clock``), so its first message has a simulated stamp; then it *is* ``rosbag record``
(``exec``), which roslaunch supervises and stops itself. The robots wait for it before they start work
(``min_subscribers``), so the bag has the first steps.
"""

from __future__ import annotations

import sys

from ..errors import InputError
from ..scenario import load_scenario
from .after_clock import exec_after_clock, find_executable
from .cli import node_parser, own_args, require_master
from .team import camera_robot, run_topics

PROG = "recorder"


def parser():
    ap = node_parser(PROG, __doc__)
    ap.add_argument("scenario", help="scenario file (YAML): the team whose topics are recorded")
    ap.add_argument("bag", help="the bag file to write")
    ap.add_argument("--images", choices=("true", "false"), default="false",
                    help="also the head camera and the vision node's image (default false)")
    return ap


def record_command(scenario_file: str, bag: str, images: bool) -> list[str]:
    """``rosbag record``'s arguments for the scenario's team (InputError for a bad scenario)."""
    scenario = load_scenario(scenario_file)
    return ["-O", bag, *run_topics(scenario.robot_names, camera_robot(scenario), images)]


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    ours = own_args(argv)
    if "-h" in ours or "--help" in ours:
        parser().parse_args(["--help"])
    require_master(PROG, argv)  # first, as every node: no master is one line whatever else is missing
    args = parser().parse_args(ours)
    try:
        command = record_command(args.scenario, args.bag, args.images == "true")
    except InputError as err:
        print(f"{PROG}: error: {err}", file=sys.stderr)
        return 2
    executable = find_executable(PROG, "rosbag", "record")
    if executable is None:
        return 2
    remaps = [arg for arg in argv if arg not in ours]  # __name:=, __log:= from roslaunch
    return exec_after_clock(PROG, executable, [*command, *remaps])


if __name__ == "__main__":
    sys.exit(main())
