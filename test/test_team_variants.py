"""Teams past the paper: robots that cannot do everything, eight robots, a robot killed or restarted."""

import random
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from multi_robot_task_tree.experiment import run_kinematic
from multi_robot_task_tree.instances import random_case, write_case

pytestmark = pytest.mark.slow  # robot processes

ROOT = Path(__file__).resolve().parents[1]
TEA_ITEMS = {"Cup", "Sugar", "Tea"}


def test_robot_never_takes_what_it_cannot_do():
    # The tea items lie near the PR2 and the sandwich near the Baxter in this layout, so swap the
    # robots' abilities to make the restriction bite: the Baxter may only do tea items.
    doc = yaml.safe_load((ROOT / "config/scenarios/capabilities_demo.yaml").read_text())
    doc["robots"]["baxter"]["can_do"] = sorted(TEA_ITEMS)
    path = ROOT / "build" / "test_capabilities.yaml"
    path.write_text(yaml.safe_dump(doc))
    run = run_kinematic(str(ROOT / "config/tasks/tea_time.yaml"), str(path), real_time_factor=25, loop_hz=50)
    assert run["completed"] and run["violations"] == []
    baxter = {e["object"] for e in run["executions"] if e["robot"] == "baxter"}
    assert baxter and baxter <= TEA_ITEMS, baxter


def test_task_no_robot_can_finish_is_refused_at_start(tmp_path):
    doc = yaml.safe_load((ROOT / "config/scenarios/capabilities_demo.yaml").read_text())
    doc["robots"]["pr2"]["can_do"] = ["Left_Bread", "Meat"]  # nobody may do the tea items now
    path = tmp_path / "nobody.yaml"
    path.write_text(yaml.safe_dump(doc))
    result = subprocess.run([sys.executable, str(ROOT / "scripts/run_experiment"), "--task",
                             str(ROOT / "config/tasks/tea_time.yaml"), "--scenario", str(path)],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert "PickAndPlace(Cup)" in result.stderr and str(path) in result.stderr, result.stderr


def test_eight_robots_share_one_task():
    rng = random.Random(8)
    task_file, scenario_file = write_case(random_case(rng, 8), ROOT / "build")
    run = run_kinematic(task_file, scenario_file, real_time_factor=25, loop_hz=50, timeout=60)
    assert run["completed"] and run["violations"] == [], run["violations"]
    assert len(run["robots"]) == 8


def test_killed_robot_step_is_taken_over_and_what_it_finished_stays_done():
    # Killed as it starts its second step: its first is done and its teammate knows (the claim for the
    # second went out after the 'done' of the first, on the same link), the second is cut short. An
    # event, not a time, so the same moment of the run however busy the machine is.
    run = run_kinematic(str(ROOT / "config/tasks/tea_time.yaml"), str(ROOT / "config/scenarios/tea_time_1.yaml"),
                        real_time_factor=10, loop_hz=50, kill_at_start={"baxter": 2})
    assert run["completed"] and run["violations"] == [], run["violations"]
    killed_at = run["killed"]["baxter"]
    baxter = sorted((e for e in run["executions"] if e["robot"] == "baxter"), key=lambda e: e["start"])
    finished_before = {e["behavior"] for e in baxter if e.get("outcome", "done") == "done" and e["end"] <= killed_at}
    assert len(finished_before) == 1, baxter
    redone = [e for e in run["executions"] if e["robot"] == "pr2" and e["behavior"] in finished_before]
    assert redone == []
    cut = [e for e in baxter if e.get("outcome", "done") != "done"]
    assert len(cut) == 1 and cut[0]["outcome"] == "interrupted", baxter
    assert any(e["robot"] == "pr2" and e["behavior"] == cut[0]["behavior"] for e in run["executions"]), \
        "the PR2 should have taken over the step the baxter was killed in"


def test_restarted_robot_rejoins_without_redoing_done_steps():
    run = run_kinematic(str(ROOT / "config/tasks/tea_time.yaml"), str(ROOT / "config/scenarios/tea_time_1.yaml"),
                        real_time_factor=10, loop_hz=50, kill_at_start={"baxter": 2}, restart={"baxter": 2.0})
    assert run["restarted"] == ["baxter"]
    assert run["completed"] and run["violations"] == [], run["violations"]
    after = [e for e in run["executions"] if e["robot"] == "baxter" and e["start"] > run["killed"]["baxter"]]
    assert after, "the restarted baxter should have taken work again"
