"""rviz for the scenario's team: ``team_rviz SCENARIO`` writes the configuration and starts rviz on it.

    team_rviz SCENARIO                 # rviz (needs a display), configured for the scenario's team
    team_rviz SCENARIO --write FILE    # only the configuration, to FILE (no master, no display)

The template, ``config/rviz/team.rviz``, holds what every run shows (the floor, the table, the objects
in their steps' states with the robot's name, the places, the vision node's annotated image). To it come,
for each robot of the scenario in the team's order, a RobotModel (``/<robot>/robot_description`` under
TF prefix ``<robot>``), its head camera's view pyramid if it has one, and under TF the frames that
matter: ``world``, ``table``, each robot's gripper tool frame and camera optical frame, each object and
its place. The file goes to ``$ROS_HOME/multi_robot_task_tree/rviz/<scenario>.rviz`` (rewritten at
each start), then this process *is* rviz (``exec``), so roslaunch supervises rviz itself.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import yaml

from ..errors import InputError
from ..resources import package_file
from ..scenario import Scenario, load_scenario
from ..sim.robots import model_for
from . import frames
from .after_clock import find_executable
from .cli import node_parser, own_args, require_master
from .team import HEAD_CAMERA, has_camera, robot_topic

PROG = "team_rviz"
TEMPLATE = ("config", "rviz", "team.rviz")
FIRST_ROBOT_DISPLAY = 1  # after the floor grid
# A robot beside the table stands between the template's view (from -y) and the table: look from above.
VIEW_OVER_SIDE_ROBOTS = {"Pitch": 1.15, "Distance": 3.4}


def parser():
    ap = node_parser(PROG, __doc__)
    ap.add_argument("scenario", help="scenario file (YAML): the team, its objects and places")
    ap.add_argument("--write", metavar="FILE", help="write the configuration to FILE and exit (rviz is not started)")
    return ap


def robot_displays(robot: str) -> list[dict]:
    """The robot's model from its URDF and TF, and its head camera's view pyramid if it has one."""
    displays = [{"Alpha": 1, "Class": "rviz/RobotModel", "Collision Enabled": False, "Enabled": True,
                 "Name": robot, "Robot Description": f"{robot}/robot_description", "TF Prefix": robot,
                 "Update Interval": 0, "Value": True, "Visual Enabled": True}]
    if has_camera(robot):
        displays.append({"Class": "rviz/Marker", "Enabled": True, "Name": f"{robot} head camera view",
                         "Marker Topic": f"{robot_topic(robot, HEAD_CAMERA)}/frustum", "Namespaces": {},
                         "Queue Size": 10, "Value": True})
    return displays


def shown_frames(scenario: Scenario) -> list[str]:
    """The TF frames drawn with axes: the world, the table, grippers, cameras, objects, places."""
    shown = [frames.WORLD, frames.TABLE]
    for robot in scenario.robot_names:
        model = model_for(robot)
        if model is not None:
            shown.append(frames.robot_frame(robot, model.tool_link))
            if model.camera_optical_frame is not None:
                shown.append(frames.robot_frame(robot, model.camera_optical_frame))
    shown += [frames.object_frame(name) for name in scenario.objects]
    shown += [frames.place_frame(name) for name in scenario.objects]
    return shown


def team_config(scenario: Scenario, template: dict) -> dict:
    """The template with the scenario's robots and frames in it (the template itself is left as it was)."""
    config = yaml.safe_load(yaml.safe_dump(template))
    displays = config["Visualization Manager"]["Displays"]
    robots = [d for robot in scenario.robot_names for d in robot_displays(robot)]
    displays[FIRST_ROBOT_DISPLAY:FIRST_ROBOT_DISPLAY] = robots
    tf = next(d for d in displays if d["Class"] == "rviz/TF")
    tf["Frames"] = {"All Enabled": False, **{frame: {"Value": True} for frame in shown_frames(scenario)}}
    if any(abs(robot.base[1]) > abs(robot.base[0]) for robot in scenario.robots):
        config["Visualization Manager"]["Views"]["Current"].update(VIEW_OVER_SIDE_ROBOTS)
    return config


def write_config(scenario: Scenario, path: Path) -> Path:
    template = yaml.safe_load(package_file(*TEMPLATE).read_text())
    path.parent.mkdir(parents=True, exist_ok=True)
    header = f"# rviz for scenario {scenario.name} ({', '.join(scenario.robot_names)}), written by {PROG}\n"
    path.write_text(header + yaml.safe_dump(team_config(scenario, template), sort_keys=False))
    return path


def config_path(scenario: Scenario) -> Path:
    ros_home = Path(os.environ.get("ROS_HOME") or Path.home() / ".ros")
    return ros_home / "multi_robot_task_tree" / "rviz" / f"{scenario.name}.rviz"


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    ours = own_args(argv)
    if "-h" in ours or "--help" in ours:
        parser().parse_args(["--help"])
    if "--write" not in ours:
        require_master(PROG, argv)  # first, as every node: no master is one line whatever else is missing
    args = parser().parse_args(ours)
    try:
        scenario = load_scenario(args.scenario)
    except InputError as err:
        print(f"{PROG}: error: {err}", file=sys.stderr)
        return 2
    if args.write:
        write_config(scenario, Path(args.write))
        return 0
    rviz = find_executable(PROG, "rviz", "rviz")
    if rviz is None:
        return 2
    path = write_config(scenario, config_path(scenario))
    remaps = [arg for arg in argv if arg not in ours]  # __name:=rviz, __log:= from roslaunch
    os.execv(rviz, [rviz, "-d", str(path), *remaps])
    return 1  # not reached: execv replaces this process or raises


if __name__ == "__main__":
    sys.exit(main())
