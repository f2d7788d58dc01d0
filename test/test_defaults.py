"""Every way of starting a run starts it with the defaults of one table, ``defaults.RUN``.

The Python entry points read the table; a launch file cannot import Python, so its ``<arg default=...>``
values are read here from the XML and held to the table. Each case names the entry point, the setting,
what the entry point says and what the table says, so a drifted default says where it drifted.
"""

from __future__ import annotations

import dataclasses
import inspect
import xml.etree.ElementTree as ET
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from multi_robot_task_tree import experiment
from multi_robot_task_tree.apps import team
from multi_robot_task_tree.apps.params import RobotConfig
from multi_robot_task_tree.defaults import RUN, RunDefaults
from multi_robot_task_tree.robot.controller import ControllerParams

ROOT = Path(__file__).resolve().parents[1]
LAUNCH_FILES = sorted((ROOT / "launch").glob("*.launch"))

# Each entry point's name for a setting of the table (table field -> its own name).
ROBOT_CONFIG = {"loop_hz": "loop_hz", "allocation": "allocation", "traffic": "traffic", "on_silence": "on_silence",
                "real_time_factor": "real_time_factor", "robot_speed": "robot_speed", "timeout_s": "timeout",
                "log_level": "log_level"}
PARSER = {"loop_hz": "loop_hz", "allocation": "allocation", "traffic": "traffic", "host": "host",
          "real_time_factor": "real_time_factor", "robot_speed": "robot_speed", "timeout_s": "timeout",
          "log_level": "log_level"}
CONTROLLER = {"loop_hz": "loop_hz", "allocation": "allocation", "traffic": "traffic", "on_silence": "on_silence"}
LAUNCH = {"loop_hz": "loop_hz", "allocation": "allocation", "real_time_factor": "real_time_factor",
          "host": "host", "pybullet_timeout_s": "timeout"}
# The team launch has them all; one robot's part only what a robot node takes; a bag's replay none.
LAUNCH_PARTS = {"robot.launch": {"loop_hz": "loop_hz", "allocation": "allocation"}, "replay.launch": {}}
KINEMATIC_SIGNATURE = {"loop_hz": "loop_hz", "allocation": "allocation", "traffic": "traffic", "host": "host",
                       "real_time_factor": "real_time_factor", "robot_speed": "robot_speed",
                       "timeout_s": "timeout", "log_level": "log_level"}
PYBULLET_SIGNATURE = {"loop_hz": "loop_hz", "allocation": "allocation", "host": "host",
                      "real_time_factor": "real_time_factor", "pybullet_timeout_s": "timeout"}


def launch_arg_defaults(text: str) -> dict[str, str]:
    """``<arg name=... default=...>`` of a launch file (args with a fixed ``value`` are not defaults)."""
    return {arg.get("name"): arg.get("default") for arg in ET.fromstring(text).iter("arg")
            if arg.get("default") is not None}


def signature_defaults(function: Callable) -> dict[str, Any]:
    return {name: p.default for name, p in inspect.signature(function).parameters.items()
            if p.default is not inspect.Parameter.empty}


def robot_config_defaults() -> dict[str, Any]:
    return {f.name: f.default for f in dataclasses.fields(RobotConfig)}


def parser_defaults() -> dict[str, Any]:
    return vars(experiment.build_parser().parse_args(["--task", "t.yaml", "--scenario", "s.yaml"]))


def controller_defaults() -> dict[str, Any]:
    return dataclasses.asdict(ControllerParams())


def as_table_type(field: str, value: Any) -> Any:
    """A launch file's text as the table's type (``"20"`` is 20.0); other values as they are."""
    kind = type(getattr(RUN, field))
    return kind(value) if isinstance(value, str) and kind is not str else value


def disagreements(found: dict[str, Any], names: dict[str, str], table: RunDefaults = RUN) -> list[str]:
    """``field: entry point says X, the table Y`` for each setting the entry point has and gets wrong."""
    out = []
    for field, name in names.items():
        if name in found and as_table_type(field, found[name]) != getattr(table, field):
            out.append(f"{field} ({name}): {found[name]!r}, the table {getattr(table, field)!r}")
    return out


ENTRY_POINTS: dict[str, tuple[Callable[[], dict[str, Any]], dict[str, str]]] = {
    "RobotConfig (robot process flags, robot node ~params)": (robot_config_defaults, ROBOT_CONFIG),
    "run_experiment's flags (experiment.build_parser)": (parser_defaults, PARSER),
    "ControllerParams()": (controller_defaults, CONTROLLER),
    "experiment.run_kinematic": (lambda: signature_defaults(experiment.run_kinematic), KINEMATIC_SIGNATURE),
    "apps.team.kinematic_run": (lambda: signature_defaults(team.kinematic_run), KINEMATIC_SIGNATURE),
    "experiment.run_pybullet": (lambda: signature_defaults(experiment.run_pybullet), PYBULLET_SIGNATURE),
    **{f"launch/{path.name}": ((lambda path=path: launch_arg_defaults(path.read_text())),
                               LAUNCH_PARTS.get(path.name, LAUNCH)) for path in LAUNCH_FILES},
}


@pytest.mark.parametrize("entry_point, field", [(entry, field) for entry, (_, names) in ENTRY_POINTS.items()
                                                for field in names])
def test_entry_point_default_is_the_tables(entry_point, field):
    read, names = ENTRY_POINTS[entry_point]
    found = read()
    assert names[field] in found, f"{entry_point} has no default for {names[field]} any more: update this test"
    assert not disagreements(found, {field: names[field]}), (
        f"{entry_point}: {disagreements(found, {field: names[field]})[0]} (defaults.RUN)")


def test_there_is_a_launch_file_to_check():
    assert LAUNCH_FILES, "no launch/*.launch found"


def test_a_drifted_launch_default_is_caught():
    """The comparison itself can fail: a launch file whose loop rate or allocation drifted is named."""
    text = """<launch><arg name="loop_hz" default="50"/><arg name="allocation" default="paper"/>
              <arg name="host" default="127.0.0.1"/><arg name="here" value="."/></launch>"""
    found = launch_arg_defaults(text)
    assert "here" not in found  # a fixed value is no default
    assert disagreements(found, LAUNCH) == ["loop_hz (loop_hz): '50', the table 20.0",
                                            "allocation (allocation): 'paper', the table 'lookahead'"]
    assert disagreements(found, LAUNCH, dataclasses.replace(RUN, loop_hz=50.0, allocation="paper")) == []


def test_every_setting_of_the_table_is_checked_somewhere():
    checked = {field for _, names in ENTRY_POINTS.values() for field in names}
    assert checked == {f.name for f in dataclasses.fields(RunDefaults)}
