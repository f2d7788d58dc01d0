"""scripts/analyze_bag as a user runs it: output, files, exit codes, and no ROS needed."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from synthetic_bags import scripted_states, unfinished_copy, write_bag

from multi_robot_task_tree.analysis.timeline import Execution
from multi_robot_task_tree.tree.loader import load_task

pytestmark = pytest.mark.slow  # runs analyze_bag as a process

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "scripts" / "analyze_bag"


def ex(robot, obj, start, end):
    return Execution(robot, f"PickAndPlace({obj})", obj, start, end)


RUN = [
    ex("pr2", "Cup", 0.5, 4.0),
    ex("baxter", "Left_Bread", 0.5, 4.2),
    ex("pr2", "Sugar", 4.1, 8.0),
    ex("baxter", "Lettuce", 4.3, 8.5),
    ex("pr2", "Tea", 8.1, 12.0),
    ex("baxter", "Right_Bread", 8.6, 12.5),
]


@pytest.fixture(scope="module")
def bags(tmp_path_factory):
    tree = load_task(str(ROOT / "config/tasks/tea_time.yaml"))
    folder = tmp_path_factory.mktemp("runs")
    good = write_bag(folder / "tea_time_1.bag", scripted_states(tree, RUN, ["pr2", "baxter"], rate_hz=10.0))
    # Right_Bread starts before the OR's branch ended: a THEN violation the JSON must carry.
    bad_run = [*RUN[:4], ex("pr2", "Right_Bread", 8.0, 11.0), ex("baxter", "Tea", 8.6, 12.0)]
    bad = write_bag(folder / "tea_time_2.bag", scripted_states(tree, bad_run, ["pr2", "baxter"], rate_hz=10.0))
    return folder, good, bad


def analyze(*args: str | Path, env: dict | None = None, python: list[str] | None = None):
    cmd = [*(python or [sys.executable]), str(SCRIPT), *map(str, args)]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=120, env=env)


def test_one_bag_prints_tables_and_writes_json_and_pngs(bags, tmp_path):
    _, good, _ = bags
    result = analyze(good, "--out", tmp_path)
    assert result.returncode == 0, result.stderr
    out = result.stdout
    assert "1 | baxter:Left_Bread, pr2:Cup\n2 | baxter:Lettuce, pr2:Sugar\n3 | baxter:Right_Bread, pr2:Tea" in out
    assert "makespan: 12.50 s" in out
    assert "state messages: baxter 136" in out and "pr2 136" in out
    assert "violations: none" in out
    assert "busy" in out and "idle" in out
    data = json.loads((tmp_path / "tea_time_1.json").read_text())
    assert data["violations"] == [] and data["completed"] is True
    assert data["makespan"] == pytest.approx(12.5)
    got = sorted((e["robot"], e["behavior"], e["start"], e["end"]) for e in data["executions"])
    want = sorted((e.robot, e.behavior, e.start, e.end) for e in RUN)
    assert [g[:2] for g in got] == [w[:2] for w in want]
    assert all(abs(g[2] - w[2]) <= 0.1 + 1e-6 and abs(g[3] - w[3]) <= 0.1 + 1e-6 for g, w in zip(got, want, strict=True))
    for name in ("tea_time_1_timing.png", "tea_time_1_activation.png"):
        assert (tmp_path / name).stat().st_size > 10_000


def test_several_bags_combined_figure_and_violation_in_json(bags, tmp_path):
    _, good, bad = bags
    result = analyze(good, bad, "--out", tmp_path)
    assert result.returncode == 0, result.stderr
    assert (tmp_path / "combined_timing.png").is_file() and (tmp_path / "combined_activation.png").is_file()
    data = json.loads((tmp_path / "tea_time_2.json").read_text())
    assert len(data["violations"]) == 1 and "THEN order" in data["violations"][0]
    assert "violations: 1" in result.stdout
    strict = analyze(good, bad, "--out", tmp_path, "--no-plots", "--strict")
    assert strict.returncode == 1


def test_default_out_is_the_bags_folder(bags):
    folder, good, _ = bags
    result = analyze(good, "--no-plots")
    assert result.returncode == 0, result.stderr
    assert (folder / "tea_time_1.json").is_file()


def test_cut_short_bag_warns_and_still_reports(bags, tmp_path):
    _, good, _ = bags
    active = unfinished_copy(good, tmp_path / "killed.bag.active", keep_fraction_of_last_chunk=0.6)
    result = analyze(active, "--out", tmp_path, "--no-plots")
    assert result.returncode == 0, result.stderr
    assert "warning:" in result.stderr and "never closed" in result.stderr
    assert "cut short" in result.stdout and "NOT completed" in result.stdout
    data = json.loads((tmp_path / "killed.json").read_text())
    assert data["truncated"] is True and data["executions"]


@pytest.mark.parametrize(
    "content, message",
    [(b"not a bag at all\n", "not a ROS 1 bag"), (None, "no such file")],
)
def test_bad_input_exits_2_without_traceback(tmp_path, content, message):
    path = tmp_path / "input.bag"
    if content is not None:
        path.write_bytes(content)
    result = analyze(path, "--out", tmp_path)
    assert result.returncode == 2
    assert message in result.stderr and str(path) in result.stderr
    assert "Traceback" not in result.stderr


def test_bag_without_expected_topics_lists_them(tmp_path):
    path = write_bag(tmp_path / "other.bag", {}, gripper={"pr2": [(0.0, 1.0, 2.0, 3.0)]})
    result = analyze(path)
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert "/pr2/gripper_pose (geometry_msgs/msg/PoseStamped, 1 messages)" in result.stderr


def test_help_explains_outputs():
    result = analyze("--help")
    assert result.returncode == 0
    assert "<stem>.json" in result.stdout and "combined_timing.png" in result.stdout and "exit status" in result.stdout


def test_runs_without_ros(bags, tmp_path):
    """Only the venv's packages and our sources: ROS's Python modules are made unimportable."""
    _, good, _ = bags
    blocker = tmp_path / "sitecustomize.py"
    blocker.write_text(
        "import sys\n"
        "for name in ('rospy', 'rosbag', 'genpy', 'roslib', 'rosgraph', 'std_msgs', 'geometry_msgs'):\n"
        "    sys.modules[name] = None\n"
    )
    env = {k: v for k, v in os.environ.items() if not k.startswith("ROS") and k not in ("PYTHONPATH", "CMAKE_PREFIX_PATH")}
    env["PYTHONPATH"] = f"{tmp_path}{os.pathsep}{ROOT / 'src'}"
    result = analyze(good, "--out", tmp_path, env=env)
    assert result.returncode == 0, result.stderr
    assert "3 | baxter:Right_Bread, pr2:Tea" in result.stdout
    assert (tmp_path / "tea_time_1_timing.png").is_file()
