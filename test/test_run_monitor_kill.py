"""A robot node killed mid-step: the run monitor ends the run when the live robot completes the task,
and the dead robot's attempt is interrupted (not running, not a success), or, when the sim's arm
finished the goal the dead node had sent, done, and not done again: on record even when the kill came
before the node's START left it (the world's record of the arm is the witness then).

Real master, real sim node, two robot nodes, the run monitor; the PR2's node gets SIGKILL as soon as
its journal shows it started a step (an event, not a time: the same moment however loaded the
machine). Nodes are started one by one (no roslaunch: the launch makes robot nodes required, so a
dead one ends the launch, which is what it should do there).
"""

from __future__ import annotations

import json
import os
import signal
import time
from pathlib import Path

import pytest

from multi_robot_task_tree.apps.journal import Journal
from multi_robot_task_tree.peers.transport import free_ports
from multi_robot_task_tree.robot.events import EventKind

ROOT = Path(__file__).resolve().parents[1]
TASK, SCENARIO = ROOT / "config/tasks/and.yaml", ROOT / "config/scenarios/simple_3.yaml"


def rosrun(*args: str) -> list[str]:
    return ["rosrun", "multi_robot_task_tree", *args]


@pytest.mark.slow
@pytest.mark.timeout(400)
def test_a_killed_robot_node_does_not_hold_the_run_up_and_its_step_is_interrupted(ros_master, tmp_path):
    ros_master.proxy.setParam("/test", "/use_sim_time", True)
    ports = free_ports(2)
    team = f"pr2@127.0.0.1:{ports[0]},baxter@127.0.0.1:{ports[1]}"
    ros_master.start(rosrun("sim_node", "__name:=sim", f"_scenario:={SCENARIO}", f"_task:={TASK}",
                            "_real_time_factor:=4"), log=tmp_path / "sim.log")
    robots = {}
    for robot in ("pr2", "baxter"):
        robots[robot] = ros_master.start(
            rosrun("robot_node", "__name:=task_tree", f"__ns:={robot}", f"_task:={TASK}", f"_scenario:={SCENARIO}",
                   "_plain:=true", f"_team:={team}", "_min_subscribers:=1", f"_journal:={tmp_path / robot}.journal"),
            log=tmp_path / f"{robot}.log")
    out = tmp_path / "run.json"
    monitor = ros_master.start(rosrun("run_monitor", "__name:=run_monitor", "_robots:=pr2,baxter", f"_task:={TASK}",
                                      f"_scenario:={SCENARIO}", f"_json:={out}", "_timeout:=240"),
                               log=tmp_path / "monitor.log")

    journal = str(tmp_path / "pr2.journal")
    deadline = time.monotonic() + 180
    while not any(e.kind is EventKind.START for e in Journal.read(journal)):
        assert time.monotonic() < deadline, (tmp_path / "pr2.log").read_text()[-3000:]
        assert monitor.poll() is None, (tmp_path / "monitor.log").read_text()[-3000:]
        time.sleep(0.02)
    os.killpg(robots["pr2"].pid, signal.SIGKILL)
    robots["pr2"].wait()

    assert monitor.wait(timeout=300) == 0, (tmp_path / "monitor.log").read_text()[-3000:]
    run = json.loads(out.read_text())
    assert run["completed"] and run["violations"] == [], run
    by_pr2 = [e for e in run["executions"] if e["robot"] == "pr2"]
    done_by_baxter = {e["behavior"] for e in run["executions"] if e["robot"] == "baxter" and "outcome" not in e}
    assert len(by_pr2) <= 1, run["executions"]
    if by_pr2 and "outcome" not in by_pr2[0]:
        # the sim's PR2 arm finished the goal its dead node had sent and the Baxter found it done; the
        # row is there whether the START reached the monitor or only the world's record of the arm did
        assert by_pr2[0]["behavior"] not in done_by_baxter and len(done_by_baxter) == 3, run["executions"]
    else:
        # the sim had not begun the goal: the Baxter took the step over (the START on record is then
        # interrupted; or the kill took both the goal and the START with it: nothing to record)
        assert not by_pr2 or by_pr2[0]["outcome"] == "interrupted", run["executions"]
        assert len(done_by_baxter) == 4, run["executions"]
