"""One robot parameter table: flags, ROS params and docs from the same rows."""

from pathlib import Path

import pytest

from multi_robot_task_tree.apps.kinematic_robot import build_parser
from multi_robot_task_tree.apps.params import PROCESS, ROS, RobotConfig, markdown_table
from multi_robot_task_tree.errors import InputError

ROOT = Path(__file__).resolve().parents[1]
BASE = ["--task", "t.yaml", "--scenario", "s.yaml", "--robot", "pr2", "--team-file", "keys/team.yaml"]


def parse(*extra: str) -> RobotConfig:
    return RobotConfig.from_args(build_parser().parse_args([*BASE, *extra]), PROCESS)


def test_flags_come_from_the_table_and_land_in_the_config():
    config = parse("--loop-hz", "200", "--real-time-factor", "4", "--on-silence", "wait", "--max-attempts", "5")
    assert (config.loop_hz, config.real_time_factor, config.on_silence, config.max_attempts) == (200.0, 4.0, "wait", 5)
    params = config.controller_params()
    assert (params.loop_hz, params.on_silence, params.max_attempts) == (200.0, "wait", 5)
    assert config.object_source == "ground_truth"  # a ROS-only row keeps its default


def test_to_argv_starts_a_process_with_the_same_config():
    config = parse("--loop-hz", "50", "--plain", "--team", "pr2@127.0.0.1:5601", "--t0", "1712345678.123456")
    again = RobotConfig.from_args(build_parser().parse_args(config.to_argv()), PROCESS)
    assert again == config and "--object-source" not in config.to_argv()  # a ROS-only row is no flag


@pytest.mark.parametrize("extra, message", [
    (["--loop-hz", "0"], "--loop-hz: 0.0: must be a finite number > 0"),
    (["--loop-hz", "fast"], "--loop-hz: expected a number, got 'fast'"),
    (["--max-attempts", "1.5"], "--max-attempts: expected an integer"),
    (["--falloff", "1"], "--falloff: 1.0: must be in [0, 1)"),
    (["--lease", "0.1"], "--lease: lease_s (0.1) must exceed heartbeat_s"),
    (["--faults", "{drop"], "--faults"),
    (["--faults", '{"drop": 2}'], "--faults"),
])
def test_bad_values_name_the_flag(extra, message):
    with pytest.raises(InputError) as err:
        parse(*extra)
    assert message in str(err.value)


def test_missing_required_and_links():
    with pytest.raises(InputError, match="--task: required"):
        RobotConfig.from_args(build_parser().parse_args(["--scenario", "s", "--robot", "r"]), PROCESS)
    with pytest.raises(InputError, match="--team-file: authenticated links need a team file"):
        RobotConfig.from_args(build_parser().parse_args(["--task", "t", "--scenario", "s", "--robot", "r"]), PROCESS)
    with pytest.raises(InputError, match="--team: plain links need"):
        RobotConfig.from_args(build_parser().parse_args(["--task", "t", "--scenario", "s", "--robot", "r",
                                                         "--plain"]), PROCESS)


def test_the_old_flag_names_are_refused():
    for old in ("--rate", "--speed"):
        with pytest.raises(SystemExit):
            build_parser().parse_args([*BASE, old, "2"])


def test_ros_params_use_the_same_rows_and_refuse_unknown_ones():
    config = RobotConfig.from_ros({"task": "t.yaml", "scenario": "s.yaml", "team_file": "k/team.yaml",
                                   "loop_hz": 100, "check_reach": False, "object_source": "vision"}, "baxter")
    assert (config.robot, config.loop_hz, config.check_reach, config.object_source) == ("baxter", 100.0, False, "vision")
    with pytest.raises(InputError, match=r"~rate: unknown parameter"):
        RobotConfig.from_ros({"task": "t", "scenario": "s", "team_file": "k", "rate": 20}, "pr2")
    with pytest.raises(InputError, match=r"~loop_hz: expected a number, got True"):
        RobotConfig.from_ros({"task": "t", "scenario": "s", "team_file": "k", "loop_hz": True}, "pr2")
    with pytest.raises(InputError, match=r"~object_source: 'camera' is not one of ground_truth, vision"):
        RobotConfig.from_ros({"task": "t", "scenario": "s", "team_file": "k", "object_source": "camera"}, "pr2")
    with pytest.raises(InputError, match=r"~real_time_factor: unknown parameter"):
        RobotConfig.from_ros({"task": "t", "scenario": "s", "team_file": "k", "real_time_factor": 2}, "pr2")


def test_docs_hold_the_tables_as_the_code_makes_them():
    api = (ROOT / "docs" / "api.md").read_text()
    for where in (PROCESS, ROS):
        assert markdown_table(where) in api, f"docs/api.md's {where} parameter table is out of date"
