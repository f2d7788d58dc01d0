"""Command-line tools: bad input gives one clear line and exit status 2, never a traceback."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
RUN = [sys.executable, str(ROOT / "scripts" / "run_experiment")]


def run(*args, cwd=ROOT):
    return subprocess.run([*RUN, *args], cwd=cwd, capture_output=True, text=True, timeout=120)


@pytest.mark.parametrize("task_text, expected", [
    ("name: x\nroot: {XOR: [PickAndPlace(Cup)]}\n", "unknown node kind"),
    ("name: x\nroot: {AND: []}\n", "empty"),
    ("name: x\nroot: {AND: [PickAndPlce(Cup)]}\n", "PickAndPlace"),
    ("name: x\nroot: {AND: [PickAndPlace(Cup), PickAndPlace(Cup)]}\n", "twice"),
    ("{{{ not yaml", "YAML"),
])
def test_bad_task_file_exit_2_with_file_and_reason(tmp_path, task_text, expected):
    task = tmp_path / "bad.yaml"
    task.write_text(task_text)
    result = run("--task", str(task), "--scenario", "config/scenarios/tea_time_1.yaml")
    assert result.returncode == 2, result.stderr
    assert "Traceback" not in result.stderr
    assert str(task) in result.stderr and expected in result.stderr, result.stderr


def test_object_the_scenario_lacks_names_the_scenario_file(tmp_path):
    task = tmp_path / "unicorn.yaml"
    task.write_text("name: x\nroot: {AND: [PickAndPlace(Unicorn)]}\n")
    result = run("--task", str(task), "--scenario", "config/scenarios/tea_time_1.yaml")
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert "config/scenarios/tea_time_1.yaml: objects:" in result.stderr and "Unicorn" in result.stderr


def test_missing_file_is_a_clear_error(tmp_path):
    result = run("--task", str(tmp_path / "nope.yaml"), "--scenario", "config/scenarios/simple_1.yaml")
    assert result.returncode == 2 and "nope.yaml" in result.stderr and "Traceback" not in result.stderr


def test_help_describes_the_command():
    result = run("--help")
    assert result.returncode == 0 and "--scenario" in result.stdout and "--json" in result.stdout


def test_then_on_simple_1_prints_table_and_writes_json(tmp_path):
    out = tmp_path / "out.json"
    result = run("--task", "config/tasks/then.yaml", "--scenario", "config/scenarios/simple_1.yaml",
                 "--real-time-factor", "20", "--json", str(out))
    assert result.returncode == 0, result.stderr
    doc = json.loads(out.read_text())
    assert set(doc) >= {"task", "scenario", "robots", "executions", "makespan", "completed", "violations"}
    assert doc["completed"] and doc["violations"] == [] and doc["robots"] == ["pr2", "baxter"]
    order = [e["behavior"] for e in sorted(doc["executions"], key=lambda e: e["start"])]
    assert order == [f"PickAndPlace({o})" for o in ("Left_Bread", "Meat", "Lettuce", "Right_Bread")]
    for line in order:
        assert line in result.stdout
    assert doc["makespan"] == pytest.approx(max(e["end"] for e in doc["executions"]), abs=1e-3)
