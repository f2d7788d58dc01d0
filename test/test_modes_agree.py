"""Kinematic mode predicts pybullet: the same paper experiment gives the same execution table in both.

Each case runs the whole team twice: ``run_kinematic`` (one process per robot, the shared kinematic
world) and ``run_pybullet`` (roslaunch on a master of its own, the sim node, two robot nodes), at the
same real-time factor and loop rate, and compares the tables in the paper's form (rounds of concurrent
work, each ``robot:object``). Before the kinematic motion followed the pybullet one (phases, reach,
the retreat home), THEN on simple_1 and simple_2 went to one robot alone in kinematic mode and to both
in pybullet. OR on simple_1 went to whichever robot's first claim left first until a free robot came
to deny a claim on a rival branch it ranks higher for (it is here for that); bench/paper_experiments
runs all twelve and reports each.
"""

import pytest

from multi_robot_task_tree.analysis.timeline import executions_from_dicts, paper_table
from multi_robot_task_tree.experiment import run_kinematic, run_pybullet

pytest.importorskip("rospy")

CASES = [("then", "simple_1"), ("then", "simple_2"), ("or", "simple_1"), ("tea_time", "tea_time_1")]


@pytest.mark.slow
@pytest.mark.timeout(600)
@pytest.mark.parametrize("task, scenario", CASES)
def test_both_modes_give_the_same_execution_table(task, scenario):
    task_file, scenario_file = f"config/tasks/{task}.yaml", f"config/scenarios/{scenario}.yaml"
    kinematic = run_kinematic(task_file, scenario_file, real_time_factor=4.0, loop_hz=20.0, timeout=120.0)
    pybullet = run_pybullet(task_file, scenario_file, real_time_factor=4.0, loop_hz=20.0, timeout=240.0)
    tables = {}
    for mode, run in (("kinematic", kinematic), ("pybullet", pybullet)):
        assert run["completed"] and not run["violations"], (mode, run["violations"])
        tables[mode] = paper_table(executions_from_dicts(run["executions"]))
    assert tables["kinematic"] == tables["pybullet"], f"kinematic:\n{tables['kinematic']}\npybullet:\n{tables['pybullet']}"
    robots = {cell.split(":")[0] for line in tables["pybullet"].splitlines()
              for cell in line.split(" | ", 1)[1].split(", ")}
    if task != "or":  # the point of these cases: the team shares the work in both modes
        assert robots == {"pr2", "baxter"}
