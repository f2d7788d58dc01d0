"""Teams past the paper: robots that cannot do everything, eight robots, a robot killed or restarted."""

import random
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from multi_robot_task_tree.errors import InputError
from multi_robot_task_tree.experiment import run_kinematic
from multi_robot_task_tree.instances import random_case, write_case

pytestmark = pytest.mark.slow  # robot processes

ROOT = Path(__file__).resolve().parents[1]
TEA_ITEMS = {"Cup", "Sugar", "Tea"}


def test_robot_never_takes_what_it_cannot_do():
    # The tea items lie near the PR2 and the sandwich near the Baxter in this layout, so swap the
    # robots' abilities to make the restriction bite: the second robot may only do tea items. The
    # robots are ones the sim does not have (r0, r1), whose reach is unlimited: the sim's Baxter could
    # not reach the tea items at all (that refusal is the next test's).
    doc = yaml.safe_load((ROOT / "config/scenarios/capabilities_demo.yaml").read_text())
    doc["robots"] = {"r0": doc["robots"]["pr2"], "r1": {**doc["robots"]["baxter"], "can_do": sorted(TEA_ITEMS)}}
    path = ROOT / "build" / "test_capabilities.yaml"
    path.write_text(yaml.safe_dump(doc))
    run = run_kinematic(str(ROOT / "config/tasks/tea_time.yaml"), str(path), real_time_factor=25, loop_hz=50)
    assert run["completed"] and run["violations"] == []
    restricted = {e["object"] for e in run["executions"] if e["robot"] == "r1"}
    assert restricted and restricted <= TEA_ITEMS, restricted


def test_a_step_the_sim_robots_that_may_do_it_cannot_reach_is_refused_at_start():
    doc = yaml.safe_load((ROOT / "config/scenarios/capabilities_demo.yaml").read_text())
    doc["robots"]["baxter"]["can_do"] = sorted(TEA_ITEMS)  # the PR2 may do all, but reaches no sandwich item
    path = ROOT / "build" / "test_capabilities_reach.yaml"
    path.write_text(yaml.safe_dump(doc))
    with pytest.raises(InputError, match="no robot that may do it can reach it"):
        run_kinematic(str(ROOT / "config/tasks/tea_time.yaml"), str(path), real_time_factor=25, loop_hz=50)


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


def any_reach_copy(scenario: str) -> str:
    """The scenario with its robots renamed ``pr2`` -> ``r0``, ``baxter`` -> ``r1``: robots the sim does not
    have, whose reach is unlimited, so either may take over the other's steps (the sim's PR2 reaches
    none of tea_time_1's sandwich items)."""
    doc = yaml.safe_load((ROOT / "config/scenarios" / scenario).read_text())
    doc["robots"] = {"r0": doc["robots"]["pr2"], "r1": doc["robots"]["baxter"]}
    path = ROOT / "build" / f"any_reach_{scenario}"
    path.write_text(yaml.safe_dump(doc))
    return str(path)


def test_killed_robot_step_is_taken_over_and_what_it_finished_stays_done():
    # Killed as it starts its second step: its first is done and its teammate knows (the claim for the
    # second went out after the 'done' of the first, on the same link). The second is either cut short
    # and taken over, or, where its motion had begun in the shared world, finished by the arm and found
    # done there: never done twice. An event, not a time, so the same moment however busy the machine is.
    run = run_kinematic(str(ROOT / "config/tasks/tea_time.yaml"), any_reach_copy("tea_time_1.yaml"),
                        real_time_factor=10, loop_hz=50, kill_at_start={"r1": 2})
    assert run["completed"] and run["violations"] == [], run["violations"]
    killed_at = run["killed"]["r1"]
    baxter = sorted((e for e in run["executions"] if e["robot"] == "r1"), key=lambda e: e["start"])
    finished_before = {e["behavior"] for e in baxter if e.get("outcome", "done") == "done" and e["end"] <= killed_at}
    assert len(finished_before) == 1, baxter
    redone = [e for e in run["executions"] if e["robot"] == "r0" and e["behavior"] in finished_before]
    assert redone == []
    (second,) = [e for e in baxter if e["start"] >= killed_at - 1.0 and e["behavior"] not in finished_before]
    by_r0 = [e for e in run["executions"] if e["robot"] == "r0" and e["behavior"] == second["behavior"]]
    if second.get("outcome") == "interrupted":  # cut short before the motion began in the shared world
        assert by_r0, "r0 should have taken over the step r1 was killed in"
    else:  # the motion r1 had begun ran to its end in the shared world: r0 found the step done there
        assert second.get("outcome", "done") == "done" and by_r0 == [], run["executions"]


def test_restarted_robot_rejoins_without_redoing_done_steps():
    run = run_kinematic(str(ROOT / "config/tasks/tea_time.yaml"), any_reach_copy("tea_time_1.yaml"),
                        real_time_factor=10, loop_hz=50, kill_at_start={"r1": 2}, restart={"r1": 2.0})
    assert run["restarted"] == ["r1"]
    assert run["completed"] and run["violations"] == [], run["violations"]
    after = [e for e in run["executions"] if e["robot"] == "r1" and e["start"] > run["killed"]["r1"]]
    assert after, "the restarted r1 should have taken work again"
